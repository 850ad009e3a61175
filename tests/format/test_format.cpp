#include "svo/format/format.h"
#include "svo/format/slab.h"
#include "svo/format/up_axis.h"
#include "test_trees.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <set>
#include <sys/stat.h>
#include <unistd.h>

namespace fs = std::filesystem;
using namespace svo;
using svo::format::Status;

namespace {

std::vector<std::uint8_t> bytesOf(const format::Tree& t, format::FadeLayout layout = format::FadeLayout::Auto) {
  std::vector<std::uint8_t> b;
  const format::Error e = format::serialize(t, &b, layout);
  EXPECT_FALSE(e) << e.message;
  return b;
}

// Sections of `type` in the view's table.
std::size_t sectionsOf(const format::View& v, format::SectionType type) {
  std::size_t n = 0;
  for (const format::SectionEntry& e : v.sections()) n += e.type == static_cast<std::uint32_t>(type);
  return n;
}

// Walks the tree from the root through childIndex and checks every node against the source.
void expectSameTree(const format::Tree& t, const format::View& v) {
  ASSERT_EQ(v.levelCount(), t.levels.size());
  for (std::uint32_t l = 0; l < v.levelCount(); ++l) {
    const format::LevelView& lv = v.level(l);
    const format::LevelData& d = t.levels[l];
    ASSERT_EQ(lv.node_count, d.nodeCount());
    ASSERT_EQ(0, std::memcmp(lv.colors, d.colors.data(), d.colors.size()));
    std::size_t fadeCursor = 0;
    std::uint64_t childCursor = 0;
    for (std::uint64_t i = 0; i < lv.node_count; ++i) {
      ASSERT_EQ(lv.normal(i), d.normals[i]);
      if (l + 1 == v.levelCount()) continue;
      ASSERT_EQ(lv.mask(i), d.masks[i]);
      for (unsigned s = 0; s < 8; ++s) {
        if (lv.mask(i) & (1u << s)) {
          ASSERT_EQ(lv.childIndex(i, s), childCursor++);
        } else {
          // A tree without fade values means the mask rule's.
          const unsigned expect = d.fade.empty() ? format::maskFadeIndex(d.masks[i], s) : d.fade[fadeCursor++];
          ASSERT_EQ(lv.fadeIndex(i, s), expect);
        }
      }
    }
  }
}

// Gives every node of every level a canonical slab byte drawn from raw mt19937 output.
format::Tree withSlabs(format::Tree t, std::uint32_t seed) {
  std::mt19937 rng(seed);
  for (auto& d : t.levels) {
    d.slabs.resize(d.nodeCount());
    for (auto& b : d.slabs) {
      b = static_cast<std::uint8_t>(rng() & 0xFFu);
      if ((b & 7u) == 7u) b = format::kSlabFull;
    }
  }
  return t;
}

void put64(std::vector<std::uint8_t>& b, std::size_t at, std::uint64_t v) {
  for (int i = 0; i < 8; ++i) b[at + static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(v >> (8 * i));
}
std::uint64_t get64(const std::vector<std::uint8_t>& b, std::size_t at) {
  std::uint64_t v = 0;
  for (int i = 0; i < 8; ++i) v |= static_cast<std::uint64_t>(b[at + static_cast<std::size_t>(i)]) << (8 * i);
  return v;
}
// Recomputes the header checksum after a test edited the header or section table, so that
// the check under test (not the checksum) is what fails.
void resealHeader(std::vector<std::uint8_t>& b) {
  const std::uint32_t sections = static_cast<std::uint32_t>(b[36] | (b[37] << 8) | (b[38] << 16) | (b[39] << 24));
  put64(b, 104, 0);
  put64(b, 104, format::svo64(b.data(), 128 + 32ull * sections));
}
// Byte offset in the section table of the entry of `type` for `level`.
std::size_t entryOffset(const std::vector<std::uint8_t>& b, format::SectionType type, std::uint32_t level) {
  const std::uint32_t sections = static_cast<std::uint32_t>(b[36] | (b[37] << 8) | (b[38] << 16) | (b[39] << 24));
  for (std::uint32_t s = 0; s < sections; ++s) {
    const std::size_t at = 128 + 32ull * s;
    const std::uint32_t t = static_cast<std::uint32_t>(b[at] | (b[at + 1] << 8) | (b[at + 2] << 16) | (b[at + 3] << 24));
    const std::uint32_t l = static_cast<std::uint32_t>(b[at + 4] | (b[at + 5] << 8) | (b[at + 6] << 16) | (b[at + 7] << 24));
    if (t == static_cast<std::uint32_t>(type) && l == level) return at;
  }
  ADD_FAILURE() << "no such section";
  return 0;
}

std::string tempDir() {
  const fs::path p = fs::temp_directory_path() / ("svo-format-test-" + std::to_string(getpid()));
  fs::create_directories(p);
  return p.string();
}

}  // namespace

TEST(Checksum, DetectsEverySingleByteChangeInAWord) {
  std::vector<std::uint8_t> buf(37);
  for (std::size_t i = 0; i < buf.size(); ++i) buf[i] = static_cast<std::uint8_t>(i * 7);
  const std::uint64_t h = format::svo64(buf.data(), buf.size());
  for (std::size_t i = 0; i < buf.size(); ++i) {
    for (int delta : {1, 0x80, 0xFF}) {
      auto copy = buf;
      copy[i] = static_cast<std::uint8_t>(copy[i] + delta);
      EXPECT_NE(format::svo64(copy.data(), copy.size()), h) << "byte " << i;
    }
  }
  // Length is part of the hash: a trailing zero byte changes it.
  auto longer = buf;
  longer.push_back(0);
  EXPECT_NE(format::svo64(longer.data(), longer.size()), h);
}

TEST(Normals, OctahedralRoundTripWithinTwoDegrees) {
  std::mt19937 rng(3);
  std::normal_distribution<float> n;
  float worst = 0;
  for (int i = 0; i < 20000; ++i) {
    float v[3] = {n(rng), n(rng), n(rng)};
    const float len = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    for (float& c : v) c /= len;
    const auto d = format::decodeNormalOct16(format::encodeNormalOct16(v[0], v[1], v[2]));
    const float dot = std::min(1.0f, v[0] * d[0] + v[1] * d[1] + v[2] * d[2]);
    worst = std::max(worst, std::acos(dot) * 57.2957795f);
    EXPECT_NEAR(d[0] * d[0] + d[1] * d[1] + d[2] * d[2], 1.0f, 1e-5f);
  }
  // 8+8-bit octahedral: the worst-case error measured here is about 1 degree.
  EXPECT_LT(worst, 2.0f);
  const auto up = format::decodeNormalOct16(format::encodeNormalOct16(0, 0, 0));
  EXPECT_FLOAT_EQ(up[2], 1.0f);  // degenerate input encodes +z
}

TEST(Directions, CanonicalTablePointsAtTheSiblingItNames) {
  const auto& t = format::canonicalDirections();
  static const unsigned subsets[7] = {1, 2, 4, 3, 5, 6, 7};
  for (unsigned slot = 0; slot < 8; ++slot) {
    for (unsigned k = 0; k < 7; ++k) {
      const auto& e = t[slot * format::kDirectionsPerSlot + k];
      const unsigned sib = slot ^ subsets[k];
      for (unsigned a = 0; a < 3; ++a) {
        const float expect = static_cast<float>(static_cast<int>((sib >> a) & 1u) - static_cast<int>((slot >> a) & 1u));
        EXPECT_EQ(e[a], expect) << "slot " << slot << " index " << k;
        // Outward entry is the opposite offset.
        EXPECT_EQ(t[slot * format::kDirectionsPerSlot + 7 + k][a], -expect);
      }
    }
    const auto& inPlace = t[slot * format::kDirectionsPerSlot + format::kFadeInPlace];
    EXPECT_EQ(inPlace[0] * inPlace[0] + inPlace[1] * inPlace[1] + inPlace[2] * inPlace[2], 0.0f);
  }
}

TEST(RoundTrip, SingleVoxel) {
  const format::Tree t = test::buildTree(1, {{0, 0, 0, {10, 20, 30}, 0x1234}});
  const auto b = bytesOf(t);
  format::View v;
  ASSERT_FALSE(format::View::parse(b.data(), b.size(), &v));
  ASSERT_FALSE(v.validateFull());
  EXPECT_EQ(v.levelCount(), 1u);
  EXPECT_EQ(v.header().leaf_count, 1u);
  expectSameTree(t, v);
  EXPECT_EQ(v.metadata(), "{\"test\":true}");
}

TEST(RoundTrip, FullTwoByTwoByTwo) {
  std::vector<test::Leaf> leaves;
  for (std::uint32_t s = 0; s < 8; ++s)
    leaves.push_back({s & 1u, (s >> 1) & 1u, (s >> 2) & 1u, {static_cast<std::uint8_t>(s * 30), 0, 0}, 7});
  const format::Tree t = test::buildTree(2, leaves);
  const auto b = bytesOf(t);
  format::View v;
  ASSERT_FALSE(format::View::parse(b.data(), b.size(), &v));
  ASSERT_FALSE(v.validateFull());
  EXPECT_EQ(v.level(0).mask(0), 0xFF);
  EXPECT_EQ(v.level(0).redundant_count, 0u);
  expectSameTree(t, v);
}

TEST(RoundTrip, RandomSparseTrees) {
  for (std::uint32_t seed = 1; seed <= 20; ++seed) {
    const std::uint32_t res = 1u << (seed % 6 + 1);
    const format::Tree t = test::buildTree(res, test::randomLeaves(res, 1 + seed * 13, seed));
    const auto b = bytesOf(t);
    format::View v;
    const format::Error e = format::View::parse(b.data(), b.size(), &v);
    ASSERT_FALSE(e) << e.message;
    const format::Error f = v.validateFull();
    ASSERT_FALSE(f) << f.message;
    expectSameTree(t, v);
    // Deterministic: serializing twice gives the same bytes.
    EXPECT_EQ(b, bytesOf(t));
    EXPECT_EQ(b.size() % 32, 0u);
  }
}

namespace {
// Level counts of a surface-like tree far past 2^27 nodes on a level (none allocated): levels
// 0..9 full (8^l), then `last10` and `last11`.
std::vector<std::uint64_t> bigCounts(std::uint64_t last10, std::uint64_t last11) {
  std::vector<std::uint64_t> c;
  for (std::uint32_t l = 0; l < 10; ++l) c.push_back(std::uint64_t{1} << (3 * l));
  c.push_back(last10);
  c.push_back(last11);
  return c;
}
std::uint64_t sum(const std::vector<std::uint64_t>& c) {
  std::uint64_t s = 0;
  for (std::uint64_t n : c) s += n;
  return s;
}
// Levels 0..9 hold 153391689 nodes; with 2^30 on level 10 the file's last id 2^32 - 1 is
// reached by a leaf level of 3067833782 (> 2^31).
constexpr std::uint64_t kAbove10 = 153391689;
constexpr std::uint64_t kLevel10 = std::uint64_t{1} << 30;
constexpr std::uint64_t kFullLeaves = std::uint64_t{format::kMaxTotalNodes} - kAbove10 - kLevel10;
}  // namespace

// Ids are 1 + the nodes above + index: every level's ids contiguous, the first after the last
// of the level above, mapped back by level() and index(); levels over 2^27 and a file total at
// the 2^32 - 1 limit included (the last node's id is 0xFFFFFFFF).
TEST(NodeIds, CumulativeIdsRoundTrip) {
  const std::vector<std::vector<std::uint64_t>> cases = {
      {1},
      {1, 8, 37, 150},
      bigCounts(1000000000, 3000000000),  // levels of 10^9 and 3 x 10^9 nodes
      bigCounts(kLevel10, kFullLeaves),   // 2^32 - 1 nodes in all
  };
  ASSERT_EQ(sum(cases.back()), format::kMaxTotalNodes);
  for (const auto& counts : cases) {
    const std::string what = std::to_string(counts.size()) + " levels, " + std::to_string(sum(counts)) + " nodes";
    EXPECT_EQ(format::nodeLimitError(counts), "") << what;
    const format::NodeIds ids(counts.data(), static_cast<std::uint32_t>(counts.size()));
    ASSERT_EQ(ids.levelCount(), counts.size()) << what;
    EXPECT_EQ(ids.total(), sum(counts)) << what;
    std::uint64_t next = 1;  // the id the next level's node 0 must have
    for (std::uint32_t l = 0; l < counts.size(); ++l) {
      const std::uint64_t n = counts[l];
      EXPECT_EQ(ids.base(l), next) << what << " level " << l;
      for (std::uint64_t i : {std::uint64_t{0}, std::uint64_t{1}, n / 2, n - 2, n - 1}) {
        if (i >= n) continue;
        const std::uint32_t id = ids.id(l, i);
        EXPECT_EQ(id, next + i) << what << " level " << l << " node " << i;
        EXPECT_NE(id, 0u);
        EXPECT_EQ(ids.level(id), l) << what << " id " << id;
        EXPECT_EQ(ids.index(id), i) << what << " id " << id;
      }
      next += n;
    }
    // 0 and the ids past the last node name no node.
    EXPECT_EQ(ids.level(0), format::kNoLevel);
    EXPECT_EQ(ids.index(0), format::kNoIndex);
    if (ids.total() < format::kMaxTotalNodes) {
      EXPECT_EQ(ids.level(static_cast<std::uint32_t>(ids.total() + 1)), format::kNoLevel) << what;
      EXPECT_EQ(ids.level(0xFFFFFFFFu), format::kNoLevel) << what;
    }
  }
  EXPECT_EQ(format::NodeIds(cases.back().data(), 12).level(0xFFFFFFFFu), 11u);
  EXPECT_EQ(format::NodeIds(cases.back().data(), 12).index(0xFFFFFFFFu), kFullLeaves - 1);
  // An empty map (an empty object's) names nothing.
  EXPECT_EQ(format::NodeIds().level(1), format::kNoLevel);
  EXPECT_EQ(format::NodeIds().total(), 0u);
}

// The limits: a level over 2^32 - 1 nodes, or a file over 2^32 - 1 in all, is named with the
// limit; exactly at the limits passes.
TEST(NodeIds, LimitsAreNamed) {
  EXPECT_EQ(format::nodeLimitError(11, format::kMaxNodesPerLevel, 0), "");
  EXPECT_EQ(format::nodeLimitError(11, std::uint64_t{1} << 32, 0),
            "level 11 has 4294967296 nodes, more than the format's 4294967295 per level");
  EXPECT_EQ(format::nodeLimitError(11, kFullLeaves, kAbove10 + kLevel10), "");
  EXPECT_EQ(format::nodeLimitError(11, kFullLeaves + 1, kAbove10 + kLevel10),
            "levels 0..11 hold 4294967296 nodes, more than the format's 4294967295 in one file (node ids are 32 bits)");
  EXPECT_EQ(format::nodeLimitError(bigCounts(kLevel10, kFullLeaves + 1)),
            "levels 0..11 hold 4294967296 nodes, more than the format's 4294967295 in one file (node ids are 32 bits)");
  EXPECT_EQ(format::nodeLimitError(bigCounts(kLevel10, std::uint64_t{1} << 32)),
            "level 11 has 4294967296 nodes, more than the format's 4294967295 per level");
  // The old 2^27 limit is gone.
  EXPECT_EQ(format::nodeLimitError(bigCounts(std::uint64_t{1} << 27, (std::uint64_t{1} << 27) + 1)), "");
  // Counts past the limit map to no ids from the first level that passes it.
  const auto over = bigCounts(kLevel10, kFullLeaves + 1);
  EXPECT_EQ(format::NodeIds(over.data(), 12).levelCount(), 11u);
}

TEST(Writer, RejectsInconsistentTrees) {
  format::Tree t = test::buildTree(4, test::randomLeaves(4, 10, 5));
  std::vector<std::uint8_t> out;
  {
    auto bad = t;
    bad.resolution = 3;
    EXPECT_EQ(format::serialize(bad, &out).status, Status::InvalidArgument);
  }
  {
    auto bad = t;
    bad.levels[1].masks[0] = 0;
    EXPECT_EQ(format::serialize(bad, &out).status, Status::InvalidArgument);
  }
  {
    auto bad = t;
    bad.levels[0].fade.push_back(0);
    EXPECT_EQ(format::serialize(bad, &out).status, Status::InvalidArgument);
  }
  {
    auto bad = t;
    bad.levels[0].fade[0] = 15;
    EXPECT_EQ(format::serialize(bad, &out).status, Status::InvalidArgument);
  }
  {
    auto bad = t;
    bad.voxel_size = std::nanf("");
    EXPECT_EQ(format::serialize(bad, &out).status, Status::InvalidArgument);
  }
}

TEST(Validation, EveryTruncationIsRejected) {
  for (const auto layout : {format::FadeLayout::Auto, format::FadeLayout::Stored}) {
  const auto b = bytesOf(test::buildTree(8, test::randomLeaves(8, 40, 11)), layout);
  for (std::size_t len = 0; len < b.size(); ++len) {
    std::vector<std::uint8_t> cut(b.begin(), b.begin() + static_cast<std::ptrdiff_t>(len));
    format::View v;
    const format::Error e = format::View::parse(cut.data(), cut.size(), &v);
    ASSERT_TRUE(e) << "length " << len;
    EXPECT_FALSE(e.message.empty());
  }
  auto longer = b;
  longer.push_back(0);
  format::View v;
  EXPECT_EQ(format::View::parse(longer.data(), longer.size(), &v).status, Status::SizeMismatch);
  }
}

TEST(Validation, EverySingleByteChangeIsDetected) {
  for (const auto layout : {format::FadeLayout::Auto, format::FadeLayout::Stored}) {
    const auto b = bytesOf(test::buildTree(8, test::randomLeaves(8, 30, 12)), layout);
    for (std::size_t i = 0; i < b.size(); ++i) {
      auto copy = b;
      copy[i] ^= 0x5A;
      format::View v;
      format::Error e = format::View::parse(copy.data(), copy.size(), &v);
      if (!e) e = v.validateFull();
      ASSERT_TRUE(e) << "byte " << i << " changed undetected (layout " << static_cast<int>(layout) << ")";
    }
  }
}

TEST(Validation, NamesTheFailedCheck) {
  auto b = bytesOf(test::buildTree(4, test::randomLeaves(4, 9, 2)));
  format::View v;
  {
    auto c = b;
    c[1] = 'X';
    const auto e = format::View::parse(c.data(), c.size(), &v);
    EXPECT_EQ(e.status, Status::BadMagic);
    EXPECT_NE(e.message.find("magic"), std::string::npos);
  }
  {
    auto c = b;
    c[8] = 2;  // major version 2
    const auto e = format::View::parse(c.data(), c.size(), &v);
    EXPECT_EQ(e.status, Status::UnsupportedVersion);
    EXPECT_NE(e.message.find("re-bake"), std::string::npos) << e.message;
  }
  {
    auto c = b;
    c[c.size() - 40] ^= 1;  // inside the last section or its padding
    ASSERT_FALSE(format::View::parse(c.data(), c.size(), &v));
    const auto e = v.validateFull();
    EXPECT_TRUE(e.status == Status::ChecksumMismatch || e.status == Status::NonZeroPadding) << e.message;
  }
  {
    auto c = b;
    c[16] ^= 0x20;  // file size field: checked before the checksum
    EXPECT_TRUE(format::View::parse(c.data(), c.size(), &v));
  }
}

TEST(Files, MappedOpenAndAtomicWrite) {
  const std::string dir = tempDir();
  const std::string path = dir + "/a.svo";
  const format::Tree t = test::buildTree(16, test::randomLeaves(16, 100, 9));
  ASSERT_FALSE(format::writeFile(t, path));
  format::MappedFile f;
  const format::Error e = format::MappedFile::open(path, &f);
  ASSERT_FALSE(e) << e.message;
  ASSERT_FALSE(f.view().validateFull());
  expectSameTree(t, f.view());
  // Nothing but the output file is left in the directory.
  std::size_t entries = static_cast<std::size_t>(std::distance(fs::directory_iterator(dir), fs::directory_iterator()));
  EXPECT_EQ(entries, 1u);

  // An inconsistent tree leaves the previous file intact and no temporary behind.
  const auto before = fs::file_size(path);
  format::Tree bad = t;
  bad.levels.pop_back();
  EXPECT_TRUE(format::writeFile(bad, path));
  EXPECT_EQ(fs::file_size(path), before);
  entries = static_cast<std::size_t>(std::distance(fs::directory_iterator(dir), fs::directory_iterator()));
  EXPECT_EQ(entries, 1u);

  // Missing directory: IoError naming the path, nothing created.
  const auto missing = format::writeFile(t, dir + "/no/such/dir/b.svo");
  EXPECT_EQ(missing.status, Status::IoError);
  EXPECT_NE(missing.message.find("no/such/dir"), std::string::npos);

  // Open errors name the file.
  format::MappedFile g;
  const auto nf = format::MappedFile::open(dir + "/absent.svo", &g);
  EXPECT_EQ(nf.status, Status::IoError);
  EXPECT_NE(nf.message.find("absent.svo"), std::string::npos);
  { std::ofstream(dir + "/empty.svo"); }
  EXPECT_EQ(format::MappedFile::open(dir + "/empty.svo", &g).status, Status::Truncated);
  fs::remove_all(dir);
}

TEST(Files, ReadOnlyDirectoryFailsCleanly) {
  if (geteuid() == 0) {
    // root ignores directory permissions; use a path under a regular file instead.
    const std::string dir = tempDir();
    { std::ofstream(dir + "/file"); }
    const format::Tree t = test::buildTree(2, test::randomLeaves(2, 3, 1));
    EXPECT_EQ(format::writeFile(t, dir + "/file/out.svo").status, Status::IoError);
    fs::remove_all(dir);
    return;
  }
  const std::string dir = tempDir();
  chmod(dir.c_str(), 0500);
  const format::Tree t = test::buildTree(2, test::randomLeaves(2, 3, 1));
  EXPECT_EQ(format::writeFile(t, dir + "/out.svo").status, Status::IoError);
  chmod(dir.c_str(), 0700);
  fs::remove_all(dir);
}

namespace {
std::string readText(const std::string& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
}
std::vector<std::string> entriesOf(const std::string& dir) {
  std::vector<std::string> out;
  for (const auto& e : fs::directory_iterator(dir)) out.push_back(e.path().filename().string());
  std::sort(out.begin(), out.end());
  return out;
}
}  // namespace

// StagedFiles: several files all or nothing (svo-bake's output and report).
TEST(Files, StagedFilesAllOrNothing) {
  const std::string dir = tempDir();
  const std::string a = dir + "/a.svo", b = dir + "/b.json";
  { std::ofstream(a) << "old a"; }
  { std::ofstream(b) << "old b"; }
  const std::string x = "new a", y = "new b";
  {
    // The second file cannot be written: the first one's temporary is removed, nothing renamed.
    format::StagedFiles s;
    ASSERT_FALSE(s.add(a, x.data(), x.size()));
    EXPECT_EQ(entriesOf(dir).size(), 3u);  // a, b and a's temporary
    const format::Error e = s.add(dir + "/missing/b.json", y.data(), y.size());
    EXPECT_EQ(e.status, Status::IoError);
    EXPECT_NE(e.message.find(dir + "/missing/b.json: cannot create a file in"), std::string::npos) << e.message;
    EXPECT_EQ(entriesOf(dir), (std::vector<std::string>{"a.svo", "b.json"}));
  }
  {
    // Never committed: the destructor removes the temporaries.
    format::StagedFiles s;
    ASSERT_FALSE(s.add(a, x.data(), x.size()));
    ASSERT_FALSE(s.add(b, y.data(), y.size()));
  }
  EXPECT_EQ(entriesOf(dir), (std::vector<std::string>{"a.svo", "b.json"}));
  EXPECT_EQ(readText(a), "old a");
  {
    // A destination that became a directory after staging: commit fails before any rename.
    format::StagedFiles s;
    ASSERT_FALSE(s.add(a, x.data(), x.size()));
    const std::string c = dir + "/c";
    ASSERT_FALSE(s.add(c, y.data(), y.size()));
    fs::create_directory(c);
    const format::Error e = s.commit();
    EXPECT_NE(e.message.find(c + ": output path is a directory"), std::string::npos) << e.message;
    EXPECT_EQ(readText(a), "old a");
    fs::remove(c);
  }
  EXPECT_EQ(entriesOf(dir), (std::vector<std::string>{"a.svo", "b.json"}));
  {
    // Success: both land; rename_first puts a later file's rename first.
    format::StagedFiles s;
    ASSERT_FALSE(s.add(a, x.data(), x.size()));
    ASSERT_FALSE(s.add(b, y.data(), y.size(), /*rename_first=*/true));
    ASSERT_FALSE(s.commit());
  }
  EXPECT_EQ(readText(a), "new a");
  EXPECT_EQ(readText(b), "new b");
  EXPECT_EQ(entriesOf(dir), (std::vector<std::string>{"a.svo", "b.json"}));
  fs::remove_all(dir);
}

// checkCanCreate: the errors writeFileAtomic would give, and nothing left behind.
TEST(Files, CheckCanCreate) {
  const std::string dir = tempDir();
  EXPECT_FALSE(format::checkCanCreate(dir + "/out.svo"));
  EXPECT_TRUE(entriesOf(dir).empty());
  const format::Error missing = format::checkCanCreate(dir + "/no/out.svo");
  EXPECT_EQ(missing.status, Status::IoError);
  EXPECT_NE(missing.message.find(dir + "/no/out.svo: cannot create a file in '" + dir + "/no': No such file"),
            std::string::npos)
      << missing.message;
  const format::Error isDir = format::checkCanCreate(dir);
  EXPECT_NE(isDir.message.find(dir + ": output path is a directory"), std::string::npos) << isDir.message;
  EXPECT_EQ(format::checkCanCreate(dir + "/").status, Status::IoError);
  EXPECT_TRUE(entriesOf(dir).empty());
  fs::remove_all(dir);
}

// The committed golden file was produced by this project's writer (tests/data/golden_v1_0.svo,
// regenerated by `svo_tests_format --gtest_also_run_disabled_tests
// --gtest_filter=*WriteGolden*`). Every 1.x reader must read it.
TEST(Golden, Version1_0FileStillReads) {
  const std::string path = std::string(SVO_TEST_DATA_DIR) + "/golden_v1_0.svo";
  format::MappedFile f;
  const format::Error e = format::MappedFile::open(path, &f);
  ASSERT_FALSE(e) << e.message;
  ASSERT_FALSE(f.view().validateFull());
  EXPECT_EQ(f.view().header().version_major, 1);
  EXPECT_EQ(f.view().header().resolution, 8u);
  expectSameTree(test::buildTree(8, test::randomLeaves(8, 25, 2026)), f.view());
}

TEST(Golden, DISABLED_WriteGolden) {
  const std::string path = std::string(SVO_TEST_DATA_DIR) + "/golden_v1_0.svo";
  ASSERT_FALSE(format::writeFile(test::buildTree(8, test::randomLeaves(8, 25, 2026)), path, format::FadeLayout::Stored));
}

// ---- Format 1.1: the Shape section (slab.h) ------------------------------------------------------

TEST(Shape, RoundTripWritesVersion1_2WithShapes) {
  for (std::uint32_t seed = 1; seed <= 12; ++seed) {
    const std::uint32_t res = 1u << (seed % 6);
    const format::Tree t = withSlabs(test::buildTree(res, test::randomLeaves(res, 1 + seed * 11, seed)), seed);
    const auto b = bytesOf(t);
    format::View v;
    const format::Error e = format::View::parse(b.data(), b.size(), &v);
    ASSERT_FALSE(e) << e.message;
    const format::Error f = v.validateFull();
    ASSERT_FALSE(f) << f.message;
    EXPECT_EQ(v.header().version_minor, 2);
    expectSameTree(t, v);
    std::uint64_t nodes = 0;
    for (std::uint32_t l = 0; l < v.levelCount(); ++l) {
      ASSERT_NE(v.level(l).slabs, nullptr);
      ASSERT_EQ(0, std::memcmp(v.level(l).slabs, t.levels[l].slabs.data(), t.levels[l].slabs.size())) << "level " << l;
      nodes += v.level(l).node_count;
    }
    EXPECT_EQ(format::byteBreakdown(v).shape, nodes);
    EXPECT_EQ(b, bytesOf(t));
  }
}

// The stored-fade layout is what the writer wrote before 1.2, byte for byte: without slabs the
// 1.0 golden file (with slabs, the 1.1 one: Golden.Version1_1FileStillReads).
TEST(Shape, StoredFadeWithoutSlabsIsTheVersion1_0File) {
  const format::Tree t = test::buildTree(8, test::randomLeaves(8, 25, 2026));
  const auto b = bytesOf(t, format::FadeLayout::Stored);
  format::View v;
  ASSERT_FALSE(format::View::parse(b.data(), b.size(), &v));
  EXPECT_EQ(v.header().version_minor, 0);
  for (std::uint32_t l = 0; l < v.levelCount(); ++l) EXPECT_EQ(v.level(l).slabs, nullptr);
  EXPECT_EQ(format::byteBreakdown(v).shape, 0u);
  // The same bytes as the committed 1.0 golden file.
  std::ifstream in(std::string(SVO_TEST_DATA_DIR) + "/golden_v1_0.svo", std::ios::binary);
  const std::vector<std::uint8_t> golden((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_EQ(b, golden);
}

TEST(Shape, WriterRejectsMixedWrongSizedOrNonCanonicalSlabs) {
  const format::Tree t = withSlabs(test::buildTree(8, test::randomLeaves(8, 30, 4)), 4);
  std::vector<std::uint8_t> out;
  {
    auto bad = t;
    bad.levels[2].slabs.clear();
    const auto e = format::serialize(bad, &out);
    EXPECT_EQ(e.status, Status::InvalidArgument);
    EXPECT_NE(e.message.find("every level or none"), std::string::npos) << e.message;
  }
  {
    auto bad = t;
    bad.levels[0].slabs.clear();
    EXPECT_EQ(format::serialize(bad, &out).status, Status::InvalidArgument);
  }
  {
    auto bad = t;
    bad.levels[3].slabs.push_back(0);
    EXPECT_EQ(format::serialize(bad, &out).status, Status::InvalidArgument);
  }
  {
    auto bad = t;
    bad.levels[3].slabs[0] = 0x0F;  // hq 7 with oq 1
    const auto e = format::serialize(bad, &out);
    EXPECT_EQ(e.status, Status::InvalidArgument);
    EXPECT_NE(e.message.find("canonical"), std::string::npos) << e.message;
  }
}

TEST(Shape, EveryTruncationAndSingleByteChangeIsRejected) {
  const auto b = bytesOf(withSlabs(test::buildTree(8, test::randomLeaves(8, 30, 13)), 13));
  for (std::size_t len = 0; len < b.size(); ++len) {
    std::vector<std::uint8_t> cut(b.begin(), b.begin() + static_cast<std::ptrdiff_t>(len));
    format::View v;
    ASSERT_TRUE(format::View::parse(cut.data(), cut.size(), &v)) << "length " << len;
  }
  for (std::size_t i = 0; i < b.size(); ++i) {
    auto copy = b;
    copy[i] ^= 0x5A;
    format::View v;
    format::Error e = format::View::parse(copy.data(), copy.size(), &v);
    if (!e) e = v.validateFull();
    ASSERT_TRUE(e) << "byte " << i << " changed undetected";
  }
}

TEST(Shape, BadShapeSectionsNameTheFailedCheck) {
  const format::Tree t = withSlabs(test::buildTree(8, test::randomLeaves(8, 30, 21)), 21);
  const auto b = bytesOf(t);
  format::View v;
  {  // A shape byte changed: the section checksum.
    auto c = b;
    const std::size_t at = entryOffset(c, format::SectionType::Shape, 3);
    c[get64(c, at + 8)] ^= 0x01;
    ASSERT_FALSE(format::View::parse(c.data(), c.size(), &v));
    const auto e = v.validateFull();
    EXPECT_EQ(e.status, Status::ChecksumMismatch);
    EXPECT_NE(e.message.find("shape section of level 3"), std::string::npos) << e.message;
  }
  {  // A non-canonical byte with a correct checksum.
    auto c = b;
    const std::size_t at = entryOffset(c, format::SectionType::Shape, 3);
    const std::uint64_t off = get64(c, at + 8), size = get64(c, at + 16);
    c[off] = 0x17;  // hq 7, oq 2
    put64(c, at + 24, format::svo64(c.data() + off, size));
    resealHeader(c);
    ASSERT_FALSE(format::View::parse(c.data(), c.size(), &v));
    const auto e = v.validateFull();
    EXPECT_EQ(e.status, Status::BadLevelData);
    EXPECT_NE(e.message.find("level 3: slab byte 23 of node 0 is not canonical"), std::string::npos) << e.message;
  }
  {  // A shape section one byte short.
    auto c = b;
    const std::size_t at = entryOffset(c, format::SectionType::Shape, 2);
    put64(c, at + 16, get64(c, at + 16) - 1);
    resealHeader(c);
    const auto e = format::View::parse(c.data(), c.size(), &v);
    EXPECT_EQ(e.status, Status::BadSectionTable);
    EXPECT_NE(e.message.find("level 2: shape section holds"), std::string::npos) << e.message;
  }
  {  // Shape sections in a file that says 1.0 (the 1.1 layout: stored fade indices).
    auto c = bytesOf(t, format::FadeLayout::Stored);
    c[10] = 0;
    resealHeader(c);
    const auto e = format::View::parse(c.data(), c.size(), &v);
    EXPECT_EQ(e.status, Status::BadSectionTable);
    EXPECT_NE(e.message.find("version 1.0 file has no shape sections"), std::string::npos) << e.message;
  }
  {  // One level's shape section relabelled as another kind: levels without a shape section.
    auto c = b;
    const std::size_t at = entryOffset(c, format::SectionType::Shape, 0);
    c[at + 4] = 1;  // now a second shape section of level 1
    resealHeader(c);
    const auto e = format::View::parse(c.data(), c.size(), &v);
    EXPECT_EQ(e.status, Status::BadSectionTable);
    EXPECT_NE(e.message.find("appears twice"), std::string::npos) << e.message;
  }
}

// Decoded [o - h, o + h] contains [dmin, dmax] for every interval encodeSlab does not send to
// the whole cube; an interval wider than the widest slab (1) is the whole cube; and the encoder
// picks the thinnest code that fits.
TEST(Shape, EncodeSlabIsConservativeAndTight) {
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> pos(-format::kSlabSqrt3Half, format::kSlabSqrt3Half);
  std::uniform_real_distribution<double> width(0.0, 1.2);
  std::size_t cut = 0;
  for (int k = 0; k < 200000; ++k) {
    const double w = k % 4 == 0 ? 0.0 : width(rng) * (k % 3 == 0 ? 0.1 : 1.0);
    const double lo = std::max(-format::kSlabSqrt3Half, pos(rng) - 0.5 * w);
    const double hi = std::min(format::kSlabSqrt3Half, lo + w);
    const std::uint8_t b = format::encodeSlab(lo, hi);
    ASSERT_TRUE(format::isCanonicalSlab(b));
    const format::Slab s = format::decodeSlab(b);
    if (b == format::kSlabFull) {
      EXPECT_TRUE(s.full);
      // Full only when no slab of the largest cut half thickness (1/2) fits.
      EXPECT_GT(hi - lo, 2.0 * 0.5 - 2.0 * format::kSlabOffsetStep) << lo << " " << hi;
      continue;
    }
    ++cut;
    ASSERT_FALSE(s.full);
    EXPECT_LE(s.offset - s.half, lo + 1e-6) << lo << " " << hi << " byte " << int(b);
    EXPECT_GE(s.offset + s.half, hi - 1e-6) << lo << " " << hi << " byte " << int(b);
    // Tight: no thinner code fits (the offsets are 0.0559 apart, so h >= the distance from the
    // interval's ends to the nearest offset).
    if ((b & 7u) > 0) {
      const double thinner = format::kSlabHalf[(b & 7u) - 1];
      for (int oq = 0; oq < 32; ++oq) {
        const double o = (oq - 15.5) * format::kSlabOffsetStep;
        EXPECT_FALSE(o - thinner <= lo && o + thinner >= hi) << lo << " " << hi << " fits thinner at oq " << oq;
      }
    }
  }
  EXPECT_GT(cut, 150000u);
  EXPECT_EQ(format::encodeSlab(-0.8, 0.8), format::kSlabFull);
  EXPECT_EQ(format::encodeSlab(0.2, 0.1), format::kSlabFull);
  EXPECT_EQ(format::encodeSlab(std::nan(""), 0.1), format::kSlabFull);
  EXPECT_TRUE(format::decodeSlab(format::kSlabFull).full);
  // A plane through the cell (zero width) always gets h <= 1/32: the offsets are 0.056 apart.
  for (int k = 0; k <= 1000; ++k) {
    const double d = -0.8 + 1.6 * k / 1000.0;
    EXPECT_LE(format::kSlabHalf[format::encodeSlab(d, d) & 7u], 1.0 / 32) << d;
  }
}

// encodeSlab skips the offsets that cannot beat the best code so far (a speed-up of the bake's
// shape stage); it must pick the byte the plain search over every offset picks, for any input.
namespace {
std::uint8_t encodeSlabPlainSearch(double dmin, double dmax) {
  if (!(dmin <= dmax) || !(dmax - dmin < 2.0 * format::kSlabSqrt3Half + 1.0)) return format::kSlabFull;
  const double mid = 0.5 * (dmin + dmax);
  int bestH = 7, bestO = 0;
  double bestDist = 0.0;
  for (int oq = 0; oq < 32; ++oq) {
    const double o = (oq - 15.5) * format::kSlabOffsetStep;
    const double need = (o - dmin > dmax - o) ? o - dmin : dmax - o;
    int hq = 0;
    while (hq < 7 && format::kSlabHalf[hq] < need) ++hq;
    if (hq == 7) continue;
    const double dist = o > mid ? o - mid : mid - o;
    if (hq < bestH || (hq == bestH && dist < bestDist)) {
      bestH = hq;
      bestO = oq;
      bestDist = dist;
    }
  }
  if (bestH == 7) return format::kSlabFull;
  return static_cast<std::uint8_t>((bestO << 3) | bestH);
}
}  // namespace

TEST(Shape, EncodeSlabEqualsThePlainSearch) {
  std::mt19937 rng(23);
  std::uniform_real_distribution<double> pos(-1.0, 1.0);
  std::uniform_real_distribution<double> width(0.0, 1.2);
  for (int k = 0; k < 400000; ++k) {
    const double w = k % 5 == 0 ? 0.0 : width(rng) * (k % 3 == 0 ? 0.05 : 1.0);
    double lo = pos(rng) - 0.5 * w, hi = lo + w;
    if (k % 2) {  // the bake passes floats rounded outward
      lo = static_cast<float>(lo);
      hi = static_cast<float>(hi);
    }
    ASSERT_EQ(format::encodeSlab(lo, hi), encodeSlabPlainSearch(lo, hi)) << lo << " " << hi;
  }
  // Intervals whose ends lie on the offsets and on the offsets plus or minus each half thickness
  // (the ties and boundaries of the search).
  for (int oq = 0; oq < 32; ++oq) {
    for (int hq = 0; hq < 7; ++hq) {
      const double o = (oq - 15.5) * format::kSlabOffsetStep, h = format::kSlabHalf[hq];
      for (const double a : {o - h, o, o + h, std::nextafter(o - h, -1.0), std::nextafter(o + h, 1.0)}) {
        for (const double b : {o - h, o, o + h, a, a + format::kSlabOffsetStep / 2}) {
          const double lo = std::min(a, b), hi = std::max(a, b);
          ASSERT_EQ(format::encodeSlab(lo, hi), encodeSlabPlainSearch(lo, hi)) << lo << " " << hi;
        }
      }
    }
  }
}

// tests/data/golden_v1_1.svo: the 1.0 golden tree with withSlabs(seed 2026), written by this
// writer (regenerated like the 1.0 file, --gtest_filter=*WriteGolden1_1*). Every later 1.x
// reader must read it with its slabs.
TEST(Golden, Version1_1FileStillReads) {
  const std::string path = std::string(SVO_TEST_DATA_DIR) + "/golden_v1_1.svo";
  format::MappedFile f;
  const format::Error e = format::MappedFile::open(path, &f);
  ASSERT_FALSE(e) << e.message;
  ASSERT_FALSE(f.view().validateFull());
  EXPECT_EQ(f.view().header().version_minor, 1);
  const format::Tree t = withSlabs(test::buildTree(8, test::randomLeaves(8, 25, 2026)), 2026);
  expectSameTree(t, f.view());
  for (std::uint32_t l = 0; l < f.view().levelCount(); ++l)
    ASSERT_EQ(0, std::memcmp(f.view().level(l).slabs, t.levels[l].slabs.data(), t.levels[l].slabs.size()));
}

TEST(Golden, DISABLED_WriteGolden1_1) {
  const std::string path = std::string(SVO_TEST_DATA_DIR) + "/golden_v1_1.svo";
  ASSERT_FALSE(format::writeFile(withSlabs(test::buildTree(8, test::randomLeaves(8, 25, 2026)), 2026), path,
                                 format::FadeLayout::Stored));
}

// The same tree as the 1.1 golden file with the fade values dropped, written as 1.2.
TEST(Golden, Version1_1StoredFadeEqualsTheRuleAndItsBytesAre1_1) {
  const format::Tree t = withSlabs(test::buildTree(8, test::randomLeaves(8, 25, 2026)), 2026);
  std::ifstream in(std::string(SVO_TEST_DATA_DIR) + "/golden_v1_1.svo", std::ios::binary);
  const std::vector<std::uint8_t> golden((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_EQ(bytesOf(t, format::FadeLayout::Stored), golden);
  format::View v;
  ASSERT_FALSE(format::View::parse(golden.data(), golden.size(), &v));
  for (std::uint32_t l = 0; l + 1 < v.levelCount(); ++l) {
    const format::LevelView& lv = v.level(l);
    ASSERT_NE(lv.fade, nullptr);
    for (std::uint64_t i = 0; i < lv.node_count; ++i)
      for (unsigned s = 0; s < 8; ++s)
        if (!(lv.mask(i) & (1u << s))) {
          EXPECT_EQ(lv.fadeIndex(i, s), format::maskFadeIndex(lv.mask(i), s));
        }
  }
}

// tests/data/golden_v1_2.svo: the 1.1 golden tree (slabs, fade values equal to the mask rule)
// written as 1.2, no Fade section (regenerated with --gtest_filter=*WriteGolden1_2*). Every
// later 1.x reader must read it.
TEST(Golden, Version1_2FileStillReads) {
  const std::string path = std::string(SVO_TEST_DATA_DIR) + "/golden_v1_2.svo";
  format::MappedFile f;
  const format::Error e = format::MappedFile::open(path, &f);
  ASSERT_FALSE(e) << e.message;
  ASSERT_FALSE(f.view().validateFull());
  EXPECT_EQ(f.view().header().version_minor, 2);
  EXPECT_EQ(sectionsOf(f.view(), format::SectionType::Fade), 0u);
  format::Tree t = withSlabs(test::buildTree(8, test::randomLeaves(8, 25, 2026)), 2026);
  for (auto& d : t.levels) d.fade.clear();
  expectSameTree(t, f.view());
  EXPECT_EQ(bytesOf(t), std::vector<std::uint8_t>(f.view().data(), f.view().data() + f.view().size()));
}

TEST(Golden, DISABLED_WriteGolden1_2) {
  const std::string path = std::string(SVO_TEST_DATA_DIR) + "/golden_v1_2.svo";
  format::Tree t = withSlabs(test::buildTree(8, test::randomLeaves(8, 25, 2026)), 2026);
  for (auto& d : t.levels) d.fade.clear();
  ASSERT_FALSE(format::writeFile(t, path));
}

// The up-axis names and the top-level "up_axis" lookup of the metadata (svo/format/up_axis.h).
TEST(UpAxis, NamesRoundTrip) {
  using format::UpAxis;
  for (UpAxis a : {UpAxis::PosX, UpAxis::NegX, UpAxis::PosY, UpAxis::NegY, UpAxis::PosZ, UpAxis::NegZ}) {
    UpAxis b = UpAxis::PosY;
    ASSERT_TRUE(format::parseUpAxis(format::upAxisName(a), &b)) << format::upAxisName(a);
    EXPECT_EQ(a, b);
  }
  UpAxis keep = UpAxis::NegZ;
  for (const char* bad : {"", "z", "Z", "+Z", "+z ", " +z", "++z", "+w", "up"}) {
    EXPECT_FALSE(format::parseUpAxis(bad, &keep)) << bad;
    EXPECT_EQ(keep, UpAxis::NegZ) << bad;
  }
}

TEST(UpAxis, MetadataLookup) {
  using format::UpAxis;
  struct Case {
    const char* json;
    bool found;
    UpAxis axis;
  };
  const Case cases[] = {
      {"{\"up_axis\":\"+z\"}", true, UpAxis::PosZ},
      // svo-bake's layout: nested objects and arrays before the key.
      {"{\"bake\":{\"grid_origin\":[1,2,3],\"up_axis\":\"+x\"},\"generator\":{\"tool\":\"svo-bake\"},"
       "\"source\":{\"file\":\"a}b].stl\",\"triangles\":12},\"up_axis\":\"-x\"}",
       true, UpAxis::NegX},
      {" { \"a\" : 1.5e3 , \"b\" : [ true, null, {\"up_axis\":\"+z\"} ] , \"up_axis\" : \"-y\" } ", true, UpAxis::NegY},
      {"{\"a\":\"\\\"up_axis\\\":\\\"+z\\\"\",\"up_axis\":\"+y\"}", true, UpAxis::PosY},
      // Not found: nested only, inside a string, unknown value, not a string, not an object.
      {"{\"source\":{\"up_axis\":\"+z\"}}", false, UpAxis::PosY},
      {"{\"note\":\"\\\"up_axis\\\":\\\"+z\\\"\"}", false, UpAxis::PosY},
      {"{\"up_axis\":\"sideways\"}", false, UpAxis::PosY},
      {"{\"up_axis\":3}", false, UpAxis::PosY},
      {"{\"up_axis\":[\"+z\"]}", false, UpAxis::PosY},
      {"[\"up_axis\",\"+z\"]", false, UpAxis::PosY},
      {"", false, UpAxis::PosY},
      {"{", false, UpAxis::PosY},
      {"{\"a\":{\"b\":[}", false, UpAxis::PosY},
      {"{\"test\":true}", false, UpAxis::PosY},
  };
  for (const Case& c : cases) {
    UpAxis a = UpAxis::PosY;
    EXPECT_EQ(format::metadataUpAxis(c.json, &a), c.found) << c.json;
    EXPECT_EQ(a, c.axis) << c.json;
  }
  // Deep nesting is skipped without recursion.
  std::string deep = "{\"a\":" + std::string(100000, '[') + std::string(100000, ']') + ",\"up_axis\":\"+z\"}";
  UpAxis a = UpAxis::PosY;
  EXPECT_TRUE(format::metadataUpAxis(deep, &a));
  EXPECT_EQ(a, UpAxis::PosZ);
}

namespace {
// View::parseHead's reads, served from a buffer (what a streaming reader would read).
struct BufferFetch final : format::View::GlobalFetch {
  const std::vector<std::uint8_t>* file = nullptr;
  format::Error read(std::uint64_t offset, std::uint64_t size, const std::uint8_t** bytes) override {
    if (offset > file->size() || size > file->size() - offset) return format::Error{Status::Truncated, "short"};
    *bytes = file->data() + offset;
    return {};
  }
};
// The streamed form of the full validation: parseHead on the header and table, then
// checkLevel on every level's range. Empty error when all pass.
format::Error validateByLevels(const std::vector<std::uint8_t>& b, std::vector<format::LevelView>* levels = nullptr) {
  BufferFetch fetch;
  fetch.file = &b;
  format::View v;
  const std::size_t head = std::min<std::size_t>(b.size(), 128 + 32 * (b.size() >= 40 ? b[36] + 256u * b[37] : 0u));
  if (format::Error e = format::View::parseHead(b.data(), head, fetch, &v)) return e;
  for (std::uint32_t l = 0; l < v.levelCount(); ++l) {
    std::uint64_t off = 0, size = 0;
    v.levelRange(l, &off, &size);
    format::LevelView lv;
    if (format::Error e = v.checkLevel(l, b.data() + off, size, &lv)) return e;
    if (levels) levels->push_back(lv);
  }
  return {};
}
}  // namespace

// Head + per-level checks (the streaming runtime's order, formats/format.h parseHead and
// checkLevel) accept a valid file, point each level where the whole-file view does, and catch
// every single-byte change the whole-file full validation catches (all of them).
TEST(Validation, LevelByLevelEqualsFull) {
  for (const auto layout : {format::FadeLayout::Auto, format::FadeLayout::Stored}) {
  SCOPED_TRACE(layout == format::FadeLayout::Auto ? "1.2" : "1.0");
  const auto b = bytesOf(test::buildTree(8, test::randomLeaves(8, 30, 12)), layout);
  std::vector<format::LevelView> levels;
  ASSERT_FALSE(validateByLevels(b, &levels));
  format::View whole;
  ASSERT_FALSE(format::View::parse(b.data(), b.size(), &whole));
  ASSERT_EQ(levels.size(), whole.levelCount());
  for (std::uint32_t l = 0; l < whole.levelCount(); ++l) {
    std::uint64_t off = 0, size = 0;
    whole.levelRange(l, &off, &size);
    const auto at = [&](const std::uint8_t* p) { return p ? p - b.data() : -1; };
    EXPECT_EQ(at(levels[l].masks), at(whole.level(l).masks)) << l;
    EXPECT_EQ(at(levels[l].ranks), at(whole.level(l).ranks)) << l;
    EXPECT_EQ(at(levels[l].colors), at(whole.level(l).colors)) << l;
    EXPECT_EQ(at(levels[l].normals), at(whole.level(l).normals)) << l;
    EXPECT_EQ(at(levels[l].fade), at(whole.level(l).fade)) << l;
    EXPECT_EQ(levels[l].fade == nullptr, layout == format::FadeLayout::Auto || l + 1 == whole.levelCount()) << l;
    EXPECT_EQ(levels[l].node_count, whole.level(l).node_count) << l;
  }
  for (std::size_t i = 0; i < b.size(); ++i) {
    auto copy = b;
    copy[i] ^= 0x5A;
    ASSERT_TRUE(validateByLevels(copy)) << "byte " << i << " changed undetected";
  }
  }
}

// ---- Format 1.2: fade indices from the masks ------------------------------------------------------

// maskFadeIndex against the direction table it indexes: the entry names a sibling that is set,
// and no earlier entry does; kFadeInPlace only when no other slot is set.
TEST(FadeRule, FirstSetSiblingInTableOrder) {
  const auto& t = format::canonicalDirections();
  auto sibling = [&](unsigned slot, unsigned k) {
    const auto& d = t[slot * format::kDirectionsPerSlot + k];
    return slot ^ ((d[0] != 0.0f ? 1u : 0u) | (d[1] != 0.0f ? 2u : 0u) | (d[2] != 0.0f ? 4u : 0u));
  };
  for (unsigned mask = 0; mask < 256; ++mask) {
    for (unsigned slot = 0; slot < 8; ++slot) {
      const unsigned f = format::maskFadeIndex(static_cast<std::uint8_t>(mask), slot);
      if ((mask & ~(1u << slot)) == 0) {
        EXPECT_EQ(f, format::kFadeInPlace) << mask << " " << slot;
        continue;
      }
      ASSERT_LT(f, 7u) << mask << " " << slot;
      EXPECT_NE(mask & (1u << sibling(slot, f)), 0u) << mask << " " << slot;
      for (unsigned k = 0; k < f; ++k) EXPECT_EQ(mask & (1u << sibling(slot, k)), 0u) << mask << " " << slot << " " << k;
    }
  }
}

// The writer's default is 1.2: no Fade section, 0 fade bytes; the rule gives every value the
// stored layout (what the writer wrote before) holds; the stored layout is 1.0/1.1.
TEST(Format1_2, NoFadeSectionAndTheRuleGivesTheStoredValues) {
  for (std::uint32_t seed = 1; seed <= 16; ++seed) {
    const std::uint32_t res = 1u << (seed % 6 + 1);
    format::Tree t = test::buildTree(res, test::randomLeaves(res, 1 + seed * 17, seed));
    if (seed % 2 == 0) t = withSlabs(t, seed);
    const auto b12 = bytesOf(t), b11 = bytesOf(t, format::FadeLayout::Stored);
    format::View v12, v11;
    ASSERT_FALSE(format::View::parse(b12.data(), b12.size(), &v12));
    ASSERT_FALSE(format::View::parse(b11.data(), b11.size(), &v11));
    ASSERT_FALSE(v12.validateFull());
    ASSERT_FALSE(v11.validateFull());
    EXPECT_EQ(v12.header().version_minor, 2);
    EXPECT_EQ(v11.header().version_minor, seed % 2 == 0 ? 1 : 0);
    EXPECT_EQ(sectionsOf(v12, format::SectionType::Fade), 0u);
    EXPECT_EQ(sectionsOf(v11, format::SectionType::Fade), v11.levelCount() - 1);
    EXPECT_EQ(format::byteBreakdown(v12).directions, 0u);
    EXPECT_EQ(b11.size() - b12.size(), format::byteBreakdown(v11).directions + format::byteBreakdown(v11).padding -
                                           format::byteBreakdown(v12).padding + 32 * (v11.levelCount() - 1));
    EXPECT_FALSE(format::hasOwnFadeValues(t));
    for (std::uint32_t l = 0; l + 1 < v12.levelCount(); ++l) {
      EXPECT_EQ(v12.level(l).fade, nullptr);
      for (std::uint64_t i = 0; i < v12.level(l).node_count; ++i)
        for (unsigned s = 0; s < 8; ++s)
          if (!(v12.level(l).mask(i) & (1u << s))) {
            ASSERT_EQ(v12.level(l).fadeIndex(i, s), v11.level(l).fadeIndex(i, s));
          }
    }
    // Without fade values in the tree the stored layout holds the rule's: the same bytes.
    format::Tree bare = t;
    for (auto& d : bare.levels) d.fade.clear();
    EXPECT_EQ(bytesOf(bare), b12);
    EXPECT_EQ(bytesOf(bare, format::FadeLayout::Stored), b11);
  }
}

// A tree with a fade value the rule does not give can only be written with stored fade: the
// default writes it so (1.0/1.1), and reads back its values.
TEST(Format1_2, OwnFadeValuesKeepTheStoredLayout) {
  format::Tree t = test::buildTree(8, test::randomLeaves(8, 40, 7));
  ASSERT_FALSE(t.levels[1].fade.empty());
  t.levels[1].fade[0] = format::kFadeInPlace;
  t.levels[2].fade.back() = 9;
  EXPECT_TRUE(format::hasOwnFadeValues(t));
  const auto b = bytesOf(t);
  format::View v;
  ASSERT_FALSE(format::View::parse(b.data(), b.size(), &v));
  ASSERT_FALSE(v.validateFull());
  EXPECT_EQ(v.header().version_minor, 0);
  expectSameTree(t, v);
  EXPECT_EQ(b, bytesOf(t, format::FadeLayout::Stored));
  t = withSlabs(t, 3);
  const auto c = bytesOf(t);
  ASSERT_FALSE(format::View::parse(c.data(), c.size(), &v));
  EXPECT_EQ(v.header().version_minor, 1);
  expectSameTree(t, v);
}

// Fade sections where the version says there are none, or none where it says there are: refused
// by the quick validation, naming the level and the reason.
TEST(Format1_2, FadeSectionsMustMatchTheVersion) {
  const format::Tree t = test::buildTree(8, test::randomLeaves(8, 30, 9));
  format::View v;
  {
    auto c = bytesOf(t, format::FadeLayout::Stored);  // 1.0 bytes, declared 1.2
    c[10] = 2;
    resealHeader(c);
    const auto e = format::View::parse(c.data(), c.size(), &v);
    EXPECT_EQ(e.status, Status::BadSectionTable);
    EXPECT_NE(e.message.find("level 0: has a fade section, which a version 1.2 file must not have"), std::string::npos)
        << e.message;
  }
  {
    auto c = bytesOf(withSlabs(t, 5), format::FadeLayout::Stored);  // 1.1 bytes, declared 1.3
    c[10] = 3;
    resealHeader(c);
    EXPECT_EQ(format::View::parse(c.data(), c.size(), &v).status, Status::BadSectionTable);
  }
  for (std::uint8_t minor : {std::uint8_t{0}, std::uint8_t{1}}) {
    auto c = bytesOf(withSlabs(t, 5));  // 1.2 bytes, declared 1.0 / 1.1
    c[10] = minor;
    resealHeader(c);
    const auto e = format::View::parse(c.data(), c.size(), &v);
    EXPECT_EQ(e.status, Status::BadSectionTable);
    EXPECT_NE(e.message.find("level 0: fade section missing"), std::string::npos) << e.message;
  }
}

namespace {
// A file of the canonical layout (FORMAT.md) for level counts far beyond what a test may
// allocate, of which only the bytes parseHead reads exist: the header, the section table, the
// Levels records, the direction table and the metadata, each with the zero padding after it.
// Level sections are declared (sizes, offsets) but never read by the quick validation.
struct HugeHead final : format::View::GlobalFetch {
  std::vector<std::uint8_t> head;                                   // [0, the Directions section)
  std::vector<std::pair<std::uint64_t, std::vector<std::uint8_t>>> parts;  // other ranges served
  format::Error read(std::uint64_t offset, std::uint64_t size, const std::uint8_t** bytes) override {
    if (offset + size <= head.size()) {
      *bytes = head.data() + offset;
      return {};
    }
    for (const auto& p : parts)
      if (offset >= p.first && offset + size <= p.first + p.second.size()) {
        *bytes = p.second.data() + (offset - p.first);
        return {};
      }
    return format::Error{Status::Truncated, "range not in the test's head"};
  }
};

void put32(std::vector<std::uint8_t>& b, std::size_t at, std::uint64_t v) {
  for (int i = 0; i < 4; ++i) b[at + static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(v >> (8 * i));
}
std::uint64_t pad32(std::uint64_t v) { return (v + 31) / 32 * 32; }

void makeHugeHead(const std::vector<std::uint64_t>& counts, HugeHead* out) {
  // The direction table's bytes from a real file.
  const auto small = bytesOf(test::buildTree(2, test::randomLeaves(2, 3, 1)));
  const auto dirAt = static_cast<std::size_t>(get64(small, entryOffset(small, format::SectionType::Directions, format::kGlobalLevel) + 8));
  const std::vector<std::uint8_t> dirs(small.begin() + static_cast<std::ptrdiff_t>(dirAt),
                                       small.begin() + static_cast<std::ptrdiff_t>(dirAt + 1936));
  const std::string meta = "{}";
  struct E {
    std::uint32_t type, level;
    std::uint64_t size, offset = 0, checksum = 0;
  };
  const auto levels = static_cast<std::uint32_t>(counts.size());
  std::vector<E> es = {{1, format::kGlobalLevel, 32ull * levels}, {2, format::kGlobalLevel, 1936}};
  for (std::uint32_t l = 0; l < levels; ++l) {
    const std::uint64_t n = counts[l];
    const bool leaf = l + 1 == levels;
    if (!leaf) es.push_back({16, l, n});
    if (!leaf) es.push_back({17, l, 4 * ((n + 7) / 8)});
    es.push_back({18, l, 3 * n});
    es.push_back({19, l, 2 * n});
    if (!leaf) es.push_back({20, l, (8 * n - counts[l + 1] + 1) / 2});
  }
  es.push_back({3, format::kGlobalLevel, meta.size()});
  std::uint64_t cursor = pad32(128 + 32 * es.size());
  for (E& e : es) {
    e.offset = cursor;
    cursor += pad32(e.size);
  }
  const std::uint64_t fileSize = cursor;
  std::vector<std::uint8_t>& h = out->head;
  h.assign(es[1].offset, 0);
  std::uint64_t total = 0;
  for (std::uint32_t l = 0; l < levels; ++l) {
    const std::size_t r = es[0].offset + 32 * l;
    put64(h, r, counts[l]);
    put64(h, r + 8, l + 1 < levels ? 8 * counts[l] - counts[l + 1] : 0);
    put32(h, r + 16, l);
    total += counts[l];
  }
  es[0].checksum = format::svo64(h.data() + es[0].offset, es[0].size);
  es[1].checksum = format::svo64(dirs.data(), dirs.size());
  es.back().checksum = format::svo64(meta.data(), meta.size());
  std::vector<std::uint8_t> d = dirs;
  d.resize(es[2].offset - es[1].offset, 0);
  out->parts = {{es[1].offset, d}, {es.back().offset, std::vector<std::uint8_t>(fileSize - es.back().offset, 0)}};
  std::memcpy(out->parts[1].second.data(), meta.data(), meta.size());
  std::memcpy(h.data(), format::kMagic, 8);
  h[8] = 1;  // version 1.0
  put32(h, 12, 128);
  put64(h, 16, fileSize);
  put32(h, 28, 1u << (levels - 1));
  put32(h, 32, levels);
  put32(h, 36, es.size());
  put64(h, 40, 128);
  const float one = 1.0f;
  std::memcpy(h.data() + 84, &one, 4);  // voxel size
  put64(h, 88, counts.back());
  put64(h, 96, total);
  for (std::size_t k = 0; k < es.size(); ++k) {
    const std::size_t at = 128 + 32 * k;
    put32(h, at, es[k].type);
    put32(h, at + 4, es[k].level);
    put64(h, at + 8, es[k].offset);
    put64(h, at + 16, es[k].size);
    put64(h, at + 24, es[k].checksum);
  }
  put64(h, 104, format::svo64(h.data(), 128 + 32 * es.size()));
}
}  // namespace

// The reader's count checks at the new limits, on a head that declares a file of tens of GB
// (nothing of it allocated): a leaf level of 3 x 10^9 nodes and a total of exactly 2^32 - 1
// pass the quick validation, with ids up to 0xFFFFFFFF; one node more on a level or in the file
// is refused naming the limit.
TEST(Validation, NodeCountLimitsOnAHugeHead) {
  {
    HugeHead f;
    makeHugeHead(bigCounts(kLevel10, kFullLeaves), &f);
    format::View v;
    const format::Error e = format::View::parseHead(f.head.data(), f.head.size(), f, &v);
    ASSERT_FALSE(e) << e.message;
    EXPECT_EQ(v.level(11).node_count, kFullLeaves);
    EXPECT_GT(v.header().file_size, std::uint64_t{24} << 30);  // 26 GB declared
    EXPECT_EQ(v.nodeIds().total(), format::kMaxTotalNodes);
    EXPECT_EQ(v.nodeIds().level(0xFFFFFFFFu), 11u);
    EXPECT_EQ(v.nodeIds().base(11), kAbove10 + kLevel10 + 1);
  }
  {
    HugeHead f;
    makeHugeHead(bigCounts(kLevel10, kFullLeaves + 1), &f);
    format::View v;
    const format::Error e = format::View::parseHead(f.head.data(), f.head.size(), f, &v);
    EXPECT_EQ(e.status, Status::BadLevelData);
    EXPECT_EQ(e.message,
              "levels 0..11 hold 4294967296 nodes, more than the format's 4294967295 in one file (node ids are 32 bits)");
  }
  {
    HugeHead f;
    makeHugeHead(bigCounts(std::uint64_t{1} << 30, std::uint64_t{1} << 32), &f);
    format::View v;
    const format::Error e = format::View::parseHead(f.head.data(), f.head.size(), f, &v);
    EXPECT_EQ(e.status, Status::BadLevelData);
    EXPECT_EQ(e.message, "level 11 has 4294967296 nodes, more than the format's 4294967295 per level");
  }
}
