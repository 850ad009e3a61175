// svo/reference/fidelity.h
// Brief: voxelization fidelity of ../shared/MEASURE.md: completeness against an exact
// triangle/box overlap test, two-sided Hausdorff distance in voxel units, normal angle error.
//
// All measures are on a set of leaf voxels on a bake::GridSpec (e.g. bake::voxelize's output)
// against the mesh of a MeshReference (its Scene):
//  - Exact set: every cell of the grid whose closed box, grown by bake::kOverlapEpsilon voxels
//    (the voxelizer's documented definition, bake/voxelize.h), overlaps a non-degenerate
//    triangle by bake::geom::triangleBoxOverlap (separating axes, double precision in grid
//    space g = (p - origin) / h). Computed here by brute force over each triangle's cells, with
//    no use of OpenVDB. missing = exact cells not in the set; extra = set cells not exact.
//  - hausdorff_voxel_to_mesh: max over voxels of the distance from the voxel centre to the
//    mesh (MeshReference::closest), in voxels. A conservative voxelization keeps it
//    <= sqrt(3)/2.
//  - hausdorff_mesh_to_voxel: max over mesh sample points of the distance to the nearest voxel
//    box (0 inside a voxel), in voxels. Samples: on each triangle, the barycentric lattice
//    (i/m, j/m, 1 - i/m - j/m), vertices and edges included, with m the smallest integer giving
//    at least samples_per_voxel_area * area / h^2 points (at least m = 1: the three vertices).
//    Distances are searched up to search_radius voxels; a sample farther away counts as
//    search_radius + 1. 0 when no voxel is missing.
//  - normal error: per voxel, the angle in degrees between the voxel's normal and the geometric
//    normal (b-a)x(c-a) of the triangle closest to its centre (ties to the lowest part and
//    triangle index, the voxelizer's rule); mean and 95th percentile (nearest rank). Signed:
//    a normal facing the other way than the winding counts as up to 180 degrees.
// Deterministic for any thread count.
#pragma once

#include "svo/bake/error.h"
#include "svo/bake/voxelize.h"
#include "svo/reference/reference.h"

#include <cstdint>
#include <vector>

namespace svo::reference {

struct FidelityOptions {
  double samples_per_voxel_area = 4.0;
  std::uint32_t search_radius = 16;  // voxels
};

struct FidelityReport {
  std::uint64_t voxels = 0;        // in the measured set
  std::uint64_t exact_voxels = 0;  // in the exact set
  std::uint64_t missing = 0;
  std::uint64_t extra = 0;
  double hausdorff_voxel_to_mesh = 0.0;  // voxels
  double hausdorff_mesh_to_voxel = 0.0;  // voxels
  std::uint64_t mesh_samples = 0;
  double normal_err_mean_deg = 0.0;
  double normal_err_p95_deg = 0.0;
};

// The exact set (see above) as sorted Morton codes (bake::geom::mortonEncode).
bake::Error exactSurfaceVoxels(const bake::Scene& scene, const bake::GridSpec& grid,
                               std::vector<std::uint64_t>* mortons);

// Measures `leaves` (each once; any order) on `grid` against `mesh`. Errors: InvalidArgument
// (bad grid, a leaf outside it, a duplicate), InvalidInput (empty mesh).
bake::Error measureFidelity(const MeshReference& mesh, const bake::GridSpec& grid,
                            const std::vector<bake::Leaf>& leaves, const FidelityOptions& options,
                            FidelityReport* report);

}  // namespace svo::reference
