// bench-meshtovolume: OpenVDB tools::meshToVolume alone, with the exact call svo-bake's
// voxelizer makes (unsigned distance field, 1-voxel band, polygon index grid, same grid), so
// scripts/bench-bake can report the bake against voxelization alone. Not a test.
//
// Usage: bench-meshtovolume MESH RESOLUTION [-j N] [--repeat N]
// Prints one JSON object: median seconds of meshToVolume, active voxels, grid bytes, peak RSS.
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include <openvdb/openvdb.h>
#include <openvdb/tools/MeshToVolume.h>
#include <tbb/task_arena.h>

#include "svo/bake/import.h"
#include "svo/bake/voxelize.h"

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: bench-meshtovolume MESH RESOLUTION [-j N] [--repeat N]\n");
    return 1;
  }
  const std::string path = argv[1];
  const auto res = static_cast<std::uint32_t>(std::strtoul(argv[2], nullptr, 10));
  int threads = 0, repeat = 3;
  for (int i = 3; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "-j") threads = std::atoi(argv[i + 1]);
    if (a == "--repeat") repeat = std::max(1, std::atoi(argv[i + 1]));
  }
  svo::bake::Scene scene;
  if (svo::bake::Error e = svo::bake::importScene(path, &scene, nullptr)) {
    std::fprintf(stderr, "bench-meshtovolume error: %s\n", e.message.c_str());
    return 3;
  }
  svo::bake::GridSpec grid;
  if (svo::bake::Error e = svo::bake::makeGrid(scene.bounds_min, scene.bounds_max, res, 0, &grid)) {
    std::fprintf(stderr, "bench-meshtovolume error: %s\n", e.message.c_str());
    return 1;
  }
  // Index-space points and triangles, as the voxelizer builds them.
  std::vector<openvdb::Vec3s> points;
  std::vector<openvdb::Vec3I> tris;
  const double h = grid.voxel_size;
  for (const auto& part : scene.parts) {
    const auto base = static_cast<std::uint32_t>(points.size());
    for (const auto& p : part.positions) {
      points.emplace_back(static_cast<float>((double(p[0]) - grid.origin[0]) / h - 0.5),
                          static_cast<float>((double(p[1]) - grid.origin[1]) / h - 0.5),
                          static_cast<float>((double(p[2]) - grid.origin[2]) / h - 0.5));
    }
    for (const auto& t : part.triangles) tris.emplace_back(base + t[0], base + t[1], base + t[2]);
  }
  openvdb::initialize();
  auto transform = openvdb::math::Transform::createLinearTransform(h);
  transform->postTranslate(openvdb::Vec3d(grid.origin[0] + 0.5 * h, grid.origin[1] + 0.5 * h,
                                          grid.origin[2] + 0.5 * h));
  openvdb::tools::QuadAndTriangleDataAdapter<openvdb::Vec3s, openvdb::Vec3I> mesh(points, tris);
  std::vector<double> secs;
  std::uint64_t active = 0, bytes = 0;
  tbb::task_arena arena(threads > 0 ? threads : tbb::task_arena::automatic);
  for (int r = 0; r < repeat; ++r) {
    arena.execute([&] {
      const auto t0 = std::chrono::steady_clock::now();
      openvdb::Int32Grid::Ptr index = openvdb::Int32Grid::create(static_cast<std::int32_t>(openvdb::util::INVALID_IDX));
      openvdb::util::NullInterrupter interrupter;
      openvdb::FloatGrid::Ptr dist = openvdb::tools::meshToVolume<openvdb::FloatGrid>(
          interrupter, mesh, *transform, 1.0f, 1.0f, openvdb::tools::UNSIGNED_DISTANCE_FIELD, index.get());
      secs.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
      active = dist->activeVoxelCount();
      bytes = dist->memUsage() + index->memUsage();
    });
  }
  std::sort(secs.begin(), secs.end());
  struct rusage ru {};
  getrusage(RUSAGE_SELF, &ru);
  std::printf("{\"resolution\": %u, \"triangles\": %zu, \"repeat\": %d, \"median_seconds\": %.6f, "
              "\"min_seconds\": %.6f, \"active_voxels\": %llu, \"grid_bytes\": %llu, \"peak_rss_bytes\": %llu}\n",
              res, tris.size(), repeat, secs[secs.size() / 2], secs.front(),
              static_cast<unsigned long long>(active), static_cast<unsigned long long>(bytes),
              static_cast<unsigned long long>(ru.ru_maxrss) * 1024ull);
  return 0;
}
