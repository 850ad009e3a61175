// svo-reference: renders a triangle mesh with the Embree reference renderer (svo/reference), the
// R_mesh of ../shared/MEASURE.md, with svo-render's camera flags and default framing, optionally
// at a step of the meshoptimizer LOD chain. Thin: everything but argument checks and files is
// svo::reference.
#include "cli_common.h"
#include "cli_write.h"
#include "svo/bake/import.h"
#include "svo/reference/mesh_lod.h"
#include "svo/reference/reference.h"
#include "svo/runtime/camera_path.h"

#include <cmath>
#include <cstdio>
#include <string>
#include <utility>
#include <vector>

namespace {

using namespace svo;

void printHelp() {
  std::printf(
      "Usage: svo-reference MESH -o OUT.png [options]\n"
      "Ray traces a triangle mesh (.obj .ply .off .stl .gltf .glb) with Embree, with the SVO\n"
      "renderers' camera, shading and image model (docs/REFERENCE.md).\n\n"
      "Camera (world units). Default: svo-render's default view of the mesh's bounds, the\n"
      "three-quarter view (45 degrees right of the front, 30 degrees above) framed so that the\n"
      "projected bounds fill 90%% of the limiting image axis; the up axis from the format (glTF\n"
      "+y, STL +z, OBJ/PLY/OFF +y), as svo-bake records it (docs/RUNTIME.md, \"Default camera\"):\n"
      "%s"
      "Lighting (svo-render's; the default is the same headlight):\n"
      "%s"
      "Mesh:\n"
      "  --lod-chain-step K      render step K of the meshoptimizer LOD chain (0 = full mesh;\n"
      "                          triangles halved per step down to 64)\n"
      "  --normals MODE          interpolated (default: the voxelizer's normal) | face\n"
      "Output:\n"
      "  -o, --output OUT        colour image, sRGB8 (PNG, or any format OpenImageIO writes)\n"
      "  --depth OUT.exr         linear depth along the view axis (float channel Z, +inf = background)\n"
      "  --stats FILE.json       statistics as one JSON object, with the camera (eye, target, up,\n"
      "                          fov, up_axis)\n"
      "  --background r,g,b      background colour, sRGB 0..255 each (default 0,0,0)\n"
      "Sequences (numbered outputs OUT_0000.png, ...; stats one object per line):\n"
      "  --frames N --path dolly|orbit|FILE.json\n"
      "                          N frames along svo-render's camera path (its --path): the mesh\n"
      "                          reference of an svo-render fly-through, camera for camera\n"
      "%s"
      "Other:\n"
      "  --threads N             cap on worker threads, 0 = all (default 0)\n"
      "  -q, --quiet             no summary on stderr\n"
      "  -h, --help              this help\n"
      "Exit codes: 0 ok, 1 bad arguments, 2 file not readable or output not writable, 3 invalid\n"
      "mesh or keyframe file, 4 render failed, 5 unsupported mesh format, 6 interrupted.\n",
      cli::cameraFlagsHelp(), cli::shadingFlagsHelp(), cli::cameraPathFileHelp());
}

int exitFor(bake::ErrorCode c) {
  switch (c) {
    case bake::ErrorCode::IoError: return cli::kExitIoError;
    case bake::ErrorCode::Unsupported: return cli::kExitUnsupported;
    case bake::ErrorCode::InvalidInput: return cli::kExitInvalidInput;
    default: return cli::kExitRuntimeError;
  }
}

}  // namespace

int main(int argc, char** argv) {
  cli::init("svo-reference");
  cli::installSignalHandlers();  // a sequence stops between frames, leaving no file
  std::string file, output, depthOut, statsOut;
  cli::CameraPathFlag pathFlag;
  cli::CameraFlags cam;
  cli::ShadingFlags shadeFlags;
  long long threads = 0, step = 0, frames = 0;
  double bg[3] = {0, 0, 0};
  bool quiet = false;
  reference::ReferenceOptions opt;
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
    } else if (a == "--stats") {
      if (!value(&statsOut)) return cli::usageError("--stats needs a file name");
    } else if (const int cr = cli::parseCameraFlag(a, i + 1 < argc ? argv[i + 1] : nullptr,
                                                   runtime::kMaxImageSide, &cam, &v);
               cr != 0) {
      if (cr < 0) return cli::usageError(v);
      ++i;
    } else if (const int sr = cli::parseShadingFlag(a, i + 1 < argc ? argv[i + 1] : nullptr, &shadeFlags, &v);
               sr != 0) {
      if (sr < 0) return cli::usageError(v);
      i += sr - 1;
    } else if (a == "--frames") {
      if (!value(&v) || !cli::parseInt(v, 1, 100000, &frames)) return cli::usageError("--frames needs an integer 1..100000");
    } else if (a == "--path") {
      if (cli::parseCameraPathFlag(i + 1 < argc ? argv[i + 1] : nullptr, &pathFlag, &v) < 0) return cli::usageError(v);
      ++i;
    } else if (a == "--lod-chain-step") {
      if (!value(&v) || !cli::parseInt(v, 0, 64, &step)) return cli::usageError("--lod-chain-step needs an integer between 0 and 64");
    } else if (a == "--normals") {
      if (!value(&v) || (v != "interpolated" && v != "face")) return cli::usageError("--normals must be interpolated or face");
      opt.normals = v == "face" ? reference::NormalSource::Face : reference::NormalSource::Interpolated;
    } else if (a == "--threads") {
      if (!value(&v) || !cli::parseInt(v, 0, 1024, &threads)) return cli::usageError("--threads needs an integer between 0 and 1024");
    } else if (a == "--background") {
      if (!value(&v) || !cli::parseVec3(v, bg)) return cli::usageError("--background needs r,g,b");
      for (double c : bg)
        if (c < 0 || c > 255 || c != std::floor(c)) return cli::usageError("--background components must be integers 0..255");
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
  if (file.empty()) return cli::usageError("no input mesh");
  if ((frames > 0) != pathFlag.given()) return cli::usageError("--frames and --path go together");
  if (pathFlag.file() && (cam.have_eye || cam.have_target))
    return cli::usageError("--eye and --target do not apply with --path " + pathFlag.value +
                           " (its keyframes place the camera; --up and --fov are their defaults)");
  if (output.empty()) return cli::usageError("no output image (-o OUT.png)");
  if (!depthOut.empty() && cli::lowerExt(depthOut) != ".exr") return cli::usageError("--depth must name an .exr file");

  // A keyframe file is read before the mesh is imported: a bad one fails at once.
  if (const int rc = cli::readCameraPathFile(&pathFlag); rc != cli::kExitOk) return rc;

  bake::Scene scene;
  if (bake::Error e = bake::importScene(file, &scene)) {
    cli::error(e.message.rfind(file, 0) == 0 ? e.message : file + ": " + e.message);
    return exitFor(e.code);
  }
  const std::uint64_t fullTriangles = scene.stats.triangles;
  const format::UpAxis sourceUp = scene.up_axis;
  double lodError = 0.0;
  std::size_t chainLength = 1;
  if (step > 0) {
    std::vector<reference::MeshLod> chain;
    if (bake::Error e = reference::buildLodChain(scene, reference::MeshLodOptions{}, &chain)) {
      cli::error(file + ": " + e.message);
      return exitFor(e.code);
    }
    chainLength = chain.size();
    if (static_cast<std::size_t>(step) >= chain.size())
      return cli::usageError("--lod-chain-step " + std::to_string(step) + " does not exist: the chain of " + file +
                             " has steps 0.." + std::to_string(chain.size() - 1));
    lodError = chain[static_cast<std::size_t>(step)].error;
    scene = std::move(chain[static_cast<std::size_t>(step)].scene);
  }
  reference::MeshReference ref;
  if (bake::Error e = reference::MeshReference::build(std::move(scene), &ref)) {
    cli::error(file + ": " + e.message);
    return exitFor(e.code);
  }
  const glm::dvec3 eyeV(cam.eye[0], cam.eye[1], cam.eye[2]), targetV(cam.target[0], cam.target[1], cam.target[2]);
  const glm::dvec3 upV(cam.up[0], cam.up[1], cam.up[2]);
  // The up axis svo-bake would record for this mesh (the source format's), unless --up-axis.
  const format::UpAxis upAxis = cam.have_up_axis ? cam.up_axis : sourceUp;
  const runtime::Camera camera = runtime::framedCamera(
      ref.bounds(), static_cast<std::uint32_t>(cam.width), static_cast<std::uint32_t>(cam.height), cam.fov,
      cam.have_eye ? &eyeV : nullptr, cam.have_target ? &targetV : nullptr, cam.have_up ? &upV : nullptr, upAxis);
  if (std::string e = runtime::validateCamera(camera).message; !e.empty()) return cli::usageError("camera: " + e);
  opt.max_threads = static_cast<unsigned>(threads);
  for (int c = 0; c < 3; ++c) opt.background[c] = static_cast<std::uint8_t>(bg[c]);
  opt.want_depth = !depthOut.empty();
  opt.want_ids = false;
  // Sequence mode (--frames N --path P): frame k along the path of svo-render's --path (the same
  // runtime functions, so the same cameras), numbered outputs; every file of the run appears
  // together at the end, or none.
  const bool sequence = frames > 0;
  const int n = sequence ? static_cast<int>(frames) : 1;
  runtime::KeyframePath keyframes;
  if (pathFlag.file())
    if (const int rc = cli::makeKeyframePath(pathFlag, camera, n, &keyframes); rc != cli::kExitOk) return rc;
  std::string err, stats;
  cli::StagedOutputs outputs;  // colour, depth and stats appear together or not at all
  runtime::Frame f;
  for (int k = 0; k < n; ++k) {
    if (cli::interruptFlag().load()) {
      cli::error("interrupted");
      return cli::kExitInterrupted;
    }
    const runtime::Camera frameCam = pathFlag.file()    ? keyframes.camera(k)
                                     : pathFlag.builtin ? runtime::pathCamera(camera, ref.bounds(), pathFlag.path, k, n, upAxis)
                                                        : camera;
    if (std::string e = runtime::validateCamera(frameCam).message; !e.empty()) return cli::usageError("camera: " + e);
    if (runtime::Error e = ref.render(frameCam, opt, &f)) return cli::fail(e, file + ": ");
    const int W = static_cast<int>(f.width), H = static_cast<int>(f.height);
    const std::string co = sequence ? cli::numberedName(output, k) : output;
    const std::string de = depthOut.empty() ? "" : sequence ? cli::numberedName(depthOut, k) : depthOut;
    if (!outputs.writeImage(co, W, H, 3, cli::PixelType::UInt8, f.color.data(), {}, &err) ||
        (!de.empty() && !outputs.writeImage(de, W, H, 1, cli::PixelType::Float, f.depth.data(), {"Z"}, &err))) {
      cli::error(err);
      return cli::kExitIoError;
    }
    if (!statsOut.empty()) {
      // lod_chain_steps: the chain's length, only known (built) when a step > 0 was asked for.
      char steps[32] = "null";
      if (step > 0) std::snprintf(steps, sizeof steps, "%zu", chainLength);
      char frameField[32] = "";
      if (sequence) std::snprintf(frameField, sizeof frameField, "\"frame\":%d,", k);
      char buf[1024];
      const runtime::Camera& c = frameCam;
      std::snprintf(
          buf, sizeof buf,
          "{%s\"width\":%u,\"height\":%u,\"lod_chain_step\":%lld,\"lod_chain_steps\":%s,\"triangles\":%llu,"
          "\"full_triangles\":%llu,\"lod_error\":%.9g,\"rays\":%llu,\"pixels_covered\":%llu,\"render_ms\":%.3f,"
          "\"camera\":{\"eye\":[%.9g,%.9g,%.9g],\"target\":[%.9g,%.9g,%.9g],\"up\":[%.9g,%.9g,%.9g],\"fov\":%.9g,"
          "\"up_axis\":\"%s\"}}\n",
          frameField, f.width, f.height, step, steps, static_cast<unsigned long long>(ref.triangles()),
          static_cast<unsigned long long>(fullTriangles), lodError, static_cast<unsigned long long>(f.stats.rays),
          static_cast<unsigned long long>(f.stats.pixels_covered), f.stats.render_ms, c.eye.x, c.eye.y, c.eye.z,
          c.target.x, c.target.y, c.target.z, c.up.x, c.up.y, c.up.z, c.fov_deg, format::upAxisName(upAxis));
      stats += buf;
    }
  }
  if (!statsOut.empty() && !outputs.writeFile(statsOut, stats.data(), stats.size(), &err)) {
    cli::error(err);
    return cli::kExitIoError;
  }
  if (!outputs.commit(&err)) {
    cli::error(err);
    return cli::kExitIoError;
  }
  if (!quiet)
    std::fprintf(stderr, "svo-reference: %s -> %s (%ux%u, %llu triangles, LOD step %lld, %llu px covered, %.1f ms)\n",
                 file.c_str(), output.c_str(), f.width, f.height, static_cast<unsigned long long>(ref.triangles()), step,
                 static_cast<unsigned long long>(f.stats.pixels_covered), f.stats.render_ms);
  return cli::kExitOk;
}
