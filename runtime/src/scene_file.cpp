// Scene files (formats/FORMAT.md, "Scene files"): reading with a check of every value, loading
// into a Scene, and the deterministic atomic writer. nlohmann::json is used privately here (it is
// header-only and not part of the runtime's interface).
#include "svo/runtime/scene_file.h"

#include <sys/stat.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <sstream>
#include <unordered_map>

#include <nlohmann/json.hpp>

#include "json_internal.h"
#include "svo/format/format.h"

namespace svo::runtime {
namespace {

using json = nlohmann::json;
// Same as json but with float numbers: its dump() prints the shortest text that reads back to
// the same float (the transforms are floats).
using fjson = nlohmann::basic_json<std::map, std::vector, std::string, bool, std::int64_t, std::uint64_t, float>;

constexpr int kMaxDepth = 32;  // the format nests 4 deep; "extras" may nest a little more

Error invalid(const std::string& file, const std::string& where, const std::string& why) {
  return Error::make(ErrorCode::InvalidFile, file + ": " + where + ": " + why);
}

using json_detail::quoteName;
using json_detail::typeName;

// Checks that `o` has only `allowed` keys (and "extras").
Error onlyKeys(const std::string& file, const std::string& where, const json& o,
               std::initializer_list<const char*> allowed) {
  if (std::string why = json_detail::unknownKey(o, allowed); !why.empty()) return invalid(file, where, why);
  return {};
}

Error nameString(const std::string& file, const std::string& where, const json& v, std::string* out) {
  if (!v.is_string()) return invalid(file, where, std::string("must be a string, not ") + typeName(v));
  const auto& s = v.get_ref<const std::string&>();
  if (s.empty()) return invalid(file, where, "must not be empty");
  if (s.size() > kSceneFileMaxNameBytes) {
    return invalid(file, where, "is " + std::to_string(s.size()) + " bytes long (the limit is " +
                                    std::to_string(kSceneFileMaxNameBytes) + ")");
  }
  if (s.find('\0') != std::string::npos) return invalid(file, where, "contains a NUL character");
  *out = s;
  return {};
}

// The 16 numbers of a transform: finite, in float range, last row 0 0 0 1, then
// Transform::validate() (invertible).
Error parseTransform(const std::string& file, const std::string& where, const json& v, Transform* out) {
  if (!v.is_array()) return invalid(file, where, std::string("must be an array of 16 numbers, not ") + typeName(v));
  if (v.size() != 16) {
    return invalid(file, where, "has " + std::to_string(v.size()) + " values, not 16 (a column-major 4x4 matrix)");
  }
  Transform t;
  for (std::size_t i = 0; i < 16; ++i) {
    const std::string at = where + "[" + std::to_string(i) + "]";
    if (!v[i].is_number()) return invalid(file, at, std::string("must be a number, not ") + typeName(v[i]));
    const double d = v[i].get<double>();
    if (!std::isfinite(d)) return invalid(file, at, "is not finite");
    if (std::fabs(d) > static_cast<double>(std::numeric_limits<float>::max())) {
      return invalid(file, at, "is outside the range of a float");
    }
    t.m[i] = static_cast<float>(d);
  }
  if (t.m[3] != 0.0f || t.m[7] != 0.0f || t.m[11] != 0.0f || t.m[15] != 1.0f) {
    return invalid(file, where,
                   "is not affine: the last row (elements 3, 7, 11, 15 in column-major order) must be 0 0 0 1");
  }
  if (std::string why = t.validate().message; !why.empty()) return invalid(file, where, why);
  *out = t;
  return {};
}

Error parseRoot(const std::string& file, const json& root, SceneFileDescription* d) {
  if (!root.is_object()) return invalid(file, "(root)", std::string("must be a JSON object, not ") + typeName(root));
  if (Error e = onlyKeys(file, "(root)", root, {"format", "version", "objects", "instances"})) return e;
  const auto fmt = root.find("format");
  if (fmt == root.end()) return invalid(file, "format", "is required (\"svo-scene\")");
  if (!fmt->is_string() || fmt->get_ref<const std::string&>() != "svo-scene") {
    return invalid(file, "format", "must be \"svo-scene\" (this is not a svo scene file)");
  }
  const auto ver = root.find("version");
  if (ver == root.end()) return invalid(file, "version", "is required");
  if (!ver->is_number_integer()) return invalid(file, "version", std::string("must be an integer, not ") + typeName(*ver));
  if (ver->get<long long>() != kSceneFileVersion) {
    return invalid(file, "version",
                   std::to_string(ver->get<long long>()) + " is not supported (this reader reads version " +
                       std::to_string(kSceneFileVersion) + ": re-export the scene or upgrade svo)");
  }

  const auto objs = root.find("objects");
  if (objs == root.end()) return invalid(file, "objects", "is required (an array, possibly empty)");
  if (!objs->is_array()) return invalid(file, "objects", std::string("must be an array, not ") + typeName(*objs));
  if (objs->size() > kSceneFileMaxObjects) {
    return invalid(file, "objects", std::to_string(objs->size()) + " objects exceed the limit of " +
                                        std::to_string(kSceneFileMaxObjects));
  }
  std::unordered_map<std::string, std::uint32_t> byName;
  d->objects.reserve(objs->size());
  for (std::size_t i = 0; i < objs->size(); ++i) {
    const std::string at = "objects[" + std::to_string(i) + "]";
    const json& o = (*objs)[i];
    if (!o.is_object()) return invalid(file, at, std::string("must be an object, not ") + typeName(o));
    if (Error e = onlyKeys(file, at, o, {"name", "file"})) return e;
    SceneFileObject so;
    if (!o.contains("name")) return invalid(file, at + ".name", "is required");
    if (Error e = nameString(file, at + ".name", o["name"], &so.name)) return e;
    if (!o.contains("file")) return invalid(file, at + ".file", "is required");
    if (Error e = nameString(file, at + ".file", o["file"], &so.file)) return e;
    const auto [it, fresh] = byName.emplace(so.name, static_cast<std::uint32_t>(i));
    if (!fresh) {
      return invalid(file, at + ".name", quoteName(so.name) + " is also the name of objects[" +
                                             std::to_string(it->second) + "] (names must be unique)");
    }
    d->objects.push_back(std::move(so));
  }

  const auto insts = root.find("instances");
  if (insts == root.end()) return invalid(file, "instances", "is required (an array, possibly empty)");
  if (!insts->is_array()) return invalid(file, "instances", std::string("must be an array, not ") + typeName(*insts));
  if (insts->size() > kSceneFileMaxInstances) {
    return invalid(file, "instances", std::to_string(insts->size()) + " instances exceed the limit of " +
                                          std::to_string(kSceneFileMaxInstances));
  }
  d->instances.reserve(insts->size());
  for (std::size_t i = 0; i < insts->size(); ++i) {
    const std::string at = "instances[" + std::to_string(i) + "]";
    const json& o = (*insts)[i];
    if (!o.is_object()) return invalid(file, at, std::string("must be an object, not ") + typeName(o));
    if (Error e = onlyKeys(file, at, o, {"object", "transform", "id", "visible"})) return e;
    SceneFileInstance si;
    if (!o.contains("object")) return invalid(file, at + ".object", "is required (an object name)");
    std::string name;
    if (Error e = nameString(file, at + ".object", o["object"], &name)) return e;
    const auto it = byName.find(name);
    if (it == byName.end()) return invalid(file, at + ".object", quoteName(name) + " is not the name of an object");
    si.object = it->second;
    if (o.contains("transform")) {
      if (Error e = parseTransform(file, at + ".transform", o["transform"], &si.transform)) return e;
    }
    si.id = static_cast<std::uint32_t>(i + 1);
    if (o.contains("id")) {
      const json& v = o["id"];
      // JSON parsing stores non-negative integers as unsigned, negative ones as signed.
      if (!v.is_number_unsigned() || v.get<std::uint64_t>() > 0xFFFFFFFFull) {
        return invalid(file, at + ".id", "must be an integer in [0, 4294967295]");
      }
      si.id = static_cast<std::uint32_t>(v.get<std::uint64_t>());
    }
    if (o.contains("visible")) {
      if (!o["visible"].is_boolean()) {
        return invalid(file, at + ".visible", std::string("must be true or false, not ") + typeName(o["visible"]));
      }
      si.visible = o["visible"].get<bool>();
    }
    d->instances.push_back(si);
  }
  return {};
}

Error readText(const std::string& path, std::string* text) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) {
    return Error::make(ErrorCode::IoError, path + ": cannot open for reading (" + std::strerror(errno) + ")");
  }
  if (S_ISDIR(st.st_mode)) return Error::make(ErrorCode::IoError, path + ": is a directory, not a scene file");
  if (!S_ISREG(st.st_mode)) return Error::make(ErrorCode::IoError, path + ": is not a regular file");
  if (static_cast<std::uint64_t>(st.st_size) > kSceneFileMaxBytes) {
    return Error::make(ErrorCode::InvalidFile, path + ": " + std::to_string(st.st_size) +
                                                   " bytes exceed the scene file limit of " +
                                                   std::to_string(kSceneFileMaxBytes) + " bytes (256 MiB)");
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) return Error::make(ErrorCode::IoError, path + ": cannot open for reading (" + std::strerror(errno) + ")");
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) return Error::make(ErrorCode::IoError, path + ": read failed");
  *text = ss.str();
  if (text->size() > kSceneFileMaxBytes) {  // grew since the stat
    return Error::make(ErrorCode::InvalidFile, path + ": exceeds the scene file limit of 256 MiB");
  }
  return {};
}

std::string floatText(float f) {
  if (f == std::trunc(f) && std::fabs(f) < 1e7f && !(f == 0.0f && std::signbit(f))) {
    return std::to_string(static_cast<long long>(f));
  }
  return fjson(f).dump();
}

}  // namespace

Error parseSceneFile(const std::string& text, const std::string& name, SceneFileDescription* out) {
  if (out == nullptr) return Error::make(ErrorCode::InvalidArgument, "parseSceneFile: out is null");
  *out = {};
  if (text.size() > kSceneFileMaxBytes) {
    return Error::make(ErrorCode::InvalidFile, name + ": exceeds the scene file limit of 256 MiB");
  }
  // The callback sees every value as it is parsed: it stops the parse at the first one nested
  // too deep or past the instance/object count limits, so an absurd file is refused before its
  // values are stored.
  std::string rootKey;
  std::size_t elements = 0;
  const json::parser_callback_t limits = [&](int depth, json::parse_event_t event, json& parsed) {
    if (depth > kMaxDepth) throw json_detail::ParseStop{"JSON nested deeper than " + std::to_string(kMaxDepth) + " levels"};
    if (depth == 1 && event == json::parse_event_t::key) {
      rootKey = parsed.is_string() ? parsed.get<std::string>() : std::string();
      elements = 0;
    } else if (depth == 2 && (event == json::parse_event_t::value || event == json::parse_event_t::object_end ||
                              event == json::parse_event_t::array_end)) {
      ++elements;
      if (rootKey == "instances" && elements > kSceneFileMaxInstances) {
        throw json_detail::ParseStop{"instances: more than " + std::to_string(kSceneFileMaxInstances) + " instances (the limit)"};
      }
      if (rootKey == "objects" && elements > kSceneFileMaxObjects) {
        throw json_detail::ParseStop{"objects: more than " + std::to_string(kSceneFileMaxObjects) + " objects (the limit)"};
      }
    }
    return true;
  };
  json root;
  if (Error e = json_detail::parseText(text, name, limits, &root)) return e;
  SceneFileDescription d;
  if (Error e = parseRoot(name, root, &d)) return e;
  *out = std::move(d);
  return {};
}

Error readSceneFileDescription(const std::string& path, SceneFileDescription* out) {
  if (out == nullptr) return Error::make(ErrorCode::InvalidArgument, "readSceneFileDescription: out is null");
  *out = {};
  std::string text;
  if (Error e = readText(path, &text)) return e;
  return parseSceneFile(text, path, out);
}

std::string resolveSceneObjectPath(const std::string& scene_path, const std::string& file) {
  const std::filesystem::path f(file);
  if (f.is_absolute()) return file;
  const std::filesystem::path dir = std::filesystem::path(scene_path).parent_path();
  return dir.empty() ? file : (dir / f).string();
}

Error loadSceneFile(const std::string& path, Scene* out, SceneFileInfo* info, bool fullValidation) {
  if (out == nullptr) return Error::make(ErrorCode::InvalidArgument, "loadSceneFile: out is null");
  SceneFileInfo fi;
  if (Error e = readSceneFileDescription(path, &fi.description)) return e;
  const SceneFileDescription& d = fi.description;

  Scene scene;
  // One SvoObject per distinct file (by its canonical path where it exists).
  std::map<std::string, std::shared_ptr<const SvoObject>> opened;
  for (std::size_t i = 0; i < d.objects.size(); ++i) {
    const std::string at = path + ": objects[" + std::to_string(i) + "] (" + quoteName(d.objects[i].name) + ")";
    const std::string resolved = resolveSceneObjectPath(path, d.objects[i].file);
    std::error_code ec;
    std::string key = std::filesystem::weakly_canonical(resolved, ec).string();
    if (ec) key = std::filesystem::path(resolved).lexically_normal().string();
    std::shared_ptr<const SvoObject> obj;
    if (auto it = opened.find(key); it != opened.end()) {
      obj = it->second;
    } else {
      auto fresh = std::make_shared<SvoObject>();
      if (Error e = SvoObject::open(resolved, fresh.get(), fullValidation)) {
        if (e.code != ErrorCode::IoError) e.code = ErrorCode::InvalidFile;
        e.message = at + ": " + e.message;
        return e;
      }
      obj = fresh;
      opened.emplace(key, obj);
    }
    ObjectHandle h = kInvalidHandle;
    if (Error e = scene.addObject(obj, &h)) {
      e.message = at + ": " + e.message;
      return e;
    }
    fi.resolved_files.push_back(resolved);
    fi.object_handles.push_back(h);
  }
  fi.distinct_files = opened.size();
  fi.instance_handles.reserve(d.instances.size());
  for (std::size_t i = 0; i < d.instances.size(); ++i) {
    const SceneFileInstance& si = d.instances[i];
    const std::string at = path + ": instances[" + std::to_string(i) + "]";
    InstanceHandle h = kInvalidHandle;
    if (Error e = scene.addInstance(fi.object_handles[si.object], si.transform, si.id, &h)) {
      e.message = at + ": " + e.message;
      return e;
    }
    if (!si.visible) {
      if (Error e = scene.setVisible(h, false)) {
        e.message = at + ": " + e.message;
        return e;
      }
    }
    fi.instance_handles.push_back(h);
  }
  *out = std::move(scene);
  if (info != nullptr) *info = std::move(fi);
  return {};
}

Error sceneFileText(const SceneFileDescription& d, std::string* out) {
  if (out == nullptr) return Error::make(ErrorCode::InvalidArgument, "sceneFileText: out is null");
  out->clear();
  auto bad = [](const std::string& where, const std::string& why) {
    return Error::make(ErrorCode::InvalidArgument, "scene description: " + where + ": " + why);
  };
  if (d.objects.size() > kSceneFileMaxObjects) return bad("objects", "more than " + std::to_string(kSceneFileMaxObjects));
  if (d.instances.size() > kSceneFileMaxInstances) {
    return bad("instances", "more than " + std::to_string(kSceneFileMaxInstances));
  }
  auto str = [](const std::string& s, std::string* o) -> bool {
    try {
      *o = json(s).dump(-1, ' ', false, json::error_handler_t::strict);
      return true;
    } catch (const json::exception&) {
      return false;  // not valid UTF-8
    }
  };
  std::string text = "{\n  \"format\": \"svo-scene\",\n  \"version\": " + std::to_string(kSceneFileVersion) +
                     ",\n  \"objects\": [";
  std::unordered_map<std::string, std::size_t> names;
  for (std::size_t i = 0; i < d.objects.size(); ++i) {
    const SceneFileObject& o = d.objects[i];
    const std::string at = "objects[" + std::to_string(i) + "]";
    for (const auto* s : {&o.name, &o.file}) {
      if (s->empty() || s->size() > kSceneFileMaxNameBytes || s->find('\0') != std::string::npos) {
        return bad(at, "the name and the file must be 1.." + std::to_string(kSceneFileMaxNameBytes) +
                           " bytes without NUL");
      }
    }
    if (!names.emplace(o.name, i).second) return bad(at + ".name", quoteName(o.name) + " is used twice");
    std::string n, f;
    if (!str(o.name, &n) || !str(o.file, &f)) return bad(at, "the name or the file is not valid UTF-8");
    text += (i ? ",\n    " : "\n    ") + std::string("{\"name\": ") + n + ", \"file\": " + f + "}";
  }
  text += d.objects.empty() ? "],\n" : "\n  ],\n";
  text += "  \"instances\": [";
  for (std::size_t i = 0; i < d.instances.size(); ++i) {
    const SceneFileInstance& si = d.instances[i];
    const std::string at = "instances[" + std::to_string(i) + "]";
    if (si.object >= d.objects.size()) return bad(at + ".object", "index " + std::to_string(si.object) + " out of range");
    if (std::string why = si.transform.validate().message; !why.empty()) return bad(at + ".transform", why);
    std::string n;
    if (!str(d.objects[si.object].name, &n)) return bad(at, "the object name is not valid UTF-8");
    text += (i ? ",\n    " : "\n    ") + std::string("{\"object\": ") + n + ", \"id\": " + std::to_string(si.id);
    if (!si.transform.isIdentity()) {
      text += ", \"transform\": [";
      for (int k = 0; k < 16; ++k) text += (k ? ", " : "") + floatText(si.transform.m[k]);
      text += "]";
    }
    if (!si.visible) text += ", \"visible\": false";
    text += "}";
  }
  text += d.instances.empty() ? "]\n}\n" : "\n  ]\n}\n";
  *out = std::move(text);
  return {};
}

Error writeSceneFile(const std::string& path, const SceneFileDescription& d) {
  std::string text;
  if (Error e = sceneFileText(d, &text)) return e;
  if (format::Error fe = format::writeFileAtomic(path, text.data(), text.size())) {
    Error e = fromFormat(fe);
    e.code = ErrorCode::IoError;
    if (e.message.find(path) == std::string::npos) e.message = path + ": " + e.message;
    return e;
  }
  return {};
}

}  // namespace svo::runtime
