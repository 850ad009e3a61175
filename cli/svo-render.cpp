// svo-render: renders a .svo file with the runtime's CPU ray tracer at a fractional LOD, as one
// image or as a sequence (lambda sweep, dolly or orbit). Thin: camera paths, argument checks and
// image files live here; everything else is svo::runtime. Outputs are all or nothing: every file
// of the run goes to a temporary beside its destination and all are renamed into place at the end
// (cli::StagedOutputs).
#include "cli_common.h"
#include "cli_write.h"
#include "svo/format/format.h"
#include "svo/runtime/camera_path.h"
#include "svo/runtime/cpu_renderer.h"
#include "svo/runtime/lod.h"
#include "svo/runtime/scene.h"
#include "svo/runtime/scene_file.h"
#include "svo/runtime/scene_lod.h"
#include "svo/runtime/supersample.h"
#ifdef SVO_HAVE_GL
#include "svo/runtime/gl/gl_renderer.h"
#include "svo/runtime/gl/gl_scene_renderer.h"
#endif

#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>
#include <string>
#include <utility>
#include <vector>
#include <unistd.h>

namespace {

using namespace svo;
using runtime::Camera;
using runtime::Frame;


void printHelp() {
  std::printf(
      "Usage: svo-render FILE -o OUT.png [options]\n"
      "       svo-render --scene SCENE.json -o OUT.png [options]\n"
      "Renders a .svo file, or a scene of instances (formats/FORMAT.md, \"Scene files\"), with\n"
      "continuous LOD (the CPU ray tracer).\n\n"
      "Camera (world units). Default: the three-quarter view, from 45 degrees to the right of the\n"
      "object's front and 30 degrees above, framed so that the projected bounds fill 90%% of the\n"
      "image's limiting axis (docs/RUNTIME.md, \"Default camera\"). The up axis is the one svo-bake\n"
      "recorded (glTF +y, STL +z, OBJ/PLY/OFF +y, or svo-bake --up-axis); +y for files without one.\n"
      "%s"
      "Lighting (the same in the CPU and GL backends and svo-reference):\n"
      "%s"
      "Level of detail:\n"
      "  --lod LAMBDA            fractional level 0..finest (default: finest)\n"
      "  --transition MODE       paper (default) | center | discrete | cross-fade\n"
      "  --rounding MODE         discrete level: nearest (default, round half up) | floor\n"
      "  --shrink CURVE          redundant-node scale: area (default, s = sqrt(1-w)) | linear (s = 1-w)\n"
      "  --shape SHAPE           redundant box under paper: clustered (default) | uniform | along-fade\n"
      "  --voxel-shape S         drawn node: auto (default: the file's slabs where it has them,\n"
      "                          format 1.1 on) | cube (whole cubes); both backends\n"
      "  --granularity G         object (default): one lambda for the whole object; node: every\n"
      "                          node its own from its distance (view-dependent LOD, docs/LOD.md\n"
      "                          \"Node granularity\"; both backends, both GL pipelines and scenes;\n"
      "                          screen-error or distance policy, needs --lod auto; not with\n"
      "                          cross-fade or a scene budget)\n"
      "  --lod auto              choose lambda every frame for its camera (docs/LOD.md), with:\n",
      svo::cli::cameraFlagsHelp(), svo::cli::shadingFlagsHelp());
  std::fputs(svo::runtime::lodParamHelp().c_str(), stdout);
  std::printf(
      "Scenes (--scene SCENE.json; every flag above and below applies):\n"
      "  --scene FILE.json       render the scene's instances instead of one FILE; the default\n"
      "                          camera frames the whole scene (its up axis: the first object's)\n"
      "  --budget-voxels N       scene budget: voxels drawn per frame, detail distributed across\n"
      "                          instances by screen-space error (docs/LOD.md, \"Scenes and the\n"
      "                          budget\"); implies --lod auto\n"
      "  --budget-ms MS          frame-time budget with feedback (scales the voxel budget); implies\n"
      "                          --lod auto\n"
      "  --instance-ids OUT      instance user ids per pixel (.raw uint32 or .png as --ids; 0 =\n"
      "                          background); not with --ssaa\n"
      "  With --lod auto every instance gets its own lambda (one controller per instance, its own\n"
      "  continuous transition); --stats adds per-instance entries (id, lambda, voxels drawn).\n"
      "Output:\n"
      "  -o, --output OUT        colour image, sRGB8 (PNG, or any format OpenImageIO writes)\n"
      "  --depth OUT.exr         linear depth along the view axis (float channel Z, +inf = background)\n"
      "  --ids OUT.png|OUT.raw   node ids: .raw = little-endian uint32 per pixel, row-major, top row\n"
      "                          first; .png = 16-bit RGB with R = id & 0xFFFF, G = id >> 16, B = 0\n"
      "  --stats FILE.json       statistics as JSON (one object per line in sequence mode), with\n"
      "                          the frame's camera (eye, target, up, fov, up_axis)\n"
      "  --background r,g,b      background colour, sRGB 0..255 each (default 0,0,0)\n"
      "  --ssaa K                K x K samples per pixel, 1..8 (default 1): renders K*W x K*H and\n"
      "                          box-filters each K x K block in linear light; depth = nearest sample,\n"
      "                          ids = the nearest sample's, a pixel is covered if any sample is;\n"
      "                          stats: rays = all samples, pixels_covered at W x H\n"
      "Sequences (numbered outputs OUT_0000.png, ...):\n"
      "  --frames N              number of frames, 1..100000\n"
      "  --lod-from A --lod-to B lambda sweep from A to B (inclusive) over the frames\n"
      "  --path dolly|orbit      dolly: from far (object about 4 px tall) to the framing distance\n"
      "                          along the view axis, geometric steps; orbit: one turn about the up\n"
      "                          axis at a distance oscillating between 1x and 4x the distance at\n"
      "                          which the bounding sphere fits (+-1 level around 2x), two cycles\n"
      "                          per turn\n"
      "%s"
      "Other:\n"
#ifdef SVO_HAVE_GL
      "  --backend cpu|gl        renderer backend: cpu (default) or gl (OpenGL 4.5, headless EGL)\n"
      "  --gl-pipeline P         with --backend gl: compute (default, ray tracing) | raster\n"
#else
      "  --backend cpu           renderer backend (only cpu in this build)\n"
#endif
      "  --threads N             cap on worker threads, 0 = all (default 0)\n"
            "  -q, --quiet             no summary on stderr\n"
      "  -h, --help              this help\n"
      "Exit codes: 0 ok, 1 bad arguments, 2 file not readable or output not writable, 3 invalid\n"
      ".svo, scene or keyframe file, 4 render failed, 5 unsupported here (--backend gl without an\n"
      "OpenGL 4.5 context, a GPU limit), 6 interrupted. A runtime call's failure maps by its code\n"
      "(docs/RUNTIME.md \"Errors\").\n",
      svo::cli::cameraPathFileHelp());
}

// A uint32 image: .raw = little-endian uint32 per pixel; else 16-bit RGB, R = low, G = high.
bool writeIdImage(const std::vector<std::uint32_t>& v, int W, int H, const std::string& path,
                  cli::StagedOutputs* out, std::string* err) {
  if (cli::lowerExt(path) == ".raw") {
    std::vector<std::uint8_t> bytes(4 * v.size());
    for (std::size_t i = 0; i < v.size(); ++i)
      for (unsigned b = 0; b < 4; ++b) bytes[4 * i + b] = static_cast<std::uint8_t>(v[i] >> (8 * b));
    return out->writeFile(path, bytes.data(), bytes.size(), err);
  }
  std::vector<std::uint16_t> rgb(3 * v.size());
  for (std::size_t i = 0; i < v.size(); ++i) {
    rgb[3 * i] = static_cast<std::uint16_t>(v[i] & 0xFFFFu);
    rgb[3 * i + 1] = static_cast<std::uint16_t>(v[i] >> 16);
    rgb[3 * i + 2] = 0;
  }
  return out->writeImage(path, W, H, 3, cli::PixelType::UInt16, rgb.data(), {}, err);
}

bool writeOutputs(const Frame& f, const std::string& color, const std::string& depth,
                  const std::string& ids, cli::StagedOutputs* out, std::string* err) {
  const int W = static_cast<int>(f.width), H = static_cast<int>(f.height);
  if (!out->writeImage(color, W, H, 3, cli::PixelType::UInt8, f.color.data(), {}, err)) return false;
  if (!depth.empty() && !out->writeImage(depth, W, H, 1, cli::PixelType::Float, f.depth.data(), {"Z"}, err))
    return false;
  if (!ids.empty() && !writeIdImage(f.ids, W, H, ids, out, err)) return false;
  return true;
}

std::string statsJson(const Frame& f, int frame, runtime::Transition t, unsigned ssaa) {
  const runtime::FrameStats& s = f.stats;
  char buf[640];
  std::snprintf(buf, sizeof buf,
                "{\"frame\":%d,\"lambda\":%.9g,\"level\":%u,\"weight\":%.9g,\"drawn_level\":%u,"
                "\"transition\":\"%s\",\"width\":%u,\"height\":%u,\"ssaa\":%u,\"rays\":%llu,\"nodes_visited\":%llu,"
                "\"voxels_drawn\":%llu,\"pixels_covered\":%llu,\"render_ms\":%.3f}\n",
                frame, s.lambda, s.level, s.weight, s.drawn_level, runtime::transitionName(t), f.width,
                f.height, ssaa, static_cast<unsigned long long>(s.rays),
                static_cast<unsigned long long>(s.nodes_visited),
                static_cast<unsigned long long>(s.voxels_drawn),
                static_cast<unsigned long long>(s.pixels_covered), s.render_ms);
  return buf;
}

// The frame's camera, spliced into statsJson's object.
std::string cameraJson(const Camera& c, format::UpAxis upAxis) {
  char buf[512];
  std::snprintf(buf, sizeof buf,
                ",\"camera\":{\"eye\":[%.9g,%.9g,%.9g],\"target\":[%.9g,%.9g,%.9g],\"up\":[%.9g,%.9g,%.9g],"
                "\"fov\":%.9g,\"up_axis\":\"%s\"}",
                c.eye.x, c.eye.y, c.eye.z, c.target.x, c.target.y, c.target.z, c.up.x, c.up.y, c.up.z, c.fov_deg,
                format::upAxisName(upAxis));
  return buf;
}

// The LOD controller's per-frame fields, spliced into statsJson's object (--lod auto).
std::string lodJson(const runtime::LodStats& s) {
  char buf[256];
  std::snprintf(buf, sizeof buf,
                ",\"policy\":\"%s\",\"pattern_node\":%u,\"fill_rate\":%.9g,\"eval_ms\":%.3f,\"lod_target\":%.9g,"
                "\"lod_flags\":%u",
                runtime::lodPolicyName(s.policy), s.pattern_node, s.fill_rate, s.eval_ms, s.target, s.flags);
  return buf;
}

// Frame k's name of an output (numbered in a sequence); empty stays empty (output not asked for).
std::string frameName(const std::string& path, bool sequence, int k) {
  return path.empty() || !sequence ? path : cli::numberedName(path, k);
}

// Writes the stats file and renames every staged output into place; the exit status.
int finishOutputs(cli::StagedOutputs* outputs, const std::string& statsOut, const std::string& stats) {
  std::string err;
  if (!statsOut.empty() && !outputs->writeFile(statsOut, stats.data(), stats.size(), &err)) {
    cli::error(err);
    return cli::kExitIoError;
  }
  if (!outputs->commit(&err)) {
    cli::error(err);
    return cli::kExitIoError;
  }
  return cli::kExitOk;
}

// ---- Scene mode (--scene) ------------------------------------------------------------------

struct SceneRun {
  std::string scene, output, depthOut, idsOut, instanceIdsOut, statsOut;
  cli::CameraPathFlag path;
  cli::CameraFlags cam;
  runtime::RenderOptions opt;
  std::string backend = "cpu";
  unsigned samples = 1;
  int frames = 1;
  bool sequence = false, quiet = false;
  bool haveLod = false, haveFrom = false, autoLod = false;
  bool node = false;  // --granularity node: sceneNodeLods per frame instead of SceneLod
  double lod = 0.0, lodFrom = 0.0, lodTo = 0.0;
  runtime::SceneLodParams lodParams;
};

std::string sceneStatsJson(const Frame& f, const runtime::SceneStats& st, const runtime::SceneLodStats* lod,
                           int frame, const SceneRun& r, const Camera& cam, format::UpAxis upAxis) {
  std::string js = statsJson(f, frame, r.opt.transition, r.samples);
  js.insert(js.size() - 2, cameraJson(cam, upAxis));
  char buf[320];
  std::snprintf(buf, sizeof buf, ",\"instances_total\":%zu,\"instances_visible\":%u,\"bvh_nodes_visited\":%llu",
                st.instances.size(), st.visible_instances, static_cast<unsigned long long>(st.bvh_nodes_visited));
  std::string extra = buf;
  if (lod) {
    std::snprintf(buf, sizeof buf,
                  ",\"budget_voxels\":%.9g,\"est_voxels\":%.9g,\"est_voxels_target\":%.9g,\"budget_cut\":%s,"
                  "\"error_px\":%.9g,\"eval_ms\":%.3f",
                  lod->budget_voxels, lod->est_voxels, lod->est_voxels_target, lod->budget_cut ? "true" : "false",
                  lod->error_px, lod->eval_ms);
    extra += buf;
  }
  extra += ",\"instances\":[";
  for (std::size_t i = 0; i < st.instances.size(); ++i) {
    const runtime::InstanceStats& is = st.instances[i];
    std::snprintf(buf, sizeof buf,
                  "%s{\"id\":%u,\"handle\":%u,\"lambda\":%.9g,\"weight\":%.9g,\"drawn_level\":%u,\"culled\":%s,"
                  "\"pixels_covered\":%llu,\"voxels_drawn\":%llu,\"nodes_visited\":%llu}",
                  i ? "," : "", is.user_id, is.handle, is.lambda, is.weight, is.drawn_level, is.culled ? "true" : "false",
                  static_cast<unsigned long long>(is.pixels_covered), static_cast<unsigned long long>(is.voxels_drawn),
                  static_cast<unsigned long long>(is.nodes_visited));
    extra += buf;
  }
  extra += "]";
  js.insert(js.size() - 2, extra);
  return js;
}

int runScene(const SceneRun& r) {
  runtime::Scene scene;
  runtime::SceneFileInfo info;
  if (runtime::Error e = runtime::loadSceneFile(r.scene, &scene, &info, /*fullValidation=*/true); e) {
    // What stops an open is the file, not a flag: exit 3 (or 2 unreadable, 4 out of memory).
    if (e.code == runtime::ErrorCode::InvalidArgument) e.code = runtime::ErrorCode::InvalidFile;
    return cli::fail(e);
  }
  if (scene.instanceCount() == 0) {
    cli::error(r.scene + ": the scene has no instances");
    return cli::kExitInvalidInput;
  }
  std::uint32_t finest = 0;
  for (std::size_t o = 0; o < scene.objectCount(); ++o)
    finest = std::max(finest, scene.object(static_cast<runtime::ObjectHandle>(o)).finestLevel());
  for (double l : {r.haveLod ? r.lod : 0.0, r.lodFrom, r.lodTo})
    if (l > finest)
      return cli::usageError("lod " + std::to_string(l) + " is beyond the finest level " + std::to_string(finest) +
                             " of every object in " + r.scene);
  runtime::Bounds bounds = scene.worldBounds();
  const glm::vec3 ext = bounds.extent();
  if (!(ext.x >= 0 && ext.y >= 0 && ext.z >= 0) || !(glm::length(ext) > 0.0f)) {
    cli::error(r.scene + ": the visible instances have empty bounds");
    return cli::kExitInvalidInput;
  }
  const glm::dvec3 eyeV(r.cam.eye[0], r.cam.eye[1], r.cam.eye[2]);
  const glm::dvec3 targetV(r.cam.target[0], r.cam.target[1], r.cam.target[2]);
  const glm::dvec3 upV(r.cam.up[0], r.cam.up[1], r.cam.up[2]);
  const format::UpAxis upAxis = r.cam.have_up_axis ? r.cam.up_axis : scene.object(0).upAxis();
  const Camera base = runtime::framedCamera(bounds, static_cast<std::uint32_t>(r.cam.width),
                                            static_cast<std::uint32_t>(r.cam.height), r.cam.fov,
                                            r.cam.have_eye ? &eyeV : nullptr, r.cam.have_target ? &targetV : nullptr,
                                            r.cam.have_up ? &upV : nullptr, upAxis);
  if (std::string e = runtime::validateCamera(base).message; !e.empty()) return cli::usageError("camera: " + e);
  if (std::string e = runtime::validateSupersample(base, r.samples).message; !e.empty())
    return cli::usageError("--ssaa: " + e);
  runtime::KeyframePath keyframes;
  if (r.path.file())
    if (const int rc = cli::makeKeyframePath(r.path, base, r.frames, &keyframes); rc != cli::kExitOk) return rc;

  std::unique_ptr<runtime::SceneRenderer> renderer;
#ifdef SVO_HAVE_GL
  if (r.backend == "gl") {
    runtime::Error why;
    renderer = runtime::gl::makeGlSceneRenderer({}, &why);
    if (!renderer) return cli::fail(why, "--backend gl: ");
  }
#endif
  if (!renderer) renderer = runtime::makeCpuSceneRenderer();
  runtime::CpuRenderer passRenderer;  // fill-accurate's separate passes
  runtime::SceneLod sceneLod(r.lodParams, &passRenderer);
  if (r.autoLod && !sceneLod.error().empty()) return cli::usageError(sceneLod.error());
  runtime::SceneRenderOptions so;
  so.base = r.opt;
  const bool reuse = r.autoLod && r.lodParams.lod.reuse_previous_frame;
  if (reuse) so.base.want_depth = so.base.want_ids = true;
  runtime::SceneStats prevStats;
  Frame prevFrame;
  bool havePrev = false;
  runtime::SceneLodStats lodStats;
  std::string stats;
  cli::StagedOutputs outputs;
  for (int k = 0; k < r.frames; ++k) {
    if (cli::interruptFlag().load()) {
      cli::error("interrupted");
      return cli::kExitInterrupted;
    }
    const double u = r.frames > 1 ? static_cast<double>(k) / static_cast<double>(r.frames - 1) : 0.0;
    const Camera cam = r.path.file()    ? keyframes.camera(k)
                       : r.path.builtin ? runtime::pathCamera(base, bounds, r.path.path, k, r.frames, upAxis)
                                        : base;
    if (std::string e = runtime::validateCamera(cam).message; !e.empty()) return cli::usageError("camera: " + e);
    so.base.lambda = r.haveFrom ? r.lodFrom + (r.lodTo - r.lodFrom) * u : r.haveLod ? r.lod : finest;
    so.lambdas.clear();
    if (r.node) {
      if (runtime::Error e = runtime::sceneNodeLods(scene, r.lodParams.lod, cam, &so.node_lods); e)
        return cli::usageError("--granularity node: " + e.message);
    } else if (r.autoLod) {
      if (runtime::Error e = sceneLod.evaluate(scene, cam, havePrev ? &prevStats : nullptr, &so.lambdas, &lodStats,
                                               havePrev && reuse ? &prevFrame : nullptr);
          e)
        return cli::fail(e, r.scene + ": LOD evaluation failed: ");
    }
    Frame f;
    runtime::SceneStats st;
    if (r.samples == 1) {
      if (runtime::Error e = runtime::renderSceneToFrame(*renderer, scene, runtime::cameraBasis(cam), so, &f, &st); e)
        return cli::fail(e, r.scene + ": render failed: ");
    } else {
      Camera big = cam;
      big.width = cam.width * r.samples;
      big.height = cam.height * r.samples;
      big.shift_x *= r.samples;
      big.shift_y *= r.samples;
      runtime::SceneRenderOptions bo = so;
      bo.base.want_depth = so.base.want_depth || so.base.want_ids;
      Frame bf;
      if (runtime::Error e = runtime::renderSceneToFrame(*renderer, scene, runtime::cameraBasis(big), bo, &bf, &st); e)
        return cli::fail(e, r.scene + ": render failed: ");
      if (runtime::Error e = runtime::boxFilterFrame(bf, r.samples, so.base.max_threads, &f); e)
        return cli::fail(e, r.scene + ": render failed: ");
      if (!so.base.want_depth) f.depth.clear();
      f.stats.render_ms = st.total.render_ms;
    }
    std::string err;
    const std::string co = frameName(r.output, r.sequence, k), de = frameName(r.depthOut, r.sequence, k);
    const std::string id = frameName(r.idsOut, r.sequence, k), ii = frameName(r.instanceIdsOut, r.sequence, k);
    if (!writeOutputs(f, co, de, id, &outputs, &err) ||
        (!ii.empty() && !writeIdImage(f.instance_ids, static_cast<int>(f.width), static_cast<int>(f.height), ii,
                                      &outputs, &err))) {
      cli::error(err);
      return cli::kExitIoError;
    }
    std::string sj = sceneStatsJson(f, st, r.autoLod && !r.node ? &lodStats : nullptr, k, r, cam, upAxis);
    if (r.node) sj.insert(sj.size() - 2, ",\"granularity\":\"node\"");
    stats += sj;
    if (!r.quiet) {
      char line[320];
      std::snprintf(line, sizeof line,
                    "%s: %ux%u (%u spp), %zu instances (%u visible), %llu px covered, %llu voxels%s, %.1f ms", co.c_str(),
                    f.width, f.height, r.samples * r.samples, scene.instanceCount(), st.visible_instances,
                    static_cast<unsigned long long>(f.stats.pixels_covered),
                    static_cast<unsigned long long>(f.stats.voxels_drawn),
                    r.autoLod && lodStats.budget_cut ? " (budget cut)" : "", f.stats.render_ms);
      cli::info(line);
    }
    prevStats = std::move(st);
    prevFrame = std::move(f);
    havePrev = true;
  }
  return finishOutputs(&outputs, r.statsOut, stats);
}

}  // namespace

int main(int argc, char** argv) {
  cli::init("svo-render");
  cli::installSignalHandlers();

  std::string file, output, depthOut, idsOut, statsOut, scenePath, instanceIdsOut;
  cli::CameraPathFlag pathFlag;
  long long budgetVoxels = -1;
  double budgetMs = -1.0;
  cli::CameraFlags camFlags;
  cli::ShadingFlags shadeFlags;
  long long &width = camFlags.width, &height = camFlags.height;
  double& fov = camFlags.fov;
  long long frames = 1, threads = 0, ssaa = 1;
  double lod = 0.0, lodFrom = 0.0, lodTo = 0.0;
  double bg[3] = {0, 0, 0};
  bool haveLod = false, haveFrom = false, haveTo = false;
  bool haveFrames = false, quiet = false;
  std::string backend = "cpu", glPipeline;
  runtime::RenderOptions opt;
  bool autoLod = false, haveLodParam = false, nodeGranularity = false;
  runtime::LodParams lodParams;

  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&](std::string* v) {
      if (i + 1 >= argc) return false;
      *v = argv[++i];
      return true;
    };
    std::string v;
    if (a == "-h" || a == "--help") {
      printHelp();
      return cli::kExitOk;
    } else if (a == "-q" || a == "--quiet") {
      quiet = true;
    } else if (a == "-o" || a == "--output") {
      if (!value(&output)) return cli::usageError(a + " needs a file name");
    } else if (a == "--depth") {
      if (!value(&depthOut)) return cli::usageError("--depth needs a file name");
    } else if (a == "--ids") {
      if (!value(&idsOut)) return cli::usageError("--ids needs a file name");
    } else if (a == "--stats") {
      if (!value(&statsOut)) return cli::usageError("--stats needs a file name");
    } else if (a == "--scene") {
      if (!value(&scenePath)) return cli::usageError("--scene needs a scene file");
    } else if (a == "--instance-ids") {
      if (!value(&instanceIdsOut)) return cli::usageError("--instance-ids needs a file name");
    } else if (a == "--budget-voxels") {
      if (!value(&v) || !cli::parseInt(v, 1, 1ll << 40, &budgetVoxels))
        return cli::usageError("--budget-voxels needs an integer between 1 and 2^40");
    } else if (a == "--budget-ms") {
      if (!value(&v) || !cli::parseFloat(v, &budgetMs) || !(budgetMs > 0.0) || !(budgetMs <= 1e6))
        return cli::usageError("--budget-ms needs a number of milliseconds above 0 (at most 1e6)");
    } else if (const int cr = cli::parseCameraFlag(a, i + 1 < argc ? argv[i + 1] : nullptr,
                                                   runtime::kMaxImageSide, &camFlags, &v);
               cr != 0) {
      if (cr < 0) return cli::usageError(v);
      ++i;
    } else if (const int sr = cli::parseShadingFlag(a, i + 1 < argc ? argv[i + 1] : nullptr, &shadeFlags, &v);
               sr != 0) {
      if (sr < 0) return cli::usageError(v);
      i += sr - 1;
    } else if (a == "--lod" && i + 1 < argc && std::string(argv[i + 1]) == "auto") {
      autoLod = true;
      ++i;
    } else if (a == "--lod" || a == "--lod-from" || a == "--lod-to") {
      double* dst = a == "--lod" ? &lod : a == "--lod-from" ? &lodFrom : &lodTo;
      if (!value(&v) || !cli::parseFloat(v, dst) || *dst < 0.0)
        return cli::usageError(a + " needs a number >= 0");
      if (a == "--lod") haveLod = true;
      if (a == "--lod-from") haveFrom = true;
      if (a == "--lod-to") haveTo = true;
    } else if (a == "--transition") {
      if (!value(&v) || !runtime::parseTransition(v, &opt.transition))
        return cli::usageError("--transition must be paper, center, discrete or cross-fade");
    } else if (a == "--rounding") {
      if (!value(&v) || (v != "nearest" && v != "floor")) return cli::usageError("--rounding must be nearest or floor");
      opt.rounding = v == "floor" ? runtime::Rounding::Floor : runtime::Rounding::Nearest;
    } else if (a == "--shrink") {
      if (!value(&v) || (v != "area" && v != "linear")) return cli::usageError("--shrink must be area or linear");
      opt.shrink = v == "linear" ? runtime::ShrinkCurve::Linear : runtime::ShrinkCurve::Area;
    } else if (a == "--shape") {
      if (!value(&v) || (v != "clustered" && v != "uniform" && v != "along-fade"))
        return cli::usageError("--shape must be clustered, uniform or along-fade");
      opt.shape = v == "along-fade" ? runtime::ShrinkShape::AlongFade
                  : v == "uniform"  ? runtime::ShrinkShape::Uniform
                                    : runtime::ShrinkShape::Clustered;
    } else if (a == "--voxel-shape") {
      if (!value(&v) || !runtime::parseVoxelShape(v, &opt.voxel_shape))
        return cli::usageError("--voxel-shape must be auto or cube");
    } else if (a == "--granularity") {
      if (!value(&v) || (v != "object" && v != "node")) return cli::usageError("--granularity must be object or node");
      nodeGranularity = v == "node";
    } else if (a == "--backend") {
      if (!value(&v)) return cli::usageError("--backend needs a name");
#ifdef SVO_HAVE_GL
      if (v != "cpu" && v != "gl") return cli::usageError("--backend must be cpu or gl");
      backend = v;
    } else if (a == "--gl-pipeline") {
      if (!value(&glPipeline) || (glPipeline != "compute" && glPipeline != "raster"))
        return cli::usageError("--gl-pipeline must be compute or raster");
#else
      if (v != "cpu") return cli::usageError("--backend '" + v + "' is not available in this build (cpu only)");
#endif
    } else if (a == "--threads") {
      if (!value(&v) || !cli::parseInt(v, 0, 1024, &threads))
        return cli::usageError("--threads needs an integer between 0 and 1024");
    } else if (a == "--background") {
      if (!value(&v) || !cli::parseVec3(v, bg)) return cli::usageError("--background needs r,g,b");
      for (double c : bg)
        if (c < 0 || c > 255 || c != std::floor(c)) return cli::usageError("--background components must be integers 0..255");
    } else if (a == "--ssaa") {
      if (!value(&v) || !cli::parseInt(v, 1, runtime::kMaxSupersample, &ssaa))
        return cli::usageError("--ssaa needs an integer between 1 and " + std::to_string(runtime::kMaxSupersample));
    } else if (a == "--frames") {
      if (!value(&v) || !cli::parseInt(v, 1, 100000, &frames))
        return cli::usageError("--frames needs an integer between 1 and 100000");
      haveFrames = true;
    } else if (a == "--path") {
      if (cli::parseCameraPathFlag(i + 1 < argc ? argv[i + 1] : nullptr, &pathFlag, &v) < 0) return cli::usageError(v);
      ++i;
    } else if (a.size() > 2 && a.compare(0, 2, "--") == 0 && runtime::isLodParam(a.substr(2))) {
      v.clear();
      if (runtime::lodParamTakesValue(a.substr(2)) && !value(&v)) return cli::usageError(a + " needs a value");
      if (std::string e = runtime::setLodParam(&lodParams, a.substr(2), v).message; !e.empty())
        return cli::usageError(e);
      haveLodParam = true;
    } else if (!a.empty() && a[0] == '-') {
      return cli::usageError("unknown option '" + a + "'");
    } else {
      if (!file.empty()) return cli::usageError("more than one input file given ('" + file + "' and '" + a + "')");
      file = a;
    }
  }
  cli::applyShadingFlags(shadeFlags, &opt.shading);
  if (std::string e = runtime::validateShading(opt.shading).message; !e.empty())
    return cli::usageError("shading: " + e);
  const bool budget = budgetVoxels > 0 || budgetMs > 0.0;
  if (!scenePath.empty()) {
    if (!file.empty()) return cli::usageError("give either a .svo FILE or --scene, not both");
    if (budget && (haveFrom || haveLod)) return cli::usageError("--budget-voxels/--budget-ms choose lambda themselves (they imply --lod auto); drop --lod");
    if (budget) autoLod = true;
    if (!glPipeline.empty()) return cli::usageError("--gl-pipeline does not apply to --scene (the GL scene renderer rasterizes)");
    if (!instanceIdsOut.empty() && cli::lowerExt(instanceIdsOut) != ".raw" && cli::lowerExt(instanceIdsOut) != ".png")
      return cli::usageError("--instance-ids must name a .png or .raw file");
    if (!instanceIdsOut.empty() && ssaa > 1) return cli::usageError("--instance-ids is not available with --ssaa");
  } else {
    if (budget) return cli::usageError("--budget-voxels and --budget-ms need --scene");
    if (!instanceIdsOut.empty()) return cli::usageError("--instance-ids needs --scene");
  }
  if (file.empty() && scenePath.empty()) return cli::usageError("no input file");
  if (output.empty()) return cli::usageError("no output image (-o OUT.png)");
  if (haveFrom != haveTo) return cli::usageError("--lod-from and --lod-to go together");
  if (haveFrom && haveLod) return cli::usageError("--lod conflicts with --lod-from/--lod-to");
  if (autoLod && (haveFrom || haveLod)) return cli::usageError("--lod auto conflicts with --lod LAMBDA and --lod-from/--lod-to");
  if (haveLodParam && !autoLod) return cli::usageError("--policy and the other LOD options need --lod auto");
  if (nodeGranularity) {
    if (!autoLod) return cli::usageError("--granularity node needs --lod auto (every node's lambda follows its distance)");
    if (!scenePath.empty() && (budgetVoxels > 0 || budgetMs > 0.0))
      return cli::usageError("--granularity node does not take a scene budget (--budget-voxels/--budget-ms)");
    if (opt.transition == runtime::Transition::CrossFade)
      return cli::usageError("--granularity node does not support --transition cross-fade");
    if (lodParams.policy == runtime::LodPolicy::FillApprox || lodParams.policy == runtime::LodPolicy::FillAccurate)
      return cli::usageError("--granularity node needs the screen-error or distance policy (the fill-rate policies "
                             "measure one node for the whole object)");
  }
  if (std::string e = runtime::validateLodParams(lodParams).message; !e.empty()) return cli::usageError(e);
  if ((haveFrom || pathFlag.given()) && !haveFrames)
    return cli::usageError("--lod-from/--lod-to and --path need --frames N");
  if (pathFlag.file() && (camFlags.have_eye || camFlags.have_target))
    return cli::usageError("--eye and --target do not apply with --path " + pathFlag.value +
                           " (its keyframes place the camera; --up and --fov are their defaults)");
  if (!idsOut.empty() && cli::lowerExt(idsOut) != ".raw" && cli::lowerExt(idsOut) != ".png")
    return cli::usageError("--ids must name a .png or .raw file");
  if (!depthOut.empty() && cli::lowerExt(depthOut) != ".exr") return cli::usageError("--depth must name an .exr file");
  const bool sequence = haveFrames;
  // A keyframe file is read before the input is opened: a bad one fails at once.
  if (const int rc = cli::readCameraPathFile(&pathFlag); rc != cli::kExitOk) return rc;
  if (!scenePath.empty()) {
    SceneRun r;
    r.scene = scenePath;
    r.output = output;
    r.depthOut = depthOut;
    r.idsOut = idsOut;
    r.instanceIdsOut = instanceIdsOut;
    r.statsOut = statsOut;
    r.path = std::move(pathFlag);
    r.cam = camFlags;
    r.opt = opt;
    r.backend = backend;
    r.opt.max_threads = static_cast<unsigned>(threads);
    for (int c = 0; c < 3; ++c) r.opt.background[c] = static_cast<std::uint8_t>(bg[c]);
    r.opt.want_depth = !depthOut.empty();
    r.opt.want_ids = !idsOut.empty();
    r.samples = static_cast<unsigned>(ssaa);
    r.frames = static_cast<int>(frames);
    r.sequence = sequence;
    r.quiet = quiet;
    r.haveLod = haveLod;
    r.haveFrom = haveFrom;
    r.autoLod = autoLod;
    r.node = nodeGranularity;
    r.lod = lod;
    r.lodFrom = lodFrom;
    r.lodTo = lodTo;
    r.lodParams.lod = lodParams;
    r.lodParams.lod.max_threads = static_cast<unsigned>(threads);
    r.lodParams.budget_voxels = budgetVoxels > 0 ? static_cast<std::uint64_t>(budgetVoxels) : 0;
    r.lodParams.budget_ms = budgetMs > 0.0 ? budgetMs : 0.0;
    r.lodParams.transition = opt.transition;
    r.lodParams.rounding = opt.rounding;
    if (std::string e = runtime::validateSceneLodParams(r.lodParams).message; !e.empty()) return cli::usageError(e);
    return runScene(r);
  }

  runtime::SvoObject obj;
  // Always the full validation: the renderers follow child and fade indices, which only the
  // full pass proves in bounds (one linear pass, small next to a render).
  if (runtime::Error e = runtime::SvoObject::open(file, &obj, /*fullValidation=*/true)) {
    // What stops an open is the file, not a flag: exit 3 (or 2 unreadable, 4 out of memory).
    if (e.code == runtime::ErrorCode::InvalidArgument) e.code = runtime::ErrorCode::InvalidFile;
    return cli::fail(e);
  }
  const double finest = static_cast<double>(obj.finestLevel());
  for (double l : {haveLod ? lod : 0.0, lodFrom, lodTo})
    if (l > finest)
      return cli::usageError("lod " + std::to_string(l) + " is beyond the finest level " +
                             std::to_string(obj.finestLevel()) + " of " + file);
  if (!haveLod) lod = finest;

  runtime::Bounds bounds = obj.bounds();
  const glm::vec3 ext = bounds.extent();
  if (!(ext.x >= 0 && ext.y >= 0 && ext.z >= 0) || glm::length(ext) <= 0.0f) bounds = obj.gridBounds();
  const glm::dvec3 eyeV(camFlags.eye[0], camFlags.eye[1], camFlags.eye[2]);
  const glm::dvec3 targetV(camFlags.target[0], camFlags.target[1], camFlags.target[2]);
  const glm::dvec3 upV(camFlags.up[0], camFlags.up[1], camFlags.up[2]);
  // The up axis: --up-axis, else the one the bake recorded (+y for files without one).
  const format::UpAxis upAxis = camFlags.have_up_axis ? camFlags.up_axis : obj.upAxis();
  Camera base = runtime::framedCamera(bounds, static_cast<std::uint32_t>(width), static_cast<std::uint32_t>(height),
                                      fov, camFlags.have_eye ? &eyeV : nullptr,
                                      camFlags.have_target ? &targetV : nullptr,
                                      camFlags.have_up ? &upV : nullptr, upAxis);
  if (std::string e = runtime::validateCamera(base).message; !e.empty()) return cli::usageError("camera: " + e);
  const unsigned samples = static_cast<unsigned>(ssaa);
  if (std::string e = runtime::validateSupersample(base, samples).message; !e.empty())
    return cli::usageError("--ssaa: " + e);

  opt.max_threads = static_cast<unsigned>(threads);
  for (int c = 0; c < 3; ++c) opt.background[c] = static_cast<std::uint8_t>(bg[c]);
  opt.want_depth = !depthOut.empty();
  opt.want_ids = !idsOut.empty();


  runtime::KeyframePath keyframes;
  if (pathFlag.file())
    if (const int rc = cli::makeKeyframePath(pathFlag, base, static_cast<int>(frames), &keyframes); rc != cli::kExitOk)
      return rc;

  runtime::CpuRenderer cpuRenderer;
  runtime::Renderer* active = &cpuRenderer;
  if (!glPipeline.empty() && backend != "gl") return cli::usageError("--gl-pipeline needs --backend gl");
#ifdef SVO_HAVE_GL
  std::unique_ptr<runtime::gl::GlRenderer> glRenderer;
  if (backend == "gl") {
    runtime::gl::GlOptions go;
    if (!glPipeline.empty()) runtime::gl::parsePipeline(glPipeline, &go.pipeline);
    runtime::Error why;
    glRenderer = runtime::gl::GlRenderer::create(go, &why);
    if (!glRenderer) return cli::fail(why, "--backend gl: ");
    active = glRenderer.get();
  }
#endif
  runtime::Renderer& renderer = *active;
  runtime::LodController lodController(obj, lodParams, &renderer);
  if (autoLod && !lodController.error().empty()) return cli::usageError(lodController.error());
  if (autoLod && lodParams.reuse_previous_frame) opt.want_depth = opt.want_ids = true;
  runtime::LodStats lodStats;
  Frame prev;
  bool havePrev = false;
  std::string stats;
  // Every image of the run and the stats file appear together at the end, or not at all (a
  // failed write, an error in a later frame, an interrupt).
  cli::StagedOutputs outputs;
  const int n = static_cast<int>(frames);
  for (int k = 0; k < n; ++k) {
    if (cli::interruptFlag().load()) {
      cli::error("interrupted");
      return cli::kExitInterrupted;
    }
    const double u = n > 1 ? static_cast<double>(k) / static_cast<double>(n - 1) : 0.0;
    const Camera cam = pathFlag.file()    ? keyframes.camera(k)
                       : pathFlag.builtin ? runtime::pathCamera(base, bounds, pathFlag.path, k, n, upAxis)
                                          : base;
    opt.lambda = haveFrom ? lodFrom + (lodTo - lodFrom) * u : lod;
    if (std::string e = runtime::validateCamera(cam).message; !e.empty()) return cli::usageError("camera: " + e);
    if (nodeGranularity) {
      if (std::string e = runtime::nodeLodFor(obj, lodParams, cam, &opt.node_lod).message; !e.empty())
        return cli::usageError("--granularity node: " + e);
    } else if (autoLod) {
      if (runtime::Error e = lodController.evaluate(cam, havePrev ? &prev : nullptr, &opt.lambda, &lodStats); e)
        return cli::fail(e, file + ": LOD evaluation failed: ");
    }
    Frame f;
    if (runtime::Error e = runtime::renderSupersampled(renderer, obj, cam, opt, samples, &f); e)
      return cli::fail(e, file + ": render failed: ");
    std::string err;
    const std::string co = frameName(output, sequence, k), de = frameName(depthOut, sequence, k);
    const std::string id = frameName(idsOut, sequence, k);
    if (!writeOutputs(f, co, de, id, &outputs, &err)) {
      cli::error(err);
      return cli::kExitIoError;
    }
    std::string js = statsJson(f, k, opt.transition, samples);
    js.insert(js.size() - 2, cameraJson(cam, upAxis));  // before the closing "}\n"
    if (autoLod && !nodeGranularity) js.insert(js.size() - 2, lodJson(lodStats));  // before the closing "}\n"
    if (nodeGranularity) js.insert(js.size() - 2, ",\"granularity\":\"node\"");
    stats += js;
    if (!quiet) {
      char line[256];
      std::snprintf(line, sizeof line, "%s: %ux%u (%u spp), lambda %.4g (%s), %llu px covered, %llu voxels, %.1f ms",
                    co.c_str(), f.width, f.height, samples * samples, opt.lambda, runtime::transitionName(opt.transition),
                    static_cast<unsigned long long>(f.stats.pixels_covered),
                    static_cast<unsigned long long>(f.stats.voxels_drawn), f.stats.render_ms);
      cli::info(line);
    }
    prev = std::move(f);
    havePrev = true;
  }
  return finishOutputs(&outputs, statsOut, stats);
}
