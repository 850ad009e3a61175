// The import fuzz cases: bytes -> files in a per-process scratch directory -> importScene, whose
// result must keep its contract (scene_check.h). Used by the libFuzzer targets
// (fuzz_import_gltf.cpp, fuzz_import_mesh.cpp) and by the gtest that replays committed inputs
// (tests/bake/test_fuzz_regressions.cpp). docs/FUZZING.md.
//
// glTF: the main file is a .glb when it starts with the "glTF" magic, else a .gltf; companion
// files (fuzz_scratch.h: external buffers and images, by plain name) go next to it. Mesh: one
// selector byte, then the file; selector % 4 picks .obj .ply .off .stl (ASCII and binary PLY/STL
// are told apart by content, as importScene does); an OBJ may carry its .mtl as a companion.
//
// Host independence: every file an import may open lies in the scratch directory, which is
// emptied before each input. An input whose glTF buffer/image URIs could leave it (absolute,
// "..", a percent escape, a backslash, a scheme other than data:), whose JSON this harness cannot
// parse while it might name a "uri", or whose OBJ "mtllib" is not a plain file name, is not
// imported (Outcome::imported false; libFuzzer is told to drop it).
#pragma once

#include "fuzz_scratch.h"
#include "scene_check.h"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>

namespace svo::fuzz {

struct Outcome {
  bool imported = false;
  std::string failure;  // empty when the result kept the contract
};

namespace import_case_detail {

inline bool uriStaysInside(const std::string& u) {
  if (u.rfind("data:", 0) == 0) return u.find("..") == std::string::npos && u.find('\\') == std::string::npos;
  return plainName(u);
}

// True when every buffers[].uri and images[].uri of the JSON stays in the scratch directory.
inline bool urisStayInside(std::string_view json) {
  const bool mayNameUri = json.find("uri") != std::string_view::npos || json.find("\\u") != std::string_view::npos;
  if (!mayNameUri) return true;
  const nlohmann::json root = nlohmann::json::parse(json.begin(), json.end(), nullptr, false);
  if (root.is_discarded()) return false;
  if (!root.is_object()) return true;
  for (const char* key : {"buffers", "images"}) {
    const auto it = root.find(key);
    if (it == root.end() || !it->is_array()) continue;
    for (const auto& item : *it) {
      if (!item.is_object()) continue;
      const auto u = item.find("uri");
      if (u != item.end() && u->is_string() && !uriStaysInside(u->get<std::string>())) return false;
    }
  }
  return true;
}

inline std::string_view trim(std::string_view s) {
  const char* ws = " \t\r\v\f";
  const std::size_t b = s.find_first_not_of(ws);
  if (b == std::string_view::npos) return {};
  return s.substr(b, s.find_last_not_of(ws) - b + 1);
}

// True when every line that mentions mtllib names a plain file.
inline bool materialLibsStayInside(std::string_view obj) {
  std::size_t at = 0;
  while ((at = obj.find("mtllib", at)) != std::string_view::npos) {
    const std::size_t eol = obj.find('\n', at);
    const std::string_view rest =
        obj.substr(at + 6, eol == std::string_view::npos ? std::string_view::npos : eol - at - 6);
    if (!plainName(trim(rest))) return false;
    at += 6;
  }
  return true;
}

inline Outcome importAndCheck(ScratchDir& dir, const std::vector<Part>& parts, const std::string& name) {
  const std::string path = dir.writeParts(parts, name);
  bake::Scene scene;
  const bake::Error e = bake::importScene(path, &scene);
  return Outcome{true, checkImportResult(path, e, scene)};
}

}  // namespace import_case_detail

inline Outcome importGltfCase(const std::uint8_t* data, std::size_t size) {
  using namespace import_case_detail;
  static ScratchDir dir("gltf");
  const std::vector<Part> parts = splitParts(data, size);
  const Part& main = parts[0];
  const bool glb = main.size >= 4 && std::memcmp(main.data, "glTF", 4) == 0;
  std::string_view json(reinterpret_cast<const char*>(main.data), main.size);
  if (glb) {
    std::uint32_t len = 0;
    if (main.size >= 20) std::memcpy(&len, main.data + 12, 4);
    json = main.size >= 20 && len <= main.size - 20 ? json.substr(20, len) : std::string_view();
  }
  if (!urisStayInside(json)) return {};
  return importAndCheck(dir, parts, glb ? "input.glb" : "input.gltf");
}

inline Outcome importMeshCase(const std::uint8_t* data, std::size_t size) {
  using namespace import_case_detail;
  static ScratchDir dir("mesh");
  static const char* const kNames[4] = {"input.obj", "input.ply", "input.off", "input.stl"};
  if (size < 1) return {};
  const unsigned kind = data[0] % 4u;
  std::vector<Part> parts = splitParts(data + 1, size - 1);
  if (kind == 0) {
    if (!materialLibsStayInside(std::string_view(reinterpret_cast<const char*>(parts[0].data), parts[0].size)))
      return {};
  } else {  // only OBJ reads companion files: the whole input is the file
    parts.resize(1);
    parts[0].size = size - 1;
  }
  return importAndCheck(dir, parts, kNames[kind]);
}

}  // namespace svo::fuzz
