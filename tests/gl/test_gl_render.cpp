// Both GL pipelines against the CPU ray tracer, and the transition properties of the
// rendering issue (w = 0 exactness, convergence, sweep continuity) for the GL pipelines.
#include "gl_test_util.h"
#include "svo/runtime/image_metrics.h"

#include <cmath>
#include <cstdio>

using namespace svo;
using namespace svo::runtime;
using svo::runtime::gl::Pipeline;

namespace {

const glm::dvec3 kViews[] = {{0.3, 0.4, 1.0}, {-0.8, 0.2, 0.5}};
constexpr std::uint32_t kW = 128, kH = 96;

}  // namespace

// PSNR >= 40 dB and coverage differing on <= 0.5% of pixels, per shape, view, transition,
// lambda and pipeline; ids and depth agree on almost every pixel both cover.
TEST(GlRender, PipelinesMatchCpu) {
  SVO_GL_OR_SKIP(gl);
  CpuRenderer cpu;
  const Transition modes[] = {Transition::Paper, Transition::Center, Transition::Discrete};
  double worstPsnr = 1e9, worstCov = 0;
  for (test::GlShape& s : test::glShapes()) {
    for (const glm::dvec3& dir : kViews) {
      const Camera cam = test::viewOf(s.obj, kW, kH, dir);
      for (double lambda : {1.0, 2.3, 3.5, 3.9, 4.25, 5.0}) {
        for (Transition t : modes) {
          const Frame ref = test::renderWith(cpu, s.obj, cam, lambda, t);
          for (Pipeline p : {Pipeline::Compute, Pipeline::Raster}) {
            gl->setPipeline(p);
            const Frame f = test::renderWith(*gl, s.obj, cam, lambda, t);
            ASSERT_EQ(f.width, kW);
            ASSERT_EQ(f.color.size(), ref.color.size());
            const double psnr = psnrSrgb(ref, f);
            const PixelDiff pd = comparePixels(ref, f, 1);
            const double n = static_cast<double>(kW) * kH;
            const std::string what = std::string(s.name) + " lambda=" + std::to_string(lambda) + " " +
                                     transitionName(t) + " " + gl->name();
            ASSERT_GT(pd.covered_union, 500u) << what;
            EXPECT_GE(psnr, 40.0) << what;
            EXPECT_LE(static_cast<double>(pd.coverage_differ), 0.005 * n) << what;
            worstPsnr = std::min(worstPsnr, psnr);
            worstCov = std::max(worstCov, static_cast<double>(pd.coverage_differ) / n);
            // Ids and depth on pixels both cover.
            std::uint64_t both = 0, idDiff = 0, depthDiff = 0;
            for (std::size_t i = 0; i < f.coverage.size(); ++i) {
              if (!f.coverage[i] || !ref.coverage[i]) continue;
              ++both;
              if (f.ids[i] != ref.ids[i]) ++idDiff;
              if (std::fabs(f.depth[i] - ref.depth[i]) > 1e-4f * std::max(1.0f, ref.depth[i])) ++depthDiff;
            }
            EXPECT_LE(static_cast<double>(idDiff), 0.005 * static_cast<double>(both)) << what;
            EXPECT_LE(static_cast<double>(depthDiff), 0.005 * static_cast<double>(both)) << what;
            EXPECT_EQ(f.stats.drawn_level, ref.stats.drawn_level) << what;
            EXPECT_EQ(f.stats.rays, ref.stats.rays);
            EXPECT_NEAR(static_cast<double>(f.stats.pixels_covered), static_cast<double>(ref.stats.pixels_covered),
                        0.005 * n)
                << what;
            EXPECT_NEAR(static_cast<double>(f.stats.voxels_drawn), static_cast<double>(ref.stats.voxels_drawn),
                        0.02 * static_cast<double>(ref.stats.voxels_drawn) + 2.0)
                << what;
            if (p == Pipeline::Compute) {
              // Same traversal: the same cells are tested, up to the rays that differ.
              EXPECT_NEAR(static_cast<double>(f.stats.nodes_visited), static_cast<double>(ref.stats.nodes_visited),
                          0.01 * static_cast<double>(ref.stats.nodes_visited))
                  << what;
            }
          }
        }
      }
    }
  }
  std::printf("GL vs CPU: worst PSNR %.2f dB, worst coverage difference %.4f%% of pixels\n", worstPsnr,
              100.0 * worstCov);
}
