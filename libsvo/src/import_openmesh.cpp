// import_openmesh.cpp: OBJ, PLY, OFF and STL through OpenMesh. One MeshPart; polygons are fan
// triangulated in face order; colours in these formats are taken as sRGB and converted to linear.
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
#include <fstream>
#include <iostream>
#include <mutex>
#include <sstream>

#include "import_internal.h"
#include "svo/bake/import.h"

namespace svo::bake::detail {
namespace {

struct MeshTraits : public OpenMesh::DefaultTraits {
  using Point = OpenMesh::Vec3f;
  using Normal = OpenMesh::Vec3f;
  using Color = OpenMesh::Vec4f;  // OpenMesh scales 8-bit colours to [0,1] on conversion
};
using PolyMesh = OpenMesh::PolyMesh_ArrayKernelT<MeshTraits>;

// OpenMesh's IO manager and its log streams are process-wide.
std::mutex& openMeshMutex() {
  static std::mutex m;
  return m;
}

// OpenMesh's omerr/omlog write to std::cerr/std::clog. During a read (under openMeshMutex())
// those two streams are pointed at a string buffer, so OpenMesh's messages become warnings or the
// error text instead of terminal noise. (Disconnecting OpenMesh's streams instead would leak
// their target wrappers, which LeakSanitizer reports.) Anything another thread writes to
// std::cerr/std::clog during a read lands in the buffer too.
class CaptureOpenMeshLog {  // construct and use only while holding openMeshMutex()
 public:
  CaptureOpenMeshLog() {
    omerr().flush();
    omlog().flush();
    old_cerr_ = std::cerr.rdbuf(text_.rdbuf());
    old_clog_ = std::clog.rdbuf(text_.rdbuf());
  }
  ~CaptureOpenMeshLog() {
    omerr().flush();
    omlog().flush();
    std::cerr.rdbuf(old_cerr_);
    std::clog.rdbuf(old_clog_);
  }
  CaptureOpenMeshLog(const CaptureOpenMeshLog&) = delete;
  CaptureOpenMeshLog& operator=(const CaptureOpenMeshLog&) = delete;

  std::vector<std::string> lines() {
    omerr().flush();
    omlog().flush();
    std::vector<std::string> out;
    std::istringstream in(text_.str());
    std::string line;
    while (std::getline(in, line)) {
      while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
      if (line.empty()) continue;
      if (std::find(out.begin(), out.end(), line) == out.end()) out.push_back(line);
    }
    return out;
  }

 private:
  std::ostringstream text_;
  std::streambuf* old_cerr_ = nullptr;
  std::streambuf* old_clog_ = nullptr;
};

// Checks a PLY header (OpenMesh loops forever on a header without end_header) and, for binary
// files, that the data is at least as long as the header's element counts require.
Error checkPlyHeader(const std::string& path, const std::vector<std::uint8_t>& head, std::uint64_t file_size) {
  const std::string text(head.begin(), head.end());
  std::size_t end = std::string::npos;
  for (std::size_t pos = text.find("end_header"); pos != std::string::npos; pos = text.find("end_header", pos + 1)) {
    if (pos > 0 && text[pos - 1] != '\n') continue;
    const std::size_t after = pos + 10;
    if (after < text.size() && text[after] == '\n') { end = after + 1; break; }
    if (after + 1 < text.size() && text[after] == '\r' && text[after + 1] == '\n') { end = after + 2; break; }
  }
  if (end == std::string::npos) {
    return Error::make(ErrorCode::InvalidInput,
                       path + ": PLY header has no 'end_header' line in its first " +
                           std::to_string(head.size()) + " bytes (truncated or not a PLY file)");
  }
  std::istringstream in(text.substr(0, end));
  std::string line;
  std::string format;
  std::uint64_t min_data = 0;  // binary: bytes the elements need at least
  std::uint64_t min_text = 0;  // ASCII: at least a digit and a separator per value
  std::uint64_t elem_count = 0;
  bool in_element = false;
  auto typeSize = [](const std::string& t) -> int {
    if (t == "char" || t == "uchar" || t == "int8" || t == "uint8") return 1;
    if (t == "short" || t == "ushort" || t == "int16" || t == "uint16") return 2;
    if (t == "int" || t == "uint" || t == "float" || t == "int32" || t == "uint32" || t == "float32") return 4;
    if (t == "double" || t == "float64") return 8;
    return 0;
  };
  auto bad = [&](const std::string& why) {
    return Error::make(ErrorCode::InvalidInput, path + ": PLY header: " + why);
  };
  // Every line must be one OpenMesh understands: it loops forever on some malformed headers.
  bool first = true;
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream ls(line);
    std::string word;
    ls >> word;
    if (first) {
      if (line != "ply") return bad("the first line must be 'ply'");
      first = false;
      continue;
    }
    std::string rest;
    if (word == "comment" || word == "obj_info") {
      continue;
    } else if (word == "end_header") {
      break;
    } else if (word == "format") {
      std::string version;
      ls >> format >> version;
      if (format != "ascii" && format != "binary_little_endian" && format != "binary_big_endian") {
        return bad("unknown format in '" + line + "'");
      }
      if (version != "1.0" || (ls >> rest)) return bad("format line must be 'format <type> 1.0'");
    } else if (word == "element") {
      std::string name;
      long long n = -1;
      ls >> name >> n;
      if (!ls || n < 0 || static_cast<std::uint64_t>(n) > kImportMaxVertices * 4 || (ls >> rest)) {
        return bad("bad element line '" + line + "'");
      }
      elem_count = static_cast<std::uint64_t>(n);
      in_element = true;
    } else if (word == "property") {
      if (!in_element) return bad("property before any element");
      std::string type, name;
      ls >> type;
      if (type == "list") {
        std::string count_type, item_type;
        ls >> count_type >> item_type >> name;
        if (typeSize(count_type) == 0 || typeSize(item_type) == 0 || name.empty() || (ls >> rest)) {
          return bad("bad list property '" + line + "'");
        }
        min_data += elem_count * static_cast<std::uint64_t>(typeSize(count_type));
        min_text += elem_count * 2;
      } else {
        ls >> name;
        if (typeSize(type) == 0 || name.empty() || (ls >> rest)) return bad("bad property line '" + line + "'");
        min_data += elem_count * static_cast<std::uint64_t>(typeSize(type));
        min_text += elem_count * 2;
      }
    } else {
      // OpenMesh skips other lines (Blender 2.4 writes its banner without "comment").
      continue;
    }
  }
  if (format.empty()) return bad("no format line");
  if (format == "ascii" && file_size - end < min_text) {
    return Error::make(ErrorCode::InvalidInput,
                       path + ": ASCII PLY truncated: the header's element counts need at least " +
                           std::to_string(min_text) + " bytes of data, the file has " +
                           std::to_string(file_size - end));
  }
  if (format != "ascii" && file_size - end < min_data) {
    return Error::make(ErrorCode::InvalidInput,
                       path + ": binary PLY truncated: the header's elements need at least " +
                           std::to_string(min_data) + " bytes of data, the file has " +
                           std::to_string(file_size - end));
  }
  return Error::ok();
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
    return bad("the first word must be [ST][C][N][4]OFF, not '" + tok.substr(0, 20) + "'");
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
    if (c < 0) return bad("'" + tok.substr(0, 20) + "' is not a count");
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

// OpenMesh's PLY readers read a face's vertex count and then push that many indices before our
// importer sees the face; after a failed read (ASCII) or at the end of the data (binary) they go
// on with stale values. An ASCII count of "-1" reads as 4294967295, and so does a binary uint
// count of 0xFFFFFFFF: a few bytes ask for 16 GiB (found by fuzz_import_mesh). This pass walks
// the data as OpenMesh does (elements in header order up to the face element; one value per
// property, the vertex_indices list of the face element in full) and rejects the file at the
// first value that is missing or not a number of its declared type, or at a face listing more
// vertices than the file has.
Error checkPlyBody(const std::string& path, const std::vector<std::uint8_t>& head) {
  struct Prop {
    std::string type, count_type, name;  // count_type empty for a scalar
  };
  struct Element {
    std::string name;
    std::uint64_t count = 0;
    std::vector<Prop> props;
  };
  auto bad = [&](const std::string& why) { return Error::make(ErrorCode::InvalidInput, path + ": PLY " + why); };
  auto typeSize = [](const std::string& t) -> std::uint64_t {
    if (t == "char" || t == "uchar" || t == "int8" || t == "uint8") return 1;
    if (t == "short" || t == "ushort" || t == "int16" || t == "uint16") return 2;
    if (t == "double" || t == "float64") return 8;
    return 4;  // int, uint, float and their sized names (checkPlyHeader accepted the types)
  };
  auto isFloat = [](const std::string& t) { return t == "float" || t == "float32" || t == "double" || t == "float64"; };
  // The header, as checkPlyHeader accepted it.
  const std::string text(head.begin(), head.end());
  std::istringstream hs(text);
  std::string line, format;
  std::vector<Element> elements;
  std::uint64_t data_start = 0;
  while (std::getline(hs, line)) {
    data_start += line.size() + 1;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream ls(line);
    std::string word;
    ls >> word;
    if (word == "end_header") break;
    if (word == "format") ls >> format;
    if (word == "element") {
      elements.push_back({});
      ls >> elements.back().name >> elements.back().count;
    }
    if (word == "property" && !elements.empty()) {
      Prop pr;
      ls >> pr.type;
      if (pr.type == "list") ls >> pr.count_type >> pr.type;
      ls >> pr.name;
      elements.back().props.push_back(pr);
    }
  }
  std::uint64_t vertices = 0;
  for (const Element& e : elements) {
    if (e.name == "vertex") vertices = e.count;
    // OpenMesh does not read scalar face properties placed before the index list the way this
    // walk does (fuzz_import_mesh: a face "-1.5 0 1 2" after two float properties made it read
    // -1 as the count and ask for 16 GiB), so that layout is rejected.
    if (e.name == "face" && !e.props.empty() && e.props.front().count_type.empty()) {
      for (const Prop& pr : e.props)
        if (!pr.count_type.empty() && (pr.name == "vertex_indices" || pr.name == "vertex_index"))
          return bad("face properties before '" + pr.name + "' are not supported");
    }
  }
  const bool ascii = format == "ascii";
  const bool msb = format == "binary_big_endian";
  std::ifstream in(path, std::ios::binary);
  if (!in) return Error::make(ErrorCode::IoError, path + ": cannot open for reading");
  in.seekg(static_cast<std::streamoff>(data_start));
  std::string token;
  // Next ASCII value: a whole token that is an integer (or, for float types, a finite float).
  auto asciiValue = [&](const std::string& type, std::uint64_t* as_uint) -> bool {
    if (!(in >> token)) return false;
    char* end = nullptr;
    if (isFloat(type)) {
      const double v = std::strtod(token.c_str(), &end);
      return *end == '\0' && std::isfinite(v) && std::fabs(v) <= 3.5e38 && token.find_first_of("nNiI") == std::string::npos;
    }
    const long long v = std::strtoll(token.c_str(), &end, 10);
    if (*end != '\0' || end == token.c_str() || v < -2147483648LL || v > 4294967295LL) return false;
    if (as_uint) {
      if (v < 0) return false;
      *as_uint = static_cast<std::uint64_t>(v);
    }
    return true;
  };
  auto binaryUint = [&](const std::string& type, std::uint64_t* out) -> bool {
    const std::uint64_t n = typeSize(type);
    unsigned char b[8] = {};
    if (!in.read(reinterpret_cast<char*>(b), static_cast<std::streamsize>(n))) return false;
    std::uint64_t v = 0;
    for (std::uint64_t i = 0; i < n; ++i) v |= static_cast<std::uint64_t>(b[msb ? n - 1 - i : i]) << (8 * i);
    *out = v;
    return true;
  };
  for (const Element& e : elements) {
    const bool face = e.name == "face";
    for (std::uint64_t i = 0; i < e.count; ++i) {
      const std::string at = e.name + " " + std::to_string(i) + ": ";
      for (const Prop& pr : e.props) {
        const bool indices = face && !pr.count_type.empty() && (pr.name == "vertex_indices" || pr.name == "vertex_index");
        if (!indices) {  // OpenMesh reads (or skips) one value of the item type
          if (ascii ? !asciiValue(pr.type, nullptr) : !in.ignore(static_cast<std::streamsize>(typeSize(pr.type))) || in.eof())
            return bad(at + "property '" + pr.name + "' is missing or not a " + pr.type);
          continue;
        }
        std::uint64_t n = 0;
        if (!(ascii ? asciiValue(pr.count_type, &n) : binaryUint(pr.count_type, &n)))
          return bad(at + "no vertex count (truncated or malformed)");
        if (n > vertices) {
          return bad(at + "lists " + std::to_string(n) + " vertices, more than the file's " + std::to_string(vertices));
        }
        for (std::uint64_t j = 0; j < n; ++j) {
          std::uint64_t index = 0;
          if (!(ascii ? asciiValue(pr.type, &index) : binaryUint(pr.type, &index)))
            return bad(at + "vertex index " + std::to_string(j) + " is missing or not a " + pr.type);
        }
      }
    }
    if (face) break;  // OpenMesh stops after the faces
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
    in >> x >> x >> x;
    if (normals) in >> x >> x >> x;
    if (in.fail()) return bad("vertex " + std::to_string(i) + ": the coordinates do not parse as numbers");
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
      const std::string shown = "face vertex '" + vertex.substr(0, 32) + "'";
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

// Cheap content checks OpenMesh does not make (it reads a truncated binary STL as ASCII and
// accepts anything as an OBJ); they give a precise reason instead of "no faces".
Error precheck(const std::string& path, const std::string& ext, const std::vector<std::uint8_t>& head,
               std::uint64_t file_size) {
  if (file_size == 0) return Error::make(ErrorCode::InvalidInput, path + ": file is empty");
  auto startsWith = [&](const char* magic) {
    const std::size_t n = std::strlen(magic);
    return head.size() >= n && std::memcmp(head.data(), magic, n) == 0;
  };
  // Common binary formats renamed to a mesh extension.
  if (startsWith("\x89PNG") || startsWith("\xFF\xD8\xFF") || startsWith("GIF8") ||
      startsWith("PK\x03\x04") || startsWith("glTF")) {
    return Error::make(ErrorCode::InvalidInput,
                       path + ": not a " + ext + " file (the content is an image, archive or GLB)");
  }
  if (ext == ".ply") {
    if (!startsWith("ply")) return Error::make(ErrorCode::InvalidInput, path + ": not a PLY file (missing 'ply' magic)");
    if (Error e = checkPlyHeader(path, head, file_size)) return e;
    if (Error e = checkPlyBody(path, head)) return e;
  }
  if (ext == ".off") {
    if (Error e = checkOffHeader(path, head, file_size)) return e;
    if (Error e = checkOffBody(path)) return e;
  }
  if (ext == ".obj") {
    if (Error e = checkObjFaces(path)) return e;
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

std::array<float, 4> toLinear(const std::array<float, 4>& c) {
  return {srgbToLinear(c[0]), srgbToLinear(c[1]), srgbToLinear(c[2]), c[3]};
}

// Receives what OpenMesh's readers parse, in plain arrays. Using OpenMesh's own ImporterT into a
// PolyMesh would (a) leave attributes of vertices the file gives none uninitialised (VectorT's
// default constructor does not initialise), (b) split non-manifold faces off onto new vertices
// whose colour and normal are never set, and (c) reserve() whatever counts a header claims. Here
// every vertex and face gets a "has attribute" flag, faces are kept as the file lists them and
// reserve() is ignored.
class CollectImporter : public OpenMesh::IO::BaseImporter {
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

  std::vector<std::array<float, 3>> points;
  std::vector<std::array<float, 3>> vnormal;
  std::vector<std::array<float, 4>> vcolor;
  std::vector<char> has_vnormal, has_vcolor;
  std::vector<std::uint32_t> face_start{0};  // face f uses face_vertices[face_start[f], face_start[f+1])
  std::vector<std::uint32_t> face_vertices;
  std::vector<std::array<float, 4>> fcolor;
  std::vector<char> has_fcolor;
  std::uint64_t rejected_faces = 0;  // bad vertex index or fewer than 3 vertices
  std::int64_t first_nonfinite = -1;  // index of the first vertex with a NaN or infinite coordinate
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

}  // namespace

Error importOpenMesh(const std::string& path, Scene* scene, ImportProgress* progress) {
  const std::string ext = lowerExtension(path);
  std::vector<std::uint8_t> head;
  std::uint64_t file_size = 0;
  {
    std::ifstream in(path, std::ios::binary);
    if (!in) return Error::make(ErrorCode::IoError, path + ": cannot open for reading");
    in.seekg(0, std::ios::end);
    file_size = static_cast<std::uint64_t>(in.tellg());
    in.seekg(0, std::ios::beg);
    // Enough for the binary STL header and any sensible PLY header.
    head.resize(static_cast<std::size_t>(std::min<std::uint64_t>(file_size, (ext == ".ply" || ext == ".off") ? 1u << 16 : 84u)));
    if (!head.empty() && !in.read(reinterpret_cast<char*>(head.data()), static_cast<std::streamsize>(head.size()))) {
      return Error::make(ErrorCode::IoError, path + ": read failed");
    }
  }
  if (Error e = precheck(path, ext, head, file_size)) return e;
  if (!progress->poll(0.0)) return progress->cancelled();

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
    ok = OpenMesh::IO::IOManager().read(path, mesh, opt);
    log = capture.lines();
  }
  if (mesh.too_many) {
    return Error::make(ErrorCode::OverBudget, path + ": more than " + std::to_string(kImportMaxVertices) +
                                                  " vertices or " + std::to_string(kImportMaxTriangles) +
                                                  " triangles (import limit)");
  }
  if (!ok) {
    std::string reason = log.empty() ? std::string("OpenMesh could not parse it") : log.front();
    return Error::make(ErrorCode::InvalidInput, path + ": cannot read as " + ext + ": " + reason);
  }
  // Caught here, not only in finalizeScene: OpenMesh's STL reader merges vertices by value, and
  // NaN breaks that merge (the faces vanish and the reason would be lost).
  if (mesh.first_nonfinite >= 0) {
    return Error::make(ErrorCode::InvalidInput, path + ": vertex " + std::to_string(mesh.first_nonfinite) +
                                                    " has a non-finite coordinate (NaN or infinity)");
  }
  for (const auto& line : log) scene->warnings.push_back(path + ": OpenMesh: " + line);
  if (mesh.rejected_faces > 0) {
    scene->warnings.push_back(path + ": " + std::to_string(mesh.rejected_faces) +
                              " faces with fewer than 3 vertices or a vertex index out of range were skipped");
  }
  if (!progress->poll(0.5)) return progress->cancelled();

  const std::size_t nf = mesh.n_faces();
  const std::size_t nv = mesh.n_vertices();
  if (nf == 0) {
    return Error::make(ErrorCode::InvalidInput,
                       path + ": no faces (" + std::to_string(nv) + " vertices read" +
                           (mesh.rejected_faces > 0
                                ? "; " + std::to_string(mesh.rejected_faces) +
                                      " faces skipped for a vertex index out of range or fewer than 3 vertices, "
                                      "e.g. vertex lines that do not parse as numbers such as 'nan')"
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

}  // namespace svo::bake::detail
