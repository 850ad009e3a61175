// svo-bake --plan's brick triangle files from the command line (docs/BAKE.md, "Brick triangle
// files"): plan + bricks + merge from the triangle files equal svo-bake -o (a PLY with vertex
// colours, streamed, binary and ASCII; an OBJ; a textured glTF; slab and cube); a brick job does
// not open the input; a missing, corrupt, truncated or misplaced triangle or scene file is refused
// naming it (exit 2 / 3) with no brick file; a manifest without triangle files still works.
#include "bake_cli_util.h"
#include "brick_triangles_test_util.h"

#include <filesystem>
#include <fstream>

#include <nlohmann/json.hpp>

namespace svo::bake::clitest {
namespace {

nlohmann::json readJson(const std::string& p) {
  std::ifstream f(p);
  return nlohmann::json::parse(f);
}

void writeBytes(const std::string& p, const std::vector<std::uint8_t>& b) {
  std::ofstream f(p, std::ios::binary | std::ios::trunc);
  f.write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(b.size()));
}

// Plans, bakes every brick, merges; the merged bytes.
std::vector<std::uint8_t> threeSteps(const std::string& mesh, const std::string& manifest,
                                     const std::vector<std::string>& flags, bool* ok) {
  *ok = false;
  std::vector<std::string> plan = {mesh, "--plan", manifest, "--quiet"};
  plan.insert(plan.end(), flags.begin(), flags.end());
  Result r = runBake(plan);
  EXPECT_EQ(r.code, 0) << r.err;
  if (r.code != 0) return {};
  const auto j = readJson(manifest);
  EXPECT_TRUE(j.contains("scene_file"));
  const std::size_t n = j.at("bricks").size();
  for (std::size_t i = 0; i < n; ++i) {
    EXPECT_TRUE(j["bricks"][i].contains("triangles_file"));
    r = runBake({"--brick", std::to_string(i), "--manifest", manifest, "-j", i % 2 ? "2" : "1", "--quiet"});
    EXPECT_EQ(r.code, 0) << r.err;
    if (r.code != 0) return {};
  }
  const std::string out = manifest + ".svo";
  r = runBake({"--merge", manifest, "-o", out, "--quiet"});
  EXPECT_EQ(r.code, 0) << r.err;
  if (r.code != 0) return {};
  *ok = true;
  return readAll(out);
}

TEST_F(BakeCli, BrickTriangleFilesGiveTheInCoreBytes) {
  const std::string dir = tmpDir() + "/tri-equal";
  std::filesystem::create_directories(dir);
  const std::string bin = dir + "/terrain.ply";
  testutil::writeColourPly(bin, 40, false);
  // Kept to two cases (each about 10 processes); ASCII PLY, OBJ, more levels and the analytic
  // scene are compared brick by brick in-process (test_brick_triangles.cpp).
  struct Case {
    std::string mesh;
    std::vector<std::string> flags;
  } cases[] = {
      {bin, {"--resolution", "64", "--up-axis", "+z"}},
      {kModels + "/glTF2/BoxTextured-glTF/BoxTextured.gltf", {"--resolution", "16", "--shape", "cube"}},
  };
  int k = 0;
  for (const Case& c : cases) {
    SCOPED_TRACE(c.mesh);
    std::vector<std::string> in = {c.mesh, "-o", dir + "/ref.svo", "--quiet"};
    in.insert(in.end(), c.flags.begin(), c.flags.end());
    Result r = runBake(in);
    ASSERT_EQ(r.code, 0) << r.err;
    std::vector<std::string> flags = c.flags;
    flags.insert(flags.end(), {"--brick-level", "1"});
    bool ok = false;
    const auto merged = threeSteps(c.mesh, dir + "/m" + std::to_string(k++) + ".json", flags, &ok);
    ASSERT_TRUE(ok);
    EXPECT_EQ(merged, readAll(dir + "/ref.svo"));
  }
}

TEST_F(BakeCli, BrickJobsReadOnlyTheirTriangleFiles) {
  const std::string dir = tmpDir() + "/tri-moved";
  std::filesystem::create_directories(dir);
  const std::string mesh = dir + "/t.ply";
  testutil::writeColourPly(mesh, 30, false);
  Result r = runBake({mesh, "-o", dir + "/ref.svo", "--resolution", "32", "--quiet"});
  ASSERT_EQ(r.code, 0) << r.err;
  const std::string manifest = dir + "/m.json";
  r = runBake({mesh, "--plan", manifest, "--resolution", "32", "--brick-level", "1", "-j", "2", "--quiet"});
  ASSERT_EQ(r.code, 0) << r.err;
  // The same files for any -j.
  std::filesystem::create_directories(dir + "/j1");
  r = runBake({mesh, "--plan", dir + "/j1/m.json", "--resolution", "32", "--brick-level", "1", "-j", "1", "--quiet"});
  ASSERT_EQ(r.code, 0) << r.err;
  std::size_t compared = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir + "/j1")) {
    const std::string name = e.path().filename().string();
    if (name.size() > 5 && name.substr(name.size() - 5) == ".svot") {
      EXPECT_EQ(readAll(e.path().string()), readAll(dir + "/" + name)) << name;
      ++compared;
    }
  }
  EXPECT_GE(compared, 3u);
  // An old-style manifest (no triangle files) of the same plan: its brick jobs import the input.
  auto j = readJson(manifest);
  auto old = j;
  old.erase("scene_file");
  for (auto& b : old["bricks"]) b.erase("triangles_file");
  for (auto& b : old["bricks"]) b["file"] = "old-" + b["file"].get<std::string>();
  {
    std::ofstream f(dir + "/old.json");
    f << old.dump(2);
  }
  r = runBake({"--brick", "0", "--manifest", dir + "/old.json", "--quiet"});
  ASSERT_EQ(r.code, 0) << r.err;
  std::filesystem::rename(mesh, dir + "/moved-away.ply");
  const std::size_t n = j["bricks"].size();
  for (std::size_t i = 0; i < n; ++i) {
    r = runBake({"--brick", std::to_string(i), "--manifest", manifest, "--quiet"});
    ASSERT_EQ(r.code, 0) << r.err;
  }
  r = runBake({"--merge", manifest, "-o", dir + "/out.svo", "--quiet"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(readAll(dir + "/out.svo"), readAll(dir + "/ref.svo"));
  // The brick from the triangle file equals the one from the imported input, timings aside.
  auto a = readAll(dir + "/m.brick-00000.svob"), b = readAll(dir + "/old-m.brick-00000.svob");
  ASSERT_EQ(a.size(), b.size());
  for (auto* v : {&a, &b}) {
    std::fill(v->begin() + 128, v->begin() + 160, 0);
    std::fill(v->end() - 8, v->end(), 0);
  }
  EXPECT_EQ(a, b);
  // The old-style manifest needs the input: with it moved away, exit 2 naming it.
  r = runBake({"--brick", "1", "--manifest", dir + "/old.json"});
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find(mesh), std::string::npos) << r.err;
}

TEST_F(BakeCli, BadTriangleFilesAreRefusedNamingTheFile) {
  const std::string dir = tmpDir() + "/tri-bad";
  std::filesystem::create_directories(dir);
  const std::string mesh = kModels + "/OBJ/spider.obj";
  const std::string manifest = dir + "/s.json";
  Result r = runBake({mesh, "--plan", manifest, "--resolution", "32", "--brick-level", "1", "--quiet"});
  ASSERT_EQ(r.code, 0) << r.err;
  const auto j = readJson(manifest);
  ASSERT_GE(j["bricks"].size(), 2u);
  const std::string t0 = dir + "/" + j["bricks"][0]["triangles_file"].get<std::string>();
  const std::string t1 = dir + "/" + j["bricks"][1]["triangles_file"].get<std::string>();
  const std::string sc = dir + "/" + j["scene_file"].get<std::string>();
  const std::string out = dir + "/" + j["bricks"][0]["file"].get<std::string>();
  const auto good0 = readAll(t0), good1 = readAll(t1), goodScene = readAll(sc);
  auto expectRefused = [&](int code, const std::string& file, const std::string& why) {
    const Result rr = runBake({"--brick", "0", "--manifest", manifest});
    EXPECT_EQ(rr.code, code) << rr.err;
    EXPECT_NE(rr.err.find(file), std::string::npos) << rr.err;
    EXPECT_NE(rr.err.find(why), std::string::npos) << rr.err;
    expectNoOutput(out);
  };
  std::filesystem::remove(t0);
  expectRefused(2, t0, "missing");
  auto bad = good0;
  bad[bad.size() / 2] ^= 0x04;
  writeBytes(t0, bad);
  expectRefused(3, t0, "checksum");
  writeBytes(t0, std::vector<std::uint8_t>(good0.begin(), good0.begin() + static_cast<std::ptrdiff_t>(good0.size() / 3)));
  expectRefused(3, t0, "truncated or corrupted");
  writeBytes(t0, good1);
  expectRefused(3, t0, "not brick 0");
  writeBytes(t0, good0);
  std::filesystem::remove(sc);
  expectRefused(2, sc, "missing");
  // Truncated (every truncation, another plan's key and the other checks: test_brick_triangles.cpp).
  writeBytes(sc, std::vector<std::uint8_t>(goodScene.begin(), goodScene.end() - 5));
  expectRefused(3, sc, "checksum");
  writeBytes(sc, goodScene);
  r = runBake({"--brick", "0", "--manifest", manifest, "--quiet"});
  EXPECT_EQ(r.code, 0) << r.err;
}


// The one-process bricked bake (--max-memory below the in-core estimate) goes through the same
// triangle files (the PLY streamed, the glTF imported and freed): the in-core bytes for -j 1 and
// -j 2, and nothing left beside the output.
TEST_F(BakeCli, MaxMemoryBakesFromTriangleFilesWithTheInCoreBytes) {
  const std::string dir = tmpDir() + "/tri-maxmem";
  std::filesystem::create_directories(dir);
  const std::string ply = dir + "/terrain.ply";
  testutil::writeColourPly(ply, 40, false);
  struct Case {
    std::string mesh;
    std::vector<std::string> flags;
    std::string maxMemory;  // below the in-core estimate, above the bricked one
    std::vector<const char*> threads;
  } cases[] = {
      {ply, {"--resolution", "256", "--up-axis", "+z"}, "166M", {"1", "2"}},
      {kModels + "/glTF2/BoxTextured-glTF/BoxTextured.gltf", {"--resolution", "128", "--shape", "cube"}, "170M", {"2"}},
  };
  int k = 0;
  for (const Case& c : cases) {
    SCOPED_TRACE(c.mesh);
    const std::string ref = dir + "/ref" + std::to_string(k) + ".svo";
    std::vector<std::string> in = {c.mesh, "-o", ref, "--quiet"};
    in.insert(in.end(), c.flags.begin(), c.flags.end());
    Result r = runBake(in);
    ASSERT_EQ(r.code, 0) << r.err;
    for (const char* j : c.threads) {
      const std::string out = dir + "/mm" + std::to_string(k) + "-" + j + ".svo";
      std::vector<std::string> b = {c.mesh, "-o", out, "--max-memory", c.maxMemory, "-j", j};
      b.insert(b.end(), c.flags.begin(), c.flags.end());
      r = runBake(b);
      ASSERT_EQ(r.code, 0) << r.err;
      EXPECT_NE(r.err.find("bricked bake:"), std::string::npos) << r.err;
      EXPECT_NE(r.err.find("triangle files:"), std::string::npos) << r.err;
      EXPECT_EQ(readAll(out), readAll(ref)) << j;
    }
    ++k;
  }
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    const std::string name = e.path().filename().string();
    EXPECT_EQ(name.find(".bricks."), std::string::npos) << name;
    EXPECT_EQ(name.find(".svot"), std::string::npos) << name;
  }
}

}  // namespace
}  // namespace svo::bake::clitest
