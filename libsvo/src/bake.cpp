// The bake pipeline after import. The contract is in svo/bake/bake.h.
#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <string>

#include <tbb/info.h>
#include <tbb/task_arena.h>

#include "svo/bake/bake.h"

namespace svo::bake {
namespace {

std::uint64_t sceneBytes(const Scene& scene) {
  std::uint64_t b = 0;
  for (const MeshPart& p : scene.parts) {
    b += p.positions.size() * sizeof(p.positions[0]) + p.normals.size() * sizeof(p.normals[0]) +
         p.colors.size() * sizeof(p.colors[0]) + p.uvs.size() * sizeof(p.uvs[0]) +
         p.triangles.size() * sizeof(p.triangles[0]);
    // The voxelizer's grid-space copy (double xyz) and triangle list.
    b += p.positions.size() * 24 + p.triangles.size() * 20;
  }
  for (const Texture& t : scene.textures) b += t.rgba.size();
  return b;
}

double seconds(std::chrono::steady_clock::time_point a, std::chrono::steady_clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

}  // namespace

Error planBake(const BakeOptions& options, const Scene& scene, BakePlan* plan) {
  BakePlan p;
  for (const MeshPart& part : scene.parts) p.triangles += part.triangles.size();
  if (p.triangles == 0) {
    return Error::make(ErrorCode::InvalidInput, "scene has no triangles");
  }
  if (Error e = makeGrid(scene.bounds_min, scene.bounds_max, options.resolution,
                         options.voxel_size, &p.grid)) {
    return e;
  }
  p.surface_area = sceneSurfaceArea(scene);
  p.estimated_voxels = estimateLeafVoxels(scene, p.grid);
  p.estimated_peak_bytes =
      sceneBytes(scene) + kPeakBytesPerVoxel * p.estimated_voxels + kPeakBytesFixed;
  *plan = p;
  const std::string at = "at resolution " + std::to_string(p.grid.resolution) +
                         " (voxel size " + std::to_string(p.grid.voxel_size) + ")";
  if (p.estimated_voxels > options.max_voxels) {
    return Error::make(ErrorCode::OverBudget,
                       "estimated " + std::to_string(p.estimated_voxels) + " leaf voxels " + at +
                           " exceed the limit of " + std::to_string(options.max_voxels) +
                           " (surface area " + std::to_string(p.surface_area) +
                           "); lower the resolution or raise --max-voxels");
  }
  if (Error e = checkFormatLimit(p)) return e;
  if (options.max_memory > 0 && p.estimated_peak_bytes > options.max_memory) {
    return Error::make(ErrorCode::OverBudget,
                       "estimated peak memory " + std::to_string(p.estimated_peak_bytes) +
                           " bytes " + at + " (" + std::to_string(p.estimated_voxels) +
                           " leaf voxels) exceeds the limit of " +
                           std::to_string(options.max_memory) + " bytes");
  }
  return Error::ok();
}

Error checkFormatLimit(const BakePlan& p) {
  if (p.estimated_voxels <= format::kMaxNodesPerLevel) return Error::ok();
  return Error::make(ErrorCode::OverBudget,
                     "estimated " + std::to_string(p.estimated_voxels) + " leaf voxels at resolution " +
                         std::to_string(p.grid.resolution) + " exceed the format's " +
                         std::to_string(format::kMaxNodesPerLevel) +
                         " nodes per level (formats/FORMAT.md, \"Node ids\"); lower the resolution");
}

Error bake(const BakeOptions& options, const Scene& scene, format::Tree* tree, BakeStats* statsOut,
           Progress* progress) {
  *tree = format::Tree{};
  BakeStats stats;
  if (Error e = planBake(options, scene, &stats.plan)) {
    if (statsOut) *statsOut = stats;
    return e;
  }
  const GridSpec& grid = stats.plan.grid;
  Error err;
  format::Tree t;
  std::vector<LevelNormalStats> normalStats;
  {
    // More threads than the machine offers would not run anyway (TBB caps its workers at the
    // hardware concurrency) and TBB would print a warning on stderr: ask for at most that many.
    // The output does not depend on the thread count.
    tbb::task_arena arena(options.threads > 0
                              ? std::min(static_cast<int>(options.threads), tbb::info::default_concurrency())
                              : tbb::task_arena::automatic);
    arena.execute([&] {
      using clock = std::chrono::steady_clock;
      auto t0 = clock::now();
      std::vector<Leaf> leaves;
      VoxelizeOptions vo;
      vo.progress = progress;
      // Hidden switch for benchmarks (docs/BAKE.md): the previous surface method, same output.
      vo.mesh_to_volume = std::getenv("SVO_BAKE_MESH_TO_VOLUME") != nullptr;
      err = voxelize(scene, grid, vo, &leaves, &stats.voxelize);
      auto t1 = clock::now();
      stats.seconds_voxelize = seconds(t0, t1);
      if (err) return;
      if (stats.voxelize.degenerate_triangles > 0) {
        stats.warnings.push_back(std::to_string(stats.voxelize.degenerate_triangles) +
                                 " degenerate (zero-area) triangles skipped by the voxelizer");
        if (progress) progress->warn(stats.warnings.back());
      }
      stats.leaf_voxels = leaves.size();
      LevelCodes codes;
      err = buildLevels(std::move(leaves), grid.resolution, &t, &codes, progress, &normalStats);
      auto t2 = clock::now();
      stats.seconds_levels = seconds(t1, t2);
      if (err) return;
      // No fade directions: from format 1.2 on they follow from the masks (levels.h), so the
      // tree's LevelData::fade stays empty and seconds_redundant 0.
      if (options.shape != BakeOptions::Shape::Slab) return;
      ShapeStats shape;
      err = computeShapes(scene, grid, codes, &t, &shape, progress);
      stats.seconds_shape = seconds(t2, clock::now());
      if (err) return;
      stats.shape_pairs = shape.pairs;
      stats.levels.resize(t.levels.size());
      for (std::size_t l = 0; l < t.levels.size(); ++l) {
        stats.levels[l].shape_full = shape.full[l];
        stats.levels[l].shape_half_codes = shape.half_codes[l];
      }
    });
  }
  if (err) {
    if (statsOut) *statsOut = stats;
    return err;
  }
  for (int a = 0; a < 3; ++a) {
    t.bounds_min[a] = scene.bounds_min[a];
    t.bounds_max[a] = scene.bounds_max[a];
    t.grid_origin[a] = grid.origin[a];
  }
  t.voxel_size = grid.voxel_size;
  t.flags = format::kFlagNone;
  t.metadata = options.metadata;
  stats.levels.resize(t.levels.size());
  for (std::size_t l = 0; l < t.levels.size(); ++l) {
    LevelCount& c = stats.levels[l];
    c.nodes = t.levels[l].nodeCount();
    c.redundant = l + 1 < t.levels.size() ? 8 * c.nodes - t.levels[l + 1].nodeCount() : 0;
    c.normal_disagreements = normalStats[l].disagreeing;
    c.normal_clustered = normalStats[l].clustered;
    stats.total_nodes += c.nodes;
    stats.total_redundant += c.redundant;
  }
  if (format::Error fe = format::checkTree(t)) {
    if (statsOut) *statsOut = stats;
    return Error::make(ErrorCode::Internal, "baked tree fails the format's check: " + fe.message);
  }
  *tree = std::move(t);
  if (statsOut) *statsOut = stats;
  return Error::ok();
}

}  // namespace svo::bake
