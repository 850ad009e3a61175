// format::StreamWriter (the bricked bake's streaming merge writes through it): the bytes of
// serialize() for the same content given in pieces, sections in any order; refusals leave
// nothing behind.
#include "svo/format/format.h"
#include "svo/format/slab.h"
#include "test_trees.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <string>
#include <vector>

#include <unistd.h>

namespace svo::format {
namespace {

std::string tempPath(const std::string& tag) {
  const auto dir = std::filesystem::temp_directory_path() / ("svo_stream_writer_" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);
  return (dir / tag).string();
}

std::size_t filesIn(const std::string& path) {
  const auto dir = std::filesystem::path(path).parent_path();
  std::size_t n = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) n += e.path().filename().string().find(std::filesystem::path(path).filename().string()) != std::string::npos;
  return n;
}

StreamLayout layoutOf(const Tree& t) {
  StreamLayout l;
  for (const auto& d : t.levels) l.nodes.push_back(d.nodeCount());
  l.shaped = !t.levels.front().slabs.empty();
  l.flags = t.flags;
  for (int a = 0; a < 3; ++a) {
    l.bounds_min[a] = t.bounds_min[a];
    l.bounds_max[a] = t.bounds_max[a];
    l.grid_origin[a] = t.grid_origin[a];
  }
  l.voxel_size = t.voxel_size;
  l.metadata = t.metadata;
  return l;
}

// Every section's content of `ref` (serialize's bytes) appended in random pieces, the sections
// in a shuffled order; the file written must be `ref`.
void streamAndCompare(const Tree& t, std::uint32_t seed) {
  std::vector<std::uint8_t> ref;
  ASSERT_FALSE(serialize(t, &ref));
  View view;
  ASSERT_FALSE(View::parse(ref.data(), ref.size(), &view));
  const std::string path = tempPath("out" + std::to_string(seed) + ".svo");
  StreamWriter w;
  ASSERT_FALSE(w.open(path, layoutOf(t)));
  ASSERT_EQ(w.fileSize(), ref.size());
  std::vector<SectionEntry> order;
  for (const SectionEntry& e : view.sections())
    if (e.level != kGlobalLevel) order.push_back(e);  // the writer made the global ones
  std::mt19937 rng(seed);
  std::shuffle(order.begin(), order.end(), rng);
  for (const SectionEntry& e : order) {
    std::uint64_t done = 0;
    while (done < e.size) {
      // Mostly small pieces (odd sizes cross the 8-byte words of the checksum), some large.
      const std::uint64_t piece = std::min<std::uint64_t>(e.size - done, rng() % 4 == 0 ? 70000 : rng() % 13);
      ASSERT_FALSE(w.append(static_cast<SectionType>(e.type), e.level, ref.data() + e.offset + done, piece));
      done += piece;
    }
  }
  StagedFiles staged;
  ASSERT_FALSE(w.finish(&staged));
  ASSERT_FALSE(staged.commit());
  std::ifstream f(path, std::ios::binary);
  const std::vector<std::uint8_t> got((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  EXPECT_EQ(got, ref);
  std::filesystem::remove(path);
}

TEST(StreamWriter, PiecesGiveSerializeBytes) {
  Tree small = test::buildTree(16, test::randomLeaves(16, 300, 1));
  streamAndCompare(small, 1);
  Tree big = test::buildTree(256, test::randomLeaves(256, 60000, 2));
  streamAndCompare(big, 2);
  for (auto& d : big.levels) d.slabs.assign(d.nodeCount(), kSlabFull);  // format 1.1
  streamAndCompare(big, 3);
  Tree one = test::buildTree(1, {{0, 0, 0, {1, 2, 3}, 7}});
  streamAndCompare(one, 4);
}

TEST(StreamWriter, RefusesWrongContentAndLeavesNothing) {
  const Tree t = test::buildTree(16, test::randomLeaves(16, 100, 5));
  const std::string path = tempPath("refused.svo");
  StreamLayout bad = layoutOf(t);
  bad.nodes[1] = 9;  // more than 8 x the root
  StreamWriter w;
  EXPECT_EQ(w.open(path, bad).status, Status::InvalidArgument);
  ASSERT_FALSE(w.open(path, layoutOf(t)));
  const std::uint8_t junk[4] = {1, 1, 1, 1};
  // A section the layout lacks (masks of the leaf level), content beyond a section's size.
  EXPECT_EQ(w.append(SectionType::Masks, 4, junk, 1).status, Status::InvalidArgument);
  EXPECT_EQ(w.append(SectionType::Masks, 0, junk, 2).status, Status::InvalidArgument);
  ASSERT_FALSE(w.append(SectionType::Masks, 0, junk, 1));
  StagedFiles staged;
  const Error e = w.finish(&staged);  // most sections empty
  EXPECT_EQ(e.status, Status::InvalidArgument);
  EXPECT_NE(e.message.find("bytes"), std::string::npos) << e.message;
  EXPECT_FALSE(std::filesystem::exists(path));
  EXPECT_EQ(filesIn(path), 0u);  // the temporary removed
  {
    StreamWriter dropped;  // never finished: the destructor removes the temporary
    ASSERT_FALSE(dropped.open(path, layoutOf(t)));
    EXPECT_EQ(filesIn(path), 1u);
  }
  EXPECT_EQ(filesIn(path), 0u);
}

// The format's node limits, checked before anything is created: a level over 2^32 - 1 nodes,
// or levels over 2^32 - 1 in all (node ids are 32 bits), named with the limit.
TEST(StreamWriter, RefusesCountsOverTheFormatLimits) {
  const std::string path = tempPath("huge.svo");
  StreamLayout l;
  for (std::uint32_t k = 0; k < 11; ++k) l.nodes.push_back(std::uint64_t{1} << (3 * k));  // 1 .. 2^30
  l.nodes.push_back(std::uint64_t{1} << 32);
  StreamWriter w;
  Error e = w.open(path, l);
  EXPECT_EQ(e.status, Status::InvalidArgument);
  EXPECT_EQ(e.message, path + ": level 11 has 4294967296 nodes, more than the format's 4294967295 per level");
  // 153391689 + 2^30 + this = 2^32: one id too many.
  l.nodes.back() = std::uint64_t{kMaxTotalNodes} - 153391689 - (std::uint64_t{1} << 30) + 1;
  e = w.open(path, l);
  EXPECT_EQ(e.status, Status::InvalidArgument);
  EXPECT_EQ(e.message, path + ": levels 0..11 hold 4294967296 nodes, more than the format's 4294967295 in one file "
                              "(node ids are 32 bits)");
  EXPECT_FALSE(std::filesystem::exists(path));
  EXPECT_EQ(filesIn(path), 0u);
}

}  // namespace
}  // namespace svo::format
