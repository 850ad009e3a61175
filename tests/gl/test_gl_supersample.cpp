// Supersampling (runtime/include/svo/runtime/supersample.h) through the OpenGL backend, both
// pipelines: renderSupersampled is the GL render at k times the resolution, box-filtered by
// the same library code as on the CPU, so it equals boxFilterFrame of that render byte for
// byte, and it agrees with the CPU's supersampled image as closely as the plain renders do.
#include "gl_test_util.h"
#include "svo/runtime/image_metrics.h"
#include "svo/runtime/supersample.h"

using namespace svo;
using namespace svo::runtime;
using svo::runtime::gl::Pipeline;

TEST(GlSupersample, BothPipelinesMatchCpuAndTheFilter) {
  SVO_GL_OR_SKIP(gl);
  constexpr std::uint32_t kW = 64, kH = 48;
  CpuRenderer cpu;
  test::GlShape& s = test::glShapes()[2];  // the tilted plate: open edges and a hole
  const Camera cam = test::viewOf(s.obj, kW, kH, {0.3, 0.4, 1.0});
  RenderOptions o;
  o.lambda = 3.4;  // a paper transition: redundant boxes mid-shrink
  for (unsigned k : {2u, 4u}) {
    Frame ref;
    ASSERT_EQ(renderSupersampled(cpu, s.obj, cam, o, k, &ref).message, "");
    Camera big = cam;
    big.width = kW * k;
    big.height = kH * k;
    for (Pipeline p : {Pipeline::Compute, Pipeline::Raster}) {
      gl->setPipeline(p);
      Frame f;
      ASSERT_EQ(renderSupersampled(*gl, s.obj, cam, o, k, &f).message, "") << gl->name() << " k=" << k;
      ASSERT_EQ(f.width, kW);
      ASSERT_EQ(f.height, kH);
      EXPECT_EQ(f.stats.rays, static_cast<std::uint64_t>(kW) * kH * k * k) << gl->name();
      // The same big render, filtered here: the same bytes.
      Frame whole, filtered;
      ASSERT_EQ(gl->render(s.obj, big, o, &whole).message, "");
      ASSERT_EQ(boxFilterFrame(whole, k, 0, &filtered).message, "");
      EXPECT_EQ(f.color, filtered.color) << gl->name() << " k=" << k;
      EXPECT_EQ(f.coverage, filtered.coverage) << gl->name() << " k=" << k;
      EXPECT_EQ(f.ids, filtered.ids) << gl->name() << " k=" << k;
      // Against the CPU: the plain renders' tolerance (test_gl_render.cpp).
      EXPECT_GE(psnrSrgb(ref, f), 40.0) << gl->name() << " k=" << k;
      EXPECT_LE(comparePixels(ref, f, 1).coverage_differ, kW * kH / 200) << gl->name() << " k=" << k;
    }
  }
}
