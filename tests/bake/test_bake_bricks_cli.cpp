// svo-bake's bricked bake from the command line (docs/BAKE.md, "Bricked bake"): --plan, --brick,
// --merge give the in-core bytes; a missing, corrupt or foreign brick file is refused naming the
// file; --max-memory switches to bricks; --resume reuses finished bricks.
#include "bake_cli_util.h"

#include <filesystem>
#include <fstream>

#include <nlohmann/json.hpp>

namespace svo::bake::clitest {
namespace {

std::size_t brickCount(const std::string& manifest) {
  std::ifstream f(manifest);
  const nlohmann::json j = nlohmann::json::parse(f);
  return j.at("bricks").size();
}

std::string brickFile(const std::string& dir, const std::string& stem, std::size_t i) {
  char name[64];
  std::snprintf(name, sizeof name, "%s.brick-%05zu.svob", stem.c_str(), i);
  return dir + "/" + name;
}

void writeAll(const std::string& p, const std::vector<std::uint8_t>& b) {
  std::ofstream f(p, std::ios::binary | std::ios::trunc);
  f.write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(b.size()));
}

TEST_F(BakeCli, BrickedPlanBricksMergeEqualsInCore) {
  const std::string dir = tmpDir() + "/bricks";
  std::filesystem::create_directories(dir);
  const std::string mesh = kModels + "/PLY/Wuson.ply";
  const std::string ref = dir + "/ref.svo";
  Result r = runBake({mesh, "-o", ref, "--resolution", "64", "--quiet"});
  ASSERT_EQ(r.code, 0) << r.err;
  const std::string manifest = dir + "/w.json";
  r = runBake({mesh, "--plan", manifest, "--resolution", "64", "--brick-level", "1", "--quiet"});
  ASSERT_EQ(r.code, 0) << r.err;
  const std::size_t n = brickCount(manifest);
  ASSERT_GE(n, 2u);
  for (std::size_t i = 0; i < n; ++i) {
    r = runBake({"--brick", std::to_string(i), "--manifest", manifest, "-j", i % 2 ? "2" : "1", "--quiet"});
    ASSERT_EQ(r.code, 0) << r.err;
  }
  const std::string out = dir + "/merged.svo";
  r = runBake({"--merge", manifest, "-o", out, "--quiet"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(readAll(out), readAll(ref));

  // A missing brick: exit 2, the file and the command to make it named, no output.
  const std::string out2 = dir + "/merged2.svo";
  const std::string b0 = brickFile(dir, "w", 0), b1 = brickFile(dir, "w", 1);
  const auto good0 = readAll(b0), good1 = readAll(b1);
  std::filesystem::remove(b0);
  r = runBake({"--merge", manifest, "-o", out2});
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find(b0), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("--brick 0 --manifest"), std::string::npos) << r.err;
  expectNoOutput(out2);
  // A corrupt brick (one byte flipped): exit 3, the checksum named.
  auto bad = good0;
  bad[bad.size() / 2] ^= 0x01;
  writeAll(b0, bad);
  r = runBake({"--merge", manifest, "-o", out2});
  EXPECT_EQ(r.code, 3) << r.err;
  EXPECT_NE(r.err.find(b0), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("checksum"), std::string::npos) << r.err;
  expectNoOutput(out2);
  // A truncated brick.
  writeAll(b0, std::vector<std::uint8_t>(good0.begin(), good0.begin() + 40));
  r = runBake({"--merge", manifest, "-o", out2});
  EXPECT_EQ(r.code, 3) << r.err;
  expectNoOutput(out2);
  // Another brick of the same plan in its place.
  writeAll(b0, good1);
  r = runBake({"--merge", manifest, "-o", out2});
  EXPECT_EQ(r.code, 3) << r.err;
  EXPECT_NE(r.err.find("not brick 0"), std::string::npos) << r.err;
  expectNoOutput(out2);
  // A brick of another plan (other flags: --shape cube) in its place.
  const std::string other = dir + "/w_cube/w.json";
  std::filesystem::create_directories(dir + "/w_cube");
  r = runBake({mesh, "--plan", other, "--resolution", "64", "--brick-level", "1", "--shape", "cube", "--quiet"});
  ASSERT_EQ(r.code, 0) << r.err;
  r = runBake({"--brick", "0", "--manifest", other, "--quiet"});
  ASSERT_EQ(r.code, 0) << r.err;
  writeAll(b0, readAll(brickFile(dir + "/w_cube", "w", 0)));
  r = runBake({"--merge", manifest, "-o", out2});
  EXPECT_EQ(r.code, 3) << r.err;
  EXPECT_NE(r.err.find("another plan"), std::string::npos) << r.err;
  expectNoOutput(out2);
  // Restored, the merge works again; a brick index beyond the plan is a usage error.
  writeAll(b0, good0);
  r = runBake({"--merge", manifest, "-o", out2, "--quiet"});
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(readAll(out2), readAll(ref));
  r = runBake({"--brick", std::to_string(n), "--manifest", manifest});
  EXPECT_EQ(r.code, 1) << r.err;
  // A malformed manifest.
  std::filesystem::remove(out2);
  const std::string junk = dir + "/junk.json";
  writeAll(junk, {'{', '}'});
  r = runBake({"--merge", junk, "-o", out2});
  EXPECT_EQ(r.code, 3) << r.err;
  EXPECT_NE(r.err.find(junk), std::string::npos) << r.err;
  expectNoOutput(out2);
}

TEST_F(BakeCli, MaxMemoryBakesInBricksAndResumeReusesThem) {
  const std::string dir = tmpDir() + "/maxmem";
  std::filesystem::create_directories(dir);
  const std::string mesh = kModels + "/PLY/Wuson.ply";
  const std::string ref = dir + "/ref.svo";
  Result r = runBake({mesh, "-o", ref, "--resolution", "256", "--quiet"});
  ASSERT_EQ(r.code, 0) << r.err;
  // The in-core estimate is about 166 MiB here (the fixed 160 MiB dominates): a limit just below
  // it is met by bricks.
  const std::string out = dir + "/mm.svo";
  r = runBake({mesh, "-o", out, "--resolution", "256", "--max-memory", "164M"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.err.find("bricked bake:"), std::string::npos) << r.err;
  EXPECT_EQ(readAll(out), readAll(ref));
  // No brick level fits: refused (exit 4) with the estimate.
  const std::string out2 = dir + "/mm2.svo";
  r = runBake({mesh, "-o", out2, "--resolution", "256", "--max-memory", "1M"});
  EXPECT_EQ(r.code, 4) << r.err;
  EXPECT_NE(r.err.find("even in bricks"), std::string::npos) << r.err;
  expectNoOutput(out2);
  // --resume: every brick kept in the directory; a removed and a corrupted one are baked again,
  // the rest reused, and the bytes stay the in-core ones.
  const std::string work = dir + "/work";
  const std::string out3 = dir + "/resumed.svo";
  r = runBake({mesh, "-o", out3, "--resolution", "256", "--resume", work, "--quiet"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(readAll(out3), readAll(ref));
  std::vector<std::string> files;
  for (const auto& e : std::filesystem::directory_iterator(work)) files.push_back(e.path().string());
  std::sort(files.begin(), files.end());
  ASSERT_GE(files.size(), 3u);
  std::filesystem::remove(files[0]);
  auto bytes = readAll(files[1]);
  bytes[bytes.size() - 1] ^= 0xFF;
  writeAll(files[1], bytes);
  std::filesystem::remove(out3);
  r = runBake({mesh, "-o", out3, "--resolution", "256", "--resume", work});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.err.find(std::to_string(files.size() - 2) + " of " + std::to_string(files.size()) + " bricks reused"),
            std::string::npos)
      << r.err;
  EXPECT_NE(r.err.find("baking the brick again"), std::string::npos) << r.err;
  EXPECT_EQ(readAll(out3), readAll(ref));
}

}  // namespace
}  // namespace svo::bake::clitest
