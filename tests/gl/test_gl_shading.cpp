// The lighting in both GL pipelines (headlight, fixed world light, two-sided and one-sided)
// against the CPU tracer, on the open shell whose inside shows through a hole
// (tests/runtime/test_shading.cpp has the CPU's own checks).
#include "gl_test_util.h"
#include "svo/runtime/image_metrics.h"
#include "svo/runtime/shading.h"

#include <cstdio>

using namespace svo;
using namespace svo::runtime;
using svo::runtime::gl::Pipeline;

namespace {

Camera holeView() {
  Camera c;
  c.eye = {0.15, 0.1, 3.2};
  c.target = {0, 0, 0};
  c.fov_deg = 40.0;
  c.width = 96;
  c.height = 96;
  return c;
}

}  // namespace

// For every lighting mode, transition and pipeline the GL image matches the CPU's (the same
// bar as GlRender.PipelinesMatchCpu), and the inner wall seen through the hole is lit when
// two-sided and ambient-only when one-sided, as on the CPU.
TEST(GlShading, OpenShellMatchesCpu) {
  SVO_GL_OR_SKIP(gl);
  const SvoObject obj = test::toObject(test::plainShell(32, 0.3f, 1.0f, {230, 200, 170}), "open shell");
  const Camera cam = holeView();
  CpuRenderer cpu;
  int identical = 0, total = 0;
  for (int mode = 0; mode < 3; ++mode) {
    RenderOptions o;
    if (mode == 1) o.shading.two_sided = false;
    if (mode == 2) {
      o.shading.mode = LightMode::World;
      o.shading.light = glm::vec3(0.2f, 0.6f, -0.4f);  // a fixed light from above and behind
    }
    for (double lambda : {5.0, 4.6, 4.0}) {
      for (Transition t : {Transition::Paper, Transition::Discrete}) {
        o.lambda = lambda;
        o.transition = t;
        Frame ref;
        ASSERT_EQ(cpu.render(obj, cam, o, &ref).message, "");
        // The inner wall's mean brightness: two-sided, it is lit.
        double inner = 0;
        int n = 0;
        for (std::size_t p = 0; p < ref.coverage.size(); ++p)
          if (ref.coverage[p] && ref.depth[p] > 3.65f) inner += ref.color[3 * p + 1], ++n;
        ASSERT_GT(n, 1000);
        inner /= n;
        std::uint8_t ambient[3];
        Shader(o.shading, cameraBasis(cam)).shadeLit(glm::vec3(230, 200, 170) / 255.0f, o.shading.ambient, ambient);
        if (mode == 0) {
          EXPECT_GT(inner, ambient[1] + 50.0);
        } else if (mode == 1) {
          EXPECT_NEAR(inner, ambient[1], 1.0);
        }
        for (Pipeline p : {Pipeline::Compute, Pipeline::Raster}) {
          gl->setPipeline(p);
          Frame f;
          ASSERT_EQ(gl->render(obj, cam, o, &f).message, "");
          const std::string what = "mode " + std::to_string(mode) + " lambda " + std::to_string(lambda) + " " +
                                   transitionName(t) + " " + gl->name();
          const PixelDiff pd = comparePixels(ref, f, 1);
          EXPECT_GE(psnrSrgb(ref, f), 40.0) << what;
          EXPECT_LE(pd.coverage_differ, 96u * 96u / 200u) << what;
          ++total;
          if (pd.pixels_differ == 0 && pd.coverage_differ == 0) ++identical;
        }
      }
    }
  }
  // Identity is reported, not asserted (other drivers may round differently; docs/GL.md).
  std::printf("GL vs CPU, open shell: %d of %d images pixel-identical\n", identical, total);
}
