// The paper's GPU measurements (5.2 and 5.1): the pattern node and its fill rate by the GL
// reduction and by the GL atomic minimum, against the CPU finish of a CPU-rendered buffer; the
// occlusion-query pixel count; the approximate pattern node against a brute-force count.
#include "gl_test_util.h"
#include "svo/runtime/lod.h"

#include <cmath>
#include <cstdio>
#include <limits>

using namespace svo;
using namespace svo::runtime;
using svo::runtime::gl::MinDepth;
using svo::runtime::gl::MinDepthMethod;
using svo::runtime::gl::PatternMeasure;
using svo::runtime::gl::Pipeline;

namespace {

constexpr std::uint32_t kW = 128, kH = 96;

void boundsDepthRange(const SvoObject& obj, const Camera& cam, float* near_depth, float* far_depth) {
  const CameraBasis b = cameraBasis(cam);
  const Bounds bb = obj.bounds();
  float lo = std::numeric_limits<float>::infinity(), hi = -lo;
  for (int k = 0; k < 8; ++k) {
    const glm::vec3 c((k & 1) ? bb.max.x : bb.min.x, (k & 2) ? bb.max.y : bb.min.y, (k & 4) ? bb.max.z : bb.min.z);
    const float z = glm::dot(c - b.eye, b.forward);
    lo = std::min(lo, z);
    hi = std::max(hi, z);
  }
  *near_depth = std::max(lo, 0.0f);
  *far_depth = std::max(hi, *near_depth + 1e-3f);
}

struct CpuPattern {
  MinDepth min;
  std::uint64_t fill = 0;
  std::uint64_t covered = 0;
};
// The CPU finish: quantise the CPU frame's depth with the same code, take the lexicographic
// minimum (depth code, id), count that id's pixels.
CpuPattern cpuPattern(const Frame& f, float near_depth, float far_depth) {
  CpuPattern p;
  const float inv = 1.0f / (far_depth - near_depth);
  for (std::size_t i = 0; i < f.ids.size(); ++i) {
    if (f.ids[i] == 0) continue;
    ++p.covered;
    const std::uint32_t code = gl::depthCode(f.depth[i], near_depth, inv);
    if (!p.min.found || code < p.min.depth || (code == p.min.depth && f.ids[i] < p.min.id)) {
      p.min.found = true;
      p.min.depth = code;
      p.min.id = f.ids[i];
    }
  }
  for (std::uint32_t id : f.ids) p.fill += (p.min.found && id == p.min.id) ? 1 : 0;
  return p;
}

}  // namespace

// Identical pattern node, fill rate within 1% (in practice equal), between the CPU finish, the
// GL reduction and the GL atomic minimum, for both pipelines, several levels and views.
TEST(GlMeasure, PatternNodeAgreesWithCpu) {
  SVO_GL_OR_SKIP(gl);
  CpuRenderer cpu;
  const glm::dvec3 views[] = {{0.3, 0.4, 1.0}, {-0.8, 0.2, 0.5}, {0.1, -0.9, 0.3}};
  int cases = 0;
  for (test::GlShape& s : test::glShapes()) {
    for (const glm::dvec3& dir : views) {
      const Camera cam = test::viewOf(s.obj, kW, kH, dir);
      float nd = 0, fd = 0;
      boundsDepthRange(s.obj, cam, &nd, &fd);
      for (std::uint32_t level : {2u, 3u, 4u, 5u}) {
        RenderOptions o;
        o.lambda = level;
        o.transition = Transition::Discrete;
        o.rounding = Rounding::Floor;
        Frame ref;
        ASSERT_EQ(cpu.render(s.obj, cam, o, &ref).message, "");
        const CpuPattern c = cpuPattern(ref, nd, fd);
        ASSERT_TRUE(c.min.found);
        for (Pipeline p : {Pipeline::Compute, Pipeline::Raster}) {
          gl->setPipeline(p);
          for (MinDepthMethod m : {MinDepthMethod::Reduction, MinDepthMethod::Atomic}) {
            PatternMeasure pm;
            ASSERT_EQ(gl->measurePattern(s.obj, cam, o, nd, fd, m, 64, &pm).message, "");
            const std::string what = std::string(s.name) + " level " + std::to_string(level) + " " + gl->name() +
                                     (m == MinDepthMethod::Atomic ? " atomic" : " reduction");
            ASSERT_TRUE(pm.min.found) << what;
            EXPECT_EQ(pm.min.id, c.min.id) << what;
            EXPECT_EQ(s.obj.nodeIds().level(pm.min.id), level) << what;
            EXPECT_NEAR(static_cast<double>(pm.fill_pixels), static_cast<double>(c.fill), 0.01 * static_cast<double>(c.fill))
                << what;
            EXPECT_EQ(pm.object_pixels, c.covered) << what;
            if (m == MinDepthMethod::Reduction) {
              // 128x96 down to <= 64 pixels: 128x96 -> 64x48 -> 32x24 -> 16x12 -> 8x6 (48).
              EXPECT_EQ(pm.reduction_passes, 4u) << what;
            }
            ++cases;
          }
        }
      }
    }
  }
  EXPECT_EQ(cases, 3 * 3 * 4 * 2 * 2);
}

// The previous frame's target serves the measurement (the paper's reuse): after an ordinary
// render, both methods read the same node from it as a separate pass finds.
TEST(GlMeasure, ReusesPreviousFrame) {
  SVO_GL_OR_SKIP(gl);
  test::GlShape& s = test::glShapes()[0];
  const Camera cam = test::viewOf(s.obj, kW, kH, {0.3, 0.4, 1.0});
  for (Pipeline p : {Pipeline::Compute, Pipeline::Raster}) {
    gl->setPipeline(p);
    RenderOptions o;
    o.lambda = 4;
    o.transition = Transition::Discrete;
    Frame f;
    ASSERT_EQ(gl->render(s.obj, cam, o, &f).message, "");
    // An approximate-node query in between (other camera size) must not disturb the target.
    std::uint64_t px = 0;
    bool ok = false;
    Camera small = cam;
    small.width = 17;
    small.height = 9;
    ASSERT_EQ(gl->approximatePatternPixels(small, s.obj.bounds().center(), 0.1f, 1u << 20, &px, &ok).message, "");
    PatternMeasure a, b;
    ASSERT_EQ(gl->measureLastFrame(MinDepthMethod::Reduction, 3600, &a).message, "");
    ASSERT_EQ(gl->measureLastFrame(MinDepthMethod::Atomic, 3600, &b).message, "");
    ASSERT_TRUE(a.min.found);
    EXPECT_EQ(a.min.id, b.min.id);
    EXPECT_EQ(a.min.depth, b.min.depth);
    EXPECT_EQ(a.fill_pixels, b.fill_pixels);
    EXPECT_EQ(a.object_pixels, f.stats.pixels_covered);
    const CpuPattern c = cpuPattern(f, a.near_depth, a.far_depth);
    EXPECT_EQ(c.min.id, a.min.id);
    EXPECT_EQ(c.fill, a.fill_pixels);
    // The target read back holds the frame's ids and the codes of its depths.
    gl::DepthIdImage img;
    ASSERT_EQ(gl->readDepthIds(&img).message, "");
    ASSERT_EQ(img.rg.size(), 2u * kW * kH);
    const float inv = 1.0f / (img.far_depth - img.near_depth);
    for (std::size_t i = 0; i < f.ids.size(); ++i) {
      ASSERT_EQ(img.rg[2 * i + 1], f.ids[i]) << i;
      const std::uint32_t want = f.ids[i] ? gl::depthCode(f.depth[i], img.near_depth, inv) : gl::kDepthCodeBackground;
      ASSERT_EQ(img.rg[2 * i], want) << i;
    }
  }
}

// An empty view: no node found, no pixels, no error.
TEST(GlMeasure, EmptyViewFindsNothing) {
  SVO_GL_OR_SKIP(gl);
  test::GlShape& s = test::glShapes()[1];
  Camera cam = test::viewOf(s.obj, kW, kH, {0.0, 0.0, 1.0});
  cam.target = cam.eye + glm::dvec3(0.0, 0.0, 1.0);  // looking away from the object
  RenderOptions o;
  o.lambda = 3;
  o.transition = Transition::Discrete;
  for (MinDepthMethod m : {MinDepthMethod::Reduction, MinDepthMethod::Atomic}) {
    PatternMeasure pm;
    ASSERT_EQ(gl->measurePattern(s.obj, cam, o, 0.0f, 10.0f, m, 64, &pm).message, "");
    EXPECT_FALSE(pm.min.found);
    EXPECT_EQ(pm.fill_pixels, 0u);
    EXPECT_EQ(pm.object_pixels, 0u);
  }
  PatternMeasure pm;
  EXPECT_NE(gl->measurePattern(s.obj, cam, o, 1.0f, 1.0f, MinDepthMethod::Atomic, 64, &pm).message, "");
}

// 5.1: one box of a level's cell size at the bounds' centre, counted by an occlusion query
// over a viewport the size of its projection, against casting the CPU's rays at every pixel.
TEST(GlMeasure, ApproximatePatternNodeCountsItsPixels) {
  SVO_GL_OR_SKIP(gl);
  test::GlShape& s = test::glShapes()[0];
  for (const glm::dvec3& dir : {glm::dvec3(0.3, 0.4, 1.0), glm::dvec3(-0.8, 0.2, 0.5)}) {
    const Camera cam = test::viewOf(s.obj, kW, kH, dir);
    const CameraBasis b = cameraBasis(cam);
    const glm::vec3 centre = s.obj.bounds().center();
    for (std::uint32_t level : {1u, 2u, 3u, 4u}) {
      const float cell = s.obj.cellSize(level);
      std::uint64_t px = 0;
      bool ok = false;
      ASSERT_EQ(gl->approximatePatternPixels(cam, centre, cell, 1u << 22, &px, &ok).message, "");
      ASSERT_TRUE(ok);
      // Brute force over a generous pixel range (the box may extend past the image).
      const glm::vec3 lo = centre - glm::vec3(0.5f * cell), hi = centre + glm::vec3(0.5f * cell);
      std::uint64_t want = 0;
      for (int y = -int(kH); y < 2 * int(kH); ++y)
        for (int x = -int(kW); x < 2 * int(kW); ++x) {
          const float sx = ((static_cast<float>(x) + 0.5f) / static_cast<float>(kW) * 2.0f - 1.0f) * b.tan_half_fov_y * b.aspect;
          const float sy = (1.0f - (static_cast<float>(y) + 0.5f) / static_cast<float>(kH) * 2.0f) * b.tan_half_fov_y;
          const glm::vec3 d = b.forward + sx * b.right + sy * b.up;
          float te = -3e38f, tx = 3e38f;
          for (int a = 0; a < 3; ++a) {
            float da = d[a];
            if (std::fabs(da) < 1e-20f) da = 1e-20f;
            const float inv = 1.0f / da;
            const float p0 = (lo[a] - b.eye[a]) * inv, p1 = (hi[a] - b.eye[a]) * inv;
            te = std::max(te, std::min(p0, p1));
            tx = std::min(tx, std::max(p0, p1));
          }
          if (te < tx && tx > 0.0f) ++want;
        }
      ASSERT_GT(want, 0u);
      EXPECT_NEAR(static_cast<double>(px), static_cast<double>(want), 0.01 * static_cast<double>(want) + 1.0)
          << "level " << level;
      std::printf("approximate node level %u: GL %llu px, CPU %llu px\n", level, static_cast<unsigned long long>(px),
                  static_cast<unsigned long long>(want));
    }
  }
  // A box around the eye is degenerate, not an error.
  const Camera cam = test::viewOf(s.obj, kW, kH, {0.0, 0.0, 1.0});
  std::uint64_t px = 7;
  bool ok = true;
  ASSERT_EQ(gl->approximatePatternPixels(cam, glm::vec3(cam.eye), 1.0f, 1u << 22, &px, &ok).message, "");
  EXPECT_FALSE(ok);
  EXPECT_EQ(px, 0u);
}

// The LOD controller (lod.h) runs on the GL renderer: with fill-accurate its depth/id passes
// are GL renders, and along a dolly it returns the same lambda as on the CPU renderer. The
// pattern node the GPU finds equals the one lod.h's CPU reduction and atomic paths find in the
// same frame's buffers.
TEST(GlMeasure, LodControllerRunsOnGl) {
  SVO_GL_OR_SKIP(gl);
  test::GlShape& s = test::glShapes()[0];
  CpuRenderer cpu;
  for (Pipeline p : {Pipeline::Compute, Pipeline::Raster}) {
    gl->setPipeline(p);
    LodParams params;
    params.policy = LodPolicy::FillAccurate;
    LodController onCpu(s.obj, params, &cpu), onGl(s.obj, params, gl);
    ASSERT_EQ(onGl.error(), "");
    const Camera base = test::viewOf(s.obj, kW, kH, {0.3, 0.4, 1.0});
    for (int k = 0; k < 8; ++k) {
      Camera cam = base;
      cam.eye = cam.target + (base.eye - base.target) * std::pow(0.8, k);
      double a = -1, b = -1;
      LodStats sa, sb;
      ASSERT_EQ(onCpu.evaluate(cam, nullptr, &a, &sa).message, "");
      ASSERT_EQ(onGl.evaluate(cam, nullptr, &b, &sb).message, "");
      EXPECT_DOUBLE_EQ(a, b) << "frame " << k << " " << gl->name();
      EXPECT_EQ(sa.pattern_node, sb.pattern_node) << "frame " << k << " " << gl->name();

      float nd = 0, fd = 0;
      onGl.boundsDepthRange(cam, &nd, &fd);
      RenderOptions o;
      o.lambda = std::floor(b);
      o.transition = Transition::Discrete;
      o.rounding = Rounding::Floor;
      PatternMeasure pm;
      ASSERT_EQ(gl->measurePattern(s.obj, cam, o, nd, fd, MinDepthMethod::Atomic, 3600, &pm).message, "");
      Frame f;
      ASSERT_EQ(gl->render(s.obj, cam, o, &f).message, "");
      DepthIdBuffer buf;
      ASSERT_EQ(packDepthIds(f, nd, fd, &buf).message, "");
      const MinDepthPixel r = minDepthReduction(buf, 3600), at = minDepthAtomic(buf);
      ASSERT_TRUE(r.found);
      EXPECT_EQ(r.id, pm.min.id) << "frame " << k << " " << gl->name();
      EXPECT_EQ(at.id, pm.min.id) << "frame " << k << " " << gl->name();
    }
  }
}

// With a GlFillSource the controller's fill-accurate passes stay on the GPU (measurePattern and
// an id-range count; no image read back) and give the CPU renderer's lambdas, pattern nodes and
// fill rates along a dolly: both pipelines, both estimators, both minimum methods.
TEST(GlMeasure, LodControllerOnGpuMeasurements) {
  SVO_GL_OR_SKIP(gl);
  test::GlShape& s = test::glShapes()[0];
  CpuRenderer cpu;
  gl::GlFillSource source(*gl, s.obj);
  for (Pipeline p : {Pipeline::Compute, Pipeline::Raster}) {
    gl->setPipeline(p);
    for (FillEstimator est : {FillEstimator::ParentQuarter, FillEstimator::Node}) {
      for (bool reduction : {false, true}) {
        LodParams params;
        params.policy = LodPolicy::FillAccurate;
        params.estimator = est;
        params.use_reduction = reduction;
        LodController onCpu(s.obj, params, &cpu), onGpu(s.obj, params, gl);
        onGpu.setFillSource(&source);
        const Camera base = test::viewOf(s.obj, kW, kH, {0.3, 0.4, 1.0});
        int measured = 0;
        std::uint32_t lo = 99, hi = 0;
        for (int k = 0; k < 8; ++k) {
          Camera cam = base;
          cam.eye = cam.target + (base.eye - base.target) * (8.0 * std::pow(0.7, k));
          double a = -1, b = -1;
          LodStats sa, sb;
          ASSERT_EQ(onCpu.evaluate(cam, nullptr, &a, &sa).message, "");
          ASSERT_EQ(onGpu.evaluate(cam, nullptr, &b, &sb).message, "");
          const std::string where = std::string(gl->name()) + (est == FillEstimator::Node ? " node" : " quarter") +
                                    (reduction ? " reduction" : " atomic") + " frame " + std::to_string(k);
          EXPECT_DOUBLE_EQ(a, b) << where;
          EXPECT_EQ(sa.pattern_node, sb.pattern_node) << where;
          EXPECT_DOUBLE_EQ(sa.fill_rate, sb.fill_rate) << where;
          EXPECT_EQ(sa.passes, sb.passes) << where;
          if (sb.passes > 0) {
            EXPECT_NE(sb.flags & kLodSeparatePass, 0u) << where;
          }
          if (sb.fill_rate > 0.0 && (sb.flags & kLodFallback) == 0) ++measured;
          lo = std::min(lo, sb.level);
          hi = std::max(hi, sb.level);
        }
        EXPECT_EQ(measured, 8) << "every frame measured on the GPU";
        // With the Node estimator a seen node has >= 1 px = min_rate: the finest level is kept.
        if (est == FillEstimator::ParentQuarter) {
          EXPECT_GT(hi, lo) << "the dolly crosses levels";
        }
      }
    }
  }
  // The id-range count itself: a node's range is its own pixel count.
  gl->setPipeline(Pipeline::Compute);
  const Camera cam = test::viewOf(s.obj, kW, kH, {0.3, 0.4, 1.0});
  RenderOptions o;
  o.lambda = 3;
  o.transition = Transition::Discrete;
  o.rounding = Rounding::Floor;
  PatternMeasure pm;
  ASSERT_EQ(gl->measurePattern(s.obj, cam, o, 0.0f, 8.0f, MinDepthMethod::Reduction, 64, &pm).message, "");
  ASSERT_TRUE(pm.min.found);
  std::uint64_t px = 0;
  ASSERT_EQ(gl->countLastFrameIds(pm.min.id, pm.min.id, &px).message, "");
  EXPECT_EQ(px, pm.fill_pixels);
  ASSERT_EQ(gl->countLastFrameIds(1, 0xFFFFFFFFu, &px).message, "");
  EXPECT_EQ(px, pm.object_pixels);
}
