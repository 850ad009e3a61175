// svo-reference, end to end (skipped when the tools are not built): its image is the library's
// render from svo-render's default camera, byte for byte; it agrees with svo-render on the bake
// of the same mesh; exit codes and no partial output on failure.
#include "svo/reference/reference.h"
#include "svo/runtime/cpu_renderer.h"
#include "svo/runtime/camera_path.h"
#include "svo/runtime/image_metrics.h"

#include "svo/image/image_io.h"
#include <glm/geometric.hpp>
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <sstream>
#include <string>
#include <vector>
#include <sys/stat.h>
#include <unistd.h>

namespace svo::reference {
namespace {

const std::string kRef = SVO_BINARY_DIR "/cli/svo-reference";
const std::string kBake = SVO_BINARY_DIR "/cli/svo-bake";
const std::string kRender = SVO_BINARY_DIR "/cli/svo-render";
const std::string kWuson = SVO_ASSIMP_MODELS_DIR "/PLY/Wuson.ply";

bool exists(const std::string& p) {
  struct stat st {};
  return ::stat(p.c_str(), &st) == 0;
}

int run(const std::string& args) {
  const int s = std::system((kRef + " " + args + " >/dev/null 2>&1").c_str());
  return WIFEXITED(s) ? WEXITSTATUS(s) : -1;
}

std::string tmp(const std::string& name) {
  return ::testing::TempDir() + "svo_reference_" + std::to_string(::getpid()) + "_" + name;
}

bool readPng(const std::string& path, runtime::Frame* f) {
  std::string err;
  auto in = image::Input::openFile(path, &err);
  if (!in) return false;
  const image::Spec& spec = in->spec();
  if (spec.channels != 3) return false;
  f->width = static_cast<std::uint32_t>(spec.width);
  f->height = static_cast<std::uint32_t>(spec.height);
  f->color.resize(3 * static_cast<std::size_t>(spec.width) * spec.height);
  const bool ok = in->readUInt8(3, f->color.data(), &err);
  f->coverage.assign(f->color.size() / 3, 0);
  for (std::size_t p = 0; p < f->coverage.size(); ++p)
    f->coverage[p] = (f->color[3 * p] | f->color[3 * p + 1] | f->color[3 * p + 2]) ? 1 : 0;
  return ok;
}

TEST(SvoReferenceCli, ImageIsTheLibrarysAndAgreesWithSvoRender) {
  if (!exists(kRef) || !exists(kBake) || !exists(kRender) || !exists(kWuson))
    GTEST_SKIP() << "svo-reference, svo-bake, svo-render or assimp-testmodels not available";
  const std::string png = tmp("ref.png"), svo = tmp("w.svo"), svoPng = tmp("svo.png"), stats = tmp("s.json");
  ASSERT_EQ(run(kWuson + " -o " + png + " --width 160 --height 120 --stats " + stats), 0);
  runtime::Frame cliFrame;
  ASSERT_TRUE(readPng(png, &cliFrame));
  MeshReference ref;
  ASSERT_FALSE(MeshReference::load(kWuson, &ref));
  runtime::Frame lib;
  ASSERT_EQ(ref.render(runtime::defaultCamera(ref.bounds(), 160, 120), ReferenceOptions{}, &lib).message, "");
  EXPECT_EQ(cliFrame.color, lib.color) << "svo-reference = MeshReference::render from the default camera";
  {
    std::ifstream in(stats);
    const std::string json((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    EXPECT_NE(json.find("\"triangles\":3732,"), std::string::npos) << json;
    EXPECT_NE(json.find("\"lod_chain_steps\":null,"), std::string::npos) << json;
    EXPECT_NE(json.find("\"pixels_covered\":" + std::to_string(lib.stats.pixels_covered) + ","), std::string::npos) << json;
  }

  ASSERT_EQ(std::system((kBake + " " + kWuson + " -o " + svo + " --resolution 128 --quiet >/dev/null 2>&1").c_str()), 0);
  // The image agreement below was measured in the front view (frontCamera, given as --eye and
  // --target to both tools): its PSNR counts the background, and the three-quarter default
  // shows Wuson 3.3 times larger, which alone lowers it by 5 dB (18.9 dB there, IoU 0.863).
  // SameDefaultCameraAsSvoRender covers the default view.
  const runtime::Camera front = runtime::frontCamera(ref.bounds(), 160, 120);
  char view[256];
  std::snprintf(view, sizeof view, " --eye %.17g,%.17g,%.17g --target %.17g,%.17g,%.17g", front.eye.x, front.eye.y,
                front.eye.z, front.target.x, front.target.y, front.target.z);
  ASSERT_EQ(run(kWuson + " -o " + png + " --width 160 --height 120" + view), 0);
  ASSERT_TRUE(readPng(png, &cliFrame));
  ASSERT_EQ(std::system((kRender + " " + svo + " -o " + svoPng + " --width 160 --height 120 -q" + view +
                         " >/dev/null 2>&1")
                            .c_str()),
            0);
  runtime::Frame svoFrame;
  ASSERT_TRUE(readPng(svoPng, &svoFrame));
  // Same framing from the same bounds, so the silhouettes overlap. Measured: IoU 0.870
  // (the conservative voxels grow the ~850-pixel silhouette by up to half a voxel diagonal).
  EXPECT_GT(runtime::coverageIoU(cliFrame, svoFrame), 0.82);
  std::printf("svo-reference vs svo-render (Wuson, 128^3, 160x120): IoU %.3f, PSNR %.2f dB\n",
              runtime::coverageIoU(cliFrame, svoFrame), runtime::psnrSrgb(cliFrame, svoFrame));
  EXPECT_GT(runtime::psnrSrgb(cliFrame, svoFrame), 20.0);

  // A LOD chain step renders fewer triangles; a step past the chain is an argument error.
  const std::string lodPng = tmp("lod.png");
  EXPECT_EQ(run(kWuson + " -o " + lodPng + " --width 160 --height 120 --lod-chain-step 2"), 0);
  EXPECT_TRUE(exists(lodPng));
  EXPECT_EQ(run(kWuson + " -o " + tmp("bad.png") + " --lod-chain-step 60"), 1);
  EXPECT_FALSE(exists(tmp("bad.png")));
  for (const std::string& f : {png, svo, svoPng, stats, lodPng}) std::remove(f.c_str());
}

// --light x,y,z / --one-sided / --ambient / --diffuse give the library's World-light render,
// byte for byte, in svo-reference (the mesh) and svo-render (its bake, CPU tracer); explicit
// --eye/--target so that the camera does not depend on the default view.
TEST(SvoReferenceCli, LightFlagsGiveTheLibrarysWorldLight) {
  if (!exists(kRef) || !exists(kBake) || !exists(kRender) || !exists(kWuson))
    GTEST_SKIP() << "svo-reference, svo-bake, svo-render or assimp-testmodels not available";
  const std::string view = " --width 96 --height 72 --eye 1.5,2.5,-4 --target 0,0.8,0.2";
  const glm::dvec3 eye(1.5, 2.5, -4), target(0, 0.8, 0.2);
  const std::string flags = " --light -1,2,0.5 --one-sided --ambient 0.25 --diffuse 0.65";
  runtime::Shading lit;
  lit.mode = runtime::LightMode::World;
  lit.light = glm::vec3(-1.0f, 2.0f, 0.5f);
  lit.two_sided = false;
  lit.ambient = 0.25f;
  lit.diffuse = 0.65f;
  const std::string png = tmp("light_ref.png"), head = tmp("head_ref.png");
  ASSERT_EQ(run(kWuson + " -o " + png + view + flags), 0);
  ASSERT_EQ(run(kWuson + " -o " + head + view), 0);
  MeshReference ref;
  ASSERT_FALSE(MeshReference::load(kWuson, &ref));
  const glm::dvec3 up(0, 1, 0);
  const runtime::Camera cam = runtime::framedCamera(ref.bounds(), 96, 72, 45.0, &eye, &target, &up);
  ReferenceOptions ro;
  ro.shading = lit;
  runtime::Frame lib, cli, cliHead;
  ASSERT_EQ(ref.render(cam, ro, &lib).message, "");
  ASSERT_TRUE(readPng(png, &cli));
  ASSERT_TRUE(readPng(head, &cliHead));
  EXPECT_GT(lib.stats.pixels_covered, 500u);
  EXPECT_EQ(cli.color, lib.color) << "svo-reference --light = MeshReference::render with LightMode::World";
  EXPECT_NE(cliHead.color, lib.color);

  const std::string svo = tmp("light.svo"), svoPng = tmp("light_svo.png");
  ASSERT_EQ(std::system((kBake + " " + kWuson + " -o " + svo + " --resolution 64 --quiet >/dev/null 2>&1").c_str()), 0);
  ASSERT_EQ(std::system((kRender + " " + svo + " -o " + svoPng + view + flags + " -q >/dev/null 2>&1").c_str()), 0);
  runtime::SvoObject obj;
  ASSERT_FALSE(runtime::SvoObject::open(svo, &obj, true));
  runtime::RenderOptions so;
  so.lambda = obj.finestLevel();
  so.shading = lit;
  runtime::Frame svoLib, svoCli;
  ASSERT_EQ(runtime::CpuRenderer()
                .render(obj, runtime::framedCamera(obj.bounds(), 96, 72, 45.0, &eye, &target, &up), so, &svoLib)
                .message,
            "");
  ASSERT_TRUE(readPng(svoPng, &svoCli));
  EXPECT_EQ(svoCli.color, svoLib.color) << "svo-render --light = CpuRenderer with LightMode::World";
  for (const std::string& f : {png, head, svo, svoPng}) std::remove(f.c_str());
  // Bad values: exit 1, no image.
  for (const char* bad : {" --light 0,0,0", " --light 1,2", " --light", " --ambient -1", " --diffuse nan"})
    EXPECT_EQ(run(kWuson + " -o " + png + view + bad), 1) << bad;
  EXPECT_FALSE(exists(png));
}

// --frames N --path P: frame k is the library's render at runtime::pathCamera (svo-render's
// path), byte for byte; the dolly ends at the default framing; the per-frame stats carry `frame`.
TEST(SvoReferenceCli, SequenceFollowsSvoRendersPath) {
  if (!exists(kRef) || !exists(kWuson)) GTEST_SKIP() << "svo-reference or assimp-testmodels not available";
  MeshReference ref;
  ASSERT_FALSE(MeshReference::load(kWuson, &ref));
  const runtime::Camera base = runtime::defaultCamera(ref.bounds(), 64, 48);
  for (const char* path : {"dolly", "orbit"}) {
    const std::string out = tmp(std::string("seq_") + path + ".png"), stats = tmp("seq.json");
    ASSERT_EQ(run(kWuson + " -o " + out + " --width 64 --height 48 --frames 5 --path " + path + " --stats " + stats), 0);
    runtime::CameraPath p;
    ASSERT_TRUE(runtime::parseCameraPath(path, &p));
    for (int k = 0; k < 5; ++k) {
      const std::string name = out.substr(0, out.size() - 4) + "_000" + std::to_string(k) + ".png";
      runtime::Frame cliFrame, lib;
      ASSERT_TRUE(readPng(name, &cliFrame)) << name;
      ASSERT_EQ(ref.render(runtime::pathCamera(base, ref.bounds(), p, k, 5), ReferenceOptions{}, &lib).message, "");
      EXPECT_EQ(cliFrame.color, lib.color) << path << " frame " << k;
      if (std::string(path) == "dolly" && k == 4) {
        runtime::Frame framed;
        ASSERT_EQ(ref.render(base, ReferenceOptions{}, &framed).message, "");
        EXPECT_EQ(cliFrame.color, framed.color) << "the dolly ends at the framing distance";
      }
      std::remove(name.c_str());
    }
    std::ifstream in(stats);
    std::string line;
    int lines = 0;
    while (std::getline(in, line)) {
      EXPECT_EQ(line.rfind("{\"frame\":" + std::to_string(lines) + ",", 0), 0u) << line;
      ++lines;
    }
    EXPECT_EQ(lines, 5);
    std::remove(stats.c_str());
  }
  EXPECT_EQ(run(kWuson + " -o " + tmp("x.png") + " --frames 3"), 1);          // --frames without --path
  EXPECT_EQ(run(kWuson + " -o " + tmp("x.png") + " --path dolly"), 1);        // --path without --frames
  // Anything but dolly and orbit names a keyframe file: one that does not exist is an I/O error.
  EXPECT_EQ(run(kWuson + " -o " + tmp("x.png") + " --frames 3 --path zigzag"), 2);
  EXPECT_FALSE(exists(tmp("x_0000.png")));
}

std::string readText(const std::string& path) {
  std::ifstream in(path);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

// The "camera" object of a --stats line.
std::string cameraOf(const std::string& json) {
  const std::size_t p = json.find("\"camera\":{");
  if (p == std::string::npos) return "<no camera>";
  return json.substr(p, json.find('}', p) - p + 1);
}

// svo-reference on a mesh and svo-render on its bake use the same default camera: the same up
// axis (STL: +z, from the format, which svo-bake records), the same eye, target and up to the
// last printed digit, so the silhouettes overlap.
TEST(SvoReferenceCli, SameDefaultCameraAsSvoRender) {
  const std::string stl = SVO_ASSIMP_MODELS_DIR "/STL/Wuson.stl";
  if (!exists(kRef) || !exists(kBake) || !exists(kRender) || !exists(stl))
    GTEST_SKIP() << "svo-reference, svo-bake, svo-render or assimp-testmodels not available";
  const std::string png = tmp("stl_ref.png"), svo = tmp("stl.svo"), svoPng = tmp("stl_svo.png");
  const std::string refStats = tmp("stl_ref.json"), svoStats = tmp("stl_svo.json");
  ASSERT_EQ(run(stl + " -o " + png + " --width 160 --height 120 --stats " + refStats), 0);
  ASSERT_EQ(std::system((kBake + " " + stl + " -o " + svo + " --resolution 128 --quiet >/dev/null 2>&1").c_str()), 0);
  ASSERT_EQ(std::system((kRender + " " + svo + " -o " + svoPng + " --width 160 --height 120 -q --stats " + svoStats +
                         " >/dev/null 2>&1")
                            .c_str()),
            0);
  const std::string refCam = cameraOf(readText(refStats)), svoCam = cameraOf(readText(svoStats));
  EXPECT_NE(refCam.find("\"up\":[0,0,1],\"fov\":45,\"up_axis\":\"+z\""), std::string::npos) << refCam;
  EXPECT_EQ(refCam, svoCam);
  runtime::Frame a, b;
  ASSERT_TRUE(readPng(png, &a));
  ASSERT_TRUE(readPng(svoPng, &b));
  const double iou = runtime::coverageIoU(a, b);
  std::printf("svo-reference vs svo-render (Wuson.stl, 128^3, 160x120, default camera): IoU %.3f\n", iou);
  EXPECT_GT(iou, 0.82);
  // --up-axis overrides the format's axis in both tools alike.
  ASSERT_EQ(run(stl + " -o " + png + " --width 160 --height 120 --up-axis -y --stats " + refStats), 0);
  ASSERT_EQ(std::system((kRender + " " + svo + " -o " + svoPng + " --width 160 --height 120 -q --up-axis -y --stats " +
                         svoStats + " >/dev/null 2>&1")
                            .c_str()),
            0);
  EXPECT_NE(cameraOf(readText(refStats)).find("\"up_axis\":\"-y\""), std::string::npos);
  EXPECT_EQ(cameraOf(readText(refStats)), cameraOf(readText(svoStats)));
  EXPECT_EQ(run(stl + " -o " + tmp("bad_up.png") + " --up-axis sideways"), 1);
  EXPECT_FALSE(exists(tmp("bad_up.png")));
  for (const std::string& f : {png, svo, svoPng, refStats, svoStats}) std::remove(f.c_str());
}

// --frames N --path FILE.json: svo-reference on a mesh and svo-render on its bake render the very
// same cameras (every frame's stats camera to the last printed digit), svo-reference's frame k is
// the library's render at KeyframePath::camera(k) byte for byte, and the two frames overlap.
// A bad file is the same error in both tools (exit 3, the file named, no output).
TEST(SvoReferenceCli, KeyframePathFileGivesSvoRendersCameras) {
  if (!exists(kRef) || !exists(kBake) || !exists(kRender) || !exists(kWuson))
    GTEST_SKIP() << "svo-reference, svo-bake, svo-render or assimp-testmodels not available";
  MeshReference ref;
  ASSERT_FALSE(MeshReference::load(kWuson, &ref));
  const glm::dvec3 c = 0.5 * (glm::dvec3(ref.bounds().min) + glm::dvec3(ref.bounds().max));
  const double r = 0.5 * glm::length(glm::dvec3(ref.bounds().extent()));
  const std::string keys = tmp("keys.json");
  {
    auto v = [](const glm::dvec3& p) {
      char buf[96];
      std::snprintf(buf, sizeof buf, "[%.17g,%.17g,%.17g]", p.x, p.y, p.z);
      return std::string(buf);
    };
    std::ofstream(keys) << "{\"keyframes\":[{\"eye\":" << v(c + r * glm::dvec3(0.5, 0.8, 3)) << ",\"target\":" << v(c)
                        << "},{\"eye\":" << v(c + r * glm::dvec3(2.5, 1.2, 1.5)) << ",\"target\":"
                        << v(c + r * glm::dvec3(0.1, 0, 0)) << ",\"fov\":35},{\"eye\":"
                        << v(c + r * glm::dvec3(2.2, -0.5, -1.8)) << ",\"target\":" << v(c)
                        << ",\"up\":[0.2,1,0]}]}";
  }
  const std::string svo = tmp("kf.svo"), refOut = tmp("kf_ref.png"), svoOut = tmp("kf_svo.png");
  const std::string refStats = tmp("kf_ref.json"), svoStats = tmp("kf_svo.json");
  const std::string view = " --width 64 --height 48 --frames 6 --path " + keys;
  ASSERT_EQ(run(kWuson + " -o " + refOut + view + " --stats " + refStats), 0);
  ASSERT_EQ(std::system((kBake + " " + kWuson + " -o " + svo + " --resolution 64 --quiet >/dev/null 2>&1").c_str()), 0);
  ASSERT_EQ(std::system((kRender + " " + svo + " -o " + svoOut + view + " -q --stats " + svoStats + " >/dev/null 2>&1").c_str()), 0);
  std::vector<runtime::CameraKeyframe> parsed;
  ASSERT_FALSE(runtime::readCameraKeyframes(keys, &parsed));
  runtime::KeyframePath path;
  ASSERT_FALSE(runtime::KeyframePath::make(parsed, runtime::defaultCamera(ref.bounds(), 64, 48), 6, keys, &path));
  std::istringstream refLines(readText(refStats)), svoLines(readText(svoStats));
  std::string a, b;
  for (int k = 0; k < 6; ++k) {
    ASSERT_TRUE(std::getline(refLines, a) && std::getline(svoLines, b)) << k;
    EXPECT_EQ(cameraOf(a), cameraOf(b)) << "frame " << k;
    const std::string num = "_000" + std::to_string(k) + ".png";
    const std::string refFrame = refOut.substr(0, refOut.size() - 4) + num, svoFrame = svoOut.substr(0, svoOut.size() - 4) + num;
    runtime::Frame cli, lib, svoF;
    ASSERT_TRUE(readPng(refFrame, &cli)) << refFrame;
    ASSERT_TRUE(readPng(svoFrame, &svoF)) << svoFrame;
    ASSERT_EQ(ref.render(path.camera(k), ReferenceOptions{}, &lib).message, "");
    EXPECT_EQ(cli.color, lib.color) << "frame " << k;
    EXPECT_GT(lib.stats.pixels_covered, 100u) << "frame " << k;
    // Measured: IoU 0.78 .. 0.84 over the six frames (64^3 voxels on a 64x48 image).
    const double iou = runtime::coverageIoU(cli, svoF);
    std::printf("keyframe path frame %d: svo-reference vs svo-render IoU %.3f\n", k, iou);
    EXPECT_GT(iou, 0.7) << "frame " << k;
    std::remove(refFrame.c_str());
    std::remove(svoFrame.c_str());
  }
  EXPECT_NE(cameraOf(a).find("\"up\":[0.196116135,0.980580676,0],\"fov\":45"), std::string::npos)
      << "the last frame is the last keyframe, its fov the default: " << a;

  const std::string bad = tmp("kf_bad.json");
  std::ofstream(bad) << R"({"keyframes":[{"eye":[0,0,1],"target":[0,0,0],"up":[0,0,1]}]})";
  const std::string badOut = tmp("kf_bad.png");
  EXPECT_EQ(run(kWuson + " -o " + badOut + " --frames 2 --path " + bad), 3);
  const int st = std::system((kRender + " " + svo + " -o " + badOut + " --frames 2 --path " + bad + " >/dev/null 2>&1").c_str());
  EXPECT_TRUE(WIFEXITED(st) && WEXITSTATUS(st) == 3) << st;
  EXPECT_EQ(run(kWuson + " -o " + badOut + " --frames 2 --path " + tmp("kf_missing.json")), 2);
  EXPECT_EQ(run(kWuson + " -o " + badOut + " --frames 2 --path " + keys + " --target 0,0,0"), 1);
  EXPECT_FALSE(exists(tmp("kf_bad_0000.png")));
  for (const std::string& f : {keys, svo, refStats, svoStats, bad}) std::remove(f.c_str());
}

TEST(SvoReferenceCli, ExitCodes) {
  if (!exists(kRef)) GTEST_SKIP() << "svo-reference not built";
  const std::string out = tmp("never.png");
  EXPECT_EQ(run(""), 1);                                         // no input
  EXPECT_EQ(run(kWuson), 1);                                     // no output
  EXPECT_EQ(run(kWuson + " -o " + out + " --frobnicate"), 1);    // unknown flag
  EXPECT_EQ(run(kWuson + " -o " + out + " --fov 0"), 1);         // bad camera value
  EXPECT_EQ(run("/nonexistent/m.obj -o " + out), 2);             // unreadable mesh
  EXPECT_EQ(run(std::string(SVO_TEST_DATA_DIR) + "/golden_v1_0.svo -o " + out), 5);  // not a mesh format
  if (exists(SVO_ASSIMP_MODELS_DIR "/OBJ/point_cloud.obj")) {
    EXPECT_EQ(run(SVO_ASSIMP_MODELS_DIR "/OBJ/point_cloud.obj -o " + out), 3);  // no faces
  }
  if (exists(kWuson)) {
    EXPECT_EQ(run(kWuson + " -o /nonexistent/dir/out.png"), 2);  // output not writable
    // Outputs are all or nothing: a stats file or depth image that cannot be written leaves no
    // colour image either.
    EXPECT_EQ(run(kWuson + " -o " + out + " --width 32 --height 24 --stats /nonexistent/dir/s.json"), 2);
    EXPECT_EQ(run(kWuson + " -o " + out + " --width 32 --height 24 --depth /nonexistent/dir/d.exr"), 2);
  }
  EXPECT_FALSE(exists(out));
}

}  // namespace
}  // namespace svo::reference
