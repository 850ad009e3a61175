// scripts/make-terrain (the seeded heightfield terrain generator) as a user runs it: the same
// seed gives the same bytes, the PLY is well formed with the counts --grid/--triangles promise,
// bad arguments fail with the documented exit code and no output, and svo-bake (when built beside
// the tests) bakes a terrain into a non-empty object.
#include "../common/run_command.h"
#include "svo/runtime/object.h"

#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <string>
#include <vector>

using namespace svo;
using namespace svo::runtime;
namespace fs = std::filesystem;

namespace {

const std::string kScript = std::string(SVO_TEST_DATA_DIR) + "/../../scripts/make-terrain";

using ScriptRun = test::CommandResult;
using test::runCommand;

ScriptRun run(const std::string& args) { return runCommand("python3 '" + kScript + "' " + args); }

std::string slurp(const std::string& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// The parts of the PLY the generator promises: counts, and the data exactly as long as they say.
struct Ply {
  std::size_t vertices = 0, faces = 0;
  std::vector<float> xyz;
  std::set<std::uint32_t> colours;  // 0xRRGGBB
  bool facesValid = true;           // every face: 3 indices, each < vertices
};

::testing::AssertionResult readPly(const std::string& path, Ply* ply) {
  const std::string s = slurp(path);
  const std::string end = "end_header\n";
  const std::size_t h = s.find(end);
  if (h == std::string::npos) return ::testing::AssertionFailure() << path << ": no end_header";
  const std::string head = s.substr(0, h);
  const std::string expect =
      "ply\nformat binary_little_endian 1.0\n"
      "property float x\nproperty float y\nproperty float z\n"
      "property uchar red\nproperty uchar green\nproperty uchar blue\n"
      "property list uchar int vertex_indices\n";
  std::istringstream lines(head);
  std::string line, props;
  while (std::getline(lines, line)) {
    if (line.rfind("element vertex ", 0) == 0) ply->vertices = std::stoull(line.substr(15));
    else if (line.rfind("element face ", 0) == 0) ply->faces = std::stoull(line.substr(13));
    else if (line.rfind("comment ", 0) != 0) props += line + "\n";
  }
  if (props != expect) return ::testing::AssertionFailure() << path << ": header\n" << head;
  const std::size_t data = h + end.size();
  if (s.size() != data + 15 * ply->vertices + 13 * ply->faces)
    return ::testing::AssertionFailure() << path << ": " << s.size() << " bytes, the counts need "
                                         << data + 15 * ply->vertices + 13 * ply->faces;
  ply->xyz.resize(3 * ply->vertices);
  for (std::size_t i = 0; i < ply->vertices; ++i) {
    const char* v = s.data() + data + 15 * i;
    std::memcpy(&ply->xyz[3 * i], v, 12);  // little-endian host (the tests run on x86-64/arm64)
    const auto* c = reinterpret_cast<const unsigned char*>(v + 12);
    ply->colours.insert(std::uint32_t{c[0]} << 16 | std::uint32_t{c[1]} << 8 | c[2]);
  }
  for (std::size_t f = 0; f < ply->faces; ++f) {
    const char* p = s.data() + data + 15 * ply->vertices + 13 * f;
    std::int32_t idx[3];
    std::memcpy(idx, p + 1, 12);
    if (p[0] != 3) ply->facesValid = false;
    for (std::int32_t k : idx)
      if (k < 0 || static_cast<std::size_t>(k) >= ply->vertices) ply->facesValid = false;
  }
  return ::testing::AssertionSuccess();
}

class MakeTerrain : public ::testing::Test {
 protected:
  void SetUp() override {
    if (std::system("python3 -c 'import sys' >/dev/null 2>&1") != 0) GTEST_SKIP() << "python3 not found";
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = ::testing::TempDir() + "svo_maketerrain_" + std::to_string(::getpid()) + "_" + info->name();
    fs::remove_all(dir_);
    fs::create_directories(dir_ + "/out");
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string dir_;
};

}  // namespace

TEST_F(MakeTerrain, SeededDeterministicAndWellFormed) {
  const std::string a = dir_ + "/out/a.ply", b = dir_ + "/out/b.ply", c = dir_ + "/out/c.ply";
  const ScriptRun r = run("--grid 65 --seed 7 --size 40 --height 6 -o " + a);
  ASSERT_EQ(r.code, 0) << r.out;
  ASSERT_EQ(run("--grid 65 --seed 7 --size 40 --height 6 -o " + b).code, 0);
  ASSERT_EQ(run("--grid 65 --seed 8 --size 40 --height 6 -o " + c).code, 0);
  EXPECT_EQ(slurp(a), slurp(b)) << "same seed, same bytes";
  EXPECT_NE(slurp(a), slurp(c)) << "another seed, another terrain";

  Ply ply;
  ASSERT_TRUE(readPly(a, &ply));
  EXPECT_EQ(ply.vertices, 65u * 65u);
  EXPECT_EQ(ply.faces, 2u * 64u * 64u);
  EXPECT_TRUE(ply.facesValid);
  // Up z: x, y on the 40 x 40 ground square centred at 0, heights spanning exactly [0, 6].
  float zmin = 1e30f, zmax = -1e30f;
  for (std::size_t i = 0; i < ply.vertices; ++i) {
    EXPECT_GE(ply.xyz[3 * i], -20.0f);
    EXPECT_LE(ply.xyz[3 * i], 20.0f);
    EXPECT_GE(ply.xyz[3 * i + 1], -20.0f);
    EXPECT_LE(ply.xyz[3 * i + 1], 20.0f);
    zmin = std::min(zmin, ply.xyz[3 * i + 2]);
    zmax = std::max(zmax, ply.xyz[3 * i + 2]);
  }
  EXPECT_EQ(zmin, 0.0f);
  EXPECT_NEAR(zmax, 6.0f, 1e-5f);
  EXPECT_GT(ply.colours.size(), 20u) << "colours vary with height and slope";
}

TEST_F(MakeTerrain, TrianglesPicksTheSmallestGridAndUpY) {
  Ply p2000, p2049;
  // 2*(G-1)^2 >= N: G = 33 gives exactly 2048 triangles, 2049 needs G = 34.
  ASSERT_EQ(run("--triangles 2000 -o " + dir_ + "/out/t1.ply").code, 0);
  ASSERT_EQ(run("--triangles 2049 --up y -o " + dir_ + "/out/t2.ply").code, 0);
  ASSERT_TRUE(readPly(dir_ + "/out/t1.ply", &p2000));
  ASSERT_TRUE(readPly(dir_ + "/out/t2.ply", &p2049));
  EXPECT_EQ(p2000.vertices, 33u * 33u);
  EXPECT_EQ(p2000.faces, 2048u);
  EXPECT_EQ(p2049.vertices, 34u * 34u);
  EXPECT_EQ(p2049.faces, 2u * 33u * 33u);
  // --up y with the defaults (size 100, height 15): y is the height, x and z the ground.
  float ymin = 1e30f, ymax = -1e30f;
  for (std::size_t i = 0; i < p2049.vertices; ++i) {
    ymin = std::min(ymin, p2049.xyz[3 * i + 1]);
    ymax = std::max(ymax, p2049.xyz[3 * i + 1]);
    EXPECT_LE(std::abs(p2049.xyz[3 * i + 2]), 50.0f);
  }
  EXPECT_EQ(ymin, 0.0f);
  EXPECT_NEAR(ymax, 15.0f, 1e-4f);
}

TEST_F(MakeTerrain, BadInputFailsWithoutOutput) {
  const std::string out = dir_ + "/out/bad.ply";
  struct Case {
    std::string args;
    int code;
    const char* says;
  };
  const std::vector<Case> cases = {
      {"--grid 1 -o " + out, 1, "--grid 1 is outside"},
      {"--grid -5 -o " + out, 1, "--grid -5 is outside"},
      {"--triangles 0 -o " + out, 1, "--triangles 0 is outside"},
      {"--grid 9 --triangles 9 -o " + out, 1, "not allowed with"},
      {"-o " + out, 1, "required"},
      {"--grid 9 --size 0 -o " + out, 1, "--size"},
      {"--grid 9 --roughness 1.5 -o " + out, 1, "--roughness"},
      {"--grid 9 -o " + dir_ + "/none/t.ply", 2, "none/t.ply: the directory"},
      // OUT is a directory: the temporary is written, the rename fails, and the temporary goes.
      {"--grid 9 -o " + dir_ + "/out", 2, "out: cannot write"},
  };
  for (const Case& c : cases) {
    const ScriptRun r = run(c.args);
    EXPECT_EQ(r.code, c.code) << c.args << "\n" << r.out;
    EXPECT_NE(r.out.find(c.says), std::string::npos) << r.out;
    EXPECT_TRUE(fs::is_empty(dir_ + "/out")) << c.args;
  }
  EXPECT_EQ(std::vector<fs::path>(fs::directory_iterator(dir_), fs::directory_iterator()),
            std::vector<fs::path>{fs::path(dir_ + "/out")})
      << "no temporary left beside a failed output";
}

TEST_F(MakeTerrain, SvoBakeBakesIt) {
  const std::string bake = SVO_BINARY_DIR "/cli/svo-bake";
  struct stat st {};
  if (::stat(bake.c_str(), &st) != 0) GTEST_SKIP() << "svo-bake not built";
  const std::string ply = dir_ + "/out/t.ply", svo = dir_ + "/out/t.svo";
  ASSERT_EQ(run("--grid 65 --seed 3 -o " + ply).code, 0);
  const ScriptRun r = runCommand(bake + " " + ply + " -o " + svo + " --resolution 64 --up-axis +z --quiet");
  ASSERT_EQ(r.code, 0) << r.out;
  SvoObject obj;
  const svo::runtime::Error e = SvoObject::open(svo, &obj);
  ASSERT_FALSE(e) << e.message;
  // A heightfield over the whole 64 x 64 ground: at least one leaf in every column.
  EXPECT_GE(obj.header().leaf_count, 64u * 64u);
  const Bounds b = obj.bounds();
  EXPECT_NEAR(b.min.x, -50.0f, 1e-3f);
  EXPECT_NEAR(b.max.y, 50.0f, 1e-3f);
  EXPECT_NEAR(b.min.z, 0.0f, 1e-3f);
  EXPECT_NEAR(b.max.z, 15.0f, 1e-3f);
  EXPECT_EQ(obj.upAxis(), format::UpAxis::PosZ);
}
