// Internal to the runtime: what the JSON readers (scene_file.cpp, camera_path.cpp) say about the
// values they refuse, so that both files word their messages alike. nlohmann::json stays private
// to the runtime's sources.
#pragma once

#include "svo/runtime/error.h"

#include <nlohmann/json.hpp>

#include <cstdio>
#include <initializer_list>
#include <string>
#include <unordered_set>
#include <vector>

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

// Watches a parse's events for a key given twice in one object. nlohmann::json keeps the last
// value and other readers (and people) may take the first, so a file with a duplicate key means
// two things: the readers refuse it, naming the JSON path of the object and the key.
class DuplicateKeys {
 public:
  void event(nlohmann::json::parse_event_t event, const nlohmann::json& parsed) {
    using E = nlohmann::json::parse_event_t;
    switch (event) {
      case E::object_start:
      case E::array_start:
        push(event == E::object_start);
        break;
      case E::key: {
        Frame& f = frames_[depth_ - 1];
        f.key = parsed.is_string() ? parsed.get<std::string>() : std::string();
        if (!f.keys.insert(f.key).second) {
          throw ParseStop{path() + ": duplicate key " + quoteName(f.key) +
                          " (readers disagree on which value wins; give each key once)"};
        }
        break;
      }
      case E::object_end:
      case E::array_end:
        --depth_;
        finished();
        break;
      case E::value:
        finished();
        break;
    }
  }

 private:
  struct Frame {
    bool object = false;
    std::unordered_set<std::string> keys;  // objects: the keys seen so far
    std::string key;                       // objects: the current member's key
    std::size_t index = 0;                 // arrays: the current element's index
  };
  void push(bool object) {
    if (depth_ == frames_.size()) frames_.emplace_back();
    Frame& f = frames_[depth_++];  // reused: its set keeps its buckets
    f.object = object;
    f.keys.clear();
    f.key.clear();
    f.index = 0;
  }
  // A value of the innermost container is complete: an array moves on to its next element.
  void finished() {
    if (depth_ > 0 && !frames_[depth_ - 1].object) ++frames_[depth_ - 1].index;
  }
  // The innermost object's path, as the readers write paths: "instances[3].extras", "(root)".
  std::string path() const {
    std::string p;
    for (std::size_t i = 0; i + 1 < depth_; ++i) {
      const Frame& f = frames_[i];
      if (f.object) {
        if (!p.empty()) p += '.';
        p += f.key;
      } else {
        p += "[" + std::to_string(f.index) + "]";
      }
    }
    return p.empty() ? "(root)" : p;
  }
  std::vector<Frame> frames_;
  std::size_t depth_ = 0;
};

// Parses `text` with `callback` into *root: InvalidFile "<name>: <why>" when the callback stops
// it or an object gives a key twice, "<name>: not valid JSON (<parser message, at most 300
// bytes>)" on a syntax error.
inline Error parseText(const std::string& text, const std::string& name,
                       const nlohmann::json::parser_callback_t& callback, nlohmann::json* root) {
  DuplicateKeys duplicates;
  const nlohmann::json::parser_callback_t watched = [&](int depth, nlohmann::json::parse_event_t event,
                                                        nlohmann::json& parsed) {
    duplicates.event(event, parsed);
    return callback(depth, event, parsed);
  };
  try {
    *root = nlohmann::json::parse(text, watched, /*allow_exceptions=*/true, /*ignore_comments=*/false);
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
