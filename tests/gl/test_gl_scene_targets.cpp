// The GPU behind scene.h's SceneRenderer interface (makeGlSceneRenderer): the same frames,
// ids and statistics as the CPU scene renderer through renderSceneToFrame on a scene of
// several instances (rotations, non-uniform scale, a mirror, two objects, one instance off
// screen), the same composite over pre-filled colour and depth buffers (window and linear
// depth, viewport, scissor, strides, RGBA8, depth_write off), the same scene cross-fade, and
// clean refusals that write nothing.
#include "gl_test_util.h"
#include "svo/runtime/gl/gl_scene_renderer.h"
#include "svo/runtime/scene.h"

#include <epoxy/egl.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <string>
#include <vector>

using namespace svo;
using namespace svo::runtime;

namespace {

constexpr std::uint32_t kW = 160, kH = 120;

#define SVO_GL_SCENE_OR_SKIP(var)                                                    \
  std::string var##_why;                                                             \
  SceneRenderer* var = test::sharedGlSceneRenderer(&var##_why);                                  \
  if (var == nullptr) {                                                              \
    if (test::requireGl()) FAIL() << "SVO_REQUIRE_GL=1 but: " << var##_why;          \
    GTEST_SKIP() << "no OpenGL 4.5 context: " << var##_why;                          \
  }

struct TestScene {
  Scene scene;
  InstanceHandle offscreen = kInvalidHandle;
};

// Box and sphere shell, five instances: rotated, non-uniformly scaled, mirrored, one hidden
// and one far off to the side (culled by both renderers); user ids 11.. in handle order.
void makeScene(TestScene* s) {
  auto box = std::make_shared<const SvoObject>(test::toObject(test::solidBox(32), "box"));
  auto sphere = std::make_shared<const SvoObject>(test::toObject(test::sphereShell(32), "sphere"));
  ObjectHandle ob = kInvalidHandle, os = kInvalidHandle;
  ASSERT_TRUE(s->scene.addObject(box, &ob).ok());
  ASSERT_TRUE(s->scene.addObject(sphere, &os).ok());
  struct Place {
    ObjectHandle object;
    Transform t;
  };
  const Place places[] = {
      {ob, Transform::translation(-0.9f, 0.2f, 0.0f) * Transform::rotation(25.0f, 0.0f, 1.0f, 0.0f) *
               Transform::scale(1.3f, 0.6f, 0.9f)},
      {os, Transform::translation(0.7f, 0.1f, 0.3f) * Transform::rotation(-30.0f, 0.6f, 0.8f, 0.0f) *
               Transform::scale(0.9f, 1.2f, 0.8f)},
      {ob, Transform::translation(0.6f, -0.4f, -0.6f) * Transform::scale(-1.0f, 1.0f, 1.0f) *
               Transform::rotation(40.0f, 1.0f, 0.0f, 0.0f)},
      {os, Transform::translation(-0.2f, -0.5f, 0.5f) * Transform::scale(0.5f, 0.5f, 0.5f)},
      {ob, Transform::translation(-30.0f, 0.0f, -20.0f)},  // in front of the eye, off the image
      {os, Transform::translation(0.0f, 0.8f, -0.5f)},
  };
  std::uint32_t user = 11;
  for (const Place& p : places) {
    InstanceHandle h = kInvalidHandle;
    ASSERT_TRUE(s->scene.addInstance(p.object, p.t, user++, &h).ok());
    if (user == 16) s->offscreen = h;
  }
  ASSERT_TRUE(s->scene.setVisible(5, false).ok());
}

Camera sceneCamera() {
  Camera c;
  c.eye = {0.5, 1.4, 4.2};
  c.target = {0.0, 0.0, 0.0};
  c.fov_deg = 45.0;
  c.width = kW;
  c.height = kH;
  return c;  // near 0: no window-depth row, which the GL SceneRenderer does not need
}

struct FrameDiff {
  std::uint64_t covered = 0, coverage = 0, color = 0, depth = 0, instance = 0, node = 0;
};
FrameDiff compareFrames(const Frame& g, const Frame& c) {
  FrameDiff d;
  for (std::size_t i = 0; i < c.coverage.size(); ++i) {
    d.covered += c.coverage[i];
    d.coverage += g.coverage[i] != c.coverage[i];
    d.instance += g.instance_ids[i] != c.instance_ids[i];
    d.node += g.ids[i] != c.ids[i];
    for (int k = 0; k < 3; ++k)
      if (g.color[3 * i + k] != c.color[3 * i + k]) {
        ++d.color;
        break;
      }
    const float a = g.depth[i], b = c.depth[i];
    if (!(a == b || std::fabs(a - b) <= 1e-5f * std::fabs(b))) ++d.depth;
  }
  return d;
}

}  // namespace

TEST(GlSceneTargets, MatchesTheCpuSceneRendererThroughRenderSceneToFrame) {
  SVO_GL_SCENE_OR_SKIP(gl);
  EXPECT_STREQ(gl->name(), "gl");
  TestScene s;
  makeScene(&s);
  std::unique_ptr<SceneRenderer> cpu = makeCpuSceneRenderer();
  const CameraBasis view = cameraBasis(sceneCamera());
  struct Case {
    const char* name;
    double lambda;
    Transition transition;
    std::vector<double> lambdas;
  };
  std::vector<Case> cases = {{"finest, discrete", 5.0, Transition::Discrete, {}},
                             {"lambda 3.6, paper", 3.6, Transition::Paper, {}},
                             {"per-instance lambdas, center", 0.0, Transition::Center, {5.0, 2.5, 4.3, 3.0, 5.0, 1.0}}};
  for (const Case& c : cases) {
    SceneRenderOptions o;
    o.base.lambda = c.lambda;
    o.base.transition = c.transition;
    o.base.want_depth = true;
    o.base.want_ids = true;
    o.lambdas = c.lambdas;
    Frame gf, cf;
    SceneStats gs, cs;
    Error e = renderSceneToFrame(*gl, s.scene, view, o, &gf, &gs);
    ASSERT_TRUE(e.ok()) << c.name << ": " << e.message;
    e = renderSceneToFrame(*cpu, s.scene, view, o, &cf, &cs);
    ASSERT_TRUE(e.ok()) << c.name << ": " << e.message;
    const FrameDiff d = compareFrames(gf, cf);
    std::printf("%s: %llu covered; differences: %llu coverage, %llu colour, %llu depth, %llu instance id, %llu node id\n",
                c.name, static_cast<unsigned long long>(d.covered), static_cast<unsigned long long>(d.coverage),
                static_cast<unsigned long long>(d.color), static_cast<unsigned long long>(d.depth),
                static_cast<unsigned long long>(d.instance), static_cast<unsigned long long>(d.node));
    const double n = static_cast<double>(kW) * kH;
    EXPECT_GT(d.covered, 3000u) << c.name;
    EXPECT_LE(static_cast<double>(d.coverage), 0.002 * n) << c.name;
    EXPECT_LE(static_cast<double>(d.color), 0.005 * n) << c.name;
    EXPECT_LE(static_cast<double>(d.depth), 0.002 * n) << c.name;
    EXPECT_LE(static_cast<double>(d.instance), 0.002 * n) << c.name;
    EXPECT_LE(static_cast<double>(d.node), 0.005 * n) << c.name;

    // Statistics: per instance as the CPU's (pixels within the pixels that differ).
    ASSERT_EQ(gs.instances.size(), cs.instances.size()) << c.name;
    std::uint64_t pixelSlack = d.coverage + d.instance;
    for (std::size_t i = 0; i < cs.instances.size(); ++i) {
      const InstanceStats& a = gs.instances[i];
      const InstanceStats& b = cs.instances[i];
      EXPECT_EQ(a.handle, b.handle);
      EXPECT_EQ(a.user_id, b.user_id);
      EXPECT_EQ(a.lambda, b.lambda);
      EXPECT_EQ(a.drawn_level, b.drawn_level);
      EXPECT_EQ(a.culled, b.culled) << c.name << " handle " << a.handle;
      std::printf("  handle %u: pixels %llu / %llu, voxels %llu / %llu (gl / cpu)\n", a.handle,
                  static_cast<unsigned long long>(a.pixels_covered), static_cast<unsigned long long>(b.pixels_covered),
                  static_cast<unsigned long long>(a.voxels_drawn), static_cast<unsigned long long>(b.voxels_drawn));
      EXPECT_LE(std::llabs(static_cast<long long>(a.pixels_covered) - static_cast<long long>(b.pixels_covered)),
                static_cast<long long>(pixelSlack));
      EXPECT_LE(std::llabs(static_cast<long long>(a.voxels_drawn) - static_cast<long long>(b.voxels_drawn)),
                static_cast<long long>(d.node));
    }
    EXPECT_EQ(gs.visible_instances, cs.visible_instances) << c.name;
    EXPECT_EQ(gs.total.rays, cs.total.rays);
    EXPECT_EQ(gs.total.level, cs.total.level);
    EXPECT_EQ(gs.total.weight, cs.total.weight);
    EXPECT_LE(std::llabs(static_cast<long long>(gs.total.pixels_covered) - static_cast<long long>(cs.total.pixels_covered)),
              static_cast<long long>(d.coverage));
    EXPECT_LE(std::llabs(static_cast<long long>(gs.total.voxels_drawn) - static_cast<long long>(cs.total.voxels_drawn)),
              static_cast<long long>(d.node));
    EXPECT_EQ(gf.stats.pixels_covered, gs.total.pixels_covered);
    std::printf("  totals: pixels %llu / %llu, voxels %llu / %llu\n",
                static_cast<unsigned long long>(gs.total.pixels_covered),
                static_cast<unsigned long long>(cs.total.pixels_covered),
                static_cast<unsigned long long>(gs.total.voxels_drawn),
                static_cast<unsigned long long>(cs.total.voxels_drawn));
  }
  // The off-screen instance is culled (and so drawn by neither).
  SceneStats st;
  Frame f;
  ASSERT_TRUE(renderSceneToFrame(*gl, s.scene, view, {}, &f, &st).ok());
  bool seen = false;
  for (const InstanceStats& is : st.instances)
    if (is.handle == s.offscreen) seen = is.culled;
  EXPECT_TRUE(seen);
}

namespace {

// A surface larger than the view, every buffer pre-filled (colour pattern, depth `fill(x, y)`,
// ids 99, coverage 7), with padded strides.
struct Surface {
  static constexpr std::uint32_t kSW = kW + 37, kSH = kH + 21;
  static constexpr std::size_t kColorStride = 4 * kSW + 12, kStride = kSW + 5;
  std::vector<std::uint8_t> color, coverage;
  std::vector<float> depth;
  std::vector<std::uint32_t> inst, node;
  template <class F>
  explicit Surface(F fill) {
    color.resize(kColorStride * kSH);
    for (std::size_t i = 0; i < color.size(); ++i) color[i] = static_cast<std::uint8_t>(i * 37 + 5);
    depth.resize(kStride * kSH);
    for (std::uint32_t y = 0; y < kSH; ++y)
      for (std::uint32_t x = 0; x < kStride; ++x) depth[y * kStride + x] = fill(x, y);
    inst.assign(kStride * kSH, 99);
    node.assign(kStride * kSH, 99);
    coverage.assign(kStride * kSH, 7);
  }
  RenderTargets targets() {
    RenderTargets t;
    t.width = kSW;
    t.height = kSH;
    t.color = color.data();
    t.color_stride = kColorStride;
    t.color_format = ColorFormat::RGBA8;
    t.depth = depth.data();
    t.depth_stride = kStride;
    t.instance_ids = inst.data();
    t.instance_id_stride = kStride;
    t.node_ids = node.data();
    t.node_id_stride = kStride;
    t.coverage = coverage.data();
    t.coverage_stride = kStride;
    t.viewport = {23, 9, kW, kH};
    t.scissor = {30, 0, kW - 20, kH + 4};
    return t;
  }
};

// Elements that differ between two surfaces, per buffer.
std::uint64_t differ(const std::vector<std::uint8_t>& a, const std::vector<std::uint8_t>& b) {
  std::uint64_t n = 0;
  for (std::size_t i = 0; i < a.size(); ++i) n += a[i] != b[i];
  return n;
}
std::uint64_t differ(const std::vector<std::uint32_t>& a, const std::vector<std::uint32_t>& b) {
  std::uint64_t n = 0;
  for (std::size_t i = 0; i < a.size(); ++i) n += a[i] != b[i];
  return n;
}
std::uint64_t differ(const std::vector<float>& a, const std::vector<float>& b) {
  std::uint64_t n = 0;
  for (std::size_t i = 0; i < a.size(); ++i) n += !(a[i] == b[i] || std::fabs(a[i] - b[i]) <= 1e-5f * std::fabs(b[i]));
  return n;
}

}  // namespace

// Compositing over what the targets hold: a pre-filled depth "ground" (a depth ramp across the
// surface, so that each instance is partly in front and partly behind) and colour, drawn by
// both renderers into identical copies; every buffer, inside and outside the viewport and
// scissor, compared element for element.
TEST(GlSceneTargets, CompositesOverPrefilledBuffersLikeTheCpu) {
  SVO_GL_SCENE_OR_SKIP(gl);
  TestScene s;
  makeScene(&s);
  std::unique_ptr<SceneRenderer> cpu = makeCpuSceneRenderer();
  Camera cam = sceneCamera();
  cam.near_depth = 0.5;
  cam.far_depth = 30.0;
  const CameraBasis view = cameraBasis(cam);
  struct Case {
    const char* name;
    DepthMode mode;
    DepthFunc func;
    bool write;
  };
  const Case cases[] = {{"window depth, less", DepthMode::Window, DepthFunc::Less, true},
                        {"linear depth, less-equal, no depth write", DepthMode::Linear, DepthFunc::LessEqual, false},
                        {"linear depth, greater", DepthMode::Linear, DepthFunc::Greater, true}};
  for (const Case& c : cases) {
    // Depth ramp from 3.2 to 5.4 (world depth) across x; window values for the window case.
    auto fill = [&](std::uint32_t x, std::uint32_t) {
      const float t = 3.2f + 2.2f * static_cast<float>(x) / Surface::kSW;
      return c.mode == DepthMode::Window ? windowDepth(view, t, ClipDepth::NegativeOneToOne) : t;
    };
    Surface g(fill), q(fill);
    const Surface before(fill);
    RenderTargets tg = g.targets(), tq = q.targets();
    tg.depth_mode = tq.depth_mode = c.mode;
    tg.depth_func = tq.depth_func = c.func;
    tg.depth_write = tq.depth_write = c.write;
    SceneRenderOptions o;
    o.base.lambda = 4.4;
    SceneStats gs, cs;
    Error e = gl->renderScene(s.scene, view, o, tg, &gs);
    ASSERT_TRUE(e.ok()) << c.name << ": " << e.message;
    e = cpu->renderScene(s.scene, view, o, tq, &cs);
    ASSERT_TRUE(e.ok()) << c.name << ": " << e.message;
    const std::uint64_t dc = differ(g.color, q.color), dd = differ(g.depth, q.depth), di = differ(g.inst, q.inst),
                        dn = differ(g.node, q.node), dv = differ(g.coverage, q.coverage);
    const std::uint64_t changed = differ(before.coverage, q.coverage);
    std::printf("%s: %llu pixels drawn by the CPU; differences: %llu colour bytes, %llu depth, %llu instance id, "
                "%llu node id, %llu coverage\n",
                c.name, static_cast<unsigned long long>(changed), static_cast<unsigned long long>(dc),
                static_cast<unsigned long long>(dd), static_cast<unsigned long long>(di),
                static_cast<unsigned long long>(dn), static_cast<unsigned long long>(dv));
    EXPECT_GT(changed, 1000u) << c.name;                                          // something was drawn
    EXPECT_LT(changed, static_cast<std::uint64_t>(kW) * kH * 0.6) << c.name;     // and something was hidden
    const double n = static_cast<double>(kW) * kH;
    EXPECT_LE(static_cast<double>(dv), 0.002 * n) << c.name;
    EXPECT_LE(static_cast<double>(di), 0.002 * n) << c.name;
    EXPECT_LE(static_cast<double>(dn), 0.005 * n) << c.name;
    EXPECT_LE(static_cast<double>(dd), 0.002 * n) << c.name;
    EXPECT_LE(static_cast<double>(dc), 4 * 0.005 * n) << c.name;
    if (!c.write) {
      EXPECT_EQ(differ(before.depth, g.depth), 0u) << c.name;
    }
    EXPECT_LE(std::llabs(static_cast<long long>(gs.total.pixels_covered) - static_cast<long long>(cs.total.pixels_covered)),
              static_cast<long long>(dv))
        << c.name;
    // Nothing outside viewport ∩ scissor changed.
    for (std::uint32_t y = 0; y < Surface::kSH; ++y)
      for (std::uint32_t x = 0; x < Surface::kSW; ++x) {
        const bool inside = x >= 30 && x < 23 + kW && y >= 9 && y < 9 + kH;
        if (inside) continue;
        const std::size_t i = static_cast<std::size_t>(y) * Surface::kStride + x;
        ASSERT_EQ(g.coverage[i], 7) << c.name << " at " << x << "," << y;
        ASSERT_EQ(g.depth[i], before.depth[i]) << c.name << " at " << x << "," << y;
        for (int k = 0; k < 4; ++k)
          ASSERT_EQ(g.color[y * Surface::kColorStride + 4 * x + k], before.color[y * Surface::kColorStride + 4 * x + k]);
      }
    // Padding bytes of the colour rows untouched.
    for (std::uint32_t y = 0; y < Surface::kSH; ++y)
      for (std::size_t b = 4 * Surface::kSW; b < Surface::kColorStride; ++b)
        ASSERT_EQ(g.color[y * Surface::kColorStride + b], before.color[y * Surface::kColorStride + b]);
  }
}

// Transition::CrossFade (scene.h renderSceneCrossFade, two passes through the GL renderer):
// the CPU's frames and statistics at per-instance lambdas (some fading, one at w = 0, one at
// its finest level), through renderSceneToFrame and over pre-filled buffers.
TEST(GlSceneTargets, CrossFadeMatchesTheCpu) {
  SVO_GL_SCENE_OR_SKIP(gl);
  TestScene s;
  makeScene(&s);
  std::unique_ptr<SceneRenderer> cpu = makeCpuSceneRenderer();
  Camera cam = sceneCamera();
  SceneRenderOptions o;
  o.base.transition = Transition::CrossFade;
  o.base.want_depth = true;
  o.base.want_ids = true;
  o.lambdas = {3.25, 2.5, 4.0, 3.7, 5.0, 1.6};
  {
    Frame gf, cf;
    SceneStats gs, cs;
    Error e = renderSceneToFrame(*gl, s.scene, cameraBasis(cam), o, &gf, &gs);
    ASSERT_TRUE(e.ok()) << e.message;
    e = renderSceneToFrame(*cpu, s.scene, cameraBasis(cam), o, &cf, &cs);
    ASSERT_TRUE(e.ok()) << e.message;
    const FrameDiff d = compareFrames(gf, cf);
    std::printf("cross-fade: %llu covered; differences: %llu coverage, %llu colour, %llu depth, %llu instance id, "
                "%llu node id\n",
                static_cast<unsigned long long>(d.covered), static_cast<unsigned long long>(d.coverage),
                static_cast<unsigned long long>(d.color), static_cast<unsigned long long>(d.depth),
                static_cast<unsigned long long>(d.instance), static_cast<unsigned long long>(d.node));
    const double n = static_cast<double>(kW) * kH;
    EXPECT_GT(d.covered, 3000u);
    EXPECT_LE(static_cast<double>(d.coverage), 0.002 * n);
    EXPECT_LE(static_cast<double>(d.color), 0.005 * n);
    EXPECT_LE(static_cast<double>(d.depth), 0.002 * n);
    EXPECT_LE(static_cast<double>(d.instance), 0.002 * n);
    EXPECT_LE(static_cast<double>(d.node), 0.005 * n);
    ASSERT_EQ(gs.instances.size(), cs.instances.size());
    for (std::size_t i = 0; i < cs.instances.size(); ++i) {
      const InstanceStats& a = gs.instances[i];
      const InstanceStats& b = cs.instances[i];
      EXPECT_EQ(a.handle, b.handle);
      EXPECT_EQ(a.lambda, b.lambda);
      EXPECT_EQ(a.weight, b.weight);
      EXPECT_EQ(a.drawn_level, b.drawn_level);
      EXPECT_LE(std::llabs(static_cast<long long>(a.pixels_covered) - static_cast<long long>(b.pixels_covered)),
                static_cast<long long>(d.coverage + d.instance));
      EXPECT_LE(std::llabs(static_cast<long long>(a.voxels_drawn) - static_cast<long long>(b.voxels_drawn)),
                static_cast<long long>(2 * d.node));
    }
    EXPECT_EQ(gs.total.rays, cs.total.rays);
    EXPECT_EQ(gs.total.weight, cs.total.weight);
  }
  {
    // Over pre-filled buffers: window depth, a depth ramp hiding part of each instance.
    cam.near_depth = 0.5;
    cam.far_depth = 30.0;
    const CameraBasis view = cameraBasis(cam);
    auto fill = [&](std::uint32_t x, std::uint32_t) {
      return windowDepth(view, 3.2f + 2.2f * static_cast<float>(x) / Surface::kSW, ClipDepth::NegativeOneToOne);
    };
    Surface g(fill), q(fill);
    const Surface before(fill);
    RenderTargets tg = g.targets(), tq = q.targets();
    tg.depth_mode = tq.depth_mode = DepthMode::Window;
    SceneStats gs, cs;
    Error e = gl->renderScene(s.scene, view, o, tg, &gs);
    ASSERT_TRUE(e.ok()) << e.message;
    e = cpu->renderScene(s.scene, view, o, tq, &cs);
    ASSERT_TRUE(e.ok()) << e.message;
    const std::uint64_t dc = differ(g.color, q.color), dd = differ(g.depth, q.depth), di = differ(g.inst, q.inst),
                        dn = differ(g.node, q.node), dv = differ(g.coverage, q.coverage);
    const std::uint64_t changed = differ(before.coverage, q.coverage);
    std::printf("cross-fade over pre-filled buffers: %llu pixels drawn by the CPU; differences: %llu colour bytes, "
                "%llu depth, %llu instance id, %llu node id, %llu coverage\n",
                static_cast<unsigned long long>(changed), static_cast<unsigned long long>(dc),
                static_cast<unsigned long long>(dd), static_cast<unsigned long long>(di),
                static_cast<unsigned long long>(dn), static_cast<unsigned long long>(dv));
    const double n = static_cast<double>(kW) * kH;
    EXPECT_GT(changed, 1000u);
    EXPECT_LT(changed, static_cast<std::uint64_t>(kW) * kH * 0.6);
    EXPECT_LE(static_cast<double>(dv), 0.002 * n);
    EXPECT_LE(static_cast<double>(di), 0.002 * n);
    EXPECT_LE(static_cast<double>(dn), 0.005 * n);
    EXPECT_LE(static_cast<double>(dd), 0.002 * n);
    EXPECT_LE(static_cast<double>(dc), 4 * 0.005 * n);
    for (std::uint32_t y = 0; y < Surface::kSH; ++y)
      for (std::uint32_t x = 0; x < Surface::kSW; ++x) {
        const bool inside = x >= 30 && x < 23 + kW && y >= 9 && y < 9 + kH;
        if (inside) continue;
        const std::size_t i = static_cast<std::size_t>(y) * Surface::kStride + x;
        ASSERT_EQ(g.coverage[i], 7) << x << "," << y;
        ASSERT_EQ(g.depth[i], before.depth[i]) << x << "," << y;
      }
  }
}

// Refusals: an error naming the reason, and nothing written.
TEST(GlSceneTargets, BadInputIsRefusedAndWritesNothing) {
  SVO_GL_SCENE_OR_SKIP(gl);
  TestScene s;
  makeScene(&s);
  const CameraBasis view = cameraBasis(sceneCamera());
  Surface g([](std::uint32_t, std::uint32_t) { return std::numeric_limits<float>::infinity(); });
  const Surface before([](std::uint32_t, std::uint32_t) { return std::numeric_limits<float>::infinity(); });
  auto untouched = [&]() {
    return g.color == before.color && g.depth == before.depth && g.inst == before.inst && g.node == before.node &&
           g.coverage == before.coverage;
  };
  {
    RenderTargets t = g.targets();
    t.color_stride = 4 * Surface::kSW - 1;
    const Error e = gl->renderScene(s.scene, view, {}, t, nullptr);
    EXPECT_EQ(e.code, ErrorCode::InvalidArgument);
    EXPECT_NE(e.message.find("colour stride"), std::string::npos) << e.message;
  }
  {
    RenderTargets t = g.targets();
    t.viewport.w = kW - 1;
    const Error e = gl->renderScene(s.scene, view, {}, t, nullptr);
    EXPECT_EQ(e.code, ErrorCode::InvalidArgument);
    EXPECT_NE(e.message.find("viewport"), std::string::npos) << e.message;
  }
  {
    // Window depth needs a depth row: this view (near 0) has none.
    RenderTargets t = g.targets();
    t.depth_mode = DepthMode::Window;
    const Error e = gl->renderScene(s.scene, view, {}, t, nullptr);
    EXPECT_EQ(e.code, ErrorCode::InvalidArgument);
    EXPECT_NE(e.message.find("window depth"), std::string::npos) << e.message;
  }
  {
    // The cross-fade's checks come before its passes draw anything.
    SceneRenderOptions o;
    o.base.transition = Transition::CrossFade;
    o.lambdas.assign(s.scene.instanceSlots(), 2.5);
    o.lambdas[2] = std::numeric_limits<double>::infinity();
    const Error e = gl->renderScene(s.scene, view, o, g.targets(), nullptr);
    EXPECT_EQ(e.code, ErrorCode::InvalidArgument);
    EXPECT_NE(e.message.find("lambda"), std::string::npos) << e.message;
  }
  {
    SceneRenderOptions o;
    o.lambdas = {1.0, 2.0};
    const Error e = gl->renderScene(s.scene, view, o, g.targets(), nullptr);
    EXPECT_EQ(e.code, ErrorCode::InvalidArgument);
    EXPECT_NE(e.message.find("instance slots"), std::string::npos) << e.message;
  }
  {
    SceneRenderOptions o;
    o.lambdas.assign(s.scene.instanceSlots(), 2.0);
    o.lambdas[1] = -1.0;
    const Error e = gl->renderScene(s.scene, view, o, g.targets(), nullptr);
    EXPECT_EQ(e.code, ErrorCode::InvalidArgument);
    EXPECT_NE(e.message.find("lambda"), std::string::npos) << e.message;
  }
  {
    CameraBasis bad = view;
    bad.width = 0;
    const Error e = gl->renderScene(s.scene, bad, {}, g.targets(), nullptr);
    EXPECT_EQ(e.code, ErrorCode::InvalidArgument);
    CameraBasis nan = view;
    nan.eye.x = std::numeric_limits<float>::quiet_NaN();
    const Error e2 = gl->renderScene(s.scene, nan, {}, g.targets(), nullptr);
    EXPECT_EQ(e2.code, ErrorCode::InvalidArgument);
    EXPECT_NE(e2.message.find("non-finite"), std::string::npos) << e2.message;
  }
  EXPECT_TRUE(untouched());
  // And after all that, a good call still works.
  Frame f;
  EXPECT_TRUE(renderSceneToFrame(*gl, s.scene, view, {}, &f, nullptr).ok());
  std::uint64_t covered = 0;
  for (std::uint8_t v : f.coverage) covered += v;
  EXPECT_GT(covered, 1000u);
}

// A context the caller had current on the thread is current again after each call.
TEST(GlSceneTargets, LeavesTheCallersContextCurrent) {
  SVO_GL_SCENE_OR_SKIP(gl);
  std::string why;
  gl::ContextOptions co = test::testContextOptions(&why);
  ASSERT_EQ(why, "");
  Error appError;
  std::unique_ptr<gl::GlContext> app = gl::GlContext::create(co, &appError);
  ASSERT_NE(app, nullptr) << appError.message;
  TestScene s;
  makeScene(&s);
  gl::GlContext::Binding bind(*app);
  ASSERT_TRUE(bind.ok());
  const EGLContext before = eglGetCurrentContext();
  ASSERT_NE(before, EGL_NO_CONTEXT);
  Frame f;
  ASSERT_TRUE(renderSceneToFrame(*gl, s.scene, cameraBasis(sceneCamera()), {}, &f, nullptr).ok());
  EXPECT_EQ(eglGetCurrentContext(), before);
}
