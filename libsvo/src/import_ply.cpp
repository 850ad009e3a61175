// import_ply.cpp: PLY (ASCII, binary little- and big-endian), read by our own code into a
// PolygonMesh. OpenMesh's PLY reader was used before; it parses the header as a token stream with
// no bounds checks (a 'property' word before any element writes through elements_.back() of an
// empty vector, fuzz_import_mesh) and reads vertex counts from misaligned data. Every value here
// is read through a bounds-checked cursor, and every count is checked against the bytes left
// before anything is stored. docs/IMPORT.md, "PLY".
#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <functional>
#include <limits>
#include <sstream>
#include <string>
#include <string_view>
#include <vector>

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include "import_internal.h"
#include "svo/bake/import.h"

namespace svo::bake::detail {
namespace {

enum class Type : std::uint8_t { I8, U8, I16, U16, I32, U32, F32, F64 };

bool parseType(const std::string& t, Type* out) {
  static const struct {
    const char* name;
    Type type;
  } kTypes[] = {{"char", Type::I8},    {"int8", Type::I8},     {"uchar", Type::U8},  {"uint8", Type::U8},
                {"short", Type::I16},  {"int16", Type::I16},   {"ushort", Type::U16}, {"uint16", Type::U16},
                {"int", Type::I32},    {"int32", Type::I32},   {"uint", Type::U32},  {"uint32", Type::U32},
                {"float", Type::F32},  {"float32", Type::F32}, {"double", Type::F64}, {"float64", Type::F64}};
  for (const auto& k : kTypes) {
    if (t == k.name) {
      *out = k.type;
      return true;
    }
  }
  return false;
}

std::uint64_t typeSize(Type t) {
  switch (t) {
    case Type::I8:
    case Type::U8: return 1;
    case Type::I16:
    case Type::U16: return 2;
    case Type::I32:
    case Type::U32:
    case Type::F32: return 4;
    case Type::F64: return 8;
  }
  return 8;
}

bool isFloat(Type t) { return t == Type::F32 || t == Type::F64; }

// What a property is used for; everything else is read and dropped.
// Red, Green, Blue, Alpha are consecutive: a colour channel's index is role - Red.
enum class Role : std::uint8_t { Other, X, Y, Z, NX, NY, NZ, Red, Green, Blue, Alpha, Indices };
bool isColour(Role r) { return r == Role::Red || r == Role::Green || r == Role::Blue; }  // alpha alone is not

struct Property {
  std::string name, type_name, count_type_name;  // count_type_name empty for a scalar
  Type type = Type::F32;
  Type count_type = Type::U8;
  bool list = false;
  Role role = Role::Other;  // set by parseHeader (roleOf)
};

struct Element {
  std::string name;
  std::uint64_t count = 0;
  std::vector<Property> props;
};

struct Header {
  bool ascii = true;
  bool msb = false;
  std::vector<Element> elements;
  std::size_t data_start = 0;
};

Role roleOf(const std::string& element, const Property& p) {
  if (element == "face") {
    if (p.list) return (p.name == "vertex_indices" || p.name == "vertex_index") ? Role::Indices : Role::Other;
    if (p.name == "red") return Role::Red;
    if (p.name == "green") return Role::Green;
    if (p.name == "blue") return Role::Blue;
    if (p.name == "alpha") return Role::Alpha;
    return Role::Other;
  }
  if (element != "vertex" || p.list) return Role::Other;
  static const struct {
    const char* name;
    Role role;
  } kVertex[] = {{"x", Role::X},          {"y", Role::Y},           {"z", Role::Z},
                 {"nx", Role::NX},        {"ny", Role::NY},         {"nz", Role::NZ},
                 {"red", Role::Red},      {"green", Role::Green},   {"blue", Role::Blue},
                 {"alpha", Role::Alpha},  {"diffuse_red", Role::Red}, {"diffuse_green", Role::Green},
                 {"diffuse_blue", Role::Blue}};
  for (const auto& k : kVertex) {
    if (p.name == k.name) return k.role;
  }
  return Role::Other;
}

// The header: "ply", one format line, element and property lines, comment/obj_info lines, and
// "end_header". Other lines are skipped (Blender 2.4 writes its banner without "comment").
// Checks the element counts against the data's size before anything is allocated.
Error parseHeader(const std::string& path, const std::vector<std::uint8_t>& head, std::uint64_t file_size,
                  Header* out) {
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
  auto bad = [&](const std::string& why) {
    return Error::make(ErrorCode::InvalidInput, path + ": PLY header: " + why);
  };
  std::istringstream in(text.substr(0, end));
  std::string line, format;
  std::uint64_t min_data = 0;  // binary: bytes the elements need at least
  std::uint64_t min_text = 0;  // ASCII: at least a digit and a separator per value
  bool first = true;
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream ls(line);
    std::string word, rest;
    ls >> word;
    if (first) {
      if (line != "ply") return bad("the first line must be 'ply'");
      first = false;
      continue;
    }
    if (word == "comment" || word == "obj_info") continue;
    if (word == "end_header") {
      if (line != "end_header") return bad("'" + printable(line, 60) + "': the end_header line must have nothing else");
      break;
    }
    if (word == "format") {
      if (!format.empty()) return bad("a second format line '" + printable(line, 60) + "'");
      std::string version;
      ls >> format >> version;
      if (format != "ascii" && format != "binary_little_endian" && format != "binary_big_endian") {
        return bad("unknown format in '" + printable(line, 60) + "'");
      }
      if (version != "1.0" || (ls >> rest)) return bad("format line must be 'format <type> 1.0'");
    } else if (word == "element") {
      Element e;
      long long n = -1;
      ls >> e.name >> n;
      if (!ls || n < 0 || static_cast<std::uint64_t>(n) > kImportMaxVertices * 4 || (ls >> rest)) {
        return bad("bad element line '" + printable(line, 60) + "'");
      }
      for (const Element& other : out->elements) {
        if (other.name == e.name) return bad("a second '" + printable(e.name, 40) + "' element");
      }
      e.count = static_cast<std::uint64_t>(n);
      out->elements.push_back(std::move(e));
    } else if (word == "property") {
      if (out->elements.empty()) return bad("property before any element");
      Element& e = out->elements.back();
      Property p;
      ls >> p.type_name;
      if (p.type_name == "list") {
        p.list = true;
        ls >> p.count_type_name >> p.type_name >> p.name;
        if (!parseType(p.count_type_name, &p.count_type) || isFloat(p.count_type) || !parseType(p.type_name, &p.type) ||
            p.name.empty() || (ls >> rest)) {
          return bad("bad list property '" + printable(line, 60) + "'");
        }
        min_data += e.count * typeSize(p.count_type);
      } else {
        ls >> p.name;
        if (!parseType(p.type_name, &p.type) || p.name.empty() || (ls >> rest)) {
          return bad("bad property line '" + printable(line, 60) + "'");
        }
        min_data += e.count * typeSize(p.type);
      }
      min_text += e.count * 2;
      p.role = roleOf(e.name, p);
      e.props.push_back(std::move(p));
    }
  }
  if (format.empty()) return bad("no format line");
  out->ascii = format == "ascii";
  out->msb = format == "binary_big_endian";
  out->data_start = end;
  const std::uint64_t need = out->ascii ? min_text : min_data;
  if (file_size - end < need) {
    return Error::make(ErrorCode::InvalidInput,
                       path + (out->ascii ? ": ASCII PLY truncated: the header's element counts need at least "
                                          : ": binary PLY truncated: the header's elements need at least ") +
                           std::to_string(need) + " bytes of data, the file has " + std::to_string(file_size - end));
  }
  return Error::ok();
}

// Reads values from the data section; every read is bounds-checked and a failed one returns false.
class Cursor {
 public:
  Cursor(const std::uint8_t* data, std::size_t size, std::size_t pos, bool ascii, bool msb)
      : data_(data), size_(size), pos_(pos), ascii_(ascii), msb_(msb) {}
  std::size_t pos() const { return pos_; }

  bool nonfinite() const { return nonfinite_; }
  double fraction() const { return size_ == 0 ? 1.0 : static_cast<double>(pos_) / static_cast<double>(size_); }
  std::uint64_t left() const { return size_ - pos_; }

  // An integer-typed value as an integer (false for a float type, a malformed token or one
  // outside the type's range).
  bool readInt(Type t, std::int64_t* v) {
    if (isFloat(t)) return false;
    if (ascii_) return tokenAs(v) && inRange(t, *v);
    std::uint64_t bits = 0;
    if (!raw(typeSize(t), &bits)) return false;
    switch (t) {
      case Type::I8: *v = static_cast<std::int8_t>(bits); break;
      case Type::U8: *v = static_cast<std::uint8_t>(bits); break;
      case Type::I16: *v = static_cast<std::int16_t>(bits); break;
      case Type::U16: *v = static_cast<std::uint16_t>(bits); break;
      case Type::I32: *v = static_cast<std::int32_t>(bits); break;
      default: *v = static_cast<std::uint32_t>(bits); break;
    }
    return true;
  }

  // Any value as a double. ASCII floats must be finite decimal numbers (and fit a float for
  // float32); binary floats are taken as stored, NaN included (the callers check). A false
  // return for an ASCII "nan" or "inf" token sets nonfinite() until the next read.
  bool readNumber(Type t, double* v) {
    nonfinite_ = false;
    if (!isFloat(t)) {
      std::int64_t i = 0;
      if (!readInt(t, &i)) return false;
      *v = static_cast<double>(i);
      return true;
    }
    if (ascii_) {
      if (!tokenAs(v)) return false;
      if (!std::isfinite(*v)) {  // "nan", "inf", "infinity" (from_chars reads them)
        nonfinite_ = true;
        return false;
      }
      return t == Type::F64 || std::fabs(*v) <= static_cast<double>(std::numeric_limits<float>::max());
    }
    std::uint64_t bits = 0;
    if (!raw(typeSize(t), &bits)) return false;
    if (t == Type::F32) {
      const auto b32 = static_cast<std::uint32_t>(bits);
      float f = 0;
      std::memcpy(&f, &b32, 4);
      *v = static_cast<double>(f);
    } else {
      std::memcpy(v, &bits, 8);
    }
    return true;
  }

 private:
  static bool inRange(Type t, std::int64_t v) {
    switch (t) {
      case Type::I8: return v >= -128 && v <= 127;
      case Type::U8: return v >= 0 && v <= 255;
      case Type::I16: return v >= -32768 && v <= 32767;
      case Type::U16: return v >= 0 && v <= 65535;
      case Type::I32: return v >= -2147483648LL && v <= 2147483647LL;
      default: return v >= 0 && v <= 4294967295LL;
    }
  }
  static bool space(std::uint8_t c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\v' || c == '\f'; }

  bool token(std::string_view* tok) {
    while (pos_ < size_ && space(data_[pos_])) ++pos_;
    const std::size_t begin = pos_;
    while (pos_ < size_ && !space(data_[pos_])) ++pos_;
    *tok = std::string_view(reinterpret_cast<const char*>(data_) + begin, pos_ - begin);
    return pos_ > begin;
  }
  // The next ASCII token as a whole number (an optional '+', then what from_chars reads).
  template <typename T>
  bool tokenAs(T* v) {
    std::string_view tok;
    if (!token(&tok)) return false;
    if (tok.front() == '+') tok.remove_prefix(1);
    const auto r = std::from_chars(tok.data(), tok.data() + tok.size(), *v);
    return r.ec == std::errc() && r.ptr == tok.data() + tok.size();
  }
  bool raw(std::uint64_t n, std::uint64_t* bits) {
    if (n > size_ - pos_) return false;
    std::uint64_t v = 0;
    for (std::uint64_t i = 0; i < n; ++i) v |= static_cast<std::uint64_t>(data_[pos_ + (msb_ ? n - 1 - i : i)]) << (8 * i);
    pos_ += n;
    *bits = v;
    return true;
  }

  const std::uint8_t* data_;
  std::size_t size_;
  std::size_t pos_;
  bool ascii_;
  bool msb_;
  bool nonfinite_ = false;
};

// A colour channel in [0,1]: integer types are 8-bit values (0..255), float types are taken as is.
float colourChannel(Type t, double v) {
  const double c = isFloat(t) ? v : v / 255.0;
  return static_cast<float>(std::clamp(c, 0.0, 1.0));  // NaN stays NaN; finalizeScene rejects it
}

class PlyReader {
 public:
  PlyReader(const std::string& path, const Header& h, const std::uint8_t* data, std::size_t size, PolygonMesh* mesh,
            ImportProgress* progress, std::size_t start = 0)
      : path_(path), h_(h), in_(data, size, start ? start : h.data_start, h.ascii, h.msb), mesh_(mesh),
        progress_(progress) {}

  // Streaming (PlyFaceStream): vertices without the per-vertex flags and absent attributes,
  // faces handed to `sink` instead of stored, and the reading stops at the face element, whose
  // start is kept in face_start_. `release` is called every 64 Ki items with the bytes consumed.
  bool lean_ = false;
  const PlyFaceSink* sink_ = nullptr;
  std::function<void(std::size_t)> release_;
  std::size_t face_start_ = 0;
  const Element* face_element_ = nullptr;
  std::uint64_t vertices_ = 0;
  bool normals_ = false;

  Error read() {
    const Element* vertex = nullptr;
    for (const Element& e : h_.elements) {
      if (e.name == "vertex") vertex = &e;
    }
    if (vertex == nullptr) return bad("has no 'vertex' element");
    if (vertex->count > kImportMaxVertices) {
      return Error::make(ErrorCode::OverBudget, path_ + ": PLY header promises " + std::to_string(vertex->count) +
                                                    " vertices, over the import limit of " +
                                                    std::to_string(kImportMaxVertices));
    }
    int xyz = 0;
    bool normal[3] = {false, false, false};
    for (const Property& p : vertex->props) {
      const Role r = p.role;
      xyz += (r == Role::X || r == Role::Y || r == Role::Z) ? 1 : 0;
      if (r == Role::NX || r == Role::NY || r == Role::NZ) normal[static_cast<int>(r) - static_cast<int>(Role::NX)] = true;
    }
    if (xyz != 3) return bad("vertex element needs the properties x, y and z (once each)");
    vertices_ = vertex->count;
    normals_ = normal[0] && normal[1] && normal[2];
    bool have_vertices = false, have_faces = false;
    for (const Element& e : h_.elements) {
      if (e.name == "vertex") {
        if (Error err = readVertices(e)) return err;
        have_vertices = true;
      } else if (e.name == "face") {
        if (lean_) {  // PlyFaceStream: the faces are streamed later, from here
          if (!have_vertices) {
            return Error::make(ErrorCode::Unsupported,
                               path_ + ": PLY face element before the vertex element (not streamed)");
          }
          face_start_ = in_.pos();
          face_element_ = &e;
          return Error::ok();
        }
        if (Error err = readFaces(e)) return err;
        have_faces = true;
      } else if (Error err = skipElement(e)) {
        return err;
      }
      if (have_vertices && have_faces) break;  // later elements are not used
    }
    return Error::ok();
  }

  Error readFaces(const Element& e);

 private:
  const std::string& path_;
  const Header& h_;
  Cursor in_;
  PolygonMesh* mesh_;
  ImportProgress* progress_;

  Error bad(const std::string& why) const { return Error::make(ErrorCode::InvalidInput, path_ + ": PLY " + why); }
  Error missing(const Element& e, std::uint64_t i, const Property& p) const {
    if (in_.nonfinite()) {
      const bool coordinate = p.role == Role::X || p.role == Role::Y || p.role == Role::Z;
      return bad(printable(e.name, 40) + " " + std::to_string(i) + ": " +
                 (coordinate ? "non-finite coordinate (nan/inf) in property '" + printable(p.name, 40) + "'"
                             : "property '" + printable(p.name, 40) + "' is non-finite (nan/inf)"));
    }
    return bad(printable(e.name, 40) + " " + std::to_string(i) + ": property '" + printable(p.name, 40) +
               "' is missing or not a " + p.type_name);
  }
  // Every 64 Ki items: progress over [0, 0.5] of the import by bytes read, and cancellation.
  bool tick(std::uint64_t i) {
    if ((i & 0xFFFF) != 0xFFFF) return true;
    if (release_) release_(in_.pos());
    return progress_->poll(0.5 * in_.fraction());
  }
  // A list property that is not used: its count (bounded by the bytes left) and its items.
  bool skipList(const Property& p) {
    std::int64_t n = 0;
    if (!in_.readInt(p.count_type, &n) || n < 0 || !fits(static_cast<std::uint64_t>(n), p.type)) return false;
    double v = 0;
    for (std::int64_t j = 0; j < n; ++j) {
      if (!in_.readNumber(p.type, &v)) return false;
    }
    return true;
  }
  // Whether n values of type t can still be in the data (at least a byte and a separator each
  // in ASCII): no list count makes a loop longer than the file.
  bool fits(std::uint64_t n, Type t) const {
    const std::uint64_t per = h_.ascii ? 2 : typeSize(t);
    return n <= (in_.left() + 1) / per;
  }

  Error skipElement(const Element& e) {
    if (e.props.empty()) return Error::ok();  // no data, however large the count (no empty loop)
    double v = 0;
    for (std::uint64_t i = 0; i < e.count; ++i) {
      if (!tick(i)) return progress_->cancelled();
      for (const Property& p : e.props) {
        if (p.list ? !skipList(p) : !in_.readNumber(p.type, &v)) return missing(e, i, p);
      }
    }
    return Error::ok();
  }

  Error readVertices(const Element& e) {
    PolygonMesh& m = *mesh_;
    m.points.reserve(static_cast<std::size_t>(e.count));  // bounded by the file size (parseHeader)
    bool any_colour = false;
    for (const Property& p : e.props) any_colour = any_colour || isColour(p.role);
    for (std::uint64_t i = 0; i < e.count; ++i) {
      if (!tick(i)) return progress_->cancelled();
      std::array<double, 3> pos{0, 0, 0};
      std::array<float, 3> n{0, 0, 0};
      std::array<float, 4> c{1, 1, 1, 1};
      for (const Property& p : e.props) {
        if (p.list) {
          if (!skipList(p)) return missing(e, i, p);
          continue;
        }
        double v = 0;
        if (!in_.readNumber(p.type, &v)) return missing(e, i, p);
        switch (p.role) {
          case Role::X: pos[0] = v; break;
          case Role::Y: pos[1] = v; break;
          case Role::Z: pos[2] = v; break;
          case Role::NX: n[0] = static_cast<float>(v); break;
          case Role::NY: n[1] = static_cast<float>(v); break;
          case Role::NZ: n[2] = static_cast<float>(v); break;
          case Role::Red: c[0] = colourChannel(p.type, v); break;
          case Role::Green: c[1] = colourChannel(p.type, v); break;
          case Role::Blue: c[2] = colourChannel(p.type, v); break;
          case Role::Alpha: c[3] = colourChannel(p.type, v); break;
          default: break;
        }
      }
      if (m.first_nonfinite < 0 && !(std::isfinite(pos[0]) && std::isfinite(pos[1]) && std::isfinite(pos[2])))
        m.first_nonfinite = static_cast<std::int64_t>(m.points.size());
      // Coordinates beyond a float are caught by finalizeScene's range check (kImportMaxCoordinate).
      m.points.push_back({static_cast<float>(pos[0]), static_cast<float>(pos[1]), static_cast<float>(pos[2])});
      if (lean_) {
        if (normals_) m.vnormal.push_back(n);
        if (any_colour) m.vcolor.push_back(c);
        continue;
      }
      m.vnormal.push_back(n);
      m.has_vnormal.push_back(normals_ ? 1 : 0);
      m.vcolor.push_back(c);
      m.has_vcolor.push_back(any_colour ? 1 : 0);
    }
    return Error::ok();
  }

};

Error PlyReader::readFaces(const Element& e) {
    PolygonMesh& m = *mesh_;
    const Property* list = nullptr;
    bool any_colour = false;
    for (const Property& p : e.props) {
      if (p.role == Role::Indices && list == nullptr) list = &p;
      any_colour = any_colour || isColour(p.role);
    }
    if (list == nullptr && e.count > 0) return bad("face element has no 'vertex_indices' list property");
    std::vector<std::uint32_t> face;
    for (std::uint64_t i = 0; i < e.count; ++i) {
      if (!tick(i)) return progress_->cancelled();
      auto at = [i] { return "face " + std::to_string(i) + ": "; };  // built only for an error
      std::array<float, 4> c{1, 1, 1, 1};
      bool rejected = false;
      for (const Property& p : e.props) {
        if (&p != list) {
          double v = 0;
          if (p.list ? !skipList(p) : !in_.readNumber(p.type, &v)) return missing(e, i, p);
          if (isColour(p.role) || p.role == Role::Alpha)
            c[static_cast<int>(p.role) - static_cast<int>(Role::Red)] = colourChannel(p.type, v);
          continue;
        }
        std::int64_t n = 0;
        if (!in_.readInt(p.count_type, &n) || n < 0) {
          return bad(at() + "no vertex count (truncated, negative or not a " + p.count_type_name + ")");
        }
        if (static_cast<std::uint64_t>(n) > vertices_) {
          return bad(at() + "lists " + std::to_string(n) + " vertices, more than the file's " + std::to_string(vertices_));
        }
        face.clear();
        for (std::int64_t j = 0; j < n; ++j) {
          std::int64_t index = 0;
          if (!in_.readInt(p.type, &index))
            return bad(at() + "vertex index " + std::to_string(j) + " is missing or not a " + p.type_name);
          if (index < 0 || static_cast<std::uint64_t>(index) >= vertices_) rejected = true;
          face.push_back(static_cast<std::uint32_t>(index));
        }
        rejected = rejected || n < 3;
      }
      if (rejected) {
        ++m.rejected_faces;
        continue;
      }
      if (sink_) {
        if (Error err = (*sink_)(face.data(), face.size(), c, any_colour)) return err;
        continue;
      }
      if (m.face_vertices.size() + face.size() > 3 * kImportMaxTriangles) {
        return Error::make(ErrorCode::OverBudget, path_ + ": more than " + std::to_string(kImportMaxTriangles) +
                                                      " triangles (import limit)");
      }
      m.face_vertices.insert(m.face_vertices.end(), face.begin(), face.end());
      m.face_start.push_back(static_cast<std::uint32_t>(m.face_vertices.size()));
      m.fcolor.push_back(c);
      m.has_fcolor.push_back(any_colour ? 1 : 0);
    }
    return Error::ok();
}

}  // namespace

Error importPly(const std::string& path, Scene* scene, ImportProgress* progress) {
  std::vector<std::uint8_t> head;
  std::uint64_t file_size = 0;
  if (Error e = readFileHead(path, 1u << 16, &head, &file_size)) return e;  // any sensible header
  if (Error e = checkMeshFileKind(path, ".ply", head, file_size)) return e;
  if (head.size() < 3 || std::memcmp(head.data(), "ply", 3) != 0) {
    return Error::make(ErrorCode::InvalidInput, path + ": not a PLY file (missing 'ply' magic)");
  }
  Header header;
  if (Error e = parseHeader(path, head, file_size, &header)) return e;
  if (!progress->poll(0.0)) return progress->cancelled();
  std::vector<std::uint8_t> bytes;
  if (Error e = readWholeFile(path, &bytes)) return e;
  if (bytes.size() < header.data_start) return Error::make(ErrorCode::IoError, path + ": the file shrank while being read");
  PolygonMesh mesh;
  if (Error e = PlyReader(path, header, bytes.data(), bytes.size(), &mesh, progress).read()) return e;
  return polygonMeshToScene(path, ".ply", mesh, scene, progress);
}


// ---- PlyFaceStream --------------------------------------------------------------------------------
struct PlyFaceStream::Impl {
  std::string path;
  Header header;
  const std::uint8_t* data = nullptr;
  std::size_t size = 0;
  std::size_t released = 0;  // pages before this offset were given back
  PolygonMesh mesh;
  std::size_t face_start = 0;
  const Element* face = nullptr;
  bool face_colours = false;
  ~Impl() {
    if (data) munmap(const_cast<std::uint8_t*>(data), size);
  }
  // Gives the mapped pages before `pos` back to the kernel (they are file pages: a later pass
  // reads them again), so the resident size stays that of the vertices, not of the file.
  void release(std::size_t pos) {
    const std::size_t page = static_cast<std::size_t>(sysconf(_SC_PAGESIZE));
    const std::size_t upto = pos / page * page;
    if (upto > released) {
      madvise(const_cast<std::uint8_t*>(data) + released, upto - released, MADV_DONTNEED);
      released = upto;
    }
  }
};

PlyFaceStream::PlyFaceStream() : impl_(std::make_unique<Impl>()) {}
PlyFaceStream::~PlyFaceStream() = default;
const PolygonMesh& PlyFaceStream::vertices() const { return impl_->mesh; }
bool PlyFaceStream::faceColours() const { return impl_->face_colours; }

Error PlyFaceStream::open(const std::string& path, ImportProgress* progress) {
  Impl& m = *impl_;
  m.path = path;
  std::vector<std::uint8_t> head;
  std::uint64_t file_size = 0;
  if (Error e = readFileHead(path, 1u << 16, &head, &file_size)) return e;
  if (Error e = checkMeshFileKind(path, ".ply", head, file_size)) return e;
  if (head.size() < 3 || std::memcmp(head.data(), "ply", 3) != 0) {
    return Error::make(ErrorCode::InvalidInput, path + ": not a PLY file (missing 'ply' magic)");
  }
  if (Error e = parseHeader(path, head, file_size, &m.header)) return e;
  const int fd = ::open(path.c_str(), O_RDONLY);
  if (fd < 0) return Error::make(ErrorCode::IoError, path + ": cannot open for reading: " + std::strerror(errno));
  struct stat st {};
  if (fstat(fd, &st) != 0 || static_cast<std::uint64_t>(st.st_size) != file_size) {
    ::close(fd);
    return Error::make(ErrorCode::IoError, path + ": the file changed while being read");
  }
  void* p = mmap(nullptr, static_cast<std::size_t>(file_size), PROT_READ, MAP_PRIVATE, fd, 0);
  ::close(fd);
  if (p == MAP_FAILED) return Error::make(ErrorCode::IoError, path + ": cannot map: " + std::strerror(errno));
  m.data = static_cast<const std::uint8_t*>(p);
  m.size = static_cast<std::size_t>(file_size);
  madvise(p, m.size, MADV_SEQUENTIAL);
  PlyReader reader(path, m.header, m.data, m.size, &m.mesh, progress);
  reader.lean_ = true;
  reader.release_ = [&m](std::size_t pos) { m.release(pos); };
  if (Error e = reader.read()) return e;
  m.face_start = reader.face_start_;
  m.face = reader.face_element_;
  if (m.face) {
    for (const Property& q : m.face->props) m.face_colours = m.face_colours || isColour(q.role);
  }
  m.release(reader.face_start_);
  return Error::ok();
}

Error PlyFaceStream::faces(const PlyFaceSink& sink, std::uint64_t* rejected, ImportProgress* progress) {
  Impl& m = *impl_;
  *rejected = 0;
  if (!m.face) return Error::ok();
  PolygonMesh counts;  // rejected faces only
  PlyReader reader(m.path, m.header, m.data, m.size, &counts, progress, m.face_start);
  reader.lean_ = true;
  reader.sink_ = &sink;
  reader.vertices_ = m.mesh.points.size();
  m.released = m.face_start / static_cast<std::size_t>(sysconf(_SC_PAGESIZE)) * static_cast<std::size_t>(sysconf(_SC_PAGESIZE));
  reader.release_ = [&m](std::size_t pos) { m.release(pos); };
  Error e = reader.readFaces(*m.face);
  m.release(m.size);
  *rejected = counts.rejected_faces;
  return e;
}

}  // namespace svo::bake::detail
