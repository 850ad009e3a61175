// svo/format/format.h
// Brief: the public API of the .svo format library: an in-memory tree, a deterministic atomic
// writer, and a validating zero-copy reader. Depends on nothing but the C++17 standard library.
//
// Node order and addressing (see FORMAT.md, "Levels"):
//  - Level 0 is the root (one node), level level_count-1 the leaves.
//  - Nodes of a level are stored in Morton order of their integer coordinates at that level,
//    which is the same as: children of node 0 of the level above (in slot order), then the
//    children of node 1, and so on.
//  - Child slot k of a node at integer coordinates (x,y,z) sits at (2x + (k&1), 2y + (k>>1&1),
//    2z + (k>>2&1)) on the next level.
//  - The first child of node i is found by rank: ranks[i/8] + popcount of the masks of nodes
//    8*(i/8) .. i-1. Redundant slots before node i: 8*i - (children before node i).
#pragma once

#include "svo/format/layout.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace svo::format {

// ---- Status ----------------------------------------------------------------------------------
enum class Status : int {
  Ok = 0,
  IoError,             // open/read/write/rename failed
  Truncated,           // fewer bytes than the header or section table needs
  BadMagic,            // not a .svo file, or mangled by a text-mode transfer
  UnsupportedVersion,  // different major version
  BadHeader,           // a header field out of range or inconsistent
  BadSectionTable,     // a section out of bounds, misaligned, overlapping, missing or duplicated
  SizeMismatch,        // file size differs from the header, or trailing bytes
  ChecksumMismatch,    // header or section checksum differs
  BadLevelData,        // counts, masks, ranks or fade indices inconsistent
  NonZeroPadding,      // padding or reserved bytes not zero
  InvalidArgument,     // writer given an inconsistent tree
};
const char* statusName(Status s);

struct Error {
  Status status = Status::Ok;
  std::string message;  // one sentence naming the first failed check
  explicit operator bool() const { return status != Status::Ok; }
};

// ---- Checksum --------------------------------------------------------------------------------
// svo64: a 64-bit hash over 8-byte little-endian words, each step h = rotl(h ^ w, 29) * P.
// Each step is a bijection of h for a fixed word and of the word for a fixed h, so any change
// confined to one 8-byte word (in particular any single-byte change) always changes the result.
std::uint64_t svo64(const void* data, std::size_t size);

// ---- Octahedral normals and colours ------------------------------------------------------------
// Encodes a unit vector as two 8-bit octahedral coordinates: low byte u, high byte v.
// Each coordinate t in [-1,1] is stored as round((t*0.5+0.5)*254) (so 0 and +-1 are exact);
// 255 decodes as 254. A zero or non-finite vector encodes +z.
std::uint16_t encodeNormalOct16(float x, float y, float z);
// The octahedral fold from the two decoded coordinates u, v in [-1,1] to a unit vector: the
// second half of decodeNormalOct16, shared with decoders that read u and v from a table.
inline std::array<float, 3> unfoldNormalOct(float u, float v) {
  const float z = 1.0f - std::fabs(u) - std::fabs(v);
  if (z < 0.0f) {
    const float ou = u, ov = v;
    u = (1.0f - std::fabs(ov)) * (ou >= 0.0f ? 1.0f : -1.0f);
    v = (1.0f - std::fabs(ou)) * (ov >= 0.0f ? 1.0f : -1.0f);
  }
  const float len = std::sqrt(u * u + v * v + z * z);
  return {u / len, v / len, z / len};
}
// Unit length; inline because the ray tracers decode one per hit (same code as ever).
inline std::array<float, 3> decodeNormalOct16(std::uint16_t packed) {
  return unfoldNormalOct(static_cast<float>(std::min(packed & 0xFF, 254)) / 254.0f * 2.0f - 1.0f,
                         static_cast<float>(std::min(packed >> 8, 254)) / 254.0f * 2.0f - 1.0f);
}

// Fade-direction table: the canonical table this version writes (slots x per_slot entries of
// {dx,dy,dz,0}). Index meaning for child slot c with inward signs s_a = (c_a ? -1 : +1):
//   0..6  toward a sibling: +x, +y, +z, xy, xz, yz, xyz (face, edge, corner), signs s
//   7..13 toward the neighbouring parent's child, same order, signs -s
//   14    in place (no neighbour; shrink about the centre)
const std::array<std::array<float, 4>, kDirectionSlots * kDirectionsPerSlot>& canonicalDirections();
inline constexpr std::uint8_t kFadeInPlace = 14;

// The mask rule (FORMAT.md "Direction table and fade indices"): the fade index of child slot
// `slot` of a node with child mask `mask` is the first k in 0..6 whose sibling slot
// slot ^ {1, 2, 4, 3, 5, 6, 7}[k] is set in the mask (face before edge before corner, ties by
// x, y, z), kFadeInPlace when none is (mask 0 or only `slot` itself: no valid tree has such a
// node above the leaves). From format 1.2 on this is the fade index of every redundant slot;
// files of 1.0 and 1.1 store one (equal to this for every bake by this project). kMaskFade[m]
// holds the 8 slots' indices of mask m as nibbles, slot s in bits 4s..4s+3.
namespace detail {
constexpr std::array<std::uint32_t, 256> maskFadeTable() {
  constexpr unsigned kSiblings[7] = {1, 2, 4, 3, 5, 6, 7};
  std::array<std::uint32_t, 256> t{};
  for (unsigned m = 0; m < 256; ++m) {
    for (unsigned slot = 0; slot < 8; ++slot) {
      unsigned f = kFadeInPlace;
      for (unsigned k = 0; k < 7 && f == kFadeInPlace; ++k)
        if (m & (1u << (slot ^ kSiblings[k]))) f = k;
      t[m] |= f << (4 * slot);
    }
  }
  return t;
}
}  // namespace detail
inline constexpr std::array<std::uint32_t, 256> kMaskFade = detail::maskFadeTable();
inline std::uint8_t maskFadeIndex(std::uint8_t mask, unsigned slot) {
  return static_cast<std::uint8_t>((kMaskFade[mask] >> (4 * (slot & 7u))) & 0x0Fu);
}

// ---- In-memory tree (what the writer takes) ----------------------------------------------------
struct LevelData {
  std::vector<std::uint8_t> masks;     // per node; empty for the leaf level
  std::vector<std::uint8_t> colors;    // 3 bytes per node, sRGB8 RGB
  std::vector<std::uint16_t> normals;  // per node, encodeNormalOct16
  std::vector<std::uint8_t> fade;      // empty: the mask rule (maskFadeIndex), what every bake
                                       // gives. Else one value (0..14) per redundant slot, for a
                                       // writer that chooses otherwise: a tree where one differs
                                       // from the rule is written in the 1.0/1.1 layout, which
                                       // stores them (FadeLayout). Empty for the leaf level.
  std::vector<std::uint8_t> slabs;     // per node, encodeSlab (slab.h); empty on every level = no
                                       // shape section (format 1.0 files: whole cubes)
  std::size_t nodeCount() const { return normals.size(); }
};

struct Tree {
  std::uint32_t resolution = 1;  // power of two; level_count = log2(resolution) + 1
  std::uint32_t flags = 0;
  float bounds_min[3] = {0, 0, 0};
  float bounds_max[3] = {0, 0, 0};
  float grid_origin[3] = {0, 0, 0};
  float voxel_size = 1;
  std::vector<LevelData> levels;  // root first
  std::string metadata;           // UTF-8 JSON (no timestamps: output must be reproducible)
};

// Checks a tree's internal consistency (counts, masks against next level, fade values: none or
// one below 15 per redundant slot; slabs: one canonical byte per node on every level, or empty
// on every level).
Error checkTree(const Tree& tree);

// Whether a file stores fade indices (FORMAT.md "Version policy").
enum class FadeLayout {
  // Version 1.2, no Fade section: the fade index of every redundant slot is the mask rule's.
  // Unless a level's LevelData::fade holds a value that differs from the rule: such a tree is
  // written as Stored (the only layout that can hold it).
  Auto,
  // The layout of 1.0 and 1.1, what this library wrote before 1.2 (byte for byte): a Fade
  // section per level above the leaves, from LevelData::fade or, where that is empty, the mask
  // rule; version 1.1 with Shape sections, 1.0 without. For readers older than 1.2, and tests.
  Stored,
};
// Whether `tree` holds a fade value that differs from the mask rule (so Auto writes Stored).
// The tree must pass checkTree.
bool hasOwnFadeValues(const Tree& tree);

// Serializes a tree to bytes. Identical trees give identical bytes; padding is zero. A Shape
// section per level when the tree has slabs; Fade sections as `layout` says.
Error serialize(const Tree& tree, std::vector<std::uint8_t>* out, FadeLayout layout = FadeLayout::Auto);

// Writes a tree to `path` atomically: a temporary file ".<name>.tmp.<pid>.XXXXXX" in the same
// directory, fsync, rename. On any failure no file is left at `path` (an existing file there is
// untouched) and no temporary file remains. A process killed outright (SIGKILL) leaves its
// temporary behind; the next write of the same path removes temporaries whose <pid> is no
// longer running.
Error writeFile(const Tree& tree, const std::string& path, FadeLayout layout = FadeLayout::Auto);

// Writes bytes atomically (the mechanism writeFile uses).
Error writeFileAtomic(const std::string& path, const void* data, std::size_t size);

// Several files written all or nothing. add() writes each to its temporary beside the
// destination (as writeFileAtomic does, fsync included); commit() renames them all into place, in
// the order added, except that one added with rename_first goes before those added earlier. A failing add() removes every temporary staged so far (no destination is
// touched), and so does the destructor when commit() was never called. commit() first checks
// that no destination has become a directory; after that only a failing rename (the directory
// vanished or became read-only meanwhile) can leave the files renamed before it in place, and
// the error names the file whose rename failed. Errors are "<destination>: <reason>".
class StagedFiles {
 public:
  StagedFiles() = default;
  StagedFiles(const StagedFiles&) = delete;
  StagedFiles& operator=(const StagedFiles&) = delete;
  ~StagedFiles();
  Error add(const std::string& path, const void* data, std::size_t size, bool rename_first = false);
  Error commit();
  void discard();  // removes the temporaries; nothing is renamed

 private:
  friend class StreamWriter;
  std::vector<std::pair<std::string, std::string>> files_;  // {temporary, destination}
};

// ---- Streaming writer --------------------------------------------------------------------------
// serialize()'s bytes (FadeLayout::Auto of a tree without own fade values: version 1.2) written
// straight to a file, section by section, for a tree that is not in memory as a whole (the bricked bake's streaming merge, svo/bake/brick.h). The layout (every
// section's offset and size) follows from the per-level node counts alone; the caller supplies
// each section's content in pieces, in order within a section (sections in any order), and the
// writer hashes each piece as it goes, so nothing but a small buffer per section is held.
struct StreamLayout {
  std::vector<std::uint64_t> nodes;  // per level, root first (level_count = nodes.size())
  bool shaped = false;               // Shape sections or none
  std::uint32_t flags = kFlagNone;
  float bounds_min[3] = {0, 0, 0};
  float bounds_max[3] = {0, 0, 0};
  float grid_origin[3] = {0, 0, 0};
  float voxel_size = 1;
  std::string metadata;
};

class StreamWriter {
 public:
  StreamWriter();
  StreamWriter(const StreamWriter&) = delete;
  StreamWriter& operator=(const StreamWriter&) = delete;
  ~StreamWriter();  // removes the temporary unless finish() handed it to a StagedFiles
  // Checks the counts (1..kMaxLevels levels, one root, 1..kMaxNodesPerLevel nodes per level, at
  // most 8 times the level above, at most kMaxTotalNodes in all: nodeLimitError), creates the
  // temporary beside `path` as StagedFiles::add does (same name, same removal of a killed
  // writer's leftovers), sizes it (the padding reads as zeros) and writes the Levels, Directions
  // and Metadata sections. InvalidArgument / IoError.
  Error open(const std::string& path, const StreamLayout& layout);
  // Appends to the content of section (type, level). IoError; InvalidArgument for a section the
  // layout lacks or content beyond its size (the file is then unusable: discard the writer).
  Error append(SectionType type, std::uint32_t level, const void* data, std::size_t size);
  // Checks that every section got exactly its size, writes the header and the section table,
  // fsyncs and closes; the temporary then belongs to `staged` (renamed by its commit(), removed
  // by its discard()). On failure the temporary is removed and `staged` discarded.
  Error finish(StagedFiles* staged, bool rename_first = false);
  std::uint64_t fileSize() const { return file_size_; }
  const std::vector<SectionEntry>& sections() const { return entries_; }

 private:
  struct Stream;
  Error flush(Stream& s);
  void abandon();
  std::string path_, tmp_;
  int fd_ = -1;
  std::uint64_t file_size_ = 0;
  StreamLayout layout_;
  std::vector<SectionEntry> entries_;
  std::vector<Stream> streams_;  // per entry
};

// Checks, before any long work, that writeFileAtomic(path, ...) could create its temporary: the
// path does not name a directory and a file can be created in its directory (one is created and
// removed at once). Returns the IoError the write would give ("<path>: cannot create a file in
// '<dir>': <reason>", "<path>: output path is a directory"). Leaves nothing behind.
Error checkCanCreate(const std::string& path);

// ---- Reader ------------------------------------------------------------------------------------
struct Section {
  const std::uint8_t* data = nullptr;
  std::uint64_t size = 0;
};

// A read-only view of one level inside a validated buffer. Pointers stay valid while the
// owning View's buffer lives. Masks and ranks are padded in the file so that reading the 8 mask
// bytes of any rank block is in bounds.
struct LevelView {
  std::uint32_t level = 0;
  std::uint64_t node_count = 0;
  std::uint64_t redundant_count = 0;
  const std::uint8_t* masks = nullptr;    // node_count bytes (nullptr for the leaf level)
  const std::uint8_t* ranks = nullptr;    // little-endian uint32 per 8-node block
  const std::uint8_t* colors = nullptr;   // 3 * node_count bytes
  const std::uint8_t* normals = nullptr;  // little-endian uint16 per node
  const std::uint8_t* fade = nullptr;     // nibbles, low nibble first; nullptr in a 1.2 file
                                          // (the mask rule gives every fade index)
  const std::uint8_t* slabs = nullptr;    // node_count bytes, encodeSlab (slab.h); nullptr when
                                          // the file has no shape section (whole cubes)

  std::uint8_t mask(std::uint64_t i) const { return masks ? masks[i] : 0; }
  std::uint16_t normal(std::uint64_t i) const {
    return static_cast<std::uint16_t>(normals[2 * i] | (normals[2 * i + 1] << 8));
  }
  // Children of the nodes before node i (i < node_count).
  std::uint64_t childrenBefore(std::uint64_t i) const;
  // Index on the next level of the child in `slot` of node i; the slot must be set in mask(i).
  std::uint64_t childIndex(std::uint64_t i, unsigned slot) const;
  // Fade-direction index (0..14) of the redundant slot `slot` of node i; the slot must be clear
  // in mask(i). The stored nibble of a 1.0/1.1 file, else maskFadeIndex(mask(i), slot).
  std::uint8_t fadeIndex(std::uint64_t i, unsigned slot) const;
};

// ---- Node ids (FORMAT.md, "Node ids") -------------------------------------------------------
// Node i of level l has id 1 + (nodes of levels 0 .. l-1) + i: unique in the file, never 0 (0
// means "no node" in an id buffer), and each level's ids one contiguous range, so nodes lo..hi
// of a level have the ids id(l, lo)..id(l, hi). 32 bits, because a file holds at most
// kMaxTotalNodes nodes. Built from the per-level node counts (View::nodeIds() holds a file's);
// id() is one addition (the tracers keep base(l) at hand), level() a scan of at most 17 starts.
inline constexpr std::uint32_t kNoLevel = 0xFFFFFFFFu;  // level() of an id of no node
inline constexpr std::uint64_t kNoIndex = ~std::uint64_t{0};  // index() of an id of no node
class NodeIds {
 public:
  NodeIds() = default;  // no levels: every id names no node
  // `counts` per level, root first. Levels past kMaxLevels, and the levels from the first one
  // that would pass kMaxNodesPerLevel or kMaxTotalNodes on, are left out (never so for counts
  // that a View or nodeLimitError accepted).
  NodeIds(const std::uint64_t* counts, std::uint32_t levels);
  std::uint32_t levelCount() const { return levels_; }
  // The id of node 0 of level l (l < levelCount()): id(l, i) = base(l) + i.
  std::uint32_t base(std::uint32_t l) const { return static_cast<std::uint32_t>(start_[l]); }
  // The id of node `index` of `level` (level < levelCount(), index < its node count).
  std::uint32_t id(std::uint32_t level, std::uint64_t index) const {
    return static_cast<std::uint32_t>(start_[level] + index);
  }
  // The level of `id`, or kNoLevel for 0 and ids past the last level (so `level(id) > l` is
  // also true of them).
  std::uint32_t level(std::uint32_t id) const {
    if (id == 0) return kNoLevel;
    for (std::uint32_t l = 0; l < levels_; ++l)
      if (id < start_[l + 1]) return l;
    return kNoLevel;
  }
  // The index of `id` in its level, or kNoIndex where level(id) is kNoLevel.
  std::uint64_t index(std::uint32_t id) const {
    const std::uint32_t l = level(id);
    return l == kNoLevel ? kNoIndex : id - start_[l];
  }
  // Nodes of all levels (the largest id).
  std::uint64_t total() const { return start_[levels_] - 1; }

 private:
  std::array<std::uint64_t, kMaxLevels + 1> start_{{1}};  // [l]: id of level l's node 0; [levels_]: last id + 1
  std::uint32_t levels_ = 0;
};

// The format's node-count limits: empty when level `level`, holding `nodes` nodes below levels
// that hold `above` in all, keeps them (nodes <= kMaxNodesPerLevel, above + nodes <=
// kMaxTotalNodes); else the sentence naming the limit it passes: "level 14 has N nodes, more than
// the format's 4294967295 per level" or "levels 0..14 hold N nodes, more than the format's
// 4294967295 in one file (node ids are 32 bits)". Zero and growth checks are the callers'.
std::string nodeLimitError(std::uint32_t level, std::uint64_t nodes, std::uint64_t above);
// The same over every level of `counts` (root first): the first level that passes a limit.
std::string nodeLimitError(const std::vector<std::uint64_t>& counts);

// A zero-copy view of a .svo buffer. parse() runs the quick validation (header, section table,
// offsets, sizes, alignment and counts: time independent of the payload size); validateFull()
// adds checksums, zero padding, masks against the next level's counts, ranks, stored fade
// indices (1.0/1.1), canonical slab bytes (hq == 7 only as kSlabFull). A 1.2 file with a Fade
// section, or a 1.0/1.1 file without one, fails parse() (BadSectionTable).
class View {
 public:
  static Error parse(const std::uint8_t* data, std::size_t size, View* out);
  Error validateFull() const;

  // ---- Levels not all resident (coarse-first streaming; runtime/include/svo/runtime/streaming.h) ----
  // Where parseHead reads the bytes it needs beyond the head (the global sections and the gaps
  // after them): *bytes must receive `size` bytes of the file from `offset` and stay valid while
  // the View lives. An error (say a short read) aborts the parse and is returned as it is.
  struct GlobalFetch {
    virtual ~GlobalFetch() = default;
    virtual Error read(std::uint64_t offset, std::uint64_t size, const std::uint8_t** bytes) = 0;
  };
  // The quick validation of parse() for a file whose header declares file_size bytes, of which
  // only the prefix [0, head_size) is at `head` (at least the header and the whole section
  // table, 128 + 32 * section_count bytes); the three global sections are read through `fetch`.
  // Every check of parse() is made, except that the bytes present are not compared with
  // file_size (the caller knows the real size: a truncation then shows as a level whose range
  // cannot be read). Beyond parse(), the global sections get their full validation here: their
  // checksums and the zero padding after the section table and after each of them. No level
  // is resident afterwards: level(l) has its counts but null section pointers until setLevel().
  // data() is null, size() is file_size. A metadata section whose read fails with Truncated (a
  // file cut short loses its last section first) leaves metadata() empty instead of failing.
  static Error parseHead(const std::uint8_t* head, std::size_t head_size, GlobalFetch& fetch, View* out);
  // The file range that holds level l's sections: from the first one's offset to the offset of
  // the section that follows its last one in the file (or the end of the file), so that the
  // padding after each of its sections lies inside it. Levels laid out one after the other (the
  // writer's canonical order) give disjoint ranges.
  void levelRange(std::uint32_t l, std::uint64_t* offset, std::uint64_t* size) const;
  // Full validation of level l alone, on `bytes` = the file's range levelRange(l): the
  // checksums of its sections, the zero padding after each, and the structure full validation
  // checks for the level (masks non-zero, ranks, masks' popcount = next level's node count from
  // the Levels records, fade indices below 15, canonical shape bytes). On success *out is the
  // level's view pointing into `bytes`: every child index and fade index computed from it is
  // then in bounds of the next level's node count and of the direction table. Const and reading
  // only what parseHead fixed, so it may run on another thread than the users of the view.
  Error checkLevel(std::uint32_t l, const std::uint8_t* bytes, std::uint64_t size, LevelView* out) const;
  // Installs or removes a level checked by checkLevel (removal: counts kept, pointers null).
  // Only the section pointers are written, never the counts checkLevel reads, so a checkLevel
  // of another level may run meanwhile on another thread.
  void setLevel(std::uint32_t l, const LevelView& level);
  void clearLevel(std::uint32_t l);

  const FileHeader& header() const { return header_; }
  std::uint32_t levelCount() const { return header_.level_count; }
  const LevelView& level(std::uint32_t l) const { return levels_[l]; }
  // {dx,dy,dz,0} of fade index `index` for child slot `slot`, read from the file's table.
  const float* direction(unsigned slot, unsigned index) const;
  std::uint32_t directionsPerSlot() const { return dir_per_slot_; }
  std::string_view metadata() const;
  const std::vector<SectionEntry>& sections() const { return sections_; }
  // The ids of the file's nodes, from the Levels records (every level, resident or not).
  const NodeIds& nodeIds() const { return node_ids_; }
  const std::uint8_t* data() const { return data_; }
  std::size_t size() const { return size_; }

 private:
  static Error parseImpl(const std::uint8_t* data, std::size_t avail, std::uint64_t size, GlobalFetch& fetch,
                         bool resident, View* out);
  Error readGlobal(GlobalFetch& fetch, const SectionEntry& e, const std::uint8_t** bytes) const;
  const std::uint8_t* data_ = nullptr;
  std::size_t size_ = 0;
  FileHeader header_{};
  std::vector<SectionEntry> sections_;
  std::array<LevelView, kMaxLevels> levels_{};
  const std::uint8_t* directions_ = nullptr;
  std::uint32_t dir_per_slot_ = 0;
  Section metadata_{};
  NodeIds node_ids_;
};

// A memory-mapped .svo file (read-only, MAP_PRIVATE) plus its View. Movable, not copyable.
class MappedFile {
 public:
  MappedFile() = default;
  ~MappedFile();
  MappedFile(MappedFile&& o) noexcept;
  MappedFile& operator=(MappedFile&& o) noexcept;
  MappedFile(const MappedFile&) = delete;
  MappedFile& operator=(const MappedFile&) = delete;

  // Maps and quick-validates. Messages name the file.
  static Error open(const std::string& path, MappedFile* out);
  const View& view() const { return view_; }
  const std::string& path() const { return path_; }

 private:
  void reset();
  void* map_ = nullptr;
  std::size_t map_size_ = 0;
  std::string path_;
  View view_;
};

// Bytes the file spends on each kind of content, for reports.
struct ByteBreakdown {
  std::uint64_t header = 0;      // header + section table + levels + direction table
  std::uint64_t structure = 0;   // masks + ranks
  std::uint64_t attributes = 0;  // colours + normals
  std::uint64_t directions = 0;  // fade nibbles (1.0/1.1; 0 for a 1.2 file)
  std::uint64_t shape = 0;       // slab bytes (format 1.1; 0 for a file without shapes)
  std::uint64_t metadata = 0;
  std::uint64_t padding = 0;
};
ByteBreakdown byteBreakdown(const View& view);
// The same from a section table and the file size (a StreamWriter's, before the file is read).
ByteBreakdown byteBreakdown(const std::vector<SectionEntry>& sections, std::uint64_t file_size);
// Bytes of one level's sections including their padding.
std::uint64_t levelBytes(const View& view, std::uint32_t level);

// Integer coordinates (in cells of that level, 0 .. 2^level - 1) of every node of `level`, in
// node order, found by walking down from the root: O(nodes above and at the level). The view
// must have passed validateFull() (child indices are trusted).
std::vector<std::array<std::uint32_t, 3>> levelCoordinates(const View& view, std::uint32_t level);

// World-space centre and edge length of a cell of `level` at integer coordinates `c`.
std::array<float, 3> cellCenter(const FileHeader& h, std::uint32_t level, const std::array<std::uint32_t, 3>& c);
float cellSize(const FileHeader& h, std::uint32_t level);

}  // namespace svo::format
