// import_internal.h (private to libsvo): the pieces shared by the importers.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "svo/bake/error.h"
#include "svo/bake/progress.h"
#include "svo/bake/scene.h"

namespace svo::bake::detail {

// Maps sub-stage progress into [begin, end] of the import stage and turns a false poll() into a
// Cancelled error. A null Progress never cancels.
class ImportProgress {
 public:
  ImportProgress(Progress* p, std::string file) : p_(p), file_(std::move(file)) {}
  // fraction in [0,1] of the current sub-range; returns false when cancelled.
  bool poll(double fraction);
  void setRange(double begin, double end) { begin_ = begin; end_ = end; }
  Error cancelled() const;
  Progress* raw() const { return p_; }

 private:
  Progress* p_;
  std::string file_;
  double begin_ = 0.0;
  double end_ = 1.0;
};

// Reads a whole file. IoError (naming the file) when it cannot be opened or read.
Error readWholeFile(const std::string& path, std::vector<std::uint8_t>* bytes);

// The importers fill `scene` with raw parts (positions may be anything); finalizeScene() then
// checks every value, drops degenerate triangles, compacts vertices and computes stats/bounds.
Error importOpenMesh(const std::string& path, Scene* scene, ImportProgress* progress);
Error importGltf(const std::string& path, bool binary, Scene* scene, ImportProgress* progress);
Error finalizeScene(const std::string& path, Scene* scene, ImportProgress* progress);

// Decodes an encoded image (PNG, JPEG, ... anything OpenImageIO reads) into out->rgba
// (RGBA8, values as stored, i.e. sRGB for colour textures; grey and grey+alpha are expanded).
// `name_hint` (a file name or "x.png" built from a MIME type) chooses the decoder; the content
// is also sniffed. `reason` is empty on success; `too_large` says the image decoded as larger
// than kImportMaxTextureSize (an over-budget image, not a malformed one).
struct ImageResult {
  std::string reason;
  bool too_large = false;
};
ImageResult decodeImageMemory(const std::uint8_t* data, std::size_t size, const std::string& name_hint,
                              Texture* out);
ImageResult decodeImageFile(const std::string& path, Texture* out);

float srgbToLinear(float v);
std::string lowerExtension(const std::string& path);  // ".obj", "" when none

}  // namespace svo::bake::detail
