// The GL scene renderer's culling through the instance BVH (GlCulling::Bvh, the default) gives
// the same culled set, draws and pictures as the linear loop over every instance
// (GlCulling::Linear) on a scattered scene seen from views that see all, part or none of it,
// and after the scene changes between frames (moves: refit; removals, additions, hiding:
// rebuild), with two scenes used alternately by one renderer.
#include "gl_test_util.h"
#include "svo/runtime/gl/gl_scene_renderer.h"
#include "svo/runtime/scene.h"

#include <epoxy/gl.h>

#include <cmath>
#include <cstdio>
#include <memory>
#include <random>
#include <string>
#include <vector>

using namespace svo;
using namespace svo::runtime;
using svo::runtime::gl::GlContext;
using svo::runtime::gl::GlSceneRenderer;
using svo::runtime::gl::GlTargets;

namespace {

constexpr std::uint32_t kW = 96, kH = 64;

// scripts/make-scene's rule (T(position) * R_y(yaw) * S(scale) * T(-bottom centre), positions
// uniform over the ground region), with a tilt about x and a non-uniform scale on every third
// instance so that the world boxes are not the rotated footprints alone. Seeded.
void scatter(Scene* scene, const std::vector<ObjectHandle>& objects, std::uint32_t count, std::uint32_t seed,
             float size) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  for (std::uint32_t i = 0; i < count; ++i) {
    const ObjectHandle oh = objects[i % objects.size()];
    const Bounds b = scene->object(oh).bounds();
    const float yaw = 360.0f * u(rng), s = 0.5f + u(rng), x = size * (u(rng) - 0.5f), z = size * (u(rng) - 0.5f);
    Transform t = Transform::translation(x, 0.0f, z) * Transform::rotation(yaw, 0.0f, 1.0f, 0.0f);
    if (i % 3 == 2) t = t * Transform::rotation(40.0f * u(rng), 1.0f, 0.0f, 0.0f) * Transform::scale(s, 1.6f * s, 0.7f * s);
    else t = t * Transform::scale(s, s, s);
    t = t * Transform::translation(-0.5f * (b.min.x + b.max.x), -b.min.y, -0.5f * (b.min.z + b.max.z));
    InstanceHandle h = kInvalidHandle;
    ASSERT_TRUE(scene->addInstance(oh, t, 100 + i, &h).ok());
  }
}

struct View {
  const char* name;
  CameraBasis basis;
};

std::vector<View> views() {
  std::vector<View> v;
  auto add = [&](const char* name, Camera c) {
    c.width = kW;
    c.height = kH;
    EXPECT_EQ(validateCamera(c).message, "") << name;
    v.push_back({name, cameraBasis(c)});
  };
  Camera c;
  c.fov_deg = 50.0;
  c.near_depth = 0.1;
  c.far_depth = 500.0;
  c.eye = {0.0, 40.0, 45.0};
  c.target = {0.0, 0.0, 0.0};
  add("overview", c);
  c.eye = {-3.0, 1.5, 2.0};
  c.target = {10.0, 0.5, -4.0};
  add("ground level, inside the field", c);
  c.eye = {-3.0, 10.0, 2.0};  // above every instance
  c.target = {-3.0, 50.0, 2.5};
  add("looking up (nothing)", c);
  c.eye = {5.0, 1.0, 5.0};
  c.target = {4.0, 0.8, 0.0};
  c.near_depth = 3.0;
  c.far_depth = 9.0;
  add("near 3, far 9", c);
  Camera o = c;
  o.projection = Projection::Orthographic;
  o.ortho_height = 12.0;
  o.eye = {6.0, 30.0, 0.5};
  o.target = {6.0, 0.0, 0.0};
  o.near_depth = 0.1;
  o.far_depth = 100.0;
  add("orthographic, top-down", o);
  Camera s = c;
  s.near_depth = 0.1;
  s.far_depth = 500.0;
  s.shift_x = 1.5;
  s.shift_y = -0.7;
  s.jitter_x = 0.4;
  s.jitter_y = -0.3;
  add("shifted, jittered", s);
  return v;
}

struct Frame2 {
  SceneStats stats;
  std::vector<std::uint8_t> rgba;
  std::vector<float> depth;
};

}  // namespace

class GlSceneCull : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string why;
    ctx = test::sharedAppContext(&why);
    if (ctx == nullptr) {
      if (test::requireGl()) FAIL() << "SVO_REQUIRE_GL=1 but: " << why;
      GTEST_SKIP() << "no OpenGL 4.5 context: " << why;
    }
    bind = std::make_unique<GlContext::Binding>(*ctx);
    ASSERT_TRUE(bind->ok()) << bind->error();
    Error err;
    runtime::gl::GlSceneOptions lo;
    lo.culling = runtime::gl::GlCulling::Linear;
    linear = GlSceneRenderer::create(lo, &err);
    ASSERT_NE(linear, nullptr) << err.message;
    bvh = GlSceneRenderer::create({}, &err);
    ASSERT_NE(bvh, nullptr) << err.message;
    glCreateTextures(GL_TEXTURE_2D, 1, &color);
    glTextureStorage2D(color, 1, GL_RGBA8, kW, kH);
    glCreateTextures(GL_TEXTURE_2D, 1, &depth);
    glTextureStorage2D(depth, 1, GL_DEPTH_COMPONENT32F, kW, kH);
    glCreateFramebuffers(1, &fbo);
    glNamedFramebufferTexture(fbo, GL_COLOR_ATTACHMENT0, color, 0);
    glNamedFramebufferTexture(fbo, GL_DEPTH_ATTACHMENT, depth, 0);
    box = std::make_shared<const SvoObject>(test::toObject(test::solidBox(16), "box"));
    sphere = std::make_shared<const SvoObject>(test::toObject(test::sphereShell(16), "sphere"));
  }
  void TearDown() override {
    if (ctx == nullptr) return;
    linear.reset();
    bvh.reset();
    glDeleteFramebuffers(1, &fbo);
    glDeleteTextures(1, &color);
    glDeleteTextures(1, &depth);
  }
  Frame2 render(GlSceneRenderer& r, const Scene& scene, const CameraBasis& view, const SceneRenderOptions& o) {
    Frame2 f;
    const float clear[4] = {0.0f, 0.0f, 0.0f, 0.0f}, one = 1.0f;
    glClearNamedFramebufferfv(fbo, GL_COLOR, 0, clear);
    glClearNamedFramebufferfv(fbo, GL_DEPTH, 0, &one);
    GlTargets t;
    t.framebuffer = fbo;
    t.viewport = {0, 0, kW, kH};
    const Error e = r.renderScene(scene, view, o, t, &f.stats);
    EXPECT_TRUE(e.ok()) << e.message;
    f.rgba.resize(4 * kW * kH);
    f.depth.resize(kW * kH);
    glGetTextureImage(color, 0, GL_RGBA, GL_UNSIGNED_BYTE, static_cast<GLsizei>(f.rgba.size()), f.rgba.data());
    glGetTextureImage(depth, 0, GL_DEPTH_COMPONENT, GL_FLOAT, static_cast<GLsizei>(4 * f.depth.size()), f.depth.data());
    return f;
  }
  // Both renderers on every view; returns the culled and drawn totals over the views.
  void compareAll(const Scene& scene, const char* when, std::uint64_t* culledOut = nullptr,
                  std::uint64_t* drawnOut = nullptr) {
    SceneRenderOptions o;
    // Per-instance lambdas over the whole range: the clip boxes (and so the exact test) differ
    // per instance, while the BVH holds the coarsest level's.
    o.lambdas.resize(scene.instanceSlots());
    for (std::size_t h = 0; h < o.lambdas.size(); ++h) o.lambdas[h] = 0.37 * static_cast<double>(h % 12);
    for (const View& v : views()) {
      const Frame2 a = render(*linear, scene, v.basis, o), b = render(*bvh, scene, v.basis, o);
      ASSERT_EQ(a.stats.instances.size(), b.stats.instances.size()) << when << ", " << v.name;
      std::uint64_t culled = 0, differ = 0;
      for (std::size_t i = 0; i < a.stats.instances.size(); ++i) {
        const InstanceStats &x = a.stats.instances[i], &y = b.stats.instances[i];
        culled += x.culled;
        differ += x.handle != y.handle || x.culled != y.culled || x.lambda != y.lambda ||
                  x.drawn_level != y.drawn_level || x.nodes_visited != y.nodes_visited || x.user_id != y.user_id;
      }
      const std::uint64_t n = a.stats.instances.size();
      std::printf("%s, %s: %llu of %llu instances culled, %llu differ; BVH boxes tested %llu\n", when, v.name,
                  static_cast<unsigned long long>(culled), static_cast<unsigned long long>(n),
                  static_cast<unsigned long long>(differ),
                  static_cast<unsigned long long>(b.stats.bvh_nodes_visited));
      EXPECT_EQ(differ, 0u) << when << ", " << v.name;
      EXPECT_EQ(a.stats.visible_instances, b.stats.visible_instances) << when << ", " << v.name;
      EXPECT_EQ(a.stats.total.nodes_visited, b.stats.total.nodes_visited) << when << ", " << v.name;
      EXPECT_EQ(a.stats.bvh_nodes_visited, 0u);
      EXPECT_TRUE(a.rgba == b.rgba && a.depth == b.depth) << when << ", " << v.name << ": the pictures differ";
      if (std::string(v.name) == "looking up (nothing)") {
        EXPECT_EQ(culled, n) << when;
        EXPECT_LE(b.stats.bvh_nodes_visited, 3u) << when << ": the walk should stop at the root";
      }
      if (std::string(v.name) == "ground level, inside the field") {
        EXPECT_LT(b.stats.bvh_nodes_visited, n) << when << ": fewer box tests than instances";
      }
      if (culledOut) *culledOut += culled;
      if (drawnOut) *drawnOut += n - culled;
    }
    EXPECT_EQ(ctx->takeErrors(), "");
  }
  GlContext* ctx = nullptr;
  std::unique_ptr<GlContext::Binding> bind;
  std::unique_ptr<GlSceneRenderer> linear, bvh;
  GLuint fbo = 0, color = 0, depth = 0;
  std::shared_ptr<const SvoObject> box, sphere;
};

TEST_F(GlSceneCull, BvhCullsTheSameInstancesAsTheLinearLoop) {
  Scene scene;
  ObjectHandle ob = kInvalidHandle, os = kInvalidHandle;
  ASSERT_TRUE(scene.addObject(box, &ob).ok());
  ASSERT_TRUE(scene.addObject(sphere, &os).ok());
  scatter(&scene, {ob, os}, 700, 14, 40.0f);
  std::uint64_t culled = 0, drawn = 0;
  compareAll(scene, "scattered", &culled, &drawn);
  EXPECT_GT(culled, 1000u);  // both outcomes, in quantity, over the views
  EXPECT_GT(drawn, 300u);

  // Moves only (the BVH is refitted), then removals, additions and hiding (rebuilt).
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-8.0f, 8.0f);
  for (InstanceHandle h = 0; h < 700; h += 9)
    ASSERT_TRUE(scene.setTransform(h, Transform::translation(u(rng), 0.0f, u(rng)) * scene.instance(h).to_world).ok());
  compareAll(scene, "after moves");
  for (InstanceHandle h = 5; h < 700; h += 23) ASSERT_TRUE(scene.removeInstance(h).ok());
  for (InstanceHandle h = 7; h < 700; h += 31)
    if (scene.instance(h).alive) {
      ASSERT_TRUE(scene.setVisible(h, false).ok());
    }
  scatter(&scene, {os}, 40, 99, 20.0f);
  compareAll(scene, "after removals, hiding, additions");

  // A second scene drawn by the same renderers between frames of the first: each frame culls
  // against its own scene.
  Scene other;
  ASSERT_TRUE(other.addObject(box, &ob).ok());
  scatter(&other, {ob}, 300, 8, 25.0f);
  compareAll(other, "second scene");
  compareAll(scene, "first scene again");
}
