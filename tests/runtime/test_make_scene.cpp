// scripts/make-scene (the seeded scene generator) as a user runs it: the same seed gives the
// same bytes, the file loads with loadSceneFile, and every instance stands on the ground inside
// the region with a yaw about the up axis and a scale in the range.
#include "../common/run_command.h"
#include "shapes.h"
#include "svo/runtime/scene_file.h"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

using namespace svo;
using namespace svo::runtime;
namespace fs = std::filesystem;

namespace {

const std::string kScript = std::string(SVO_TEST_DATA_DIR) + "/../../scripts/make-scene";

using ScriptRun = test::CommandResult;

ScriptRun run(const std::string& args) { return test::runCommand("python3 '" + kScript + "' " + args); }

std::string slurp(const std::string& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

class MakeScene : public ::testing::Test {
 protected:
  void SetUp() override {
    if (std::system("python3 -c 'import sys' >/dev/null 2>&1") != 0) GTEST_SKIP() << "python3 not found";
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = ::testing::TempDir() + "svo_makescene_" + std::to_string(::getpid()) + "_" + info->name();
    fs::remove_all(dir_);
    fs::create_directories(dir_ + "/objs");
    fs::create_directories(dir_ + "/scenes");
    // The sphere spans [-1,1]^3 (its bounds' bottom is at -0.8 on every axis); the box is offset.
    ASSERT_FALSE(format::writeFile(test::sphereShell(16), dir_ + "/objs/sphere.svo"));
    ASSERT_FALSE(format::writeFile(test::solidBox(8), dir_ + "/objs/box.svo"));
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string dir_;
};

}  // namespace

TEST_F(MakeScene, SeededDeterministicAndLoadable) {
  const std::string objs = dir_ + "/objs/sphere.svo " + dir_ + "/objs/box.svo";
  const std::string common = " --objects " + objs + " --count 200 --region -50 -20 50 20 --scale-range 0.5 3";
  const std::string a = dir_ + "/scenes/a.json", b = dir_ + "/scenes/b.json", c = dir_ + "/scenes/c.json";
  ScriptRun r = run(common + " --seed 7 -o " + a);
  ASSERT_EQ(r.code, 0) << r.out;
  ASSERT_EQ(run(common + " --seed 7 -o " + b).code, 0);
  ASSERT_EQ(run(common + " --seed 8 -o " + c).code, 0);
  EXPECT_EQ(slurp(a), slurp(b)) << "same seed, same bytes";
  EXPECT_NE(slurp(a), slurp(c)) << "another seed, another scene";

  Scene scene;
  SceneFileInfo info;
  const Error e = loadSceneFile(a, &scene, &info);
  ASSERT_TRUE(e.ok()) << e.message;
  EXPECT_EQ(scene.instanceCount(), 200u);
  EXPECT_EQ(info.distinct_files, 2u);
  EXPECT_EQ(info.description.objects[0].file, "../objs/sphere.svo") << "relative to the scene's directory";
  std::size_t uses[2] = {0, 0};
  for (std::size_t i = 0; i < info.instance_handles.size(); ++i) {
    const InstanceRecord& rec = scene.instance(info.instance_handles[i]);
    EXPECT_EQ(rec.user_id, i + 1);
    ++uses[info.description.instances[i].object];
    const Transform& t = rec.to_world;
    // Up axis y: the up column is (0, s, 0), and x/z columns have no y component (a yaw only).
    const float s = t.m[5];
    EXPECT_GE(s, 0.5f - 1e-5f);
    EXPECT_LE(s, 3.0f + 1e-5f);
    EXPECT_EQ(t.m[1], 0.0f);
    EXPECT_EQ(t.m[9], 0.0f);
    EXPECT_NEAR(t.m[0] * t.m[0] + t.m[2] * t.m[2], s * s, 1e-4f * s * s) << "uniform scale";
    // The object's bounds stand on the ground (y = 0), their footprint centre in the region.
    const Bounds w = transformBounds(t, scene.object(rec.object).bounds());
    EXPECT_NEAR(w.min.y, 0.0f, 1e-4f) << i;
    const glm::vec3 centre = w.center();
    EXPECT_GE(centre.x, -50.0f - 1e-3f);
    EXPECT_LE(centre.x, 50.0f + 1e-3f);
    EXPECT_GE(centre.z, -20.0f - 1e-3f);
    EXPECT_LE(centre.z, 20.0f + 1e-3f);
  }
  EXPECT_GT(uses[0], 50u) << "both objects are drawn";
  EXPECT_GT(uses[1], 50u);
}

TEST_F(MakeScene, UpZPutsTheBoundsOnZ) {
  const std::string a = dir_ + "/scenes/z.json";
  ASSERT_EQ(run("--objects " + dir_ + "/objs/box.svo --count 20 --seed 1 --size 10 --up z --ground 2 -o " + a).code, 0);
  Scene scene;
  SceneFileInfo info;
  const Error e = loadSceneFile(a, &scene, &info);
  ASSERT_TRUE(e.ok()) << e.message;
  for (InstanceHandle h : info.instance_handles) {
    const Transform& t = scene.instance(h).to_world;
    EXPECT_EQ(t.m[2], 0.0f);  // x column has no z component
    EXPECT_EQ(t.m[6], 0.0f);
    const Bounds w = transformBounds(t, scene.object(scene.instance(h).object).bounds());
    EXPECT_NEAR(w.min.z, 2.0f, 1e-4f);
  }
}

TEST_F(MakeScene, BadInputFailsWithoutOutput) {
  const std::string out = dir_ + "/scenes/bad.json";
  struct Case {
    std::string args;
    int code;
    const char* says;
  };
  const std::vector<Case> cases = {
      {"--objects " + dir_ + "/objs/none.svo --count 3", 2, "none.svo: cannot open"},
      {"--objects " + std::string(SVO_TEST_DATA_DIR) + "/not_svo.txt --count 3", 3, "not_svo.txt: invalid magic"},
      {"--objects " + dir_ + "/objs/box.svo --count -1", 1, "--count -1"},
      {"--objects " + dir_ + "/objs/box.svo --count 3 --scale-range 2 1", 1, "--scale-range"},
      {"--objects " + dir_ + "/objs/box.svo --count 3 --size 5 --region 0 0 1 1", 1, "mutually exclusive"},
  };
  for (const Case& c : cases) {
    const ScriptRun r = run(c.args + " -o " + out);
    EXPECT_EQ(r.code, c.code) << c.args << "\n" << r.out;
    EXPECT_NE(r.out.find(c.says), std::string::npos) << r.out;
    EXPECT_TRUE(fs::is_empty(dir_ + "/scenes")) << c.args;
  }
}
