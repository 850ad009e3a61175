// Transition::CrossFade for scenes (scene.h, renderSceneCrossFade): one instance is the
// single-object cross-fade with the camera moved by the inverse transform; every instance
// fades by its own weight; w = 0 is the discrete render; over the application's targets each
// pass composites over the original pixels; a lambda sweep has no pop.
#include "shapes.h"
#include "svo/runtime/cpu_renderer.h"
#include "svo/runtime/image_metrics.h"
#include "svo/runtime/scene.h"

#include <glm/vec3.hpp>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <memory>

using namespace svo;
using namespace svo::runtime;

namespace {

std::shared_ptr<const SvoObject> sphere() {
  static std::shared_ptr<const SvoObject> obj =
      std::make_shared<const SvoObject>(test::toObject(test::sphereShell(64), "sphere"));
  return obj;
}

// Exact floats throughout, so that a power-of-two translation of the camera is exact.
Camera nearCamera() {
  Camera c;
  c.eye = {1.5, 1.25, 3.0};
  c.target = {0.0, 0.0, 0.0};
  c.up = {0.0, 1.0, 0.0};
  c.fov_deg = 40.0;
  c.width = 96;
  c.height = 72;
  return c;
}
// Far enough back that spheres at x = -2 and x = +2 stay apart in the image at every level.
Camera wideCamera() {
  Camera c = nearCamera();
  c.eye = {0.0, 0.5, 8.0};
  c.width = 128;
  c.height = 64;
  return c;
}

RenderOptions options(double lambda, Transition t) {
  RenderOptions o;
  o.lambda = lambda;
  o.transition = t;
  o.background[0] = 10;
  o.background[1] = 20;
  o.background[2] = 30;
  return o;
}

struct SceneFrame {
  Frame frame;
  SceneStats stats;
};
SceneFrame renderScene(const Scene& scene, const Camera& cam, const RenderOptions& o, std::vector<double> lambdas = {}) {
  auto r = makeCpuSceneRenderer();
  SceneRenderOptions so;
  so.base = o;
  so.lambdas = std::move(lambdas);
  SceneFrame out;
  const Error e = renderSceneToFrame(*r, scene, cameraBasis(cam), so, &out.frame, &out.stats);
  EXPECT_FALSE(e) << e.message;
  return out;
}

// The single-object cross-fade (renderer.h) with the camera moved by the inverse of `toWorld`.
Frame objectCrossFade(const Camera& world, const Transform& toWorld, double lambda) {
  const Transform inv = toWorld.inverse();
  Camera c = world;
  const glm::vec3 e = inv.point(glm::vec3(world.eye)), t = inv.point(glm::vec3(world.target));
  const glm::vec3 u = inv.vector(glm::vec3(world.up));
  c.eye = glm::dvec3(e);
  c.target = glm::dvec3(t);
  c.up = glm::dvec3(u);
  CpuRenderer r;
  Frame f;
  const Error err = r.render(*sphere(), c, options(lambda, Transition::CrossFade), &f);
  EXPECT_FALSE(err) << err.message;
  return f;
}

// Pixel p of `got` against `want`: same coverage, node id and depth, colour within 1 (the
// light is turned the other way round for a transformed instance).
void expectPixel(const Frame& got, const Frame& want, std::size_t p, std::size_t* colourOff) {
  ASSERT_EQ(got.coverage[p], want.coverage[p]) << p;
  ASSERT_EQ(got.ids[p], want.ids[p]) << p;
  ASSERT_EQ(got.depth[p], want.depth[p]) << p;
  for (int c = 0; c < 3; ++c) {
    const int d = std::abs(int(got.color[3 * p + c]) - int(want.color[3 * p + c]));
    ASSERT_LE(d, 1) << p;
    *colourOff += d != 0;
  }
}

}  // namespace

// One instance: an identity instance is renderCrossFade bit for bit (colour, depth, ids,
// coverage, voxels); a rigid transform exact in float (a quarter turn and a power-of-two
// translation) is renderCrossFade with the camera moved by T^-1.
TEST(SceneCrossFade, OneInstanceIsTheObjectCrossFadeWithTheCameraMovedByTheInverse) {
  const Transform rigid = Transform::translation(4, -2, 8) * Transform::rotation(90, 0, 1, 0);
  for (const Transform& t : {Transform::identity(), rigid}) {
    Scene s;
    ObjectHandle o;
    ASSERT_FALSE(s.addObject(sphere(), &o));
    ASSERT_FALSE(s.addInstance(o, t, 5, nullptr));
    Camera world = nearCamera();
    world.eye = glm::dvec3(t.point(glm::vec3(world.eye)));
    world.target = glm::dvec3(t.point(glm::vec3(world.target)));
    world.up = glm::dvec3(t.vector(glm::vec3(world.up)));
    for (double lambda : {3.0, 3.25, 3.75, 4.5}) {
      SCOPED_TRACE((t.isIdentity() ? "identity, lambda " : "rigid, lambda ") + std::to_string(lambda));
      const Frame ref = objectCrossFade(world, t, lambda);
      const SceneFrame sf = renderScene(s, world, options(lambda, Transition::CrossFade));
      if (t.isIdentity()) {
        EXPECT_EQ(sf.frame.color, ref.color);
        EXPECT_EQ(sf.frame.depth, ref.depth);
        EXPECT_EQ(sf.frame.ids, ref.ids);
        EXPECT_EQ(sf.frame.coverage, ref.coverage);
      } else {
        std::size_t off = 0;
        for (std::size_t p = 0; p < ref.coverage.size(); ++p) expectPixel(sf.frame, ref, p, &off);
        EXPECT_LE(off, ref.color.size() / 200);
      }
      for (std::size_t p = 0; p < ref.coverage.size(); ++p) ASSERT_EQ(sf.frame.instance_ids[p], ref.coverage[p] ? 5u : 0u);
      EXPECT_EQ(sf.frame.stats.voxels_drawn, ref.stats.voxels_drawn);
      EXPECT_EQ(sf.frame.stats.pixels_covered, ref.stats.pixels_covered);
      EXPECT_EQ(sf.frame.stats.rays, ref.stats.rays);
      EXPECT_EQ(sf.frame.stats.weight, ref.stats.weight);
      EXPECT_EQ(sf.frame.stats.drawn_level, ref.stats.drawn_level);
      ASSERT_EQ(sf.stats.instances.size(), 1u);
      const InstanceStats& is = sf.stats.instances[0];
      EXPECT_EQ(is.lambda, lambda);
      EXPECT_FLOAT_EQ(static_cast<float>(is.weight), static_cast<float>(lambda - std::floor(lambda)));
      EXPECT_EQ(is.voxels_drawn, ref.stats.voxels_drawn);
      EXPECT_EQ(is.pixels_covered, ref.stats.pixels_covered);
    }
  }
}

// Two instances apart at different lambdas (one at an integer, so w = 0): every pixel of
// instance h is instance h's own single-object cross-fade, the w = 0 one's are the discrete
// render, and the statistics carry each instance's lambda and weight.
TEST(SceneCrossFade, EachInstanceFadesByItsOwnWeight) {
  const Transform ta = Transform::translation(-2, 0, 0), tb = Transform::translation(2, 0, 0) * Transform::rotation(90, 0, 1, 0);
  Scene s;
  ObjectHandle o;
  ASSERT_FALSE(s.addObject(sphere(), &o));
  ASSERT_FALSE(s.addInstance(o, ta, 21, nullptr));
  ASSERT_FALSE(s.addInstance(o, tb, 22, nullptr));
  const Camera cam = wideCamera();
  for (const std::vector<double>& lambdas : std::vector<std::vector<double>>{{3.25, 4.7}, {4.0, 3.5}, {2.6, 2.6}}) {
    SCOPED_TRACE("lambdas " + std::to_string(lambdas[0]) + ", " + std::to_string(lambdas[1]));
    const SceneFrame sf = renderScene(s, cam, options(0.0, Transition::CrossFade), lambdas);
    const Frame ra = objectCrossFade(cam, ta, lambdas[0]), rb = objectCrossFade(cam, tb, lambdas[1]);
    std::size_t off = 0, pa = 0, pb = 0;
    for (std::size_t p = 0; p < sf.frame.coverage.size(); ++p) {
      ASSERT_FALSE(ra.coverage[p] && rb.coverage[p]) << "the instances overlap at " << p;
      const Frame& ref = rb.coverage[p] ? rb : ra;
      expectPixel(sf.frame, ref, p, &off);
      ASSERT_EQ(sf.frame.instance_ids[p], ra.coverage[p] ? 21u : rb.coverage[p] ? 22u : 0u);
      pa += ra.coverage[p];
      pb += rb.coverage[p];
    }
    EXPECT_LE(off, sf.frame.color.size() / 200);
    EXPECT_GT(pa, 300u);
    EXPECT_GT(pb, 300u);
    ASSERT_EQ(sf.stats.instances.size(), 2u);
    const InstanceStats& a = sf.stats.instances[0];
    const InstanceStats& b = sf.stats.instances[1];
    EXPECT_EQ(a.lambda, lambdas[0]);
    EXPECT_EQ(b.lambda, lambdas[1]);
    EXPECT_FLOAT_EQ(static_cast<float>(a.weight), static_cast<float>(lambdas[0] - std::floor(lambdas[0])));
    EXPECT_FLOAT_EQ(static_cast<float>(b.weight), static_cast<float>(lambdas[1] - std::floor(lambdas[1])));
    EXPECT_EQ(a.pixels_covered, pa);
    EXPECT_EQ(b.pixels_covered, pb);
    EXPECT_EQ(a.voxels_drawn, ra.stats.voxels_drawn);
    EXPECT_EQ(b.voxels_drawn, rb.stats.voxels_drawn);
    EXPECT_EQ(sf.frame.stats.voxels_drawn, ra.stats.voxels_drawn + rb.stats.voxels_drawn);
    EXPECT_EQ(sf.frame.stats.pixels_covered, pa + pb);
    if (lambdas[0] == 4.0) {
      // w = 0: instance 21's pixels are the discrete level 4 render's.
      const SceneFrame d = renderScene(s, cam, options(0.0, Transition::Discrete), {4.0, 3.0});
      for (std::size_t p = 0; p < d.frame.coverage.size(); ++p) {
        if (!ra.coverage[p]) continue;
        for (int c = 0; c < 3; ++c) ASSERT_EQ(sf.frame.color[3 * p + c], d.frame.color[3 * p + c]) << p;
        ASSERT_EQ(sf.frame.ids[p], d.frame.ids[p]) << p;
      }
      EXPECT_EQ(a.weight, 0.0);
      EXPECT_EQ(a.drawn_level, 4u);
      EXPECT_EQ(b.drawn_level, 4u);
    }
  }
}

// Every weight 0 (integer lambdas, and the finest level): the discrete render, byte for byte.
TEST(SceneCrossFade, WeightZeroIsTheDiscreteRender) {
  Scene s;
  ObjectHandle o;
  ASSERT_FALSE(s.addObject(sphere(), &o));
  ASSERT_FALSE(s.addInstance(o, Transform::translation(-2, 0, 0), 1, nullptr));
  ASSERT_FALSE(s.addInstance(o, Transform::translation(2, 0, 0), 2, nullptr));
  const Camera cam = wideCamera();
  const double finest = sphere()->finestLevel();
  for (const std::vector<double>& lambdas : std::vector<std::vector<double>>{{3.0, 5.0}, {finest, 2.0}}) {
    const SceneFrame c = renderScene(s, cam, options(0.0, Transition::CrossFade), lambdas);
    RenderOptions d = options(0.0, Transition::Discrete);
    d.rounding = Rounding::Floor;
    const SceneFrame r = renderScene(s, cam, d, lambdas);
    EXPECT_EQ(c.frame.color, r.frame.color);
    EXPECT_EQ(c.frame.depth, r.frame.depth);
    EXPECT_EQ(c.frame.ids, r.frame.ids);
    EXPECT_EQ(c.frame.instance_ids, r.frame.instance_ids);
    EXPECT_EQ(c.frame.coverage, r.frame.coverage);
    EXPECT_EQ(c.frame.stats.voxels_drawn, r.frame.stats.voxels_drawn);
    for (const InstanceStats& is : c.stats.instances) EXPECT_EQ(is.weight, 0.0);
  }
}

// Over the application's targets (pre-filled colour and a depth wall through the sphere,
// padded strides, an offset viewport and a scissor; linear and window depth): the result is the
// blend of two plain discrete renders, each drawn over its own copy of the original targets,
// by the rule of scene.h; nothing outside viewport ∩ scissor changes; without depth_write the
// depth stays as it was.
TEST(SceneCrossFade, CompositesEachPassOverTheOriginalTargets) {
  Scene s;
  ObjectHandle o;
  ASSERT_FALSE(s.addObject(sphere(), &o));
  ASSERT_FALSE(s.addInstance(o, Transform{}, 3, nullptr));
  Camera cam = nearCamera();
  cam.near_depth = 0.5;
  cam.far_depth = 50.0;
  const CameraBasis view = cameraBasis(cam);
  const std::uint32_t TW = 120, TH = 90;
  const std::size_t cstride = 4 * TW + 8, stride = TW + 3;
  const Rect viewport{10, 7, 96, 72}, scissor{20, 0, 70, 90};
  const double lambda = 3.375;
  const float w = 0.375f;
  for (DepthMode mode : {DepthMode::Linear, DepthMode::Window}) {
    for (bool write : {true, false}) {
      SCOPED_TRACE(std::string(mode == DepthMode::Linear ? "linear" : "window") + (write ? "" : ", no depth write"));
      // The wall hides the sphere's left part; the sphere hides the wall's right part.
      auto wall = [&](std::uint32_t x) { return 2.6f + 1.4f * float(x) / float(TW); };
      std::vector<std::uint8_t> color0(cstride * TH), cover0(stride * TH, 0);
      std::vector<float> depth0(stride * TH);
      std::vector<std::uint32_t> inst0(stride * TH, 99), hand0(stride * TH, 77);
      for (std::size_t i = 0; i < color0.size(); ++i) color0[i] = static_cast<std::uint8_t>(i * 31 + 7);
      for (std::uint32_t y = 0; y < TH; ++y)
        for (std::uint32_t x = 0; x < stride; ++x)
          depth0[y * stride + x] = mode == DepthMode::Linear ? wall(x) : windowDepth(view, wall(x), ClipDepth::NegativeOneToOne);
      struct Buffers {
        std::vector<std::uint8_t> color, cover;
        std::vector<float> depth;
        std::vector<std::uint32_t> inst, hand;
      };
      auto targetsOf = [&](Buffers* b) {
        RenderTargets t;
        t.width = TW;
        t.height = TH;
        t.color = b->color.data();
        t.color_stride = cstride;
        t.color_format = ColorFormat::RGBA8;
        t.depth = b->depth.data();
        t.depth_stride = stride;
        t.depth_mode = mode;
        t.depth_write = write;
        t.instance_ids = b->inst.data();
        t.instance_id_stride = stride;
        t.coverage = b->cover.data();
        t.coverage_stride = stride;
        t.instance_handles = b->hand.data();
        t.instance_handle_stride = stride;
        t.viewport = viewport;
        t.scissor = scissor;
        return t;
      };
      const Buffers orig{color0, cover0, depth0, inst0, hand0};
      Buffers fade = orig, A = orig, B = orig;
      auto r = makeCpuSceneRenderer();
      SceneRenderOptions so;
      so.base = options(lambda, Transition::CrossFade);
      SceneStats st;
      ASSERT_FALSE(r->renderScene(s, view, so, targetsOf(&fade), &st));
      so.base = options(3.0, Transition::Discrete);
      RenderTargets ta = targetsOf(&A), tb = targetsOf(&B);
      ta.depth_write = tb.depth_write = true;
      ASSERT_FALSE(r->renderScene(s, view, so, ta, nullptr));
      so.base.lambda = 4.0;
      ASSERT_FALSE(r->renderScene(s, view, so, tb, nullptr));
      std::size_t both = 0, onlyOne = 0;
      for (std::uint32_t y = 0; y < TH; ++y) {
        for (std::uint32_t x = 0; x < TW; ++x) {
          const std::size_t i = y * stride + x;
          const std::uint8_t* c = &fade.color[y * cstride + 4 * x];
          const std::uint8_t* c0 = &orig.color[y * cstride + 4 * x];
          const bool inside = x >= 20 && x < 90 && y >= 7 && y < 79;
          const bool ca = A.cover[i] != 0, cb = B.cover[i] != 0;
          if (!inside || (!ca && !cb)) {
            for (int k = 0; k < 4; ++k) ASSERT_EQ(c[k], c0[k]) << x << "," << y;
            ASSERT_EQ(fade.depth[i], orig.depth[i]);
            ASSERT_EQ(fade.inst[i], 99u);
            ASSERT_EQ(fade.hand[i], 77u);
            ASSERT_EQ(fade.cover[i], 0);
            continue;
          }
          both += ca && cb;
          onlyOne += ca != cb;
          for (int k = 0; k < 3; ++k) {
            const float a = A.color[y * cstride + 4 * x + k], b = B.color[y * cstride + 4 * x + k];
            ASSERT_EQ(c[k], static_cast<std::uint8_t>(std::lround((1.0f - w) * a + w * b))) << x << "," << y;
          }
          ASSERT_EQ(c[3], 255);
          const float nearer = !ca ? B.depth[i] : !cb ? A.depth[i] : std::min(A.depth[i], B.depth[i]);
          ASSERT_EQ(fade.depth[i], write ? nearer : orig.depth[i]);
          ASSERT_EQ(fade.inst[i], 3u);
          ASSERT_EQ(fade.hand[i], 0u);
          ASSERT_EQ(fade.cover[i], 1);
        }
      }
      // Padding never written.
      for (std::uint32_t y = 0; y < TH; ++y)
        for (std::size_t k = 4 * TW; k < cstride; ++k) ASSERT_EQ(fade.color[y * cstride + k], orig.color[y * cstride + k]);
      EXPECT_GT(both, 300u);
      EXPECT_GT(onlyOne, 20u);  // the levels' silhouettes differ: fading into the application's colour
      EXPECT_EQ(st.total.pixels_covered, both + onlyOne);
    }
  }
}

// Two instances overlapping in the image at different weights, into cleared targets: each pixel
// blends the two discrete passes with the weight of the instance whose hit is nearer, and takes
// ids from the dominant pass of that weight (scene.h); pixels where the passes show different
// instances exist, so the rule is exercised.
TEST(SceneCrossFade, OverlappingInstancesTakeTheNearerHitsWeight) {
  Scene s;
  ObjectHandle o;
  ASSERT_FALSE(s.addObject(sphere(), &o));
  ASSERT_FALSE(s.addInstance(o, Transform{}, 31, nullptr));
  ASSERT_FALSE(s.addInstance(o, Transform::translation(-1, 0.5f, -2), 32, nullptr));
  const Camera cam = nearCamera();
  const CameraBasis view = cameraBasis(cam);
  const std::uint32_t W = cam.width, H = cam.height;
  const std::size_t n = static_cast<std::size_t>(W) * H;
  const float weights[2] = {0.375f, 0.625f};
  struct Buffers {
    std::vector<std::uint8_t> color, cover;
    std::vector<float> depth;
    std::vector<std::uint32_t> inst, node, hand;
    RenderTargets targets(std::uint32_t w, std::uint32_t h) {
      const std::size_t k = static_cast<std::size_t>(w) * h;
      color.assign(3 * k, 0);
      cover.assign(k, 0);
      depth.assign(k, 0.0f);
      inst.assign(k, 0);
      node.assign(k, 0);
      hand.assign(k, 0);
      RenderTargets t;
      t.width = w;
      t.height = h;
      t.color = color.data();
      t.color_stride = 3 * w;
      t.depth = depth.data();
      t.depth_stride = w;
      t.instance_ids = inst.data();
      t.instance_id_stride = w;
      t.node_ids = node.data();
      t.node_id_stride = w;
      t.coverage = cover.data();
      t.coverage_stride = w;
      t.instance_handles = hand.data();
      t.instance_handle_stride = w;
      t.clear = true;
      return t;
    }
  };
  Buffers fade, A, B;
  auto r = makeCpuSceneRenderer();
  SceneRenderOptions so;
  so.base = options(0.0, Transition::CrossFade);
  so.lambdas = {3.375, 4.625};
  SceneStats st;
  ASSERT_FALSE(r->renderScene(s, view, so, fade.targets(W, H), &st));
  so.base = options(0.0, Transition::Discrete);
  so.base.rounding = Rounding::Floor;
  so.lambdas = {3.0, 4.0};
  ASSERT_FALSE(r->renderScene(s, view, so, A.targets(W, H), nullptr));
  so.lambdas = {4.0, 5.0};
  ASSERT_FALSE(r->renderScene(s, view, so, B.targets(W, H), nullptr));
  std::size_t mixed = 0, drawn[2] = {0, 0};
  std::uint64_t pixels[2] = {0, 0};
  for (std::size_t p = 0; p < n; ++p) {
    const bool ca = A.cover[p] != 0, cb = B.cover[p] != 0;
    if (!ca && !cb) {
      ASSERT_EQ(fade.cover[p], 0);
      ASSERT_EQ(fade.hand[p], kInvalidHandle);
      for (int c = 0; c < 3; ++c) ASSERT_EQ(fade.color[3 * p + c], options(0, Transition::Paper).background[c]);
      continue;
    }
    const bool bNear = !ca || (cb && B.depth[p] < A.depth[p]);
    const std::uint32_t h = bNear ? B.hand[p] : A.hand[p];
    ASSERT_LT(h, 2u);
    const float w = weights[h];
    const Buffers& dom = w >= 0.5f ? (cb ? B : A) : (ca ? A : B);
    for (int c = 0; c < 3; ++c)
      ASSERT_EQ(fade.color[3 * p + c],
                static_cast<std::uint8_t>(std::lround((1.0f - w) * A.color[3 * p + c] + w * B.color[3 * p + c])))
          << p;
    ASSERT_EQ(fade.depth[p], bNear ? B.depth[p] : A.depth[p]);
    ASSERT_EQ(fade.inst[p], dom.inst[p]);
    ASSERT_EQ(fade.node[p], dom.node[p]);
    ASSERT_EQ(fade.hand[p], dom.hand[p]);
    ASSERT_EQ(fade.cover[p], 1);
    mixed += ca && cb && A.hand[p] != B.hand[p];
    ++drawn[h];
    ++pixels[h];
  }
  std::printf("overlap: %zu pixels of instance 0, %zu of instance 1, %zu where the passes show different instances\n",
              drawn[0], drawn[1], mixed);
  EXPECT_GT(drawn[0], 500u);
  EXPECT_GT(drawn[1], 100u);
  EXPECT_GT(mixed, 0u);
  ASSERT_EQ(st.instances.size(), 2u);
  EXPECT_EQ(st.instances[0].pixels_covered, pixels[0]);
  EXPECT_EQ(st.instances[1].pixels_covered, pixels[1]);
  EXPECT_EQ(st.total.pixels_covered, pixels[0] + pixels[1]);
}

// A 16-step lambda sweep across one level of a scene with two instances apart, the second half
// a level ahead (it crosses a whole level mid-sweep): the cross-fade changes the image evenly
// (continuity ratio C, MEASURE.md), discrete pops.
TEST(SceneCrossFade, LambdaSweepHasNoPop) {
  Scene s;
  ObjectHandle o;
  ASSERT_FALSE(s.addObject(sphere(), &o));
  ASSERT_FALSE(s.addInstance(o, Transform::translation(-2, 0, 0), 1, nullptr));
  ASSERT_FALSE(s.addInstance(o, Transform::translation(2, 0, 0) * Transform::rotation(90, 0, 1, 0), 2, nullptr));
  const Camera cam = wideCamera();
  auto sweepC = [&](Transition t) {
    std::vector<double> steps;
    auto at = [&](int k) {
      const double l = 3.0 + std::min(k, 15) / 16.0 + (k == 16 ? 0.999 / 16.0 : 0.0);
      return renderScene(s, cam, options(0.0, t), {l, l + 0.5}).frame;
    };
    Frame prev = at(0);
    for (int k = 1; k <= 16; ++k) {
      Frame cur = at(k);
      steps.push_back(meanAbsDiff(prev, cur));
      prev = std::move(cur);
    }
    return continuityRatio(steps);
  };
  const double cf = sweepC(Transition::CrossFade);
  std::printf("scene sweep C: cross-fade %.3f\n", cf);
  EXPECT_LT(cf, 1.3);
  EXPECT_GE(cf, 1.0);
  EXPECT_GT(sweepC(Transition::Discrete), 5.0);
  // The same sweep with the instances overlapping in the image (OverlappingInstancesTakeThe-
  // NearerHitsWeight's pair), the front one half a level ahead: it fades 3 -> 4 over the first
  // eight steps and 4 -> 5 over the last eight, whose images differ less (steps about 0.0042
  // against 0.0019), so C over all 16 is the ratio of the two rates, not a pop. Per half, C
  // bounds the step where the front instance crosses level 4 (the last of the first half),
  // where silhouette pixels over the other instance switch to its weight (scene.h).
  Scene o2;
  ASSERT_FALSE(o2.addObject(sphere(), &o));
  ASSERT_FALSE(o2.addInstance(o, Transform{}, 1, nullptr));
  ASSERT_FALSE(o2.addInstance(o, Transform::translation(-1, 0.5f, -2), 2, nullptr));
  std::vector<double> steps;
  auto at = [&](int k) {
    const double l = 3.0 + std::min(k, 15) / 16.0 + (k == 16 ? 0.999 / 16.0 : 0.0);
    return renderScene(o2, nearCamera(), options(0.0, Transition::CrossFade), {l + 0.5, l}).frame;
  };
  Frame prev = at(0);
  for (int k = 1; k <= 16; ++k) {
    Frame cur = at(k);
    steps.push_back(meanAbsDiff(prev, cur));
    prev = std::move(cur);
  }
  const double c1 = continuityRatio(std::vector<double>(steps.begin(), steps.begin() + 8));
  const double c2 = continuityRatio(std::vector<double>(steps.begin() + 8, steps.end()));
  std::printf("scene sweep, overlapping instances: C %.3f over all, %.3f and %.3f per half\n", continuityRatio(steps),
              c1, c2);
  EXPECT_LT(c1, 1.35);
  EXPECT_LT(c2, 1.35);
}

// Refusals write nothing: node-granular LOD, a bad lambda list.
TEST(SceneCrossFade, RefusalsWriteNothing) {
  Scene s;
  ObjectHandle o;
  ASSERT_FALSE(s.addObject(sphere(), &o));
  ASSERT_FALSE(s.addInstance(o, Transform{}, 3, nullptr));
  const CameraBasis view = cameraBasis(nearCamera());
  std::vector<std::uint8_t> color(3 * 96 * 72, 42);
  RenderTargets t;
  t.width = 96;
  t.height = 72;
  t.color = color.data();
  t.color_stride = 3 * 96;
  t.clear = true;
  auto r = makeCpuSceneRenderer();
  SceneRenderOptions so;
  so.base = options(3.5, Transition::CrossFade);
  so.node_lods.resize(1);
  so.node_lods[0].enabled = true;
  so.node_lods[0].a = 5.0;
  Error e = r->renderScene(s, view, so, t, nullptr);
  EXPECT_EQ(e.code, ErrorCode::InvalidArgument);
  EXPECT_NE(e.message.find("cross-fade"), std::string::npos) << e.message;
  so.node_lods.clear();
  so.lambdas = {std::numeric_limits<double>::quiet_NaN()};
  e = r->renderScene(s, view, so, t, nullptr);
  EXPECT_EQ(e.code, ErrorCode::InvalidArgument);
  so.lambdas = {1.0, 2.0};
  EXPECT_EQ(r->renderScene(s, view, so, t, nullptr).code, ErrorCode::InvalidArgument);
  for (std::uint8_t v : color) ASSERT_EQ(v, 42);
  so.lambdas.clear();
  EXPECT_FALSE(r->renderScene(s, view, so, t, nullptr));  // and a good call draws
  std::size_t changed = 0;
  for (std::uint8_t v : color) changed += v != 42;
  EXPECT_GT(changed, 1000u);
}
