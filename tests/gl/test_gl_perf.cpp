// A report, not a test (disabled by default, asserts nothing about time): frame time, the
// fill-accurate evaluation time and GPU memory of each GL pipeline at 1280x720. Run with
//   SVO_REQUIRE_GL=1 svo_tests_gl --gtest_also_run_disabled_tests --gtest_filter='GlPerf.*'
// On llvmpipe the figures are a software renderer's; docs/GL.md quotes them as such.
#include "gl_test_util.h"

#include <algorithm>
#include <chrono>
#include <cstdio>

using namespace svo;
using namespace svo::runtime;
using svo::runtime::gl::MinDepthMethod;
using svo::runtime::gl::PatternMeasure;
using svo::runtime::gl::Pipeline;

namespace {
double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}
double msSince(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t).count();
}
}  // namespace

TEST(GlPerf, DISABLED_FrameAndEvaluationTimes) {
  SVO_GL_OR_SKIP(gl);
  const SvoObject obj = test::toObject(test::sphereShell(256), "sphere256");
  const Camera cam = test::viewOf(obj, 1280, 720, {0.3, 0.4, 1.0});
  std::uint64_t nodes = 0;
  for (std::uint32_t l = 0; l < obj.levelCount(); ++l) nodes += obj.level(l).node_count;
  std::printf("renderer: %s, object: sphere shell 256^3, %llu nodes, file %llu bytes, 1280x720\n",
              gl->contextInfo().renderer.c_str(), static_cast<unsigned long long>(nodes),
              static_cast<unsigned long long>(obj.fileBytes()));
  constexpr int kReps = 5;
  for (Pipeline p : {Pipeline::Compute, Pipeline::Raster}) {
    gl->setPipeline(p);
    for (double lambda : {6.5, 8.0}) {
      RenderOptions o;
      o.lambda = lambda;
      Frame f;
      std::vector<double> frame, zpass, atomicEval, reduceEval;
      for (int r = 0; r <= kReps; ++r) {
        ASSERT_EQ(gl->render(obj, cam, o, &f), "");
        if (r > 0) frame.push_back(f.stats.render_ms);  // the first run compiles shader variants
      }
      RenderOptions z = o;
      z.lambda = std::floor(lambda);
      z.transition = Transition::Discrete;
      z.rounding = Rounding::Floor;
      for (int r = 0; r <= kReps; ++r) {
        PatternMeasure pm, pr;
        const auto t = std::chrono::steady_clock::now();
        ASSERT_EQ(gl->measurePattern(obj, cam, z, 0.0f, 8.0f, MinDepthMethod::Atomic, 3600, &pm), "");
        const double total = msSince(t);
        ASSERT_EQ(gl->measureLastFrame(MinDepthMethod::Reduction, 3600, &pr), "");
        ASSERT_EQ(pm.min.id, pr.min.id);
        if (r == 0) continue;
        zpass.push_back(total - pm.gpu_ms);
        atomicEval.push_back(pm.gpu_ms);
        reduceEval.push_back(pr.gpu_ms);
      }
      std::printf("%s lambda %.1f: frame %.1f ms (median of %d, read-back included), depth/id pass %.1f ms, "
                  "evaluation %.1f ms atomic / %.1f ms reduction (pattern count and occlusion query included)\n",
                  gl->name(), lambda, median(frame), kReps, median(zpass), median(atomicEval), median(reduceEval));
    }
    const gl::GpuMemory m = gl->memory(obj);
    std::printf("%s GPU memory: object %llu bytes (structure %llu, attributes %llu, directions %llu, coordinates %llu), "
                "targets %llu bytes\n",
                gl->name(), static_cast<unsigned long long>(m.total()), static_cast<unsigned long long>(m.structure),
                static_cast<unsigned long long>(m.attributes), static_cast<unsigned long long>(m.directions),
                static_cast<unsigned long long>(m.coordinates), static_cast<unsigned long long>(gl->targetBytes()));
  }
}
