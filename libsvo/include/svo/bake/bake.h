// svo/bake/bake.h
// Brief: the whole bake after import: plan (grid, voxel and memory estimates, budget checks),
// voxelize, build levels, compute fade directions; the result is a svo::format::Tree ready for
// format::writeFile. svo-bake is a thin command over this.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "svo/bake/error.h"
#include "svo/bake/levels.h"
#include "svo/bake/progress.h"
#include "svo/bake/scene.h"
#include "svo/bake/shape.h"
#include "svo/bake/voxelize.h"
#include "svo/format/format.h"

namespace svo::bake {

inline constexpr std::uint32_t kDefaultResolution = 128;
// Default cap on the estimated leaf voxels (2^27, about a 4096^3 surface bake; svo-bake
// --max-voxels raises it). A budget, not the format's limit: a file holds up to
// format::kMaxNodesPerLevel nodes on a level and format::kMaxTotalNodes in all (2^32 - 1 each).
inline constexpr std::uint64_t kDefaultMaxVoxels = std::uint64_t{1} << 27;
// Peak-memory model (bytes of resident memory of the whole process): scene bytes +
// kPeakBytesPerVoxel * estimated leaf voxels + kPeakBytesFixed (the loaded libraries, about
// 130 MiB resident for svo-bake). Calibrated on 2CylinderEngine.glb at 256..1024, where it
// over-estimates the measured peak by 31-46% (docs/BAKE.md, "Budgets"); OpenVDB's distance,
// index and per-thread voxelization trees dominate.
inline constexpr std::uint64_t kPeakBytesPerVoxel = 120;
inline constexpr std::uint64_t kPeakBytesFixed = std::uint64_t{160} << 20;

struct BakeOptions {
  // Grid size: voxel_size > 0 (world units) chooses the resolution (makeGrid); otherwise
  // `resolution` (power of two, 1..65536) is used.
  std::uint32_t resolution = kDefaultResolution;
  double voxel_size = 0;
  // Worker threads (TBB task_arena); 0 = all hardware threads. The output does not depend on it.
  unsigned threads = 0;
  // Refuse (OverBudget) when the estimated leaf voxels exceed max_voxels, or the estimated peak
  // memory exceeds max_memory bytes (0 = no memory limit).
  std::uint64_t max_voxels = kDefaultMaxVoxels;
  std::uint64_t max_memory = 0;
  // Node shape (issue 17): Slab computes every node's slab (svo/bake/shape.h) and the tree
  // writes as format 1.1; Cube leaves LevelData::slabs empty (whole cubes, a 1.0 file, the same
  // bytes as before slabs existed).
  enum class Shape { Slab, Cube };
  Shape shape = Shape::Slab;
  // Copied verbatim into Tree::metadata (UTF-8 JSON; keep it free of timestamps).
  std::string metadata;
};

struct BakePlan {
  GridSpec grid;
  double surface_area = 0;               // world units squared
  std::uint64_t triangles = 0;           // triangles in the scene (degenerate included)
  std::uint64_t estimated_voxels = 0;    // estimateLeafVoxels
  std::uint64_t estimated_peak_bytes = 0;  // the peak-memory model above
};

struct LevelCount {
  std::uint64_t nodes = 0;
  std::uint64_t redundant = 0;  // missing child slots (0 on the leaf level)
  std::uint64_t shape_full = 0;  // nodes whose slab is the whole cube (0 with Shape::Cube)
  std::array<std::uint64_t, 8> shape_half_codes{};  // nodes per slab half-thickness code hq
  // levels.h LevelNormalStats: nodes whose children's normals disagree (> 90 degrees apart),
  // and those whose normal the rule took from a cluster of them.
  std::uint64_t normal_disagreements = 0;
  std::uint64_t normal_clustered = 0;
};

struct BakeStats {
  BakePlan plan;
  VoxelizeStats voxelize;
  std::vector<LevelCount> levels;  // root first
  std::uint64_t leaf_voxels = 0;
  std::uint64_t total_nodes = 0;
  std::uint64_t total_redundant = 0;
  double seconds_voxelize = 0;  // wall clock
  double seconds_levels = 0;
  double seconds_redundant = 0;  // 0: nothing to compute since format 1.2 (the report keeps the key)
  double seconds_shape = 0;      // 0 with Shape::Cube
  std::uint64_t shape_pairs = 0;  // (triangle, node) pairs clipped
  std::vector<std::string> warnings;  // bake warnings (import warnings stay in Scene::warnings)
};

// Computes the grid and the estimates, and checks them against the budgets, without
// voxelizing. Errors: InvalidArgument (bad resolution / voxel size), InvalidInput (empty or
// zero-extent scene), OverBudget (message gives the estimate and the limit).
Error planBake(const BakeOptions& options, const Scene& scene, BakePlan* plan);
// The estimate against the format (planBake's last check, and the PLY brick planner's): OverBudget
// when the estimated leaf voxels pass format::kMaxNodesPerLevel, a leaf level no file can hold,
// so that such a bake is refused before its voxels are computed rather than at the write. The
// estimate is not a bound (within about 1.5x of the real count either way): bakes near the limit
// are checked again on their real counts (buildLevels, the merge, the writer).
Error checkFormatLimit(const BakePlan& plan);

// planBake, then voxelize, buildLevels and (Shape::Slab) computeShapes on a task_arena of
// options.threads threads. On success *tree is complete (bounds = scene bounds, grid origin and
// voxel size from the plan, metadata from options) and passes format::checkTree. Its
// LevelData::fade is empty: the fade indices are the format's mask rule, which is what
// computeFadeDirections gives on every baked tree (levels.h). On failure
// *tree is left empty. `stats` and `progress` may be null. Same scene and options (any thread
// count) give an identical tree.
Error bake(const BakeOptions& options, const Scene& scene, format::Tree* tree, BakeStats* stats,
           Progress* progress);

}  // namespace svo::bake
