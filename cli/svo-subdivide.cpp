// svo-subdivide: a triangle mesh refined by uniform Loop subdivision (OpenMesh) to a binary PLY,
// for large benchmark inputs made from real models (scripts/make-subdivided). A thin command
// over libsvo's import, subdivideLoop and writeMeshPly (svo/bake/subdivide.h).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <string>
#include <vector>

#include "cli_common.h"
#include "svo/bake/import.h"
#include "svo/bake/subdivide.h"
#include "svo/format/format.h"
#include "svo/runtime/version.h"

namespace {

using namespace svo;

const char* kUsage =
    "Usage: svo-subdivide INPUT -o OUTPUT.ply (--min-triangles N | --steps K) [options]\n"
    "Refines a triangle mesh (.obj .ply .off .stl .gltf .glb) by uniform Loop subdivision\n"
    "(OpenMesh) and writes it as a binary little-endian PLY (float x y z, uchar red green blue when\n"
    "the input has vertex or material colours; int triangle indices). Each step makes every\n"
    "triangle four. Vertices at equal positions are welded first; faces that cannot join a\n"
    "manifold mesh are left out with a warning. The same input gives the same bytes.\n"
    "\n"
    "Options:\n"
    "  -o, --output FILE      output .ply file (written atomically; required)\n"
    "  --min-triangles N      the fewest steps giving at least N triangles (N >= 1)\n"
    "  --steps K              exactly K steps, 0..16 (not with --min-triangles)\n"
    "  --max-triangles N      refuse, before subdividing, a result of more than N triangles\n"
    "                         (default 134217728, what svo-bake imports; at most 2^32)\n"
    "  --max-memory BYTES     refuse when the estimated peak memory of the subdivision and the\n"
    "                         write exceeds BYTES (the loaded libraries, about 120 MiB, come on\n"
    "                         top); suffixes K, M, G (powers of 1024); default: physical memory\n"
    "  --format F             read INPUT as F whatever its extension: gltf, glb, obj, ply, off, stl\n"
    "  -v, --verbose          the mesh's statistics (welded, dropped, boundary edges, Euler\n"
    "                         characteristic, memory estimate and peak) on stderr\n"
    "  --quiet                nothing on stderr but errors\n"
    "  -h, --help             this text\n"
    "  --version              the tool version\n"
    "\n"
    "Textures are not sampled and normals are not kept (svo-bake computes them). PLY records no\n"
    "up axis: bake a subdivided STL (z up) with svo-bake --up-axis +z.\n"
    "\n"
    "Exit codes: 0 ok, 1 bad arguments, 2 I/O error, 3 invalid input file (malformed, or no face\n"
    "left to subdivide), 4 runtime error (over --max-triangles or --max-memory), 5 unsupported\n"
    "input, 6 interrupted (no output written).\n";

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

// The file name for the PLY comment: printable ASCII only (the header is ASCII lines).
std::string commentName(const std::string& p) {
  const auto s = p.find_last_of('/');
  std::string name = s == std::string::npos ? p : p.substr(s + 1);
  for (char& c : name)
    if (c < 0x20 || c > 0x7E) c = '_';
  return name;
}

// Cancellation only: the stages are short enough for a line each at the end.
class Interruptible : public bake::Progress {
 public:
  explicit Interruptible(bool quiet) : quiet_(quiet) {}
  void warn(const std::string& message) override {
    if (!quiet_) cli::warning(message);
  }

 private:
  bool quiet_;
};

struct Args {
  std::string input, output, format;
  long long minTriangles = 0;  // 0: not given
  long long steps = -1;        // -1: not given
  long long maxTriangles = static_cast<long long>(bake::kSubdivideDefaultMaxTriangles);
  std::uint64_t maxMemory = 0;  // 0: not given
  bool verbose = false, quiet = false;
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
      std::printf("svo-subdivide %s\n", SVO_VERSION_STRING);
      return cli::kExitOk;
    } else if (arg == "-o" || arg == "--output") {
      if (!next(&v) || v.empty()) return cli::usageError("-o needs a file name");
      a->output = v;
    } else if (arg == "--min-triangles") {
      if (!next(&v) || !cli::parseInt(v, 1, 1ll << 62, &a->minTriangles)) {
        return cli::usageError("--min-triangles '" + v + "' is not a positive integer");
      }
    } else if (arg == "--steps") {
      if (!next(&v) || !cli::parseInt(v, 0, 16, &a->steps)) {
        return cli::usageError("--steps '" + v + "' is not an integer between 0 and 16");
      }
    } else if (arg == "--max-triangles") {
      if (!next(&v) || !cli::parseInt(v, 1, 1ll << 32, &a->maxTriangles)) {
        return cli::usageError("--max-triangles '" + v + "' is not an integer between 1 and 4294967296");
      }
    } else if (arg == "--max-memory") {
      if (!next(&v) || !cli::parseBytes(v, &a->maxMemory)) {
        return cli::usageError("--max-memory '" + v + "' is not a positive byte count (optionally with K, M, G or T)");
      }
    } else if (arg == "--format") {
      if (!next(&v)) return cli::usageError("--format needs a value");
      const auto& formats = bake::supportedImportFormats();
      if (std::find(formats.begin(), formats.end(), v) == formats.end()) {
        return cli::usageError("--format '" + v + "' is not one of gltf, glb, obj, ply, off, stl");
      }
      a->format = v;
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
  if (positional.size() != 1) {
    return cli::usageError(positional.empty() ? "no input file given" : "more than one input file given");
  }
  a->input = positional[0];
  if (a->output.empty()) return cli::usageError("no output file given (-o OUTPUT.ply)");
  if (a->output == a->input) return cli::usageError("the output file would overwrite the input");
  if ((a->minTriangles > 0) == (a->steps >= 0)) {
    return cli::usageError("give exactly one of --min-triangles N and --steps K");
  }
  if (a->minTriangles > a->maxTriangles) {
    return cli::usageError("--min-triangles " + std::to_string(a->minTriangles) + " exceeds --max-triangles " +
                           std::to_string(a->maxTriangles));
  }
  if (a->verbose && a->quiet) return cli::usageError("-v and --quiet are mutually exclusive");
  return -1;
}

}  // namespace

int main(int argc, char** argv) {
  cli::init("svo-subdivide");
  Args args;
  if (int rc = parseArgs(argc, argv, &args); rc >= 0) return rc;
  cli::installSignalHandlers();
  const auto t0 = std::chrono::steady_clock::now();
  Interruptible progress(args.quiet);
  progress.setCancelFlag(&cli::interruptFlag());
  auto fail = [&](const bake::Error& e, const std::string& file) -> int {
    std::string msg = e.message;
    if (msg.find(file) == std::string::npos) msg = file + ": " + msg;
    if (e.code == bake::ErrorCode::Cancelled) msg = file + ": interrupted; no output written";
    cli::error(msg);
    return exitCodeFor(e.code);
  };
  // Before any work, so that minutes of subdivision do not end in "cannot write".
  if (format::Error e = format::checkCanCreate(args.output)) {
    return fail(bake::Error::make(bake::ErrorCode::IoError, e.message), args.output);
  }

  bake::ImportOptions importOptions;
  importOptions.format = args.format;
  bake::TriangleMesh input;
  std::uint64_t inputTriangles = 0;
  {
    bake::Scene scene;
    if (bake::Error e = bake::importScene(args.input, importOptions, &scene, &progress)) return fail(e, args.input);
    std::vector<std::string> warnings;
    input = bake::flattenScene(scene, &warnings);
    inputTriangles = scene.stats.triangles;
    for (const auto& w : warnings) progress.warn(args.input + ": " + w);
  }

  bake::SubdivideOptions options;
  options.min_triangles = static_cast<std::uint64_t>(args.minTriangles);
  options.steps = static_cast<int>(args.steps);
  options.max_triangles = static_cast<std::uint64_t>(args.maxTriangles);
  options.max_memory = args.maxMemory > 0 ? args.maxMemory : cli::physicalMemory();
  bake::TriangleMesh output;
  bake::SubdivideStats stats;
  const bake::Error se = bake::subdivideLoop(args.input, input, options, &output, &stats, &progress);
  for (const auto& w : stats.warnings) progress.warn(w);
  if (se) return fail(se, args.input);
  input = bake::TriangleMesh{};
  if (cli::interruptFlag().load()) {
    return fail(bake::Error::make(bake::ErrorCode::Cancelled, "interrupted"), args.input);
  }

  // No path, time or thread count in the file: the same input gives the same bytes anywhere.
  const std::string comment = "made by svo-subdivide " + std::string(SVO_VERSION_STRING) + " from " +
                              commentName(args.input) + " (" + std::to_string(inputTriangles) + " triangles), " +
                              std::to_string(stats.steps) + (stats.steps == 1 ? " Loop step" : " Loop steps");
  if (bake::Error e = bake::writeMeshPly(output, args.output, comment)) {
    return fail(e, args.output);
  }
  if (args.verbose) {
    cli::info(args.input + ": " + std::to_string(stats.input_vertices) + " vertices, " +
              std::to_string(stats.input_triangles) + " triangles; " + std::to_string(stats.welded_vertices) +
              " vertices welded, " + std::to_string(stats.dropped_faces) + " faces dropped, " +
              std::to_string(stats.flipped_faces) + " turned over, " + std::to_string(stats.split_vertices) +
              " non-manifold vertices split, " + std::to_string(stats.dropped_vertices) + " unused vertices dropped");
    cli::info(args.input + ": subdivided " + std::to_string(stats.components) + " components, " +
              std::to_string(stats.boundary_edges) + " boundary edges, Euler characteristic " +
              std::to_string(stats.euler_characteristic) + ", largest valence " + std::to_string(stats.max_valence));
    cli::info("estimated peak " + std::to_string(stats.estimated_peak_bytes >> 20) + " MiB, measured " +
              std::to_string(cli::peakRssBytes() >> 20) + " MiB (peak RSS)");
  }
  if (!args.quiet) {
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    char secs[32];
    std::snprintf(secs, sizeof secs, "%.2f", s);
    cli::info(args.output + ": " + std::to_string(output.triangles.size()) + " triangles, " +
              std::to_string(output.positions.size()) + " vertices" + (output.colors.empty() ? "" : ", coloured") +
              " (" + std::to_string(stats.steps) + (stats.steps == 1 ? " Loop step" : " Loop steps") + ") in " + secs + " s");
  }
  return cli::kExitOk;
}
