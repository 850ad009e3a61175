// bench_runtime_rays: primary-ray throughput (Mrays/s) of the CPU SVO ray tracer at the level
// where one voxel covers about one pixel, against Embree 3 ray casting the source mesh from the
// same camera with the same number of threads, in one process. Prints a table and the ratio.
//
// Usage: bench_runtime_rays MESH [--resolution R] [--width W] [--height H] [--runs N] [--threads T]
//                           [--zoom Z]   (camera Z times closer than the default framing)
//                           [--up-axis +y|+z|...] (the mesh's up axis, as svo-bake's flag)
//                           [--eye X,Y,Z --target X,Y,Z] (world camera, up = the up axis;
//                           e.g. near the ground of a terrain) [--level L] (drawn level; default
//                           the one whose voxel at the target distance is nearest 1 px)
// Both sides do the same per-pixel work: one primary ray and the runtime's shading (the mesh side
// is svo/reference's MeshReference, the R_mesh of the quality benchmarks), and both skip the
// pixels outside the projected bounds of the object (runtime::projectedPixelRect); Embree is also
// timed on every pixel, as the reference did before it culled. Medians of N runs.
#include "svo/bake/bake.h"
#include "svo/bake/import.h"
#include "svo/reference/reference.h"
#include "svo/runtime/cpu_renderer.h"

#include <glm/geometric.hpp>
#include <tbb/task_arena.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

using namespace svo;

namespace {

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

double now() {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: bench_runtime_rays MESH [--resolution R] [--width W] [--height H] [--runs N] [--threads T]\n");
    return 1;
  }
  std::string mesh = argv[1];
  std::uint32_t res = 512, W = 1280, H = 720, runs = 5, threads = 0;
  double zoom = 1.0;
  int fixedLevel = -1;
  bool haveEye = false, haveTarget = false;
  glm::dvec3 eyeArg(0.0), targetArg(0.0);
  format::UpAxis upArg = format::UpAxis::PosY;
  bool haveUp = false;
  auto vec3Arg = [](const char* v, glm::dvec3* out) {
    return std::sscanf(v, "%lf,%lf,%lf", &out->x, &out->y, &out->z) == 3;
  };
  for (int i = 2; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--eye" || a == "--target") {
      if (!vec3Arg(argv[i + 1], a == "--eye" ? &eyeArg : &targetArg)) {
        std::fprintf(stderr, "%s wants X,Y,Z\n", a.c_str());
        return 1;
      }
      (a == "--eye" ? haveEye : haveTarget) = true;
      continue;
    }
    if (a == "--up-axis") {
      if (!format::parseUpAxis(argv[i + 1], &upArg)) {
        std::fprintf(stderr, "--up-axis wants +x, -x, +y, -y, +z or -z\n");
        return 1;
      }
      haveUp = true;
      continue;
    }
    if (a == "--level") {
      fixedLevel = std::atoi(argv[i + 1]);
      continue;
    }
    const unsigned v = static_cast<unsigned>(std::strtoul(argv[i + 1], nullptr, 10));
    if (a == "--resolution") res = v;
    else if (a == "--width") W = v;
    else if (a == "--height") H = v;
    else if (a == "--runs") runs = std::max(1u, v);
    else if (a == "--threads") threads = v;
    else if (a == "--zoom") zoom = std::strtod(argv[i + 1], nullptr);
    else {
      std::fprintf(stderr, "unknown option %s\n", a.c_str());
      return 1;
    }
  }
  bake::Scene scene;
  if (bake::Error e = bake::importScene(mesh, &scene)) {
    std::fprintf(stderr, "%s: %s\n", mesh.c_str(), e.message.c_str());
    return 2;
  }
  if (haveUp) scene.up_axis = upArg;
  if (haveEye != haveTarget) {
    std::fprintf(stderr, "--eye and --target go together\n");
    return 1;
  }
  bake::BakeOptions bo;
  bo.resolution = res;
  // The up axis as svo-bake records it (the default view reads it).
  if (haveUp) bo.metadata = std::string("{\"up_axis\":\"") + format::upAxisName(upArg) + "\"}";
  format::Tree tree;
  const double tb = now();
  if (bake::Error e = bake::bake(bo, scene, &tree, nullptr, nullptr)) {
    std::fprintf(stderr, "bake: %s\n", e.message.c_str());
    return 4;
  }
  const double bakeMs = now() - tb;
  std::vector<std::uint8_t> bytes;
  if (format::serialize(tree, &bytes)) return 4;
  runtime::SvoObject obj;
  if (runtime::Error e = runtime::SvoObject::fromBytes(std::move(bytes), &obj, false, mesh)) {
    std::fprintf(stderr, "%s\n", e.message.c_str());
    return 3;
  }
  runtime::Camera cam = runtime::defaultCamera(obj.bounds(), W, H, 45.0, obj.upAxis());
  if (zoom > 0.0) cam.eye = cam.target + (cam.eye - cam.target) / zoom;
  if (haveEye) {
    cam.eye = eyeArg;
    cam.target = targetArg;
  }
  const double dist = glm::length(cam.eye - cam.target);
  const double tanHalf = std::tan(45.0 * 3.14159265358979323846 / 360.0);
  // Level where a voxel at the target distance covers about one pixel.
  std::uint32_t level = obj.finestLevel();
  double best = 1e30;
  for (std::uint32_t l = 0; l <= obj.finestLevel(); ++l) {
    const double px = static_cast<double>(obj.cellSize(l)) * H / (2.0 * dist * tanHalf);
    if (std::fabs(std::log2(px)) < best) {
      best = std::fabs(std::log2(px));
      level = l;
    }
  }
  if (fixedLevel >= 0) level = std::min<std::uint32_t>(static_cast<std::uint32_t>(fixedLevel), obj.finestLevel());
  const double footprint = static_cast<double>(obj.cellSize(level)) * H / (2.0 * dist * tanHalf);

  tbb::task_arena arena(threads == 0 ? tbb::task_arena::automatic : static_cast<int>(threads));
  const int nthreads = arena.max_concurrency();

  // SVO: discrete level and a paper transition frame around it.
  runtime::CpuRenderer renderer;
  runtime::RenderOptions o;
  o.transition = runtime::Transition::Discrete;
  o.lambda = level;
  o.max_threads = static_cast<unsigned>(nthreads);
  o.want_ids = false;
  o.want_depth = false;
  o.count_voxels = false;
  runtime::Frame f;
  std::vector<double> svoMs, paperMs, meshMs, noBeamMs;
  std::uint64_t svoCovered = 0, visited = 0, beamNodes = 0, visitedNoBeam = 0;
  runtime::RenderOptions onb = o;  // the traversal before the tile beam (every ray from the root)
  onb.beam = false;
  onb.packet_lanes = 1;
  runtime::RenderOptions o1 = o;  // the tile beam, one ray at a time
  o1.packet_lanes = 1;
  runtime::RenderOptions o4 = o;  // the tile beam, 2 x 2 packets (SSE2)
  o4.packet_lanes = 4;
  std::vector<double> oneMs, fourMs;
  std::uint64_t visitedOne = 0;
  // The per-ray floor: level 0 drawn (one box test per ray, the root's), everything else the
  // same (ray set-up, shading, writes); with the covered-pixel counts it splits the cost.
  runtime::RenderOptions ofl = o;
  ofl.lambda = 0.0;
  std::vector<double> floorMs;
  std::uint64_t floorCovered = 0;
  runtime::RenderOptions op = o;
  op.transition = runtime::Transition::Paper;
  op.lambda = level > 0 ? level - 0.5 : 0.0;
  // Embree on the source mesh (svo/reference: same camera, same shading model).
  reference::MeshReference mref;
  const double tc = now();
  if (bake::Error e = reference::MeshReference::build(scene, &mref)) {
    std::fprintf(stderr, "%s: %s\n", mesh.c_str(), e.message.c_str());
    return 3;
  }
  const double buildMs = now() - tc;
  const std::uint64_t tris = mref.triangles();
  reference::ReferenceOptions ro;
  ro.max_threads = static_cast<unsigned>(nthreads);
  ro.want_depth = false;
  ro.want_ids = false;
  reference::ReferenceOptions roAll = ro;  // Embree on every pixel, as before the reference culled
  roAll.cull_outside_bounds = false;
  runtime::Frame mf;
  std::vector<double> meshAllMs;
  std::uint64_t meshCovered = 0;
  // Interleaved runs (SVO discrete, SVO paper, Embree, Embree on every pixel) so that load
  // changes on a shared machine hit all four alike; the first round is a warm-up.
  runtime::Error renderError;  // the first failed render (the options are all valid: none expected)
  for (std::uint32_t r = 0; r < runs + 1; ++r) {
    // One SVO variant: renders, keeps the time after the warm-up round, returns the stats.
    auto svoRun = [&](const runtime::RenderOptions& opts, std::vector<double>* ms) -> const runtime::FrameStats& {
      const double t0 = now();
      if (runtime::Error e = renderer.render(obj, cam, opts, &f); e && renderError.ok()) renderError = std::move(e);
      if (r > 0) ms->push_back(now() - t0);
      return f.stats;
    };
    {
      const runtime::FrameStats& st = svoRun(o, &svoMs);
      svoCovered = st.pixels_covered;
      visited = st.nodes_visited;
      beamNodes = st.beam_nodes;
    }
    svoRun(o4, &fourMs);
    visitedOne = svoRun(o1, &oneMs).nodes_visited;
    floorCovered = svoRun(ofl, &floorMs).pixels_covered;
    visitedNoBeam = svoRun(onb, &noBeamMs).nodes_visited;
    svoRun(op, &paperMs);
    {
      const double t0 = now();
      if (runtime::Error e = mref.render(cam, ro, &mf); e && renderError.ok()) renderError = std::move(e);
      if (r > 0) meshMs.push_back(now() - t0);
      meshCovered = mf.stats.pixels_covered;
    }
    const double t0 = now();
    if (runtime::Error e = mref.render(cam, roAll, &mf); e && renderError.ok()) renderError = std::move(e);
    if (r > 0) meshAllMs.push_back(now() - t0);
  }
  if (renderError) {
    std::fprintf(stderr, "render failed: %s\n", renderError.message.c_str());
    return 4;
  }

  const double rays = static_cast<double>(W) * H;
  const double svoM = median(svoMs), paperM = median(paperMs), meshM = median(meshMs), meshAllM = median(meshAllMs);
  std::printf("mesh %s: %llu triangles; bake %u^3 in %.0f ms; mesh reference (scene copy + Embree BVH) %.1f ms\n", mesh.c_str(),
              static_cast<unsigned long long>(tris), res, bakeMs, buildMs);
  if (haveEye)
    std::printf("camera %ux%u fov 45 eye (%g, %g, %g) target (%g, %g, %g); level %u (voxel ~%.2f px at the target); "
                "threads %d; median of %u runs\n",
                W, H, eyeArg.x, eyeArg.y, eyeArg.z, targetArg.x, targetArg.y, targetArg.z, level, footprint, nthreads,
                runs);
  else
    std::printf("camera %ux%u fov 45 default framing / zoom %.2f; level %u (voxel ~%.2f px); threads %d; median of %u "
                "runs\n",
                W, H, zoom, level, footprint, nthreads, runs);
  std::printf("%-28s %10s %10s %12s\n", "renderer", "ms", "Mrays/s", "px covered");
  std::printf("%-28s %10.2f %10.2f %12llu\n", "svo discrete (beam, packets)", svoM, rays / svoM / 1e3,
              static_cast<unsigned long long>(svoCovered));
  std::printf("%-28s %10.2f %10.2f %12s\n", "svo cpu paper (L-0.5)", paperM, rays / paperM / 1e3, "");
  const double noBeamM = median(noBeamMs), oneM = median(oneMs), fourM = median(fourMs);
  std::printf("%-28s %10.2f %10.2f %12s\n", "svo discrete, beam, 4 lanes", fourM, rays / fourM / 1e3, "");
  std::printf("%-28s %10.2f %10.2f %12s\n", "svo discrete, beam, 1 ray", oneM, rays / oneM / 1e3, "");
  std::printf("%-28s %10.2f %10.2f %12s\n", "svo discrete, 1 ray, root", noBeamM, rays / noBeamM / 1e3, "");
  std::printf("%-28s %10.2f %10.2f %12llu\n", "embree mesh (svo_reference)", meshM, rays / meshM / 1e3,
              static_cast<unsigned long long>(meshCovered));
  std::printf("%-28s %10.2f %10.2f %12s\n", "embree mesh, every pixel", meshAllM, rays / meshAllM / 1e3, "");
  std::printf("ratio svo/embree throughput: %.2f (both skip pixels outside the projected bounds); %.2f against "
              "embree on every pixel; svo nodes visited per ray %.1f\n",
              meshM / svoM, meshAllM / svoM, static_cast<double>(visited) / rays);
  {
    // Cost split per covered pixel: the floor's (ray set-up, one box, shading, writes) and the
    // rest of the discrete render (descent below the root, beam).
    const double floorM = median(floorMs);
    const double perFloor = floorM * 1e6 / static_cast<double>(std::max<std::uint64_t>(1, floorCovered));
    const double perSvo = svoM * 1e6 / static_cast<double>(std::max<std::uint64_t>(1, svoCovered));
    std::printf("cost split (ns per covered pixel, x threads): floor (level 0: set-up, shading, writes) %.0f, "
                "discrete %.0f, so descent and beam %.0f (%.0f%%)\n",
                perFloor * nthreads, perSvo * nthreads, (perSvo - perFloor) * nthreads,
                100.0 * (perSvo - perFloor) / perSvo);
  }
  std::printf("tile beam: %.2f boxes per pixel; cells per ray: %.1f beam + packets (lanes tested), %.1f beam one "
              "ray at a time, %.1f from the root (ratios to embree %.2f, 4 lanes %.2f, %.2f, %.2f)\n",
              static_cast<double>(beamNodes) / rays, static_cast<double>(visited) / rays,
              static_cast<double>(visitedOne) / rays, static_cast<double>(visitedNoBeam) / rays, meshM / svoM,
              meshM / fourM, meshM / oneM, meshM / noBeamM);
  return 0;
}
