// What the backend reports about itself: the GPU bytes it allocated (by owner, following the
// upload layout of docs/GL.md), GPU timer queries, and draw() (render without a read-back).
#include "gl_test_util.h"

#include <cstdio>

using namespace svo;
using namespace svo::runtime;
using svo::runtime::gl::GlRenderer;
using svo::runtime::gl::Pipeline;

namespace {

std::uint64_t align16(std::uint64_t v) { return (v + 15) / 16 * 16; }

std::unique_ptr<GlRenderer> freshRenderer(bool timing, std::string* err) {
  gl::GlOptions o;
  o.context = test::testContextOptions(err);
  o.gpu_timing = timing;
  if (!err->empty()) return nullptr;
  Error why;
  std::unique_ptr<GlRenderer> r = GlRenderer::create(o, &why);
  *err = why.message;
  return r;
}

}  // namespace

// allocated() counts every buffer and texture: an upload adds the object's bytes (whose
// attribute part is docs/GL.md's layout: each level's colours and normals 16-byte aligned, 16
// guard bytes per buffer), evict gives them back, and the targets are 24 B per pixel plus the
// 2x2 reduction chain (8 B per texel) down to one pixel.
TEST(GlResources, AllocationsAreAccounted) {
  SVO_GL_OR_SKIP(shared);
  (void)shared;
  std::string err;
  std::unique_ptr<GlRenderer> r = freshRenderer(false, &err);
  ASSERT_NE(r, nullptr) << err;
  const gl::GpuAllocation empty = r->allocated();
  EXPECT_EQ(empty.objects, 0u);
  EXPECT_EQ(empty.targets, 0u);
  EXPECT_GT(empty.fixed, 32768u);  // the sRGB tables alone are 2 x 4097 floats

  const test::GlShape& s = test::glShapes()[0];
  ASSERT_EQ(r->upload(s.obj).message, "");
  std::uint64_t attributes = 32;  // two guards
  for (std::uint32_t l = 0; l < s.obj.levelCount(); ++l)
    attributes += align16(3 * s.obj.level(l).node_count) + align16(2 * s.obj.level(l).node_count);
  const gl::GpuMemory mem = r->memory(s.obj);
  EXPECT_EQ(mem.attributes, attributes);
  EXPECT_EQ(mem.coordinates, 0u);  // the compute pipeline needs none
  EXPECT_EQ(r->allocated().objects, mem.total());

  constexpr std::uint32_t kW = 96, kH = 64;
  Frame f = test::renderWith(*r, s.obj, test::viewOf(s.obj, kW, kH, {0.3, 0.4, 1.0}), 3.5, Transition::Paper);
  std::uint64_t targets = std::uint64_t{kW} * kH * 24, w = kW, h = kH;
  while (w > 1 || h > 1) {
    w = (w + 1) / 2;
    h = (h + 1) / 2;
    targets += w * h * 8;
  }
  const gl::GpuAllocation used = r->allocated();
  EXPECT_EQ(used.targets, targets);
  EXPECT_EQ(used.targets, r->targetBytes());
  EXPECT_GE(used.fixed, empty.fixed);  // plus the distinct-box bitset
  EXPECT_EQ(used.total(), used.objects + used.targets + used.fixed);

  r->setPipeline(Pipeline::Raster);
  f = test::renderWith(*r, s.obj, test::viewOf(s.obj, kW, kH, {0.3, 0.4, 1.0}), 3.5, Transition::Paper);
  std::uint64_t nodes = 0;
  for (std::uint32_t l = 0; l < s.obj.levelCount(); ++l) nodes += s.obj.level(l).node_count;
  EXPECT_GE(r->memory(s.obj).coordinates, 4 * nodes);  // 4 B per node, each level 16-byte aligned
  EXPECT_LE(r->memory(s.obj).coordinates, 4 * nodes + 16 * s.obj.levelCount());
  EXPECT_EQ(r->allocated().objects, r->memory(s.obj).total());

  r->evict(s.obj);
  EXPECT_EQ(r->allocated().objects, 0u);
  EXPECT_EQ(r->allocated().targets, targets);
  // No NVIDIA driver here in CI: the driver's query is then absent, not an error.
  const gl::DriverMemory d = r->driverMemory();
  if (d.available) {
    EXPECT_GT(d.dedicated_bytes, 0u);
    EXPECT_LE(d.current_available_bytes, d.total_available_bytes);
  }
  std::printf("renderer %s: fixed %llu B, targets %llu B at %ux%u, driver memory query %s\n",
              r->contextInfo().renderer.c_str(), static_cast<unsigned long long>(used.fixed),
              static_cast<unsigned long long>(targets), kW, kH, d.available ? "available" : "absent");
}

// With gpu_timing every pass reports a GPU time (>= 0: what a driver's timer measures is not
// asserted; llvmpipe's reads 0 for compute work); without it none does (-1).
TEST(GlResources, TimerQueries) {
  SVO_GL_OR_SKIP(shared);
  std::string err;
  std::unique_ptr<GlRenderer> r = freshRenderer(true, &err);
  ASSERT_NE(r, nullptr) << err;
  const test::GlShape& s = test::glShapes()[1];
  const Camera cam = test::viewOf(s.obj, 64, 48, {0.3, 0.4, 1.0});
  for (Pipeline p : {Pipeline::Compute, Pipeline::Raster}) {
    r->setPipeline(p);
    test::renderWith(*r, s.obj, cam, 3.5, Transition::Paper);
    EXPECT_GE(r->lastGpuTimes().pass_ms, 0.0) << r->name();
    EXPECT_LT(r->lastGpuTimes().eval_ms, 0.0) << r->name();  // no measurement ran
    gl::PatternMeasure pm;
    ASSERT_EQ(r->measureLastFrame(gl::MinDepthMethod::Reduction, 64, &pm).message, "");
    EXPECT_GE(pm.timer_ms, 0.0) << r->name();
    EXPECT_EQ(r->lastGpuTimes().eval_ms, pm.timer_ms);
    EXPECT_GT(pm.wall_ms, 0.0);
    std::uint64_t px = 0;
    bool ok = false;
    ASSERT_EQ(
        r->approximatePatternPixels(cam, glm::vec3(s.obj.bounds().center()), s.obj.cellSize(2), 1u << 20, &px, &ok)
            .message,
        "");
    EXPECT_TRUE(ok);
    EXPECT_GE(r->lastGpuTimes().eval_ms, 0.0);
    EXPECT_LT(r->lastGpuTimes().pass_ms, 0.0);
  }
  // The shared test renderer has timing off.
  test::renderWith(*shared, s.obj, cam, 3.5, Transition::Paper);
  EXPECT_LT(shared->lastGpuTimes().pass_ms, 0.0);
  gl::PatternMeasure pm;
  ASSERT_EQ(shared->measureLastFrame(gl::MinDepthMethod::Atomic, 64, &pm).message, "");
  EXPECT_LT(pm.timer_ms, 0.0);
}

// draw() renders the same frame as render() without reading it back: same statistics, and
// the target it leaves holds the same depth codes and ids.
TEST(GlResources, DrawMatchesRender) {
  SVO_GL_OR_SKIP(gl);
  const test::GlShape& s = test::glShapes()[2];
  const Camera cam = test::viewOf(s.obj, 80, 60, {0.3, 0.4, 1.0});
  RenderOptions o;
  o.lambda = 3.5;
  for (Pipeline p : {Pipeline::Compute, Pipeline::Raster}) {
    gl->setPipeline(p);
    Frame f;
    ASSERT_EQ(gl->render(s.obj, cam, o, &f).message, "");
    gl::DepthIdImage a, b;
    ASSERT_EQ(gl->readDepthIds(&a).message, "");
    FrameStats st;
    ASSERT_EQ(gl->draw(s.obj, cam, o, &st).message, "");
    ASSERT_EQ(gl->readDepthIds(&b).message, "");
    EXPECT_EQ(st.pixels_covered, f.stats.pixels_covered) << gl->name();
    EXPECT_EQ(st.voxels_drawn, f.stats.voxels_drawn) << gl->name();
    EXPECT_EQ(st.nodes_visited, f.stats.nodes_visited) << gl->name();
    EXPECT_GT(st.pixels_covered, 0u);
    EXPECT_GT(st.render_ms, 0.0);
    EXPECT_EQ(a.rg, b.rg) << gl->name();
    for (std::size_t q = 0; q < f.ids.size(); ++q) ASSERT_EQ(f.ids[q], b.rg[2 * q + 1]) << "pixel " << q;
  }
  FrameStats st;
  RenderOptions bad = o;
  bad.lambda = 99;
  EXPECT_NE(gl->draw(s.obj, cam, bad, &st).message, "");
}
