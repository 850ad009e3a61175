// The bricked bake (svo/bake/brick.h) against the in-core bake: the same bytes for every brick
// level, thread count and shape mode, on analytic scenes and real meshes; brick files round-trip
// and refuse corruption.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include <unistd.h>

#include "bake_test_util.h"
#include "svo/bake/brick.h"
#include "svo/bake/import.h"
#include "svo/format/format.h"

namespace svo::bake {
namespace {

using testutil::boxScene;
using testutil::sphereScene;
using testutil::updateBounds;

std::vector<std::uint8_t> inCore(const Scene& s, std::uint32_t res, BakeOptions::Shape shape, unsigned threads) {
  BakeOptions o;
  o.resolution = res;
  o.threads = threads;
  o.shape = shape;
  o.metadata = "{\"m\":1}";
  format::Tree tree;
  Error e = bake(o, s, &tree, nullptr, nullptr);
  EXPECT_FALSE(e) << e.message;
  std::vector<std::uint8_t> bytes;
  EXPECT_FALSE(format::serialize(tree, &bytes));
  return bytes;
}

// viaFiles: every brick through serializeBrick/parseBrick before the merge (the CLI's path).
std::vector<std::uint8_t> bricked(const Scene& s, std::uint32_t res, std::uint32_t level, BakeOptions::Shape shape,
                                  unsigned threads, bool viaFiles, BakeStats* statsOut = nullptr) {
  BakeOptions o;
  o.resolution = res;
  o.threads = threads;
  o.shape = shape;
  o.metadata = "{\"m\":1}";
  BrickPlan plan;
  Error e = planBricks(o, s, level, &plan);
  EXPECT_FALSE(e) << e.message;
  format::Tree tree;
  BakeStats stats;
  if (!viaFiles) {
    e = bakeBricked(o, s, plan, &tree, &stats, nullptr);
    EXPECT_FALSE(e) << e.message;
  } else {
    MergeSpec spec;
    spec.grid = plan.bake.grid;
    spec.level = level;
    spec.bounds_min = s.bounds_min;
    spec.bounds_max = s.bounds_max;
    spec.shape = shape;
    spec.metadata = o.metadata;
    BrickMerger merger(spec);
    for (std::size_t i = 0; i < plan.codes.size(); ++i) {
      BrickResult r;
      e = bakeBrick(o, s, plan.bake.grid, level, plan.codes[i], &r, nullptr);
      EXPECT_FALSE(e) << e.message;
      std::vector<std::uint8_t> file;
      EXPECT_FALSE(serializeBrick(r, 42, static_cast<std::uint32_t>(i), &file));
      BrickResult back;
      std::uint64_t key = 0;
      std::uint32_t index = 0;
      e = parseBrick(file.data(), file.size(), &back, &key, &index);
      EXPECT_FALSE(e) << e.message;
      EXPECT_EQ(key, 42u);
      EXPECT_EQ(index, i);
      e = merger.add(std::move(back));
      EXPECT_FALSE(e) << e.message;
    }
    e = merger.finish(&tree, &stats, nullptr);
    EXPECT_FALSE(e) << e.message;
  }
  if (statsOut) *statsOut = stats;
  std::vector<std::uint8_t> bytes;
  EXPECT_FALSE(format::serialize(tree, &bytes));
  return bytes;
}

// A fresh directory under the system's temporary one, removed with its files at the end.
struct TempDir {
  std::string path;
  explicit TempDir(const std::string& tag) {
    path = (std::filesystem::temp_directory_path() / ("svo_brick_" + tag + "_" + std::to_string(getpid()))).string();
    std::filesystem::remove_all(path);
    std::filesystem::create_directories(path);
  }
  ~TempDir() { std::filesystem::remove_all(path); }
};

std::vector<std::uint8_t> readFile(const std::string& p) {
  std::ifstream f(p, std::ios::binary);
  return std::vector<std::uint8_t>(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
}

void writeFile(const std::string& p, const std::vector<std::uint8_t>& b) {
  std::ofstream f(p, std::ios::binary | std::ios::trunc);
  f.write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(b.size()));
}

// The streaming merge (svo-bake --merge, --max-memory): every brick written to its file in `dir`,
// indexed from the file, then StreamingMerge writes `dir`/out.svo; its bytes (empty on failure).
std::vector<std::uint8_t> streamed(const Scene& s, std::uint32_t res, std::uint32_t level, BakeOptions::Shape shape,
                                   unsigned threads, const std::string& dir, BakeStats* statsOut = nullptr) {
  BakeOptions o;
  o.resolution = res;
  o.threads = threads;
  o.shape = shape;
  o.metadata = "{\"m\":1}";
  BrickPlan plan;
  Error e = planBricks(o, s, level, &plan);
  EXPECT_FALSE(e) << e.message;
  MergeSpec spec;
  spec.grid = plan.bake.grid;
  spec.level = level;
  spec.bounds_min = s.bounds_min;
  spec.bounds_max = s.bounds_max;
  spec.shape = shape;
  spec.metadata = o.metadata;
  StreamingMerge merger(spec);
  for (std::size_t i = 0; i < plan.codes.size(); ++i) {
    BrickResult r;
    e = bakeBrick(o, s, plan.bake.grid, level, plan.codes[i], &r, nullptr);
    EXPECT_FALSE(e) << e.message;
    std::vector<std::uint8_t> bytes;
    EXPECT_FALSE(serializeBrick(r, 42, static_cast<std::uint32_t>(i), &bytes));
    const std::string file = dir + "/" + std::to_string(i) + ".svob";
    writeFile(file, bytes);
    BrickFileIndex x;
    std::uint64_t key = 0;
    std::uint32_t index = 0;
    e = indexBrickFile(file, &x, &key, &index);
    EXPECT_FALSE(e) << e.message;
    EXPECT_EQ(key, 42u);
    EXPECT_EQ(index, i);
    EXPECT_EQ(x.empty(), r.empty());
    e = merger.add(file, std::move(x));
    EXPECT_FALSE(e) << e.message;
  }
  const std::string out = dir + "/out.svo";
  std::filesystem::remove(out);
  format::StagedFiles staged;
  BakeStats stats;
  std::uint64_t bytes = 0;
  std::vector<format::SectionEntry> sections;
  e = merger.write(out, &staged, &stats, nullptr, &bytes, &sections);
  EXPECT_FALSE(e) << e.message;
  if (e) return {};
  EXPECT_FALSE(staged.commit());
  if (statsOut) *statsOut = stats;
  const std::vector<std::uint8_t> file = readFile(out);
  EXPECT_EQ(file.size(), bytes);
  format::View view;
  EXPECT_FALSE(format::View::parse(file.data(), file.size(), &view));
  EXPECT_EQ(view.sections().size(), sections.size());
  return file;
}

Scene sphereAndBox() {
  Scene s = sphereScene(1.0, 24, 48, {0.1, -0.2, 0.3});
  Scene b = boxScene(-0.5f, 0.7f);
  s.parts.push_back(b.parts[0]);
  updateBounds(&s);
  return s;
}

TEST(BrickBake, SyntheticEveryLevelSameBytes) {
  const Scene s = sphereAndBox();
  const auto ref = inCore(s, 64, BakeOptions::Shape::Slab, 2);
  for (std::uint32_t level : {0u, 1u, 2u, 3u, 4u}) {
    BakeStats st;
    EXPECT_EQ(bricked(s, 64, level, BakeOptions::Shape::Slab, 2, false, &st), ref) << "level " << level;
    EXPECT_EQ(st.levels.size(), 7u);
    EXPECT_EQ(st.levels.back().nodes, st.leaf_voxels);
  }
  EXPECT_EQ(bricked(s, 64, 2, BakeOptions::Shape::Slab, 1, true), ref);
  EXPECT_EQ(bricked(s, 64, 3, BakeOptions::Shape::Cube, 1, false), inCore(s, 64, BakeOptions::Shape::Cube, 1));
}

// A mesh of fewer than 1000 triangles: the voxelizer reproduces OpenVDB's subdivided pieces of
// its large triangles, which span many bricks.
TEST(BrickBake, SmallMeshOfLargeTrianglesSameBytes) {
  Scene s = boxScene(-0.5f, 0.7f);
  Scene t = boxScene({0.1f, -0.3f, 0.2f}, {0.9f, 0.4f, 0.35f});
  s.parts.push_back(t.parts[0]);
  updateBounds(&s);
  const auto ref = inCore(s, 64, BakeOptions::Shape::Slab, 2);
  for (std::uint32_t level : {1u, 3u, 4u}) {
    EXPECT_EQ(bricked(s, 64, level, BakeOptions::Shape::Slab, 2, false), ref) << "level " << level;
  }
}

struct RealCase {
  const char* path;
  std::uint32_t res;
  std::vector<std::uint32_t> levels;
};

TEST(BrickBake, RealMeshesSameBytes) {
  const std::vector<RealCase> cases = {
      {"/PLY/Wuson.ply", 128, {1, 2, 3}},
      {"/OBJ/spider.obj", 64, {2, 3}},
      {"/glTF2/2CylinderEngine-glTF-Binary/2CylinderEngine.glb", 64, {1, 3}},
      {"/glTF2/BoxTextured-glTF/BoxTextured.gltf", 32, {1, 2, 4}},
  };
  for (const RealCase& c : cases) {
    Scene s;
    const std::string path = std::string(SVO_ASSIMP_MODELS_DIR) + c.path;
    Error e = importScene(path, &s, nullptr);
    ASSERT_FALSE(e) << path << ": " << e.message;
    const auto ref = inCore(s, c.res, BakeOptions::Shape::Slab, 2);
    for (std::uint32_t level : c.levels) {
      EXPECT_EQ(bricked(s, c.res, level, BakeOptions::Shape::Slab, level == c.levels.front() ? 1u : 2u,
                        level == c.levels.back()),
                ref)
          << c.path << " level " << level;
    }
  }
}

TEST(BrickBake, PlanListsBricksInMortonOrderAndChoosesALevel) {
  const Scene s = sphereAndBox();
  BakeOptions o;
  o.resolution = 256;
  BrickPlan p;
  ASSERT_FALSE(planBricks(o, s, 3, &p));
  ASSERT_FALSE(p.codes.empty());
  EXPECT_LE(p.codes.size(), 512u);
  for (std::size_t i = 1; i < p.codes.size(); ++i) EXPECT_LT(p.codes[i - 1], p.codes[i]);
  EXPECT_EQ(p.triangles.size(), p.codes.size());
  EXPECT_GT(p.estimated_brick_peak_bytes, 0u);
  EXPECT_LT(p.estimated_brick_peak_bytes, p.bake.estimated_peak_bytes);
  EXPECT_TRUE(planBricks(o, s, 11, &p));  // beyond kMaxBrickLevel / the leaves
  // A limit between the finest level's estimate (level 3: bricks of 32 cells) and the in-core
  // one picks a level > 0 that fits.
  BrickPlan fine;
  ASSERT_FALSE(planBricks(o, s, 3, &fine));
  ASSERT_LT(fine.estimated_peak_bytes, fine.bake.estimated_peak_bytes);
  BrickPlan chosen;
  const std::uint64_t limit = fine.estimated_peak_bytes + 1;
  ASSERT_FALSE(chooseBrickLevel(o, s, limit, &chosen));
  EXPECT_GE(chosen.level, 1u);
  EXPECT_LE(chosen.estimated_peak_bytes, limit);
  const Error e = chooseBrickLevel(o, s, 1000, &chosen);
  EXPECT_EQ(e.code, ErrorCode::OverBudget);
  EXPECT_NE(e.message.find("exceeds the limit of 1000"), std::string::npos) << e.message;
}

TEST(BrickBake, BrickFilesRefuseCorruption) {
  const Scene s = sphereAndBox();
  BakeOptions o;
  o.resolution = 32;
  BrickPlan plan;
  ASSERT_FALSE(planBricks(o, s, 1, &plan));
  BrickResult r;
  ASSERT_FALSE(bakeBrick(o, s, plan.bake.grid, 1, plan.codes[0], &r, nullptr));
  ASSERT_FALSE(r.empty());
  std::vector<std::uint8_t> file;
  ASSERT_FALSE(serializeBrick(r, 7, 0, &file));
  BrickResult back;
  std::uint64_t key;
  std::uint32_t index;
  ASSERT_FALSE(parseBrick(file.data(), file.size(), &back, &key, &index));
  // Every truncation fails cleanly.
  for (std::size_t n = 0; n < file.size(); n += (n < 64 ? 1 : 97)) {
    EXPECT_TRUE(parseBrick(file.data(), n, &back, &key, &index)) << n;
  }
  // A flipped byte anywhere fails (the checksum, or the magic).
  for (std::size_t i = 0; i < file.size(); i += 53) {
    std::vector<std::uint8_t> bad = file;
    bad[i] ^= 0x10;
    const Error e = parseBrick(bad.data(), bad.size(), &back, &key, &index);
    EXPECT_EQ(e.code, ErrorCode::InvalidInput) << i;
  }
  std::vector<std::uint8_t> junk(100, 'x');
  const Error e = parseBrick(junk.data(), junk.size(), &back, &key, &index);
  EXPECT_NE(e.message.find("wrong magic"), std::string::npos) << e.message;
}

// A brick file parseBrick accepts is exactly what serializeBrick writes (the fuzz_brick target's
// check): an empty brick whose shape flag is set, with a valid checksum, is refused (found by
// fuzz_brick; the input is tests/data/fuzz/fuzz_brick/regression-empty-brick-shape-flag.svob).
TEST(BrickBake, BrickFilesAreCanonical) {
  BrickResult empty;
  empty.resolution = 32;
  empty.level = 1;
  empty.code = 3;
  std::vector<std::uint8_t> file;
  ASSERT_FALSE(serializeBrick(empty, 7, 2, &file));
  BrickResult back;
  std::uint64_t key = 0;
  std::uint32_t index = 0;
  ASSERT_FALSE(parseBrick(file.data(), file.size(), &back, &key, &index));
  EXPECT_TRUE(back.empty());
  EXPECT_EQ(key, 7u);
  EXPECT_EQ(index, 2u);
  std::vector<std::uint8_t> again;
  ASSERT_FALSE(serializeBrick(back, key, index, &again));
  EXPECT_EQ(again, file);
  // The shape flag (bytes 44..47, after the level count) set on the empty brick, checksum fixed.
  std::vector<std::uint8_t> flagged = file;
  flagged[44] = 1;
  const std::uint64_t h = fnv1a64(flagged.data(), flagged.size() - 8);
  for (int i = 0; i < 8; ++i) flagged[flagged.size() - 8 + static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(h >> (8 * i));
  const Error refused = parseBrick(flagged.data(), flagged.size(), &back, &key, &index);
  EXPECT_EQ(refused.code, ErrorCode::InvalidInput);
  EXPECT_NE(refused.message.find("shape flag set on an empty brick"), std::string::npos) << refused.message;
}

// The streaming merge (brick files on disk, the output written section by section) gives the
// in-core bytes, and the same stats as the in-memory merge, at every brick level, both shapes
// and thread counts, on the synthetic scene and on real meshes.
TEST(BrickBake, StreamingMergeSameBytes) {
  TempDir dir("stream");
  const Scene s = sphereAndBox();
  const auto ref = inCore(s, 64, BakeOptions::Shape::Slab, 2);
  for (std::uint32_t level : {0u, 1u, 2u, 3u, 4u}) {
    BakeStats st, mem;
    EXPECT_EQ(streamed(s, 64, level, BakeOptions::Shape::Slab, level % 2 ? 1u : 2u, dir.path, &st), ref)
        << "level " << level;
    bricked(s, 64, level, BakeOptions::Shape::Slab, 2, false, &mem);
    ASSERT_EQ(st.levels.size(), mem.levels.size());
    for (std::size_t l = 0; l < st.levels.size(); ++l) {
      EXPECT_EQ(st.levels[l].nodes, mem.levels[l].nodes) << level << " " << l;
      EXPECT_EQ(st.levels[l].redundant, mem.levels[l].redundant) << level << " " << l;
      EXPECT_EQ(st.levels[l].shape_full, mem.levels[l].shape_full) << level << " " << l;
      EXPECT_EQ(st.levels[l].normal_disagreements, mem.levels[l].normal_disagreements) << level << " " << l;
    }
    EXPECT_EQ(st.total_nodes, mem.total_nodes);
    EXPECT_EQ(st.leaf_voxels, mem.leaf_voxels);
    EXPECT_EQ(st.shape_pairs, mem.shape_pairs);
  }
  EXPECT_EQ(streamed(s, 64, 3, BakeOptions::Shape::Cube, 2, dir.path), inCore(s, 64, BakeOptions::Shape::Cube, 1));
  const std::vector<RealCase> cases = {
      {"/PLY/Wuson.ply", 128, {1, 3}},
      {"/OBJ/spider.obj", 64, {2, 3}},
      {"/glTF2/2CylinderEngine-glTF-Binary/2CylinderEngine.glb", 64, {1, 3}},
      {"/glTF2/BoxTextured-glTF/BoxTextured.gltf", 32, {1, 4}},
  };
  for (const RealCase& c : cases) {
    Scene m;
    const std::string path = std::string(SVO_ASSIMP_MODELS_DIR) + c.path;
    Error e = importScene(path, &m, nullptr);
    ASSERT_FALSE(e) << path << ": " << e.message;
    const auto slab = inCore(m, c.res, BakeOptions::Shape::Slab, 2);
    for (std::uint32_t level : c.levels) {
      EXPECT_EQ(streamed(m, c.res, level, BakeOptions::Shape::Slab, level == c.levels.front() ? 1u : 2u, dir.path), slab)
          << c.path << " level " << level;
    }
    EXPECT_EQ(streamed(m, c.res, c.levels.back(), BakeOptions::Shape::Cube, 2, dir.path),
              inCore(m, c.res, BakeOptions::Shape::Cube, 2))
        << c.path << " cube";
  }
}

// indexBrick refuses exactly what parseBrick refuses, with the same message; a brick file that
// changes between the check and the streaming merge's read is refused, and no output is left.
// The merges' check of the format's node limits (checkMergeCounts, what BrickMerger::finish and
// StreamingMerge::add/write call on their counts): per level and over the file, 2^32 - 1 each,
// named in the message; the old 2^27 per level is no longer a limit. Counts only: nothing of
// such a bake is allocated.
TEST(BrickBake, MergeRefusesCountsOverTheFormatLimits) {
  std::vector<std::uint64_t> counts;
  for (std::uint32_t l = 0; l < 11; ++l) counts.push_back(std::uint64_t{1} << (3 * l));  // 153391689 + 2^30
  counts.push_back((std::uint64_t{1} << 27) + 1);
  EXPECT_FALSE(checkMergeCounts(counts));
  counts.back() = std::uint64_t{format::kMaxTotalNodes} - 153391689 - (std::uint64_t{1} << 30);
  EXPECT_FALSE(checkMergeCounts(counts));  // exactly 2^32 - 1 nodes
  ++counts.back();
  Error e = checkMergeCounts(counts);
  EXPECT_EQ(e.code, ErrorCode::OverBudget);
  EXPECT_EQ(e.message,
            "levels 0..11 hold 4294967296 nodes, more than the format's 4294967295 in one file (node ids are 32 bits)");
  counts.back() = std::uint64_t{1} << 32;
  e = checkMergeCounts(counts);
  EXPECT_EQ(e.code, ErrorCode::OverBudget);
  EXPECT_EQ(e.message, "level 11 has 4294967296 nodes, more than the format's 4294967295 per level");
  // Levels not counted yet (0) are no error.
  EXPECT_FALSE(checkMergeCounts({0, 0, 0, 5000000000u / 2}));
}

TEST(BrickBake, StreamingMergeChecksItsBrickFiles) {
  const Scene s = sphereAndBox();
  BakeOptions o;
  o.resolution = 32;
  BrickPlan plan;
  ASSERT_FALSE(planBricks(o, s, 1, &plan));
  BrickResult r;
  ASSERT_FALSE(bakeBrick(o, s, plan.bake.grid, 1, plan.codes[0], &r, nullptr));
  std::vector<std::uint8_t> file;
  ASSERT_FALSE(serializeBrick(r, 7, 0, &file));
  BrickResult back;
  BrickFileIndex x;
  std::uint64_t key = 0;
  std::uint32_t index = 0;
  for (std::size_t n = 0; n < file.size(); n += (n < 64 ? 1 : 97)) {
    const Error a = parseBrick(file.data(), n, &back, &key, &index);
    const Error b = indexBrick(file.data(), n, &x, &key, &index);
    EXPECT_TRUE(a) << n;
    EXPECT_EQ(a.message, b.message) << n;
  }
  for (std::size_t i = 0; i < file.size(); i += 53) {
    std::vector<std::uint8_t> bad = file;
    bad[i] ^= 0x10;
    const Error b = indexBrick(bad.data(), bad.size(), &x, &key, &index);
    EXPECT_EQ(b.code, ErrorCode::InvalidInput) << i;
    EXPECT_EQ(b.message, parseBrick(bad.data(), bad.size(), &back, &key, &index).message) << i;
  }
  // A whole-cube slab byte with a non-zero offset (what checkTree refuses), checksum fixed.
  ASSERT_FALSE(indexBrick(file.data(), file.size(), &x, &key, &index));
  ASSERT_TRUE(x.slabs);
  std::vector<std::uint8_t> slab = file;
  slab[static_cast<std::size_t>(x.offsets[0]) + 13 * 8 + 1 + 3 + 2] = 0x0F;  // level B's one slab
  const std::uint64_t h = fnv1a64(slab.data(), slab.size() - 8);
  for (int i = 0; i < 8; ++i) slab[slab.size() - 8 + static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(h >> (8 * i));
  const Error canon = indexBrick(slab.data(), slab.size(), &x, &key, &index);
  EXPECT_EQ(canon.code, ErrorCode::InvalidInput);
  EXPECT_NE(canon.message.find("not canonical"), std::string::npos) << canon.message;
  TempDir dir("changed");
  const std::string missing = dir.path + "/none.svob";
  EXPECT_EQ(indexBrickFile(missing, &x, &key, &index).code, ErrorCode::IoError);

  // Two bricks merged; the second rewritten (same size, one mask byte changed) after add().
  MergeSpec spec;
  spec.grid = plan.bake.grid;
  spec.level = 1;
  spec.bounds_min = s.bounds_min;
  spec.bounds_max = s.bounds_max;
  StreamingMerge merger(spec);
  std::vector<std::uint8_t> second;
  for (std::size_t i = 0; i < 2; ++i) {
    BrickResult b;
    ASSERT_FALSE(bakeBrick(o, s, plan.bake.grid, 1, plan.codes[i], &b, nullptr));
    std::vector<std::uint8_t> bytes;
    ASSERT_FALSE(serializeBrick(b, 7, static_cast<std::uint32_t>(i), &bytes));
    const std::string f = dir.path + "/" + std::to_string(i) + ".svob";
    writeFile(f, bytes);
    ASSERT_FALSE(indexBrickFile(f, &x, &key, &index));
    const std::size_t maskAt = static_cast<std::size_t>(x.offsets[1]) + 13 * 8;  // level B+1's first mask
    ASSERT_FALSE(merger.add(f, std::move(x)));
    if (i == 1) {
      bytes[maskAt] = 0;  // a node without children
      writeFile(f, bytes);
    }
  }
  const std::string out = dir.path + "/out.svo";
  format::StagedFiles staged;
  std::uint64_t fileBytes = 0;
  const Error e = merger.write(out, &staged, nullptr, nullptr, &fileBytes);
  EXPECT_EQ(e.code, ErrorCode::InvalidInput);
  EXPECT_NE(e.message.find("changed since it was checked"), std::string::npos) << e.message;
  EXPECT_FALSE(staged.commit());  // nothing staged
  EXPECT_FALSE(std::filesystem::exists(out));
  std::size_t left = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir.path)) left += entry.path().extension() != ".svob";
  EXPECT_EQ(left, 0u);  // no temporary either
}


// The streaming merge's second pass checks each brick's checksum again over the bytes it
// reads: a brick rewritten after add() with the same structure but another colour, normal or
// header byte (checksum recomputed or not) is refused, with no output, where the structural
// checks alone would pass it (before this check the merge wrote the new attributes).
TEST(BrickBake, StreamingMergeRechecksAttributeBytes) {
  const Scene s = sphereAndBox();
  BakeOptions o;
  o.resolution = 32;
  BrickPlan plan;
  ASSERT_FALSE(planBricks(o, s, 1, &plan));
  MergeSpec spec;
  spec.grid = plan.bake.grid;
  spec.level = 1;
  spec.bounds_min = s.bounds_min;
  spec.bounds_max = s.bounds_max;
  TempDir dir("recheck");
  std::vector<std::vector<std::uint8_t>> files;
  std::vector<BrickFileIndex> index;
  std::vector<std::string> paths;
  for (std::size_t i = 0; i < plan.codes.size(); ++i) {
    BrickResult b;
    ASSERT_FALSE(bakeBrick(o, s, plan.bake.grid, 1, plan.codes[i], &b, nullptr));
    if (b.empty()) continue;
    std::vector<std::uint8_t> bytes;
    ASSERT_FALSE(serializeBrick(b, 7, static_cast<std::uint32_t>(i), &bytes));
    paths.push_back(dir.path + "/" + std::to_string(i) + ".svob");
    files.push_back(std::move(bytes));
  }
  ASSERT_GE(files.size(), 2u);
  // Where the edits go: the first colour byte of the second brick's finest level, its first
  // normal byte, and a header byte (a timing field), each with and without the checksum fixed.
  BrickFileIndex x;
  std::uint64_t key = 0;
  std::uint32_t idx = 0;
  writeFile(paths[1], files[1]);
  ASSERT_FALSE(indexBrickFile(paths[1], &x, &key, &idx));
  const std::size_t leafAt = static_cast<std::size_t>(x.offsets.back()) + 13 * 8;  // leaf level: no masks
  const std::uint64_t leaves = x.info.counts.back().nodes;
  struct Edit {
    const char* what;
    std::size_t at;
    bool fixChecksum;
  };
  const Edit edits[] = {
      {"colour", leafAt, true},
      {"colour", leafAt, false},
      {"normal", leafAt + 3 * static_cast<std::size_t>(leaves), true},
      {"header", 8 + 4 + 4 + 8 + 4 + 4 + 8 + 4 + 4 + 24 + 7 * 8 + 3, true},  // a byte of seconds_voxelize
  };
  for (const Edit& ed : edits) {
    StreamingMerge merger(spec);
    for (std::size_t i = 0; i < files.size(); ++i) {
      writeFile(paths[i], files[i]);
      ASSERT_FALSE(indexBrickFile(paths[i], &x, &key, &idx));
      ASSERT_FALSE(merger.add(paths[i], std::move(x)));
    }
    std::vector<std::uint8_t> bad = files[1];
    bad[ed.at] ^= 0x01;
    if (ed.fixChecksum) {
      const std::uint64_t h = fnv1a64(bad.data(), bad.size() - 8);
      for (int q = 0; q < 8; ++q) bad[bad.size() - 8 + static_cast<std::size_t>(q)] = static_cast<std::uint8_t>(h >> (8 * q));
      // The rewritten file is a valid brick on its own: only the second check can tell.
      ASSERT_FALSE(indexBrick(bad.data(), bad.size(), &x, &key, &idx)) << ed.what;
    }
    writeFile(paths[1], bad);
    const std::string out = dir.path + "/out.svo";
    format::StagedFiles staged;
    const Error e = merger.write(out, &staged, nullptr, nullptr, nullptr);
    EXPECT_EQ(e.code, ErrorCode::InvalidInput) << ed.what;
    EXPECT_NE(e.message.find("changed since it was checked (checksum"), std::string::npos) << ed.what << ": " << e.message;
    EXPECT_NE(e.message.find(paths[1]), std::string::npos) << e.message;
    EXPECT_FALSE(std::filesystem::exists(out)) << ed.what;
  }
  // Unchanged files merge.
  StreamingMerge merger(spec);
  for (std::size_t i = 0; i < files.size(); ++i) {
    writeFile(paths[i], files[i]);
    ASSERT_FALSE(indexBrickFile(paths[i], &x, &key, &idx));
    ASSERT_FALSE(merger.add(paths[i], std::move(x)));
  }
  format::StagedFiles staged;
  const std::string out = dir.path + "/out.svo";
  ASSERT_FALSE(merger.write(out, &staged, nullptr, nullptr, nullptr));
  ASSERT_FALSE(staged.commit());
  EXPECT_TRUE(std::filesystem::exists(out));
}

}  // namespace
}  // namespace svo::bake
