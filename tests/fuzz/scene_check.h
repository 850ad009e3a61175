// Shared by the import fuzz cases (import_case.h): what importScene() promises about its result,
// checked on every input (docs/IMPORT.md).
#pragma once

#include "svo/bake/import.h"

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

namespace svo::fuzz {

#define SVO_REQUIRE(cond) \
  do {                     \
    if (!(cond)) return "importScene broke its contract: " #cond; \
  } while (0)

// Empty when the result keeps the contract, else the broken condition.
inline std::string checkImportResult(const std::string& path, const bake::Error& e, const bake::Scene& s) {
  if (e) {
    // Failure: a message naming the file, and an empty scene.
    SVO_REQUIRE(e.message.rfind(path, 0) == 0);
    SVO_REQUIRE(s.parts.empty() && s.materials.empty() && s.textures.empty() && s.stats.triangles == 0);
    return {};
  }
  std::uint64_t triangles = 0;
  for (const bake::MeshPart& p : s.parts) {
    const std::size_t n = p.positions.size();
    SVO_REQUIRE(n > 0 && n <= bake::kImportMaxVertices);
    SVO_REQUIRE(p.normals.empty() || p.normals.size() == n);
    SVO_REQUIRE(p.colors.empty() || p.colors.size() == n);
    SVO_REQUIRE(p.uvs.empty() || p.uvs.size() == n);
    SVO_REQUIRE(p.material >= -1 && (p.material < 0 || static_cast<std::size_t>(p.material) < s.materials.size()));
    for (const auto& v : p.positions)
      for (int a = 0; a < 3; ++a) {
        SVO_REQUIRE(std::isfinite(v[a]) && std::fabs(v[a]) <= bake::kImportMaxCoordinate);
        SVO_REQUIRE(v[a] >= s.bounds_min[a] && v[a] <= s.bounds_max[a]);
      }
    for (const auto& c : p.colors)
      for (float x : c) SVO_REQUIRE(x >= 0.0f && x <= 1.0f);
    for (const auto& nv : p.normals)
      for (float x : nv) SVO_REQUIRE(std::isfinite(x));
    for (const auto& uv : p.uvs) SVO_REQUIRE(std::isfinite(uv[0]) && std::isfinite(uv[1]));
    std::vector<bool> used(n, false);
    for (const auto& t : p.triangles)
      for (std::uint32_t i : t) {
        SVO_REQUIRE(i < n);
        used[i] = true;
      }
    for (bool u : used) SVO_REQUIRE(u);  // unreferenced vertices are removed
    triangles += p.triangles.size();
  }
  SVO_REQUIRE(triangles > 0 && triangles == s.stats.triangles && triangles <= bake::kImportMaxTriangles);
  for (const bake::Material& m : s.materials)
    SVO_REQUIRE(m.texture >= -1 && (m.texture < 0 || static_cast<std::size_t>(m.texture) < s.textures.size()));
  for (const bake::Texture& t : s.textures) {
    SVO_REQUIRE(t.width > 0 && t.height > 0 && t.width <= bake::kImportMaxTextureSize &&
            t.height <= bake::kImportMaxTextureSize);
    SVO_REQUIRE(t.rgba.size() == static_cast<std::size_t>(t.width) * static_cast<std::size_t>(t.height) * 4);
  }
  return {};
}

#undef SVO_REQUIRE

}  // namespace svo::fuzz
