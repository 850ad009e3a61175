// import_gltf.cpp: glTF 2.0 (.gltf, .glb) through tinygltf. tinygltf only parses the JSON and the
// buffers here; every accessor, buffer view, buffer, index and value is checked below before use.
// Images are kept encoded by a custom loader and decoded with OpenImageIO (Debian's tinygltf has
// no stb_image), and only for textures that an imported primitive uses.
#define TINYGLTF_IMPLEMENTATION
#define TINYGLTF_NO_STB_IMAGE
#define TINYGLTF_NO_STB_IMAGE_WRITE
#define TINYGLTF_NO_EXTERNAL_IMAGE
#include <tiny_gltf.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <sstream>

#include "import_internal.h"
#include "svo/bake/import.h"

namespace svo::bake::detail {
namespace {

using Mat4 = std::array<double, 16>;  // column-major, as glTF stores it

constexpr std::uint64_t kMaxAccessorCount = std::uint64_t{1} << 30;

Mat4 identity() { return {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1}; }

Mat4 mul(const Mat4& a, const Mat4& b) {
  Mat4 r{};
  for (int c = 0; c < 4; ++c)
    for (int row = 0; row < 4; ++row) {
      double s = 0;
      for (int k = 0; k < 4; ++k) s += a[k * 4 + row] * b[c * 4 + k];
      r[c * 4 + row] = s;
    }
  return r;
}

// The custom image loader: keeps the encoded bytes of data URIs; images in buffer views are left
// empty and extracted later with bounds checks (tinygltf passes a pointer into the buffer without
// checking the view against the buffer size, so those bytes are never read here).
bool keepEncodedImage(tinygltf::Image* image, const int, std::string*, std::string*, int, int,
                      const unsigned char* bytes, int size, void*) {
  image->as_is = true;
  image->image.clear();
  if (image->bufferView < 0 && bytes != nullptr && size > 0) {
    image->image.assign(bytes, bytes + size);
  }
  return true;
}

std::string trim(std::string s) {
  while (!s.empty() && (s.back() == '\n' || s.back() == '\r' || s.back() == ' ')) s.pop_back();
  for (auto& c : s)
    if (c == '\n') c = ';';
  return s;
}

// URIs of external images may percent-encode characters ("my%20file.png").
std::string percentDecode(const std::string& s) {
  std::string out;
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s[i] == '%' && i + 2 < s.size() && std::isxdigit(static_cast<unsigned char>(s[i + 1])) &&
        std::isxdigit(static_cast<unsigned char>(s[i + 2]))) {
      out.push_back(static_cast<char>(std::stoi(s.substr(i + 1, 2), nullptr, 16)));
      i += 2;
    } else {
      out.push_back(s[i]);
    }
  }
  return out;
}

int componentSize(int ct) {
  switch (ct) {
    case TINYGLTF_COMPONENT_TYPE_BYTE:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return 1;
    case TINYGLTF_COMPONENT_TYPE_SHORT:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: return 2;
    case TINYGLTF_COMPONENT_TYPE_INT:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT:
    case TINYGLTF_COMPONENT_TYPE_FLOAT: return 4;
    default: return 0;
  }
}

const char* componentName(int ct) {
  switch (ct) {
    case TINYGLTF_COMPONENT_TYPE_BYTE: return "BYTE";
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return "UNSIGNED_BYTE";
    case TINYGLTF_COMPONENT_TYPE_SHORT: return "SHORT";
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: return "UNSIGNED_SHORT";
    case TINYGLTF_COMPONENT_TYPE_INT: return "INT";
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: return "UNSIGNED_INT";
    case TINYGLTF_COMPONENT_TYPE_FLOAT: return "FLOAT";
    case TINYGLTF_COMPONENT_TYPE_DOUBLE: return "DOUBLE";
    default: return "unknown";
  }
}

int typeComponents(int type) {
  switch (type) {
    case TINYGLTF_TYPE_SCALAR: return 1;
    case TINYGLTF_TYPE_VEC2: return 2;
    case TINYGLTF_TYPE_VEC3: return 3;
    case TINYGLTF_TYPE_VEC4: return 4;
    default: return 0;  // matrices are never valid for the attributes read here
  }
}

const char* typeName(int type) {
  switch (type) {
    case TINYGLTF_TYPE_SCALAR: return "SCALAR";
    case TINYGLTF_TYPE_VEC2: return "VEC2";
    case TINYGLTF_TYPE_VEC3: return "VEC3";
    case TINYGLTF_TYPE_VEC4: return "VEC4";
    case TINYGLTF_TYPE_MAT2: return "MAT2";
    case TINYGLTF_TYPE_MAT3: return "MAT3";
    case TINYGLTF_TYPE_MAT4: return "MAT4";
    default: return "unknown";
  }
}

double readComponent(const std::uint8_t* p, int ct, bool normalized) {
  switch (ct) {
    case TINYGLTF_COMPONENT_TYPE_FLOAT: {
      float f;
      std::memcpy(&f, p, 4);
      return f;
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return normalized ? p[0] / 255.0 : p[0];
    case TINYGLTF_COMPONENT_TYPE_BYTE: {
      const auto v = static_cast<std::int8_t>(p[0]);
      return normalized ? std::max(v / 127.0, -1.0) : v;
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
      std::uint16_t v;
      std::memcpy(&v, p, 2);
      return normalized ? v / 65535.0 : v;
    }
    case TINYGLTF_COMPONENT_TYPE_SHORT: {
      std::int16_t v;
      std::memcpy(&v, p, 2);
      return normalized ? std::max(v / 32767.0, -1.0) : v;
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: {
      std::uint32_t v;
      std::memcpy(&v, p, 4);
      return v;
    }
    case TINYGLTF_COMPONENT_TYPE_INT: {
      std::int32_t v;
      std::memcpy(&v, p, 4);
      return v;
    }
    default: return 0.0;
  }
}

std::string meshLabel(const tinygltf::Model& m, int mesh) {
  const std::string& n = m.meshes[static_cast<std::size_t>(mesh)].name;
  return n.empty() ? "mesh #" + std::to_string(mesh) : "mesh '" + printable(n, 60) + "'";
}

std::string nodeLabel(const tinygltf::Model& m, int node) {
  const std::string& n = m.nodes[static_cast<std::size_t>(node)].name;
  return n.empty() ? "node #" + std::to_string(node) : "node '" + printable(n, 60) + "'";
}

struct AttributeSpec {
  const char* what;                     // "POSITION", "indices", ...
  std::vector<int> types;               // allowed TINYGLTF_TYPE_*
  std::vector<int> component_types;     // allowed TINYGLTF_COMPONENT_TYPE_*
  bool integer_normalized = false;      // integer components are read as normalized
};

class GltfImporter {
 public:
  GltfImporter(const std::string& path, const tinygltf::Model& model, Scene* scene,
               ImportProgress* progress)
      : path_(path),
        base_dir_(std::filesystem::path(path).parent_path().string()),
        m_(model),
        scene_(scene),
        progress_(progress),
        material_map_(model.materials.size(), -2),
        texture_map_(model.textures.size(), -2) {}

  Error run();
  // One mesh use: the node that places it and its composed world matrix.
  struct NodeMesh {
    int mesh;
    int node;
    Mat4 world;
  };
  // Walks the default scene (depth first, children in order), checking the hierarchy, and lists
  // every node that has a mesh, in traversal order.
  Error collect(std::vector<NodeMesh>* out);
  // Imports every primitive of `mesh` placed by `world`; `done`/`total` count primitives for
  // the progress.
  Error importMesh(int mesh, const Mat4& world, std::size_t* done, std::size_t total);

 private:
  Error fail(const std::string& where, const std::string& reason) const {
    return Error::make(ErrorCode::InvalidInput, path_ + ": " + where + ": " + reason);
  }
  void warn(const std::string& where, const std::string& reason) {
    scene_->warnings.push_back(path_ + ": " + where + ": " + reason);
  }

  Error localMatrix(int node, Mat4* out) const;
  Error importPrimitive(int mesh, int prim, const Mat4& world);
  Error readAccessor(int index, const std::string& where, const AttributeSpec& spec,
                     std::vector<double>* out, int* ncomp, std::size_t* count);
  Error viewBytes(int view_index, std::uint64_t byte_offset, std::uint64_t count,
                  std::uint64_t elem_size, bool allow_stride, const std::string& where,
                  const std::uint8_t** data, std::uint64_t* stride);
  Error material(int gltf_material, const std::string& where, int* scene_index, int* texcoord);
  Error texture(int gltf_texture, const std::string& where, int* slot_out);

  const std::string& path_;
  std::string base_dir_;
  const tinygltf::Model& m_;
  Scene* scene_;
  ImportProgress* progress_;
  std::vector<int> material_map_;  // glTF material -> Scene material, -2 not yet made
  std::vector<int> texture_map_;   // glTF texture -> Scene texture, -1 failed, -2 not yet made
  std::vector<char> textured_material_;  // by Scene material: uses its texture
  std::uint64_t triangles_ = 0;
};

Error GltfImporter::viewBytes(int view_index, std::uint64_t byte_offset, std::uint64_t count,
                              std::uint64_t elem_size, bool allow_stride, const std::string& where,
                              const std::uint8_t** data, std::uint64_t* stride) {
  if (view_index < 0 || static_cast<std::size_t>(view_index) >= m_.bufferViews.size()) {
    return fail(where, "bufferView " + std::to_string(view_index) + " does not exist (" +
                           std::to_string(m_.bufferViews.size()) + " buffer views)");
  }
  const tinygltf::BufferView& bv = m_.bufferViews[static_cast<std::size_t>(view_index)];
  const std::string vw = "bufferView " + std::to_string(view_index);
  if (bv.buffer < 0 || static_cast<std::size_t>(bv.buffer) >= m_.buffers.size()) {
    return fail(where, vw + " refers to buffer " + std::to_string(bv.buffer) + ", which does not exist");
  }
  const std::vector<unsigned char>& buf = m_.buffers[static_cast<std::size_t>(bv.buffer)].data;
  if (bv.byteOffset > buf.size() || bv.byteLength > buf.size() - bv.byteOffset) {
    return fail(where, vw + " (offset " + std::to_string(bv.byteOffset) + ", length " +
                           std::to_string(bv.byteLength) + ") exceeds buffer " +
                           std::to_string(bv.buffer) + " (" + std::to_string(buf.size()) + " bytes)");
  }
  std::uint64_t s = elem_size;
  if (allow_stride && bv.byteStride != 0) {
    if (bv.byteStride < 4 || bv.byteStride > 252 || bv.byteStride % 4 != 0) {
      return fail(where, vw + " byteStride " + std::to_string(bv.byteStride) +
                             " is invalid (must be a multiple of 4 in [4, 252])");
    }
    if (bv.byteStride < elem_size) {
      return fail(where, vw + " byteStride " + std::to_string(bv.byteStride) +
                             " is smaller than the element size " + std::to_string(elem_size));
    }
    s = bv.byteStride;
  }
  // count <= 2^30 and s <= 252 keep this in 64 bits.
  const std::uint64_t need = byte_offset + (count - 1) * s + elem_size;
  if (byte_offset > bv.byteLength || need > bv.byteLength) {
    return fail(where, std::to_string(count) + " elements of " + std::to_string(elem_size) +
                           " bytes (stride " + std::to_string(s) + ") at offset " +
                           std::to_string(byte_offset) + " need " + std::to_string(need) +
                           " bytes, but " + vw + " has " + std::to_string(bv.byteLength));
  }
  *data = buf.data() + bv.byteOffset + byte_offset;
  *stride = s;
  return Error::ok();
}

Error GltfImporter::readAccessor(int index, const std::string& where, const AttributeSpec& spec,
                                 std::vector<double>* out, int* ncomp_out, std::size_t* count_out) {
  const std::string w = where + ": " + spec.what;
  if (index < 0 || static_cast<std::size_t>(index) >= m_.accessors.size()) {
    return fail(w, "accessor " + std::to_string(index) + " does not exist (" +
                       std::to_string(m_.accessors.size()) + " accessors)");
  }
  const tinygltf::Accessor& a = m_.accessors[static_cast<std::size_t>(index)];
  const std::string aw = w + " accessor " + std::to_string(index);
  if (std::find(spec.types.begin(), spec.types.end(), a.type) == spec.types.end()) {
    std::string allowed;
    for (int t : spec.types) allowed += std::string(allowed.empty() ? "" : " or ") + typeName(t);
    return fail(aw, std::string("type ") + typeName(a.type) + " is not allowed (expected " + allowed + ")");
  }
  if (std::find(spec.component_types.begin(), spec.component_types.end(), a.componentType) ==
      spec.component_types.end()) {
    std::string allowed;
    for (int t : spec.component_types)
      allowed += std::string(allowed.empty() ? "" : " or ") + componentName(t);
    return fail(aw, std::string("componentType ") + componentName(a.componentType) + " (" +
                        std::to_string(a.componentType) + ") is not allowed (expected " + allowed + ")");
  }
  if (a.count == 0) return fail(aw, "count is 0");
  if (a.count > kMaxAccessorCount) {
    return fail(aw, "count " + std::to_string(a.count) + " exceeds the limit of " +
                        std::to_string(kMaxAccessorCount));
  }
  const int nc = typeComponents(a.type);
  const int cs = componentSize(a.componentType);
  const std::uint64_t elem = static_cast<std::uint64_t>(nc) * static_cast<std::uint64_t>(cs);
  const bool normalized = a.normalized || (spec.integer_normalized && a.componentType != TINYGLTF_COMPONENT_TYPE_FLOAT);
  out->assign(a.count * static_cast<std::size_t>(nc), 0.0);

  if (a.bufferView >= 0) {
    const std::uint8_t* data = nullptr;
    std::uint64_t stride = 0;
    if (Error e = viewBytes(a.bufferView, a.byteOffset, a.count, elem, true, aw, &data, &stride)) return e;
    for (std::size_t i = 0; i < a.count; ++i) {
      const std::uint8_t* p = data + i * stride;
      for (int c = 0; c < nc; ++c)
        (*out)[i * static_cast<std::size_t>(nc) + static_cast<std::size_t>(c)] =
            readComponent(p + c * cs, a.componentType, normalized);
    }
  } else if (!a.sparse.isSparse) {
    // glTF: an accessor without a bufferView (and no sparse data) is all zeros.
    warn(aw, "has no bufferView; its values are zero");
  }

  if (a.sparse.isSparse) {
    const std::string sw = aw + " sparse";
    const int n = a.sparse.count;
    if (n < 1 || static_cast<std::size_t>(n) > a.count) {
      return fail(sw, "count " + std::to_string(n) + " is outside [1, " + std::to_string(a.count) + "]");
    }
    const int ict = a.sparse.indices.componentType;
    if (ict != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE && ict != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
        ict != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT) {
      return fail(sw, std::string("indices componentType ") + componentName(ict) + " is not allowed");
    }
    if (a.sparse.indices.byteOffset < 0 || a.sparse.values.byteOffset < 0) {
      return fail(sw, "negative byteOffset");
    }
    const std::uint8_t* idata = nullptr;
    const std::uint8_t* vdata = nullptr;
    std::uint64_t istride = 0, vstride = 0;
    const auto ics = static_cast<std::uint64_t>(componentSize(ict));
    if (Error e = viewBytes(a.sparse.indices.bufferView, static_cast<std::uint64_t>(a.sparse.indices.byteOffset),
                            static_cast<std::uint64_t>(n), ics, false, sw + " indices", &idata, &istride)) {
      return e;
    }
    if (Error e = viewBytes(a.sparse.values.bufferView, static_cast<std::uint64_t>(a.sparse.values.byteOffset),
                            static_cast<std::uint64_t>(n), elem, false, sw + " values", &vdata, &vstride)) {
      return e;
    }
    for (int k = 0; k < n; ++k) {
      const double target = readComponent(idata + static_cast<std::uint64_t>(k) * istride, ict, false);
      if (target >= static_cast<double>(a.count)) {
        return fail(sw, "index " + std::to_string(static_cast<std::uint64_t>(target)) +
                            " >= accessor count " + std::to_string(a.count));
      }
      const auto t = static_cast<std::size_t>(target);
      const std::uint8_t* p = vdata + static_cast<std::uint64_t>(k) * vstride;
      for (int c = 0; c < nc; ++c)
        (*out)[t * static_cast<std::size_t>(nc) + static_cast<std::size_t>(c)] =
            readComponent(p + c * cs, a.componentType, normalized);
    }
  }
  *ncomp_out = nc;
  *count_out = a.count;
  return Error::ok();
}

Error GltfImporter::localMatrix(int node_index, Mat4* out) const {
  const tinygltf::Node& n = m_.nodes[static_cast<std::size_t>(node_index)];
  const std::string where = nodeLabel(m_, node_index);
  auto finite = [](const std::vector<double>& v) {
    return std::all_of(v.begin(), v.end(), [](double x) { return std::isfinite(x); });
  };
  if (!n.matrix.empty()) {
    if (n.matrix.size() != 16) return fail(where, "matrix has " + std::to_string(n.matrix.size()) + " values, not 16");
    if (!finite(n.matrix)) return fail(where, "matrix has a non-finite value");
    if (!n.translation.empty() || !n.rotation.empty() || !n.scale.empty()) {
      return fail(where, "has both a matrix and translation/rotation/scale");
    }
    std::copy(n.matrix.begin(), n.matrix.end(), out->begin());
    return Error::ok();
  }
  if (!n.translation.empty() && n.translation.size() != 3) return fail(where, "translation does not have 3 values");
  if (!n.rotation.empty() && n.rotation.size() != 4) return fail(where, "rotation does not have 4 values");
  if (!n.scale.empty() && n.scale.size() != 3) return fail(where, "scale does not have 3 values");
  if (!finite(n.translation) || !finite(n.rotation) || !finite(n.scale)) {
    return fail(where, "translation, rotation or scale has a non-finite value");
  }
  double t[3] = {0, 0, 0}, s[3] = {1, 1, 1}, q[4] = {0, 0, 0, 1};
  for (int i = 0; i < 3 && !n.translation.empty(); ++i) t[i] = n.translation[static_cast<std::size_t>(i)];
  for (int i = 0; i < 3 && !n.scale.empty(); ++i) s[i] = n.scale[static_cast<std::size_t>(i)];
  if (!n.rotation.empty()) {
    const double len = std::sqrt(n.rotation[0] * n.rotation[0] + n.rotation[1] * n.rotation[1] +
                                 n.rotation[2] * n.rotation[2] + n.rotation[3] * n.rotation[3]);
    if (!(len > 1e-12)) return fail(where, "rotation quaternion has zero length");
    for (int i = 0; i < 4; ++i) q[i] = n.rotation[static_cast<std::size_t>(i)] / len;
  }
  const double x = q[0], y = q[1], z = q[2], w = q[3];
  // Column-major R * S, then translation: M = T * R * S.
  const double r[9] = {1 - 2 * (y * y + z * z), 2 * (x * y + z * w),     2 * (x * z - y * w),
                       2 * (x * y - z * w),     1 - 2 * (x * x + z * z), 2 * (y * z + x * w),
                       2 * (x * z + y * w),     2 * (y * z - x * w),     1 - 2 * (x * x + y * y)};
  Mat4 mtx = identity();
  for (int c = 0; c < 3; ++c)
    for (int row = 0; row < 3; ++row) mtx[c * 4 + row] = r[c * 3 + row] * s[c];
  mtx[12] = t[0];
  mtx[13] = t[1];
  mtx[14] = t[2];
  *out = mtx;
  return Error::ok();
}

// A texture whose image file is absent is a warning (the material keeps its base colour); an
// image that is there but is not a decodable image (or a buffer view that does not hold one) is
// InvalidInput, and one over the size limit OverBudget: the file is broken or too big, and baking
// it without its texture would silently give other colours.
Error GltfImporter::texture(int gltf_texture, const std::string& where, int* slot_out) {
  int& slot = texture_map_[static_cast<std::size_t>(gltf_texture)];
  *slot_out = slot;
  if (slot != -2) return Error::ok();
  slot = -1;
  *slot_out = -1;
  const tinygltf::Texture& t = m_.textures[static_cast<std::size_t>(gltf_texture)];
  const std::string tw = where + " texture " + std::to_string(gltf_texture);
  if (t.source < 0 || static_cast<std::size_t>(t.source) >= m_.images.size()) {
    warn(tw, "has no valid image source (" + std::to_string(t.source) + "); using the base colour");
    return Error::ok();
  }
  const tinygltf::Image& img = m_.images[static_cast<std::size_t>(t.source)];
  Texture tex;
  tex.name = img.name.empty() ? (img.uri.empty() ? "image #" + std::to_string(t.source) : img.uri) : img.name;
  std::string hint = "image.png";
  if (img.mimeType == "image/jpeg") hint = "image.jpg";
  ImageResult r;
  if (img.bufferView >= 0) {
    const std::uint8_t* data = nullptr;
    std::uint64_t stride = 0;
    if (static_cast<std::size_t>(img.bufferView) < m_.bufferViews.size()) {
      const auto len = m_.bufferViews[static_cast<std::size_t>(img.bufferView)].byteLength;
      Error e = viewBytes(img.bufferView, 0, 1, std::max<std::uint64_t>(len, 1), false, tw, &data, &stride);
      if (e) return e;
      r = decodeImageMemory(data, len, hint, &tex);
    } else {
      r.reason = "bufferView " + std::to_string(img.bufferView) + " does not exist";
    }
  } else if (!img.image.empty()) {
    r = decodeImageMemory(img.image.data(), img.image.size(), hint, &tex);
  } else if (!img.uri.empty()) {
    const std::string file = percentDecode(img.uri);
    const std::filesystem::path p = std::filesystem::path(base_dir_) / file;
    std::error_code ec;
    if (!std::filesystem::exists(p, ec)) {
      warn(tw + " ('" + printable(tex.name, 60) + "')", "file '" + printable(p.string(), 200) + "' not found; using the base colour");
      return Error::ok();
    }
    if (!std::filesystem::is_regular_file(p, ec)) {  // a FIFO or device would block the read
      return fail(tw + " ('" + printable(tex.name, 60) + "')", "'" + printable(p.string(), 200) + "' is not a regular file");
    }
    r = decodeImageFile(p.string(), &tex);
  } else {
    r.reason = "image has no data";
  }
  if (!r.reason.empty()) {
    Error e = fail(tw + " ('" + printable(tex.name, 60) + "')", printable(r.reason, 200));
    if (r.too_large) e.code = ErrorCode::OverBudget;
    return e;
  }
  if (t.sampler >= 0) {
    if (static_cast<std::size_t>(t.sampler) >= m_.samplers.size()) {
      warn(tw, "sampler " + std::to_string(t.sampler) + " does not exist; using REPEAT");
    } else {
      const tinygltf::Sampler& s = m_.samplers[static_cast<std::size_t>(t.sampler)];
      auto wrap = [&](int v, const char* axis) {
        if (v == 10497 || v == 33071 || v == 33648) return v;
        warn(tw, std::string("sampler wrap") + axis + " " + std::to_string(v) + " is invalid; using REPEAT");
        return 10497;
      };
      tex.wrap_s = wrap(s.wrapS, "S");
      tex.wrap_t = wrap(s.wrapT, "T");
    }
  }
  slot = static_cast<int>(scene_->textures.size());
  *slot_out = slot;
  scene_->textures.push_back(std::move(tex));
  return Error::ok();
}

Error GltfImporter::material(int gm, const std::string& where, int* scene_index, int* texcoord) {
  *scene_index = -1;
  *texcoord = -1;
  if (gm < 0) return Error::ok();
  if (static_cast<std::size_t>(gm) >= m_.materials.size()) {
    return fail(where, "material " + std::to_string(gm) + " does not exist (" +
                           std::to_string(m_.materials.size()) + " materials)");
  }
  const tinygltf::Material& mat = m_.materials[static_cast<std::size_t>(gm)];
  const auto& pbr = mat.pbrMetallicRoughness;
  const int tex_index = pbr.baseColorTexture.index;
  if (tex_index >= 0 && static_cast<std::size_t>(tex_index) >= m_.textures.size()) {
    return fail(where, "material " + std::to_string(gm) + " baseColorTexture " +
                           std::to_string(tex_index) + " does not exist");
  }
  if (tex_index >= 0 && pbr.baseColorTexture.texCoord < 0) {
    return fail(where, "material " + std::to_string(gm) + " texCoord is negative");
  }
  int& slot = material_map_[static_cast<std::size_t>(gm)];
  if (slot == -2) {
    Material out;
    out.name = mat.name.empty() ? "material #" + std::to_string(gm) : mat.name;
    const std::string mw = "material '" + printable(out.name, 60) + "'";
    if (pbr.baseColorFactor.size() != 4) {
      return fail(mw, "baseColorFactor has " + std::to_string(pbr.baseColorFactor.size()) + " values, not 4");
    }
    for (std::size_t i = 0; i < 4; ++i) {
      const double v = pbr.baseColorFactor[i];
      if (!std::isfinite(v)) return fail(mw, "baseColorFactor has a non-finite value");
      if (v < 0.0 || v > 1.0) warn(mw, "baseColorFactor outside [0,1] clamped");
      out.base_color[i] = static_cast<float>(std::clamp(v, 0.0, 1.0));
    }
    if (tex_index >= 0) {
      if (pbr.baseColorTexture.extensions.count("KHR_texture_transform") != 0) {
        warn(mw, "KHR_texture_transform is ignored");
      }
      if (Error e = texture(tex_index, mw, &out.texture)) return e;
    }
    if (mat.extensions.count("KHR_materials_pbrSpecularGlossiness") != 0) {
      warn(mw, "KHR_materials_pbrSpecularGlossiness is ignored; using pbrMetallicRoughness");
    }
    slot = static_cast<int>(scene_->materials.size());
    scene_->materials.push_back(std::move(out));
  }
  *scene_index = slot;
  if (scene_->materials[static_cast<std::size_t>(slot)].texture >= 0) *texcoord = pbr.baseColorTexture.texCoord;
  return Error::ok();
}

Error GltfImporter::importPrimitive(int mesh_index, int prim_index, const Mat4& world) {
  const tinygltf::Primitive& prim =
      m_.meshes[static_cast<std::size_t>(mesh_index)].primitives[static_cast<std::size_t>(prim_index)];
  const std::string where = meshLabel(m_, mesh_index) + " primitive " + std::to_string(prim_index);

  const int mode = prim.mode;
  if (mode >= 0 && mode <= 3) {
    static const char* names[] = {"POINTS", "LINES", "LINE_LOOP", "LINE_STRIP"};
    warn(where, std::string("mode ") + names[mode] + " has no triangles; skipped");
    return Error::ok();
  }
  if (mode < 4 || mode > 6) return fail(where, "unknown primitive mode " + std::to_string(mode));
  if (prim.extensions.count("KHR_draco_mesh_compression") != 0) {
    return Error::make(ErrorCode::Unsupported,
                       path_ + ": " + where + ": Draco compression (KHR_draco_mesh_compression) is not supported");
  }
  const auto pos_it = prim.attributes.find("POSITION");
  if (pos_it == prim.attributes.end()) {
    warn(where, "has no POSITION attribute; skipped");
    return Error::ok();
  }
  if (!prim.targets.empty()) warn(where, "morph targets are ignored (the base shape is used)");

  const int F = TINYGLTF_COMPONENT_TYPE_FLOAT;
  const int UB = TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE;
  const int US = TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT;
  const int UI = TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT;

  std::vector<double> pos;
  int nc = 0;
  std::size_t nv = 0;
  if (Error e = readAccessor(pos_it->second, where, {"POSITION", {TINYGLTF_TYPE_VEC3}, {F}}, &pos, &nc, &nv)) return e;
  if (nv > kImportMaxVertices) {
    return Error::make(ErrorCode::OverBudget, path_ + ": " + where + ": " + std::to_string(nv) +
                                                  " vertices exceed the import limit");
  }
  for (std::size_t i = 0; i < pos.size(); ++i) {
    if (!std::isfinite(pos[i])) {
      return fail(where, "POSITION " + std::to_string(i / 3) + ": non-finite coordinate (nan/inf)");
    }
  }

  MeshPart part;
  part.name = where;

  auto sameCount = [&](const char* what, std::size_t n) -> Error {
    if (n != nv) {
      return fail(where, std::string(what) + " has " + std::to_string(n) + " elements but POSITION has " +
                             std::to_string(nv));
    }
    return Error::ok();
  };

  std::vector<double> nrm;
  if (auto it = prim.attributes.find("NORMAL"); it != prim.attributes.end()) {
    std::size_t n = 0;
    if (Error e = readAccessor(it->second, where, {"NORMAL", {TINYGLTF_TYPE_VEC3}, {F}}, &nrm, &nc, &n)) return e;
    if (Error e = sameCount("NORMAL", n)) return e;
  }

  if (auto it = prim.attributes.find("COLOR_0"); it != prim.attributes.end()) {
    std::vector<double> col;
    std::size_t n = 0;
    int cc = 0;
    if (it->second >= 0 && static_cast<std::size_t>(it->second) < m_.accessors.size()) {
      const auto& a = m_.accessors[static_cast<std::size_t>(it->second)];
      if (a.componentType != F && !a.normalized) {
        warn(where, "COLOR_0 is an integer accessor without 'normalized'; read as normalized");
      }
    }
    if (Error e = readAccessor(it->second, where, {"COLOR_0", {TINYGLTF_TYPE_VEC3, TINYGLTF_TYPE_VEC4}, {F, UB, US}, true},
                               &col, &cc, &n)) {
      return e;
    }
    if (Error e = sameCount("COLOR_0", n)) return e;
    part.colors.resize(nv);
    for (std::size_t i = 0; i < nv; ++i) {
      const double* c = &col[i * static_cast<std::size_t>(cc)];
      part.colors[i] = {static_cast<float>(c[0]), static_cast<float>(c[1]), static_cast<float>(c[2]),
                        cc == 4 ? static_cast<float>(c[3]) : 1.0f};
    }
  }

  int texcoord = -1;
  if (Error e = material(prim.material, where, &part.material, &texcoord)) return e;
  if (texcoord >= 0) {
    const std::string attr = "TEXCOORD_" + std::to_string(texcoord);
    auto it = prim.attributes.find(attr);
    if (it == prim.attributes.end()) {
      warn(where, "the material's texture uses " + attr + ", which the primitive lacks; texture ignored");
    } else {
      std::vector<double> uv;
      std::size_t n = 0;
      if (Error e = readAccessor(it->second, where, {attr.c_str(), {TINYGLTF_TYPE_VEC2}, {F, UB, US}, true}, &uv, &nc, &n)) {
        return e;
      }
      if (Error e = sameCount(attr.c_str(), n)) return e;
      part.uvs.resize(nv);
      for (std::size_t i = 0; i < nv; ++i)
        part.uvs[i] = {static_cast<float>(uv[2 * i]), static_cast<float>(uv[2 * i + 1])};
    }
  }

  // Indices (or the implicit 0..nv-1).
  std::vector<std::uint32_t> idx;
  if (prim.indices >= 0) {
    std::vector<double> raw;
    std::size_t n = 0;
    if (Error e = readAccessor(prim.indices, where, {"indices", {TINYGLTF_TYPE_SCALAR}, {UB, US, UI}}, &raw, &nc, &n)) {
      return e;
    }
    idx.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
      if (raw[i] >= static_cast<double>(nv)) {
        return fail(where, "index " + std::to_string(i) + " is " + std::to_string(static_cast<std::uint64_t>(raw[i])) +
                               ", out of range for " + std::to_string(nv) + " vertices");
      }
      idx[i] = static_cast<std::uint32_t>(raw[i]);
    }
  } else {
    idx.resize(nv);
    for (std::size_t i = 0; i < nv; ++i) idx[i] = static_cast<std::uint32_t>(i);
  }
  const char* source = prim.indices >= 0 ? "index count " : "vertex count (non-indexed) ";
  if (mode == TINYGLTF_MODE_TRIANGLES) {
    if (idx.size() % 3 != 0) {
      return fail(where, std::string(source) + std::to_string(idx.size()) + " is not a multiple of 3");
    }
    for (std::size_t i = 0; i + 2 < idx.size(); i += 3) part.triangles.push_back({idx[i], idx[i + 1], idx[i + 2]});
  } else if (mode == TINYGLTF_MODE_TRIANGLE_STRIP) {
    for (std::size_t i = 0; i + 2 < idx.size(); ++i) {
      if (i % 2 == 0) part.triangles.push_back({idx[i], idx[i + 1], idx[i + 2]});
      else part.triangles.push_back({idx[i + 1], idx[i], idx[i + 2]});
    }
  } else {  // TRIANGLE_FAN
    for (std::size_t i = 1; i + 1 < idx.size(); ++i) part.triangles.push_back({idx[0], idx[i], idx[i + 1]});
  }
  if (part.triangles.empty()) {
    warn(where, "has fewer than 3 indices; skipped");
    return Error::ok();
  }
  triangles_ += part.triangles.size();
  if (triangles_ > kImportMaxTriangles) {
    return Error::make(ErrorCode::OverBudget, path_ + ": more than " + std::to_string(kImportMaxTriangles) +
                                                  " triangles after instancing (import limit)");
  }

  // To world space: positions by the node matrix, normals by its inverse transpose.
  part.positions.resize(nv);
  for (std::size_t i = 0; i < nv; ++i) {
    const double* p = &pos[3 * i];
    for (int r = 0; r < 3; ++r) {
      const double v = world[static_cast<std::size_t>(r)] * p[0] + world[static_cast<std::size_t>(4 + r)] * p[1] +
                       world[static_cast<std::size_t>(8 + r)] * p[2] + world[static_cast<std::size_t>(12 + r)];
      part.positions[i][static_cast<std::size_t>(r)] = static_cast<float>(v);  // range checked later
    }
  }
  const double a00 = world[0], a10 = world[1], a20 = world[2];
  const double a01 = world[4], a11 = world[5], a21 = world[6];
  const double a02 = world[8], a12 = world[9], a22 = world[10];
  const double c00 = a11 * a22 - a12 * a21, c01 = a12 * a20 - a10 * a22, c02 = a10 * a21 - a11 * a20;
  const double c10 = a02 * a21 - a01 * a22, c11 = a00 * a22 - a02 * a20, c12 = a01 * a20 - a00 * a21;
  const double c20 = a01 * a12 - a02 * a11, c21 = a02 * a10 - a00 * a12, c22 = a00 * a11 - a01 * a10;
  const double det = a00 * c00 + a01 * c01 + a02 * c02;
  if (!nrm.empty()) {
    if (!std::isfinite(det) || det == 0.0) {
      warn(where, "the node transform is singular; normals ignored");
    } else {
      // inverse-transpose = cofactor matrix / det; the scale does not matter (renormalised).
      part.normals.resize(nv);
      for (std::size_t i = 0; i < nv; ++i) {
        const double* n = &nrm[3 * i];
        const double x = c00 * n[0] + c01 * n[1] + c02 * n[2];
        const double y = c10 * n[0] + c11 * n[1] + c12 * n[2];
        const double z = c20 * n[0] + c21 * n[1] + c22 * n[2];
        const double s = det > 0 ? 1.0 : -1.0;
        part.normals[i] = {static_cast<float>(s * x), static_cast<float>(s * y), static_cast<float>(s * z)};
      }
    }
  }
  // A mirroring transform reverses the winding; swap to keep front faces front.
  if (det < 0) {
    for (auto& t : part.triangles) std::swap(t[1], t[2]);
  }
  scene_->parts.push_back(std::move(part));
  return Error::ok();
}

Error GltfImporter::collect(std::vector<NodeMesh>* out) {
  const std::size_t nn = m_.nodes.size();

  // Structure: child indices valid, at most one parent per node.
  std::vector<int> parent(nn, -1);
  for (std::size_t i = 0; i < nn; ++i) {
    for (int c : m_.nodes[i].children) {
      if (c < 0 || static_cast<std::size_t>(c) >= nn) {
        return fail(nodeLabel(m_, static_cast<int>(i)), "child " + std::to_string(c) + " does not exist (" +
                                                            std::to_string(nn) + " nodes)");
      }
      if (parent[static_cast<std::size_t>(c)] >= 0) {
        return fail(nodeLabel(m_, c), "has more than one parent (node " +
                                          std::to_string(parent[static_cast<std::size_t>(c)]) + " and node " +
                                          std::to_string(i) + "); glTF nodes must form trees");
      }
      parent[static_cast<std::size_t>(c)] = static_cast<int>(i);
    }
  }

  std::vector<int> roots;
  if (!m_.scenes.empty()) {
    int si = m_.defaultScene;
    if (si >= static_cast<int>(m_.scenes.size())) {
      return fail("scene", "the default scene " + std::to_string(si) + " does not exist (" +
                               std::to_string(m_.scenes.size()) + " scenes)");
    }
    if (si < 0) si = 0;
    roots = m_.scenes[static_cast<std::size_t>(si)].nodes;
    for (int r : roots) {
      if (r < 0 || static_cast<std::size_t>(r) >= nn) {
        return fail("scene " + std::to_string(si), "node " + std::to_string(r) + " does not exist (" +
                                                       std::to_string(nn) + " nodes)");
      }
    }
  } else {
    if (m_.defaultScene >= 0) {
      return fail("scene", "the default scene " + std::to_string(m_.defaultScene) +
                               " does not exist (the file has no scenes)");
    }
    for (std::size_t i = 0; i < nn; ++i)
      if (parent[i] < 0) roots.push_back(static_cast<int>(i));
    if (!roots.empty()) {
      warn("scene", "the file has no scenes; importing all " + std::to_string(roots.size()) +
                        " root nodes in index order");
    } else if (nn == 0 && !m_.meshes.empty()) {
      return fail("scene", "the file has meshes but no scenes and no nodes; nothing is placed in the world");
    }
  }

  // Depth first, children in order; a node met twice means a cycle (parents are unique).
  std::vector<char> visited(nn, 0);
  struct Item {
    int node;
    Mat4 parent;
  };
  std::vector<Item> stack;
  std::vector<NodeMesh>& instances = *out;
  instances.clear();
  for (int r : roots) {
    stack.push_back({r, identity()});
    while (!stack.empty()) {
      Item it = stack.back();
      stack.pop_back();
      const auto ni = static_cast<std::size_t>(it.node);
      if (visited[ni]) {
        return fail(nodeLabel(m_, it.node), "is reached twice (the node hierarchy has a cycle or the scene lists it twice)");
      }
      visited[ni] = 1;
      ++scene_->stats.scene_nodes;
      Mat4 local;
      if (Error e = localMatrix(it.node, &local)) return e;
      const Mat4 world = mul(it.parent, local);
      const tinygltf::Node& n = m_.nodes[ni];
      if (n.mesh >= 0) {
        if (static_cast<std::size_t>(n.mesh) >= m_.meshes.size()) {
          return fail(nodeLabel(m_, it.node), "mesh " + std::to_string(n.mesh) + " does not exist (" +
                                                  std::to_string(m_.meshes.size()) + " meshes)");
        }
        if (n.skin >= 0) warn(nodeLabel(m_, it.node), "skinning is ignored (the mesh is placed by the node transform)");
        instances.push_back({n.mesh, it.node, world});
      }
      for (auto c = n.children.rbegin(); c != n.children.rend(); ++c) stack.push_back({*c, world});
    }
  }

  return Error::ok();
}

Error GltfImporter::importMesh(int mesh_index, const Mat4& world, std::size_t* done, std::size_t total) {
  ++scene_->stats.meshes;
  const auto& mesh = m_.meshes[static_cast<std::size_t>(mesh_index)];
  for (std::size_t p = 0; p < mesh.primitives.size(); ++p) {
    if (!progress_->poll(static_cast<double>((*done)++) / static_cast<double>(std::max<std::size_t>(total, 1)))) {
      return progress_->cancelled();
    }
    if (Error e = importPrimitive(mesh_index, static_cast<int>(p), world)) return e;
  }
  scene_->stats.textures = scene_->textures.size();
  return Error::ok();
}

Error GltfImporter::run() {
  std::vector<NodeMesh> instances;
  if (Error e = collect(&instances)) return e;
  std::size_t total_prims = 0;
  for (const auto& inst : instances) total_prims += m_.meshes[static_cast<std::size_t>(inst.mesh)].primitives.size();
  std::size_t done = 0;
  for (const auto& inst : instances) {
    if (Error e = importMesh(inst.mesh, inst.world, &done, total_prims)) return e;
  }
  return Error::ok();
}


// ---- Schema pre-pass ------------------------------------------------------------------------
// tinygltf silently treats a property of the wrong JSON type as absent ("scene": "hello", a
// material whose pbrMetallicRoughness is an array, a texture index of -1). The properties this
// importer depends on are checked here first, so such files fail with a message naming the
// property instead of importing something else than the file says.
class SchemaCheck {
 public:
  explicit SchemaCheck(const std::string& path) : path_(path) {}

  Error run(const nlohmann::json& root, Scene* scene) {
    if (!root.is_object()) return bad("(root)", "must be a JSON object");
    if (root.contains("scene")) uint(root, "scene", "scene");
    if (root.contains("extensionsRequired")) {
      const auto& req = root["extensionsRequired"];
      if (!req.is_array()) return bad("extensionsRequired", "must be an array");
      for (const auto& e : req) {
        if (!e.is_string()) return bad("extensionsRequired", "must hold strings");
        const std::string name = e.get<std::string>();
        const bool shading_only = name.rfind("KHR_materials_", 0) == 0 || name == "KHR_texture_transform" ||
                                  name == "KHR_lights_punctual";
        if (shading_only) {
          scene->warnings.push_back(path_ + ": extension " + printable(name, 60) + " is ignored (it only affects shading)");
          continue;
        }
        return Error::make(ErrorCode::Unsupported,
                           path_ + ": requires glTF extension " + printable(name, 60) + ", which is not supported");
      }
    }
    walkExtensions(root, "");
    for (const char* key : {"scenes", "nodes", "meshes", "materials", "accessors", "bufferViews", "buffers",
                            "images", "textures", "samplers", "skins", "cameras", "animations"}) {
      if (!root.contains(key)) continue;
      const auto& arr = root[key];
      if (!arr.is_array()) {
        fail(key, "must be an array");
        continue;
      }
      for (std::size_t i = 0; i < arr.size(); ++i) {
        const std::string at = std::string(key) + "[" + std::to_string(i) + "]";
        const auto& o = arr[i];
        if (!o.is_object()) {
          fail(at, "must be an object");
          continue;
        }
        if (o.contains("name") && !o["name"].is_string()) fail(at + ".name", "must be a string");
        checkItem(key, o, at);
      }
    }
    return first_;
  }

 private:
  Error bad(const std::string& at, const std::string& why) const {
    return Error::make(ErrorCode::InvalidInput, path_ + ": " + at + ": " + why);
  }
  void fail(const std::string& at, const std::string& why) {
    if (!first_) first_ = bad(at, why);
  }
  void uint(const nlohmann::json& o, const char* key, const std::string& at, bool required = false) {
    if (!o.contains(key)) {
      if (required) fail(at, "is required");
      return;
    }
    if (!o[key].is_number_integer() || o[key].get<long long>() < 0) fail(at, "must be a non-negative integer");
  }
  void number(const nlohmann::json& o, const char* key, const std::string& at) {
    if (o.contains(key) && !o[key].is_number()) fail(at, "must be a number");
  }
  void numbers(const nlohmann::json& o, const char* key, const std::string& at, std::size_t n = 0) {
    if (!o.contains(key)) return;
    const auto& a = o[key];
    if (!a.is_array() || (n != 0 && a.size() != n)) {
      fail(at, n ? "must be an array of " + std::to_string(n) + " numbers" : "must be an array of numbers");
      return;
    }
    for (const auto& v : a)
      if (!v.is_number()) fail(at, "must hold numbers only");
  }
  void uints(const nlohmann::json& o, const char* key, const std::string& at) {
    if (!o.contains(key)) return;
    const auto& a = o[key];
    if (!a.is_array()) {
      fail(at, "must be an array");
      return;
    }
    for (const auto& v : a)
      if (!v.is_number_integer() || v.get<long long>() < 0) fail(at, "must hold non-negative integers");
  }
  void object(const nlohmann::json& o, const char* key, const std::string& at) {
    if (o.contains(key) && !o[key].is_object()) fail(at, "must be an object");
  }
  void textureInfo(const nlohmann::json& o, const char* key, const std::string& at) {
    if (!o.contains(key)) return;
    if (!o[key].is_object()) {
      fail(at, "must be an object");
      return;
    }
    uint(o[key], "index", at + ".index", true);
    uint(o[key], "texCoord", at + ".texCoord");
    number(o[key], "scale", at + ".scale");
    number(o[key], "strength", at + ".strength");
  }
  void walkExtensions(const nlohmann::json& v, const std::string& at) {
    if (v.is_object()) {
      for (auto it = v.begin(); it != v.end(); ++it) {
        const std::string here = at.empty() ? printable(it.key(), 40) : at + "." + printable(it.key(), 40);
        if (it.key() == "extensions") {
          if (!it.value().is_object()) {
            fail(here, "must be an object");
            continue;
          }
          for (auto e = it.value().begin(); e != it.value().end(); ++e)
            if (!e.value().is_object()) fail(here + "." + printable(e.key(), 40), "must be an object");
        }
        if (it.key() != "extras") walkExtensions(it.value(), here);
      }
    } else if (v.is_array()) {
      for (std::size_t i = 0; i < v.size(); ++i) walkExtensions(v[i], at + "[" + std::to_string(i) + "]");
    }
  }
  void checkItem(const std::string& kind, const nlohmann::json& o, const std::string& at) {
    if (kind == "scenes") {
      uints(o, "nodes", at + ".nodes");
    } else if (kind == "nodes") {
      uint(o, "mesh", at + ".mesh");
      uint(o, "skin", at + ".skin");
      uint(o, "camera", at + ".camera");
      uints(o, "children", at + ".children");
      numbers(o, "matrix", at + ".matrix", 16);
      numbers(o, "translation", at + ".translation", 3);
      numbers(o, "rotation", at + ".rotation", 4);
      numbers(o, "scale", at + ".scale", 3);
      if (o.contains("matrix") && (o.contains("translation") || o.contains("rotation") || o.contains("scale"))) {
        fail(at, "has both a matrix and translation/rotation/scale");
      }
    } else if (kind == "meshes") {
      if (!o.contains("primitives") || !o["primitives"].is_array() || o["primitives"].empty()) {
        fail(at + ".primitives", "is required and must be a non-empty array");
        return;
      }
      const auto& prims = o["primitives"];
      for (std::size_t p = 0; p < prims.size(); ++p) {
        const std::string pa = at + ".primitives[" + std::to_string(p) + "]";
        if (!prims[p].is_object()) {
          fail(pa, "must be an object");
          continue;
        }
        const auto& prim = prims[p];
        if (!prim.contains("attributes") || !prim["attributes"].is_object()) {
          fail(pa + ".attributes", "is required and must be an object");
        } else {
          for (auto it = prim["attributes"].begin(); it != prim["attributes"].end(); ++it)
            if (!it.value().is_number_integer() || it.value().get<long long>() < 0)
              fail(pa + ".attributes." + printable(it.key(), 40), "must be a non-negative integer");
        }
        uint(prim, "indices", pa + ".indices");
        uint(prim, "material", pa + ".material");
        uint(prim, "mode", pa + ".mode");
      }
    } else if (kind == "materials") {
      object(o, "pbrMetallicRoughness", at + ".pbrMetallicRoughness");
      if (o.contains("pbrMetallicRoughness") && o["pbrMetallicRoughness"].is_object()) {
        const auto& pbr = o["pbrMetallicRoughness"];
        const std::string pa = at + ".pbrMetallicRoughness";
        numbers(pbr, "baseColorFactor", pa + ".baseColorFactor", 4);
        textureInfo(pbr, "baseColorTexture", pa + ".baseColorTexture");
        textureInfo(pbr, "metallicRoughnessTexture", pa + ".metallicRoughnessTexture");
        number(pbr, "metallicFactor", pa + ".metallicFactor");
        number(pbr, "roughnessFactor", pa + ".roughnessFactor");
      }
      textureInfo(o, "normalTexture", at + ".normalTexture");
      textureInfo(o, "occlusionTexture", at + ".occlusionTexture");
      textureInfo(o, "emissiveTexture", at + ".emissiveTexture");
    } else if (kind == "accessors") {
      uint(o, "bufferView", at + ".bufferView");
      uint(o, "byteOffset", at + ".byteOffset");
      uint(o, "componentType", at + ".componentType", true);
      uint(o, "count", at + ".count", true);
      if (!o.contains("type") || !o["type"].is_string()) fail(at + ".type", "is required and must be a string");
      if (o.contains("normalized") && !o["normalized"].is_boolean()) fail(at + ".normalized", "must be a boolean");
      object(o, "sparse", at + ".sparse");
    } else if (kind == "bufferViews") {
      uint(o, "buffer", at + ".buffer", true);
      uint(o, "byteOffset", at + ".byteOffset");
      uint(o, "byteLength", at + ".byteLength", true);
      uint(o, "byteStride", at + ".byteStride");
    } else if (kind == "buffers") {
      uint(o, "byteLength", at + ".byteLength", true);
      if (o.contains("uri") && !o["uri"].is_string()) fail(at + ".uri", "must be a string");
    } else if (kind == "images") {
      uint(o, "bufferView", at + ".bufferView");
      if (o.contains("uri") && !o["uri"].is_string()) fail(at + ".uri", "must be a string");
    } else if (kind == "textures") {
      uint(o, "source", at + ".source");
      uint(o, "sampler", at + ".sampler");
    } else if (kind == "samplers") {
      uint(o, "wrapS", at + ".wrapS");
      uint(o, "wrapT", at + ".wrapT");
    }
  }

  const std::string& path_;
  Error first_;
};

}  // namespace

namespace {

// Reads and parses `path` (schema pre-pass, then tinygltf) into *model; warnings go to
// scene->warnings. Progress [0, 0.2] of the importer's range.
Error loadModel(const std::string& path, bool binary, Scene* scene, ImportProgress* progress, tinygltf::Model* model) {
  std::vector<std::uint8_t> bytes;
  if (Error e = readWholeFile(path, &bytes)) return e;
  if (bytes.empty()) return Error::make(ErrorCode::InvalidInput, path + ": file is empty");
  if (bytes.size() > 0xFFFFFFFFull) {
    return Error::make(ErrorCode::InvalidInput, path + ": larger than 4 GiB, the glTF limit");
  }
  const bool glb_magic = bytes.size() >= 4 && std::memcmp(bytes.data(), "glTF", 4) == 0;
  if (binary && !glb_magic) {
    return Error::make(ErrorCode::InvalidInput, path + ": not a GLB file (missing 'glTF' magic)");
  }
  if (!progress->poll(0.0)) return progress->cancelled();

  {
    const char* json_begin = reinterpret_cast<const char*>(bytes.data());
    std::size_t json_len = bytes.size();
    if (glb_magic) {
      std::uint32_t chunk_len = 0;
      if (bytes.size() >= 20) std::memcpy(&chunk_len, bytes.data() + 12, 4);
      if (bytes.size() < 20 || chunk_len > bytes.size() - 20) {
        return Error::make(ErrorCode::InvalidInput, path + ": GLB truncated: the JSON chunk is incomplete (" +
                                                        std::to_string(bytes.size()) + " bytes)");
      }
      json_begin += 20;
      json_len = chunk_len;
    }
    const nlohmann::json root = nlohmann::json::parse(json_begin, json_begin + json_len, nullptr, false);
    if (!root.is_discarded()) {  // else tinygltf reports the syntax error below
      // glTF 1.0 (objects keyed by name, e.g. assimp's glTF/ samples) would fail the 2.0 schema
      // with a misleading reason; say what it is instead.
      const auto asset = root.find("asset");
      if (root.is_object() && asset != root.end() && asset->is_object()) {
        const auto version = asset->find("version");
        if (version != asset->end() && version->is_string() && version->get<std::string>().rfind("1.", 0) == 0) {
          return Error::make(ErrorCode::Unsupported, path + ": glTF " + version->get<std::string>() +
                                                         " is not supported (glTF 2.0 only)");
        }
      }
      if (Error e = SchemaCheck(path).run(root, scene)) return e;
    }
  }
  if (!progress->poll(0.1)) return progress->cancelled();

  tinygltf::TinyGLTF loader;
  loader.SetImageLoader(&keepEncodedImage, nullptr);
  // External buffers are read only from regular files: a URI naming a FIFO or a device would
  // block the read or never end. tinygltf asks FileExists before every read, so anything else
  // reads as "not found" (an I/O error below).
  tinygltf::FsCallbacks fs{};
  fs.FileExists = [](const std::string& file, void*) {
    std::error_code ec;
    return std::filesystem::is_regular_file(file, ec);
  };
  fs.ExpandFilePath = &tinygltf::ExpandFilePath;
  fs.ReadWholeFile = &tinygltf::ReadWholeFile;
  fs.WriteWholeFile = &tinygltf::WriteWholeFile;
  fs.user_data = nullptr;
  loader.SetFsCallbacks(fs);
  std::string err, warn;
  const std::string base_dir = std::filesystem::path(path).parent_path().string();
  bool ok = false;
  if (glb_magic) {
    ok = loader.LoadBinaryFromMemory(model, &err, &warn, bytes.data(), static_cast<unsigned int>(bytes.size()),
                                     base_dir);
  } else {
    ok = loader.LoadASCIIFromString(model, &err, &warn, reinterpret_cast<const char*>(bytes.data()),
                                    static_cast<unsigned int>(bytes.size()), base_dir);
  }
  if (!ok) {
    err = trim(err);
    // tinygltf reports a missing external buffer as "File not found : <name>".
    if (err.find("File not found") != std::string::npos) {
      return Error::make(ErrorCode::IoError, path + ": an external buffer file is missing or not a regular file (tinygltf: " +
                                                 printable(err, 300) + ")");
    }
    return Error::make(ErrorCode::InvalidInput,
                       path + ": glTF parse failed: " + (err.empty() ? std::string("unknown error") : printable(err, 300)));
  }
  warn = trim(warn);
  if (!warn.empty()) scene->warnings.push_back(path + ": tinygltf: " + printable(warn, 300));
  bytes.clear();
  bytes.shrink_to_fit();
  if (!progress->poll(0.2)) return progress->cancelled();
  return Error::ok();
}

// A node matrix usable as an instance transform: finite, within float range (the runtime's
// transforms are float), last row 0 0 0 1, invertible linear part. Empty when usable.
std::string instanceMatrixProblem(const Mat4& m) {
  for (double v : m) {
    if (!std::isfinite(v) || std::fabs(v) > 1e30) return "has a non-finite or huge value";
  }
  if (m[3] != 0.0 || m[7] != 0.0 || m[11] != 0.0 || m[15] != 1.0) return "is not affine (last row not 0 0 0 1)";
  const double det = m[0] * (m[5] * m[10] - m[9] * m[6]) - m[4] * (m[1] * m[10] - m[9] * m[2]) +
                     m[8] * (m[1] * m[6] - m[5] * m[2]);
  if (!std::isfinite(det) || std::fabs(det) <= 1e-30) return "is singular (a zero scale?)";
  return "";
}

}  // namespace

Error importGltf(const std::string& path, bool binary, Scene* scene, ImportProgress* progress) {
  tinygltf::Model model;
  if (Error e = loadModel(path, binary, scene, progress, &model)) return e;
  progress->setRange(0.2 * 0.8, 0.8);  // the caller's import range is [0, 0.8]
  return GltfImporter(path, model, scene, progress).run();
}

Error importGltfInstanced(const std::string& path, bool binary, InstancedScene* out, ImportProgress* progress) {
  tinygltf::Model model;
  Scene top;  // collects the file-level warnings
  if (Error e = loadModel(path, binary, &top, progress, &model)) return e;
  progress->setRange(0.2 * 0.8, 0.8);
  std::vector<GltfImporter::NodeMesh> uses;
  if (Error e = GltfImporter(path, model, &top, progress).collect(&uses)) return e;
  out->stats.scene_nodes = top.stats.scene_nodes;

  // Instances with an unusable matrix are left out (warning); meshes in order of first use.
  std::vector<int> slot(model.meshes.size(), -1);
  std::vector<GltfImporter::NodeMesh> kept;
  for (const auto& u : uses) {
    if (std::string why = instanceMatrixProblem(u.world); !why.empty()) {
      top.warnings.push_back(path + ": " + nodeLabel(model, u.node) + ": its world transform " + why +
                             "; the instance is left out");
      continue;
    }
    if (slot[static_cast<std::size_t>(u.mesh)] < 0) {
      slot[static_cast<std::size_t>(u.mesh)] = static_cast<int>(out->meshes.size());
      InstancedMesh m;
      m.gltf_mesh = u.mesh;
      m.name = model.meshes[static_cast<std::size_t>(u.mesh)].name;
      out->meshes.push_back(std::move(m));
    }
    kept.push_back(u);
  }
  std::size_t total_prims = 0;
  for (const auto& m : out->meshes) total_prims += model.meshes[static_cast<std::size_t>(m.gltf_mesh)].primitives.size();
  std::size_t done = 0;
  std::uint64_t triangles = 0;
  for (auto& m : out->meshes) {
    // Each mesh in its own space (identity), with its own materials and textures.
    if (Error e = GltfImporter(path, model, &m.scene, progress).importMesh(m.gltf_mesh, identity(), &done, total_prims)) {
      return e;
    }
    for (const auto& part : m.scene.parts) triangles += part.triangles.size();
    if (triangles > kImportMaxTriangles) {
      return Error::make(ErrorCode::OverBudget, path + ": more than " + std::to_string(kImportMaxTriangles) +
                                                    " triangles in the distinct meshes (import limit)");
    }
  }
  for (const auto& u : kept) {
    MeshInstance inst;
    inst.mesh = static_cast<std::size_t>(slot[static_cast<std::size_t>(u.mesh)]);
    inst.gltf_node = u.node;
    inst.node_name = model.nodes[static_cast<std::size_t>(u.node)].name;
    std::copy(u.world.begin(), u.world.end(), inst.to_world.begin());
    out->instances.push_back(std::move(inst));
  }
  out->warnings = std::move(top.warnings);
  return Error::ok();
}

}  // namespace svo::bake::detail
