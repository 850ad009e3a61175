// svo/runtime/object.h
// Brief (API): an opened .svo object as the runtime sees it: the zero-copy format view plus the world
// placement of its cells. Nothing is copied out of the file: levels, colours, normals, masks,
// the fade indices of a 1.0/1.1 file (a 1.2 file's follow from the masks) and the direction
// table are read in place from the mapping (or from a caller's buffer), and the object adds only a few hundred bytes of bookkeeping (extraResidentBytes()).
#pragma once

#include "svo/format/format.h"
#include "svo/format/up_axis.h"
#include "svo/runtime/abi.h"
#include "svo/runtime/error.h"
#include "svo/runtime/version.h"

#include <glm/vec3.hpp>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace svo::runtime {

// An axis-aligned box in world units.
struct Bounds {
  glm::vec3 min{0.0f};
  glm::vec3 max{0.0f};
  glm::vec3 center() const { return 0.5f * (min + max); }
  glm::vec3 extent() const { return max - min; }
};

// Read-only after open; safe to share between threads (all accessors are const and the data is
// immutable). Movable, not copyable; moving keeps every pointer handed out valid, because the
// mapping or buffer itself does not move.
class SvoObject {
 public:
  SvoObject() = default;
  SvoObject(SvoObject&&) noexcept = default;
  SvoObject& operator=(SvoObject&&) noexcept = default;
  SvoObject(const SvoObject&) = delete;
  SvoObject& operator=(const SvoObject&) = delete;

  // Maps `path` read-only and runs the format's quick validation (header, section table, sizes:
  // time independent of the payload); with `fullValidation` (the default) also checksums,
  // padding, masks against counts, ranks and stored fade indices (one linear pass over the file).
  // Renderers follow child and fade indices, which only the full validation proves in bounds:
  // pass false only for files this process wrote or has already validated. Code IoError means the
  // file could not be read, InvalidFile that it is not a valid .svo (fromFormat of the format's
  // status; the message is the format's, naming the file). On failure *out is left empty.
  static Error open(const std::string& path, SvoObject* out, bool fullValidation = true);

  // Takes ownership of an in-memory .svo image (e.g. format::serialize output) and validates it
  // the same way; `name` is used in messages.
  static Error fromBytes(std::vector<std::uint8_t> bytes, SvoObject* out, bool fullValidation = true,
                         const std::string& name = "<memory>");

  // Runs the full validation on an already opened object: InvalidFile naming the file, or
  // InvalidArgument on an empty object.
  Error validateFull() const;

  // Every accessor is safe on an empty object (default-constructed, moved from, or left empty by
  // a failed open): no levels, a zero header, empty level views, zero directions, zero bounds.
  bool empty() const { return view_ == nullptr; }
  const format::View& view() const;  // an empty object's view has no levels and no sections
  const format::FileHeader& header() const;
  // The levels that can be drawn: all of the file's for an object opened whole (open,
  // fromBytes); for a streamed one (StreamedObject, streaming.h) the resident prefix 0 ..
  // levelCount() - 1, which grows and shrinks as levels arrive and are evicted. Renderers draw
  // only these; a lambda above finestLevel() is refused by validateOptions.
  std::uint32_t levelCount() const { return view_ ? resident_levels_ : 0; }
  // levelCount() - 1; 0 for an empty object.
  std::uint32_t finestLevel() const { return levelCount() > 0 ? levelCount() - 1 : 0; }
  // The file's levels (header level_count), resident or not; equal to levelCount() for an
  // object opened whole. Cell sizes and the LOD's scale are the file's.
  std::uint32_t fileLevelCount() const { return view_ ? view_->levelCount() : 0; }
  std::uint32_t fileFinestLevel() const { return fileLevelCount() > 0 ? fileLevelCount() - 1 : 0; }
  // True for an object whose levels stream in (StreamedObject::object()).
  bool streamed() const { return streamed_; }
  // Level `l` (< levelCount()); an empty level view beyond it (also for a level of the file
  // that is not resident).
  const format::LevelView& level(std::uint32_t l) const;
  // {dx,dy,dz,0} of fade index `index` (0..14) for child slot `slot` (0..7): the offset, in
  // child-cell units, toward the neighbour that absorbs a redundant node. Read from the file;
  // four zeros for an empty object or an index out of range.
  const float* direction(unsigned slot, unsigned index) const;
  // The ids renderers write for the object's nodes (format::NodeIds: 1 + the nodes of the levels
  // above + index), from the file's level counts: the same for every level of the file whether
  // resident or not, so a streamed object's ids stay as levels arrive. No levels when empty.
  const format::NodeIds& nodeIds() const { return view().nodeIds(); }
  const std::string& name() const { return name_; }
  // The file's voxel shapes (format 1.1 shape section, svo/format/slab.h): true when every level
  // has its slab bytes (false for format 1.0 files and an empty object).
  bool hasSlabs() const;
  // Level `l`'s slab bytes, one per node (format::decodeSlab); nullptr when the file has none or
  // `l` is not a level.
  const std::uint8_t* slabs(std::uint32_t l) const { return level(l).slabs; }

  // Bounds of the source mesh as recorded in the header (world units).
  Bounds bounds() const;
  // The cube the octree spans: grid_origin .. grid_origin + resolution * voxel_size.
  Bounds gridBounds() const;
  // The up axis recorded by svo-bake in the metadata (key "up_axis": from the source format or
  // svo-bake --up-axis; formats/FORMAT.md, "Metadata"); +y when the file records none (files
  // baked before the key existed) or an unknown value. defaultCamera(bounds(), ..., upAxis())
  // is svo-render's default view of the object.
  format::UpAxis upAxis() const;
  // True when the metadata holds a valid "up_axis" (upAxis() is then that value).
  bool upAxisRecorded() const;
  // World size of one cell of `level`: voxel_size * 2^(fileFinestLevel - level).
  float cellSize(std::uint32_t level) const;

  // Bytes of the mapping or owned buffer (the file size; a streamed object's file size, of
  // which StreamedObject::residentBytes() are in memory).
  std::uint64_t fileBytes() const { return view_ ? view_->size() : 0; }
  // Heap and object bytes this object holds beyond the file's bytes (section table copy,
  // bookkeeping). Framebuffers are not part of it.
  std::uint64_t extraResidentBytes() const;

 private:
  friend class StreamedObject;  // builds a streamed object and moves resident_levels_
  // Exactly one of the two holds the data (neither for a streamed object, whose
  // StreamedObject holds the levels' buffers); the View points into it.
  std::unique_ptr<format::MappedFile> mapped_;
  std::unique_ptr<std::vector<std::uint8_t>> bytes_;
  std::unique_ptr<format::View> owned_view_;
  const format::View* view_ = nullptr;
  std::string name_;
  std::uint32_t resident_levels_ = 0;
  bool streamed_ = false;
};

// The scene API's way to open a file (error.h's Error, like Scene, SceneRenderer, SceneLod and
// loadSceneFile): SvoObject::open into a new shared object, ready for Scene::addObject. Code
// IoError when the file cannot be read, InvalidFile when it is not a valid .svo; *out is left
// unchanged on failure.
[[nodiscard]] Error openObject(const std::string& path, std::shared_ptr<const SvoObject>* out,
                               bool fullValidation = true);

}  // namespace svo::runtime
