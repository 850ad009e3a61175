// bench-gl: the OpenGL backend's frame time, LOD evaluation time and GPU memory for each
// pipeline on one .svo file, with the CPU ray tracer on the same frame as the baseline
// (docs/BENCHMARKS.md, "OpenGL backend"; scripts/bench-gl runs it). Not part of the test suite.
//
//   bench-gl FILE.svo [--width 1280] [--height 720] [--frames 9] [--lambda L]
//            [--pipelines compute,raster] [--platform auto|surfaceless|device] [--device N]
//            [--cpu-frames N] [--no-cpu] [--voxel-shape auto|cube]
//
// Frame: the default camera (svo-render's framing, fov 45), a `paper` transition frame at
// lambda (default: finest level - 0.5), with the file's slabs where it has them (--voxel-shape
// auto, the default) or as cubes (cube; RenderOptions::voxel_shape, for every pass). Each
// figure is the median over --frames runs after one warm-up run (the first run uploads the
// object and lets the driver compile shader variants; it is reported apart). GPU times come from GL timer queries (GL_TIME_ELAPSED), wall times
// from the host clock with the work finished (glFinish or a read-back).
// Evaluation (paper 5.1 and 5.2) at the frame's level L = floor(lambda), depth codes over the
// bounds' view-depth range as the LOD controller uses:
//  - fill-accurate, reduction / atomic: the measurement on the frame's own target (the paper's
//    reuse of the previous frame: minimum, pattern node count, object pixels by occlusion
//    query), and the same with its own depth-and-id pass of level L (a separate pass);
//  - fill-approx: one box of level L's cell size counted with an occlusion query;
//  - the LOD controller's evaluate() on gl::GlFillSource (fill-accurate, nothing read back).
// Exit codes: 0 ok, 1 usage, 2 file, 4 GL or render error.
#include "svo/runtime/cpu_renderer.h"
#include "svo/runtime/gl/gl_renderer.h"
#include "svo/runtime/lod.h"
#include "svo/runtime/object.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <functional>
#include <string>
#include <thread>
#include <vector>

using namespace svo;
using namespace svo::runtime;
using svo::runtime::gl::GlRenderer;
using svo::runtime::gl::MinDepthMethod;
using svo::runtime::gl::PatternMeasure;
using svo::runtime::gl::Pipeline;

namespace {

using Clock = std::chrono::steady_clock;
double msSince(Clock::time_point t) { return std::chrono::duration<double, std::milli>(Clock::now() - t).count(); }

double median(std::vector<double> v) {
  if (v.empty()) return -1.0;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 == 1 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// "12.3 ms" or "n/a" for a negative (unavailable) value.
std::string ms(double v) {
  if (v < 0.0) return "n/a";
  char b[32];
  std::snprintf(b, sizeof b, v < 1.0 ? "%.3f ms" : (v < 100.0 ? "%.2f ms" : "%.1f ms"), v);
  return b;
}

std::string bytes(std::uint64_t v) {
  char b[48];
  std::snprintf(b, sizeof b, "%llu B (%.1f MiB)", static_cast<unsigned long long>(v),
                static_cast<double>(v) / (1024.0 * 1024.0));
  return b;
}

std::string cpuModel() {
  std::ifstream in("/proc/cpuinfo");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("model name", 0) == 0) {
      const std::size_t c = line.find(':');
      return c == std::string::npos ? line : line.substr(c + 2);
    }
  return "unknown";
}

std::string memTotal() {
  std::ifstream in("/proc/meminfo");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("MemTotal:", 0) == 0) return line.substr(9 + line.substr(9).find_first_not_of(' '));
  return "unknown";
}

int usage(const char* msg) {
  std::fprintf(stderr,
               "bench-gl error: %s\nusage: bench-gl FILE.svo [--width W] [--height H] [--frames N] [--lambda L]\n"
               "  [--pipelines compute,raster] [--platform auto|surfaceless|device] [--device N]\n"
               "  [--cpu-frames N] [--no-cpu] [--voxel-shape auto|cube]\n",
               msg);
  return 1;
}

bool parseUint(const char* s, unsigned long lo, unsigned long hi, unsigned long* out) {
  char* end = nullptr;
  const unsigned long v = std::strtoul(s, &end, 10);
  if (end == s || *end != '\0' || v < lo || v > hi) return false;
  *out = v;
  return true;
}

struct Series {
  std::vector<double> wall, gpu;
};

// A GPU timer reading is used only where it is plausible: positive and not above the wall time
// of the call that contained it. llvmpipe's GL_TIME_ELAPSED is not (0 for compute dispatches,
// the host's uptime when a query spans a compute dispatch and a draw), so there the GPU
// columns read n/a.
double plausible(double gpu, double wall) { return gpu > 0.0 && gpu <= wall * 1.01 + 0.01 ? gpu : -1.0; }

// Median of the GPU readings, or -1 when any reading was implausible.
double gpuMedian(const Series& s) {
  for (std::size_t i = 0; i < s.gpu.size(); ++i)
    if (plausible(s.gpu[i], s.wall[i]) < 0.0) return -1.0;
  return median(s.gpu);
}

}  // namespace

int main(int argc, char** argv) {
  std::string file;
  unsigned long width = 1280, height = 720, frames = 9, cpuFrames = 0, device = 0;
  bool haveDevice = false, runCpu = true;
  double lambda = -1.0;
  std::vector<Pipeline> pipelines = {Pipeline::Compute, Pipeline::Raster};
  gl::Platform platform = gl::Platform::Auto;
  VoxelShape voxelShape = VoxelShape::Auto;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> const char* { return i + 1 < argc ? argv[++i] : nullptr; };
    if (a == "--no-cpu") {
      runCpu = false;
      continue;
    }
    if (a.rfind("--", 0) == 0) {
      const char* v = value();
      if (v == nullptr) return usage((a + " needs a value").c_str());
      bool ok = true;
      if (a == "--width") ok = parseUint(v, 1, 16384, &width);
      else if (a == "--height") ok = parseUint(v, 1, 16384, &height);
      else if (a == "--frames") ok = parseUint(v, 1, 10000, &frames);
      else if (a == "--cpu-frames") ok = parseUint(v, 1, 10000, &cpuFrames);
      else if (a == "--device") ok = haveDevice = parseUint(v, 0, 1000, &device);
      else if (a == "--platform") ok = gl::parsePlatform(v, &platform);
      else if (a == "--voxel-shape") ok = parseVoxelShape(v, &voxelShape);
      else if (a == "--lambda") {
        char* end = nullptr;
        lambda = std::strtod(v, &end);
        ok = end != v && *end == '\0' && std::isfinite(lambda) && lambda >= 0.0;
      } else if (a == "--pipelines") {
        pipelines.clear();
        std::string list = v;
        for (std::size_t p = 0; p <= list.size();) {
          const std::size_t q = std::min(list.find(',', p), list.size());
          Pipeline pl;
          if (!gl::parsePipeline(list.substr(p, q - p), &pl)) ok = false;
          else pipelines.push_back(pl);
          p = q + 1;
        }
      } else {
        return usage(("unknown option " + a).c_str());
      }
      if (!ok) return usage(("bad value for " + a + ": " + v).c_str());
      continue;
    }
    if (!file.empty()) return usage("one input file only");
    file = a;
  }
  if (file.empty()) return usage("no input file");
  if (cpuFrames == 0) cpuFrames = std::min<unsigned long>(frames, 5);

  SvoObject obj;
  if (runtime::Error e = SvoObject::open(file, &obj)) {
    std::fprintf(stderr, "bench-gl error: %s: %s\n", file.c_str(), e.message.c_str());
    return 2;
  }
  const std::uint32_t finest = obj.finestLevel();
  if (lambda < 0.0) lambda = finest >= 1 ? finest - 0.5 : 0.0;
  if (lambda > finest) return usage("--lambda beyond the finest level");
  const std::uint32_t level = static_cast<std::uint32_t>(std::floor(lambda));

  gl::GlOptions go;
  go.gpu_timing = true;
  go.context.debug = false;  // a debug context's synchronous callback is not what is measured
  go.context.platform = platform;
  if (haveDevice) go.context.device_index = static_cast<int>(device);
  runtime::Error err;
  std::unique_ptr<GlRenderer> gl = GlRenderer::create(go, &err);
  if (!gl) {
    std::fprintf(stderr, "bench-gl error: --backend gl: %s\n", err.message.c_str());
    return 4;
  }
  const gl::DriverMemory driverBefore = gl->driverMemory();

  std::string cmd;
  for (int i = 0; i < argc; ++i) cmd += (i ? " " : "") + std::string(argv[i]);
  const gl::ContextInfo& ci = gl->contextInfo();
  std::printf("# machine\n");
  std::printf("GL_RENDERER: %s\nGL_VERSION: %s\nGL_VENDOR: %s\nEGL platform: %s\n", ci.renderer.c_str(),
              ci.version.c_str(), ci.vendor.c_str(), ci.platform.c_str());
  std::printf("nproc: %u\nCPU: %s\nMemTotal: %s\n", std::thread::hardware_concurrency(), cpuModel().c_str(),
              memTotal().c_str());
  std::printf("# command: %s\n", cmd.c_str());
  std::uint64_t nodes = 0;
  for (std::uint32_t l = 0; l < obj.levelCount(); ++l) nodes += obj.level(l).node_count;
  std::printf("# object: %s, %llu bytes, %u levels (finest %u, %u^3), %llu nodes, %llu leaves\n", file.c_str(),
              static_cast<unsigned long long>(obj.fileBytes()), obj.levelCount(), finest, 1u << finest,
              static_cast<unsigned long long>(nodes), static_cast<unsigned long long>(obj.header().leaf_count));
  const Camera cam = defaultCamera(obj.bounds(), static_cast<std::uint32_t>(width), static_cast<std::uint32_t>(height));
  std::printf("# frame: %lux%lu, default camera (fov %.0f), paper transition at lambda %.2f (level %u -> %u); "
              "median of %lu runs after 1 warm-up; voxel shape %s (%s)\n",
              width, height, cam.fov_deg, lambda, level, std::min(level + 1, finest), frames,
              voxelShapeName(voxelShape),
              voxelShape == VoxelShape::Auto && obj.hasSlabs() ? "the file's slabs" : "cubes");

  RenderOptions frameOpt;
  frameOpt.lambda = lambda;
  frameOpt.transition = Transition::Paper;
  frameOpt.voxel_shape = voxelShape;
  RenderOptions passOpt;
  passOpt.voxel_shape = voxelShape;
  passOpt.lambda = level;
  passOpt.transition = Transition::Discrete;
  passOpt.rounding = Rounding::Floor;
  float nearD = 0.0f, farD = 1.0f;
  {
    LodController lc(obj, LodParams{});
    lc.boundsDepthRange(cam, &nearD, &farD);
  }
  if (!(farD > nearD)) farD = nearD + 1.0f;

  auto fail = [&](const std::string& what, const std::string& e) {
    std::fprintf(stderr, "bench-gl error: %s: %s: %s\n", file.c_str(), what.c_str(), e.c_str());
    return 4;
  };
  std::uint64_t implausible = 0;  // timer readings not used
  // A software rasterizer's timer queries measure nothing useful (llvmpipe: 0 for compute
  // dispatches, tiny or absurd values otherwise): its GPU columns read n/a.
  const bool software = ci.renderer.find("llvmpipe") != std::string::npos ||
                        ci.renderer.find("softpipe") != std::string::npos ||
                        ci.renderer.find("SwiftShader") != std::string::npos;
  // Runs `one` warm-up + frames times; `one` returns an error or fills (wall, gpu).
  auto series = [&](const std::function<std::string(double*, double*)>& one, Series* s, double* first) {
    for (unsigned long r = 0; r <= frames; ++r) {
      double w = 0.0, g = -1.0;
      if (std::string e = one(&w, &g); !e.empty()) return e;
      if (software) g = -1.0;
      if (r == 0) {
        if (first) *first = w;
        continue;
      }
      s->wall.push_back(w);
      s->gpu.push_back(g);
      if (g >= 0.0 && plausible(g, w) < 0.0) ++implausible;
    }
    return std::string();
  };

  double glFrameMs = -1.0, glDrawMs = -1.0;  // best pipeline's medians, for the CPU ratio
  double bestGpuFrame = -1.0, bestGpuEval = -1.0;  // for the goal
  std::uint64_t glCovered = 0;
  for (Pipeline p : pipelines) {
    gl->setPipeline(p);
    std::printf("\n## %s\n", gl->name());
    Frame f;
    FrameStats st;
    Series sr, sd;
    double first = -1.0;
    // render() and draw() alternate, so that load changes on a shared machine hit both.
    for (unsigned long r = 0; r <= frames; ++r) {
      if (std::string e = gl->render(obj, cam, frameOpt, &f).message; !e.empty()) return fail("render", e);
      const double rg = software ? -1.0 : gl->lastGpuTimes().pass_ms;
      if (std::string e = gl->draw(obj, cam, frameOpt, &st).message; !e.empty()) return fail("draw", e);
      const double dg = software ? -1.0 : gl->lastGpuTimes().pass_ms;
      if (r == 0) {
        first = f.stats.render_ms;
        continue;
      }
      sr.wall.push_back(f.stats.render_ms);
      sr.gpu.push_back(rg);
      sd.wall.push_back(st.render_ms);
      sd.gpu.push_back(dg);
      if (dg >= 0.0 && plausible(dg, st.render_ms) < 0.0) ++implausible;
    }
    std::printf("first frame (upload, shader variants): %s\n", ms(first).c_str());
    std::printf("transition frame: GPU %s (timer: %s pass + statistics pass), wall %s with glFinish, "
                "wall %s with the image read back (render())\n",
                ms(gpuMedian(sd)).c_str(), p == Pipeline::Compute ? "trace" : "raster", ms(median(sd.wall)).c_str(),
                ms(median(sr.wall)).c_str());
    std::printf("  pixels covered %llu, voxels drawn %llu, %s %llu\n",
                static_cast<unsigned long long>(st.pixels_covered), static_cast<unsigned long long>(st.voxels_drawn),
                p == Pipeline::Compute ? "cells tested" : "instances",
                static_cast<unsigned long long>(st.nodes_visited));
    // With the file's slabs: the same frame as cubes and as slabs in interleaved pairs (the
    // order alternating per pair), so that a shared machine's load changes hit both alike.
    if (frameOpt.voxel_shape == VoxelShape::Auto && obj.hasSlabs()) {
      RenderOptions cubeOpt = frameOpt;
      cubeOpt.voxel_shape = VoxelShape::Cube;
      std::vector<double> wc, ws, ratio;
      FrameStats sc{}, ss{};
      for (unsigned long r = 0; r <= frames; ++r) {
        double t[2] = {0.0, 0.0};
        for (int k = 0; k < 2; ++k) {
          const bool slab = (k == 0) == (r % 2 == 1);
          FrameStats& out = slab ? ss : sc;
          if (std::string e = gl->draw(obj, cam, slab ? frameOpt : cubeOpt, &out).message; !e.empty())
            return fail("draw", e);
          t[slab ? 1 : 0] = out.render_ms;
        }
        if (r == 0) continue;
        wc.push_back(t[0]);
        ws.push_back(t[1]);
        ratio.push_back(t[1] / t[0]);
      }
      std::printf("voxel shape, interleaved pairs of draw() with glFinish: cubes %s, slabs %s (medians of %lu "
                  "pairs after 1 warm-up), median ratio slabs / cubes %.2f; cells tested %llu / %llu, pixels "
                  "covered %llu / %llu\n",
                  ms(median(wc)).c_str(), ms(median(ws)).c_str(), frames, median(ratio),
                  static_cast<unsigned long long>(sc.nodes_visited), static_cast<unsigned long long>(ss.nodes_visited),
                  static_cast<unsigned long long>(sc.pixels_covered), static_cast<unsigned long long>(ss.pixels_covered));
    }
    if (glFrameMs < 0.0 || median(sr.wall) < glFrameMs) glFrameMs = median(sr.wall);
    if (glDrawMs < 0.0 || median(sd.wall) < glDrawMs) glDrawMs = median(sd.wall);
    if (gpuMedian(sd) >= 0.0 && (bestGpuFrame < 0.0 || gpuMedian(sd) < bestGpuFrame)) bestGpuFrame = gpuMedian(sd);
    glCovered = st.pixels_covered;

    std::uint32_t patternId = 0;
    for (MinDepthMethod method : {MinDepthMethod::Reduction, MinDepthMethod::Atomic}) {
      const char* mname = method == MinDepthMethod::Reduction ? "reduction" : "atomic";
      // Reuse: the measurement on the frame's target (one draw(), not timed, then repeated
      // measurements of it; the atomic path then runs its minimum pass over the target).
      Series reuse, sep, pass;
      PatternMeasure pm;
      if (std::string e = gl->draw(obj, cam, frameOpt, &st).message; !e.empty()) return fail("draw", e);
      if (std::string e = series(
              [&](double* w, double* g) {
                std::string e2 = gl->measureLastFrame(method, 3600, &pm).message;
                *w = pm.wall_ms;
                *g = pm.timer_ms;
                return e2;
              },
              &reuse, nullptr);
          !e.empty())
        return fail(std::string("measureLastFrame ") + mname, e);
      if (std::string e = series(
              [&](double* w, double* g) {
                const auto t = Clock::now();
                std::string e2 = gl->measurePattern(obj, cam, passOpt, nearD, farD, method, 3600, &pm).message;
                *w = msSince(t);
                const gl::GpuTimes gt = gl->lastGpuTimes();
                const double pw = *w - pm.wall_ms;  // the pass's wall time
                *g = plausible(gt.pass_ms, pw) < 0.0 || plausible(gt.eval_ms, pm.wall_ms) < 0.0
                         ? (gt.pass_ms < 0.0 ? -1.0 : 1e300)  // 1e300: implausible, reads n/a
                         : gt.pass_ms + gt.eval_ms;
                pass.wall.push_back(pw);
                pass.gpu.push_back(software ? -1.0 : gt.pass_ms);
                return e2;
              },
              &sep, nullptr);
          !e.empty())
        return fail(std::string("measurePattern ") + mname, e);
      pass.wall.erase(pass.wall.begin());  // the warm-up run's
      pass.gpu.erase(pass.gpu.begin());
      std::printf("fill-accurate, %s: on the frame's target GPU %s, wall %s; with its own level-%u pass GPU %s "
                  "(the pass: GPU %s, wall %s), wall %s  [pattern node %u, %llu px, object %llu px, "
                  "%u reduction passes]\n",
                  mname, ms(gpuMedian(reuse)).c_str(), ms(median(reuse.wall)).c_str(), level,
                  ms(gpuMedian(sep)).c_str(), ms(gpuMedian(pass)).c_str(), ms(median(pass.wall)).c_str(),
                  ms(median(sep.wall)).c_str(), pm.min.id,
                  static_cast<unsigned long long>(pm.fill_pixels), static_cast<unsigned long long>(pm.object_pixels),
                  pm.reduction_passes);
      if (gpuMedian(reuse) >= 0.0 && (bestGpuEval < 0.0 || gpuMedian(reuse) < bestGpuEval))
        bestGpuEval = gpuMedian(reuse);
      if (patternId != 0 && pm.min.id != patternId)
        std::printf("  WARNING: reduction and atomic found different pattern nodes (%u, %u)\n", patternId, pm.min.id);
      patternId = pm.min.id;
    }
    {
      Series ap;
      std::uint64_t px = 0;
      bool ok = false;
      const glm::vec3 centre(obj.bounds().center());
      const float cell = static_cast<float>(obj.cellSize(level));
      if (std::string e = series(
              [&](double* w, double* g) {
                const auto t = Clock::now();
                std::string e2 = gl->approximatePatternPixels(cam, centre, cell, 1u << 24, &px, &ok).message;
                *w = msSince(t);
                *g = gl->lastGpuTimes().eval_ms;
                return e2;
              },
              &ap, nullptr);
          !e.empty())
        return fail("approximatePatternPixels", e);
      std::printf("fill-approx (occlusion query): GPU %s, wall %s  [level-%u cell: %llu px%s]\n",
                  ms(gpuMedian(ap)).c_str(), ms(median(ap.wall)).c_str(), level, static_cast<unsigned long long>(px),
                  ok ? "" : ", crosses the eye plane");
    }
    // The LOD controller itself on the GPU measurements (GlFillSource): after the calibration
    // frame, one evaluate() per frame from the same camera (its own pass of the current level).
    for (bool reduction : {true, false}) {
      LodParams lp;
      lp.policy = LodPolicy::FillAccurate;
      lp.use_reduction = reduction;
      LodController lc(obj, lp, gl.get());
      gl::GlFillSource src(*gl, obj);
      lc.setFillSource(&src);
      Series ev;
      double calib = -1.0, lam = 0.0;
      LodStats ls;
      if (std::string e = series(
              [&](double* w, double*) {
                std::string e2 = lc.evaluate(cam, nullptr, &lam, &ls).message;
                *w = ls.eval_ms;
                return e2;
              },
              &ev, &calib);
          !e.empty())
        return fail("LodController on GlFillSource", e);
      std::printf("LOD controller, fill-accurate on the GPU (%s): evaluate() wall %s per frame (calibration frame "
                  "%s)  [lambda %.3f, level %u, fill %.2f px, %u pass(es)]\n",
                  reduction ? "reduction" : "atomic", ms(median(ev.wall)).c_str(), ms(calib).c_str(), lam, ls.level,
                  ls.fill_rate, ls.passes);
    }
    const gl::GpuMemory m = gl->memory(obj);
    const gl::GpuAllocation a = gl->allocated();
    std::printf("GPU memory: object %s (structure %llu, attributes %llu, directions %llu, coordinates %llu, "
                "shape %llu); targets %s; renderer %s; all allocations %s\n",
                bytes(m.total()).c_str(), static_cast<unsigned long long>(m.structure),
                static_cast<unsigned long long>(m.attributes), static_cast<unsigned long long>(m.directions),
                static_cast<unsigned long long>(m.coordinates), static_cast<unsigned long long>(m.shape),
                bytes(a.targets).c_str(), bytes(a.fixed).c_str(), bytes(a.total()).c_str());
  }
  const gl::DriverMemory driverAfter = gl->driverMemory();
  std::printf("\n## driver memory (GL_NVX_gpu_memory_info)\n");
  if (driverAfter.available && driverBefore.available) {
    const long long used = static_cast<long long>(driverBefore.current_available_bytes) -
                           static_cast<long long>(driverAfter.current_available_bytes);
    std::printf("dedicated %s, available before %s, after %s: %lld B (%.1f MiB) taken while benchmarking "
                "(backend's own count: %s)\n",
                bytes(driverAfter.dedicated_bytes).c_str(), bytes(driverBefore.current_available_bytes).c_str(),
                bytes(driverAfter.current_available_bytes).c_str(), used,
                static_cast<double>(used) / (1024.0 * 1024.0), bytes(gl->allocated().total()).c_str());
  } else {
    std::printf("not offered by this driver\n");
  }

  if (runCpu) {
    std::printf("\n## CPU ray tracer (baseline, same frame; %u threads)\n", std::thread::hardware_concurrency());
    CpuRenderer cpu;
    Frame f;
    Series cs, cp;
    std::uint64_t cpuCovered = 0;
    const unsigned long keep = frames;
    frames = cpuFrames;
    if (std::string e = series(
            [&](double* w, double*) {
              std::string e2 = cpu.render(obj, cam, frameOpt, &f).message;
              *w = f.stats.render_ms;
              cpuCovered = f.stats.pixels_covered;
              return e2;
            },
            &cs, nullptr);
        !e.empty())
      return fail("cpu render", e);
    // The CPU's fill-accurate evaluation: its depth-and-id pass, packing, both minimum finds.
    RenderOptions po = passOpt;
    po.want_depth = true;
    po.want_ids = true;
    std::vector<double> red, at, pk;
    if (std::string e = series(
            [&](double* w, double*) {
              std::string e2 = cpu.render(obj, cam, po, &f).message;
              *w = f.stats.render_ms;
              if (!e2.empty()) return e2;
              DepthIdBuffer buf;
              auto t = Clock::now();
              if (e2 = packDepthIds(f, nearD, farD, &buf).message; !e2.empty()) return e2;
              pk.push_back(msSince(t));
              t = Clock::now();
              (void)minDepthReduction(buf, 3600);
              red.push_back(msSince(t));
              t = Clock::now();
              (void)minDepthAtomic(buf);
              at.push_back(msSince(t));
              return e2;
            },
            &cp, nullptr);
        !e.empty())
      return fail("cpu depth/id pass", e);
    frames = keep;
    const double cpuFrame = median(cs.wall);
    std::printf("transition frame: %s (median of %lu), pixels covered %llu (GL: %llu)\n", ms(cpuFrame).c_str(),
                cpuFrames, static_cast<unsigned long long>(cpuCovered),
                static_cast<unsigned long long>(glCovered));
    std::printf("fill-accurate: level-%u depth/id pass %s, pack %s, reduction %s, atomic %s\n", level,
                ms(median(cp.wall)).c_str(), ms(median(pk)).c_str(), ms(median(red)).c_str(), ms(median(at)).c_str());
    std::printf("ratio CPU / GL (fastest pipeline): %.2f with the GL image read back, %.2f with glFinish only\n",
                cpuFrame / glFrameMs, cpuFrame / glDrawMs);
  }

  if (software)
    std::printf("\nGPU timer: not used on a software renderer (%s); GPU columns read n/a, wall times are the "
                "figures\n",
                ci.renderer.c_str());
  if (implausible > 0)
    std::printf("\nGPU timer: %llu readings were implausible (zero, or above the wall time of their call) and are "
                "not used: GPU columns read n/a\n",
                static_cast<unsigned long long>(implausible));
  std::printf("\n## goal (issue 6, H100): 1280x720 transition frame of a 1024^3 asset <= 2 ms, evaluation <= 0.2 ms\n");
  const bool h100 = ci.renderer.find("H100") != std::string::npos;
  if (!h100)
    std::printf("not an H100 (%s): figures reported without a goal\n", ci.renderer.c_str());
  else if (width != 1280 || height != 720 || finest != 10)
    std::printf("H100, but not the goal's setting (1280x720, finest level 10): compare with care\n");
  else
    std::printf("H100 at the goal's setting: fastest GPU frame %s (%s), fastest fill-accurate evaluation on the "
                "frame's target %s (%s)\n",
                ms(bestGpuFrame).c_str(), bestGpuFrame >= 0.0 && bestGpuFrame <= 2.0 ? "met" : "not met",
                ms(bestGpuEval).c_str(), bestGpuEval >= 0.0 && bestGpuEval <= 0.2 ? "met" : "not met");
  return 0;
}
