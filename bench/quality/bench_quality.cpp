// bench_quality: error against cost, error against memory and voxelization fidelity of issue 7
// (../shared/MEASURE.md), as CSV files for scripts/bench's charts. Every error is measured
// against R_mesh (svo/reference: Embree on the full mesh, same camera, same shading).
//
// Usage: bench_quality MESH --out DIR [--svo FILE.svo] [--name NAME] [--resolution R]
//                      [--width W] [--height H] [--cameras N] [--runs N] [--threads T]
//                      [--fidelity-resolutions 32,64,128] [--append] [--quick]
// docs/REFERENCE.md describes the rows; bench/quality/README-style details are in --help.
#include "svo/bake/bake.h"
#include "svo/bake/import.h"
#include "svo/reference/fidelity.h"
#include "svo/reference/mesh_lod.h"
#include "svo/reference/reference.h"
#include "svo/runtime/cpu_renderer.h"
#include "svo/runtime/image_metrics.h"
#include "svo/runtime/lod.h"

#include <glm/geometric.hpp>
#include <tbb/task_arena.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <string>
#include <sys/stat.h>
#include <vector>

using namespace svo;

namespace {

constexpr const char* kUsage =
    "usage: bench_quality MESH --out DIR [--svo FILE.svo] [--name NAME] [--resolution R]\n"
    "                     [--width W] [--height H] [--cameras N] [--runs N] [--threads T]\n"
    "                     [--fidelity-resolutions 32,64,128] [--append] [--quick]\n"
    "Writes DIR/error_cost.csv, DIR/error_memory.csv and DIR/fidelity.csv (docs/REFERENCE.md).\n"
    "Defaults: bake MESH at --resolution 256 when no --svo; 320x240; 8 dolly cameras from the\n"
    "default framing out to 16x its distance; median of 3 runs; fidelity at 32,64,128,256.\n"
    "--quick: 160x120, 3 cameras, 1 run, bake at 64, fidelity at 32,64 (CI).\n"
    "--append: add rows to existing files (one call per mesh); default: overwrite.\n";

double nowMs() {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

// RMSE of the sRGB8 colour channels on [0,1] values.
double rmseSrgb(const runtime::Frame& a, const runtime::Frame& b) {
  double s = 0.0;
  for (std::size_t i = 0; i < a.color.size(); ++i) {
    const double d = (static_cast<double>(a.color[i]) - static_cast<double>(b.color[i])) / 255.0;
    s += d * d;
  }
  return a.color.empty() ? 0.0 : std::sqrt(s / static_cast<double>(a.color.size()));
}

std::string fmt(double v) {
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  if (std::isnan(v)) return "nan";
  char b[64];
  std::snprintf(b, sizeof b, "%.6g", v);
  return b;
}

struct Csv {
  FILE* f = nullptr;
  bool open(const std::string& path, const char* header, bool append) {
    struct stat st {};
    const bool exists = ::stat(path.c_str(), &st) == 0 && st.st_size > 0;
    f = std::fopen(path.c_str(), append ? "a" : "w");
    if (!f) return false;
    if (!append || !exists) std::fprintf(f, "%s\n", header);
    return true;
  }
  void row(const std::vector<std::string>& cells) {
    for (std::size_t i = 0; i < cells.size(); ++i) std::fprintf(f, "%s%s", i ? "," : "", cells[i].c_str());
    std::fprintf(f, "\n");
  }
  ~Csv() {
    if (f) std::fclose(f);
  }
};

// Median render time of `runs` calls of `render` (which leaves its frame in place).
double timed(unsigned runs, const std::function<void()>& render) {
  std::vector<double> ms;
  for (unsigned r = 0; r < runs; ++r) {
    const double t0 = nowMs();
    render();
    ms.push_back(nowMs() - t0);
  }
  return median(ms);
}

bool parseList(const std::string& s, std::vector<std::uint32_t>* out) {
  out->clear();
  std::size_t i = 0;
  while (i <= s.size()) {
    const std::size_t j = std::min(s.find(',', i), s.size());
    char* end = nullptr;
    const std::string item = s.substr(i, j - i);
    const unsigned long v = std::strtoul(item.c_str(), &end, 10);
    if (item.empty() || *end != '\0' || v < 1 || v > 4096 || (v & (v - 1)) != 0) return false;
    out->push_back(static_cast<std::uint32_t>(v));
    i = j + 1;
  }
  return !out->empty();
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || std::string(argv[1]) == "--help" || std::string(argv[1]) == "-h") {
    std::fputs(kUsage, argc < 2 ? stderr : stdout);
    return argc < 2 ? 1 : 0;
  }
  std::string mesh, outDir, svoPath, name;
  std::uint32_t res = 256, W = 320, H = 240, cameras = 8, runs = 3, threads = 0;
  std::vector<std::uint32_t> fidelityRes = {32, 64, 128, 256};
  bool append = false, quick = false, haveRes = false, haveW = false, haveH = false, haveCams = false,
       haveRuns = false, haveFid = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> const char* { return i + 1 < argc ? argv[++i] : nullptr; };
    auto num = [&](std::uint32_t* dst, std::uint32_t lo, std::uint32_t hi) {
      const char* v = next();
      char* end = nullptr;
      const unsigned long x = v ? std::strtoul(v, &end, 10) : 0;
      if (!v || *end != '\0' || x < lo || x > hi) {
        std::fprintf(stderr, "bench_quality error: %s needs an integer %u..%u\n", a.c_str(), lo, hi);
        std::exit(1);
      }
      *dst = static_cast<std::uint32_t>(x);
    };
    if (a == "--out") {
      const char* v = next();
      if (!v) return std::fputs(kUsage, stderr), 1;
      outDir = v;
    } else if (a == "--svo") {
      const char* v = next();
      if (!v) return std::fputs(kUsage, stderr), 1;
      svoPath = v;
    } else if (a == "--name") {
      const char* v = next();
      if (!v) return std::fputs(kUsage, stderr), 1;
      name = v;
    } else if (a == "--resolution") {
      num(&res, 1, 4096);
      haveRes = true;
    } else if (a == "--width") {
      num(&W, 16, 4096);
      haveW = true;
    } else if (a == "--height") {
      num(&H, 16, 4096);
      haveH = true;
    } else if (a == "--cameras") {
      num(&cameras, 1, 64);
      haveCams = true;
    } else if (a == "--runs") {
      num(&runs, 1, 100);
      haveRuns = true;
    } else if (a == "--threads") {
      num(&threads, 0, 1024);
    } else if (a == "--fidelity-resolutions") {
      const char* v = next();
      if (!v || !parseList(v, &fidelityRes)) {
        std::fprintf(stderr, "bench_quality error: --fidelity-resolutions needs powers of two, e.g. 32,64\n");
        return 1;
      }
      haveFid = true;
    } else if (a == "--append") {
      append = true;
    } else if (a == "--quick") {
      quick = true;
    } else if (!a.empty() && a[0] == '-') {
      std::fprintf(stderr, "bench_quality error: unknown option '%s'\n%s", a.c_str(), kUsage);
      return 1;
    } else if (mesh.empty()) {
      mesh = a;
    } else {
      std::fprintf(stderr, "bench_quality error: more than one mesh given\n");
      return 1;
    }
  }
  if (mesh.empty() || outDir.empty()) return std::fputs(kUsage, stderr), 1;
  if (quick) {
    if (!haveRes) res = 64;
    if (!haveW) W = 160;
    if (!haveH) H = 120;
    if (!haveCams) cameras = 3;
    if (!haveRuns) runs = 1;
    if (!haveFid) fidelityRes = {32, 64};
  }
  if (name.empty()) {
    const std::size_t s = mesh.find_last_of('/');
    name = s == std::string::npos ? mesh : mesh.substr(s + 1);
  }
  tbb::task_arena arena(threads == 0 ? tbb::task_arena::automatic : static_cast<int>(threads));
  int rc = 0;
  arena.execute([&] {
    // ---- Inputs: mesh, LOD chain, SVO ------------------------------------------------------------
    bake::Scene scene;
    if (bake::Error e = bake::importScene(mesh, &scene)) {
      std::fprintf(stderr, "bench_quality error: %s\n", e.message.c_str());
      rc = e.code == bake::ErrorCode::IoError ? 2 : 3;
      return;
    }
    std::vector<reference::MeshLod> chain;
    if (bake::Error e = reference::buildLodChain(scene, reference::MeshLodOptions{}, &chain)) {
      std::fprintf(stderr, "bench_quality error: %s: %s\n", mesh.c_str(), e.message.c_str());
      rc = 4;
      return;
    }
    std::vector<reference::MeshReference> lods(chain.size());
    for (std::size_t k = 0; k < chain.size(); ++k) {
      if (bake::Error e = reference::MeshReference::build(chain[k].scene, &lods[k])) {
        std::fprintf(stderr, "bench_quality error: %s: LOD %zu: %s\n", mesh.c_str(), k, e.message.c_str());
        rc = 3;
        return;
      }
    }
    const reference::MeshReference& full = lods[0];
    runtime::SvoObject obj;
    if (!svoPath.empty()) {
      if (runtime::Error e = runtime::SvoObject::open(svoPath, &obj, true)) {
        std::fprintf(stderr, "bench_quality error: %s\n", e.message.c_str());
        rc = e.code == runtime::ErrorCode::IoError ? 2 : 3;
        return;
      }
    } else {
      bake::BakeOptions bo;
      bo.resolution = res;
      format::Tree tree;
      std::vector<std::uint8_t> bytes;
      if (bake::Error e = bake::bake(bo, scene, &tree, nullptr, nullptr)) {
        std::fprintf(stderr, "bench_quality error: %s: bake: %s\n", mesh.c_str(), e.message.c_str());
        rc = 4;
        return;
      }
      if (format::serialize(tree, &bytes) || runtime::SvoObject::fromBytes(std::move(bytes), &obj, false, mesh)) {
        std::fprintf(stderr, "bench_quality error: %s: cannot serialise the bake\n", mesh.c_str());
        rc = 4;
        return;
      }
    }
    const std::uint32_t finest = obj.finestLevel();

    // ---- Output files ----------------------------------------------------------------------------
    ::mkdir(outDir.c_str(), 0777);
    Csv cost, memory, fidelity;
    if (!cost.open(outDir + "/error_cost.csv",
                   "mesh,method,param,render_ms,voxels_or_tris,psnr_db,ssim,rmse,camera,coverage_excess", append) ||
        !memory.open(outDir + "/error_memory.csv", "mesh,method,param,bytes,psnr_db", append) ||
        !fidelity.open(outDir + "/fidelity.csv",
                       "mesh,resolution,missing,extra,hausdorff_voxel_to_mesh,hausdorff_mesh_to_voxel,"
                       "normal_err_mean_deg,normal_err_p95_deg",
                       append)) {
      std::fprintf(stderr, "bench_quality error: %s: cannot write the CSV files\n", outDir.c_str());
      rc = 2;
      return;
    }

    // ---- Cameras: a dolly along the default view axis --------------------------------------------
    const runtime::Camera base = runtime::defaultCamera(full.bounds(), W, H, 45.0);
    const glm::dvec3 axis = base.eye - base.target;
    auto dollyCamera = [&](double t) {  // t = 0: framing distance; t = 1: 16x farther
      runtime::Camera c = base;
      c.eye = base.target + axis * std::pow(16.0, t);
      return c;
    };
    auto camT = [&](std::uint32_t k) { return cameras > 1 ? static_cast<double>(k) / (cameras - 1) : 0.0; };

    runtime::CpuRenderer cpu;
    reference::ReferenceOptions ro;
    ro.want_depth = false;
    ro.want_ids = false;
    std::vector<runtime::Frame> rmesh(cameras);
    std::vector<double> psnrLevelCam0(finest + 1, 0.0), psnrLodCam0(chain.size(), 0.0);
    auto errors = [&](const runtime::Frame& f, const runtime::Frame& r, std::vector<std::string>* cells) {
      cells->push_back(fmt(runtime::psnrSrgb(f, r)));
      cells->push_back(fmt(runtime::ssim(f, r)));
      cells->push_back(fmt(rmseSrgb(f, r)));
    };
    // Covered pixels of `f` beyond those of the reference, over the reference's (issue 17's
    // coverage excess; negative where `f` covers less).
    auto coverageExcess = [](const runtime::Frame& f, const runtime::Frame& r) {
      double a = 0.0, b = 0.0;
      for (std::uint8_t c : f.coverage) a += c != 0;
      for (std::uint8_t c : r.coverage) b += c != 0;
      return b > 0.0 ? fmt((a - b) / b) : std::string("nan");
    };
    // The SVO rows once per voxel shape the file has: its slabs ("svo_...", the default drawing)
    // and, for a slab file, the same levels drawn as whole cubes ("svo_cube_...", what a
    // --shape cube bake draws), so that the chart compares the shapes at the same cameras.
    struct ShapeRun {
      runtime::VoxelShape shape;
      const char* prefix;
    };
    std::vector<ShapeRun> shapes = {{runtime::VoxelShape::Auto, "svo_"}};
    if (obj.hasSlabs()) shapes.push_back({runtime::VoxelShape::Cube, "svo_cube_"});
    for (std::uint32_t k = 0; k < cameras; ++k) {
      const runtime::Camera cam = dollyCamera(camT(k));
      if (runtime::Error e = full.render(cam, ro, &rmesh[k])) {
        std::fprintf(stderr, "bench_quality error: mesh reference: %s\n", e.message.c_str());
        rc = 4;
        return;
      }
      // SVO, discrete levels.
      for (const ShapeRun& sr : shapes) {
        for (std::uint32_t l = 0; l <= finest; ++l) {
          runtime::RenderOptions o;
          o.lambda = l;
          o.transition = runtime::Transition::Discrete;
          o.voxel_shape = sr.shape;
          o.want_depth = o.want_ids = false;
          // Timed as the mesh frames are: colour and coverage only, no voxel count (the count
          // of the CSV's column comes from one more render, not timed).
          o.count_voxels = false;
          runtime::Frame f;
          runtime::Error failed;
          const double ms = timed(runs, [&] { failed = cpu.render(obj, cam, o, &f); });
          o.count_voxels = true;
          if (!failed) failed = cpu.render(obj, cam, o, &f);
          if (failed) {
            std::fprintf(stderr, "bench_quality error: render: %s\n", failed.message.c_str());
            rc = 4;
            return;
          }
          std::vector<std::string> row = {name, std::string(sr.prefix) + "discrete", std::to_string(l), fmt(ms),
                                          std::to_string(f.stats.voxels_drawn)};
          errors(f, rmesh[k], &row);
          row.push_back(std::to_string(k));
          row.push_back(coverageExcess(f, rmesh[k]));
          cost.row(row);
          if (k == 0 && sr.shape == runtime::VoxelShape::Auto) psnrLevelCam0[l] = runtime::psnrSrgb(f, rmesh[k]);
        }
      }
      // Mesh LOD chain, every step, and the step the 1-px rule picks.
      std::vector<std::vector<std::string>> lodRows;
      for (std::size_t s = 0; s < chain.size(); ++s) {
        runtime::Frame f;
        runtime::Error failed;
        const double ms = timed(runs, [&] { failed = lods[s].render(cam, ro, &f); });
        if (failed) {
          std::fprintf(stderr, "bench_quality error: mesh LOD step %zu: %s\n", s, failed.message.c_str());
          rc = 4;
          return;
        }
        std::vector<std::string> row = {name, "mesh_lod", std::to_string(s), fmt(ms), std::to_string(chain[s].triangles)};
        errors(f, rmesh[k], &row);
        row.push_back(std::to_string(k));
        row.push_back(coverageExcess(f, rmesh[k]));
        cost.row(row);
        lodRows.push_back(row);
        if (k == 0) psnrLodCam0[s] = runtime::psnrSrgb(f, rmesh[k]);
      }
      std::vector<std::string> pick = lodRows[reference::selectLod(chain, cam, full.bounds())];
      pick[1] = "mesh_lod_switch";
      cost.row(pick);
    }
    // SVO continuous LOD: each policy's controller along the dolly from the farthest camera to
    // the nearest, with `sub` frames between cameras; rows at the camera set.
    const std::uint32_t sub = quick ? 4 : 8;
    for (const ShapeRun& sr : shapes)  // each shape, then each policy
    for (runtime::LodPolicy policy : {runtime::LodPolicy::Distance, runtime::LodPolicy::FillApprox,
                                      runtime::LodPolicy::FillAccurate, runtime::LodPolicy::ScreenError}) {
      runtime::LodParams params;
      params.policy = policy;
      runtime::LodController ctrl(obj, params, &cpu);
      if (!ctrl.error().empty()) {
        std::fprintf(stderr, "bench_quality error: LOD controller: %s\n", ctrl.error().c_str());
        rc = 4;
        return;
      }
      runtime::Frame prev;
      bool havePrev = false;
      const std::uint32_t steps = (cameras - 1) * sub;
      for (std::uint32_t s = 0; s <= steps; ++s) {
        const double t = steps ? 1.0 - static_cast<double>(s) / steps : 0.0;
        const runtime::Camera cam = dollyCamera(t);
        double lambda = 0.0;
        if (std::string e = ctrl.evaluate(cam, havePrev ? &prev : nullptr, &lambda).message; !e.empty()) {
          std::fprintf(stderr, "bench_quality error: LOD controller: %s\n", e.c_str());
          rc = 4;
          return;
        }
        runtime::RenderOptions o;
        o.lambda = lambda;
        o.transition = runtime::Transition::Paper;
        o.voxel_shape = sr.shape;
        // No depth or ids: the mesh frames write neither, and the controller reads only the
        // previous frame's statistics (its voxel count: count_voxels stays on, a cost of the
        // policy's voxel cap).
        o.want_depth = o.want_ids = false;
        runtime::Frame f;
        const bool atCamera = s % sub == 0 || steps == 0;
        runtime::Error failed;
        const double ms = timed(atCamera ? runs : 1, [&] { failed = cpu.render(obj, cam, o, &f); });
        if (failed) {
          std::fprintf(stderr, "bench_quality error: render: %s\n", failed.message.c_str());
          rc = 4;
          return;
        }
        if (atCamera) {
          const std::uint32_t k = cameras - 1 - (steps ? s / sub : 0);
          std::vector<std::string> row = {name, std::string(sr.prefix) + "continuous_" + runtime::lodPolicyName(policy),
                                          fmt(lambda), fmt(ms), std::to_string(f.stats.voxels_drawn)};
          errors(f, rmesh[k], &row);
          row.push_back(std::to_string(k));
          row.push_back(coverageExcess(f, rmesh[k]));
          cost.row(row);
        }
        prev = std::move(f);
        havePrev = true;
      }
    }

    // ---- Error against memory (camera 0) ---------------------------------------------------------
    for (std::uint32_t l = 0; l <= finest; ++l) {
      std::uint64_t bytes = 0;
      for (const format::SectionEntry& s : obj.view().sections())
        if (s.level != format::kGlobalLevel && s.level <= l) bytes += s.size;
      memory.row({name, "svo_level", std::to_string(l), std::to_string(bytes), fmt(psnrLevelCam0[l])});
    }
    for (std::size_t s = 0; s < chain.size(); ++s)
      memory.row({name, "mesh_lod", std::to_string(s), std::to_string(chain[s].bytes()), fmt(psnrLodCam0[s])});

    // ---- Voxelization fidelity -------------------------------------------------------------------
    for (std::uint32_t r : fidelityRes) {
      bake::GridSpec grid;
      std::vector<bake::Leaf> leaves;
      reference::FidelityReport fr;
      if (bake::Error e = bake::makeGrid(scene.bounds_min, scene.bounds_max, r, 0.0, &grid)) {
        std::fprintf(stderr, "bench_quality error: grid %u: %s\n", r, e.message.c_str());
        rc = 4;
        return;
      }
      if (bake::Error e = bake::voxelize(scene, grid, bake::VoxelizeOptions{}, &leaves, nullptr)) {
        std::fprintf(stderr, "bench_quality error: voxelize %u: %s\n", r, e.message.c_str());
        rc = 4;
        return;
      }
      if (bake::Error e = reference::measureFidelity(full, grid, leaves, reference::FidelityOptions{}, &fr)) {
        std::fprintf(stderr, "bench_quality error: fidelity %u: %s\n", r, e.message.c_str());
        rc = 4;
        return;
      }
      fidelity.row({name, std::to_string(r), std::to_string(fr.missing), std::to_string(fr.extra),
                    fmt(fr.hausdorff_voxel_to_mesh), fmt(fr.hausdorff_mesh_to_voxel), fmt(fr.normal_err_mean_deg),
                    fmt(fr.normal_err_p95_deg)});
    }
    std::fprintf(stderr, "bench_quality: %s: %zu LOD steps, SVO levels 0..%u, %u cameras %ux%u -> %s\n", name.c_str(),
                 chain.size(), finest, cameras, W, H, outDir.c_str());
  });
  return rc;
}
