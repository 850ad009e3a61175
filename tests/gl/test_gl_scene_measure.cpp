// Measured statistics on the application's framebuffer (GlTargets::measure): per instance
// pixels_covered and voxels_drawn and the totals equal makeGlSceneRenderer's and the CPU scene
// renderer's for the same scene, view and depth buffer (cleared, with two depth formats; a
// pre-filled depth ramp with an offset viewport and a scissor), the picture is the unmeasured
// one, the count is what the framebuffer shows with the depth test off, and a multisampled
// framebuffer is refused without drawing.
#include "gl_test_util.h"
#include "svo/runtime/gl/gl_scene_renderer.h"
#include "svo/runtime/scene.h"

#include <epoxy/gl.h>

#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

using namespace svo;
using namespace svo::runtime;
using svo::runtime::gl::GlContext;
using svo::runtime::gl::GlSceneRenderer;
using svo::runtime::gl::GlTargets;

namespace {

constexpr std::uint32_t kW = 160, kH = 120;
constexpr std::uint8_t kClearRgb[3] = {255, 0, 255};  // no shaded voxel of the test shapes is magenta

// test_gl_scene_targets.cpp's scene: a box and a sphere shell in six instances (rotations,
// non-uniform scale, a mirror, one far off to the side, one hidden).
void makeScene(Scene* scene) {
  auto box = std::make_shared<const SvoObject>(test::toObject(test::solidBox(32), "box"));
  auto sphere = std::make_shared<const SvoObject>(test::toObject(test::sphereShell(32), "sphere"));
  ObjectHandle ob = kInvalidHandle, os = kInvalidHandle;
  ASSERT_TRUE(scene->addObject(box, &ob).ok());
  ASSERT_TRUE(scene->addObject(sphere, &os).ok());
  const std::pair<ObjectHandle, Transform> places[] = {
      {ob, Transform::translation(-0.9f, 0.2f, 0.0f) * Transform::rotation(25.0f, 0.0f, 1.0f, 0.0f) *
               Transform::scale(1.3f, 0.6f, 0.9f)},
      {os, Transform::translation(0.7f, 0.1f, 0.3f) * Transform::rotation(-30.0f, 0.6f, 0.8f, 0.0f) *
               Transform::scale(0.9f, 1.2f, 0.8f)},
      {ob, Transform::translation(0.6f, -0.4f, -0.6f) * Transform::scale(-1.0f, 1.0f, 1.0f) *
               Transform::rotation(40.0f, 1.0f, 0.0f, 0.0f)},
      {os, Transform::translation(-0.2f, -0.5f, 0.5f) * Transform::scale(0.5f, 0.5f, 0.5f)},
      {ob, Transform::translation(-30.0f, 0.0f, -20.0f)},
      {os, Transform::translation(0.0f, 0.8f, -0.5f)},
  };
  std::uint32_t user = 11;
  for (const auto& [object, t] : places) {
    InstanceHandle h = kInvalidHandle;
    ASSERT_TRUE(scene->addInstance(object, t, user++, &h).ok());
  }
  ASSERT_TRUE(scene->setVisible(5, false).ok());
}

CameraBasis sceneView() {
  Camera c;
  c.eye = {0.5, 1.4, 4.2};
  c.target = {0.0, 0.0, 0.0};
  c.fov_deg = 45.0;
  c.width = kW;
  c.height = kH;
  c.near_depth = 0.5;  // the application's path needs a window-depth row
  c.far_depth = 30.0;
  return cameraBasis(c);
}

struct Fbo {
  GLuint fbo = 0, color = 0, depth = 0;
  std::uint32_t w = 0, h = 0;
  Fbo(std::uint32_t width, std::uint32_t height, GLenum depthFormat) : w(width), h(height) {
    glCreateTextures(GL_TEXTURE_2D, 1, &color);
    glTextureStorage2D(color, 1, GL_RGBA8, static_cast<GLsizei>(w), static_cast<GLsizei>(h));
    glCreateTextures(GL_TEXTURE_2D, 1, &depth);
    glTextureStorage2D(depth, 1, depthFormat, static_cast<GLsizei>(w), static_cast<GLsizei>(h));
    glCreateFramebuffers(1, &fbo);
    glNamedFramebufferTexture(fbo, GL_COLOR_ATTACHMENT0, color, 0);
    glNamedFramebufferTexture(fbo, depthFormat == GL_DEPTH24_STENCIL8 ? GL_DEPTH_STENCIL_ATTACHMENT : GL_DEPTH_ATTACHMENT,
                              depth, 0);
    EXPECT_EQ(glCheckNamedFramebufferStatus(fbo, GL_FRAMEBUFFER), static_cast<GLenum>(GL_FRAMEBUFFER_COMPLETE));
  }
  ~Fbo() {
    glDeleteFramebuffers(1, &fbo);
    glDeleteTextures(1, &color);
    glDeleteTextures(1, &depth);
  }
  void clear() {
    const float c[4] = {kClearRgb[0] / 255.0f, kClearRgb[1] / 255.0f, kClearRgb[2] / 255.0f, 1.0f}, one = 1.0f;
    glClearNamedFramebufferfv(fbo, GL_COLOR, 0, c);
    glClearNamedFramebufferfv(fbo, GL_DEPTH, 0, &one);
  }
  std::vector<std::uint8_t> rgba() const {
    std::vector<std::uint8_t> v(4 * static_cast<std::size_t>(w) * h);
    glGetTextureImage(color, 0, GL_RGBA, GL_UNSIGNED_BYTE, static_cast<GLsizei>(v.size()), v.data());
    return v;
  }
  std::vector<float> z() const {  // GL rows, bottom first
    std::vector<float> v(static_cast<std::size_t>(w) * h);
    glGetTextureImage(depth, 0, GL_DEPTH_COMPONENT, GL_FLOAT, static_cast<GLsizei>(4 * v.size()), v.data());
    return v;
  }
};

// Per-instance pixels and voxels and the totals of two stats; the number of differences.
std::uint64_t compareStats(const SceneStats& a, const SceneStats& b, const char* what) {
  std::uint64_t differ = 0;
  EXPECT_EQ(a.instances.size(), b.instances.size()) << what;
  for (std::size_t i = 0; i < std::min(a.instances.size(), b.instances.size()); ++i) {
    const InstanceStats &x = a.instances[i], &y = b.instances[i];
    std::printf("  %s, handle %u: pixels %llu / %llu, voxels %llu / %llu\n", what, x.handle,
                static_cast<unsigned long long>(x.pixels_covered), static_cast<unsigned long long>(y.pixels_covered),
                static_cast<unsigned long long>(x.voxels_drawn), static_cast<unsigned long long>(y.voxels_drawn));
    differ += x.handle != y.handle || x.pixels_covered != y.pixels_covered || x.voxels_drawn != y.voxels_drawn;
  }
  std::printf("  %s, totals: pixels %llu / %llu, voxels %llu / %llu, rays %llu / %llu\n", what,
              static_cast<unsigned long long>(a.total.pixels_covered),
              static_cast<unsigned long long>(b.total.pixels_covered),
              static_cast<unsigned long long>(a.total.voxels_drawn), static_cast<unsigned long long>(b.total.voxels_drawn),
              static_cast<unsigned long long>(a.total.rays), static_cast<unsigned long long>(b.total.rays));
  differ += a.total.pixels_covered != b.total.pixels_covered;
  differ += a.total.voxels_drawn != b.total.voxels_drawn;
  differ += a.total.rays != b.total.rays;
  return differ;
}

}  // namespace

class GlSceneMeasure : public ::testing::Test {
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
    gl::GlSceneOptions so;
    so.check_errors = true;
    Error err;
    r = GlSceneRenderer::create(so, &err);
    ASSERT_NE(r, nullptr) << err.message;
    makeScene(&scene);
  }
  void TearDown() override { r.reset(); }
  GlContext* ctx = nullptr;
  std::unique_ptr<GlContext::Binding> bind;
  std::unique_ptr<GlSceneRenderer> r;
  Scene scene;
};

// Cleared framebuffers (24-bit depth with stencil, and 32-bit float depth) at three LOD
// settings: the measured stats are the headless renderer's and the CPU's, and measuring does
// not change a byte of the picture or the depth buffer.
TEST_F(GlSceneMeasure, EqualsTheHeadlessAndCpuSceneRenderers) {
  std::string why;
  SceneRenderer* gl = test::sharedGlSceneRenderer(&why);
  ASSERT_NE(gl, nullptr) << why;
  std::unique_ptr<SceneRenderer> cpu = makeCpuSceneRenderer();
  const CameraBasis view = sceneView();
  struct Case {
    const char* name;
    double lambda;
    Transition transition;
    std::vector<double> lambdas;
  };
  const std::vector<Case> cases = {{"finest, discrete", 5.0, Transition::Discrete, {}},
                                   {"lambda 3.6, paper", 3.6, Transition::Paper, {}},
                                   {"per-instance lambdas, center", 0.0, Transition::Center, {5.0, 2.5, 4.3, 3.0, 5.0, 1.0}}};
  for (GLenum depthFormat : {GL_DEPTH24_STENCIL8, GL_DEPTH_COMPONENT32F}) {
    Fbo measured(kW, kH, depthFormat), plain(kW, kH, depthFormat);
    ASSERT_EQ(ctx->takeErrors(), "");
    for (const Case& c : cases) {
      SceneRenderOptions o;
      o.base.lambda = c.lambda;
      o.base.transition = c.transition;
      o.lambdas = c.lambdas;
      for (int k = 0; k < 3; ++k) o.base.background[k] = kClearRgb[k];
      GlTargets t;
      t.viewport = {0, 0, kW, kH};
      t.framebuffer = plain.fbo;
      plain.clear();
      SceneStats unmeasured;
      ASSERT_TRUE(r->renderScene(scene, view, o, t, &unmeasured).ok());
      t.framebuffer = measured.fbo;
      t.measure = true;
      measured.clear();
      SceneStats mine;
      const Error e = r->renderScene(scene, view, o, t, &mine);
      ASSERT_TRUE(e.ok()) << e.message;
      EXPECT_EQ(ctx->takeErrors(), "");
      EXPECT_EQ(unmeasured.total.pixels_covered, 0u);
      EXPECT_EQ(unmeasured.total.voxels_drawn, 0u);
      EXPECT_TRUE(measured.rgba() == plain.rgba() && measured.z() == plain.z()) << c.name << ": measuring changed the picture";

      Frame fg, fc;
      SceneStats sg, sc;
      ASSERT_TRUE(renderSceneToFrame(*gl, scene, view, o, &fg, &sg).ok());
      ASSERT_TRUE(renderSceneToFrame(*cpu, scene, view, o, &fc, &sc).ok());
      const std::string name = std::string(c.name) + (depthFormat == GL_DEPTH24_STENCIL8 ? ", D24S8" : ", D32F");
      std::printf("%s:\n", name.c_str());
      EXPECT_EQ(compareStats(mine, sg, (name + ": app FBO / headless").c_str()), 0u) << name;
      EXPECT_EQ(compareStats(mine, sc, (name + ": app FBO / CPU").c_str()), 0u) << name;
      EXPECT_GT(mine.total.pixels_covered, 3000u) << name;
      // The framebuffer shows a voxel exactly where a pixel was counted.
      const std::vector<std::uint8_t> px = measured.rgba();
      std::uint64_t shown = 0;
      for (std::size_t i = 0; i < px.size() / 4; ++i)
        shown += px[4 * i] != kClearRgb[0] || px[4 * i + 1] != kClearRgb[1] || px[4 * i + 2] != kClearRgb[2];
      EXPECT_EQ(shown, mine.total.pixels_covered) << name;
    }
  }
}

// A framebuffer larger than the view, its depth pre-filled with a ramp that hides part of each
// instance, an offset viewport and a scissor: the stats count viewport ∩ scissor only and equal
// the CPU's and the headless renderer's over targets holding the same depth.
TEST_F(GlSceneMeasure, OverPrefilledDepthWithViewportAndScissor) {
  std::string why;
  SceneRenderer* gl = test::sharedGlSceneRenderer(&why);
  ASSERT_NE(gl, nullptr) << why;
  std::unique_ptr<SceneRenderer> cpu = makeCpuSceneRenderer();
  const CameraBasis view = sceneView();
  const std::uint32_t fw = kW + 40, fh = kH + 30;
  Fbo f(fw, fh, GL_DEPTH_COMPONENT32F);
  f.clear();
  // Window depth ramp over x (GL rows bottom first): 0.85 at the left to 0.95 at the right; the
  // instances' window depths lie around 0.87..0.92.
  std::vector<float> ramp(static_cast<std::size_t>(fw) * fh);
  for (std::uint32_t y = 0; y < fh; ++y)
    for (std::uint32_t x = 0; x < fw; ++x) ramp[static_cast<std::size_t>(y) * fw + x] = 0.85f + 0.10f * static_cast<float>(x) / static_cast<float>(fw);
  glTextureSubImage2D(f.depth, 0, 0, 0, static_cast<GLsizei>(fw), static_cast<GLsizei>(fh), GL_DEPTH_COMPONENT, GL_FLOAT,
                      ramp.data());
  const std::vector<float> zGl = f.z();  // as GL holds it
  GlTargets t;
  t.framebuffer = f.fbo;
  t.viewport = {17, 9, kW, kH};
  t.scissor = {30, 20, 100, 70};
  t.measure = true;
  SceneRenderOptions o;
  o.base.lambda = 4.4;
  SceneStats mine;
  const Error e = r->renderScene(scene, view, o, t, &mine);
  ASSERT_TRUE(e.ok()) << e.message;
  EXPECT_EQ(ctx->takeErrors(), "");
  // The same depth in CPU targets (rows top first, y down): GL's viewport (17, 9) and scissor
  // (30, 20, 100, 70) are (17, fh - 9 - kH) and (30, fh - 20 - 70) there.
  std::vector<float> zCpu(zGl.size());
  for (std::uint32_t y = 0; y < fh; ++y)
    for (std::uint32_t x = 0; x < fw; ++x)
      zCpu[static_cast<std::size_t>(y) * fw + x] = zGl[static_cast<std::size_t>(fh - 1 - y) * fw + x];
  auto targetsOf = [&](std::vector<float>* z) {
    RenderTargets rt;
    rt.width = fw;
    rt.height = fh;
    rt.depth = z->data();
    rt.depth_stride = fw;
    rt.depth_mode = DepthMode::Window;
    rt.viewport = {17, static_cast<std::int32_t>(fh - 9 - kH), kW, kH};
    rt.scissor = {30, static_cast<std::int32_t>(fh - 20 - 70), 100, 70};
    return rt;
  };
  std::vector<float> z1 = zCpu, z2 = zCpu;
  SceneStats sc, sg;
  ASSERT_TRUE(cpu->renderScene(scene, view, o, targetsOf(&z1), &sc).ok());
  ASSERT_TRUE(gl->renderScene(scene, view, o, targetsOf(&z2), &sg).ok());
  EXPECT_EQ(compareStats(mine, sc, "ramp, viewport, scissor: app FBO / CPU"), 0u);
  EXPECT_EQ(compareStats(mine, sg, "ramp, viewport, scissor: app FBO / headless"), 0u);
  EXPECT_EQ(mine.total.rays, 100u * 70u);
  EXPECT_GT(mine.total.pixels_covered, 1000u);
  // Hidden by the ramp somewhere: fewer pixels than with a cleared depth buffer.
  f.clear();
  SceneStats cleared;
  ASSERT_TRUE(r->renderScene(scene, view, o, t, &cleared).ok());
  EXPECT_LT(mine.total.pixels_covered + 200, cleared.total.pixels_covered);
}

// With the depth test off every fragment is written, the last one drawn winning: the count is
// still what the framebuffer shows (here against the colour image, exactly).
TEST_F(GlSceneMeasure, CountsWhatTheFramebufferShowsWithoutDepthTest) {
  const CameraBasis view = sceneView();
  Fbo f(kW, kH, GL_DEPTH_COMPONENT32F);
  f.clear();
  GlTargets t;
  t.framebuffer = f.fbo;
  t.viewport = {0, 0, kW, kH};
  t.depth_test = false;
  t.measure = true;
  SceneRenderOptions o;
  o.base.lambda = 3.0;
  SceneStats st;
  ASSERT_TRUE(r->renderScene(scene, view, o, t, &st).ok());
  const std::vector<std::uint8_t> px = f.rgba();
  std::uint64_t shown = 0;
  for (std::size_t i = 0; i < px.size() / 4; ++i)
    shown += px[4 * i] != kClearRgb[0] || px[4 * i + 1] != kClearRgb[1] || px[4 * i + 2] != kClearRgb[2];
  EXPECT_GT(shown, 3000u);
  EXPECT_EQ(shown, st.total.pixels_covered);
  std::uint64_t sum = 0;
  for (const InstanceStats& is : st.instances) sum += is.pixels_covered;
  EXPECT_EQ(sum, st.total.pixels_covered);
  // The depth buffer is untouched (no test: no write), and the measuring pass's copy did not
  // write into it either.
  for (float z : f.z()) ASSERT_EQ(z, 1.0f);
  EXPECT_EQ(ctx->takeErrors(), "");
}

// A multisampled framebuffer: Unsupported, nothing drawn; without measure it draws as before.
TEST_F(GlSceneMeasure, MultisampledFramebufferIsRefused) {
  GLuint fbo = 0, rb[2] = {0, 0};
  glCreateRenderbuffers(2, rb);
  glNamedRenderbufferStorageMultisample(rb[0], 4, GL_RGBA8, kW, kH);
  glNamedRenderbufferStorageMultisample(rb[1], 4, GL_DEPTH_COMPONENT32F, kW, kH);
  glCreateFramebuffers(1, &fbo);
  glNamedFramebufferRenderbuffer(fbo, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, rb[0]);
  glNamedFramebufferRenderbuffer(fbo, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER, rb[1]);
  ASSERT_EQ(glCheckNamedFramebufferStatus(fbo, GL_FRAMEBUFFER), static_cast<GLenum>(GL_FRAMEBUFFER_COMPLETE));
  GlTargets t;
  t.framebuffer = fbo;
  t.viewport = {0, 0, kW, kH};
  t.measure = true;
  SceneRenderOptions o;
  o.base.lambda = 3.0;
  SceneStats st;
  const Error e = r->renderScene(scene, sceneView(), o, t, &st);
  EXPECT_EQ(e.code, ErrorCode::Unsupported);
  EXPECT_NE(e.message.find("single-sample"), std::string::npos) << e.message;
  t.measure = false;
  EXPECT_TRUE(r->renderScene(scene, sceneView(), o, t, &st).ok());
  EXPECT_EQ(ctx->takeErrors(), "");
  glDeleteFramebuffers(1, &fbo);
  glDeleteRenderbuffers(2, rb);
}
