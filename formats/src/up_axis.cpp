// The up-axis names and the metadata lookup (svo/format/up_axis.h).
#include "svo/format/up_axis.h"

#include <cstddef>

namespace svo::format {

namespace {
constexpr const char* kNames[6] = {"+x", "-x", "+y", "-y", "+z", "-z"};

// A minimal JSON scanner: just enough to walk the top level of an object and skip any value.
struct Scanner {
  std::string_view s;
  std::size_t i = 0;
  void ws() {
    while (i < s.size() && (s[i] == ' ' || s[i] == '\t' || s[i] == '\n' || s[i] == '\r')) ++i;
  }
  // A string at i (the opening quote); the raw bytes between the quotes go to *raw, and
  // *escaped says whether they hold a backslash escape. False when unterminated.
  bool string(std::string_view* raw, bool* escaped) {
    if (i >= s.size() || s[i] != '"') return false;
    const std::size_t start = ++i;
    *escaped = false;
    while (i < s.size() && s[i] != '"') {
      if (s[i] == '\\') {
        *escaped = true;
        ++i;
      }
      ++i;
    }
    if (i >= s.size()) return false;
    *raw = s.substr(start, i - start);
    ++i;
    return true;
  }
  // Skips one value (string, object, array or scalar). Nesting is counted, not recursed into,
  // so hostile metadata cannot exhaust the stack.
  bool value() {
    ws();
    if (i >= s.size()) return false;
    std::string_view raw;
    bool esc = false;
    if (s[i] == '"') return string(&raw, &esc);
    if (s[i] == '{' || s[i] == '[') {
      std::size_t depth = 0;
      while (i < s.size()) {
        const char c = s[i];
        if (c == '"') {
          if (!string(&raw, &esc)) return false;
          continue;
        }
        if (c == '{' || c == '[') ++depth;
        if (c == '}' || c == ']') {
          if (depth == 0) return false;
          if (--depth == 0) {
            ++i;
            return true;
          }
        }
        ++i;
      }
      return false;
    }
    const std::size_t start = i;
    while (i < s.size() && s[i] != ',' && s[i] != '}' && s[i] != ']' && s[i] != ' ' && s[i] != '\t' &&
           s[i] != '\n' && s[i] != '\r')
      ++i;
    return i > start;
  }
};
}  // namespace

const char* upAxisName(UpAxis a) {
  const int k = static_cast<int>(a);
  return k >= 0 && k < 6 ? kNames[k] : "?";
}

bool parseUpAxis(std::string_view s, UpAxis* out) {
  for (int k = 0; k < 6; ++k)
    if (s == kNames[k]) {
      *out = static_cast<UpAxis>(k);
      return true;
    }
  return false;
}

const char* upAxisNames() { return "+x, -x, +y, -y, +z or -z"; }

bool metadataUpAxis(std::string_view json, UpAxis* out) {
  Scanner sc{json};
  sc.ws();
  if (sc.i >= json.size() || json[sc.i] != '{') return false;
  ++sc.i;
  for (;;) {
    sc.ws();
    if (sc.i >= json.size()) return false;
    if (json[sc.i] == '}') return false;
    std::string_view key;
    bool escaped = false;
    if (!sc.string(&key, &escaped)) return false;
    sc.ws();
    if (sc.i >= json.size() || json[sc.i] != ':') return false;
    ++sc.i;
    sc.ws();
    if (!escaped && key == "up_axis") {
      std::string_view v;
      bool vesc = false;
      if (sc.i < json.size() && json[sc.i] == '"' && sc.string(&v, &vesc) && !vesc) return parseUpAxis(v, out);
      return false;
    }
    if (!sc.value()) return false;
    sc.ws();
    if (sc.i < json.size() && json[sc.i] == ',') {
      ++sc.i;
      continue;
    }
    return false;  // '}' (key not found) or malformed
  }
}

}  // namespace svo::format
