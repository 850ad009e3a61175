// SvoObject opening, camera and option validation, outputs (ids, depth, coverage, stats) and
// determinism across thread counts and concurrent renders.
#include "shapes.h"
#include "svo/runtime/cpu_renderer.h"
#include "svo/runtime/image_metrics.h"

#include <glm/geometric.hpp>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <set>
#include <thread>
#include <unistd.h>

using namespace svo;
using namespace svo::runtime;

namespace {

std::string tempPath(const std::string& name) {
  return ::testing::TempDir() + "svo_rt_" + std::to_string(::getpid()) + "_" + name;
}

std::string renderInto(const SvoObject& obj, const Camera& cam, const RenderOptions& o, Frame* f) {
  CpuRenderer r;
  return r.render(obj, cam, o, f).message;
}

}  // namespace

TEST(Object, OpensMappedFileWithoutCopying) {
  const format::Tree tree = test::sphereShell(64);
  const std::string path = tempPath("sphere.svo");
  ASSERT_FALSE(format::writeFile(tree, path));
  SvoObject obj;
  const svo::runtime::Error e = SvoObject::open(path, &obj, true);
  ASSERT_FALSE(e) << e.message;
  EXPECT_EQ(obj.levelCount(), 7u);
  EXPECT_EQ(obj.level(0).node_count, 1u);
  EXPECT_EQ(obj.level(6).node_count, tree.levels[6].nodeCount());
  EXPECT_FLOAT_EQ(obj.cellSize(6), 2.0f / 64.0f);
  EXPECT_FLOAT_EQ(obj.cellSize(0), 2.0f);
  EXPECT_FLOAT_EQ(obj.gridBounds().min.x, -1.0f);
  EXPECT_FLOAT_EQ(obj.gridBounds().max.z, 1.0f);
  EXPECT_FLOAT_EQ(obj.bounds().max.x, tree.bounds_max[0]);
  // The colours are read in place from the mapping.
  EXPECT_GE(obj.level(6).colors, obj.view().data());
  EXPECT_LT(obj.level(6).colors, obj.view().data() + obj.fileBytes());
  std::printf("sphere 64^3: file %llu bytes, extra resident %llu bytes\n",
              static_cast<unsigned long long>(obj.fileBytes()),
              static_cast<unsigned long long>(obj.extraResidentBytes()));
  // Resident memory beyond the mapping: under 10% of the file.
  EXPECT_LT(static_cast<double>(obj.extraResidentBytes()), 0.1 * static_cast<double>(obj.fileBytes()))
      << obj.extraResidentBytes() << " vs file " << obj.fileBytes();
  // Moving keeps the view valid.
  SvoObject moved = std::move(obj);
  EXPECT_EQ(moved.levelCount(), 7u);
  EXPECT_FALSE(moved.validateFull());
  // The direction table is the file's.
  const float* d = moved.direction(0, 0);
  EXPECT_EQ(d[0], 1.0f);
  EXPECT_EQ(d[1], 0.0f);
  std::remove(path.c_str());
}

TEST(Object, RejectsMissingAndCorruptFiles) {
  SvoObject obj;
  svo::runtime::Error e = SvoObject::open(tempPath("does_not_exist.svo"), &obj);
  EXPECT_EQ(e.code, ErrorCode::IoError);
  EXPECT_NE(e.message.find("does_not_exist"), std::string::npos) << e.message;
  EXPECT_TRUE(obj.empty());

  std::vector<std::uint8_t> bytes;
  ASSERT_FALSE(format::serialize(test::solidBox(16), &bytes));
  // Truncated: quick validation fails with InvalidFile (a format status), not IoError.
  std::vector<std::uint8_t> cut(bytes.begin(), bytes.begin() + static_cast<long>(bytes.size() / 2));
  e = SvoObject::fromBytes(cut, &obj, false, "cut.svo");
  EXPECT_TRUE(e);
  EXPECT_EQ(e.code, ErrorCode::InvalidFile);
  EXPECT_NE(e.message.find("cut.svo"), std::string::npos) << e.message;
  // One flipped payload byte passes the quick check and fails the full one. (The size check
  // also tells GCC 12 at -O3 that the index is in range: without it, -Wstringop-overflow
  // reports a write "into a region of size 0" on the path where serialize left bytes empty.)
  ASSERT_GT(bytes.size(), 40u);
  std::vector<std::uint8_t> flipped = bytes;
  flipped[flipped.size() - 40] ^= 0x5A;
  EXPECT_FALSE(SvoObject::fromBytes(flipped, &obj, false, "flip.svo"));
  EXPECT_TRUE(obj.validateFull());
  EXPECT_TRUE(SvoObject::fromBytes(flipped, &obj, true, "flip.svo"));
  EXPECT_TRUE(obj.empty());
}

TEST(Camera, ValidationRejectsBadCameras) {
  Camera c;
  EXPECT_EQ(validateCamera(c).message, "");
  Camera b = c;
  b.width = 0;
  EXPECT_NE(validateCamera(b).message, "");
  b = c;
  b.height = kMaxImageSide + 1;
  EXPECT_NE(validateCamera(b).message, "");
  b = c;
  b.width = kMaxImageSide;
  b.height = kMaxImageSide;
  EXPECT_NE(validateCamera(b).message, "");  // over the pixel budget
  for (double fov : {0.0, -5.0, 180.0, std::nan("")}) {
    b = c;
    b.fov_deg = fov;
    EXPECT_NE(validateCamera(b).message, "") << fov;
  }
  b = c;
  b.target = b.eye;
  EXPECT_NE(validateCamera(b).message, "");
  b = c;
  b.up = glm::dvec3(0, 0, 2);  // parallel to the view axis
  EXPECT_NE(validateCamera(b).message, "");
  b = c;
  b.eye.x = INFINITY;
  EXPECT_NE(validateCamera(b).message, "");
}

TEST(Renderer, RejectsBadArguments) {
  SvoObject obj = test::toObject(test::solidBox(16));
  Camera cam = defaultCamera(obj.bounds(), 32, 32);
  Frame f;
  RenderOptions o;
  for (double lambda : {-0.01, 4.01, std::nan(""), double(INFINITY)}) {
    o.lambda = lambda;
    EXPECT_NE(renderInto(obj, cam, o, &f), "") << lambda;
  }
  o.lambda = 4.0;
  EXPECT_EQ(renderInto(obj, cam, o, &f), "");
  // A zero or non-finite direction of the active light mode is refused; the other mode's
  // vector is not used and not checked.
  o.shading.light = glm::vec3(0.0f);
  EXPECT_EQ(renderInto(obj, cam, o, &f), "") << "the headlight is on; the world light is unused";
  o.shading.mode = LightMode::World;
  EXPECT_EQ(renderInto(obj, cam, o, &f), "light direction must be finite and non-zero, with a length between 1e-15 and 1e15");
  o.shading.light = glm::vec3(1.0f, NAN, 0.0f);
  EXPECT_NE(renderInto(obj, cam, o, &f), "");
  o.shading.light = glm::vec3(3e15f, 0.0f, 0.0f);  // too long (its square nears float overflow)
  EXPECT_NE(renderInto(obj, cam, o, &f), "");
  o.shading.light = glm::vec3(0.0f, 1e-16f, 0.0f);  // too short
  EXPECT_NE(renderInto(obj, cam, o, &f), "");
  o.shading.light = glm::vec3(0.0f, 1e-7f, 0.0f);  // any length in between is fine
  EXPECT_EQ(renderInto(obj, cam, o, &f), "");
  o.shading = Shading{};
  o.shading.headlight = glm::vec3(0.0f);
  EXPECT_EQ(renderInto(obj, cam, o, &f), "headlight direction must be finite and non-zero, with a length between 1e-15 and 1e15");
  o.shading = Shading{};
  o.shading.ambient = -0.1f;
  EXPECT_NE(renderInto(obj, cam, o, &f), "");
  o = RenderOptions{};
  cam.width = 0;
  EXPECT_NE(renderInto(obj, cam, o, &f), "");
  SvoObject empty;
  cam.width = 32;
  EXPECT_NE(renderInto(empty, cam, o, &f), "");
}

TEST(Renderer, SplitLod) {
  LodSplit s = splitLod(7, 3.25, Transition::Paper, Rounding::Nearest);
  EXPECT_EQ(s.level, 3u);
  EXPECT_FLOAT_EQ(s.weight, 0.25f);
  EXPECT_EQ(s.drawn_level, 4u);
  EXPECT_TRUE(s.transition);
  s = splitLod(7, 6.0, Transition::Paper, Rounding::Nearest);
  EXPECT_EQ(s.level, 6u);
  EXPECT_EQ(s.drawn_level, 6u);
  EXPECT_FALSE(s.transition);
  EXPECT_EQ(splitLod(7, 3.49, Transition::Discrete, Rounding::Nearest).drawn_level, 3u);
  EXPECT_EQ(splitLod(7, 3.5, Transition::Discrete, Rounding::Nearest).drawn_level, 4u);
  EXPECT_EQ(splitLod(7, 3.99, Transition::Discrete, Rounding::Floor).drawn_level, 3u);
  EXPECT_EQ(shrinkScale(ShrinkCurve::Linear, 0.25f), 0.75f);
  EXPECT_FLOAT_EQ(shrinkScale(ShrinkCurve::Area, 0.75f), 0.5f);
  EXPECT_EQ(shrinkScale(ShrinkCurve::Area, 0.0f), 1.0f);
}

// Face-on view of a solid box: depth is the distance from the eye plane to the front face, ids
// belong to the drawn level, coverage and stats are consistent.
TEST(Renderer, DepthIdsCoverageAndStats) {
  const format::Tree tree = test::solidBox(32, {0.5f, 0.5f, 0.5f});
  SvoObject obj = test::toObject(tree);
  Camera cam;
  cam.eye = glm::dvec3(0.05, 0.02, 4.0);
  cam.target = glm::dvec3(0.05, 0.02, 0.0);
  cam.width = 96;
  cam.height = 64;
  cam.fov_deg = 30;
  RenderOptions o;
  o.background[0] = 10;
  o.background[1] = 20;
  o.background[2] = 30;
  for (std::uint32_t level = 0; level <= obj.finestLevel(); ++level) {
    o.lambda = level;
    o.transition = Transition::Discrete;
    Frame f;
    ASSERT_EQ(renderInto(obj, cam, o, &f), "");
    ASSERT_EQ(f.color.size(), 3u * 96 * 64);
    std::uint64_t covered = 0;
    std::set<std::uint32_t> ids;
    for (std::size_t p = 0; p < f.coverage.size(); ++p) {
      if (f.coverage[p]) {
        ++covered;
        ASSERT_NE(f.ids[p], 0u);
        ASSERT_EQ(obj.nodeIds().level(f.ids[p]), level);
        ASSERT_LT(obj.nodeIds().index(f.ids[p]), obj.level(level).node_count);
        ASSERT_TRUE(std::isfinite(f.depth[p]));
        ids.insert(f.ids[p]);
      } else {
        ASSERT_EQ(f.ids[p], 0u);
        ASSERT_TRUE(std::isinf(f.depth[p]));
        ASSERT_EQ(f.color[3 * p], 10);
        ASSERT_EQ(f.color[3 * p + 2], 30);
      }
    }
    EXPECT_EQ(f.stats.rays, 96u * 64u);
    EXPECT_EQ(f.stats.pixels_covered, covered);
    EXPECT_EQ(f.stats.voxels_drawn, ids.size());  // discrete: one box per id
    // Pixels outside the object's projected bounds are not traced; every covered pixel tested
    // at least its box, and below the root at least one cell per level on the way down.
    EXPECT_GE(f.stats.nodes_visited, f.stats.pixels_covered);
    EXPECT_GE(f.stats.nodes_visited, f.stats.pixels_covered * (level + 1));
    EXPECT_EQ(f.stats.drawn_level, level);
    EXPECT_GE(f.stats.render_ms, 0.0);
    // The centre pixel sees the box's front face: z = 0.5 from level 2 on (cells of 0.5 align
    // with the box), z = 1 for the root and level 1 (cells of 2 and 1).
    const std::size_t centre = 32 * 96 + 48;
    ASSERT_TRUE(f.coverage[centre]);
    const float front = level <= 1 ? 1.0f : 0.5f;
    EXPECT_NEAR(f.depth[centre], 4.0f - front, 1e-4f) << "level " << level;
  }
  // A transition frame: pixels show level L+1 ids (real) or level L ids (redundant, parent's).
  o.transition = Transition::Paper;
  o.lambda = 2.5;
  Frame f;
  ASSERT_EQ(renderInto(obj, cam, o, &f), "");
  for (std::size_t p = 0; p < f.coverage.size(); ++p) {
    if (!f.coverage[p]) continue;
    const std::uint32_t lv = obj.nodeIds().level(f.ids[p]);
    ASSERT_TRUE(lv == 2u || lv == 3u) << lv;
  }
}

TEST(Renderer, CountsDistinctVoxelsOfOneVoxelTree) {
  // A single leaf at the corner of a 4^3 grid.
  const format::Tree tree = test::voxelize(4, {0, 0, 0}, 1.0f, [](const std::array<float, 3>& lo, const std::array<float, 3>&) {
    test::LeafSample s;
    s.occupied = lo[0] == 1.0f && lo[1] == 2.0f && lo[2] == 3.0f;
    s.color = {200, 100, 50};
    return s;
  });
  SvoObject obj = test::toObject(tree);
  Camera cam = defaultCamera(obj.gridBounds(), 64, 64);
  RenderOptions o;
  o.lambda = 2.0;
  Frame f;
  ASSERT_EQ(renderInto(obj, cam, o, &f), "");
  EXPECT_EQ(f.stats.voxels_drawn, 1u);
  EXPECT_GT(f.stats.pixels_covered, 4u);
  // Half-way from level 1: the real child plus the visible redundant siblings.
  o.lambda = 1.5;
  ASSERT_EQ(renderInto(obj, cam, o, &f), "");
  EXPECT_GE(f.stats.voxels_drawn, 2u);
  EXPECT_LE(f.stats.voxels_drawn, 8u);
}

// Identical images for 1, 2 and all threads, and for several threads rendering the same
// object with one shared renderer at once.
TEST(Renderer, DeterministicAcrossThreads) {
  SvoObject obj = test::toObject(test::tiltedPlate(64));
  Camera cam = defaultCamera(obj.bounds(), 120, 90);
  cam.eye += glm::dvec3(0.7, 0.4, 0.0);
  RenderOptions o;
  o.lambda = 4.37;
  Frame ref;
  o.max_threads = 1;
  ASSERT_EQ(renderInto(obj, cam, o, &ref), "");
  for (unsigned t : {2u, 0u}) {
    o.max_threads = t;
    Frame f;
    ASSERT_EQ(renderInto(obj, cam, o, &f), "");
    EXPECT_EQ(f.color, ref.color);
    EXPECT_EQ(f.ids, ref.ids);
    EXPECT_EQ(f.depth, ref.depth);
    EXPECT_EQ(f.stats.nodes_visited, ref.stats.nodes_visited);
    EXPECT_EQ(f.stats.voxels_drawn, ref.stats.voxels_drawn);
  }
  CpuRenderer shared;
  std::vector<Frame> frames(4);
  std::vector<std::string> errors(4);
  std::vector<std::thread> threads;
  o.max_threads = 0;
  for (std::size_t i = 0; i < 4; ++i)
    threads.emplace_back([&, i] { errors[i] = shared.render(obj, cam, o, &frames[i]).message; });
  for (auto& t : threads) t.join();
  for (std::size_t i = 0; i < 4; ++i) {
    EXPECT_EQ(errors[i], "");
    EXPECT_EQ(frames[i].color, ref.color) << i;
    EXPECT_EQ(frames[i].ids, ref.ids) << i;
  }
}

TEST(Metrics, TopologyCountsHolesAndFragments) {
  // 8x6: a ring with a one-pixel hole, plus a detached pixel.
  const std::uint32_t W = 8, H = 6;
  std::vector<std::uint8_t> c(W * H, 0);
  for (std::uint32_t y = 1; y <= 3; ++y)
    for (std::uint32_t x = 1; x <= 3; ++x) c[y * W + x] = 1;
  c[2 * W + 2] = 0;
  c[4 * W + 6] = 1;
  const CoverageTopology t = coverageTopology(c, W, H);
  EXPECT_EQ(t.components, 2u);
  EXPECT_EQ(t.fragments, 1u);
  EXPECT_EQ(t.largest, 8u);
  EXPECT_EQ(t.holes, 1u);
  EXPECT_EQ(t.hole_pixels, 1u);
  // Against end points: the same hole in one end point is not new; a second hole and a
  // second fragment elsewhere are.
  std::vector<std::uint8_t> end = c, other(W * H, 0);
  end[4 * W + 6] = 0;
  std::vector<std::uint8_t> f = c;
  for (std::uint32_t x = 4; x <= 7; ++x) f[1 * W + x] = f[3 * W + x] = 1;
  f[2 * W + 4] = f[2 * W + 6] = 1;  // encloses (5,2) as a second hole
  f[2 * W + 5] = 0;
  f[5 * W + 0] = 1;  // a second fragment (touches nothing)
  const TopologyChange tc = topologyChange(f, end, other, W, H);
  EXPECT_EQ(tc.new_holes, 1u);
  EXPECT_EQ(tc.new_hole_pixels, 1u);
  EXPECT_EQ(tc.new_fragments, 1u);  // (0,5); (6,4) now touches the grown block
  EXPECT_EQ(topologyChange(c, c, other, W, H).new_holes, 0u);
  EXPECT_EQ(topologyChange(c, c, other, W, H).new_fragments, 0u);
  EXPECT_DOUBLE_EQ(continuityRatio({1, 1, 1, 1}), 1.0);
  EXPECT_DOUBLE_EQ(continuityRatio({0, 0, 4, 0}), 4.0);
}
