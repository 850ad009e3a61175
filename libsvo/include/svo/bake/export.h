// svo/bake/export.h
// Brief: export one level of a validated .svo view for other tools. Lives in libsvo because the
// VDB writer needs OpenVDB; the runtime never links this.
#pragma once

#include "svo/bake/error.h"
#include "svo/format/format.h"

#include <string>

namespace svo::bake {

// Writes the nodes of `level` as a binary little-endian PLY point cloud: per vertex float x,y,z
// (world-space cell centre), float nx,ny,nz, uchar red,green,blue (sRGB as stored). Atomic:
// nothing is left at `path` on failure. The view must have passed validateFull().
Error exportLevelPly(const format::View& view, std::uint32_t level, const std::string& path);

// Writes the nodes of `level` as an OpenVDB file with two Vec3s grids on the level's cell size:
// "color" (linear RGB in [0,1]) and "normal" (unit vectors), transform = the file's grid origin
// and the level's cell size (voxel centres at cell centres). Atomic like exportLevelPly.
Error exportLevelVdb(const format::View& view, std::uint32_t level, const std::string& path);

}  // namespace svo::bake
