// Brick triangle files (svo/bake/brick.h, docs/BAKE.md "Brick triangle files"): a brick baked from
// its own triangle file is the brick baked from the whole scene, byte for byte (timings aside),
// at several brick levels, on a PLY with vertex colours, an OBJ, a textured glTF of 12 large
// triangles (OpenVDB's small-mesh subdivision depends on the whole count) and an analytic scene;
// the streamed PLY plan writes the same files as the in-core one for any buffer size; every
// truncation and flipped byte of the files is refused.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "bake_test_util.h"
#include "brick_triangles_test_util.h"
#include "svo/bake/brick.h"
#include "svo/bake/import.h"

namespace svo::bake {
namespace {

std::vector<std::uint8_t> slurp(const std::string& p) {
  std::ifstream f(p, std::ios::binary);
  return std::vector<std::uint8_t>(std::istreambuf_iterator<char>(f), {});
}

std::string scratch(const std::string& name) {
  const std::string d = (std::filesystem::temp_directory_path() / ("svo-bricktri-" + std::to_string(::getpid())) / name).string();
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  return d;
}

// A brick file's bytes with its four timings (bytes 128..159) and the checksum zeroed.
std::vector<std::uint8_t> masked(std::vector<std::uint8_t> b) {
  if (b.size() >= 168) {
    std::fill(b.begin() + 128, b.begin() + 160, 0);
    std::fill(b.end() - 8, b.end(), 0);
  }
  return b;
}

BakeOptions options(std::uint32_t res, BakeOptions::Shape shape, unsigned threads) {
  BakeOptions o;
  o.resolution = res;
  o.shape = shape;
  o.threads = threads;
  o.metadata = "{\"m\":1}";
  return o;
}

// Every brick of `level`, from the whole scene and from its triangle files, compared.
void expectBricksEqual(const Scene& scene, std::uint32_t res, std::uint32_t level, BakeOptions::Shape shape,
                       const std::string& dir, const std::string& what) {
  SCOPED_TRACE(what + " level " + std::to_string(level));
  const BakeOptions o = options(res, shape, level % 2 ? 1 : 2);
  BrickPlan plan;
  ASSERT_FALSE(planBricks(o, scene, level, &plan));
  BrickSceneInfo info;
  info.key = 77;
  std::string sceneFile;
  std::vector<std::string> names;
  Error e = writeBrickTriangleFiles(scene, plan, info, dir, "p", &sceneFile, &names);
  ASSERT_FALSE(e) << e.message;
  ASSERT_EQ(names.size(), plan.codes.size());
  const auto sceneBytes = slurp(dir + "/" + sceneFile);
  for (std::size_t i = 0; i < plan.codes.size(); ++i) {
    BrickResult whole, part;
    ASSERT_FALSE(bakeBrick(o, scene, plan.bake.grid, level, plan.codes[i], &whole, nullptr));
    const auto tri = slurp(dir + "/" + names[i]);
    BrickTriangleExpect x{77, static_cast<std::uint32_t>(i), level, plan.codes[i], plan.triangles[i]};
    Scene brick;
    e = loadBrickScene(sceneBytes.data(), sceneBytes.size(), tri.data(), tri.size(), x, &brick);
    ASSERT_FALSE(e) << e.message;
    EXPECT_EQ(brick.stats.triangles, plan.triangles[i]);
    e = bakeBrick(o, brick, plan.bake.grid, level, plan.codes[i], &part, nullptr);
    ASSERT_FALSE(e) << e.message;
    std::vector<std::uint8_t> a, b;
    ASSERT_FALSE(serializeBrick(whole, 5, static_cast<std::uint32_t>(i), &a));
    ASSERT_FALSE(serializeBrick(part, 5, static_cast<std::uint32_t>(i), &b));
    EXPECT_EQ(masked(a), masked(b)) << "brick " << i << " (code " << plan.codes[i] << ")";
  }
}

TEST(BrickTriangles, BricksFromTheirFilesEqualBricksFromTheWholeScene) {
  const std::string models = SVO_ASSIMP_MODELS_DIR;
  const std::string dir = scratch("equal");
  const std::string ply = dir + "/terrain.ply";
  testutil::writeColourPly(ply, 40, false);
  struct Case {
    std::string path;
    std::uint32_t res;
    std::vector<std::uint32_t> levels;
    BakeOptions::Shape shape;
  } cases[] = {
      {ply, 64, {1, 3}, BakeOptions::Shape::Slab},
      {ply, 32, {2}, BakeOptions::Shape::Cube},
      {models + "/OBJ/spider.obj", 32, {1, 2}, BakeOptions::Shape::Slab},
      {models + "/glTF2/BoxTextured-glTF/BoxTextured.gltf", 32, {1, 2, 3}, BakeOptions::Shape::Slab},
  };
  for (const Case& c : cases) {
    Scene scene;
    Error e = importScene(c.path, &scene);
    ASSERT_FALSE(e) << e.message;
    for (const std::uint32_t level : c.levels) {
      expectBricksEqual(scene, c.res, level, c.shape, scratch("equal-case"), c.path);
    }
  }
  Scene sphere = testutil::sphereScene(0.8, 12, 16);
  expectBricksEqual(sphere, 32, 2, BakeOptions::Shape::Slab, scratch("equal-sphere"), "sphere");
}

// The streamed plan of a PLY (binary and ASCII, vertex and face colours) writes the files the
// in-core plan writes from importScene's Scene, and the same plan, whatever the buffer size.
TEST(BrickTriangles, StreamedPlyPlanWritesTheInCoreFiles) {
  for (const int variant : {0, 1, 2}) {
    SCOPED_TRACE("variant " + std::to_string(variant));
    const std::string dir = scratch("stream" + std::to_string(variant));
    const std::string ply = dir + "/t.ply";
    testutil::writeColourPly(ply, 24, variant == 1, variant == 2);
    Scene scene;
    Error e = importScene(ply, &scene);
    ASSERT_FALSE(e) << e.message;
    const BakeOptions o = options(64, BakeOptions::Shape::Slab, 1);
    const std::uint32_t level = 2;
    BrickPlan inCore;
    ASSERT_FALSE(planBricks(o, scene, level, &inCore));
    BrickSceneInfo info;
    info.key = 9;
    std::string sf1, sf2;
    std::vector<std::string> n1, n2;
    const std::string d1 = scratch("stream-a"), d2 = scratch("stream-b");
    ASSERT_FALSE(writeBrickTriangleFiles(scene, inCore, info, d1, "p", &sf1, &n1));
    PlyBrickPlanner planner;
    e = planner.open(ply, nullptr);
    ASSERT_FALSE(e) << e.message;
    EXPECT_EQ(planner.summary().stats.triangles, scene.stats.triangles);
    EXPECT_EQ(planner.summary().bounds_min, scene.bounds_min);
    EXPECT_EQ(planner.summary().bounds_max, scene.bounds_max);
    BrickPlan streamed;
    e = planner.plan(o, static_cast<int>(level), &streamed, nullptr);
    ASSERT_FALSE(e) << e.message;
    EXPECT_EQ(streamed.codes, inCore.codes);
    EXPECT_EQ(streamed.triangles, inCore.triangles);
    EXPECT_EQ(streamed.estimated_voxels, inCore.estimated_voxels);
    EXPECT_EQ(streamed.bake.estimated_voxels, inCore.bake.estimated_voxels);
    EXPECT_EQ(streamed.bake.estimated_peak_bytes, inCore.bake.estimated_peak_bytes);
    EXPECT_EQ(streamed.bake.grid.origin, inCore.bake.grid.origin);
    EXPECT_EQ(streamed.bake.grid.voxel_size, inCore.bake.grid.voxel_size);
    e = planner.write(streamed, info, d2, "p", &sf2, &n2, nullptr);
    ASSERT_FALSE(e) << e.message;
    EXPECT_EQ(slurp(d1 + "/" + sf1), slurp(d2 + "/" + sf2));
    ASSERT_EQ(n1, n2);
    for (std::size_t i = 0; i < n1.size(); ++i) EXPECT_EQ(slurp(d1 + "/" + n1[i]), slurp(d2 + "/" + n2[i])) << n1[i];
    // The level choice under a memory limit is chooseBrickLevel's.
    BakeOptions mo = o;
    mo.max_memory = inCore.bake.estimated_peak_bytes - 1;
    BrickPlan c1, c2;
    const Error e1 = chooseBrickLevel(mo, scene, mo.max_memory, &c1);
    const Error e2 = planner.plan(mo, -1, &c2, nullptr);
    EXPECT_EQ(e1.code, e2.code) << e1.message << " / " << e2.message;
    EXPECT_EQ(c1.level, c2.level);
    EXPECT_EQ(c1.codes, c2.codes);
  }
  // A tiny buffer (flushed every few records) gives the same bytes.
  const std::string dir = scratch("buffer");
  const std::string ply = dir + "/t.ply";
  testutil::writeColourPly(ply, 24, false);
  Scene scene;
  ASSERT_FALSE(importScene(ply, &scene));
  BrickPlan plan;
  ASSERT_FALSE(planBricks(options(64, BakeOptions::Shape::Slab, 1), scene, 2, &plan));
  BrickSceneInfo info;
  const std::string d1 = scratch("buffer-a"), d2 = scratch("buffer-b");
  std::string sf;
  std::vector<std::string> big;
  ASSERT_FALSE(writeBrickTriangleFiles(scene, plan, info, d1, "p", &sf, &big));
  {
    BrickTriangleWriter w(d2, "p", info, plan.level, 1024);
    BrickPass pass(plan.bake, plan.level, ~std::uint64_t{0});
    std::vector<std::uint64_t> codes;
    bool degenerate = false;
    const MeshPart& part = scene.parts[0];
    std::vector<std::uint8_t> sceneBytes = slurp(d1 + "/" + sf);
    std::uint64_t checksum = 0;
    for (int k = 0; k < 8; ++k) checksum |= std::uint64_t{sceneBytes[sceneBytes.size() - 8 + static_cast<std::size_t>(k)]} << (8 * k);
    w.setSceneChecksum(checksum);
    for (std::size_t t = 0; t < part.triangles.size(); ++t) {
      const auto& tri = part.triangles[t];
      ASSERT_FALSE(pass.add(part.positions[tri[0]], part.positions[tri[1]], part.positions[tri[2]], &codes, &degenerate));
      const std::array<float, 3> p[3] = {part.positions[tri[0]], part.positions[tri[1]], part.positions[tri[2]]};
      const std::array<float, 4> c[3] = {part.colors[tri[0]], part.colors[tri[1]], part.colors[tri[2]]};
      ASSERT_FALSE(w.add(codes, t, 0, p, nullptr, c, nullptr));
    }
    std::vector<std::string> small;
    ASSERT_FALSE(w.finish(plan, &small));
    ASSERT_EQ(small, big);
  }
  for (const std::string& n : big) EXPECT_EQ(slurp(d1 + "/" + n), slurp(d2 + "/" + n)) << n;
}

TEST(BrickTriangles, CorruptFilesAreRefused) {
  const std::string dir = scratch("corrupt");
  const std::string models = SVO_ASSIMP_MODELS_DIR;
  Scene scene;
  ASSERT_FALSE(importScene(models + "/glTF2/BoxTextured-glTF/BoxTextured.gltf", &scene));
  BrickPlan plan;
  ASSERT_FALSE(planBricks(options(16, BakeOptions::Shape::Slab, 1), scene, 1, &plan));
  BrickSceneInfo info;
  info.key = 3;
  std::string sf;
  std::vector<std::string> names;
  ASSERT_FALSE(writeBrickTriangleFiles(scene, plan, info, dir, "p", &sf, &names));
  const auto sb = slurp(dir + "/" + sf);
  const auto tb = slurp(dir + "/" + names[0]);
  ASSERT_GT(sb.size(), 1000u);  // the texture travels in the scene file
  const BrickTriangleExpect x{3, 0, 1, plan.codes[0], plan.triangles[0]};
  Scene out;
  ASSERT_FALSE(loadBrickScene(sb.data(), sb.size(), tb.data(), tb.size(), x, &out));
  for (std::size_t n = 0; n < tb.size(); ++n) {
    const Error e = loadBrickScene(sb.data(), sb.size(), tb.data(), n, x, &out);
    EXPECT_EQ(e.code, ErrorCode::InvalidInput) << "triangle file truncated to " << n;
  }
  for (std::size_t n = 0; n < sb.size(); n += (n < 256 ? 1 : 97)) {
    const Error e = loadBrickScene(sb.data(), n, tb.data(), tb.size(), x, &out);
    EXPECT_EQ(e.code, ErrorCode::InvalidInput) << "scene file truncated to " << n;
  }
  for (std::size_t i = 0; i < tb.size(); ++i) {
    auto bad = tb;
    bad[i] ^= 0x10;
    const Error e = loadBrickScene(sb.data(), sb.size(), bad.data(), bad.size(), x, &out);
    EXPECT_EQ(e.code, ErrorCode::InvalidInput) << "byte " << i << " flipped";
    EXPECT_EQ(e.message.rfind("triangle file: ", 0), 0u) << e.message;
  }
  for (std::size_t i = 0; i < sb.size(); i += (i < 256 ? 1 : 131)) {
    auto bad = sb;
    bad[i] ^= 0x10;
    const Error e = loadBrickScene(bad.data(), bad.size(), tb.data(), tb.size(), x, &out);
    EXPECT_EQ(e.code, ErrorCode::InvalidInput) << "scene byte " << i << " flipped";
  }
  // Another brick's file, another plan's key, another count.
  if (names.size() > 1) {
    const auto other = slurp(dir + "/" + names[1]);
    const Error e = loadBrickScene(sb.data(), sb.size(), other.data(), other.size(), x, &out);
    EXPECT_NE(e.message.find("not brick 0"), std::string::npos) << e.message;
  }
  BrickTriangleExpect y = x;
  y.key = 4;
  EXPECT_NE(loadBrickScene(sb.data(), sb.size(), tb.data(), tb.size(), y, &out).message.find("another plan"), std::string::npos);
  y = x;
  y.triangles += 1;
  EXPECT_EQ(loadBrickScene(sb.data(), sb.size(), tb.data(), tb.size(), y, &out).code, ErrorCode::InvalidInput);
}

}  // namespace
}  // namespace svo::bake
