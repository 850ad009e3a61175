// Internal to the runtime: what the JSON readers (scene_file.cpp, camera_path.cpp) say about the
// values they refuse, so that both files word their messages alike. nlohmann::json stays private
// to the runtime's sources.
#pragma once

#include "svo/runtime/error.h"

#include <nlohmann/json.hpp>

#include <cstdio>
#include <initializer_list>
#include <string>

namespace svo::runtime::json_detail {

// Up to 60 bytes of a name for messages, control characters escaped.
inline std::string quoteName(const std::string& s) {
  std::string out = "'";
  for (std::size_t i = 0; i < s.size() && i < 60; ++i) {
    const auto c = static_cast<unsigned char>(s[i]);
    if (c < 0x20 || c == 0x7f) {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\x%02X", c);
      out += buf;
    } else {
      out += static_cast<char>(c);
    }
  }
  if (s.size() > 60) out += "...";
  return out + "'";
}

// "an object", "a number", ... for "must be X, not <typeName>".
inline const char* typeName(const nlohmann::json& v) {
  using t = nlohmann::json::value_t;
  switch (v.type()) {
    case t::null: return "null";
    case t::object: return "an object";
    case t::array: return "an array";
    case t::string: return "a string";
    case t::boolean: return "a boolean";
    case t::number_integer:
    case t::number_unsigned: return "an integer";
    case t::number_float: return "a number";
    default: return "something else";
  }
}

// Empty when every key of object `o` is one of `allowed` or "extras" (any JSON, ignored), else the
// reason naming the first other key.
inline std::string unknownKey(const nlohmann::json& o, std::initializer_list<const char*> allowed) {
  for (auto it = o.begin(); it != o.end(); ++it) {
    if (it.key() == "extras") continue;
    bool ok = false;
    for (const char* a : allowed) ok = ok || it.key() == a;
    if (!ok) {
      return "unknown key " + quoteName(it.key()) +
             " (misspelt? unknown keys are errors; put application data under \"extras\")";
    }
  }
  return {};
}

// Thrown by a reader's parser callback to stop the parse with `why` (a limit it enforces while
// the text is read, before the value is stored).
struct ParseStop {
  std::string why;
};

// Parses `text` with `callback` into *root: InvalidFile "<name>: <why>" when the callback stops
// it, "<name>: not valid JSON (<parser message, at most 300 bytes>)" on a syntax error.
inline Error parseText(const std::string& text, const std::string& name,
                       const nlohmann::json::parser_callback_t& callback, nlohmann::json* root) {
  try {
    *root = nlohmann::json::parse(text, callback, /*allow_exceptions=*/true, /*ignore_comments=*/false);
  } catch (const ParseStop& stop) {
    return Error::make(ErrorCode::InvalidFile, name + ": " + stop.why);
  } catch (const nlohmann::json::exception& e) {
    std::string what = e.what();
    if (what.size() > 300) what = what.substr(0, 300) + "...";
    return Error::make(ErrorCode::InvalidFile, name + ": not valid JSON (" + what + ")");
  }
  return {};
}

}  // namespace svo::runtime::json_detail
