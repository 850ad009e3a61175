// The one-process bricked bake (svo/bake/brick.h, bakeBrickedInProcess): the in-core bytes from the
// triangle files; a level over the node limit stops the bake at the brick that passes it, with
// nothing left; a cancelled --resume bake keeps its bricks and triangle files and the next run
// reuses both, then removes the triangle files.
#include <gtest/gtest.h>

#include <unistd.h>

#include <atomic>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "bake_test_util.h"
#include "svo/bake/brick.h"
#include "svo/format/format.h"

namespace svo::bake {
namespace {

std::string freshDir(const std::string& name) {
  const std::string d = (std::filesystem::temp_directory_path() /
                         ("svo-brick-bake-" + std::to_string(getpid()) + "-" + name)).string();
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  return d;
}

std::vector<std::uint8_t> readAll(const std::string& p) {
  std::ifstream f(p, std::ios::binary);
  return std::vector<std::uint8_t>((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
}

std::vector<std::string> listDir(const std::string& d) {
  std::vector<std::string> names;
  for (const auto& e : std::filesystem::directory_iterator(d)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

BakeOptions options(unsigned threads) {
  BakeOptions o;
  o.resolution = 64;
  o.threads = threads;
  o.metadata = "{\"m\":1}";
  return o;
}

// Counts the bricks baked (one voxelize stage each) and cancels at the start of brick `cancelAt`.
class CountingProgress : public Progress {
 public:
  explicit CountingProgress(int cancelAt = -1) : cancelAt_(cancelAt) { setCancelFlag(&cancel_); }
  void start(const char* stage) override {
    if (std::string(stage) == "voxelize" && ++bricks_ == cancelAt_) cancel_ = true;
  }
  int bricks() const { return bricks_; }

 private:
  int cancelAt_;
  int bricks_ = 0;
  std::atomic<bool> cancel_{false};
};

// bakeBrickedInProcess into `out`; the staged file committed on success.
Error run(const BakeOptions& o, const BrickPlan& plan, Scene scene, const BrickedBakeSettings& settings,
          Progress* progress) {
  BrickedBakeSource source;
  source.scene = &scene;
  format::StagedFiles staged;
  BakeStats stats;
  std::uint64_t bytes = 0;
  if (Error e = bakeBrickedInProcess(o, plan, source, settings, &staged, &stats, &bytes, nullptr, progress)) return e;
  // The source is freed once the triangle files are written.
  EXPECT_TRUE(scene.parts.empty());
  if (format::Error e = staged.commit()) return Error::make(ErrorCode::IoError, e.message);
  return Error::ok();
}

std::vector<std::uint8_t> inCore(const BakeOptions& o, const Scene& s) {
  format::Tree tree;
  Error e = bake(o, s, &tree, nullptr, nullptr);
  EXPECT_FALSE(e) << e.message;
  std::vector<std::uint8_t> bytes;
  EXPECT_FALSE(format::serialize(tree, &bytes));
  return bytes;
}

Scene sphere() { return testutil::sphereScene(0.8, 24, 48); }

TEST(BrickBakeInProcess, SameBytesAsInCoreForAnyThreads) {
  const Scene s = sphere();
  const auto ref = inCore(options(1), s);
  for (std::uint32_t level : {1u, 2u}) {
    for (unsigned threads : {1u, 2u}) {
      const std::string d = freshDir("same");
      BrickPlan plan;
      ASSERT_FALSE(planBricks(options(threads), s, level, &plan));
      BrickedBakeSettings settings;
      settings.output = d + "/out.svo";
      ASSERT_FALSE(run(options(threads), plan, s, settings, nullptr));
      EXPECT_EQ(readAll(settings.output), ref) << "level " << level << ", -j " << threads;
      EXPECT_EQ(listDir(d), std::vector<std::string>{"out.svo"});  // the brick directory is gone
      std::filesystem::remove_all(d);
    }
  }
}

TEST(BrickBakeInProcess, NodeLimitStopsAtTheBrickThatPassesIt) {
  const Scene s = sphere();
  BrickPlan plan;
  ASSERT_FALSE(planBricks(options(1), s, 2, &plan));
  ASSERT_GE(plan.codes.size(), 8u);
  // The finest level's total, from the in-core bake: a limit of a third of it is passed well
  // before the last brick.
  format::Tree tree;
  BakeStats full;
  ASSERT_FALSE(bake(options(1), s, &tree, &full, nullptr));
  const std::uint64_t leaves = full.levels.back().nodes;
  const std::string d = freshDir("limit");
  BrickedBakeSettings settings;
  settings.output = d + "/out.svo";
  settings.max_nodes_per_level = leaves / 3;
  CountingProgress progress;
  Error e = run(options(1), plan, s, settings, &progress);
  ASSERT_TRUE(e);
  EXPECT_EQ(e.code, ErrorCode::OverBudget) << e.message;
  EXPECT_NE(e.message.find("level 6 has "), std::string::npos) << e.message;
  EXPECT_NE(e.message.find("more than the format's " + std::to_string(leaves / 3) + " per level"), std::string::npos)
      << e.message;
  EXPECT_NE(e.message.find("after brick " + std::to_string(progress.bricks()) + " of " +
                           std::to_string(plan.codes.size())),
            std::string::npos)
      << e.message;
  EXPECT_LT(progress.bricks(), static_cast<int>(plan.codes.size()));
  EXPECT_GT(progress.bricks(), 1);
  // No output, no temporary, no brick directory.
  EXPECT_TRUE(listDir(d).empty());
  std::filesystem::remove_all(d);
}

TEST(BrickBakeInProcess, ResumeReusesBricksAndTriangleFiles) {
  const Scene s = sphere();
  const auto ref = inCore(options(2), s);
  BrickPlan plan;
  ASSERT_FALSE(planBricks(options(2), s, 2, &plan));
  const std::string d = freshDir("resume");
  BrickedBakeSettings settings;
  settings.output = d + "/out.svo";
  settings.resume_dir = d + "/work";
  settings.key = 0x1234;
  std::vector<std::string> lines;
  settings.info = [&](const std::string& l) { lines.push_back(l); };
  // Cancelled in the third brick: two brick files, the triangle files, no output.
  CountingProgress cancel(3);
  Error e = run(options(2), plan, s, settings, &cancel);
  ASSERT_TRUE(e);
  EXPECT_EQ(e.code, ErrorCode::Cancelled) << e.message;
  EXPECT_FALSE(std::filesystem::exists(settings.output));
  std::size_t svob = 0, svot = 0;
  for (const std::string& n : listDir(settings.resume_dir)) {
    svob += n.size() > 5 && n.compare(n.size() - 5, 5, ".svob") == 0;
    svot += n.size() > 5 && n.compare(n.size() - 5, 5, ".svot") == 0;
  }
  EXPECT_EQ(svob, 2u);
  EXPECT_EQ(svot, plan.codes.size() + 1);
  // Resumed: both reused, and the triangle files too; the in-core bytes; the triangle files gone.
  lines.clear();
  CountingProgress count;
  ASSERT_FALSE(run(options(2), plan, s, settings, &count));
  EXPECT_EQ(readAll(settings.output), ref);
  EXPECT_EQ(count.bricks(), static_cast<int>(plan.codes.size()) - 2);
  bool reusedTriangles = false, reusedBricks = false;
  for (const std::string& l : lines) {
    reusedTriangles = reusedTriangles || l.find("triangle files reused") != std::string::npos;
    reusedBricks = reusedBricks || l.find("2 of " + std::to_string(plan.codes.size()) + " bricks reused") != std::string::npos;
  }
  EXPECT_TRUE(reusedTriangles);
  EXPECT_TRUE(reusedBricks);
  for (const std::string& n : listDir(settings.resume_dir)) EXPECT_EQ(n.find(".svot"), std::string::npos) << n;
  EXPECT_EQ(listDir(settings.resume_dir).size(), plan.codes.size());
  // A brick file removed after that success: the triangle files (removed on success) are written
  // again, same bytes.
  std::filesystem::remove(settings.output);
  std::filesystem::remove(settings.resume_dir + "/" + listDir(settings.resume_dir).front());
  lines.clear();
  ASSERT_FALSE(run(options(2), plan, s, settings, nullptr));
  EXPECT_EQ(readAll(settings.output), ref);
  for (const std::string& l : lines) EXPECT_EQ(l.find("triangle files reused"), std::string::npos) << l;
  std::filesystem::remove_all(d);
}

}  // namespace
}  // namespace svo::bake
