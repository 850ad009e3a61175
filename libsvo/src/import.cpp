// import.cpp: importScene() dispatch by extension, and the checks every importer's output goes
// through (finite values, coordinate range, degenerate triangles, vertex compaction, bounds).
#include "svo/bake/import.h"

#include <algorithm>
#include <array>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <new>
#include <sstream>
#include <stdexcept>
#include <system_error>

#include "import_internal.h"

namespace svo::bake {
namespace detail {

bool ImportProgress::poll(double fraction) {
  if (p_ == nullptr) return true;
  fraction = std::clamp(fraction, 0.0, 1.0);
  return p_->poll(static_cast<float>(begin_ + (end_ - begin_) * fraction));
}

Error ImportProgress::cancelled() const {
  return Error::make(ErrorCode::Cancelled, file_ + ": import cancelled");
}

Error readFileHead(const std::string& path, std::size_t max_bytes, std::vector<std::uint8_t>* head,
                   std::uint64_t* file_size) {
  head->clear();
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return Error::make(ErrorCode::IoError,
                       path + ": cannot open for reading (" + std::strerror(errno) + ")");
  }
  in.seekg(0, std::ios::end);
  const std::streamoff size = in.tellg();
  if (size < 0) return Error::make(ErrorCode::IoError, path + ": cannot determine the file size");
  *file_size = static_cast<std::uint64_t>(size);
  in.seekg(0, std::ios::beg);
  head->resize(static_cast<std::size_t>(std::min<std::uint64_t>(*file_size, max_bytes)));
  if (!head->empty() && !in.read(reinterpret_cast<char*>(head->data()), static_cast<std::streamsize>(head->size()))) {
    head->clear();
    return Error::make(ErrorCode::IoError, path + ": read failed");
  }
  return Error::ok();
}

Error readWholeFile(const std::string& path, std::vector<std::uint8_t>* bytes) {
  std::uint64_t size = 0;
  return readFileHead(path, std::numeric_limits<std::size_t>::max(), bytes, &size);
}

Error checkMeshFileKind(const std::string& path, const std::string& ext, const std::vector<std::uint8_t>& head,
                        std::uint64_t file_size) {
  if (file_size == 0) return Error::make(ErrorCode::InvalidInput, path + ": file is empty");
  auto startsWith = [&](const char* magic) {
    const std::size_t n = std::strlen(magic);
    return head.size() >= n && std::memcmp(head.data(), magic, n) == 0;
  };
  // Common binary formats renamed to a mesh extension.
  if (startsWith("\x89PNG") || startsWith("\xFF\xD8\xFF") || startsWith("GIF8") || startsWith("PK\x03\x04") ||
      startsWith("glTF")) {
    return Error::make(ErrorCode::InvalidInput,
                       path + ": not a " + ext + " file (the content is an image, an archive or a GLB)");
  }
  return Error::ok();
}

std::array<float, 4> toLinear(const std::array<float, 4>& c) {
  return {srgbToLinear(c[0]), srgbToLinear(c[1]), srgbToLinear(c[2]), c[3]};
}

Error polygonMeshToScene(const std::string& path, const std::string& ext, const PolygonMesh& mesh, Scene* scene,
                         ImportProgress* progress) {
  // Caught here, not only in finalizeScene: OpenMesh's STL reader merges vertices by value, and
  // NaN breaks that merge (the faces vanish and the reason would be lost); the PLY reader keeps
  // binary NaN coordinates for this check too.
  if (mesh.first_nonfinite >= 0) {
    return Error::make(ErrorCode::InvalidInput,
                       path + ": vertex " + std::to_string(mesh.first_nonfinite) + ": non-finite coordinate (nan/inf)");
  }
  if (mesh.rejected_faces > 0) {
    scene->warnings.push_back(path + ": " + std::to_string(mesh.rejected_faces) +
                              " faces with fewer than 3 vertices or a vertex index out of range were skipped");
  }
  if (!progress->poll(0.5)) return progress->cancelled();

  const std::size_t nf = mesh.face_start.size() - 1;
  const std::size_t nv = mesh.points.size();
  if (nf == 0) {
    return Error::make(ErrorCode::InvalidInput,
                       path + ": no faces (" + std::to_string(nv) + " vertices read" +
                           (mesh.rejected_faces > 0
                                ? "; " + std::to_string(mesh.rejected_faces) +
                                      " faces skipped for a vertex index out of range or fewer than 3 vertices, "
                                      "e.g. faces naming vertices the file does not have)"
                                : "; a point cloud, a line set or not a " + ext + " file)"));
  }

  // Attributes the file gives for some elements only: colours default to white, normals are
  // used only when every vertex has one. STL colour extensions are not read by OpenMesh.
  const bool vcolor = std::any_of(mesh.has_vcolor.begin(), mesh.has_vcolor.end(), [](char c) { return c != 0; });
  const bool fcolor = !vcolor && std::any_of(mesh.has_fcolor.begin(), mesh.has_fcolor.end(), [](char c) { return c != 0; });
  const bool vnormal = std::all_of(mesh.has_vnormal.begin(), mesh.has_vnormal.end(), [](char c) { return c != 0; });

  MeshPart part;
  part.name = "mesh '" + std::filesystem::path(path).filename().string() + "'";
  if (!fcolor) {
    part.positions = mesh.points;
    if (vnormal) part.normals = mesh.vnormal;
    if (vcolor) {
      part.colors.resize(nv);
      for (std::size_t i = 0; i < nv; ++i) part.colors[i] = toLinear(mesh.vcolor[i]);
    }
  }
  for (std::size_t f = 0; f < nf; ++f) {
    if ((f & 0xFFFF) == 0xFFFF && !progress->poll(0.5 + 0.5 * static_cast<double>(f) / static_cast<double>(nf))) {
      return progress->cancelled();
    }
    const std::uint32_t* fv = &mesh.face_vertices[mesh.face_start[f]];
    const std::size_t n = mesh.face_start[f + 1] - mesh.face_start[f];
    for (std::size_t k = 1; k + 1 < n; ++k) {
      if (!fcolor) {
        part.triangles.push_back({fv[0], fv[k], fv[k + 1]});
        continue;
      }
      // Face colours: every triangle gets its own three vertices carrying the face colour.
      const auto base = static_cast<std::uint32_t>(part.positions.size());
      const std::array<float, 4> c = toLinear(mesh.fcolor[f]);
      for (std::uint32_t v : {fv[0], fv[k], fv[k + 1]}) {
        part.positions.push_back(mesh.points[v]);
        part.colors.push_back(c);
        if (vnormal) part.normals.push_back(mesh.vnormal[v]);
      }
      part.triangles.push_back({base, base + 1, base + 2});
      if (part.positions.size() > kImportMaxVertices) {
        return Error::make(ErrorCode::OverBudget, path + ": too many vertices after splitting by face colour");
      }
    }
  }
  scene->stats.meshes = 1;
  scene->stats.scene_nodes = 0;
  scene->parts.push_back(std::move(part));
  return Error::ok();
}

float srgbToLinear(float v) {
  if (v <= 0.04045f) return v / 12.92f;
  return std::pow((v + 0.055f) / 1.055f, 2.4f);
}

std::string lowerExtension(const std::string& path) {
  const std::string ext = std::filesystem::path(path).extension().string();
  std::string lower = ext;
  std::transform(lower.begin(), lower.end(), lower.begin(), [](unsigned char c) {
    return static_cast<char>(std::tolower(c));
  });
  return lower;
}

namespace {

std::string fmt3(const std::array<float, 3>& p) {
  std::ostringstream s;
  s.precision(9);
  s << "(" << p[0] << ", " << p[1] << ", " << p[2] << ")";
  return s.str();
}

bool coordinateOk(float v) {
  return std::isfinite(v) && std::fabs(static_cast<double>(v)) <= kImportMaxCoordinate;
}

// A triangle is degenerate when its height is below float precision relative to its longest
// edge: |cross(e1, e2)| <= 2^-23 * longest_edge^2 (this includes exactly zero area, repeated
// indices and coincident or collinear vertices).
bool degenerate(const std::array<float, 3>& a, const std::array<float, 3>& b,
                const std::array<float, 3>& c) {
  double e1[3], e2[3], e3[3];
  for (int i = 0; i < 3; ++i) {
    e1[i] = static_cast<double>(b[i]) - a[i];
    e2[i] = static_cast<double>(c[i]) - a[i];
    e3[i] = static_cast<double>(c[i]) - b[i];
  }
  const double cx = e1[1] * e2[2] - e1[2] * e2[1];
  const double cy = e1[2] * e2[0] - e1[0] * e2[2];
  const double cz = e1[0] * e2[1] - e1[1] * e2[0];
  const double cross = std::sqrt(cx * cx + cy * cy + cz * cz);
  const double l1 = e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2];
  const double l2 = e2[0] * e2[0] + e2[1] * e2[1] + e2[2] * e2[2];
  const double l3 = e3[0] * e3[0] + e3[1] * e3[1] + e3[2] * e3[2];
  const double longest2 = std::max({l1, l2, l3});
  if (!(longest2 > 0.0)) return true;
  return cross <= longest2 * (1.0 / 8388608.0);
}

}  // namespace

bool degenerateTriangle(const std::array<float, 3>& a, const std::array<float, 3>& b, const std::array<float, 3>& c) {
  return degenerate(a, b, c);
}
bool importCoordinateOk(float v) { return coordinateOk(v); }

Error finalizeScene(const std::string& path, Scene* scene, ImportProgress* progress, bool allow_empty) {
  std::uint64_t total = 0;
  for (const MeshPart& part : scene->parts) total += part.triangles.size();
  if (total > kImportMaxTriangles) {
    return Error::make(ErrorCode::OverBudget,
                       path + ": " + std::to_string(total) + " triangles exceed the import limit of " +
                           std::to_string(kImportMaxTriangles));
  }

  std::uint64_t done = 0;
  std::uint64_t degenerate_total = 0;
  std::vector<MeshPart> kept;
  kept.reserve(scene->parts.size());
  std::array<float, 3> lo{std::numeric_limits<float>::max(), std::numeric_limits<float>::max(),
                          std::numeric_limits<float>::max()};
  std::array<float, 3> hi{-lo[0], -lo[1], -lo[2]};

  for (MeshPart& part : scene->parts) {
    const std::string where = path + ": " + part.name + ": ";
    const std::size_t nv = part.positions.size();
    if (nv > kImportMaxVertices) {
      return Error::make(ErrorCode::OverBudget, where + std::to_string(nv) +
                                                    " vertices exceed the import limit of " +
                                                    std::to_string(kImportMaxVertices));
    }
    if ((!part.normals.empty() && part.normals.size() != nv) ||
        (!part.colors.empty() && part.colors.size() != nv) ||
        (!part.uvs.empty() && part.uvs.size() != nv)) {
      return Error::make(ErrorCode::Internal, where + "attribute arrays differ in length");
    }
    for (std::size_t i = 0; i < nv; ++i) {
      const auto& p = part.positions[i];
      if (!coordinateOk(p[0]) || !coordinateOk(p[1]) || !coordinateOk(p[2])) {
        const bool finite = std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]);
        return Error::make(ErrorCode::InvalidInput,
                           where + "vertex " + std::to_string(i) + " has a " +
                               (finite ? "coordinate beyond +-1e15 " : "non-finite coordinate (nan/inf) ") +
                               fmt3(p) + " (world space)");
      }
    }
    if (!part.normals.empty()) {
      std::size_t bad = 0;
      for (auto& n : part.normals) {
        const double len = std::sqrt(static_cast<double>(n[0]) * n[0] +
                                     static_cast<double>(n[1]) * n[1] +
                                     static_cast<double>(n[2]) * n[2]);
        if (!std::isfinite(len) || !(len > 1e-20)) {
          ++bad;
          continue;
        }
        for (float& c : n) c = static_cast<float>(c / len);
      }
      if (bad > 0) {
        scene->warnings.push_back(where + std::to_string(bad) +
                                  " normals are zero or non-finite; normals of this part ignored");
        part.normals.clear();
      }
    }
    if (!part.colors.empty()) {
      bool clamped = false;
      for (std::size_t i = 0; i < nv; ++i) {
        for (float& c : part.colors[i]) {
          if (!std::isfinite(c)) {
            return Error::make(ErrorCode::InvalidInput,
                               where + "vertex " + std::to_string(i) + " has a non-finite colour");
          }
          if (c < 0.0f || c > 1.0f) {
            clamped = true;
            c = std::clamp(c, 0.0f, 1.0f);
          }
        }
      }
      if (clamped) scene->warnings.push_back(where + "vertex colours outside [0,1] clamped");
    }
    for (std::size_t i = 0; i < part.uvs.size(); ++i) {
      if (!std::isfinite(part.uvs[i][0]) || !std::isfinite(part.uvs[i][1])) {
        return Error::make(ErrorCode::InvalidInput,
                           where + "vertex " + std::to_string(i) + " has a non-finite texcoord");
      }
    }

    // Drop degenerate triangles, then keep only referenced vertices (in their original order).
    std::vector<std::array<std::uint32_t, 3>> tris;
    tris.reserve(part.triangles.size());
    std::uint64_t dropped = 0;
    for (std::size_t t = 0; t < part.triangles.size(); ++t) {
      if ((++done & 0xFFFF) == 0 && !progress->poll(static_cast<double>(done) /
                                                    static_cast<double>(std::max<std::uint64_t>(total, 1)))) {
        return progress->cancelled();
      }
      const auto& tri = part.triangles[t];
      if (tri[0] >= nv || tri[1] >= nv || tri[2] >= nv) {
        return Error::make(ErrorCode::InvalidInput,
                           where + "triangle " + std::to_string(t) + " has a vertex index >= " +
                               std::to_string(nv) + " (the vertex count)");
      }
      if (degenerate(part.positions[tri[0]], part.positions[tri[1]], part.positions[tri[2]])) {
        ++dropped;
        continue;
      }
      tris.push_back(tri);
    }
    degenerate_total += dropped;
    if (dropped > 0) {
      scene->warnings.push_back(where + std::to_string(dropped) + " of " +
                                std::to_string(part.triangles.size()) +
                                " triangles are degenerate (zero area) and were dropped");
    }
    if (tris.empty()) continue;

    std::vector<char> used(nv, 0);
    for (const auto& tri : tris)
      for (std::uint32_t v : tri) used[v] = 1;
    std::vector<std::uint32_t> remap(nv, std::numeric_limits<std::uint32_t>::max());
    std::uint32_t next = 0;
    for (std::size_t i = 0; i < nv; ++i)
      if (used[i]) remap[i] = next++;

    MeshPart out;
    out.name = std::move(part.name);
    out.material = part.material;
    out.positions.reserve(next);
    for (std::size_t i = 0; i < nv; ++i) {
      if (!used[i]) continue;
      out.positions.push_back(part.positions[i]);
      if (!part.normals.empty()) out.normals.push_back(part.normals[i]);
      if (!part.colors.empty()) out.colors.push_back(part.colors[i]);
      if (!part.uvs.empty()) out.uvs.push_back(part.uvs[i]);
      for (int k = 0; k < 3; ++k) {
        lo[k] = std::min(lo[k], part.positions[i][k]);
        hi[k] = std::max(hi[k], part.positions[i][k]);
      }
    }
    out.triangles.reserve(tris.size());
    for (const auto& tri : tris) out.triangles.push_back({remap[tri[0]], remap[tri[1]], remap[tri[2]]});
    scene->stats.triangles += out.triangles.size();
    kept.push_back(std::move(out));
  }

  scene->parts = std::move(kept);
  scene->stats.degenerate_triangles = degenerate_total;
  if (scene->stats.triangles == 0 && allow_empty) return Error::ok();
  if (scene->stats.triangles == 0) {
    return Error::make(ErrorCode::InvalidInput,
                       path + ": no non-degenerate triangles (" + std::to_string(degenerate_total) +
                           " degenerate triangles dropped)");
  }
  scene->bounds_min = lo;
  scene->bounds_max = hi;
  return Error::ok();
}

}  // namespace detail

const std::vector<std::string>& supportedImportExtensions() {
  static const std::vector<std::string> exts{".obj", ".ply", ".off", ".stl", ".gltf", ".glb"};
  return exts;
}

const std::vector<std::string>& supportedImportFormats() {
  static const std::vector<std::string> formats{"gltf", "glb", "obj", "ply", "off", "stl"};
  return formats;
}

bool isSupportedExtension(const std::string& path) {
  const std::string ext = detail::lowerExtension(path);
  const auto& all = supportedImportExtensions();
  return std::find(all.begin(), all.end(), ext) != all.end();
}

std::string sniffMeshFormat(const std::uint8_t* head, std::size_t n, std::uint64_t file_size) {
  auto at = [&](std::size_t i, const char* magic) {
    const std::size_t len = std::strlen(magic);
    return n >= i + len && std::memcmp(head + i, magic, len) == 0;
  };
  if (at(0, "glTF")) return "glb";
  if (n >= 84) {  // binary STL: 80-byte header, uint32 triangle count, 50 bytes per triangle
    std::uint32_t count = 0;
    std::memcpy(&count, head + 80, 4);
    if (84 + 50ull * count == file_size) return "stl";
  }
  if (at(0, "ply\n") || at(0, "ply\r\n")) return "ply";
  // Text formats: the first statement after blank lines and '#' comments (and a UTF-8 BOM).
  std::size_t i = at(0, "\xEF\xBB\xBF") ? 3 : 0;
  auto space = [](std::uint8_t c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n'; };
  while (i < n) {
    if (space(head[i])) {
      ++i;
    } else if (head[i] == '#') {
      while (i < n && head[i] != '\n') ++i;
    } else {
      break;
    }
  }
  if (i >= n) return "";
  if (head[i] == '{') return "gltf";
  std::size_t e = i;
  while (e < n && !space(head[e]) && e - i < 16) ++e;
  const std::string word(reinterpret_cast<const char*>(head) + i, e - i);
  if (word == "solid") return "stl";
  if (word.size() >= 3 && word.compare(word.size() - 3, 3, "OFF") == 0 &&
      word.substr(0, word.size() - 3).find_first_not_of("STCN4") == std::string::npos) {
    return "off";
  }
  static const char* const kObj[] = {"v", "vt", "vn", "vp", "f", "o", "g", "s", "mtllib", "usemtl", "l", "p"};
  if (e < n && (head[e] == ' ' || head[e] == '\t')) {
    for (const char* k : kObj) {
      if (word == k) return "obj";
    }
  }
  return "";
}

namespace {

std::string upper(std::string s) {
  for (char& c : s) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return s == "GLTF" ? "glTF (JSON)" : s;
}

// " (content looks like OFF; rename it to .off or pass --format off)" when the file's first bytes
// look like another supported format than `format`, else "".
std::string contentHint(const std::string& path, const std::string& format) {
  std::vector<std::uint8_t> head;
  std::uint64_t size = 0;
  if (detail::readFileHead(path, 4096, &head, &size)) return "";
  const std::string seen = sniffMeshFormat(head.data(), head.size(), size);
  // A GLB read as .gltf is fine: the glTF reader goes by the magic.
  if (seen.empty() || seen == format || (format == "gltf" && seen == "glb")) return "";
  return " (content looks like " + upper(seen) + "; rename it to ." + seen + " or pass --format " + seen + ")";
}

Error importImpl(const std::string& path, const std::string& format_option, Scene* scene,
                 detail::ImportProgress* progress) {
  const std::string ext = format_option.empty() ? detail::lowerExtension(path) : "." + format_option;
  if (format_option.empty() && !isSupportedExtension(path)) {
    std::string list;
    for (const auto& e : supportedImportExtensions()) list += (list.empty() ? "" : " ") + e;
    std::string hint;
    std::vector<std::uint8_t> head;
    std::uint64_t size = 0;
    if (!detail::readFileHead(path, 4096, &head, &size)) {
      const std::string seen = sniffMeshFormat(head.data(), head.size(), size);
      if (!seen.empty()) hint = "; the content looks like " + upper(seen) + ": pass --format " + seen;
    }
    return Error::make(ErrorCode::Unsupported, path + ": unsupported file extension '" + printable(ext, 40) +
                                                   "' (supported: " + list + ")" + hint);
  }
  std::error_code ec;
  const auto status = std::filesystem::status(path, ec);
  if (ec || !std::filesystem::exists(status)) {
    return Error::make(ErrorCode::IoError, path + ": cannot open for reading (no such file)");
  }
  if (std::filesystem::is_directory(status)) {
    return Error::make(ErrorCode::IoError, path + ": is a directory, not a mesh file");
  }

  progress->setRange(0.0, 0.8);
  Error err;
  if (ext == ".gltf" || ext == ".glb") {
    err = detail::importGltf(path, ext == ".glb", scene, progress);
  } else if (ext == ".ply") {
    err = detail::importPly(path, scene, progress);
  } else {
    err = detail::importOpenMesh(path, ext, scene, progress);
  }
  if (err.code == ErrorCode::InvalidInput) err.message += contentHint(path, ext.substr(1));
  if (err) return err;
  scene->up_axis = sourceUpAxis("mesh" + ext);  // the format read (--format), not the file name
  progress->setRange(0.8, 1.0);
  return detail::finalizeScene(path, scene, progress);
}

Error instancedImpl(const std::string& path, const std::string& format_option, InstancedScene* out,
                    detail::ImportProgress* progress) {
  const std::string ext = format_option.empty() ? detail::lowerExtension(path) : "." + format_option;
  if (ext != ".gltf" && ext != ".glb") {
    return Error::make(ErrorCode::Unsupported, path + ": only glTF 2.0 files (.gltf, .glb) can be imported as instances; '" +
                                                   printable(ext, 40) + "' files have no node hierarchy");
  }
  std::error_code ec;
  const auto status = std::filesystem::status(path, ec);
  if (ec || !std::filesystem::exists(status)) {
    return Error::make(ErrorCode::IoError, path + ": cannot open for reading (no such file)");
  }
  if (std::filesystem::is_directory(status)) {
    return Error::make(ErrorCode::IoError, path + ": is a directory, not a mesh file");
  }
  progress->setRange(0.0, 0.8);
  Error err = detail::importGltfInstanced(path, ext == ".glb", out, progress);
  if (err.code == ErrorCode::InvalidInput) err.message += contentHint(path, ext.substr(1));
  if (err) return err;

  // Finalise each mesh; meshes left without triangles go, with their instances.
  std::vector<InstancedMesh> kept;
  std::vector<std::size_t> remap(out->meshes.size(), SIZE_MAX);
  std::vector<std::size_t> uses(out->meshes.size(), 0);
  for (const auto& inst : out->instances) ++uses[inst.mesh];
  const double n = static_cast<double>(std::max<std::size_t>(out->meshes.size(), 1));
  for (std::size_t i = 0; i < out->meshes.size(); ++i) {
    InstancedMesh& m = out->meshes[i];
    progress->setRange(0.8 + 0.2 * static_cast<double>(i) / n, 0.8 + 0.2 * static_cast<double>(i + 1) / n);
    if (Error e = detail::finalizeScene(path, &m.scene, progress, /*allow_empty=*/true)) return e;
    for (auto& w : m.scene.warnings) out->warnings.push_back(std::move(w));
    m.scene.warnings.clear();
    if (m.scene.stats.triangles == 0) {
      const std::string label = m.name.empty() ? "mesh #" + std::to_string(m.gltf_mesh) : "mesh '" + printable(m.name, 60) + "'";
      out->warnings.push_back(path + ": " + label + ": no non-degenerate triangles; left out with its " +
                              std::to_string(uses[i]) + (uses[i] == 1 ? " instance" : " instances"));
      continue;
    }
    m.scene.up_axis = sourceUpAxis("mesh" + ext);
    out->stats.triangles += m.scene.stats.triangles;
    out->stats.degenerate_triangles += m.scene.stats.degenerate_triangles;
    out->stats.textures += m.scene.stats.textures;
    ++out->stats.meshes;
    remap[i] = kept.size();
    kept.push_back(std::move(m));
  }
  std::vector<MeshInstance> instances;
  for (auto& inst : out->instances) {
    if (remap[inst.mesh] == SIZE_MAX) continue;
    inst.mesh = remap[inst.mesh];
    instances.push_back(std::move(inst));
  }
  out->meshes = std::move(kept);
  out->instances = std::move(instances);
  if (out->instances.empty()) {
    return Error::make(ErrorCode::InvalidInput, path + ": no node of the default scene places a mesh with non-degenerate triangles");
  }
  out->up_axis = sourceUpAxis("mesh" + ext);
  return Error::ok();
}

}  // namespace

namespace {
// The public import calls' shared frame around an importer `impl(path, format, result, prog)`:
// the format name checked, progress started and ended, exceptions turned into errors, messages
// and warnings made printable and capped, *out replaced only on success. `Result` has warnings.
template <class Result, class Impl>
Error guardedImport(const char* name, const std::string& path, const ImportOptions& options, Result* out,
                    Progress* progress, Impl impl) {
  if (out == nullptr) return Error::make(ErrorCode::InvalidArgument, std::string(name) + ": out is null");
  *out = Result{};
  const auto& formats = supportedImportFormats();
  if (!options.format.empty() && std::find(formats.begin(), formats.end(), options.format) == formats.end()) {
    return Error::make(ErrorCode::InvalidArgument, "unknown import format '" + printable(options.format, 40) +
                                                       "' (gltf, glb, obj, ply, off or stl)");
  }
  if (progress != nullptr) progress->start("import");
  detail::ImportProgress prog(progress, path);
  Result result;
  Error err;
  try {
    err = impl(path, options.format, &result, &prog);
  } catch (const std::bad_alloc&) {
    err = Error::make(ErrorCode::OverBudget, path + ": out of memory while importing");
  } catch (const std::exception& e) {
    err = Error::make(ErrorCode::InvalidInput, path + ": " + printable(e.what(), 200));
  }
  // Each importer escapes what it quotes; this pass makes sure nothing unprintable escapes.
  err.message = printable(err.message);
  if (!err) {
    constexpr std::size_t kMaxWarnings = 200;
    if (result.warnings.size() > kMaxWarnings) {
      const std::size_t more = result.warnings.size() - kMaxWarnings;
      result.warnings.resize(kMaxWarnings);
      result.warnings.push_back(path + ": " + std::to_string(more) + " more warnings not shown");
    }
    for (auto& w : result.warnings) w = printable(w);
    if (progress != nullptr)
      for (const auto& w : result.warnings) progress->warn(w);
    *out = std::move(result);
  }
  if (progress != nullptr) progress->end();
  return err;
}
}  // namespace

Error importInstancedScene(const std::string& path, const ImportOptions& options, InstancedScene* out,
                           Progress* progress) {
  return guardedImport("importInstancedScene", path, options, out, progress, instancedImpl);
}

std::vector<std::string> meshFileStems(const InstancedScene& scene) {
  std::vector<std::string> out;
  std::vector<std::string> taken;  // lower case
  auto lower = [](std::string v) {
    for (char& c : v)
      if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
    return v;
  };
  for (const InstancedMesh& m : scene.meshes) {
    std::string stem;
    for (char c : m.name) {
      const bool keep = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' || c == '-';
      stem.push_back(keep ? c : '_');
    }
    const auto first = stem.find_first_not_of('_');
    stem = first == std::string::npos ? std::string() : stem.substr(first);
    if (stem.size() > 48) stem.resize(48);
    while (!stem.empty() && stem.back() == '_') stem.pop_back();
    if (stem.empty()) stem = "mesh" + std::to_string(m.gltf_mesh);
    std::string candidate = stem;
    for (int k = 2; std::find(taken.begin(), taken.end(), lower(candidate)) != taken.end(); ++k) {
      candidate = stem + "_" + std::to_string(k);
    }
    taken.push_back(lower(candidate));
    out.push_back(candidate);
  }
  return out;
}

format::UpAxis sourceUpAxis(const std::string& path) {
  return detail::lowerExtension(path) == ".stl" ? format::UpAxis::PosZ : format::UpAxis::PosY;
}

Error importScene(const std::string& path, Scene* out, Progress* progress) {
  return importScene(path, ImportOptions{}, out, progress);
}

Error importScene(const std::string& path, const ImportOptions& options, Scene* out, Progress* progress) {
  return guardedImport("importScene", path, options, out, progress, importImpl);
}

}  // namespace svo::bake
