// The reader: quick validation on parse (bounded work), full validation in one linear pass, and
// the memory-mapped file. Every read of untrusted bytes is preceded by a bounds check.
#include "svo/format/format.h"
#include "format_internal.h"
#include "svo/format/slab.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

namespace svo::format {
namespace detail {

void decodeHeader(const std::uint8_t* p, FileHeader* h) {
  std::memcpy(h->magic, p, 8);
  h->version_major = load16(p + 8);
  h->version_minor = load16(p + 10);
  h->header_size = load32(p + 12);
  h->file_size = load64(p + 16);
  h->flags = load32(p + 24);
  h->resolution = load32(p + 28);
  h->level_count = load32(p + 32);
  h->section_count = load32(p + 36);
  h->section_table_offset = load64(p + 40);
  for (int a = 0; a < 3; ++a) {
    h->bounds_min[a] = loadF32(p + 48 + 4 * a);
    h->bounds_max[a] = loadF32(p + 60 + 4 * a);
    h->grid_origin[a] = loadF32(p + 72 + 4 * a);
  }
  h->voxel_size = loadF32(p + 84);
  h->leaf_count = load64(p + 88);
  h->node_count = load64(p + 96);
  h->header_checksum = load64(p + 104);
  std::memcpy(h->reserved, p + 112, 16);
}

void decodeSection(const std::uint8_t* p, SectionEntry* e) {
  e->type = load32(p);
  e->level = load32(p + 4);
  e->offset = load64(p + 8);
  e->size = load64(p + 16);
  e->checksum = load64(p + 24);
}

}  // namespace detail

namespace {
using namespace detail;

Error fail(Status s, std::string m) { return Error{s, std::move(m)}; }

const char* typeName(std::uint32_t t) {
  switch (static_cast<SectionType>(t)) {
    case SectionType::Levels: return "levels";
    case SectionType::Directions: return "directions";
    case SectionType::Metadata: return "metadata";
    case SectionType::Masks: return "masks";
    case SectionType::Ranks: return "ranks";
    case SectionType::Colors: return "colors";
    case SectionType::Normals: return "normals";
    case SectionType::Fade: return "fade";
    case SectionType::Shape: return "shape";
  }
  return "unknown";
}

std::string sectionLabel(const SectionEntry& e) {
  std::string s = std::string(typeName(e.type)) + " section";
  if (e.level != kGlobalLevel) s += " of level " + std::to_string(e.level);
  return s;
}

bool finite3(const float v[3]) { return std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]); }

bool allZero(const std::uint8_t* p, std::uint64_t n) {
  for (std::uint64_t i = 0; i < n; ++i)
    if (p[i] != 0) return false;
  return true;
}
Error checkDirections(const std::uint8_t* table);
Error checkStructure(const LevelView& lv, std::uint64_t next_nodes);
}  // namespace

std::uint64_t LevelView::childrenBefore(std::uint64_t i) const {
  const std::uint64_t block = i / kRankBlock;
  const unsigned within = static_cast<unsigned>(i % kRankBlock);
  std::uint64_t r = load32(ranks + 4 * block);
  if (within != 0) {
    const std::uint64_t word = load64(masks + kRankBlock * block);
    r += static_cast<std::uint64_t>(popcount64(word & ((std::uint64_t{1} << (8 * within)) - 1)));
  }
  return r;
}

std::uint64_t LevelView::childIndex(std::uint64_t i, unsigned slot) const {
  return childrenBefore(i) + static_cast<std::uint64_t>(popcount8(static_cast<std::uint8_t>(masks[i] & ((1u << slot) - 1u))));
}

std::uint8_t LevelView::fadeIndex(std::uint64_t i, unsigned slot) const {
  if (fade == nullptr) return maskFadeIndex(masks[i], slot);
  const std::uint64_t k = 8 * i - childrenBefore(i) +
                          static_cast<std::uint64_t>(popcount8(static_cast<std::uint8_t>(~masks[i] & ((1u << slot) - 1u))));
  return static_cast<std::uint8_t>((fade[k / 2] >> (4 * (k & 1))) & 0x0F);
}

const float* View::direction(unsigned slot, unsigned index) const {
  // The table was checked to hold slots * per_slot entries; floats are read in place only on
  // little-endian hosts with 4-byte alignment (the section is 32-byte aligned in the file, and
  // the buffer is expected to be at least 4-byte aligned; mmap and std::vector both are).
  return reinterpret_cast<const float*>(directions_ + sizeof(DirectionTableHeader) +
                                        16u * (slot * dir_per_slot_ + index));
}

std::string_view View::metadata() const {
  return {reinterpret_cast<const char*>(metadata_.data), static_cast<std::size_t>(metadata_.size)};
}

namespace {
// parse()'s source of the global sections: the whole file is in memory.
struct InPlace final : View::GlobalFetch {
  const std::uint8_t* data = nullptr;
  Error read(std::uint64_t offset, std::uint64_t, const std::uint8_t** bytes) override {
    *bytes = data + offset;
    return {};
  }
};
}  // namespace

Error View::parse(const std::uint8_t* data, std::size_t size, View* out) {
  InPlace whole;
  whole.data = data;
  return parseImpl(data, size, size, whole, true, out);
}

Error View::parseHead(const std::uint8_t* head, std::size_t head_size, GlobalFetch& fetch, View* out) {
  *out = View();
  if (head == nullptr || head_size < sizeof(FileHeader))
    return fail(Status::Truncated, "file of " + std::to_string(head_size) + " bytes is shorter than the 128-byte header");
  return parseImpl(head, head_size, load64(head + 16), fetch, false, out);
}

// A global section through `fetch` (the in-memory parse: in place, unchecked here); streamed,
// with its checksum and the zero gap after it, which full validation would check.
Error View::readGlobal(GlobalFetch& fetch, const SectionEntry& e, const std::uint8_t** bytes) const {
  if (data_ != nullptr) return fetch.read(e.offset, e.size, bytes);
  std::uint64_t gapEnd = header_.file_size;
  for (std::size_t s = 0; s + 1 < sections_.size(); ++s)
    if (&sections_[s] == &e) gapEnd = sections_[s + 1].offset;
  if (Error err = fetch.read(e.offset, gapEnd - e.offset, bytes)) return err;
  if (svo64(*bytes, e.size) != e.checksum)
    return fail(Status::ChecksumMismatch, sectionLabel(e) + " checksum mismatch: content corrupted");
  if (!allZero(*bytes + e.size, gapEnd - e.offset - e.size))
    return fail(Status::NonZeroPadding, "padding after the " + sectionLabel(e) + " is not zero");
  return {};
}

// `data` holds [0, avail) of a file of `size` bytes; with `resident` it is the whole file
// (avail == size) and the levels point into it.
Error View::parseImpl(const std::uint8_t* data, std::size_t avail, std::uint64_t size, GlobalFetch& fetch,
                      bool resident, View* out) {
  *out = View();
  if (data == nullptr || size < sizeof(FileHeader) || avail < sizeof(FileHeader))
    return fail(Status::Truncated, "file of " + std::to_string(size) + " bytes is shorter than the 128-byte header");
  if (std::memcmp(data, kMagic, 8) != 0)
    return fail(Status::BadMagic, "invalid magic number: not a .svo file (or mangled by a text-mode transfer)");
  FileHeader h;
  decodeHeader(data, &h);
  if (h.version_major != kVersionMajor)
    return fail(Status::UnsupportedVersion,
                "written by format " + std::to_string(h.version_major) + "." + std::to_string(h.version_minor) +
                    ", this reader reads " + std::to_string(kVersionMajor) + ".x: re-bake the file with this svo-bake or upgrade the reader");
  if (h.header_size != sizeof(FileHeader))
    return fail(Status::BadHeader, "header size " + std::to_string(h.header_size) + " is not 128");
  if (h.file_size < size)
    return fail(Status::SizeMismatch, std::to_string(size - h.file_size) + " trailing bytes after the " +
                                          std::to_string(h.file_size) + " bytes the header declares");
  if (h.file_size > size)
    return fail(Status::Truncated, "file is truncated: " + std::to_string(size) + " of " +
                                       std::to_string(h.file_size) + " declared bytes present");
  if (h.file_size % kAlignment != 0) return fail(Status::BadHeader, "file size is not a multiple of 32");
  if (h.section_table_offset != sizeof(FileHeader))
    return fail(Status::BadHeader, "section table does not follow the header");
  if (h.section_count == 0 || h.section_count > kMaxSections)
    return fail(Status::BadHeader, "section count " + std::to_string(h.section_count) + " out of range");
  const std::uint64_t tableEnd = sizeof(FileHeader) + std::uint64_t{sizeof(SectionEntry)} * h.section_count;
  if (tableEnd > size) return fail(Status::Truncated, "section table runs past the end of the file");
  if (tableEnd > avail) return fail(Status::Truncated, "section table runs past the bytes read");
  {
    std::vector<std::uint8_t> head(data, data + tableEnd);
    store64(head.data() + 104, 0);
    if (svo64(head.data(), head.size()) != h.header_checksum)
      return fail(Status::ChecksumMismatch, "header checksum mismatch: header or section table corrupted");
  }
  if ((h.flags & ~kKnownFlags) != 0) return fail(Status::BadHeader, "unknown header flags");
  if (h.level_count == 0 || h.level_count > kMaxLevels)
    return fail(Status::BadHeader, "level count " + std::to_string(h.level_count) + " out of range 1..17");
  if (h.resolution != (1u << (h.level_count - 1)))
    return fail(Status::BadHeader, "resolution " + std::to_string(h.resolution) + " does not match " +
                                       std::to_string(h.level_count) + " levels");
  if (!finite3(h.bounds_min) || !finite3(h.bounds_max) || !finite3(h.grid_origin) || !std::isfinite(h.voxel_size) ||
      !(h.voxel_size > 0.0f))
    return fail(Status::BadHeader, "bounds, grid origin or voxel size not finite and positive");
  if (!allZero(h.reserved, sizeof(h.reserved))) return fail(Status::NonZeroPadding, "reserved header bytes are not zero");

  View v;
  v.data_ = resident ? data : nullptr;
  v.size_ = static_cast<std::size_t>(size);
  v.header_ = h;
  v.sections_.resize(h.section_count);
  // Which section of each kind was seen: [type][level], -1 when none.
  const SectionEntry* levelsSec = nullptr;
  const SectionEntry* dirSec = nullptr;
  const SectionEntry* metaSec = nullptr;
  const SectionEntry* perLevel[6][kMaxLevels] = {};  // [type - Masks][level]
  std::uint64_t prevEnd = pad32(tableEnd);
  for (std::uint32_t s = 0; s < h.section_count; ++s) {
    SectionEntry& e = v.sections_[s];
    decodeSection(data + sizeof(FileHeader) + sizeof(SectionEntry) * s, &e);
    const std::string what = "section " + std::to_string(s) + " (" + sectionLabel(e) + ")";
    if (e.offset % kAlignment != 0) return fail(Status::BadSectionTable, what + " is misaligned");
    if (e.offset < prevEnd) return fail(Status::BadSectionTable, what + " overlaps or precedes the previous section");
    if (e.size > h.file_size || e.offset > h.file_size - pad32(e.size) || pad32(e.size) < e.size)
      return fail(Status::BadSectionTable, what + " runs past the end of the file");
    prevEnd = e.offset + pad32(e.size);
    const auto type = static_cast<SectionType>(e.type);
    const SectionEntry** slot = nullptr;
    switch (type) {
      case SectionType::Levels: slot = &levelsSec; break;
      case SectionType::Directions: slot = &dirSec; break;
      case SectionType::Metadata: slot = &metaSec; break;
      case SectionType::Masks:
      case SectionType::Ranks:
      case SectionType::Colors:
      case SectionType::Normals:
      case SectionType::Fade:
      case SectionType::Shape:
        if (e.level >= h.level_count) return fail(Status::BadSectionTable, what + " names a level past the last");
        slot = &perLevel[e.type - static_cast<std::uint32_t>(SectionType::Masks)][e.level];
        break;
      default:
        return fail(Status::BadSectionTable, what + " has unknown type " + std::to_string(e.type));
    }
    if ((type == SectionType::Levels || type == SectionType::Directions || type == SectionType::Metadata) &&
        e.level != kGlobalLevel)
      return fail(Status::BadSectionTable, what + " is global but names a level");
    if (*slot != nullptr) return fail(Status::BadSectionTable, what + " appears twice");
    *slot = &e;
  }
  if (!levelsSec) return fail(Status::BadSectionTable, "levels section missing");
  if (!dirSec) return fail(Status::BadSectionTable, "directions section missing");
  if (!metaSec) return fail(Status::BadSectionTable, "metadata section missing");
  if (levelsSec->size != 32ull * h.level_count)
    return fail(Status::BadSectionTable, "levels section size does not match the level count");
  if (!resident) {
    // The gap between the section table and the first section (full validation's first check).
    const std::uint64_t first = v.sections_.front().offset;
    const std::uint8_t* gap = nullptr;
    if (first > tableEnd) {
      if (Error e = fetch.read(tableEnd, first - tableEnd, &gap)) return e;
      if (!allZero(gap, first - tableEnd))
        return fail(Status::NonZeroPadding, "padding before the " + sectionLabel(v.sections_.front()) + " is not zero");
    }
  }
  const std::uint8_t* records = nullptr;
  if (Error e = v.readGlobal(fetch, *levelsSec, &records)) return e;

  std::uint64_t total = 0;
  std::uint64_t prevCount = 0;
  // From 1.2 on no level stores fade indices; before, every level above the leaves does.
  const bool fadeFromMasks = h.version_minor >= kVersionMinorFadeFromMasks;
  for (std::uint32_t l = 0; l < h.level_count; ++l) {
    const std::uint8_t* r = records + 32ull * l;
    LevelView& lv = v.levels_[l];
    lv.level = l;
    lv.node_count = load64(r);
    lv.redundant_count = load64(r + 8);
    const std::string at = "level " + std::to_string(l) + ": ";
    if (load32(r + 16) != l) return fail(Status::BadLevelData, at + "record names another level");
    if (!allZero(r + 20, 12)) return fail(Status::NonZeroPadding, at + "reserved bytes of the level record are not zero");
    if (lv.node_count == 0) return fail(Status::BadLevelData, at + "node count 0 out of range");
    const std::string limit = nodeLimitError(l, lv.node_count, total);
    if (!limit.empty()) return fail(Status::BadLevelData, limit);
    if (l == 0 && lv.node_count != 1) return fail(Status::BadLevelData, at + "the root level must hold one node");
    if (l > 0 && (lv.node_count < prevCount || lv.node_count > 8 * prevCount))
      return fail(Status::BadLevelData, at + "node count inconsistent with the level above");
    if (l > 0) {
      LevelView& up = v.levels_[l - 1];
      if (up.redundant_count != 8 * up.node_count - lv.node_count)
        return fail(Status::BadLevelData, "level " + std::to_string(l - 1) + ": redundant count does not equal 8 x nodes - next level's nodes");
    }
    const bool leaf = l + 1 == h.level_count;
    if (leaf && lv.redundant_count != 0) return fail(Status::BadLevelData, at + "leaf level has redundant nodes");
    prevCount = lv.node_count;
    total += lv.node_count;

    auto need = [&](int kind, std::uint64_t bytes, const std::uint8_t** ptr) -> Error {
      const SectionEntry* e = perLevel[kind][l];
      const char* names[6] = {"masks", "ranks", "colors", "normals", "fade", "shape"};
      if (e == nullptr) return fail(Status::BadSectionTable, at + names[kind] + " section missing");
      if (e->size != bytes)
        return fail(Status::BadSectionTable, at + names[kind] + " section holds " + std::to_string(e->size) +
                                                 " bytes, " + std::to_string(bytes) + " expected");
      *ptr = resident ? data + e->offset : nullptr;
      return {};
    };
    if (!leaf) {
      if (Error e = need(0, masksBytes(lv.node_count), &lv.masks)) return e;
      if (Error e = need(1, ranksBytes(lv.node_count), &lv.ranks)) return e;
      if (!fadeFromMasks) {
        if (Error e = need(4, fadeBytes(lv.redundant_count), &lv.fade)) return e;
      } else if (perLevel[4][l] != nullptr) {
        return fail(Status::BadSectionTable, at + "has a fade section, which a version 1." + std::to_string(h.version_minor) +
                                                 " file must not have (its fade indices follow from the masks)");
      }
    } else {
      for (int kind : {0, 1, 4})
        if (perLevel[kind][l] != nullptr) return fail(Status::BadSectionTable, at + "leaf level has a masks, ranks or fade section");
    }
    if (Error e = need(2, colorsBytes(lv.node_count), &lv.colors)) return e;
    if (Error e = need(3, normalsBytes(lv.node_count), &lv.normals)) return e;
  }
  // Shape sections (1.1): on every level or none, and none in a 1.0 file.
  {
    std::uint32_t shaped = 0;
    for (std::uint32_t l = 0; l < h.level_count; ++l) shaped += perLevel[5][l] != nullptr ? 1u : 0u;
    if (shaped != 0 && h.version_minor == 0)
      return fail(Status::BadSectionTable, "a version 1.0 file has no shape sections, this one has " + std::to_string(shaped));
    if (shaped != 0 && shaped != h.level_count)
      return fail(Status::BadSectionTable, "shape sections on " + std::to_string(shaped) + " of " +
                                               std::to_string(h.level_count) + " levels (every level or none)");
    for (std::uint32_t l = 0; shaped != 0 && l < h.level_count; ++l) {
      const SectionEntry* e = perLevel[5][l];
      if (e->size != shapeBytes(v.levels_[l].node_count))
        return fail(Status::BadSectionTable, "level " + std::to_string(l) + ": shape section holds " + std::to_string(e->size) +
                                                 " bytes, " + std::to_string(shapeBytes(v.levels_[l].node_count)) + " expected");
      v.levels_[l].slabs = resident ? data + e->offset : nullptr;
    }
  }
  if (total != h.node_count) return fail(Status::BadHeader, "header node count does not match the levels");
  {
    std::uint64_t counts[kMaxLevels];
    for (std::uint32_t l = 0; l < h.level_count; ++l) counts[l] = v.levels_[l].node_count;
    v.node_ids_ = NodeIds(counts, h.level_count);
  }
  if (v.levels_[h.level_count - 1].node_count != h.leaf_count)
    return fail(Status::BadHeader, "header leaf count does not match the leaf level");

  if (dirSec->size < sizeof(DirectionTableHeader)) return fail(Status::BadSectionTable, "directions section too small");
  const std::uint8_t* dp = nullptr;
  if (Error e = v.readGlobal(fetch, *dirSec, &dp)) return e;
  if (load32(dp) != kDirectionSlots || load32(dp + 4) != kDirectionsPerSlot)
    return fail(Status::BadLevelData, "direction table is not 8 slots x 15 directions");
  if (dirSec->size != directionsBytes()) return fail(Status::BadSectionTable, "directions section size wrong");
  if (reinterpret_cast<std::uintptr_t>(dp) % 4 != 0)
    return fail(Status::BadHeader, "buffer is not 4-byte aligned");
  if (!resident)
    if (Error e = checkDirections(dp)) return e;
  v.directions_ = dp;
  v.dir_per_slot_ = kDirectionsPerSlot;
  const std::uint8_t* meta = nullptr;
  if (Error e = v.readGlobal(fetch, *metaSec, &meta)) {
    // A streamed file cut short loses its metadata (the last section) first; it is not needed to
    // draw, and the truncation is reported by the level it cuts (parseHead).
    if (resident || e.status != Status::Truncated) return e;
    meta = nullptr;
  }
  v.metadata_ = {meta, meta ? metaSec->size : 0};
  *out = std::move(v);
  return {};
}

namespace {
// Full validation of the direction table (its dimensions were checked by the quick one).
Error checkDirections(const std::uint8_t* table) {
  const std::uint8_t* dp = table + sizeof(DirectionTableHeader);
  if (!allZero(table + 8, 8)) return fail(Status::NonZeroPadding, "direction table reserved bytes are not zero");
  for (std::uint32_t k = 0; k < kDirectionSlots * kDirectionsPerSlot; ++k) {
    for (int c = 0; c < 4; ++c) {
      const float f = loadF32(dp + 16 * k + 4 * c);
      if (!(f == -1.0f || f == 0.0f || f == 1.0f) || (c == 3 && f != 0.0f))
        return fail(Status::BadLevelData, "direction table entry " + std::to_string(k) + " is not an offset of -1, 0 or +1 components");
    }
  }
  return {};
}

// Full validation's per-level structure checks (FORMAT.md "Validation"), on level `lv` whose
// next level holds `next_nodes` nodes (unused for the leaf level): masks, ranks, the children
// they name, stored fade indices (1.0/1.1) and their padding nibble, canonical shape bytes.
Error checkStructure(const LevelView& lv, std::uint64_t next_nodes) {
  const std::string at = "level " + std::to_string(lv.level) + ": ";
  if (lv.masks != nullptr) {
    std::uint64_t children = 0;
    for (std::uint64_t i = 0; i < lv.node_count; ++i) {
      if (i % kRankBlock == 0 && load32(lv.ranks + 4 * (i / kRankBlock)) != children)
        return fail(Status::BadLevelData, at + "rank of block " + std::to_string(i / kRankBlock) + " does not match the masks");
      if (lv.masks[i] == 0) return fail(Status::BadLevelData, at + "node " + std::to_string(i) + " has an empty child mask");
      children += static_cast<std::uint64_t>(popcount8(lv.masks[i]));
    }
    if (children != next_nodes)
      return fail(Status::BadLevelData, at + "child masks name " + std::to_string(children) + " children, level " +
                                            std::to_string(lv.level + 1) + " holds " + std::to_string(next_nodes));
    for (std::uint64_t k = 0; lv.fade != nullptr && k < lv.redundant_count; ++k) {
      const unsigned f = (lv.fade[k / 2] >> (4 * (k & 1))) & 0x0Fu;
      if (f >= kDirectionsPerSlot)
        return fail(Status::BadLevelData, at + "fade index " + std::to_string(f) + " of redundant slot " + std::to_string(k) + " is outside the direction table");
    }
    if (lv.fade != nullptr && lv.redundant_count % 2 == 1 && (lv.fade[lv.redundant_count / 2] >> 4) != 0)
      return fail(Status::NonZeroPadding, at + "unused fade nibble is not zero");
  }
  if (lv.slabs != nullptr) {
    for (std::uint64_t i = 0; i < lv.node_count; ++i)
      if (!isCanonicalSlab(lv.slabs[i]))
        return fail(Status::BadLevelData, at + "slab byte " + std::to_string(lv.slabs[i]) + " of node " +
                                              std::to_string(i) + " is not canonical (whole cube, hq = 7, with a non-zero offset)");
  }
  return {};
}
}  // namespace

Error View::validateFull() const {
  const FileHeader& h = header_;
  // Checksums and zero padding, in file order.
  std::uint64_t cursor = sizeof(FileHeader) + std::uint64_t{sizeof(SectionEntry)} * h.section_count;
  for (const SectionEntry& e : sections_) {
    if (!allZero(data_ + cursor, e.offset - cursor))
      return fail(Status::NonZeroPadding, "padding before the " + sectionLabel(e) + " is not zero");
    if (svo64(data_ + e.offset, e.size) != e.checksum)
      return fail(Status::ChecksumMismatch, sectionLabel(e) + " checksum mismatch: content corrupted");
    cursor = e.offset + e.size;
  }
  if (!allZero(data_ + cursor, h.file_size - cursor))
    return fail(Status::NonZeroPadding, "padding at the end of the file is not zero");

  if (Error e = checkDirections(directions_)) return e;

  for (std::uint32_t l = 0; l < h.level_count; ++l)
    if (Error e = checkStructure(levels_[l], l + 1 < h.level_count ? levels_[l + 1].node_count : 0)) return e;
  return {};
}

// ---- One level at a time --------------------------------------------------------------------------

void View::levelRange(std::uint32_t l, std::uint64_t* offset, std::uint64_t* size) const {
  std::uint64_t first = header_.file_size, end = 0;
  for (std::size_t s = 0; s < sections_.size(); ++s) {
    if (sections_[s].level != l) continue;
    first = std::min(first, sections_[s].offset);
    end = s + 1 < sections_.size() ? sections_[s + 1].offset : header_.file_size;
  }
  *offset = first;
  *size = end > first ? end - first : 0;
}

Error View::checkLevel(std::uint32_t l, const std::uint8_t* bytes, std::uint64_t size, LevelView* out) const {
  const std::string at = "level " + std::to_string(l) + ": ";
  if (l >= header_.level_count) return fail(Status::InvalidArgument, at + "no such level");
  std::uint64_t base = 0, span = 0;
  levelRange(l, &base, &span);
  if (size != span)
    return fail(Status::Truncated, at + std::to_string(size) + " of the level's " + std::to_string(span) + " bytes read");
  LevelView lv;  // the counts only: setLevel may be writing the pointers of another level
  lv.level = l;
  lv.node_count = levels_[l].node_count;
  lv.redundant_count = levels_[l].redundant_count;
  // Sections are ordered and inside the file (parseHead), so each one of level l and the gap
  // after it lie inside [base, base + span).
  for (std::size_t s = 0; s < sections_.size(); ++s) {
    const SectionEntry& e = sections_[s];
    if (e.level != l) continue;
    const std::uint8_t* p = bytes + (e.offset - base);
    if (svo64(p, e.size) != e.checksum)
      return fail(Status::ChecksumMismatch, sectionLabel(e) + " checksum mismatch: content corrupted");
    const std::uint64_t gapEnd = s + 1 < sections_.size() ? sections_[s + 1].offset : header_.file_size;
    if (!allZero(p + e.size, gapEnd - e.offset - e.size))
      return fail(Status::NonZeroPadding, "padding after the " + sectionLabel(e) + " is not zero");
    switch (static_cast<SectionType>(e.type)) {
      case SectionType::Masks: lv.masks = p; break;
      case SectionType::Ranks: lv.ranks = p; break;
      case SectionType::Colors: lv.colors = p; break;
      case SectionType::Normals: lv.normals = p; break;
      case SectionType::Fade: lv.fade = p; break;
      case SectionType::Shape: lv.slabs = p; break;
      default: break;  // parseHead admits only per-level types with a level
    }
  }
  const bool leaf = l + 1 == header_.level_count;
  if (Error e = checkStructure(lv, leaf ? 0 : levels_[l + 1].node_count)) return e;
  *out = lv;
  return {};
}

void View::setLevel(std::uint32_t l, const LevelView& in) {
  LevelView& lv = levels_[l];
  lv.masks = in.masks;
  lv.ranks = in.ranks;
  lv.colors = in.colors;
  lv.normals = in.normals;
  lv.fade = in.fade;
  lv.slabs = in.slabs;
}

void View::clearLevel(std::uint32_t l) {
  LevelView& lv = levels_[l];
  lv.masks = lv.ranks = lv.colors = lv.normals = lv.fade = lv.slabs = nullptr;
}

// ---- MappedFile ---------------------------------------------------------------------------------

MappedFile::~MappedFile() { reset(); }

MappedFile::MappedFile(MappedFile&& o) noexcept { *this = std::move(o); }

MappedFile& MappedFile::operator=(MappedFile&& o) noexcept {
  if (this != &o) {
    reset();
    map_ = o.map_;
    map_size_ = o.map_size_;
    path_ = std::move(o.path_);
    view_ = std::move(o.view_);
    o.map_ = nullptr;
    o.map_size_ = 0;
    o.view_ = View();
  }
  return *this;
}

void MappedFile::reset() {
  if (map_ != nullptr) munmap(map_, map_size_);
  map_ = nullptr;
  map_size_ = 0;
  view_ = View();
}

Error MappedFile::open(const std::string& path, MappedFile* out) {
  out->reset();
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    const int err = errno;
    return fail(Status::IoError, path + ": cannot open: " + std::strerror(err));
  }
  struct stat st {};
  if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    close(fd);
    return fail(Status::IoError, path + ": not a regular file");
  }
  const auto size = static_cast<std::size_t>(st.st_size);
  if (size < sizeof(FileHeader)) {
    close(fd);
    return fail(Status::Truncated, path + ": file of " + std::to_string(size) + " bytes is shorter than the 128-byte header");
  }
  void* m = mmap(nullptr, size, PROT_READ, MAP_PRIVATE, fd, 0);
  const int err = errno;
  close(fd);
  if (m == MAP_FAILED) return fail(Status::IoError, path + ": cannot map: " + std::strerror(err));
  MappedFile f;
  f.map_ = m;
  f.map_size_ = size;
  f.path_ = path;
  if (Error e = View::parse(static_cast<const std::uint8_t*>(m), size, &f.view_)) {
    e.message = path + ": " + e.message;
    return e;
  }
  *out = std::move(f);
  return {};
}

// ---- Byte accounting ----------------------------------------------------------------------------

ByteBreakdown byteBreakdown(const View& view) { return byteBreakdown(view.sections(), view.header().file_size); }

ByteBreakdown byteBreakdown(const std::vector<SectionEntry>& sections, std::uint64_t file_size) {
  ByteBreakdown b;
  b.header = sizeof(FileHeader) + std::uint64_t{sizeof(SectionEntry)} * sections.size();
  std::uint64_t cursor = b.header;
  for (const SectionEntry& e : sections) {
    b.padding += e.offset - cursor;
    cursor = e.offset + e.size;
    switch (static_cast<SectionType>(e.type)) {
      case SectionType::Levels:
      case SectionType::Directions: b.header += e.size; break;
      case SectionType::Metadata: b.metadata += e.size; break;
      case SectionType::Masks:
      case SectionType::Ranks: b.structure += e.size; break;
      case SectionType::Colors:
      case SectionType::Normals: b.attributes += e.size; break;
      case SectionType::Fade: b.directions += e.size; break;
      case SectionType::Shape: b.shape += e.size; break;
    }
  }
  b.padding += file_size - cursor;
  return b;
}

std::uint64_t levelBytes(const View& view, std::uint32_t level) {
  std::uint64_t total = 0;
  for (const SectionEntry& e : view.sections())
    if (e.level == level) total += pad32(e.size);
  return total;
}

}  // namespace svo::format

namespace svo::format {

std::vector<std::array<std::uint32_t, 3>> levelCoordinates(const View& view, std::uint32_t level) {
  std::vector<std::array<std::uint32_t, 3>> cur{{0, 0, 0}};
  for (std::uint32_t l = 0; l < level; ++l) {
    const LevelView& lv = view.level(l);
    std::vector<std::array<std::uint32_t, 3>> next;
    next.reserve(view.level(l + 1).node_count);
    for (std::uint64_t i = 0; i < lv.node_count; ++i) {
      const std::uint8_t m = lv.mask(i);
      for (unsigned s = 0; s < 8; ++s)
        if (m & (1u << s))
          next.push_back({2 * cur[i][0] + (s & 1u), 2 * cur[i][1] + ((s >> 1) & 1u), 2 * cur[i][2] + ((s >> 2) & 1u)});
    }
    cur = std::move(next);
  }
  return cur;
}

float cellSize(const FileHeader& h, std::uint32_t level) {
  return h.voxel_size * static_cast<float>(1u << (h.level_count - 1 - level));
}

std::array<float, 3> cellCenter(const FileHeader& h, std::uint32_t level, const std::array<std::uint32_t, 3>& c) {
  const float size = cellSize(h, level);
  return {h.grid_origin[0] + (static_cast<float>(c[0]) + 0.5f) * size,
          h.grid_origin[1] + (static_cast<float>(c[1]) + 0.5f) * size,
          h.grid_origin[2] + (static_cast<float>(c[2]) + 0.5f) * size};
}

}  // namespace svo::format
