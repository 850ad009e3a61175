// svo-render --lod auto end to end: every policy runs a sequence and reports its per-frame LOD
// statistics; bad LOD flags are usage errors (exit 1). Skipped when svo-render is not built.
#include "shapes.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>
#include <iterator>
#include <string>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

namespace {

const std::string kRender = SVO_BINARY_DIR "/cli/svo-render";

std::string tempDir() {
  static const std::string d = [] {
    const std::string t = ::testing::TempDir() + "svo_lod_cli_" + std::to_string(::getpid());
    ::mkdir(t.c_str(), 0755);
    return t + "/";
  }();
  return d;
}

int runRender(const std::string& args) {
  const std::string cmd = kRender + " " + args + " >/dev/null 2>&1";
  const int st = std::system(cmd.c_str());
  return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

std::string readAll(const std::string& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

}  // namespace

TEST(LodCli, AutoLodSequencesReportStatistics) {
  struct stat st {};
  if (::stat(kRender.c_str(), &st) != 0) GTEST_SKIP() << kRender << " not built";
  const std::string svo = tempDir() + "sphere.svo";
  ASSERT_FALSE(svo::format::writeFile(svo::test::sphereShell(32), svo));
  const std::string base = svo + " -o " + tempDir() + "f.png --width 96 --height 72 -q";
  for (const char* policy : {"distance", "fill-approx", "fill-accurate", "screen-error"}) {
    const std::string stats = tempDir() + "stats_" + policy + ".json";
    ASSERT_EQ(runRender(base + " --lod auto --policy " + policy + " --frames 4 --path dolly --stats " + stats), 0)
        << policy;
    const std::string json = readAll(stats);
    std::size_t lines = 0, pos = 0;
    while ((pos = json.find("\"policy\":\"" + std::string(policy) + "\"", pos)) != std::string::npos) {
      ++lines;
      ++pos;
    }
    EXPECT_EQ(lines, 4u) << json;
    for (const char* field : {"\"pattern_node\":", "\"fill_rate\":", "\"eval_ms\":", "\"lambda\":"})
      EXPECT_NE(json.find(field), std::string::npos) << field;
    if (std::string(policy) == "fill-accurate") {
      EXPECT_EQ(json.find("\"pattern_node\":0,"), std::string::npos) << json;
    }
  }
  // Frame reuse and the paper's fill parameters on a single image.
  EXPECT_EQ(runRender(base + " --lod auto --policy fill-accurate --reuse-frame --max-rate 16 --fill-x 1"), 0);
  // Usage errors: LOD options without --lod auto, bad values, conflicting --lod forms.
  EXPECT_EQ(runRender(base + " --policy screen-error"), 1);
  EXPECT_EQ(runRender(base + " --lod auto --policy nearest"), 1);
  EXPECT_EQ(runRender(base + " --lod auto --pixel-target 0"), 1);
  EXPECT_EQ(runRender(base + " --lod auto --max-rate 2"), 1);  // < 4 x min-rate
  EXPECT_EQ(runRender(base + " --lod auto --dwell"), 1);
  EXPECT_EQ(runRender(base + " --lod auto --frames 3 --lod-from 0 --lod-to 1"), 1);
}

// --granularity node (docs/LOD.md "Node granularity"): each frame's stats say so, the picture
// differs from object granularity's, and what it cannot draw is a usage error.
TEST(LodCli, NodeGranularity) {
  struct stat st {};
  if (::stat(kRender.c_str(), &st) != 0) GTEST_SKIP() << kRender << " not built";
  const std::string svo = tempDir() + "sphere_node.svo";
  ASSERT_FALSE(svo::format::writeFile(svo::test::sphereShell(32), svo));
  const std::string base = svo + " --width 96 --height 72 -q";
  const std::string stats = tempDir() + "stats_node.json";
  for (const char* policy : {"screen-error", "distance"}) {
    ASSERT_EQ(runRender(base + " -o " + tempDir() + "n.png --lod auto --granularity node --policy " + policy +
                        " --frames 3 --path dolly --stats " + stats),
              0)
        << policy;
    const std::string json = readAll(stats);
    std::size_t lines = 0, pos = 0;
    while ((pos = json.find("\"granularity\":\"node\"", pos)) != std::string::npos) {
      ++lines;
      ++pos;
    }
    EXPECT_EQ(lines, 3u) << json;
  }
  const std::string img = tempDir() + "one.png";
  ASSERT_EQ(runRender(base + " -o " + img + " --lod auto --granularity node --pixel-target 2"), 0);
  // Object granularity draws the whole sphere at the nearest point's lambda; node granularity
  // draws its far side coarser, so the two images differ.
  const std::string obj = tempDir() + "obj.png";
  ASSERT_EQ(runRender(base + " -o " + obj + " --lod auto --granularity object --pixel-target 2"), 0);
  EXPECT_FALSE(readAll(img).empty());
  EXPECT_NE(readAll(img), readAll(obj));
  const std::string out = " -o " + tempDir() + "bad.png";
  EXPECT_EQ(runRender(base + out + " --granularity node"), 1);  // needs --lod auto
  EXPECT_EQ(runRender(base + out + " --lod auto --granularity tile"), 1);
  EXPECT_EQ(runRender(base + out + " --lod auto --granularity node --policy fill-approx"), 1);
  EXPECT_EQ(runRender(base + out + " --lod auto --granularity node --transition cross-fade"), 1);
  EXPECT_EQ(runRender(base + out + " --lod auto --granularity node --fov 30 --up-axis +z --eye 0,3,0.5 --target 0,0,0"), 0);
}

// --scene with --granularity node: every instance its own node-granular function (sceneNodeLods);
// a scene budget is refused.
TEST(LodCli, SceneNodeGranularity) {
  struct stat st {};
  if (::stat(kRender.c_str(), &st) != 0) GTEST_SKIP() << kRender << " not built";
  const std::string svo = tempDir() + "scene_sphere.svo";
  ASSERT_FALSE(svo::format::writeFile(svo::test::sphereShell(32), svo));
  const std::string scene = tempDir() + "node_scene.json";
  {
    std::ofstream f(scene);
    f << R"({"format":"svo-scene","version":1,"objects":[{"name":"s","file":"scene_sphere.svo"}],"instances":[)"
      << R"({"object":"s","transform":[1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1],"id":1},)"
      << R"({"object":"s","transform":[0.5,0,0,0,0,0.5,0,0,0,0,0.5,0,2,0,0,1],"id":2}]})";
  }
  const std::string stats = tempDir() + "scene_node.json";
  ASSERT_EQ(runRender("--scene " + scene + " -o " + tempDir() + "sn.png --width 96 --height 72 -q --lod auto "
                      "--granularity node --frames 2 --path orbit --stats " + stats),
            0);
  const std::string json = readAll(stats);
  std::size_t lines = 0, pos = 0;
  while ((pos = json.find("\"granularity\":\"node\"", pos)) != std::string::npos) {
    ++lines;
    ++pos;
  }
  EXPECT_EQ(lines, 2u) << json;
  EXPECT_NE(json.find("\"instances_total\":2"), std::string::npos) << json;
  EXPECT_EQ(runRender("--scene " + scene + " -o " + tempDir() + "sb.png --width 96 --height 72 -q --granularity node "
                      "--budget-voxels 1000"),
            1);
}
