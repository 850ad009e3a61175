// import_openmesh.cpp: OBJ, OFF and STL through OpenMesh, into a PolygonMesh that
// polygonMeshToScene (import.cpp) turns into one MeshPart. PLY has its own reader (import_ply.cpp).
// GCC 12 reports -Wmaybe-uninitialized inside OpenMesh's property vectors (VectorT default
// constructors leave storage uninitialised by design); the flow analysis runs after inlining, so
// the system-header exemption does not apply and the pragma has to cover this whole file.
#if defined(__GNUC__) && !defined(__clang__)  // clang has no such warning (and -Werror rejects the name)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
#include <OpenMesh/Core/IO/MeshIO.hh>
#include <OpenMesh/Core/Mesh/PolyMesh_ArrayKernelT.hh>
#include <OpenMesh/Core/System/omstream.hh>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <limits>
#include <fstream>
#include <iostream>
#include <mutex>
#include <sstream>

#include <unistd.h>

#include "import_internal.h"
#include "openmesh_log.h"
#include "svo/bake/import.h"

namespace svo::bake::detail {
namespace {

struct MeshTraits : public OpenMesh::DefaultTraits {
  using Point = OpenMesh::Vec3f;
  using Normal = OpenMesh::Vec3f;
  using Color = OpenMesh::Vec4f;  // OpenMesh scales 8-bit colours to [0,1] on conversion
};
using PolyMesh = OpenMesh::PolyMesh_ArrayKernelT<MeshTraits>;

// Why a coordinate token of an OBJ or OFF file is refused, or "" when it is a number OpenMesh
// reads into a float like we do: "non-finite coordinate (nan/inf) 'nan'" for nan, inf, infinity
// (and decimal literals beyond a double), "coordinate '1e39' is beyond +-1e15" for finite values a
// float cannot hold (OpenMesh's stream read fails on them), "coordinate 'x1' does not parse as a
// number" otherwise. Hexadecimal floats are refused: the C++ stream OpenMesh reads with does not
// take them.
std::string badCoordinate(const std::string& tok) {
  const std::string shown = "'" + printable(tok, 32) + "'";
  errno = 0;
  char* end = nullptr;
  const double v = tok.empty() ? 0.0 : std::strtod(tok.c_str(), &end);
  if (tok.empty() || end != tok.c_str() + tok.size() || tok.find_first_of("xX") != std::string::npos) {
    return "coordinate " + shown + " does not parse as a number";
  }
  if (!std::isfinite(v)) return "non-finite coordinate (nan/inf) " + shown;
  if (std::fabs(v) > static_cast<double>(std::numeric_limits<float>::max())) {
    return "coordinate " + shown + " is beyond +-1e15";
  }
  return "";
}

// Checks an OFF header: OpenMesh reserves memory for the vertex and face counts before reading
// them, so a truncated or corrupt count would allocate gigabytes.
Error checkOffHeader(const std::string& path, const std::vector<std::uint8_t>& head, std::uint64_t file_size) {
  const std::string text(head.begin(), head.end());
  std::istringstream in(text);
  auto bad = [&](const std::string& why) {
    return Error::make(ErrorCode::InvalidInput, path + ": OFF header: " + why);
  };
  std::string tok;
  auto next = [&]() -> bool {  // next token, skipping # comments
    while (in >> tok) {
      if (tok[0] != '#') return true;
      std::string rest;
      std::getline(in, rest);
    }
    return false;
  };
  if (!next()) return bad("missing");
  if (tok.size() < 3 || tok.compare(tok.size() - 3, 3, "OFF") != 0 ||
      tok.substr(0, tok.size() - 3).find_first_not_of("STCN4") != std::string::npos) {
    return bad("the first word must be [ST][C][N][4]OFF, not '" + printable(tok, 20) + "'");
  }
  const std::streampos after_magic = in.tellg();
  if (next() && tok == "BINARY") {
    return Error::make(ErrorCode::Unsupported, path + ": binary OFF files are not supported");
  }
  in.clear();
  in.seekg(after_magic);
  long long counts[3] = {-1, -1, -1};
  for (long long& c : counts) {
    if (!next()) return bad("the vertex, face and edge counts are missing (truncated file)");
    try {
      std::size_t used = 0;
      c = std::stoll(tok, &used);
      if (used != tok.size()) c = -1;
    } catch (const std::exception&) {
      c = -1;
    }
    if (c < 0) return bad("'" + printable(tok, 20) + "' is not a count");
  }
  const auto nv = static_cast<std::uint64_t>(counts[0]);
  const auto nf = static_cast<std::uint64_t>(counts[1]);
  const std::streampos pos = in.tellg();
  const std::uint64_t used = pos < 0 ? head.size() : static_cast<std::uint64_t>(pos);
  // "x y z" needs at least 5 bytes, a face "3 a b c" at least 7 (plus separators between lines).
  // Checked before the import limits: a count the file cannot hold is a malformed file (exit 3),
  // not a budget problem. Counts up to 2^63 cannot overflow `need` once bounded by the file size.
  const bool absurd = nv > file_size || nf > file_size;
  const std::uint64_t need = absurd ? 0 : nv * 5 + nf * 7;
  if (absurd || file_size - std::min<std::uint64_t>(used, file_size) < need) {
    return Error::make(ErrorCode::InvalidInput,
                       path + ": OFF truncated: the header promises " + std::to_string(nv) + " vertices and " +
                           std::to_string(nf) + " faces (" +
                           (absurd ? "more than the file's " + std::to_string(file_size) + " bytes"
                                   : "at least " + std::to_string(need) + " bytes") +
                           "), the file has " + std::to_string(file_size - std::min<std::uint64_t>(used, file_size)) +
                           " after the header");
  }
  if (nv > kImportMaxVertices || nf > kImportMaxTriangles) {
    return Error::make(ErrorCode::OverBudget, path + ": OFF header promises " + std::to_string(nv) +
                                                  " vertices and " + std::to_string(nf) +
                                                  " faces, over the import limits");
  }
  return Error::ok();
}

// OpenMesh's ASCII OFF reader keeps going after its stream fails and then reuses the last vertex
// count it read for every remaining face (the header's vertex count when no face count was read
// yet); a face count of "-1" reads as 4294967295. So a vertex line that does not parse
// ("0 1r 2"), a face list cut short or a negative face count makes it build faces of thousands
// to billions of stale vertex indices before our importer sees them (minutes, gigabytes; found
// by fuzz_import_mesh). This pass reads the file with the same stream operations as OpenMesh and
// rejects it at the first read that fails, or at a face listing more vertices than the file has.
Error checkOffBody(const std::string& path) {
  std::ifstream in(path);  // text mode, as OpenMesh opens it
  if (!in) return Error::make(ErrorCode::IoError, path + ": cannot open for reading");
  auto bad = [&](const std::string& why) { return Error::make(ErrorCode::InvalidInput, path + ": OFF " + why); };
  std::string header, rest;
  std::getline(in, header);
  std::size_t p = header.compare(0, 2, "ST") == 0 ? 2 : 0;
  const bool colors = p < header.size() && header[p] == 'C';
  if (colors) ++p;
  const bool normals = p < header.size() && header[p] == 'N';
  unsigned nv = 0, nf = 0, ne = 0;
  in >> nv >> nf >> ne;
  if (in.fail()) return bad("header: the vertex, face and edge counts do not parse");
  float x = 0;
  for (unsigned i = 0; i < nv && !in.eof(); ++i) {
    const std::streampos start = in.tellg();
    in >> x >> x >> x;
    if (normals) in >> x >> x >> x;
    if (in.fail()) {
      // Say which value failed and why: read the same values again as words.
      in.clear();
      in.seekg(start);
      std::string word;
      for (int k = 0; k < (normals ? 6 : 3); ++k) {
        if (!(in >> word)) return bad("vertex " + std::to_string(i) + ": fewer than 3 coordinates (truncated file)");
        const std::string why = badCoordinate(word);
        if (!why.empty()) return bad("vertex " + std::to_string(i) + ": " + (k < 3 ? why : "normal " + why));
      }
      return bad("vertex " + std::to_string(i) + ": the coordinates do not parse as numbers");
    }
    std::getline(in, rest);
  }
  for (unsigned i = 0; i < nf; ++i) {
    unsigned n = 0, index = 0;
    in >> n;
    if (in.fail()) return bad("face " + std::to_string(i) + ": no vertex count (truncated or malformed)");
    if (n > nv) {
      return bad("face " + std::to_string(i) + " lists " + std::to_string(n) + " vertices, more than the file's " +
                 std::to_string(nv));
    }
    for (unsigned j = 0; j < n; ++j) in >> index;
    if (in.fail()) return bad("face " + std::to_string(i) + ": a vertex index does not parse (truncated or malformed)");
    if (colors) std::getline(in, rest);
  }
  return Error::ok();
}

// Face lines OpenMesh would skip or mishandle are refused before it runs, with the line number:
// * a face vertex that starts with '/' (a texture or normal index before any position index, e.g.
//   "f /3" or "f //2 1 2"): OpenMesh's OBJ reader asserts on it (and so aborts the process in
//   Debian's build). OBJ requires every face vertex to start with its position index ("v",
//   "v/vt", "v//vn", "v/vt/vn");
// * a face with fewer than 3 vertices (OBJ has 'l' and 'p' for lines and points);
// * a position index that is 0, that does not parse, or that names no vertex: positive indices
//   count from 1 over all 'v' lines of the file, negative ones back from the last 'v' line read
//   so far. OpenMesh would silently skip such faces (assimp's invalid/malformed.obj).
Error checkObjFaces(const std::string& path) {
  auto isVertexLine = [](const std::string& line) {
    const std::size_t i = line.find_first_not_of(" \t");
    return i != std::string::npos && i + 1 < line.size() && line[i] == 'v' && (line[i + 1] == ' ' || line[i + 1] == '\t');
  };
  std::uint64_t total = 0;
  {
    std::ifstream in(path, std::ios::binary);
    if (!in) return Error::make(ErrorCode::IoError, path + ": cannot open for reading");
    std::string line;
    while (std::getline(in, line)) total += isVertexLine(line) ? 1 : 0;
    if (in.bad()) return Error::make(ErrorCode::IoError, path + ": read failed");
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) return Error::make(ErrorCode::IoError, path + ": cannot open for reading");
  std::string line, key, vertex;
  std::uint64_t number = 0, seen = 0;
  while (std::getline(in, line)) {
    ++number;
    if (isVertexLine(line)) {
      // OpenMesh skips a vertex whose coordinates do not read as floats, which would shift the
      // index of every later vertex; refuse it instead, saying which value and why (vertices are
      // numbered from 1, as OBJ faces name them).
      std::istringstream ls(line);
      std::string word;
      ls >> key;
      for (int k = 0; k < 3; ++k) {
        if (!(ls >> word)) {
          return Error::make(ErrorCode::InvalidInput, path + ": line " + std::to_string(number) + ": vertex " +
                                                          std::to_string(seen + 1) + " has fewer than 3 coordinates");
        }
        const std::string why = badCoordinate(word);
        if (!why.empty()) {
          return Error::make(ErrorCode::InvalidInput,
                             path + ": line " + std::to_string(number) + ": vertex " + std::to_string(seen + 1) + ": " + why);
        }
      }
      ++seen;
      continue;
    }
    std::istringstream ls(line);
    if (!(ls >> key) || key != "f") continue;
    auto bad = [&](const std::string& reason) {
      return Error::make(ErrorCode::InvalidInput, path + ": line " + std::to_string(number) + ": " + reason);
    };
    unsigned count = 0;
    while (ls >> vertex) {
      ++count;
      const std::string shown = "face vertex '" + printable(vertex, 32) + "'";
      if (vertex[0] == '/') return bad(shown + " has no position index");
      const std::string index = vertex.substr(0, vertex.find('/'));
      errno = 0;
      char* end = nullptr;
      const long long v = std::strtoll(index.c_str(), &end, 10);
      if (index.empty() || *end != '\0' || errno == ERANGE) return bad(shown + ": the position index does not parse");
      const bool inRange = v > 0 ? static_cast<std::uint64_t>(v) <= total
                                 : v < 0 && static_cast<std::uint64_t>(-(v + 1)) < seen;
      if (!inRange) {
        return bad(shown + ": position index " + std::to_string(v) + " names no vertex (the file has " +
                   std::to_string(total) + " vertices, " + std::to_string(seen) + " before this line)");
      }
    }
    if (count < 3) return bad("face with " + std::to_string(count) + " vertices (at least 3 needed)");
  }
  if (in.bad()) return Error::make(ErrorCode::IoError, path + ": read failed");
  return Error::ok();
}

// ASCII STL "vertex x y z" lines: OpenMesh's reader gives no reason for a value that is not a
// number, so each is checked first (vertices numbered from 0 in file order, three per facet).
Error checkStlAsciiVertices(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Error::make(ErrorCode::IoError, path + ": cannot open for reading");
  std::string line, word;
  std::uint64_t number = 0, vertex = 0;
  while (std::getline(in, line)) {
    ++number;
    std::istringstream ls(line);
    if (!(ls >> word) || word != "vertex") continue;
    for (int k = 0; k < 3; ++k) {
      std::string why = ls >> word ? badCoordinate(word) : std::string("fewer than 3 coordinates");
      if (!why.empty()) {
        return Error::make(ErrorCode::InvalidInput, path + ": line " + std::to_string(number) + ": vertex " +
                                                        std::to_string(vertex) + ": " + why);
      }
    }
    ++vertex;
  }
  if (in.bad()) return Error::make(ErrorCode::IoError, path + ": read failed");
  return Error::ok();
}

// Cheap content checks OpenMesh does not make (it reads a truncated binary STL as ASCII and
// accepts anything as an OBJ); they give a precise reason instead of "no faces".
Error precheck(const std::string& path, const std::string& ext, const std::vector<std::uint8_t>& head,
               std::uint64_t file_size) {
  if (Error e = checkMeshFileKind(path, ext, head, file_size)) return e;
  auto startsWith = [&](const char* magic) {
    const std::size_t n = std::strlen(magic);
    return head.size() >= n && std::memcmp(head.data(), magic, n) == 0;
  };
  if (ext == ".off") {
    if (Error e = checkOffHeader(path, head, file_size)) return e;
    if (Error e = checkOffBody(path)) return e;
  }
  if (ext == ".obj") {
    if (Error e = checkObjFaces(path)) return e;
  }
  if (ext == ".stl" && startsWith("solid")) {
    std::uint32_t n = 0;
    if (head.size() >= 84) std::memcpy(&n, head.data() + 80, 4);
    const bool binary_size = head.size() >= 84 && 84 + 50ull * n == file_size;  // a binary STL saying "solid"
    if (!binary_size) {
      if (Error e = checkStlAsciiVertices(path)) return e;
    }
  }
  if (ext == ".stl" && !startsWith("solid")) {
    // Binary STL: 80-byte header, uint32 count, 50 bytes per triangle.
    if (file_size < 84) {
      return Error::make(ErrorCode::InvalidInput, path + ": binary STL shorter than its 84-byte header");
    }
    std::uint32_t n = 0;
    std::memcpy(&n, head.data() + 80, 4);
    const std::uint64_t expect = 84 + 50ull * n;
    if (file_size < expect) {
      return Error::make(ErrorCode::InvalidInput,
                         path + ": binary STL truncated: header promises " + std::to_string(n) +
                             " triangles (" + std::to_string(expect) + " bytes), file has " +
                             std::to_string(file_size) + " bytes");
    }
  }
  return Error::ok();
}

// Receives what OpenMesh's readers parse, in plain arrays. Using OpenMesh's own ImporterT into a
// PolyMesh would (a) leave attributes of vertices the file gives none uninitialised (VectorT's
// default constructor does not initialise), (b) split non-manifold faces off onto new vertices
// whose colour and normal are never set, and (c) reserve() whatever counts a header claims. Here
// every vertex and face gets a "has attribute" flag, faces are kept as the file lists them and
// reserve() is ignored.
class CollectImporter : public OpenMesh::IO::BaseImporter, public PolygonMesh {
 public:
  using VH = OpenMesh::VertexHandle;
  using FH = OpenMesh::FaceHandle;
  using HH = OpenMesh::HalfedgeHandle;
  using EH = OpenMesh::EdgeHandle;

  CollectImporter() {
    // Readers query the kernel for which properties the target has; a mesh with them requested
    // and no elements answers "yes" and is never written to.
    probe_.request_vertex_normals();
    probe_.request_vertex_colors();
    probe_.request_face_colors();
  }

  bool too_many = false;

  VH add_vertex(const OpenMesh::Vec3f& p) override {
    if (points.size() >= kImportMaxVertices) {
      too_many = true;
      return VH();
    }
    if (first_nonfinite < 0 && !(std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2])))
      first_nonfinite = static_cast<std::int64_t>(points.size());
    points.push_back({p[0], p[1], p[2]});
    vnormal.push_back({0, 0, 0});
    vcolor.push_back({1, 1, 1, 1});
    has_vnormal.push_back(0);
    has_vcolor.push_back(0);
    return VH(static_cast<int>(points.size() - 1));
  }
  VH add_vertex(const OpenMesh::Vec3d& p) override {
    // Keep the double through the float cast; finalizeScene rejects coordinates beyond 1e15.
    return add_vertex(OpenMesh::Vec3f(static_cast<float>(p[0]), static_cast<float>(p[1]), static_cast<float>(p[2])));
  }
  VH add_vertex() override { return add_vertex(OpenMesh::Vec3f(0, 0, 0)); }
  HH add_edge(VH, VH) override { return HH(); }
  FH add_face(const VHandles& idx) override {
    if (idx.size() < 3) {
      ++rejected_faces;
      return FH();
    }
    for (const VH& v : idx) {
      if (!valid(v)) {
        ++rejected_faces;
        return FH();
      }
    }
    if (face_vertices.size() + idx.size() > 3 * kImportMaxTriangles) {
      too_many = true;
      return FH();
    }
    for (const VH& v : idx) face_vertices.push_back(static_cast<std::uint32_t>(v.idx()));
    face_start.push_back(static_cast<std::uint32_t>(face_vertices.size()));
    fcolor.push_back({1, 1, 1, 1});
    has_fcolor.push_back(0);
    return FH(static_cast<int>(fcolor.size() - 1));
  }
  FH add_face(HH) override { return FH(); }
  void add_face_texcoords(FH, VH, const std::vector<OpenMesh::Vec2f>&) override {}
  void add_face_texcoords(FH, VH, const std::vector<OpenMesh::Vec3f>&) override {}
  void set_face_texindex(FH, int) override {}
  void set_point(VH v, const OpenMesh::Vec3f& p) override {
    if (valid(v)) points[static_cast<std::size_t>(v.idx())] = {p[0], p[1], p[2]};
  }
  void set_halfedge(VH, HH) override {}
  void set_normal(VH v, const OpenMesh::Vec3f& n) override {
    if (!valid(v)) return;
    vnormal[static_cast<std::size_t>(v.idx())] = {n[0], n[1], n[2]};
    has_vnormal[static_cast<std::size_t>(v.idx())] = 1;
  }
  void set_normal(VH v, const OpenMesh::Vec3d& n) override {
    set_normal(v, OpenMesh::Vec3f(static_cast<float>(n[0]), static_cast<float>(n[1]), static_cast<float>(n[2])));
  }
  void set_color(VH v, const OpenMesh::Vec3uc& c) override { vertexColor(v, {c[0] / 255.0f, c[1] / 255.0f, c[2] / 255.0f, 1}); }
  void set_color(VH v, const OpenMesh::Vec4uc& c) override {
    vertexColor(v, {c[0] / 255.0f, c[1] / 255.0f, c[2] / 255.0f, c[3] / 255.0f});
  }
  void set_color(VH v, const OpenMesh::Vec3f& c) override { vertexColor(v, {c[0], c[1], c[2], 1}); }
  void set_color(VH v, const OpenMesh::Vec4f& c) override { vertexColor(v, {c[0], c[1], c[2], c[3]}); }
  void set_texcoord(VH, const OpenMesh::Vec2f&) override {}
  void set_status(VH, const OpenMesh::Attributes::StatusInfo&) override {}
  void set_next(HH, HH) override {}
  void set_face(HH, FH) override {}
  void request_face_texcoords2D() override {}
  void set_texcoord(HH, const OpenMesh::Vec2f&) override {}
  void set_texcoord(VH, const OpenMesh::Vec3f&) override {}
  void set_texcoord(HH, const OpenMesh::Vec3f&) override {}
  void set_status(HH, const OpenMesh::Attributes::StatusInfo&) override {}
  void set_color(EH, const OpenMesh::Vec3uc&) override {}
  void set_color(EH, const OpenMesh::Vec4uc&) override {}
  void set_color(EH, const OpenMesh::Vec3f&) override {}
  void set_color(EH, const OpenMesh::Vec4f&) override {}
  void set_status(EH, const OpenMesh::Attributes::StatusInfo&) override {}
  void set_normal(FH, const OpenMesh::Vec3f&) override {}
  void set_normal(FH, const OpenMesh::Vec3d&) override {}
  void set_color(FH f, const OpenMesh::Vec3uc& c) override { faceColor(f, {c[0] / 255.0f, c[1] / 255.0f, c[2] / 255.0f, 1}); }
  void set_color(FH f, const OpenMesh::Vec4uc& c) override {
    faceColor(f, {c[0] / 255.0f, c[1] / 255.0f, c[2] / 255.0f, c[3] / 255.0f});
  }
  void set_color(FH f, const OpenMesh::Vec3f& c) override { faceColor(f, {c[0], c[1], c[2], 1}); }
  void set_color(FH f, const OpenMesh::Vec4f& c) override { faceColor(f, {c[0], c[1], c[2], c[3]}); }
  void set_status(FH, const OpenMesh::Attributes::StatusInfo&) override {}
  void add_texture_information(int, std::string) override {}
  OpenMesh::BaseKernel* kernel() override { return &probe_; }
  bool is_triangle_mesh() const override { return false; }
  void reserve(unsigned int, unsigned int, unsigned int) override {}
  size_t n_vertices() const override { return points.size(); }
  size_t n_faces() const override { return fcolor.size(); }
  size_t n_edges() const override { return 0; }

 private:
  bool valid(VH v) const { return v.idx() >= 0 && static_cast<std::size_t>(v.idx()) < points.size(); }
  void vertexColor(VH v, const std::array<float, 4>& c) {
    if (!valid(v)) return;
    vcolor[static_cast<std::size_t>(v.idx())] = c;
    has_vcolor[static_cast<std::size_t>(v.idx())] = 1;
  }
  void faceColor(FH f, const std::array<float, 4>& c) {
    if (f.idx() < 0 || static_cast<std::size_t>(f.idx()) >= fcolor.size()) return;
    fcolor[static_cast<std::size_t>(f.idx())] = c;
    has_fcolor[static_cast<std::size_t>(f.idx())] = 1;
  }

  PolyMesh probe_;
};

// A private temporary directory with "input<ext>", a symbolic link to the file, for OpenMesh to
// read a file whose extension is not its format. For an OBJ, the material libraries its
// "mtllib" lines name (plain file names beside it) are linked too, so that OpenMesh finds them.
// The destructor removes the links and the directory.
class FormatAlias {
 public:
  FormatAlias() = default;
  FormatAlias(const FormatAlias&) = delete;
  FormatAlias& operator=(const FormatAlias&) = delete;
  ~FormatAlias() {
    for (const std::string& l : links_) ::unlink(l.c_str());
    if (!dir_.empty()) ::rmdir(dir_.c_str());
  }
  const std::string& name() const { return name_; }

  Error make(const std::string& path, const std::string& ext) {
    std::error_code ec;
    const std::filesystem::path target = std::filesystem::absolute(path, ec);
    if (ec) return Error::make(ErrorCode::IoError, path + ": cannot resolve the path (" + ec.message() + ")");
    const char* tmp = std::getenv("TMPDIR");
    std::string tmpl = std::string(tmp != nullptr && *tmp != '\0' ? tmp : "/tmp") + "/svo-import-XXXXXX";
    std::vector<char> buf(tmpl.begin(), tmpl.end());
    buf.push_back('\0');
    if (::mkdtemp(buf.data()) == nullptr) {
      return Error::make(ErrorCode::IoError, path + ": cannot create a temporary directory to read it as " + ext +
                                                 " (" + std::strerror(errno) + ")");
    }
    dir_ = buf.data();
    if (!link(target.string(), dir_ + "/input" + ext)) {
      return Error::make(ErrorCode::IoError, path + ": cannot link it to read it as " + ext + " (" +
                                                 std::strerror(errno) + ")");
    }
    name_ = dir_ + "/input" + ext;
    if (ext == ".obj") {
      std::ifstream in(path, std::ios::binary);
      std::string line, key, lib;
      while (std::getline(in, line)) {
        std::istringstream ls(line);
        if (!(ls >> key) || key != "mtllib") continue;
        while (ls >> lib) {
          if (lib.find('/') != std::string::npos || lib == "." || lib == ".." || lib.rfind("input", 0) == 0) continue;
          const std::filesystem::path m = target.parent_path() / lib;
          if (std::filesystem::is_regular_file(m, ec)) link(m.string(), dir_ + "/" + lib);
        }
      }
    }
    return Error::ok();
  }

 private:
  bool link(const std::string& target, const std::string& at) {
    if (::symlink(target.c_str(), at.c_str()) != 0) return false;
    links_.push_back(at);
    return true;
  }
  std::string dir_, name_;
  std::vector<std::string> links_;
};

}  // namespace

Error importOpenMesh(const std::string& path, const std::string& ext, Scene* scene, ImportProgress* progress) {
  std::vector<std::uint8_t> head;
  std::uint64_t file_size = 0;
  // Enough for the binary STL header and any sensible OFF header.
  if (Error e = readFileHead(path, ext == ".off" ? 1u << 16 : 84u, &head, &file_size)) return e;
  if (Error e = precheck(path, ext, head, file_size)) return e;
  if (!progress->poll(0.0)) return progress->cancelled();

  // A format given instead of the extension (ImportOptions::format): OpenMesh picks its reader
  // by the name (and its stream interface keeps state from the previous file), so it reads a
  // symbolic link with the right extension.
  FormatAlias alias;
  if (ext != lowerExtension(path)) {
    if (Error e = alias.make(path, ext)) return e;
  }
  CollectImporter mesh;
  OpenMesh::IO::Options opt;
  opt += OpenMesh::IO::Options::VertexColor;
  opt += OpenMesh::IO::Options::VertexNormal;
  opt += OpenMesh::IO::Options::FaceColor;
  opt += OpenMesh::IO::Options::ColorAlpha;
  bool ok = false;
  std::vector<std::string> log;
  {
    std::lock_guard<std::mutex> lock(openMeshMutex());
    CaptureOpenMeshLog capture;
    ok = OpenMesh::IO::IOManager().read(alias.name().empty() ? path : alias.name(), mesh, opt);
    log = capture.lines();
  }
  if (mesh.too_many) {
    return Error::make(ErrorCode::OverBudget, path + ": more than " + std::to_string(kImportMaxVertices) +
                                                  " vertices or " + std::to_string(kImportMaxTriangles) +
                                                  " triangles (import limit)");
  }
  if (!ok) {
    std::string reason = log.empty() ? std::string("OpenMesh could not parse it") : printable(log.front(), 200);
    return Error::make(ErrorCode::InvalidInput, path + ": cannot read as " + ext + ": " + reason);
  }
  for (const auto& line : log) scene->warnings.push_back(path + ": OpenMesh: " + printable(line, 200));
  return polygonMeshToScene(path, ext, mesh, scene, progress);
}

}  // namespace svo::bake::detail
