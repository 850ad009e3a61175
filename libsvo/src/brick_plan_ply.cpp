// The streaming plan of a PLY file (svo/bake/brick.h, PlyBrickPlanner): the vertices in memory,
// the faces streamed from the mapped file for each pass. Every rule below is the in-core import's
// (importPly, polygonMeshToScene and finalizeScene in import.cpp) restated per triangle, so that
// the plan and the brick triangle files equal those made from importScene's Scene
// (tests/bake/test_bake_bricks_cli.cpp compares the bytes).
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>

#include "import_internal.h"
#include "svo/bake/brick.h"
#include "svo/bake/import.h"
#include "svo/format/format.h"

namespace svo::bake {

struct PlyBrickPlanner::Impl {
  std::string path;
  detail::PlyFaceStream stream;
  Progress* progress = nullptr;
  Scene summary;
  bool fcolor = false, vcolor = false, vnormal = false;
  std::vector<std::array<float, 4>> colors;  // linear, clamped (vertex colours)
  std::uint64_t kept = 0, dropped = 0, positions = 0;
  double area = 0;

  // Calls f(a, b, c, face colour) for each triangle the import keeps, in the import's order (faces
  // in file order, each fan triangulated), and counts the import's degenerate ones when `count`.
  template <typename F>
  Error triangles(F&& f, bool count) {
    detail::ImportProgress ip(progress, path);
    const auto& pts = stream.vertices().points;
    std::uint64_t total = 0;
    Error inner;
    detail::PlyFaceSink sink = [&](const std::uint32_t* fv, std::size_t n, const std::array<float, 4>& c,
                                   bool) -> Error {
      for (std::size_t k = 1; k + 1 < n; ++k) {
        if (++total > kImportMaxTriangles) {
          return Error::make(ErrorCode::OverBudget, path + ": more than " + std::to_string(kImportMaxTriangles) +
                                                        " triangles (import limit)");
        }
        const std::uint32_t t[3] = {fv[0], fv[k], fv[k + 1]};
        if (detail::degenerateTriangle(pts[t[0]], pts[t[1]], pts[t[2]])) {
          if (count) ++dropped;
          continue;
        }
        if (Error e = f(t, c)) return e;
      }
      return Error::ok();
    };
    std::uint64_t rejected = 0;
    if (Error e = stream.faces(sink, &rejected, &ip)) return e;
    if (count && rejected > 0) {
      summary.warnings.push_back(path + ": " + std::to_string(rejected) +
                                 " faces with fewer than 3 vertices or a vertex index out of range were skipped");
    }
    return Error::ok();
  }

  // planBake's plan of the scene (the voxel budget checked, not the memory).
  Error whole(const BakeOptions& options, BakePlan* out) const {
    BakePlan p;
    p.triangles = kept;
    if (Error e = makeGrid(summary.bounds_min, summary.bounds_max, options.resolution, options.voxel_size, &p.grid)) {
      return e;
    }
    p.surface_area = area;
    const double h = p.grid.voxel_size;
    double est = std::max(1.5 * area / (h * h), static_cast<double>(kept));
    est = std::min(est, std::pow(static_cast<double>(p.grid.resolution), 3.0));
    p.estimated_voxels = static_cast<std::uint64_t>(std::ceil(est));
    // sceneBytes (bake.cpp) of the Scene the import would hold.
    const std::uint64_t perPosition = 12 + (vnormal ? 12 : 0) + ((vcolor || fcolor) ? 16 : 0) + 24;
    const std::uint64_t sceneBytes = positions * perPosition + kept * (12 + 20);
    p.estimated_peak_bytes = sceneBytes + kPeakBytesPerVoxel * p.estimated_voxels + kPeakBytesFixed;
    *out = p;
    if (p.estimated_voxels > options.max_voxels) {
      return Error::make(ErrorCode::OverBudget,
                         "estimated " + std::to_string(p.estimated_voxels) + " leaf voxels at resolution " +
                             std::to_string(p.grid.resolution) + " (voxel size " + std::to_string(p.grid.voxel_size) +
                             ") exceed the limit of " + std::to_string(options.max_voxels) + " (surface area " +
                             std::to_string(area) + "); lower the resolution or raise --max-voxels");
    }
    return checkFormatLimit(p);
  }
};

PlyBrickPlanner::PlyBrickPlanner() : impl_(new Impl) {}
PlyBrickPlanner::~PlyBrickPlanner() { delete impl_; }
const Scene& PlyBrickPlanner::summary() const { return impl_->summary; }

Error PlyBrickPlanner::open(const std::string& path, Progress* progress) {
  Impl& m = *impl_;
  m.path = path;
  m.progress = progress;
  if (progress) progress->start("import");
  struct EndGuard {
    Progress* p;
    ~EndGuard() {
      if (p) p->end();
    }
  } guard{progress};
  detail::ImportProgress ip(progress, path);
  if (Error e = m.stream.open(path, &ip)) return e;
  const detail::PolygonMesh& v = m.stream.vertices();
  if (v.first_nonfinite >= 0) {
    return Error::make(ErrorCode::InvalidInput,
                       path + ": vertex " + std::to_string(v.first_nonfinite) + ": non-finite coordinate (nan/inf)");
  }
  m.vcolor = !v.vcolor.empty();
  m.fcolor = !m.vcolor && m.stream.faceColours();
  m.vnormal = !v.vnormal.empty();
  const std::string partName = "mesh '" + std::filesystem::path(path).filename().string() + "'";
  const std::string where = path + ": " + partName + ": ";
  const std::size_t nv = v.points.size();
  if (nv > kImportMaxVertices) {
    return Error::make(ErrorCode::OverBudget, where + std::to_string(nv) + " vertices exceed the import limit of " +
                                                  std::to_string(kImportMaxVertices));
  }
  for (std::size_t i = 0; i < nv; ++i) {
    const auto& p = v.points[i];
    if (!detail::importCoordinateOk(p[0]) || !detail::importCoordinateOk(p[1]) || !detail::importCoordinateOk(p[2])) {
      return Error::make(ErrorCode::InvalidInput, where + "vertex " + std::to_string(i) +
                                                      " has a coordinate beyond +-1e15 or not finite (world space)");
    }
  }
  // Pass 1: the kept triangles, their area (in order, as sceneSurfaceArea), the used vertices.
  std::vector<bool> used(nv, false);
  m.kept = m.dropped = 0;
  m.area = 0;
  const auto& pts = v.points;
  if (Error e = m.triangles(
          [&](const std::uint32_t* t, const std::array<float, 4>&) {
            ++m.kept;
            for (int k = 0; k < 3; ++k) used[t[k]] = true;
            const auto &a = pts[t[0]], &b = pts[t[1]], &c = pts[t[2]];
            const double ux = double(b[0]) - a[0], uy = double(b[1]) - a[1], uz = double(b[2]) - a[2];
            const double vx = double(c[0]) - a[0], vy = double(c[1]) - a[1], vz = double(c[2]) - a[2];
            const double cx = uy * vz - uz * vy, cy = uz * vx - ux * vz, cz = ux * vy - uy * vx;
            const double ar = 0.5 * std::sqrt(cx * cx + cy * cy + cz * cz);
            if (std::isfinite(ar)) m.area += ar;
            return Error::ok();
          },
          true)) {
    return e;
  }
  if (m.kept + m.dropped == 0) {
    return Error::make(ErrorCode::InvalidInput, path + ": no faces (" + std::to_string(nv) +
                                                    " vertices read; a point cloud, a line set or not a .ply file)");
  }
  // finalizeScene: normals (all of them or none), colours (linear, clamped), then the triangles.
  if (m.vnormal) {
    auto& normals = const_cast<detail::PolygonMesh&>(v).vnormal;
    bool bad = false;
    for (const auto& n : normals) {
      const double len = std::sqrt(double(n[0]) * n[0] + double(n[1]) * n[1] + double(n[2]) * n[2]);
      if (!std::isfinite(len) || !(len > 1e-20)) bad = true;
    }
    if (bad) {
      m.summary.warnings.push_back(where + "normals are zero or non-finite; normals of this part ignored");
      m.vnormal = false;
      std::vector<std::array<float, 3>>().swap(normals);
    } else {
      for (auto& n : normals) {
        const double len = std::sqrt(double(n[0]) * n[0] + double(n[1]) * n[1] + double(n[2]) * n[2]);
        for (float& c : n) c = static_cast<float>(c / len);
      }
    }
  }
  if (m.vcolor) {
    auto& vc = const_cast<detail::PolygonMesh&>(v).vcolor;
    bool clamped = false;
    for (std::size_t i = 0; i < vc.size(); ++i) {
      vc[i] = detail::toLinear(vc[i]);
      for (float& c : vc[i]) {
        if (!std::isfinite(c)) {
          return Error::make(ErrorCode::InvalidInput, where + "vertex " + std::to_string(i) + " has a non-finite colour");
        }
        if (c < 0.0f || c > 1.0f) {
          clamped = true;
          c = std::clamp(c, 0.0f, 1.0f);
        }
      }
    }
    if (clamped) m.summary.warnings.push_back(where + "vertex colours outside [0,1] clamped");
  }
  if (m.dropped > 0) {
    m.summary.warnings.push_back(where + std::to_string(m.dropped) + " of " + std::to_string(m.kept + m.dropped) +
                                 " triangles are degenerate (zero area) and were dropped");
  }
  if (m.kept == 0) {
    return Error::make(ErrorCode::InvalidInput, path + ": no non-degenerate triangles (" + std::to_string(m.dropped) +
                                                    " degenerate triangles dropped)");
  }
  std::array<float, 3> lo{std::numeric_limits<float>::max(), std::numeric_limits<float>::max(),
                          std::numeric_limits<float>::max()};
  std::array<float, 3> hi{-lo[0], -lo[1], -lo[2]};
  m.positions = 0;
  for (std::size_t i = 0; i < nv; ++i) {  // vertex order, as finalizeScene (signed zeros)
    if (!used[i]) continue;
    ++m.positions;
    for (int k = 0; k < 3; ++k) {
      lo[k] = std::min(lo[k], pts[i][k]);
      hi[k] = std::max(hi[k], pts[i][k]);
    }
  }
  if (m.fcolor) m.positions = 3 * m.kept;  // each triangle its own vertices
  m.summary.bounds_min = lo;
  m.summary.bounds_max = hi;
  m.summary.stats.triangles = m.kept;
  m.summary.stats.degenerate_triangles = m.dropped;
  m.summary.stats.meshes = 1;
  m.summary.up_axis = sourceUpAxis("mesh.ply");
  m.summary.parts.resize(1);
  m.summary.parts[0].name = partName;
  return Error::ok();
}

namespace {
Error checkLevel(const BakePlan& whole, std::uint32_t level) {
  std::uint32_t n = 0;
  while ((1u << n) < whole.grid.resolution) ++n;
  if (level > n || level > kMaxBrickLevel) {
    return Error::make(ErrorCode::InvalidArgument, "brick level " + std::to_string(level) + " is not in [0, " +
                                                       std::to_string(std::min(n, kMaxBrickLevel)) +
                                                       "] for resolution " + std::to_string(whole.grid.resolution));
  }
  return Error::ok();
}
}  // namespace

Error PlyBrickPlanner::wholePlan(const BakeOptions& options, BakePlan* out) const { return impl_->whole(options, out); }

void PlyBrickPlanner::close() {
  Scene summary = std::move(impl_->summary);
  delete impl_;
  impl_ = new Impl;
  impl_->summary = std::move(summary);
}

Error PlyBrickPlanner::plan(const BakeOptions& options, int level, BrickPlan* out, Progress* progress) {
  Impl& m = *impl_;
  m.progress = progress;
  BakePlan whole;
  if (Error e = m.whole(options, &whole)) return e;
  const auto& pts = m.stream.vertices().points;
  // What the bricks and the plan hold (brickMemory's rules): the vertex array while planning (the
  // faces are streamed), one part of positions and the file's attributes per brick.
  BrickMemory memory;
  const std::uint64_t nv = pts.size();
  memory.plan_bytes = nv * (12 + (m.vnormal ? 12 : 0) + (m.vcolor ? 16 : 0)) + nv / 8;  // + the used-vertex bits
  const std::uint64_t attrs = 36 + (m.vnormal ? 36 : 0) + ((m.vcolor || m.fcolor) ? 48 : 0);
  memory.record_bytes = 12 + attrs;
  memory.bytes_per_triangle = attrs + 12 + std::max<std::uint64_t>(memory.record_bytes, 72 + 20);
  memory.buffer_bytes = brickTriangleBufferBytes(options.max_memory);
  auto planLevel = [&](std::uint32_t l, BrickPlan* plan) -> Error {
    if (Error e = checkLevel(whole, l)) return e;
    BrickPass pass(whole, l, brickPairLimit(whole), memory);
    std::vector<std::uint64_t> codes;
    bool degenerate = false;
    if (Error e = m.triangles(
            [&](const std::uint32_t* t, const std::array<float, 4>&) {
              Error err = pass.add(pts[t[0]], pts[t[1]], pts[t[2]], &codes, &degenerate);
              if (err.code == ErrorCode::InvalidInput) err.message = m.summary.parts[0].name + ": " + err.message;
              return err;
            },
            false)) {
      return e;
    }
    pass.finish(plan);
    return Error::ok();
  };
  if (level >= 0) return planLevel(static_cast<std::uint32_t>(level), out);
  return chooseBrickLevelWith(whole, options.max_memory, memory, planLevel, out);
}

Error PlyBrickPlanner::write(const BrickPlan& plan, const BrickSceneInfo& info_in, const std::string& dir,
                             const std::string& stem, std::string* scene_file, std::vector<std::string>* names,
                             Progress* progress, std::size_t buffer_bytes) {
  Impl& m = *impl_;
  m.progress = progress;
  BrickSceneInfo info = info_in;
  BrickTriangleWriter writer(dir, stem, info, plan.level, buffer_bytes);
  BrickPass pass(plan.bake, plan.level, ~std::uint64_t{0});
  const detail::PolygonMesh& v = m.stream.vertices();
  std::vector<std::uint64_t> codes;
  bool degenerate = false;
  std::uint64_t index = 0;
  if (Error e = m.triangles(
          [&](const std::uint32_t* t, const std::array<float, 4>& faceColour) -> Error {
            if (Error err = pass.add(v.points[t[0]], v.points[t[1]], v.points[t[2]], &codes, &degenerate)) return err;
            const std::uint64_t i = index++;
            if (codes.empty()) return Error::ok();
            std::array<float, 3> p[3], n[3];
            std::array<float, 4> c[3];
            const std::array<float, 4> fc = m.fcolor ? detail::toLinear(faceColour) : std::array<float, 4>{};
            for (int k = 0; k < 3; ++k) {
              p[k] = v.points[t[k]];
              if (m.vnormal) n[k] = v.vnormal[t[k]];
              if (m.vcolor) c[k] = v.vcolor[t[k]];
              if (m.fcolor) {
                c[k] = fc;
                for (float& x : c[k]) x = std::clamp(x, 0.0f, 1.0f);
              }
            }
            return writer.add(codes, i, 0, p, m.vnormal ? n : nullptr, (m.vcolor || m.fcolor) ? c : nullptr, nullptr);
          },
          false)) {
    return e;
  }
  info.whole_triangles = pass.kept();
  info.whole_degenerate = pass.degenerate();
  // The scene file: one part, no materials or textures. Its attribute layout is read from the
  // part's arrays being non-empty, so the part carries one placeholder value per attribute.
  Scene layout;
  layout.parts.resize(1);
  layout.parts[0].name = m.summary.parts[0].name;
  if (m.vnormal) layout.parts[0].normals.resize(1);
  if (m.vcolor || m.fcolor) layout.parts[0].colors.resize(1);
  return finishBrickTriangleFiles(&writer, layout, info, dir, stem, plan, names, scene_file);
}

}  // namespace svo::bake
