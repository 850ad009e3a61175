// svo/bake/voxelize.h
// Brief: the bake's grid and its conservative surface voxelization with attribute transfer.
//
// Grid ("grid space"): leaf cell (i,j,k), 0 <= i,j,k < resolution, is the closed box
// [origin + i*h, origin + (i+1)*h] x ... in world units, h = voxel_size. Grid coordinates of a
// world point p are g = (p - origin) / h, so cell i spans g in [i, i+1] and its centre is i+0.5.
// makeGrid() centres the cube of side resolution*h on the scene bounds and guarantees every
// bounds corner lies inside the closed cube [0, resolution]^3 in grid space (see makeGrid).
//
// Which voxels are "on" (surface mode): exactly the cells whose closed box intersects at least
// one non-degenerate triangle of the scene (up to a tolerance of kOverlapEpsilon voxels that
// only ever adds cells touched within rounding). This is conservative: a triangle passing
// through a cell, touching a face, an edge or only a corner of it, turns that cell on. Cells
// outside [0, resolution)^3 do not exist. Computed directly per triangle (the default): each
// triangle's conservative cell range (geom::triangleCellRange), walked along the columns its
// plane can reach, is tested cell by cell with the exact triangle/box overlap test (separating
// axis theorem, in double precision), in aligned bricks of cells processed independently and
// emitted in Morton order. VoxelizeOptions::mesh_to_volume selects the previous method, kept
// for comparison: OpenVDB tools::meshToVolume (UNSIGNED_DISTANCE_FIELD, 1-voxel band, polygon
// index grid) gives candidates (every cell a triangle touches has its centre within sqrt(3)/2
// voxel of it, and OpenVDB's rasterization keeps d^2 <= 0.75), each confirmed by the same
// exact test, against its closest triangle first, then against every triangle of its 8^3 block.
// Both give the same cells and the same attribute triangles (tests/bake/test_voxelize.cpp
// compares them).
//
// Attributes of an on voxel: from the closest point, on the scene's closest triangle, to the
// cell centre. "Closest" is OpenVDB's polygon index grid: smallest (float) squared distance to
// the cell centre, ties broken by the lowest triangle index (OpenVDB's reduction does this
// deterministically; the direct method recomputes that index, see voxelize.cpp). So when
// several triangles cross a voxel, the one nearest the voxel centre gives its colour and
// normal; equal distances go to the triangle that comes first in the scene (parts in order,
// triangles in order). At that point, with barycentric weights:
//   colour = texture(uv) * material.base_color.rgb * vertex colour.rgb   (linear RGB, clamped
//            to [0,1]); the texture is sampled bilinearly at the interpolated uv with the
//            sampler's wrap modes, each texel decoded from sRGB to linear before filtering;
//            missing texture / uv / vertex colours / material count as 1. Alpha is ignored.
//   normal = normalised interpolated vertex normal when the part has normals and the result
//            is non-zero, else the triangle's geometric normal (winding order: (b-a)x(c-a)).
// Deterministic: the result does not depend on the thread count (every reduction is a min over
// a total order; outputs are sorted by Morton code).
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "svo/bake/error.h"
#include "svo/bake/progress.h"
#include "svo/bake/scene.h"

namespace svo::bake {

inline constexpr std::uint32_t kMaxResolution = 65536;  // 16 bits per axis (format: 17 levels)
inline constexpr double kOverlapEpsilon = 1e-9;         // voxels; see above

struct GridSpec {
  std::uint32_t resolution = 1;  // leaf cells per axis, a power of two
  std::array<float, 3> origin{0, 0, 0};  // world position of the grid's minimum corner
  float voxel_size = 1;                  // world size of one leaf cell
};

// Builds the grid for bounds [bmin, bmax] (world units).
//  - voxel_size <= 0: `resolution` (a power of two in [1, kMaxResolution]) is used and
//    h = longest extent / resolution.
//  - voxel_size > 0: h = voxel_size and resolution = the smallest power of two with
//    resolution * h >= longest extent (InvalidArgument if that exceeds kMaxResolution).
// The cube is centred on the bounds (origin = centre - resolution*h/2, per axis). Because the
// origin and h are stored as floats, h is then raised by the fewest float ulps needed for every
// bounds corner to satisfy 0 <= g <= resolution in double arithmetic. An extent of zero on one
// or two axes (a flat or linear scene) is fine; a zero or non-finite longest extent is
// InvalidInput.
Error makeGrid(const std::array<float, 3>& bmin, const std::array<float, 3>& bmax,
               std::uint32_t resolution, double voxel_size, GridSpec* out);

// Sum of the areas of the scene's triangles, world units squared.
double sceneSurfaceArea(const Scene& scene);

// Estimated number of on leaf voxels before voxelizing: 1.5 * area / h^2, capped at
// resolution^3 and at least the triangle count (each triangle turns on at least one cell).
// 1.5 is the mean over orientations of |nx|+|ny|+|nz|, the conservative cells per h^2 of a
// plane; curved or folded surfaces and many triangles smaller than a voxel add to it.
std::uint64_t estimateLeafVoxels(const Scene& scene, const GridSpec& grid);

// One on leaf voxel.
struct Leaf {
  std::uint64_t morton = 0;               // x | y<<1 | z<<2 bit-interleaved cell coordinates
  std::array<float, 3> color{0, 0, 0};    // linear RGB in [0,1]
  std::array<float, 3> normal{0, 0, 1};   // unit length
};

struct VoxelizeStats {
  // Direct method: candidates are the cells overlap-tested at least once, all on cells count as
  // confirmed_search. meshToVolume: OpenVDB band voxels with d <= sqrt(3)/2 inside the grid.
  std::uint64_t candidates = 0;
  std::uint64_t confirmed_fast = 0;    // meshToVolume: on by the closest triangle alone
  std::uint64_t confirmed_search = 0;  // on through the exact tests of other triangles
  std::uint64_t rejected = 0;          // candidates whose cell no triangle touches
  // Direct method: on cells without a triangle at float d^2 <= 0.75 (not expected; they take the
  // smallest overlapping triangle index).
  std::uint64_t closest_fallbacks = 0;
  std::uint64_t degenerate_triangles = 0;  // zero-area triangles skipped
  std::uint64_t vdb_active_voxels = 0;     // active voxels of OpenVDB's distance grid
  std::uint64_t vdb_bytes = 0;             // memory of OpenVDB's distance + index grids
  double seconds_mesh_to_volume = 0;       // wall time of the meshToVolume call alone
  double seconds_surface = 0;       // wall time of finding the on cells and their triangles
  double cpu_seconds_surface = 0;   // CPU time of the process (all threads) over that stage
  double seconds_confirm = 0;              // candidates and exact confirmation (both passes)
  double seconds_attributes = 0;           // sort by Morton code and attribute transfer
};

struct VoxelizeOptions {
  // Called as progress->start("voxelize"), poll(), end(). A cancelled run returns Cancelled.
  Progress* progress = nullptr;
  // Find the surface cells through OpenVDB meshToVolume (the previous method, same output,
  // several times slower) instead of directly per triangle. For benchmarks and tests.
  bool mesh_to_volume = false;
  // Produce only the cells of the box [region_lo, region_hi] (cells, inclusive per axis), each
  // exactly as a whole-grid run would (same on/off, same attribute triangle): the bricked bake
  // (svo/bake/brick.h) voxelizes one brick at a time this way. Every triangle of the scene is
  // still read (those whose reach misses the region cost one range test each).
  bool region = false;
  std::array<std::uint32_t, 3> region_lo{0, 0, 0};
  std::array<std::uint32_t, 3> region_hi{0, 0, 0};
};

// Voxelizes the scene's surface on `grid` (see the top of this file). `out` receives the on
// voxels sorted by Morton code (each once). Runs on the calling thread's TBB arena: cap the
// threads with a tbb::task_arena around the call.
// Errors: InvalidInput (no non-degenerate triangle, a non-finite position, an index out of
// range), InvalidArgument (bad grid), Cancelled, Internal (OpenVDB exception).
Error voxelize(const Scene& scene, const GridSpec& grid, const VoxelizeOptions& options,
               std::vector<Leaf>* out, VoxelizeStats* stats);

// ---- Geometry helpers (exposed for tests) ------------------------------------------------------
namespace geom {
using Vec3d = std::array<double, 3>;
// True when triangle (a,b,c) intersects the closed axis-aligned box centre `c` half size `half`
// (separating axis theorem: 3 box axes, the triangle normal, 9 edge cross products).
bool triangleBoxOverlap(const Vec3d& boxCenter, double half, const Vec3d& a, const Vec3d& b,
                        const Vec3d& c);
// Closest point on triangle (a,b,c) to p; writes barycentric weights (wa, wb, wc), sum 1.
Vec3d closestPointOnTriangle(const Vec3d& p, const Vec3d& a, const Vec3d& b, const Vec3d& c,
                             Vec3d* bary);
// The cells of a grid of `cells`^3 cells of edge `cellSize` (grid units from the grid's corner)
// that triangle (a,b,c)'s bounding box, grown by kOverlapEpsilon, can touch: [lo, hi] per axis,
// each range widened by one cell below so a vertex on a cell face reaches both cells; false when
// the box misses the grid. (The voxelizer's candidates at cellSize 1, the bake's shape stage per
// level.)
bool triangleCellRange(const Vec3d& a, const Vec3d& b, const Vec3d& c, double cellSize, std::int64_t cells,
                       std::int64_t lo[3], std::int64_t hi[3]);
// Morton code of (x, y, z), 16 bits each at most: x | y<<1 | z<<2 interleaved.
std::uint64_t mortonEncode(std::uint32_t x, std::uint32_t y, std::uint32_t z);
void mortonDecode(std::uint64_t code, std::uint32_t* x, std::uint32_t* y, std::uint32_t* z);
// The attribute rule above at a surface point: triangle `triangle` of scene.parts[part] with
// barycentric weights `bary`. *color: linear RGB in [0,1]; *normal: unit length, the normalised
// interpolated vertex normal, else the geometric normal of (a, b, c), which are the triangle's
// vertices in any frame that differs from world space by a translation and a positive uniform
// scale (the voxelizer passes grid space, svo/reference world space). The scene's indices must be
// in range (as voxelize() checks).
void surfaceAttributes(const Scene& scene, std::size_t part, std::size_t triangle, const Vec3d& bary,
                       const Vec3d& a, const Vec3d& b, const Vec3d& c, std::array<float, 3>* color,
                       std::array<float, 3>* normal);
// sRGB8 <-> linear [0,1].
float srgbToLinear(std::uint8_t v);
std::uint8_t linearToSrgb8(float v);  // rounds to nearest; clamps to [0,1]
}  // namespace geom

}  // namespace svo::bake
