// The meshoptimizer LOD chain, its memory and screen-space-error switching (mesh_lod.h).
#include "svo/reference/mesh_lod.h"

#include <glm/geometric.hpp>
#include <meshoptimizer.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <string>

namespace svo::reference {

using bake::Error;
using bake::ErrorCode;

std::uint32_t vertexStride(const bake::MeshPart& part) {
  std::uint32_t s = 12;
  if (!part.normals.empty()) s += 12;
  if (!part.uvs.empty()) s += 8;
  if (!part.colors.empty()) s += 4;
  return s;
}

void sceneBytes(const bake::Scene& scene, std::uint64_t* vertex_bytes, std::uint64_t* index_bytes) {
  *vertex_bytes = 0;
  *index_bytes = 0;
  for (const bake::MeshPart& p : scene.parts) {
    *vertex_bytes += static_cast<std::uint64_t>(vertexStride(p)) * p.positions.size();
    *index_bytes += 12ull * p.triangles.size();
  }
}

namespace {

std::uint64_t countTriangles(const bake::Scene& s) {
  std::uint64_t n = 0;
  for (const bake::MeshPart& p : s.parts) n += p.triangles.size();
  return n;
}
std::uint64_t countVertices(const bake::Scene& s) {
  std::uint64_t n = 0;
  for (const bake::MeshPart& p : s.parts) n += p.positions.size();
  return n;
}

void fillLod(MeshLod* lod) {
  lod->triangles = countTriangles(lod->scene);
  lod->vertices = countVertices(lod->scene);
  sceneBytes(lod->scene, &lod->vertex_bytes, &lod->index_bytes);
}

// Simplifies one part to about `ratio` of its triangles; *absError gets meshoptimizer's error
// in world units.
bake::MeshPart simplifyPart(const bake::MeshPart& in, double ratio, double* absError) {
  bake::MeshPart out;
  out.material = in.material;
  out.name = in.name;
  *absError = 0.0;
  if (in.triangles.empty()) return out;
  std::vector<unsigned> indices(3 * in.triangles.size());
  for (std::size_t t = 0; t < in.triangles.size(); ++t)
    for (std::size_t k = 0; k < 3; ++k) indices[3 * t + k] = in.triangles[t][k];
  const std::size_t targetTris = static_cast<std::size_t>(std::floor(static_cast<double>(in.triangles.size()) * ratio));
  std::vector<unsigned> dst(indices.size());
  float relError = 0.0f;
  const float* pos = in.positions.data()->data();
  const std::size_t n = meshopt_simplify(dst.data(), indices.data(), indices.size(), pos, in.positions.size(),
                                         sizeof(float) * 3, 3 * targetTris, 1.0f, 0, &relError);
  dst.resize(n);
  *absError = static_cast<double>(relError) *
              static_cast<double>(meshopt_simplifyScale(pos, in.positions.size(), sizeof(float) * 3));
  // Compact the referenced vertices in first-use order.
  std::vector<std::uint32_t> remap(in.positions.size(), std::numeric_limits<std::uint32_t>::max());
  out.triangles.resize(n / 3);
  for (std::size_t i = 0; i < n; ++i) {
    const unsigned v = dst[i];
    if (remap[v] == std::numeric_limits<std::uint32_t>::max()) {
      remap[v] = static_cast<std::uint32_t>(out.positions.size());
      out.positions.push_back(in.positions[v]);
      if (!in.normals.empty()) out.normals.push_back(in.normals[v]);
      if (!in.colors.empty()) out.colors.push_back(in.colors[v]);
      if (!in.uvs.empty()) out.uvs.push_back(in.uvs[v]);
    }
    out.triangles[i / 3][i % 3] = remap[v];
  }
  return out;
}

// Merges the vertices of each part that share a position (meshopt_generateVertexRemap on the
// position stream). meshoptimizer does not collapse across the attribute seams of a mesh whose
// corners are all separate vertices (a triangle soup: every vertex is a locked seam), so the
// chain simplifies the welded mesh. A welded vertex gets the normalised sum of its wedges'
// normals and the colour and uv of its first wedge.
bake::Scene weldByPosition(const bake::Scene& in) {
  bake::Scene out;
  out.materials = in.materials;
  out.textures = in.textures;
  out.bounds_min = in.bounds_min;
  out.up_axis = in.up_axis;
  out.bounds_max = in.bounds_max;
  out.stats = in.stats;
  for (const bake::MeshPart& p : in.parts) {
    bake::MeshPart w;
    w.material = p.material;
    w.name = p.name;
    std::vector<unsigned> indices(3 * p.triangles.size());
    for (std::size_t t = 0; t < p.triangles.size(); ++t)
      for (std::size_t k = 0; k < 3; ++k) indices[3 * t + k] = p.triangles[t][k];
    std::vector<unsigned> remap(p.positions.size());
    const std::size_t unique = p.triangles.empty() ? 0
        : meshopt_generateVertexRemap(remap.data(), indices.data(), indices.size(), p.positions.data()->data(),
                                      p.positions.size(), sizeof(float) * 3);
    w.positions.resize(unique);
    if (!p.normals.empty()) w.normals.assign(unique, {0.0f, 0.0f, 0.0f});
    if (!p.colors.empty()) w.colors.resize(unique);
    if (!p.uvs.empty()) w.uvs.resize(unique);
    std::vector<bool> seen(unique, false);
    std::vector<std::array<double, 3>> nsum(p.normals.empty() ? 0 : unique, {0.0, 0.0, 0.0});
    for (std::size_t v = 0; v < p.positions.size(); ++v) {
      const unsigned r = remap[v];
      if (r >= unique) continue;  // unreferenced
      if (!p.normals.empty())
        for (int c = 0; c < 3; ++c) nsum[r][c] += p.normals[v][c];
      if (seen[r]) continue;
      seen[r] = true;
      w.positions[r] = p.positions[v];
      if (!p.colors.empty()) w.colors[r] = p.colors[v];
      if (!p.uvs.empty()) w.uvs[r] = p.uvs[v];
    }
    for (std::size_t r = 0; r < nsum.size(); ++r) {
      const double l = std::sqrt(nsum[r][0] * nsum[r][0] + nsum[r][1] * nsum[r][1] + nsum[r][2] * nsum[r][2]);
      for (int c = 0; c < 3; ++c) w.normals[r][c] = l > 0.0 ? static_cast<float>(nsum[r][c] / l) : 0.0f;
    }
    w.triangles.resize(p.triangles.size());
    for (std::size_t t = 0; t < p.triangles.size(); ++t)
      for (std::size_t k = 0; k < 3; ++k) w.triangles[t][k] = remap[p.triangles[t][k]];
    out.parts.push_back(std::move(w));
  }
  return out;
}

}  // namespace

Error buildLodChain(const bake::Scene& scene, const MeshLodOptions& options, std::vector<MeshLod>* chain) {
  chain->clear();
  if (!(options.ratio > 0.0 && options.ratio < 1.0))
    return Error::make(ErrorCode::InvalidArgument, "LOD ratio must be between 0 and 1 (exclusive)");
  for (const bake::MeshPart& p : scene.parts)
    for (const auto& t : p.triangles)
      if (t[0] >= p.positions.size() || t[1] >= p.positions.size() || t[2] >= p.positions.size())
        return Error::make(ErrorCode::InvalidInput, "a triangle has an index out of range");
  MeshLod lod0;
  lod0.scene = scene;
  fillLod(&lod0);
  if (lod0.triangles == 0) return Error::make(ErrorCode::InvalidInput, "scene has no triangles");
  chain->push_back(std::move(lod0));
  const bake::Scene welded = weldByPosition(scene);
  for (std::uint32_t step = 0; step < options.max_steps; ++step) {
    const MeshLod& prev = chain->back();
    if (prev.triangles <= options.min_triangles) break;
    const bake::Scene& src = step == 0 ? welded : prev.scene;
    MeshLod next;
    next.scene.materials = prev.scene.materials;
    next.scene.textures = prev.scene.textures;
    next.scene.up_axis = prev.scene.up_axis;
    next.scene.bounds_min = prev.scene.bounds_min;  // the source bounds: same framing at every LOD
    next.scene.bounds_max = prev.scene.bounds_max;
    for (const bake::MeshPart& p : src.parts) {
      double e = 0.0;
      next.scene.parts.push_back(simplifyPart(p, options.ratio, &e));
      next.step_error = std::max(next.step_error, e);
    }
    fillLod(&next);
    next.scene.stats = prev.scene.stats;
    next.scene.stats.triangles = next.triangles;
    if (next.triangles == 0 || static_cast<double>(next.triangles) > 0.9 * static_cast<double>(prev.triangles)) break;
    next.error = prev.error + next.step_error;
    chain->push_back(std::move(next));
  }
  return Error::ok();
}

double projectedErrorPixels(double error, const runtime::Camera& camera, const runtime::Bounds& bounds) {
  const glm::dvec3 f = glm::normalize(camera.target - camera.eye);
  double nearest = std::numeric_limits<double>::infinity();
  for (unsigned c = 0; c < 8; ++c) {
    const glm::dvec3 p((c & 1u) ? bounds.max.x : bounds.min.x, (c & 2u) ? bounds.max.y : bounds.min.y,
                       (c & 4u) ? bounds.max.z : bounds.min.z);
    nearest = std::min(nearest, glm::dot(p - camera.eye, f));
  }
  if (!(nearest > 0.0)) return std::numeric_limits<double>::infinity();
  const double tanHalf = std::tan(camera.fov_deg * 3.14159265358979323846 / 360.0);
  return error * static_cast<double>(camera.height) / (2.0 * nearest * tanHalf);
}

std::size_t selectLod(const std::vector<MeshLod>& chain, const runtime::Camera& camera,
                      const runtime::Bounds& bounds, double pixel_target) {
  std::size_t best = 0;
  for (std::size_t k = 0; k < chain.size(); ++k)
    if (projectedErrorPixels(chain[k].error, camera, bounds) < pixel_target) best = k;
  return best;
}

}  // namespace svo::reference
