// error.cpp: printable(), the one escaping of file content quoted in messages (svo/bake/error.h).
#include "svo/bake/error.h"

#include <algorithm>
#include <cstdint>

namespace svo::bake {

namespace {
// Length of the valid UTF-8 sequence starting at s[i] (1..4), or 0 when it is not one (overlong
// forms, surrogates and code points above U+10FFFF are invalid).
std::size_t utf8Length(std::string_view s, std::size_t i) {
  const auto b = [&](std::size_t k) { return static_cast<std::uint8_t>(s[k]); };
  const std::uint8_t c = b(i);
  std::size_t n = 0;
  std::uint32_t cp = 0;
  if (c >= 0xC2 && c <= 0xDF) {
    n = 2;
    cp = c & 0x1Fu;
  } else if (c >= 0xE0 && c <= 0xEF) {
    n = 3;
    cp = c & 0x0Fu;
  } else if (c >= 0xF0 && c <= 0xF4) {
    n = 4;
    cp = c & 0x07u;
  } else {
    return 0;
  }
  if (i + n > s.size()) return 0;
  for (std::size_t k = 1; k < n; ++k) {
    if ((b(i + k) & 0xC0u) != 0x80u) return 0;
    cp = (cp << 6) | (b(i + k) & 0x3Fu);
  }
  if ((n == 3 && cp < 0x800) || (n == 4 && (cp < 0x10000 || cp > 0x10FFFF)) || (cp >= 0xD800 && cp <= 0xDFFF)) return 0;
  if (cp >= 0x80 && cp <= 0x9F) return 0;  // C1 control characters (U+0080..U+009F)
  // Bidirectional overrides and isolates reorder what a terminal shows after them.
  if ((cp >= 0x202A && cp <= 0x202E) || (cp >= 0x2066 && cp <= 0x2069)) return 0;
  return n;
}
}  // namespace

std::string printable(std::string_view text, std::size_t max_bytes) {
  static const char kHex[] = "0123456789abcdef";
  std::string out;
  out.reserve(std::min(text.size(), max_bytes) + 8);
  // Text that is not valid UTF-8 as a whole is binary: then no byte >= 0x80 is kept, even where a
  // few happen to form a valid sequence.
  bool text_is_utf8 = true;
  for (std::size_t k = 0; k < std::min(text.size(), max_bytes) && text_is_utf8;) {
    const std::size_t n = static_cast<std::uint8_t>(text[k]) < 0x80 ? 1 : utf8Length(text, k);
    text_is_utf8 = n != 0;
    k += n;
  }
  std::size_t i = 0;
  while (i < text.size()) {
    const auto c = static_cast<std::uint8_t>(text[i]);
    std::size_t n = 1;
    if (c >= 0x80) n = text_is_utf8 ? utf8Length(text, i) : 0;
    if (i + (n == 0 ? 1 : n) > max_bytes) break;
    if (n == 0 || c < 0x20 || c == 0x7F) {
      if (c == '\t') {
        out += '\t';
      } else {
        out += "\\x";
        out += kHex[c >> 4];
        out += kHex[c & 15];
      }
      ++i;
      continue;
    }
    out.append(text.data() + i, n);
    i += n;
  }
  if (i < text.size()) out += "...";
  return out;
}

}  // namespace svo::bake
