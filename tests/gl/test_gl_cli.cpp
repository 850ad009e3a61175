// svo-render --backend gl: the same node ids and statistics as the CPU backend, and clean
// usage errors. Skips when the tool was not built.
#include "gl_test_util.h"

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iterator>
#include <sys/wait.h>

namespace {

std::string tool() { return std::string(SVO_BINARY_DIR) + "/cli/svo-render"; }

int run(const std::string& args) {
  const std::string cmd = tool() + " " + args + " >/dev/null 2>&1";
  const int st = std::system(cmd.c_str());
  return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

std::vector<char> slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::vector<char>(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

}  // namespace

TEST(GlCli, BackendGlMatchesCpu) {
  SVO_GL_OR_SKIP(gl);
  (void)gl;
  if (!std::ifstream(tool()).good()) GTEST_SKIP() << "svo-render not built";
  const std::string in = std::string(SVO_TEST_DATA_DIR) + "/golden_v1_0.svo";
  const std::string dir = ::testing::TempDir();
  const std::string common = in + " --width 96 --height 64 --frames 2 --lod-from 2.2 --lod-to 2.6";
  ASSERT_EQ(run(common + " -o " + dir + "c.png --ids " + dir + "c.raw --stats " + dir + "c.json"), 0);
  for (const char* p : {"compute", "raster"}) {
    const std::string tag = std::string("g") + p;
    ASSERT_EQ(run(common + " --backend gl --gl-pipeline " + p + " -o " + dir + tag + ".png --ids " + dir + tag +
                  ".raw --stats " + dir + tag + ".json"),
              0)
        << p;
    for (int k = 0; k < 2; ++k) {
      char suffix[16];
      std::snprintf(suffix, sizeof suffix, "_%04d.raw", k);
      const std::vector<char> a = slurp(dir + "c" + suffix), b = slurp(dir + tag + suffix);
      ASSERT_EQ(a.size(), 96u * 64u * 4u);
      ASSERT_EQ(b.size(), a.size());
      std::size_t differ = 0;
      for (std::size_t i = 0; i < a.size(); i += 4) differ += std::memcmp(&a[i], &b[i], 4) != 0 ? 1 : 0;
      EXPECT_LE(differ, 96u * 64u / 200u) << p << " frame " << k;  // <= 0.5% of pixels
    }
    EXPECT_FALSE(slurp(dir + tag + ".json").empty());
  }
  EXPECT_EQ(run(in + " -o " + dir + "x.png --gl-pipeline raster"), 1);  // needs --backend gl
  EXPECT_EQ(run(in + " -o " + dir + "x.png --backend gl --gl-pipeline mesh"), 1);
  EXPECT_EQ(run(in + " -o " + dir + "x.png --backend vulkan"), 1);
}

// --granularity node --backend gl: both pipelines draw the CPU backend's node-granular frames
// (ids on all but <= 0.5% of pixels, along a dolly that sweeps the levels), and so does the GL
// scene renderer for --scene (its stats lines carry the granularity); a node-granular run
// with a scene budget stays a usage error (exit 1) that writes nothing.
TEST(GlCli, NodeGranularityOnBothPipelinesAndScenes) {
  SVO_GL_OR_SKIP(gl);
  (void)gl;
  if (!std::ifstream(tool()).good()) GTEST_SKIP() << "svo-render not built";
  const std::string in = std::string(SVO_TEST_DATA_DIR) + "/golden_v1_0.svo";
  const std::string dir = ::testing::TempDir();
  const std::string common =
      in + " --width 96 --height 64 --frames 3 --path dolly --lod auto --granularity node --pixel-target 2";
  ASSERT_EQ(run(common + " -o " + dir + "nc.png --ids " + dir + "nc.raw --stats " + dir + "nc.json"), 0);
  for (const char* pipeline : {"compute", "raster"}) {
    const std::string name = std::string("n") + pipeline;
    ASSERT_EQ(run(common + " --backend gl --gl-pipeline " + pipeline + " -o " + dir + name + ".png --ids " + dir +
                  name + ".raw --stats " + dir + name + ".json"),
              0)
        << pipeline;
    for (int k = 0; k < 3; ++k) {
      char suffix[16];
      std::snprintf(suffix, sizeof suffix, "_%04d.raw", k);
      const std::vector<char> a = slurp(dir + "nc" + suffix), b = slurp(dir + name + suffix);
      ASSERT_EQ(a.size(), 96u * 64u * 4u);
      ASSERT_EQ(b.size(), a.size()) << pipeline;
      std::size_t differ = 0, covered = 0;
      for (std::size_t i = 0; i < a.size(); i += 4) {
        differ += std::memcmp(&a[i], &b[i], 4) != 0 ? 1 : 0;
        covered += (a[i] | a[i + 1] | a[i + 2] | a[i + 3]) != 0 ? 1 : 0;
      }
      EXPECT_GT(covered, 0u) << pipeline << " frame " << k;
      EXPECT_LE(differ, 96u * 64u / 200u) << pipeline << " frame " << k;
    }
    const std::vector<char> js = slurp(dir + name + ".json");
    EXPECT_NE(std::string(js.begin(), js.end()).find("\"granularity\":\"node\""), std::string::npos) << pipeline;
  }
  // Scenes: the GL scene renderer draws each instance's node cut as the CPU scene renderer does.
  const std::string scene = dir + "gl_cli_node_scene.json";
  {
    std::ofstream f(scene);
    f << "{\"format\":\"svo-scene\",\"version\":1,\"objects\":[{\"name\":\"g\",\"file\":\"" << in << "\"}],\n"
      << "\"instances\":[{\"object\":\"g\",\"id\":3}]}\n";
  }
  const std::string sceneArgs = "--scene " + scene + " --width 48 --height 32 --lod auto --granularity node";
  ASSERT_EQ(run(sceneArgs + " -o " + dir + "nsc.png --ids " + dir + "nsc.raw --stats " + dir + "nsc.json"), 0);
  ASSERT_EQ(run(sceneArgs + " --backend gl -o " + dir + "nsg.png --ids " + dir + "nsg.raw --stats " + dir + "nsg.json"),
            0);
  const std::vector<char> a = slurp(dir + "nsc.raw"), b = slurp(dir + "nsg.raw");
  ASSERT_EQ(a.size(), 48u * 32u * 4u);
  ASSERT_EQ(b.size(), a.size());
  std::size_t differ = 0, covered = 0;
  for (std::size_t i = 0; i < a.size(); i += 4) {
    differ += std::memcmp(&a[i], &b[i], 4) != 0 ? 1 : 0;
    covered += (a[i] | a[i + 1] | a[i + 2] | a[i + 3]) != 0 ? 1 : 0;
  }
  EXPECT_GT(covered, 0u);
  EXPECT_LE(differ, 48u * 32u / 200u);
  const std::vector<char> js = slurp(dir + "nsg.json");
  EXPECT_NE(std::string(js.begin(), js.end()).find("\"granularity\":\"node\""), std::string::npos);
  const std::string out = dir + "nsb.png";
  std::remove(out.c_str());
  EXPECT_EQ(run(sceneArgs + " --backend gl --budget-voxels 1000 -o " + out), 1);
  EXPECT_FALSE(std::ifstream(out).good()) << "no output";
}

// Without any EGL vendor (an empty glvnd vendor list) no context can be created: svo-render
// --backend gl says so and exits with code 5 (unsupported: the context's ErrorCode::Unsupported
// through cli::exitCodeFor; it was 4 before the CLIs mapped codes), writes no image, and the CPU backend
// in the same environment still renders.
TEST(GlCli, NoContextIsAClearError) {
  if (!std::ifstream(tool()).good()) GTEST_SKIP() << "svo-render not built";
  const std::string in = std::string(SVO_TEST_DATA_DIR) + "/golden_v1_0.svo";
  const std::string dir = ::testing::TempDir();
  const std::string out = dir + "noegl.png", err = dir + "noegl.txt";
  std::remove(out.c_str());
  const std::string env = "__EGL_VENDOR_LIBRARY_FILENAMES=/nonexistent.json ";
  const std::string cmd =
      env + tool() + " " + in + " -o " + out + " --width 32 --height 24 --backend gl >/dev/null 2>" + err;
  const int st = std::system(cmd.c_str());
  ASSERT_TRUE(WIFEXITED(st));
  EXPECT_EQ(WEXITSTATUS(st), 5);
  const std::vector<char> msg = slurp(err);
  const std::string text(msg.begin(), msg.end());
  EXPECT_EQ(text.rfind("svo-render error: --backend gl: ", 0), 0u) << text;
  EXPECT_NE(text.find("EGL"), std::string::npos) << text;
  EXPECT_FALSE(std::ifstream(out).good()) << "no partial output";
  const std::string cpu = env + tool() + " " + in + " -o " + out + " --width 32 --height 24 >/dev/null 2>&1";
  const int st2 = std::system(cpu.c_str());
  ASSERT_TRUE(WIFEXITED(st2));
  EXPECT_EQ(WEXITSTATUS(st2), 0);
  EXPECT_TRUE(std::ifstream(out).good());
}

TEST(GlCli, SceneBackendGlMatchesCpu) {
  SVO_GL_OR_SKIP(gl);
  (void)gl;
  if (!std::ifstream(tool()).good()) GTEST_SKIP() << "svo-render not built";
  const std::string dir = ::testing::TempDir();
  const std::string golden = std::string(SVO_TEST_DATA_DIR) + "/golden_v1_0.svo";
  const std::string scene = dir + "gl_cli_scene.json";
  {
    std::ofstream f(scene);
    f << "{\"format\":\"svo-scene\",\"version\":1,\"objects\":[{\"name\":\"g\",\"file\":\"" << golden << "\"}],\n"
      << "\"instances\":[{\"object\":\"g\",\"id\":3},\n"
      << " {\"object\":\"g\",\"transform\":[0,0,-1.5,0, 0,1.5,0,0, 1.5,0,0,0, 1.2,0,0.3,1],\"id\":4}]}\n";
  }
  const std::string common = "--scene " + scene + " --width 96 --height 64 --lod 2.5";
  ASSERT_EQ(run(common + " -o " + dir + "sc.png --instance-ids " + dir + "sc.raw"), 0);
  ASSERT_EQ(run(common + " --backend gl -o " + dir + "sg.png --instance-ids " + dir + "sg.raw"), 0);
  const std::vector<char> a = slurp(dir + "sc.raw"), b = slurp(dir + "sg.raw");
  ASSERT_EQ(a.size(), 96u * 64u * 4u);
  ASSERT_EQ(b.size(), a.size());
  std::size_t differ = 0, covered = 0;
  for (std::size_t i = 0; i < a.size(); i += 4) {
    differ += std::memcmp(&a[i], &b[i], 4) != 0 ? 1 : 0;
    covered += a[i] != 0 ? 1 : 0;
  }
  EXPECT_GT(covered, 200u);
  EXPECT_LE(differ, 96u * 64u / 200u);  // <= 0.5% of pixels (0 on llvmpipe)
  EXPECT_EQ(run(common + " --backend gl --gl-pipeline raster -o " + dir + "sx.png"), 1);

  // The cross-fade (two passes through either backend, blended on the CPU): the same ids.
  const std::string fade = common + " --transition cross-fade";
  ASSERT_EQ(run(fade + " -o " + dir + "fc.png --instance-ids " + dir + "fc.raw"), 0);
  ASSERT_EQ(run(fade + " --backend gl -o " + dir + "fg.png --instance-ids " + dir + "fg.raw"), 0);
  const std::vector<char> c = slurp(dir + "fc.raw"), g = slurp(dir + "fg.raw");
  ASSERT_EQ(c.size(), a.size());
  ASSERT_EQ(g.size(), a.size());
  differ = covered = 0;
  for (std::size_t i = 0; i < c.size(); i += 4) {
    differ += std::memcmp(&c[i], &g[i], 4) != 0 ? 1 : 0;
    covered += c[i] != 0 ? 1 : 0;
  }
  EXPECT_GT(covered, 200u);
  EXPECT_LE(differ, 96u * 64u / 200u);
  EXPECT_TRUE(std::ifstream(dir + "fg.png").good());
}
