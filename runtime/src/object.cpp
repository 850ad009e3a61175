// Opening .svo files into SvoObject: mapping or owned bytes plus the format's validating view.
#include "svo/runtime/object.h"

#include <cmath>
#include <utility>

namespace svo::runtime {

// The format's status becomes the runtime's code through fromFormat (IoError stays IoError,
// every validation failure is InvalidFile); the message is the format's.
Error SvoObject::open(const std::string& path, SvoObject* out, bool fullValidation) {
  *out = SvoObject();
  auto mapped = std::make_unique<format::MappedFile>();
  if (format::Error e = format::MappedFile::open(path, mapped.get())) return fromFormat(e);
  if (fullValidation) {
    if (format::Error e = mapped->view().validateFull()) {
      e.message = path + ": " + e.message;
      return fromFormat(e);
    }
  }
  SvoObject o;
  o.view_ = &mapped->view();
  o.resident_levels_ = mapped->view().levelCount();
  o.mapped_ = std::move(mapped);
  o.name_ = path;
  *out = std::move(o);
  return {};
}

Error SvoObject::fromBytes(std::vector<std::uint8_t> bytes, SvoObject* out, bool fullValidation,
                           const std::string& name) {
  *out = SvoObject();
  auto buffer = std::make_unique<std::vector<std::uint8_t>>(std::move(bytes));
  auto view = std::make_unique<format::View>();
  if (format::Error e = format::View::parse(buffer->data(), buffer->size(), view.get())) {
    e.message = name + ": " + e.message;
    return fromFormat(e);
  }
  if (fullValidation) {
    if (format::Error e = view->validateFull()) {
      e.message = name + ": " + e.message;
      return fromFormat(e);
    }
  }
  SvoObject o;
  o.bytes_ = std::move(buffer);
  o.view_ = view.get();
  o.resident_levels_ = view->levelCount();
  o.owned_view_ = std::move(view);
  o.name_ = name;
  *out = std::move(o);
  return {};
}

Error SvoObject::validateFull() const {
  if (!view_) return Error::make(ErrorCode::InvalidArgument, "no object is open");
  format::Error e = view_->validateFull();
  if (e) e.message = name_ + ": " + e.message;
  return fromFormat(e);
}

namespace {
const format::View& emptyView() {
  static const format::View v;
  return v;
}
const format::LevelView& emptyLevel() {
  static const format::LevelView l;
  return l;
}
const format::FileHeader& emptyHeader() {
  static const format::FileHeader h{};
  return h;
}
constexpr float kZeroDirection[4] = {0.0f, 0.0f, 0.0f, 0.0f};
}  // namespace

const format::View& SvoObject::view() const { return view_ ? *view_ : emptyView(); }
const format::FileHeader& SvoObject::header() const { return view_ ? view_->header() : emptyHeader(); }
const format::LevelView& SvoObject::level(std::uint32_t l) const {
  return view_ && l < resident_levels_ ? view_->level(l) : emptyLevel();
}
const float* SvoObject::direction(unsigned slot, unsigned index) const {
  if (!view_ || slot >= format::kDirectionSlots || index >= format::kDirectionsPerSlot) return kZeroDirection;
  return view_->direction(slot, index);
}

bool SvoObject::hasSlabs() const {
  // The quick validation admits shape sections on every level or none, so one says it for all
  // (also for levels of a streamed file that are not resident).
  if (!view_ || view_->levelCount() == 0) return false;
  for (const format::SectionEntry& e : view_->sections())
    if (e.type == static_cast<std::uint32_t>(format::SectionType::Shape)) return true;
  return false;
}

Bounds SvoObject::bounds() const {
  const format::FileHeader& h = header();
  return Bounds{glm::vec3(h.bounds_min[0], h.bounds_min[1], h.bounds_min[2]),
                glm::vec3(h.bounds_max[0], h.bounds_max[1], h.bounds_max[2])};
}

format::UpAxis SvoObject::upAxis() const {
  format::UpAxis a = format::UpAxis::PosY;
  if (view_) format::metadataUpAxis(view_->metadata(), &a);
  return a;
}

bool SvoObject::upAxisRecorded() const {
  format::UpAxis a = format::UpAxis::PosY;
  return view_ && format::metadataUpAxis(view_->metadata(), &a);
}

Bounds SvoObject::gridBounds() const {
  const format::FileHeader& h = header();
  const glm::vec3 o(h.grid_origin[0], h.grid_origin[1], h.grid_origin[2]);
  return Bounds{o, o + glm::vec3(cellSize(0))};
}

float SvoObject::cellSize(std::uint32_t level) const {
  const std::uint32_t up = fileFinestLevel() - level;
  return std::ldexp(header().voxel_size, static_cast<int>(up));
}

std::uint64_t SvoObject::extraResidentBytes() const {
  std::uint64_t bytes = sizeof(SvoObject) + name_.capacity();
  if (view_) {
    bytes += sizeof(format::View) + view_->sections().capacity() * sizeof(format::SectionEntry);
  }
  if (mapped_) bytes += sizeof(format::MappedFile) + mapped_->path().capacity();
  if (bytes_) bytes += sizeof(std::vector<std::uint8_t>);
  return bytes;
}

Error openObject(const std::string& path, std::shared_ptr<const SvoObject>* out, bool fullValidation) {
  if (!out) return Error::make(ErrorCode::InvalidArgument, "openObject needs somewhere to put the object");
  auto obj = std::make_shared<SvoObject>();
  if (Error e = SvoObject::open(path, obj.get(), fullValidation)) return e;
  *out = std::move(obj);
  return {};
}

}  // namespace svo::runtime
