// svo-bake: a triangle mesh (OBJ, PLY, OFF, STL, glTF 2.0) to a .svo file. A thin command over
// libsvo (import, bake) and the format writer; docs/BAKE.md describes the algorithm and flags.
#include <sys/stat.h>
#include <unistd.h>

#include <chrono>
#include <algorithm>
#include <cerrno>
#include <cinttypes>
#include <csignal>
#include <cstdlib>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <map>
#include <mutex>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "cli_common.h"
#include "svo/bake/bake.h"
#include "svo/bake/brick.h"
#include "svo/bake/import.h"
#include "svo/format/format.h"
#include "svo/format/up_axis.h"
#include "svo/runtime/version.h"
#include "svo/runtime/scene_file.h"

namespace {

using namespace svo;
using json = nlohmann::json;

const char* kUsage =
    "Usage: svo-bake INPUT -o OUTPUT.svo [options]\n"
    "       svo-bake INPUT.gltf|INPUT.glb --scene-out SCENE.json [options]\n"
    "Bakes a triangle mesh (.obj .ply .off .stl .gltf .glb) into a sparse voxel octree file.\n"
    "\n"
    "Options:\n"
    "  -o, --output FILE      output .svo file (written atomically; required unless --scene-out)\n"
    "  --scene-out SCENE.json glTF/GLB only, instead of -o: one .svo per distinct mesh (in its own\n"
    "                         mesh space) beside SCENE.json, and a scene file placing them by the\n"
    "                         node transforms (formats/FORMAT.md, 'Scene files'); every other flag\n"
    "                         applies to each mesh; all files are written together or none\n"
    "  --format F             read INPUT as F whatever its extension: gltf, glb, obj, ply, off,\n"
    "                         stl (default: by the extension)\n"
    "  --resolution N         leaf cells along the longest side of the bounds, a power of two\n"
    "                         in [1, 65536] (default 128)\n"
    "  --voxel-size S         leaf cell size in world units instead (the resolution becomes the\n"
    "                         smallest power of two covering the bounds); not with --resolution\n"
    "  -j, --threads N        worker threads, 1..1024 (default: all cores; output is identical)\n"
    "  --max-voxels N         refuse when the estimated leaf voxels exceed N (default 134217728,\n"
    "                         a budget: the format holds up to 4294967295 nodes a level and a file)\n"
    "  --max-memory BYTES     when the in-core estimate exceeds BYTES, bake in bricks chosen so\n"
    "                         that the estimate fits (refuse only when no brick level does);\n"
    "                         suffixes K, M, G (powers of 1024); default: the physical memory\n"
    "  --shape slab|cube      node shape (default slab): slab gives every node's cube cut to a\n"
    "                         slab around its surface along its normal (shape sections); cube\n"
    "                         whole cubes (no shape sections). Both write format 1.2\n"
    "  --up-axis AXIS         up axis recorded for the renderers' default view: +x -x +y -y +z -z\n"
    "                         (default: from the format: glTF +y, STL +z, OBJ/PLY/OFF +y)\n"
    "  --report FILE.json     write a JSON report (formats/svo-bake-report.schema.json); on success\n"
    "                         it and the output are written together, both or neither (with\n"
    "                         --scene-out: one entry per mesh under 'scene')\n"
    "  --plan MANIFEST        bricked bake, step 1: write a manifest of bricks (JSON,\n"
    "                         formats/svo-bake-manifest.schema.json) instead of baking; the brick\n"
    "                         level from --brick-level L, else the coarsest that fits --max-memory\n"
    "  --brick K --manifest F step 2 (no INPUT): bake brick K of F into the brick file F names\n"
    "  --merge F -o OUT.svo   step 3 (no INPUT): check every brick file of F and assemble OUT.svo\n"
    "  --resume DIR           bake in bricks, keeping each finished brick in DIR and reusing the\n"
    "                         ones already there (an interrupted bake resumes where it stopped)\n"
    "  -v, --verbose          more detail on stderr\n"
    "  --quiet                nothing on stderr but errors\n"
    "  -h, --help             this text\n"
    "  --version              the tool version\n"
    "\n"
    "Exit codes: 0 ok, 1 bad arguments, 2 I/O error, 3 invalid input file, 4 runtime error\n"
    "(over the voxel or memory budget), 5 unsupported input (also: --scene-out with a non-glTF input),\n"
    "6 interrupted (no output written). --merge: 2 a brick file missing or unreadable, 3 a brick\n"
    "file corrupt or of another plan (input, flags, brick level), or the manifest malformed.\n";

int exitCodeFor(bake::ErrorCode c) {
  switch (c) {
    case bake::ErrorCode::Ok: return cli::kExitOk;
    case bake::ErrorCode::IoError: return cli::kExitIoError;
    case bake::ErrorCode::InvalidInput: return cli::kExitInvalidInput;
    case bake::ErrorCode::Unsupported: return cli::kExitUnsupported;
    case bake::ErrorCode::OverBudget: return cli::kExitRuntimeError;
    case bake::ErrorCode::Cancelled: return cli::kExitInterrupted;
    case bake::ErrorCode::InvalidArgument: return cli::kExitInvalidArguments;
    case bake::ErrorCode::Internal: return cli::kExitRuntimeError;
  }
  return cli::kExitRuntimeError;
}

const char* codeName(bake::ErrorCode c) {
  switch (c) {
    case bake::ErrorCode::Ok: return "ok";
    case bake::ErrorCode::IoError: return "io-error";
    case bake::ErrorCode::InvalidInput: return "invalid-input";
    case bake::ErrorCode::Unsupported: return "unsupported";
    case bake::ErrorCode::OverBudget: return "over-budget";
    case bake::ErrorCode::Cancelled: return "interrupted";
    case bake::ErrorCode::InvalidArgument: return "invalid-argument";
    case bake::ErrorCode::Internal: return "internal";
  }
  return "unknown";
}

std::string basenameOf(const std::string& p) {
  const auto s = p.find_last_of('/');
  return s == std::string::npos ? p : p.substr(s + 1);
}

// Progress on stderr: a line per stage; percentages (redrawn in place) only on a terminal.
class CliProgress : public bake::Progress {
 public:
  CliProgress(bool quiet, bool verbose, bool tty) : quiet_(quiet), verbose_(verbose), tty_(tty) {}

  void start(const char* stage) override {
    std::lock_guard<std::mutex> lock(mu_);
    stage_ = stage;
    startTime_ = clock::now();
    startCpu_ = cli::processCpuSeconds();
    lastPercent_ = -1;
    lastDraw_ = startTime_;
    if (!quiet_ && tty_) std::fprintf(stderr, "\rsvo-bake: %s   0%%", stage_.c_str());
  }
  bool poll(float fraction) override {
    if (!quiet_ && tty_) {
      std::unique_lock<std::mutex> lock(mu_, std::try_to_lock);
      if (lock.owns_lock()) {
        const int pct = static_cast<int>(std::min(1.0f, std::max(0.0f, fraction)) * 100.0f);
        const auto now = clock::now();
        if (pct != lastPercent_ && now - lastDraw_ > std::chrono::milliseconds(100)) {
          std::fprintf(stderr, "\rsvo-bake: %s %3d%%", stage_.c_str(), pct);
          lastPercent_ = pct;
          lastDraw_ = now;
        }
      }
    }
    return !cancelled();
  }
  void end() override {
    std::lock_guard<std::mutex> lock(mu_);
    const double s = std::chrono::duration<double>(clock::now() - startTime_).count();
    seconds_[stage_] += s;
    cpuSeconds_[stage_] += cli::processCpuSeconds() - startCpu_;
    if (quiet_) return;
    if (tty_) std::fprintf(stderr, "\r\033[K");
    if (verbose_) {
      std::fprintf(stderr, "svo-bake: %s: %.3f s (peak RSS so far %" PRIu64 " MiB)\n",
                   stage_.c_str(), s, cli::peakRssBytes() >> 20);
    } else {
      std::fprintf(stderr, "svo-bake: %s: %.3f s\n", stage_.c_str(), s);
    }
  }
  void warn(const std::string& message) override {
    std::lock_guard<std::mutex> lock(mu_);
    warnings_.push_back(message);
    if (!quiet_) {
      if (tty_) std::fprintf(stderr, "\r\033[K");
      cli::warning(message);
    }
  }
  void detail(const std::string& message) {
    if (verbose_ && !quiet_) cli::info(message);
  }
  double seconds(const std::string& stage) const {
    auto it = seconds_.find(stage);
    return it == seconds_.end() ? 0.0 : it->second;
  }
  // CPU seconds of the process (all threads) while the stage ran, summed over its runs.
  double cpuSeconds(const std::string& stage) const {
    auto it = cpuSeconds_.find(stage);
    return it == cpuSeconds_.end() ? 0.0 : it->second;
  }
  const std::vector<std::string>& warnings() const { return warnings_; }

 private:
  using clock = std::chrono::steady_clock;
  bool quiet_, verbose_, tty_;
  std::mutex mu_;
  std::string stage_;
  clock::time_point startTime_{}, lastDraw_{};
  double startCpu_ = 0;
  int lastPercent_ = -1;
  std::map<std::string, double> seconds_, cpuSeconds_;
  std::vector<std::string> warnings_;
};

// Per-stage CPU seconds of the process (all threads; the stages run one at a time), and the
// whole process's so far (what /usr/bin/time's user + sys reports at the exit, less the report).
json cpuSecondsJson(const CliProgress& progress) {
  return {{"import", progress.cpuSeconds("import")},
          {"voxelize", progress.cpuSeconds("voxelize")},
          {"levels", progress.cpuSeconds("levels")},
          {"redundant_nodes", progress.cpuSeconds("redundant nodes")},
          {"shape", progress.cpuSeconds("shape")},
          {"write", progress.cpuSeconds("write")},
          {"total", cli::processCpuSeconds()}};
}

struct Args {
  std::string input, output, report, format;
  std::string sceneOut;  // --scene-out
  long long resolution = 0;  // 0: not given
  double voxelSize = 0;
  long long threads = 0;
  std::uint64_t maxVoxels = bake::kDefaultMaxVoxels;
  std::uint64_t maxMemory = 0;  // 0: not given
  bool verbose = false, quiet = false;
  bake::BakeOptions::Shape shape = bake::BakeOptions::Shape::Slab;  // --shape
  bool haveUpAxis = false;  // --up-axis given: upAxis replaces the source format's
  format::UpAxis upAxis = format::UpAxis::PosY;
  // Bricked bake (docs/BAKE.md, "Bricked bake"): --plan, --brick K --manifest F, --merge F,
  // --brick-level, --resume.
  std::string plan, manifest, merge, resume;
  long long brick = -1;       // --brick K
  long long brickLevel = -1;  // --brick-level L (with --plan)
  bool maxMemoryGiven = false;
};

// Returns -1 to continue, otherwise the exit code.
int parseArgs(int argc, char** argv, Args* a) {
  std::vector<std::string> positional;
  for (cli::ArgCursor c(argc, argv); c.next();) {
    const std::string arg = c.arg();
    auto next = [&](std::string* out) { return c.value(out); };
    std::string v;
    if (arg == "-h" || arg == "--help") {
      std::fputs(kUsage, stdout);
      return cli::kExitOk;
    } else if (arg == "--version") {
      std::printf("svo-bake %s\n", SVO_VERSION_STRING);
      return cli::kExitOk;
    } else if (arg == "-o" || arg == "--output") {
      if (!next(&v) || v.empty()) return cli::usageError("-o needs a file name");
      a->output = v;
    } else if (arg == "--scene-out") {
      if (!next(&v) || v.empty()) return cli::usageError("--scene-out needs a file name");
      a->sceneOut = v;
    } else if (arg == "--resolution") {
      if (!next(&v)) return cli::usageError("--resolution needs a value");
      long long r = 0;
      if (!cli::parseInt(v, 1, bake::kMaxResolution, &r) || (r & (r - 1)) != 0) {
        return cli::usageError("--resolution '" + v +
                               "' is not a power of two between 1 and 65536 (e.g. 128, 256, 512)");
      }
      a->resolution = r;
    } else if (arg == "--voxel-size") {
      if (!next(&v)) return cli::usageError("--voxel-size needs a value");
      if (!cli::parseFloat(v, &a->voxelSize) || !(a->voxelSize > 0)) {
        return cli::usageError("--voxel-size '" + v + "' is not a positive number");
      }
    } else if (arg == "-j" || arg == "--threads") {
      if (!next(&v)) return cli::usageError("-j needs a value");
      if (!cli::parseInt(v, 1, 1024, &a->threads)) {
        return cli::usageError("-j '" + v + "' is not an integer between 1 and 1024");
      }
    } else if (arg == "--max-voxels") {
      if (!next(&v)) return cli::usageError("--max-voxels needs a value");
      long long m = 0;
      if (!cli::parseInt(v, 1, 1ll << 50, &m)) {
        return cli::usageError("--max-voxels '" + v + "' is not a positive integer");
      }
      a->maxVoxels = static_cast<std::uint64_t>(m);
    } else if (arg == "--max-memory") {
      if (!next(&v)) return cli::usageError("--max-memory needs a value");
      if (!cli::parseBytes(v, &a->maxMemory)) {
        return cli::usageError("--max-memory '" + v +
                               "' is not a positive byte count (optionally with K, M, G or T)");
      }
      a->maxMemoryGiven = true;
    } else if (arg == "--plan") {
      if (!next(&v) || v.empty()) return cli::usageError("--plan needs a manifest file name");
      a->plan = v;
    } else if (arg == "--manifest") {
      if (!next(&v) || v.empty()) return cli::usageError("--manifest needs a file name");
      a->manifest = v;
    } else if (arg == "--merge") {
      if (!next(&v) || v.empty()) return cli::usageError("--merge needs a manifest file name");
      a->merge = v;
    } else if (arg == "--resume") {
      if (!next(&v) || v.empty()) return cli::usageError("--resume needs a directory");
      a->resume = v;
    } else if (arg == "--brick") {
      if (!next(&v) || !cli::parseInt(v, 0, (1ll << 31) - 1, &a->brick)) {
        return cli::usageError("--brick '" + v + "' is not a brick index (0, 1, ...)");
      }
    } else if (arg == "--brick-level") {
      if (!next(&v) || !cli::parseInt(v, 0, bake::kMaxBrickLevel, &a->brickLevel)) {
        return cli::usageError("--brick-level '" + v + "' is not an integer between 0 and " +
                               std::to_string(bake::kMaxBrickLevel));
      }
    } else if (arg == "--format") {
      if (!next(&v)) return cli::usageError("--format needs a value");
      const auto& formats = bake::supportedImportFormats();
      if (std::find(formats.begin(), formats.end(), v) == formats.end()) {
        return cli::usageError("--format '" + v + "' is not one of gltf, glb, obj, ply, off, stl");
      }
      a->format = v;
    } else if (arg == "--shape") {
      if (!next(&v)) return cli::usageError("--shape needs a value");
      if (v == "slab") {
        a->shape = bake::BakeOptions::Shape::Slab;
      } else if (v == "cube") {
        a->shape = bake::BakeOptions::Shape::Cube;
      } else {
        return cli::usageError("--shape '" + v + "' is not slab or cube");
      }
    } else if (arg == "--up-axis") {
      if (!next(&v) || !format::parseUpAxis(v, &a->upAxis))
        return cli::usageError("--up-axis must be one of " + std::string(format::upAxisNames()));
      a->haveUpAxis = true;
    } else if (arg == "--report") {
      if (!next(&v) || v.empty()) return cli::usageError("--report needs a file name");
      a->report = v;
    } else if (arg == "-v" || arg == "--verbose") {
      a->verbose = true;
    } else if (arg == "--quiet") {
      a->quiet = true;
    } else if (!arg.empty() && arg[0] == '-' && arg != "-") {
      return cli::usageError("unknown option '" + arg + "'");
    } else {
      positional.push_back(arg);
    }
  }
  if (a->verbose && a->quiet) return cli::usageError("-v and --quiet are mutually exclusive");
  // The brick job and the merge take everything from the manifest: no input, no bake flags.
  if (a->brick >= 0 || !a->merge.empty()) {
    if (a->brick >= 0 && !a->merge.empty()) return cli::usageError("--brick and --merge are separate steps; give one");
    if (!positional.empty()) return cli::usageError("--brick and --merge take no input file (the manifest names it)");
    if (a->brick >= 0 && a->manifest.empty()) return cli::usageError("--brick needs --manifest FILE");
    if (!a->merge.empty() && a->output.empty()) return cli::usageError("--merge needs -o OUTPUT.svo");
    if (a->brick >= 0 && !a->output.empty()) return cli::usageError("--brick writes the brick file the manifest names; no -o");
    if (a->resolution != 0 || a->voxelSize > 0 || !a->format.empty() || a->haveUpAxis || !a->plan.empty() ||
        !a->sceneOut.empty() || a->brickLevel >= 0 || !a->resume.empty() || !a->report.empty()) {
      return cli::usageError("--brick and --merge take the bake flags from the manifest; give only -j, -v, --quiet"
                             " (and -o with --merge)");
    }
    return -1;
  }
  if (!a->manifest.empty()) return cli::usageError("--manifest goes with --brick K");
  if (positional.size() != 1) {
    return cli::usageError(positional.empty() ? "no input file given"
                                              : "more than one input file given");
  }
  a->input = positional[0];
  if (a->brickLevel >= 0 && a->plan.empty()) return cli::usageError("--brick-level goes with --plan");
  if (!a->plan.empty()) {
    if (!a->output.empty() || !a->sceneOut.empty() || !a->report.empty() || !a->resume.empty()) {
      return cli::usageError("--plan writes only the manifest; no -o, --scene-out, --report or --resume");
    }
    if (a->plan == a->input) return cli::usageError("the manifest would overwrite the input");
    if (a->resolution != 0 && a->voxelSize > 0) {
      return cli::usageError("--resolution and --voxel-size are mutually exclusive; give one");
    }
    return -1;
  }
  if (!a->resume.empty() && !a->sceneOut.empty()) return cli::usageError("--resume is for -o bakes");
  if (!a->sceneOut.empty()) {
    if (!a->output.empty()) return cli::usageError("-o and --scene-out are mutually exclusive; give one");
    if (a->sceneOut == a->input) return cli::usageError("the scene file would overwrite the input");
    if (!a->report.empty() && (a->report == a->input || a->report == a->sceneOut)) {
      return cli::usageError("the report file must differ from the input and the scene file");
    }
    if (a->resolution != 0 && a->voxelSize > 0) {
      return cli::usageError("--resolution and --voxel-size are mutually exclusive; give one");
    }
    if (a->verbose && a->quiet) return cli::usageError("-v and --quiet are mutually exclusive");
    return -1;
  }
  if (a->output.empty()) return cli::usageError("no output file given (-o OUTPUT.svo or --scene-out SCENE.json)");
  if (a->resolution != 0 && a->voxelSize > 0) {
    return cli::usageError("--resolution and --voxel-size are mutually exclusive; give one");
  }
  if (a->verbose && a->quiet) return cli::usageError("-v and --quiet are mutually exclusive");
  if (a->output == a->input) return cli::usageError("the output file would overwrite the input");
  if (!a->report.empty() && (a->report == a->input || a->report == a->output)) {
    return cli::usageError("the report file must differ from the input and output files");
  }
  return -1;
}

json vec3(const std::array<float, 3>& v) { return json::array({v[0], v[1], v[2]}); }

// The .svo metadata: reproducible (no paths, no timestamps, no thread count).
json bakeMetadata(const Args& args, const bake::BakeOptions& options, const bake::BakePlan& plan,
                  const bake::Scene& scene) {
  json meta;
  meta["generator"] = {{"tool", "svo-bake"}, {"version", SVO_VERSION_STRING}};
  meta["source"] = {{"file", basenameOf(args.input)},
                    {"triangles", scene.stats.triangles},
                    {"parts", scene.parts.size()}};
  meta["bake"] = {{"resolution", plan.grid.resolution},
                  {"voxel_size", plan.grid.voxel_size},
                  {"grid_origin", vec3(plan.grid.origin)},
                  {"mode", "surface"},
                  {"requested", args.voxelSize > 0 ? json{{"voxel_size", args.voxelSize}}
                                                   : json{{"resolution", options.resolution}}}};
  // The renderers' default view reads it (svo/format/up_axis.h).
  meta["up_axis"] = format::upAxisName(args.haveUpAxis ? args.upAxis : scene.up_axis);
  return meta;
}

// The report's first keys: the tool, the paths as given and the parameters (the flags and the
// defaults they resolved to). `output` is the .svo, or the scene file with --scene-out.
json reportHead(const Args& args, const bake::BakeOptions& options, const std::string& output) {
  json report;
  report["tool"] = "svo-bake";
  report["version"] = SVO_VERSION_STRING;
  report["input"] = args.input;
  report["output"] = output;
  report["parameters"] = {{"resolution", args.resolution > 0 ? json(args.resolution) : json(nullptr)},
                          {"voxel_size", args.voxelSize > 0 ? json(args.voxelSize) : json(nullptr)},
                          {"threads", args.threads},
                          {"max_voxels", options.max_voxels},
                          {"max_memory", options.max_memory},
                          {"shape", options.shape == bake::BakeOptions::Shape::Slab ? "slab" : "cube"}};
  return report;
}

// The report's sections of one bake (grid, voxelize, levels, totals, shape): the same for -o
// and for each mesh of --scene-out.
void addBakeSections(json* r, const bake::BakePlan& plan, const bake::BakeStats& stats, bool slabs) {
  json& out = *r;
  out["grid"] = {{"resolution", plan.grid.resolution},
                 {"voxel_size", plan.grid.voxel_size},
                 {"origin", vec3(plan.grid.origin)}};
  out["voxelize"] = {{"candidates", stats.voxelize.candidates},
                     {"confirmed_fast", stats.voxelize.confirmed_fast},
                     {"confirmed_search", stats.voxelize.confirmed_search},
                     {"rejected", stats.voxelize.rejected},
                     {"vdb_active_voxels", stats.voxelize.vdb_active_voxels},
                     {"vdb_bytes", stats.voxelize.vdb_bytes},
                     {"closest_fallbacks", stats.voxelize.closest_fallbacks},
                     {"seconds_mesh_to_volume", stats.voxelize.seconds_mesh_to_volume},
                     {"seconds_surface", stats.voxelize.seconds_surface},
                     {"cpu_seconds_surface", stats.voxelize.cpu_seconds_surface},
                     {"seconds_confirm", stats.voxelize.seconds_confirm},
                     {"seconds_attributes", stats.voxelize.seconds_attributes}};
  json levels = json::array();
  std::uint64_t full = 0;
  for (std::size_t l = 0; l < stats.levels.size(); ++l) {
    const bake::LevelCount& lc = stats.levels[l];
    json lv = {{"level", l}, {"nodes", lc.nodes}, {"redundant_nodes", lc.redundant},
               {"normal_disagreements", lc.normal_disagreements},
               {"normal_clustered", lc.normal_clustered}};
    if (slabs) {
      lv["shape_full_nodes"] = lc.shape_full;
      lv["shape_half_codes"] = lc.shape_half_codes;
    }
    levels.push_back(lv);
    full += lc.shape_full;
  }
  out["levels"] = levels;
  out["totals"] = {{"leaf_voxels", stats.leaf_voxels},
                   {"nodes", stats.total_nodes},
                   {"redundant_nodes", stats.total_redundant}};
  out["shape"] = {{"mode", slabs ? "slab" : "cube"},
                  {"format_version", "1.2"},
                  {"full_nodes", slabs ? full : 0},
                  {"triangle_node_pairs", stats.shape_pairs}};
}

// --scene-out: the glTF's distinct meshes baked one by one (each in its own mesh space, every
// bake flag applying to each), staged beside the scene file, then all renamed into place with
// the scene file last, so a scene file never stands without its objects.
int bakeScene(const Args& args, CliProgress& progress, bake::BakeOptions options,
              std::chrono::steady_clock::time_point t0) {
  // The report (--report): the run's keys as for -o, the per-mesh sections under "scene".
  json report = reportHead(args, options, args.sceneOut);
  json meshes = json::array();
  std::vector<std::string> bakeWarnings;
  double secondsVoxelize = 0.0, secondsLevels = 0.0, secondsRedundant = 0.0, secondsShape = 0.0;  // all meshes
  auto reportText = [&]() -> std::string {
    report["timings_seconds"] = {
        {"import", progress.seconds("import")},
        {"voxelize", secondsVoxelize},
        {"levels", secondsLevels},
        {"redundant_nodes", secondsRedundant},
        {"shape", secondsShape},
        {"write", progress.seconds("write")},
        {"total", std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()}};
    report["cpu_seconds"] = cpuSecondsJson(progress);
    report["peak_memory_bytes"] = cli::peakRssBytes();
    json warnings = json::array();
    for (const auto& w : progress.warnings()) warnings.push_back(w);
    for (const auto& w : bakeWarnings)
      if (std::find(warnings.begin(), warnings.end(), json(w)) == warnings.end()) warnings.push_back(w);
    report["warnings"] = warnings;
    if (report.contains("scene")) report["scene"]["meshes"] = meshes;
    return report.dump(2) + "\n";
  };
  // A failed run's report (nothing else is written then).
  auto reportFailure = [&](const std::string& code, int exitCode, const std::string& msg) {
    if (args.report.empty()) return;
    report["status"] = "error";
    report["error"] = {{"code", code}, {"exit_code", exitCode}, {"message", msg}};
    const std::string text = reportText();
    if (format::Error e = format::writeFileAtomic(args.report, text.data(), text.size())) {
      cli::error(args.report + ": cannot write the report: " + e.message);
    }
  };
  auto fail = [&](const bake::Error& e, const std::string& file) -> int {
    std::string msg = e.message;
    if (msg.find(file) == std::string::npos) msg = file + ": " + msg;
    if (e.code == bake::ErrorCode::Cancelled) msg = file + ": interrupted; no output written";
    cli::error(msg);
    reportFailure(codeName(e.code), exitCodeFor(e.code), msg);
    return exitCodeFor(e.code);
  };
  auto writeFailed = [&](const std::string& msg) -> int {
    cli::error(msg);
    // Recorded in the report unless it is the report that cannot be written.
    if (msg.rfind(args.report + ": ", 0) != 0) reportFailure("io-error", cli::kExitIoError, msg);
    return cli::kExitIoError;
  };
  if (!args.report.empty()) {
    if (format::Error e = format::checkCanCreate(args.report)) {
      cli::error(e.message + " (the report)");
      return cli::kExitIoError;
    }
  }
  if (format::Error e = format::checkCanCreate(args.sceneOut)) {
    return fail(bake::Error::make(bake::ErrorCode::IoError, e.message), args.sceneOut);
  }
  bake::ImportOptions importOptions;
  importOptions.format = args.format;
  bake::InstancedScene scene;
  if (bake::Error e = bake::importInstancedScene(args.input, importOptions, &scene, &progress)) {
    return fail(e, args.input);
  }
  const std::vector<std::string> stems = bake::meshFileStems(scene);
  const std::filesystem::path dir = std::filesystem::path(args.sceneOut).parent_path();
  std::vector<std::string> outputs;
  for (const auto& stem : stems) {
    const std::string out = (dir / (stem + ".svo")).string();
    std::error_code ec;
    if (std::filesystem::equivalent(out, args.input, ec) || out == args.input) {
      return fail(bake::Error::make(bake::ErrorCode::IoError, "the mesh output would overwrite the input"), out);
    }
    if (std::filesystem::path(out).lexically_normal() == std::filesystem::path(args.sceneOut).lexically_normal()) {
      return fail(bake::Error::make(bake::ErrorCode::IoError, "a mesh output would overwrite the scene file (name it .json)"), out);
    }
    outputs.push_back(out);
  }
  if (!args.quiet) {
    cli::info(args.input + ": " + std::to_string(scene.meshes.size()) + " distinct meshes, " +
              std::to_string(scene.instances.size()) + " instances, " + std::to_string(scene.stats.triangles) +
              " triangles");
  }
  report["scene"] = {{"objects", scene.meshes.size()},
                     {"instances", scene.instances.size()},
                     {"triangles", scene.stats.triangles}};
  auto meshError = [&](const bake::Error& e, std::size_t i) {
    bake::Error m = e;
    if (m.code != bake::ErrorCode::Cancelled) {
      m.message = args.input + ": mesh '" + stems[i] + "' (" + outputs[i] + "): " + e.message;
    }
    return fail(m, args.input);
  };
  // Every plan first: a budget that one mesh exceeds fails before any voxelization.
  std::vector<bake::BakePlan> plans(scene.meshes.size());
  for (std::size_t i = 0; i < scene.meshes.size(); ++i) {
    if (bake::Error e = bake::planBake(options, scene.meshes[i].scene, &plans[i])) return meshError(e, i);
  }

  runtime::SceneFileDescription description;
  format::StagedFiles staged;
  for (std::size_t i = 0; i < scene.meshes.size(); ++i) {
    bake::InstancedMesh& mesh = scene.meshes[i];
    const bake::BakePlan& plan = plans[i];
    if (!args.quiet) {
      cli::info("mesh " + std::to_string(i + 1) + "/" + std::to_string(scene.meshes.size()) + " '" + stems[i] +
                "': grid " + std::to_string(plan.grid.resolution) + "^3, voxel size " +
                std::to_string(plan.grid.voxel_size) + "; estimated " + std::to_string(plan.estimated_voxels) +
                " leaf voxels");
    }
    json meta = bakeMetadata(args, options, plan, mesh.scene);
    meta["source"]["mesh"] = {{"index", mesh.gltf_mesh}, {"name", mesh.name}};
    options.metadata = meta.dump();
    json entry = {{"name", stems[i]},
                  {"path", outputs[i]},
                  {"gltf_mesh", mesh.gltf_mesh},
                  {"triangles", mesh.scene.stats.triangles},
                  {"estimates", {{"leaf_voxels", plan.estimated_voxels}, {"peak_memory_bytes", plan.estimated_peak_bytes}}}};
    format::Tree tree;
    bake::BakeStats stats;
    bake::Error be = bake::bake(options, mesh.scene, &tree, &stats, &progress);
    secondsVoxelize += stats.seconds_voxelize;
    secondsLevels += stats.seconds_levels;
    secondsRedundant += stats.seconds_redundant;
    secondsShape += stats.seconds_shape;
    if (be) return meshError(be, i);
    for (const auto& w : stats.warnings) {
      progress.warn(w);
      bakeWarnings.push_back(w);
    }
    addBakeSections(&entry, plan, stats, options.shape == bake::BakeOptions::Shape::Slab);
    mesh.scene = bake::Scene{};
    progress.start("write");
    std::vector<std::uint8_t> bytes;
    format::Error we = format::serialize(tree, &bytes);
    tree = format::Tree{};
    if (!we) we = staged.add(outputs[i], bytes.data(), bytes.size());
    progress.end();
    if (we) return writeFailed(we.message.find(outputs[i]) == std::string::npos ? outputs[i] + ": " + we.message : we.message);
    entry["file"] = {{"bytes", bytes.size()},
                     {"bytes_per_leaf_voxel", stats.leaf_voxels ? static_cast<double>(bytes.size()) /
                                                                      static_cast<double>(stats.leaf_voxels)
                                                                : 0.0}};
    meshes.push_back(std::move(entry));
    description.objects.push_back({stems[i], stems[i] + ".svo"});
  }
  for (const bake::MeshInstance& inst : scene.instances) {
    runtime::SceneFileInstance si;
    si.object = static_cast<std::uint32_t>(inst.mesh);
    for (std::size_t k = 0; k < 16; ++k) si.transform.m[k] = static_cast<float>(inst.to_world[k]);
    si.id = static_cast<std::uint32_t>(inst.gltf_node) + 1u;  // glTF node index + 1
    description.instances.push_back(si);
  }
  std::string text;
  if (runtime::Error e = runtime::sceneFileText(description, &text)) {
    const std::string msg = args.input + ": the node transforms do not make a valid scene file: " + e.message;
    cli::error(msg);
    reportFailure("invalid-input", cli::kExitInvalidInput, msg);
    return cli::kExitInvalidInput;
  }
  if (format::Error e = staged.add(args.sceneOut, text.data(), text.size())) {
    return writeFailed(e.message.find(args.sceneOut) == std::string::npos ? args.sceneOut + ": " + e.message
                                                                            : e.message);
  }
  // The report is renamed first (as for -o): if a later rename fails, it is rewritten with the
  // error, so a report saying "ok" never stands without its files.
  std::string reportBytes;
  if (!args.report.empty()) {
    report["status"] = "ok";
    reportBytes = reportText();
    if (format::Error e = staged.add(args.report, reportBytes.data(), reportBytes.size(), /*rename_first=*/true)) {
      return writeFailed(e.message.find(args.report) == std::string::npos ? args.report + ": " + e.message
                                                                          : e.message);
    }
  }
  if (cli::interruptFlag().load()) {
    staged.discard();
    return fail(bake::Error::make(bake::ErrorCode::Cancelled, "interrupted"), args.input);
  }
  if (format::Error e = staged.commit()) return writeFailed(e.message);
  if (!args.quiet) {
    cli::info(args.sceneOut + ": " + std::to_string(description.objects.size()) + " objects, " +
              std::to_string(description.instances.size()) + " instances");
  }
  return cli::kExitOk;
}

// ---- Bricked bake: --plan, --brick, --merge, and --max-memory's bricked path -------------------
// docs/BAKE.md, "Bricked bake". The algorithm is libsvo's (svo/bake/brick.h); these functions
// read and write the manifest and the brick files.

// Whether the input is read as PLY (--format, else the extension).
bool isPly(const Args& args) {
  std::string ext = args.format.empty() ? std::filesystem::path(args.input).extension().string() : "." + args.format;
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext == ".ply";
}

std::string hex64(std::uint64_t v) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016" PRIx64, v);
  return buf;
}

// FNV-1a 64 of a file's bytes, streamed.
bake::Error hashFile(const std::string& path, std::uint64_t* hash, std::uint64_t* size) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) return bake::Error::make(bake::ErrorCode::IoError, path + ": cannot open: " + std::strerror(errno));
  std::vector<unsigned char> buf(1 << 20);
  std::uint64_t h = 0xcbf29ce484222325ull, n = 0;
  for (;;) {
    const std::size_t got = std::fread(buf.data(), 1, buf.size(), f);
    h = bake::fnv1a64(buf.data(), got, h);
    n += got;
    if (got < buf.size()) break;
  }
  const bool failed = std::ferror(f) != 0;
  std::fclose(f);
  if (failed) return bake::Error::make(bake::ErrorCode::IoError, path + ": read error");
  *hash = h;
  *size = n;
  return bake::Error::ok();
}

bake::Error readWholeFile(const std::string& path, std::vector<std::uint8_t>* out) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) return bake::Error::make(bake::ErrorCode::IoError, path + ": cannot open: " + std::strerror(errno));
  out->clear();
  std::vector<std::uint8_t> buf(1 << 20);
  for (;;) {
    const std::size_t got = std::fread(buf.data(), 1, buf.size(), f);
    out->insert(out->end(), buf.begin(), buf.begin() + static_cast<std::ptrdiff_t>(got));
    if (got < buf.size()) break;
  }
  const bool failed = std::ferror(f) != 0;
  std::fclose(f);
  if (failed) return bake::Error::make(bake::ErrorCode::IoError, path + ": read error");
  return bake::Error::ok();
}

// The flags that decide the output bytes (the manifest's "flags"; -j, -v, budgets do not).
json outputFlags(const Args& args, const bake::BakeOptions& options) {
  return {{"resolution", args.voxelSize > 0 ? json(nullptr) : json(options.resolution)},
          {"voxel_size", args.voxelSize > 0 ? json(args.voxelSize) : json(nullptr)},
          {"shape", options.shape == bake::BakeOptions::Shape::Slab ? "slab" : "cube"},
          {"format", args.format},
          {"up_axis", args.haveUpAxis ? json(format::upAxisName(args.upAxis)) : json(nullptr)},
          {"max_voxels", options.max_voxels}};
}

// The plan key: the input's bytes, the output flags and the brick level. A brick file records it,
// so that a brick of another input, other flags or another plan is refused.
std::uint64_t planKey(std::uint64_t inputHash, const json& flags, std::uint32_t level) {
  const std::string s = flags.dump() + "/" + std::to_string(level);
  return bake::fnv1a64(s.data(), s.size(), inputHash);
}

void printBrickPlan(const CliProgress& progress, const bake::BrickPlan& plan, bool quiet) {
  (void)progress;
  if (quiet) return;
  cli::info("bricked bake: " + std::to_string(plan.codes.size()) + " bricks of level " + std::to_string(plan.level) +
            " (" + std::to_string(plan.bake.grid.resolution >> plan.level) + "^3 cells each); estimated peak " +
            std::to_string(plan.estimated_peak_bytes >> 20) + " MiB (largest brick " +
            std::to_string(plan.estimated_brick_peak_bytes >> 20) + " MiB, merge " +
            std::to_string(plan.estimated_merge_peak_bytes >> 20) + " MiB); in-core estimate " +
            std::to_string(plan.bake.estimated_peak_bytes >> 20) + " MiB");
}

// A manifest as read back, checked field by field.
struct Manifest {
  std::string path;
  std::filesystem::path dir;
  json j;
  std::string input;
  std::uint64_t inputHash = 0, key = 0;
  json flags;
  bake::GridSpec grid;
  std::array<float, 3> boundsMin{}, boundsMax{};
  std::uint32_t level = 0;
  std::string metadata;
  bake::BakeOptions::Shape shape = bake::BakeOptions::Shape::Slab;
  std::vector<std::uint64_t> codes;
  std::vector<std::uint64_t> triangles;  // per brick, the plan's count
  std::vector<std::string> files;  // resolved against dir
  // The brick triangle files (docs/BAKE.md, "Brick triangle files"), resolved against dir; empty
  // in a manifest written before they existed (its brick jobs import the input).
  std::string sceneFile;
  std::vector<std::string> triangleFiles;
};

// exit code (and the message printed) or -1.
int readManifest(const std::string& path, Manifest* m) {
  std::vector<std::uint8_t> bytes;
  if (bake::Error e = readWholeFile(path, &bytes)) {
    cli::error(e.message);
    return cli::kExitIoError;
  }
  auto bad = [&](const std::string& why) {
    cli::error(path + ": not a valid svo-bake manifest: " + why);
    return cli::kExitInvalidInput;
  };
  json j = json::parse(bytes.begin(), bytes.end(), nullptr, false);
  if (j.is_discarded() || !j.is_object()) return bad("not a JSON object");
  try {
    if (j.value("format", "") != "svo-bake-manifest") return bad("'format' is not \"svo-bake-manifest\"");
    if (j.value("version", 0) != 1) return bad("'version' is not 1");
    m->path = path;
    m->dir = std::filesystem::path(path).parent_path();
    m->input = j.at("input").get<std::string>();
    m->inputHash = std::stoull(j.at("input_hash").get<std::string>(), nullptr, 16);
    m->key = std::stoull(j.at("key").get<std::string>(), nullptr, 16);
    m->flags = j.at("flags");
    const json& g = j.at("grid");
    m->grid.resolution = g.at("resolution").get<std::uint32_t>();
    m->grid.voxel_size = g.at("voxel_size").get<float>();
    for (int a = 0; a < 3; ++a) {
      m->grid.origin[a] = g.at("origin").at(a).get<float>();
      m->boundsMin[a] = j.at("bounds_min").at(a).get<float>();
      m->boundsMax[a] = j.at("bounds_max").at(a).get<float>();
    }
    if (m->grid.resolution == 0 || (m->grid.resolution & (m->grid.resolution - 1)) != 0 ||
        m->grid.resolution > bake::kMaxResolution || !(m->grid.voxel_size > 0)) {
      return bad("bad grid");
    }
    m->level = j.at("brick_level").get<std::uint32_t>();
    if (m->level > bake::kMaxBrickLevel || (1u << m->level) > m->grid.resolution) return bad("bad brick_level");
    m->metadata = j.at("metadata").get<std::string>();
    if (!m->flags.is_object() || !m->flags.value("format", json("")).is_string() ||
        !(m->flags.value("resolution", json(nullptr)).is_null() || m->flags["resolution"].is_number_unsigned()) ||
        !(m->flags.value("voxel_size", json(nullptr)).is_null() || m->flags["voxel_size"].is_number()) ||
        !(m->flags.value("max_voxels", json(nullptr)).is_null() || m->flags["max_voxels"].is_number_unsigned())) {
      return bad("'flags' has a value of the wrong type");
    }
    const std::string shape = m->flags.at("shape").get<std::string>();
    if (shape != "slab" && shape != "cube") return bad("flags.shape is not slab or cube");
    m->shape = shape == "slab" ? bake::BakeOptions::Shape::Slab : bake::BakeOptions::Shape::Cube;
    const json& bricks = j.at("bricks");
    if (!bricks.is_array() || bricks.empty()) return bad("'bricks' is not a non-empty array");
    for (std::size_t i = 0; i < bricks.size(); ++i) {
      const json& b = bricks[i];
      if (b.at("index").get<std::size_t>() != i) return bad("brick " + std::to_string(i) + " has another index");
      const std::uint64_t code = b.at("code").get<std::uint64_t>();
      if (code >= (std::uint64_t{1} << (3 * m->level)) || (!m->codes.empty() && code <= m->codes.back())) {
        return bad("brick " + std::to_string(i) + ": code out of the level or out of order");
      }
      const std::string file = b.at("file").get<std::string>();
      // Only a plain name beside the manifest: a manifest cannot direct writes elsewhere.
      auto plain = [](const std::string& f) { return !f.empty() && f.find('/') == std::string::npos && f != "." && f != ".."; };
      if (!plain(file)) return bad("brick " + std::to_string(i) + ": 'file' must be a plain file name");
      m->codes.push_back(code);
      m->triangles.push_back(b.value("triangles", std::uint64_t{0}));
      m->files.push_back((m->dir / file).string());
      // The triangle files come together: a scene file and one per brick, or none.
      if (j.contains("scene_file") != b.contains("triangles_file")) {
        return bad("brick " + std::to_string(i) + ": 'triangles_file' and 'scene_file' go together");
      }
      if (b.contains("triangles_file")) {
        const std::string tf = b.at("triangles_file").get<std::string>();
        if (!plain(tf) || !b.contains("triangles")) {
          return bad("brick " + std::to_string(i) + ": 'triangles_file' must be a plain file name, with 'triangles'");
        }
        m->triangleFiles.push_back((m->dir / tf).string());
      }
    }
    if (j.contains("scene_file")) {
      const std::string sf = j.at("scene_file").get<std::string>();
      if (sf.empty() || sf.find('/') != std::string::npos || sf == "." || sf == "..") {
        return bad("'scene_file' must be a plain file name");
      }
      m->sceneFile = (m->dir / sf).string();
    }
  } catch (const std::exception& e) {
    return bad(e.what());
  }
  m->j = std::move(j);
  return -1;
}

// BakeOptions from a manifest's flags (and -j from the command line).
bake::BakeOptions optionsFromManifest(const Manifest& m, const Args& args) {
  bake::BakeOptions o;
  const json& f = m.flags;
  if (f.contains("voxel_size") && f["voxel_size"].is_number()) o.voxel_size = f["voxel_size"].get<double>();
  if (f.contains("resolution") && f["resolution"].is_number()) o.resolution = f["resolution"].get<std::uint32_t>();
  if (f.contains("max_voxels") && f["max_voxels"].is_number()) o.max_voxels = f["max_voxels"].get<std::uint64_t>();
  o.shape = m.shape;
  o.threads = static_cast<unsigned>(args.threads);
  o.metadata = m.metadata;
  return o;
}

// INPUT --plan MANIFEST: import, choose the bricks, write the manifest (atomically).
int planMode(const Args& args, CliProgress& progress, bake::BakeOptions options) {
  auto fail = [&](const bake::Error& e, const std::string& file) {
    cli::error(e.message.find(file) == std::string::npos ? file + ": " + e.message : e.message);
    return exitCodeFor(e.code);
  };
  if (format::Error e = format::checkCanCreate(args.plan)) return fail(bake::Error::make(bake::ErrorCode::IoError, e.message), args.plan);
  std::uint64_t inputHash = 0, inputBytes = 0;
  if (bake::Error e = hashFile(args.input, &inputHash, &inputBytes)) return fail(e, args.input);
  const json flags = outputFlags(args, options);
  const std::string stem = std::filesystem::path(args.plan).stem().string();
  std::string dir = std::filesystem::path(args.plan).parent_path().string();
  if (dir.empty()) dir = ".";
  // The triangle files (docs/BAKE.md, "Brick triangle files"): a PLY's faces are streamed from
  // disk (PlyBrickPlanner), every other format is imported whole here.
  bake::Scene scene;
  bake::BrickPlan plan;
  bake::BrickSceneInfo info;
  std::string sceneFile;
  std::vector<std::string> triangleFiles;
  bool streamed = false;
  if (isPly(args)) {
    bake::PlyBrickPlanner ply;
    bake::Error e = ply.open(args.input, &progress);
    if (e.code != bake::ErrorCode::Unsupported) {  // else: a layout the stream does not take, imported whole below
      if (e) return fail(e, args.input);
      if (bake::Error pe = ply.plan(options, static_cast<int>(args.brickLevel), &plan, &progress)) return fail(pe, args.input);
      printBrickPlan(progress, plan, args.quiet);
      info.key = planKey(inputHash, flags, plan.level);
      if (bake::Error we = ply.write(plan, info, dir, stem, &sceneFile, &triangleFiles, &progress,
                                     bake::brickTriangleBufferBytes(options.max_memory))) {
        return fail(we, args.plan);
      }
      scene = ply.summary();
      streamed = true;
    }
  }
  if (!streamed) {
    bake::ImportOptions importOptions;
    importOptions.format = args.format;
    if (bake::Error e = bake::importScene(args.input, importOptions, &scene, &progress)) return fail(e, args.input);
    if (args.brickLevel >= 0) {
      if (bake::Error e = bake::planBricks(options, scene, static_cast<std::uint32_t>(args.brickLevel), &plan)) {
        return fail(e, args.input);
      }
    } else if (bake::Error e = bake::chooseBrickLevel(options, scene, options.max_memory, &plan)) {
      return fail(e, args.input);
    }
    printBrickPlan(progress, plan, args.quiet);
    info.key = planKey(inputHash, flags, plan.level);
    progress.start("triangle files");
    bake::Error we = bake::writeBrickTriangleFiles(scene, plan, info, dir, stem, &sceneFile, &triangleFiles,
                                                   bake::brickTriangleBufferBytes(options.max_memory));
    progress.end();
    if (we) return fail(we, args.plan);
  }
  const std::uint64_t key = info.key;
  // A failure from here on removes the triangle files: no manifest, no files of it.
  auto removeTriangleFiles = [&] {
    std::error_code rc;
    std::filesystem::remove(std::filesystem::path(dir) / sceneFile, rc);
    for (const std::string& f : triangleFiles) std::filesystem::remove(std::filesystem::path(dir) / f, rc);
  };
  json bricks = json::array();
  for (std::size_t i = 0; i < plan.codes.size(); ++i) {
    char name[48];
    std::snprintf(name, sizeof name, ".brick-%05zu.svob", i);
    bricks.push_back({{"index", i},
                      {"code", plan.codes[i]},
                      {"triangles", plan.triangles[i]},
                      {"estimated_voxels", plan.estimated_voxels[i]},
                      {"file", stem + name},
                      {"triangles_file", triangleFiles[i]}});
  }
  std::error_code ec;
  const std::string absInput = std::filesystem::absolute(args.input, ec).lexically_normal().string();
  json m = {{"format", "svo-bake-manifest"},
            {"version", 1},
            {"tool", "svo-bake"},
            {"tool_version", SVO_VERSION_STRING},
            {"input", ec ? args.input : absInput},
            {"input_bytes", inputBytes},
            {"input_hash", hex64(inputHash)},
            {"flags", flags},
            {"key", hex64(key)},
            {"grid", {{"resolution", plan.bake.grid.resolution},
                      {"voxel_size", plan.bake.grid.voxel_size},
                      {"origin", vec3(plan.bake.grid.origin)}}},
            {"bounds_min", vec3(scene.bounds_min)},
            {"bounds_max", vec3(scene.bounds_max)},
            {"brick_level", plan.level},
            {"scene_file", sceneFile},
            {"metadata", bakeMetadata(args, options, plan.bake, scene).dump()},
            {"estimates", {{"leaf_voxels", plan.bake.estimated_voxels},
                           {"in_core_peak_memory_bytes", plan.bake.estimated_peak_bytes},
                           {"brick_peak_memory_bytes", plan.estimated_brick_peak_bytes},
                           {"merge_peak_memory_bytes", plan.estimated_merge_peak_bytes}}},
            {"bricks", bricks}};
  const std::string text = m.dump(2) + "\n";
  if (format::Error e = format::writeFileAtomic(args.plan, text.data(), text.size())) {
    removeTriangleFiles();
    return fail(bake::Error::make(bake::ErrorCode::IoError, e.message), args.plan);
  }
  if (!args.quiet) {
    cli::info(args.plan + ": " + std::to_string(plan.codes.size()) + " bricks, their triangles in " + sceneFile + " and " +
              (triangleFiles.empty() ? std::string() : triangleFiles.front()) + " ..." +
              (streamed ? " (faces streamed from the file)" : ""));
  }
  return cli::kExitOk;
}

// --brick K --manifest F: bake brick K into the file the manifest names for it (atomically).
int brickMode(const Args& args, CliProgress& progress) {
  Manifest m;
  if (int rc = readManifest(args.manifest, &m); rc >= 0) return rc;
  if (args.brick >= static_cast<long long>(m.codes.size())) {
    return cli::usageError("--brick " + std::to_string(args.brick) + ": " + args.manifest + " has bricks 0.." +
                           std::to_string(m.codes.size() - 1));
  }
  const std::size_t k = static_cast<std::size_t>(args.brick);
  auto fail = [&](const bake::Error& e, const std::string& file) {
    std::string msg = e.message.find(file) == std::string::npos ? file + ": " + e.message : e.message;
    if (e.code == bake::ErrorCode::Cancelled) msg = file + ": interrupted; no brick file written";
    cli::error(msg);
    return exitCodeFor(e.code);
  };
  if (format::Error e = format::checkCanCreate(m.files[k])) return fail(bake::Error::make(bake::ErrorCode::IoError, e.message), m.files[k]);
  const bake::BakeOptions options = optionsFromManifest(m, args);
  bake::Scene scene;
  if (!m.sceneFile.empty()) {
    // The brick's own triangles (docs/BAKE.md, "Brick triangle files"): the input is not opened.
    const std::string& tf = m.triangleFiles[k];
    std::vector<std::uint8_t> sceneBytes, triBytes;
    for (const auto& [file, bytes] : {std::pair<const std::string*, std::vector<std::uint8_t>*>{&m.sceneFile, &sceneBytes},
                                      {&tf, &triBytes}}) {
      if (bake::Error e = readWholeFile(*file, bytes)) {
        cli::error(*file + ": brick " + std::to_string(k) + "'s " + (file == &tf ? "triangle" : "scene") +
                   " file is missing or unreadable (" + e.message + "); plan again with svo-bake " + m.input +
                   " --plan " + args.manifest);
        return cli::kExitIoError;
      }
    }
    bake::BrickTriangleExpect expect;
    expect.key = m.key;
    expect.index = static_cast<std::uint32_t>(k);
    expect.level = m.level;
    expect.code = m.codes[k];
    expect.triangles = m.triangles[k];
    if (bake::Error e = bake::loadBrickScene(sceneBytes.data(), sceneBytes.size(), triBytes.data(), triBytes.size(),
                                             expect, &scene)) {
      const bool sceneSide = e.message.rfind("scene file: ", 0) == 0;
      cli::error((sceneSide ? m.sceneFile : tf) + ": not a valid brick " + (sceneSide ? "scene" : "triangle") +
                 " file of " + args.manifest + ": " + e.message.substr(e.message.find(": ") + 2) +
                 "; plan again with svo-bake " + m.input + " --plan " + args.manifest);
      return cli::kExitInvalidInput;
    }
    scene.bounds_min = m.boundsMin;
    scene.bounds_max = m.boundsMax;
  } else {
    // A manifest without triangle files (written before they existed): import the whole input.
    std::uint64_t inputHash = 0, inputBytes = 0;
    if (bake::Error e = hashFile(m.input, &inputHash, &inputBytes)) return fail(e, m.input);
    if (inputHash != m.inputHash) {
      return fail(bake::Error::make(bake::ErrorCode::InvalidInput,
                                    "the input changed since the plan (hash " + hex64(inputHash) + ", " + args.manifest +
                                        " has " + hex64(m.inputHash) + "); plan again"),
                  m.input);
    }
    bake::ImportOptions importOptions;
    importOptions.format = m.flags.value("format", "");
    if (bake::Error e = bake::importScene(m.input, importOptions, &scene, &progress)) return fail(e, m.input);
    bake::BakeOptions po = options;
    po.max_memory = 0;
    bake::BakePlan plan;
    if (bake::Error e = bake::planBake(po, scene, &plan)) return fail(e, m.input);
    if (plan.grid.resolution != m.grid.resolution || plan.grid.voxel_size != m.grid.voxel_size ||
        plan.grid.origin != m.grid.origin) {
      return fail(bake::Error::make(bake::ErrorCode::InvalidInput,
                                    "the input and flags do not give the grid of " + args.manifest),
                  m.input);
    }
  }
  if (!args.quiet) {
    cli::info("brick " + std::to_string(k) + "/" + std::to_string(m.codes.size()) + " (level " +
              std::to_string(m.level) + ", code " + std::to_string(m.codes[k]) + ")");
  }
  bake::BrickResult r;
  if (bake::Error e = bake::bakeBrick(options, scene, m.grid, m.level, m.codes[k], &r, &progress)) {
    return fail(e, m.sceneFile.empty() ? m.input : m.triangleFiles[k]);
  }
  std::vector<std::uint8_t> bytes;
  if (bake::Error e = bake::serializeBrick(r, m.key, static_cast<std::uint32_t>(k), &bytes)) return fail(e, m.files[k]);
  if (cli::interruptFlag().load()) return fail(bake::Error::make(bake::ErrorCode::Cancelled, "interrupted"), m.files[k]);
  if (format::Error e = format::writeFileAtomic(m.files[k], bytes.data(), bytes.size())) {
    return fail(bake::Error::make(bake::ErrorCode::IoError, e.message), m.files[k]);
  }
  if (!args.quiet) cli::info(m.files[k] + ": " + std::to_string(r.leaf_voxels) + " leaf voxels");
  return cli::kExitOk;
}

// Reads and checks one brick file of a plan (indexed, not loaded: the streaming merge reads it
// again level by level): exit code (message printed) or -1.
int loadBrick(const std::string& file, std::uint64_t key, std::size_t index, std::uint64_t code,
              const std::string& manifest, bake::BrickFileIndex* out) {
  std::uint64_t fileKey = 0;
  std::uint32_t fileIndex = 0;
  if (bake::Error e = bake::indexBrickFile(file, out, &fileKey, &fileIndex)) {
    if (e.code == bake::ErrorCode::IoError) {
      cli::error(file + ": brick " + std::to_string(index) + " is missing or unreadable (" + e.message +
                 "); bake it with svo-bake --brick " + std::to_string(index) + " --manifest " + manifest);
      return cli::kExitIoError;
    }
    cli::error(file + ": " + e.message + "; bake it again with svo-bake --brick " + std::to_string(index) +
               " --manifest " + manifest);
    return cli::kExitInvalidInput;
  }
  if (fileKey != key) {
    cli::error(file + ": the brick belongs to another plan (key " + hex64(fileKey) + ", " + manifest + " has " +
               hex64(key) + ": another input, other flags or another brick level)");
    return cli::kExitInvalidInput;
  }
  if (fileIndex != index || out->info.code != code) {
    cli::error(file + ": the file holds brick " + std::to_string(fileIndex) + " (code " + std::to_string(out->info.code) +
               "), not brick " + std::to_string(index) + " of " + manifest);
    return cli::kExitInvalidInput;
  }
  return -1;
}

// A streaming merge's failure: the message (naming the file) and the exit code.
int mergeFailed(const bake::Error& e, const std::string& output, const std::string& manifest) {
  std::string msg = e.message;
  if (e.code == bake::ErrorCode::Cancelled) msg = output + ": interrupted; no output written";
  else if (msg.find(output) == std::string::npos && msg.find(".svob") == std::string::npos) msg = manifest + ": " + msg;
  cli::error(msg);
  return exitCodeFor(e.code);
}

// --merge F -o OUT.svo: every brick file checked and merged; the output written atomically.
int mergeMode(const Args& args, CliProgress& progress) {
  Manifest m;
  if (int rc = readManifest(args.merge, &m); rc >= 0) return rc;
  if (format::Error e = format::checkCanCreate(args.output)) {
    cli::error(e.message);
    return cli::kExitIoError;
  }
  bake::MergeSpec spec;
  spec.grid = m.grid;
  spec.level = m.level;
  spec.bounds_min = m.boundsMin;
  spec.bounds_max = m.boundsMax;
  spec.shape = m.shape;
  spec.metadata = m.metadata;
  // Pass 1: every brick file checked and indexed; pass 2 (write) streams the output from them.
  bake::StreamingMerge merger(spec);
  progress.start("merge");
  for (std::size_t i = 0; i < m.codes.size(); ++i) {
    if (!progress.poll(static_cast<float>(i) / static_cast<float>(m.codes.size()))) {
      progress.end();
      cli::error(args.output + ": interrupted; no output written");
      return cli::kExitInterrupted;
    }
    bake::BrickFileIndex x;
    if (int rc = loadBrick(m.files[i], m.key, i, m.codes[i], args.merge, &x); rc >= 0) {
      progress.end();
      return rc;
    }
    if (bake::Error e = merger.add(m.files[i], std::move(x))) {
      progress.end();
      cli::error(m.files[i] + ": " + e.message);
      return e.code == bake::ErrorCode::OverBudget ? cli::kExitRuntimeError : cli::kExitInvalidInput;
    }
  }
  progress.end();
  bake::BakeStats stats;
  format::StagedFiles staged;
  std::uint64_t fileBytes = 0;
  if (bake::Error e = merger.write(args.output, &staged, &stats, &progress, &fileBytes)) {
    return mergeFailed(e, args.output, args.merge);
  }
  if (cli::interruptFlag().load()) {
    staged.discard();
    cli::error(args.output + ": interrupted; no output written");
    return cli::kExitInterrupted;
  }
  if (format::Error e = staged.commit()) {
    cli::error(e.message);
    return cli::kExitIoError;
  }
  if (!args.quiet) {
    cli::info(args.output + ": " + std::to_string(stats.leaf_voxels) + " leaf voxels, " +
              std::to_string(stats.total_nodes) + " nodes, " + std::to_string(fileBytes) + " bytes, from " +
              std::to_string(m.codes.size()) + " bricks");
  }
  return cli::kExitOk;
}

}  // namespace

int main(int argc, char** argv) {
  cli::init("svo-bake");
  Args args;
  if (int rc = parseArgs(argc, argv, &args); rc >= 0) return rc;
  cli::installSignalHandlers();
  const auto t0 = std::chrono::steady_clock::now();

  CliProgress progress(args.quiet, args.verbose, cli::stderrIsTerminal());
  progress.setCancelFlag(&cli::interruptFlag());

  bake::BakeOptions options;
  options.resolution = args.resolution > 0 ? static_cast<std::uint32_t>(args.resolution)
                                           : bake::kDefaultResolution;
  options.voxel_size = args.voxelSize;
  options.threads = static_cast<unsigned>(args.threads);
  options.max_voxels = args.maxVoxels;
  options.max_memory = args.maxMemory > 0 ? args.maxMemory : cli::physicalMemory();
  options.shape = args.shape;
  const bool slabs = args.shape == bake::BakeOptions::Shape::Slab;

  if (args.brick >= 0) return brickMode(args, progress);
  if (!args.merge.empty()) return mergeMode(args, progress);
  if (!args.plan.empty()) return planMode(args, progress, options);
  if (!args.sceneOut.empty()) return bakeScene(args, progress, options, t0);

  json report = reportHead(args, options, args.output);

  bake::Scene scene;
  bake::BakeStats stats;
  // The report as written: timings and warnings up to now added.
  auto reportText = [&]() -> std::string {
    report["timings_seconds"] = {
        {"import", progress.seconds("import")},
        {"voxelize", stats.seconds_voxelize},
        {"levels", stats.seconds_levels},
        {"redundant_nodes", stats.seconds_redundant},
        {"shape", stats.seconds_shape},
        {"write", progress.seconds("write")},
        {"total", std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()}};
    report["cpu_seconds"] = cpuSecondsJson(progress);
    report["peak_memory_bytes"] = cli::peakRssBytes();
    json warnings = json::array();
    for (const auto& w : progress.warnings()) warnings.push_back(w);
    for (const auto& w : stats.warnings) {
      if (std::find(progress.warnings().begin(), progress.warnings().end(), w) ==
          progress.warnings().end()) {
        warnings.push_back(w);
      }
    }
    for (const auto& w : scene.warnings) {
      if (std::find(warnings.begin(), warnings.end(), json(w)) == warnings.end()) warnings.push_back(w);
    }
    report["warnings"] = warnings;
    return report.dump(2) + "\n";
  };
  // The report of a failed run (the output is not written then).
  auto writeReport = [&]() -> bool {
    if (args.report.empty()) return true;
    const std::string text = reportText();
    format::Error e = format::writeFileAtomic(args.report, text.data(), text.size());
    if (e) {
      cli::error(args.report + ": cannot write the report: " + e.message);
      return false;
    }
    return true;
  };
  auto fail = [&](const bake::Error& e, const std::string& file) -> int {
    std::string msg = e.message;
    if (msg.find(file) == std::string::npos) msg = file + ": " + msg;
    if (e.code == bake::ErrorCode::Cancelled) msg = file + ": interrupted; no output written";
    cli::error(msg);
    report["status"] = "error";
    report["error"] = {{"code", codeName(e.code)}, {"exit_code", exitCodeFor(e.code)}, {"message", msg}};
    writeReport();
    return exitCodeFor(e.code);
  };

  // ---- can the outputs be created? Checked before any work, so that a bake of minutes does not
  // end in "cannot write". The report first: it cannot record its own failure.
  if (!args.report.empty()) {
    if (format::Error e = format::checkCanCreate(args.report)) {
      cli::error(e.message + " (the report)");
      return cli::kExitIoError;
    }
  }
  if (format::Error e = format::checkCanCreate(args.output)) {
    return fail(bake::Error::make(bake::ErrorCode::IoError, e.message), args.output);
  }

  // ---- import ----
  // A bake with a memory bound (--max-memory, --resume) of a PLY streams the faces from disk
  // (docs/BAKE.md, "Bricked bake"): the whole plan first, and the mesh is imported only when the
  // in-core bake fits; otherwise its bricks are planned and their triangle files written from
  // the stream. Every other input is imported whole (a bricked bake frees it once its triangle
  // files are written).
  bake::PlyBrickPlanner ply;
  bool streamed = false;
  bake::BakePlan plan;
  bake::BakeOptions unbounded = options;
  unbounded.max_memory = 0;
  if ((args.maxMemoryGiven || !args.resume.empty()) && isPly(args)) {
    bake::Error e = ply.open(args.input, &progress);
    if (e.code != bake::ErrorCode::Unsupported) {  // else: a layout the stream does not take, imported whole
      if (e) return fail(e, args.input);
      if (bake::Error pe = ply.wholePlan(unbounded, &plan)) {
        report["estimates"] = {{"leaf_voxels", plan.estimated_voxels}, {"peak_memory_bytes", plan.estimated_peak_bytes}};
        return fail(pe, args.input);
      }
      streamed = plan.estimated_peak_bytes > options.max_memory || !args.resume.empty();
      if (!streamed) ply.close();
    }
  }
  bake::ImportOptions importOptions;
  importOptions.format = args.format;
  if (streamed) {
    scene = ply.summary();
  } else if (bake::Error e = bake::importScene(args.input, importOptions, &scene, &progress)) {
    return fail(e, args.input);
  }
  report["input_stats"] = {
      {"triangles", scene.stats.triangles},
      {"degenerate_triangles", scene.stats.degenerate_triangles},
      {"scene_nodes", scene.stats.scene_nodes},
      {"meshes", scene.stats.meshes},
      {"parts", scene.parts.size()},
      {"materials", scene.materials.size()},
      {"textures", scene.stats.textures},
      {"bounds_min", vec3(scene.bounds_min)},
      {"bounds_max", vec3(scene.bounds_max)}};
  progress.detail(std::to_string(scene.stats.triangles) + " triangles in " +
                  std::to_string(scene.parts.size()) + " parts, " +
                  std::to_string(scene.stats.textures) + " textures");

  // ---- metadata: reproducible (no paths, no timestamps, no thread count) ----
  // Over --max-memory (or with --resume): in bricks (docs/BAKE.md, "Bricked bake").
  if (!streamed) {
    if (bake::Error e = bake::planBake(unbounded, scene, &plan)) {
      report["estimates"] = {{"leaf_voxels", plan.estimated_voxels},
                             {"peak_memory_bytes", plan.estimated_peak_bytes}};
      return fail(e, args.input);
    }
  }
  const bool bricked = plan.estimated_peak_bytes > options.max_memory || !args.resume.empty();
  bake::BrickPlan brickPlan;
  if (bricked) {
    if (bake::Error e = streamed ? ply.plan(options, -1, &brickPlan, &progress)
                                 : bake::chooseBrickLevel(options, scene, options.max_memory, &brickPlan)) {
      report["estimates"] = {{"leaf_voxels", plan.estimated_voxels},
                             {"peak_memory_bytes", plan.estimated_peak_bytes}};
      return fail(e, args.input);
    }
  }
  report["input_stats"]["surface_area"] = plan.surface_area;
  report["estimates"] = {{"leaf_voxels", plan.estimated_voxels},
                         {"peak_memory_bytes", plan.estimated_peak_bytes}};
  // Before any voxelization work, on every run but --quiet ones.
  if (!args.quiet) {
    cli::info("grid " + std::to_string(plan.grid.resolution) + "^3, voxel size " +
              std::to_string(plan.grid.voxel_size) + "; estimated " + std::to_string(plan.estimated_voxels) +
              " leaf voxels, peak memory about " + std::to_string(plan.estimated_peak_bytes >> 20) + " MiB");
  }
  options.metadata = bakeMetadata(args, options, plan, scene).dump();

  // ---- voxelize, levels, redundant nodes ----
  // The bricked bake writes the output itself (streaming merge) into `staged`.
  format::Tree tree;
  format::StagedFiles staged;
  std::uint64_t fileBytes = 0;
  std::vector<format::SectionEntry> streamedSections;
  if (bricked) {
    printBrickPlan(progress, brickPlan, args.quiet);
    report["bricks"] = {{"level", brickPlan.level},
                        {"count", brickPlan.codes.size()},
                        {"estimated_peak_memory_bytes", brickPlan.estimated_peak_bytes}};
    // Logic in libsvo (bakeBrickedInProcess): the triangle files, each brick from its own, the
    // streaming merge; here only the key (--resume names and checks its files by it).
    bake::BrickedBakeSettings settings;
    settings.output = args.output;
    settings.resume_dir = args.resume;
    if (!args.resume.empty()) {
      std::uint64_t inputHash = 0, inputBytes = 0;
      if (bake::Error e = hashFile(args.input, &inputHash, &inputBytes)) return fail(e, args.input);
      settings.key = planKey(inputHash, outputFlags(args, options), brickPlan.level);
    }
    if (!args.quiet) settings.info = [](const std::string& line) { cli::info(line); };
    bake::BrickedBakeSource source;
    if (streamed) {
      source.ply = &ply;
    } else {
      source.scene = &scene;
    }
    if (bake::Error e = bake::bakeBrickedInProcess(options, brickPlan, source, settings, &staged, &stats, &fileBytes,
                                                   &streamedSections, &progress)) {
      return fail(e, e.code == bake::ErrorCode::IoError && e.message.find(args.output) != std::string::npos
                         ? args.output
                         : args.input);
    }
  } else if (bake::Error e = bake::bake(options, scene, &tree, &stats, &progress)) {
    return fail(e, args.input);
  }
  // The scene is no longer needed: free it before writing.
  {
    std::vector<std::string> keep = scene.warnings;
    bake::ImportStats ist = scene.stats;
    scene = bake::Scene{};
    scene.warnings = std::move(keep);
    scene.stats = ist;
  }
  addBakeSections(&report, plan, stats, slabs);
  std::uint64_t disagreements = 0, clustered = 0;
  for (std::size_t l = 0; l < stats.levels.size(); ++l) {
    const bake::LevelCount& lc = stats.levels[l];
    progress.detail("level " + std::to_string(l) + ": " + std::to_string(lc.nodes) + " nodes, " +
                    std::to_string(lc.redundant) + " redundant, " +
                    std::to_string(lc.normal_disagreements) + " with opposite child normals (" +
                    std::to_string(lc.normal_clustered) + " took one side's)");
    disagreements += lc.normal_disagreements;
    clustered += lc.normal_clustered;
  }

  // ---- write: the output and the report staged, then renamed into place together ----
  if (cli::interruptFlag().load()) {
    return fail(bake::Error::make(bake::ErrorCode::Cancelled, "interrupted"), args.input);
  }
  auto writeFailed = [&](const format::Error& we) -> int {
    const std::string msg =
        we.message.find(args.output) == std::string::npos &&
                (args.report.empty() || we.message.find(args.report) == std::string::npos)
            ? args.output + ": " + we.message
            : we.message;
    cli::error(msg);
    report["status"] = "error";
    report["error"] = {{"code", "io-error"}, {"exit_code", cli::kExitIoError}, {"message", msg}};
    // The failure is recorded in the report unless it is the report that cannot be written.
    if (!args.report.empty() && msg.rfind(args.report + ": ", 0) != 0) writeReport();
    return cli::kExitIoError;
  };
  std::vector<std::uint8_t> bytes;
  if (!bricked) {  // the bricked bake's output is staged already
    progress.start("write");
    format::Error we = format::serialize(tree, &bytes);
    tree = format::Tree{};
    if (!we) we = staged.add(args.output, bytes.data(), bytes.size());
    progress.end();
    if (we) return writeFailed(we);
    fileBytes = bytes.size();
  }
  json file = {{"bytes", fileBytes},
               {"bytes_per_leaf_voxel",
                stats.leaf_voxels ? static_cast<double>(fileBytes) / static_cast<double>(stats.leaf_voxels) : 0.0}};
  if (!args.report.empty()) {
    format::View view;
    bool have = bricked;
    format::ByteBreakdown b;
    if (bricked) {
      b = format::byteBreakdown(streamedSections, fileBytes);
    } else if (!format::View::parse(bytes.data(), bytes.size(), &view)) {
      b = format::byteBreakdown(view);
      have = true;
    }
    if (have) {
      file["breakdown"] = {{"header", b.header},         {"structure", b.structure},
                           {"attributes", b.attributes}, {"directions", b.directions},
                           {"shape", b.shape},           {"metadata", b.metadata},
                           {"padding", b.padding}};
    }
  }
  report["file"] = file;
  report["status"] = "ok";
  std::string reportBytes;
  if (!args.report.empty()) {
    reportBytes = reportText();
    if (format::Error e = staged.add(args.report, reportBytes.data(), reportBytes.size(), /*rename_first=*/true)) {
      return writeFailed(e);
    }
  }
  if (cli::interruptFlag().load()) {  // nothing is in place yet: the staged files are removed
    staged.discard();
    return fail(bake::Error::make(bake::ErrorCode::Cancelled, "interrupted"), args.input);
  }
  // The report is renamed first, then the output: if the output's rename fails (its directory
  // removed or made read-only meanwhile), the report in place is rewritten with the error, so a
  // report saying "ok" never lands without its output.
  if (format::Error e = staged.commit()) return writeFailed(e);
  if (cli::interruptFlag().load()) {
    // Interrupted during the renames: the complete files are in place (and the previous ones they
    // replaced are gone), so removing them now would lose both. Keep them.
    progress.warn(args.output + ": interrupted during the write; the complete output was kept");
  }
  if (!args.quiet) {
    cli::info(args.output + ": " + std::to_string(stats.leaf_voxels) + " leaf voxels, " +
              std::to_string(stats.total_nodes) + " nodes, " + std::to_string(fileBytes) +
              " bytes (" +
              std::to_string(stats.leaf_voxels ? static_cast<double>(fileBytes) / static_cast<double>(stats.leaf_voxels) : 0.0) +
              " bytes per leaf voxel); " + std::to_string(disagreements) +
              " nodes with opposite child normals, " + std::to_string(clustered) +
              " took one side's normal");
  }
  return cli::kExitOk;
}
