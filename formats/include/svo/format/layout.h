// svo/format/layout.h
// Brief: the on-disk layout of a .svo file, version 1.2 (1.1 without the Fade sections: fade
// indices follow from the child masks; 1.1 added the optional per-level Shape section to 1.0).
// Every field's byte offset and size is fixed here by static_assert; formats/FORMAT.md is the
// prose specification of the same bytes.
// All multi-byte values are little-endian. The structs are only ever read through memcpy from a
// bounds-checked span (never by casting an unchecked pointer), so their alignment never matters
// on untrusted input.
#pragma once

#include <cstddef>
#include <cstdint>

namespace svo::format {

// PNG/KTX2-style magic: a non-ASCII byte, the name, CR LF, ^Z, LF. Catches 7-bit transfers,
// CR/LF translation and DOS type-truncation.
inline constexpr std::uint8_t kMagic[8] = {0x89, 'S', 'V', 'O', 0x0D, 0x0A, 0x1A, 0x0A};

inline constexpr std::uint16_t kVersionMajor = 1;  // same major = readable
inline constexpr std::uint16_t kVersionMinor = 2;  // the newest minor written and read: 1.2
// The first minor without Fade sections (fade indices follow from the masks, FORMAT.md
// "Direction table and fade indices"); files of minor 0 and 1 store them.
inline constexpr std::uint16_t kVersionMinorFadeFromMasks = 2;
// The minors of the stored-fade layout (format::FadeLayout::Stored): 1.1 with Shape sections,
// 1.0 without.
inline constexpr std::uint16_t kVersionMinorShape = 1;
inline constexpr std::uint16_t kVersionMinorNoShape = 0;

inline constexpr std::uint32_t kAlignment = 32;        // every section starts on a 32-byte boundary
inline constexpr std::uint32_t kMaxLevels = 17;        // root + 16 levels: resolution <= 65536
inline constexpr std::uint32_t kMaxSections = 4096;    // quick validation bound on the table size
// Node counts (FORMAT.md, "Node ids"): a level's Ranks entries are uint32, and a node id (1 + the
// nodes before it, level by level) is 32 bits with 0 meaning "no node". Readers built before
// ids were cumulative refuse a level of more than 2^27 nodes (their id was ((level + 1) << 27) |
// index); the bytes of a file within that limit are the same either way.
inline constexpr std::uint32_t kMaxNodesPerLevel = 0xFFFFFFFFu;  // 2^32 - 1 nodes on one level
inline constexpr std::uint32_t kMaxTotalNodes = 0xFFFFFFFFu;     // 2^32 - 1 nodes in one file
inline constexpr std::uint32_t kDirectionSlots = 8;    // child slots of a node
inline constexpr std::uint32_t kDirectionsPerSlot = 15;  // fade-direction indices 0..14 (15 invalid)
inline constexpr std::uint32_t kRankBlock = 8;         // one rank entry per 8 nodes

// Header flags.
enum HeaderFlags : std::uint32_t {
  kFlagNone = 0,
  kFlagSolid = 1u << 0,  // voxelized in solid mode (interior filled); otherwise surface only
};
inline constexpr std::uint32_t kKnownFlags = kFlagSolid;

// Section types. Per-level sections carry the level in SectionEntry::level; global sections
// carry kGlobalLevel.
enum class SectionType : std::uint32_t {
  Levels = 1,      // LevelRecord[level_count]
  Directions = 2,  // DirectionTableHeader + float4[slots * per_slot]
  Metadata = 3,    // UTF-8 JSON text, not part of the payload
  Masks = 16,      // uint8 child mask per node (levels 0..N-1)
  Ranks = 17,      // uint32 per 8-node block: children before the block (levels 0..N-1)
  Colors = 18,     // sRGB8 RGB, 3 bytes per node (all levels)
  Normals = 19,    // octahedral 8+8 bits, uint16 per node (all levels)
  Fade = 20,       // 4-bit fade-direction index per redundant slot (levels 0..N-1; 1.0 and
                   // 1.1 only: from 1.2 on the index follows from the mask, maskFadeIndex)
  Shape = 21,      // uint8 slab per node, slab.h (all levels; 1.1 on, on every level or none)
};
inline constexpr std::uint32_t kGlobalLevel = 0xFFFFFFFFu;

// File header: 128 bytes at offset 0.
struct FileHeader {
  std::uint8_t magic[8];               //   0  8  kMagic
  std::uint16_t version_major;         //   8  2
  std::uint16_t version_minor;         //  10  2
  std::uint32_t header_size;           //  12  4  sizeof(FileHeader) = 128
  std::uint64_t file_size;             //  16  8  total bytes of the file, a multiple of 32
  std::uint32_t flags;                 //  24  4  HeaderFlags
  std::uint32_t resolution;            //  28  4  leaf grid cells per axis, 2^(level_count-1)
  std::uint32_t level_count;           //  32  4  levels 0 (root) .. level_count-1 (leaves)
  std::uint32_t section_count;         //  36  4  entries in the section table
  std::uint64_t section_table_offset;  //  40  8  = 128
  float bounds_min[3];                 //  48 12  world-space bounds of the source mesh
  float bounds_max[3];                 //  60 12
  float grid_origin[3];                //  72 12  world position of the grid's minimum corner
  float voxel_size;                    //  84  4  world size of one leaf cell (cubic)
  std::uint64_t leaf_count;            //  88  8  real nodes of the leaf level
  std::uint64_t node_count;            //  96  8  real nodes of all levels
  std::uint64_t header_checksum;       // 104  8  svo64 of [0, section table end), this field 0
  std::uint8_t reserved[16];           // 112 16  zero
};
static_assert(sizeof(FileHeader) == 128);
static_assert(offsetof(FileHeader, version_major) == 8);
static_assert(offsetof(FileHeader, version_minor) == 10);
static_assert(offsetof(FileHeader, header_size) == 12);
static_assert(offsetof(FileHeader, file_size) == 16);
static_assert(offsetof(FileHeader, flags) == 24);
static_assert(offsetof(FileHeader, resolution) == 28);
static_assert(offsetof(FileHeader, level_count) == 32);
static_assert(offsetof(FileHeader, section_count) == 36);
static_assert(offsetof(FileHeader, section_table_offset) == 40);
static_assert(offsetof(FileHeader, bounds_min) == 48);
static_assert(offsetof(FileHeader, bounds_max) == 60);
static_assert(offsetof(FileHeader, grid_origin) == 72);
static_assert(offsetof(FileHeader, voxel_size) == 84);
static_assert(offsetof(FileHeader, leaf_count) == 88);
static_assert(offsetof(FileHeader, node_count) == 96);
static_assert(offsetof(FileHeader, header_checksum) == 104);
static_assert(offsetof(FileHeader, reserved) == 112);

// Section table entry: 32 bytes, section_count of them at section_table_offset.
struct SectionEntry {
  std::uint32_t type;      //  0 4  SectionType
  std::uint32_t level;     //  4 4  level for per-level sections, kGlobalLevel otherwise
  std::uint64_t offset;    //  8 8  from the start of the file, multiple of 32
  std::uint64_t size;      // 16 8  bytes of content (padding to 32 not included)
  std::uint64_t checksum;  // 24 8  svo64 of the content bytes
};
static_assert(sizeof(SectionEntry) == 32);
static_assert(offsetof(SectionEntry, level) == 4);
static_assert(offsetof(SectionEntry, offset) == 8);
static_assert(offsetof(SectionEntry, size) == 16);
static_assert(offsetof(SectionEntry, checksum) == 24);

// One record per level in the Levels section: 32 bytes.
struct LevelRecord {
  std::uint64_t node_count;       //  0 8  real nodes of this level
  std::uint64_t redundant_count;  //  8 8  missing child slots = 8*node_count - next level's nodes
                                  //       (0 for the leaf level)
  std::uint32_t level;            // 16 4  equals the record's index
  std::uint32_t reserved[3];      // 20 12 zero
};
static_assert(sizeof(LevelRecord) == 32);
static_assert(offsetof(LevelRecord, redundant_count) == 8);
static_assert(offsetof(LevelRecord, level) == 16);

// Directions section: this 16-byte header, then slots * per_slot entries of 4 floats
// {dx, dy, dz, 0}: entry [slot * per_slot + index] is the object-space offset, in units of the
// child cell size, from a redundant node in child slot `slot` toward the neighbour that absorbs
// it. Components are -1, 0 or +1.
struct DirectionTableHeader {
  std::uint32_t slots;     // 0 4  kDirectionSlots
  std::uint32_t per_slot;  // 4 4  kDirectionsPerSlot
  std::uint32_t reserved[2];  // 8 8 zero
};
static_assert(sizeof(DirectionTableHeader) == 16);

}  // namespace svo::format
