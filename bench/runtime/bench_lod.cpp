// bench_lod: per-frame LOD evaluation cost of each policy next to the frame's render time, at
// 1280x720 on a real .svo (docs/LOD.md, "Evaluation cost"). Google Benchmark; not a test.
//   bench_lod FILE.svo [--width=1280 --height=720] [benchmark flags]
// Each policy is evaluated on the default framing camera after a warm-up (calibration) and a
// rendered previous frame, so frame reuse and the voxel cap see what they would in a frame loop.
#include "svo/runtime/cpu_renderer.h"
#include "svo/runtime/lod.h"

#include <benchmark/benchmark.h>
#include <glm/geometric.hpp>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

namespace {

using namespace svo::runtime;

SvoObject g_object;
std::uint32_t g_width = 1280, g_height = 720;

Camera benchCamera() {
  Camera c = defaultCamera(g_object.bounds(), g_width, g_height, 45.0);
  c.eye = c.target + glm::normalize(glm::dvec3(0.3, 0.4, 1.0)) * glm::length(c.eye - c.target);
  return c;
}

void BM_Render(benchmark::State& state, double lambda) {
  CpuRenderer r;
  const Camera cam = benchCamera();
  RenderOptions o;
  o.lambda = lambda;
  Frame f;
  for (auto _ : state) {
    if (r.render(g_object, cam, o, &f)) state.SkipWithError("render failed");
    benchmark::DoNotOptimize(f.color.data());
  }
  state.counters["lambda"] = lambda;
}

void BM_Evaluate(benchmark::State& state, LodParams params) {
  CpuRenderer r;
  LodController c(g_object, params, &r);
  if (!c.error().empty()) {
    state.SkipWithError(c.error().c_str());
    return;
  }
  const Camera cam = benchCamera();
  double lambda = 0.0;
  LodStats st;
  Frame prev;
  // Warm-up: calibration, then one rendered frame to hand over as the previous one.
  if (c.evaluate(cam, nullptr, &lambda, &st)) {
    state.SkipWithError("evaluate failed");
    return;
  }
  RenderOptions o;
  o.lambda = lambda;
  if (r.render(g_object, cam, o, &prev)) {
    state.SkipWithError("render failed");
    return;
  }
  double renderMs = prev.stats.render_ms;
  for (auto _ : state) {
    if (c.evaluate(cam, &prev, &lambda, &st)) state.SkipWithError("evaluate failed");
    benchmark::DoNotOptimize(lambda);
  }
  // The frame this lambda would cost, for the eval/render ratio.
  o.lambda = lambda;
  Frame f;
  if (r.render(g_object, cam, o, &f).ok()) renderMs = f.stats.render_ms;
  state.counters["lambda"] = lambda;
  state.counters["render_ms"] = renderMs;
  state.counters["eval_ms"] = st.eval_ms;
  state.counters["passes"] = st.passes;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<char*> rest;
  std::string file;
  for (int i = 0; i < argc; ++i) {
    const char* a = argv[i];
    if (i > 0 && std::strncmp(a, "--width=", 8) == 0) g_width = static_cast<std::uint32_t>(std::strtoul(a + 8, nullptr, 10));
    else if (i > 0 && std::strncmp(a, "--height=", 9) == 0) g_height = static_cast<std::uint32_t>(std::strtoul(a + 9, nullptr, 10));
    else if (i > 0 && a[0] != '-' && file.empty()) file = a;
    else rest.push_back(argv[i]);
  }
  if (file.empty()) {
    std::fprintf(stderr, "usage: bench_lod FILE.svo [--width=W --height=H] [benchmark flags]\n");
    return 1;
  }
  if (svo::runtime::Error e = SvoObject::open(file, &g_object, true)) {
    std::fprintf(stderr, "bench_lod: %s\n", e.message.c_str());
    return 2;
  }
  int n = static_cast<int>(rest.size());
  benchmark::Initialize(&n, rest.data());

  const double finest = static_cast<double>(g_object.finestLevel());
  benchmark::RegisterBenchmark("render/finest", BM_Render, finest)->Unit(benchmark::kMillisecond);
  struct Named {
    const char* name;
    LodParams params;
  };
  std::vector<Named> configs;
  LodParams p;
  p.policy = LodPolicy::Distance;
  configs.push_back({"eval/distance", p});
  p.policy = LodPolicy::ScreenError;
  configs.push_back({"eval/screen-error", p});
  p.policy = LodPolicy::FillApprox;
  configs.push_back({"eval/fill-approx", p});
  p.policy = LodPolicy::FillAccurate;
  configs.push_back({"eval/fill-accurate/pass/atomic", p});
  p.use_reduction = true;
  configs.push_back({"eval/fill-accurate/pass/reduction", p});
  p.reuse_previous_frame = true;
  configs.push_back({"eval/fill-accurate/reuse/reduction", p});
  p.use_reduction = false;
  configs.push_back({"eval/fill-accurate/reuse/atomic", p});
  for (const Named& c : configs)
    benchmark::RegisterBenchmark(c.name, BM_Evaluate, c.params)->Unit(benchmark::kMillisecond);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
