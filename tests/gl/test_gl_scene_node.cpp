// Node granularity in the GL scene renderers (SceneRenderOptions::node_lods, sceneNodeLods;
// docs/GL.md "Node granularity"): per instance the raster pipeline's box list of that instance's
// node cut, from the eye in the object's space, as the CPU scene renderer draws it:
//  - makeGlSceneRenderer (headless) against the CPU scene renderer's node-granular render:
//    GlRender.PipelinesMatchCpu's bounds on the image (PSNR >= 40 dB, coverage differing on
//    <= 0.5% of pixels), per instance the same lambda, weight, drawn level and culling, pixels
//    within 0.5% of the image and distinct boxes within 2% (+2);
//  - GlSceneRenderer on the application's framebuffer with GlTargets::measure: per instance
//    stats within those bounds of the headless renderer's and the CPU's (its window depth, not
//    the headless renderer's exact t order, decides between fragments at nearly equal depths),
//    the same boxes drawn, the picture the unmeasured one;
//  - a constant function per instance draws the per-instance lambdas' frame (object
//    granularity), boxes drawn included; node-granular and object-granular instances mix;
//  - the CPU scene renderer's refusals (node_lod in base, a wrong count).
#include "gl_test_util.h"
#include "svo/runtime/gl/gl_scene_renderer.h"
#include "svo/runtime/image_metrics.h"
#include "svo/runtime/lod.h"
#include "svo/runtime/scene.h"
#include "svo/runtime/scene_lod.h"

#include <epoxy/gl.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <set>
#include <string>
#include <vector>

using namespace svo;
using namespace svo::runtime;
using svo::runtime::gl::GlContext;
using svo::runtime::gl::GlSceneRenderer;
using svo::runtime::gl::GlTargets;

namespace {

constexpr std::uint32_t kW = 160, kH = 120;

// test_gl_scene_measure.cpp's scene at resolution 64 (so that the cut mixes levels): a box and
// a sphere shell in six instances (rotations, non-uniform scale, a mirror, one far off to the
// side, one hidden).
void makeScene(Scene* scene) {
  auto box = std::make_shared<const SvoObject>(test::toObject(test::solidBox(64), "box64"));
  auto sphere = std::make_shared<const SvoObject>(test::toObject(test::sphereShell(64), "sphere64"));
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

// Close enough that the near instances reach the finest level and the far ones stay coarse.
Camera sceneCamera(double dolly) {
  Camera c;
  c.eye = glm::dvec3(0.5, 1.4, 4.2) * dolly;
  c.target = {0.0, 0.0, 0.0};
  c.fov_deg = 45.0;
  c.width = kW;
  c.height = kH;
  c.near_depth = 0.2;  // the application's path needs a window-depth row
  c.far_depth = 60.0;
  return c;
}

std::vector<NodeLod> nodeLods(const Scene& scene, const Camera& cam, double pixelTarget) {
  LodParams lp;
  lp.policy = LodPolicy::ScreenError;
  lp.pixel_target = pixelTarget;
  std::vector<NodeLod> out;
  EXPECT_EQ(sceneNodeLods(scene, lp, cam, &out).message, "");
  return out;
}

// Stats of two scene renderers: per instance the same split and culling, pixels and distinct
// boxes within PipelinesMatchCpu's bounds (`exact`: equal).
void expectStatsMatch(const SceneStats& sr, const SceneStats& sf, bool exact, const std::string& what) {
  const double n = static_cast<double>(kW) * kH;
  EXPECT_EQ(sf.instances.size(), sr.instances.size()) << what;
  for (std::size_t i = 0; i < std::min(sf.instances.size(), sr.instances.size()); ++i) {
    const InstanceStats &a = sf.instances[i], &b = sr.instances[i];
    const std::string w = what + ", handle " + std::to_string(b.handle);
    EXPECT_EQ(a.handle, b.handle) << w;
    EXPECT_EQ(a.culled, b.culled) << w;
    EXPECT_EQ(a.drawn_level, b.drawn_level) << w;
    EXPECT_DOUBLE_EQ(a.lambda, b.lambda) << w;
    EXPECT_DOUBLE_EQ(a.weight, b.weight) << w;
    if (exact) {
      EXPECT_EQ(a.pixels_covered, b.pixels_covered) << w;
      EXPECT_EQ(a.voxels_drawn, b.voxels_drawn) << w;
    } else {
      EXPECT_NEAR(static_cast<double>(a.pixels_covered), static_cast<double>(b.pixels_covered), 0.005 * n) << w;
      EXPECT_NEAR(static_cast<double>(a.voxels_drawn), static_cast<double>(b.voxels_drawn),
                  0.02 * static_cast<double>(b.voxels_drawn) + 2.0)
          << w;
    }
  }
}

// Frames and stats of two scene renderers: the image within PipelinesMatchCpu's bounds and
// expectStatsMatch. Returns whether the images are identical.
bool expectSceneMatches(const Frame& ref, const SceneStats& sr, const Frame& f, const SceneStats& sf,
                        const std::string& what) {
  const double n = static_cast<double>(kW) * kH;
  const PixelDiff pd = comparePixels(ref, f, 1);
  EXPECT_GT(pd.covered_union, 2000u) << what;
  EXPECT_GE(psnrSrgb(ref, f), 40.0) << what;
  EXPECT_LE(static_cast<double>(pd.coverage_differ), 0.005 * n) << what;
  expectStatsMatch(sr, sf, false, what);
  return pd.pixels_differ == 0 && pd.coverage_differ == 0;
}

}  // namespace

class GlSceneNode : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string why;
    ctx = test::sharedAppContext(&why);
    if (ctx == nullptr) {
      if (test::requireGl()) FAIL() << "SVO_REQUIRE_GL=1 but: " << why;
      GTEST_SKIP() << "no OpenGL 4.5 context: " << why;
    }
    headless = test::sharedGlSceneRenderer(&why);
    ASSERT_NE(headless, nullptr) << why;
    makeScene(&scene);
  }
  GlContext* ctx = nullptr;
  SceneRenderer* headless = nullptr;
  Scene scene;
};

// Two distances, two pixel targets, paper, center and discrete: the headless GL scene renderer
// against the CPU's, and the application-framebuffer renderer's measured stats against the
// headless renderer's.
TEST_F(GlSceneNode, MatchesCpuSceneRendererWithStats) {
  std::unique_ptr<SceneRenderer> cpu = makeCpuSceneRenderer();
  GlContext::Binding bind(*ctx);
  ASSERT_TRUE(bind.ok()) << bind.error();
  gl::GlSceneOptions gso;
  gso.check_errors = true;
  Error err;
  std::unique_ptr<GlSceneRenderer> app = GlSceneRenderer::create(gso, &err);
  ASSERT_NE(app, nullptr) << err.message;
  GLuint fbo = 0, color = 0, depth = 0;
  glCreateTextures(GL_TEXTURE_2D, 1, &color);
  glTextureStorage2D(color, 1, GL_RGBA8, kW, kH);
  glCreateTextures(GL_TEXTURE_2D, 1, &depth);
  glTextureStorage2D(depth, 1, GL_DEPTH_COMPONENT32F, kW, kH);
  glCreateFramebuffers(1, &fbo);
  glNamedFramebufferTexture(fbo, GL_COLOR_ATTACHMENT0, color, 0);
  glNamedFramebufferTexture(fbo, GL_DEPTH_ATTACHMENT, depth, 0);
  auto drawApp = [&](const CameraBasis& view, const SceneRenderOptions& o, bool measure, SceneStats* st,
                     std::vector<std::uint8_t>* px) {
    const float c[4] = {0, 0, 0, 1}, one = 1.0f;
    glClearNamedFramebufferfv(fbo, GL_COLOR, 0, c);
    glClearNamedFramebufferfv(fbo, GL_DEPTH, 0, &one);
    GlTargets t;
    t.framebuffer = fbo;
    t.viewport = {0, 0, kW, kH};
    t.measure = measure;
    const Error e = app->renderScene(scene, view, o, t, st);
    EXPECT_TRUE(e.ok()) << e.message;
    px->resize(4 * static_cast<std::size_t>(kW) * kH);
    glGetTextureImage(color, 0, GL_RGBA, GL_UNSIGNED_BYTE, static_cast<GLsizei>(px->size()), px->data());
  };
  int cases = 0, identical = 0, mixed = 0, apps = 0;
  for (double dolly : {0.45, 1.0}) {
    const Camera cam = sceneCamera(dolly);
    const CameraBasis view = cameraBasis(cam);
    for (double p : {1.0, 3.0}) {
      for (Transition tr : {Transition::Paper, Transition::Center, Transition::Discrete}) {
        SceneRenderOptions o;
        o.base.transition = tr;
        o.node_lods = nodeLods(scene, cam, p);
        const std::string what = "dolly " + std::to_string(dolly) + " p " + std::to_string(p) + " " + transitionName(tr);
        Frame fc, fg;
        SceneStats sc, sg;
        ASSERT_TRUE(renderSceneToFrame(*cpu, scene, view, o, &fc, &sc).ok()) << what;
        const Error e = renderSceneToFrame(*headless, scene, view, o, &fg, &sg);
        ASSERT_TRUE(e.ok()) << what << ": " << e.message;
        ++cases;
        identical += expectSceneMatches(fc, sc, fg, sg, what + ", headless / CPU");
        std::set<std::uint32_t> shown;
        for (std::size_t i = 0; i < fg.ids.size(); ++i) {
          if (!fg.coverage[i]) continue;
          // Ids are per object: the pixel's instance (user ids 11.. in handle order) names it.
          const InstanceRecord& in = scene.instance(fg.instance_ids[i] - 11);
          shown.insert(scene.object(in.object).nodeIds().level(fg.ids[i]));
        }
        mixed += shown.size() >= 2;
        // The application's framebuffer: measured stats as the headless renderer's, the
        // picture as unmeasured.
        SceneStats plain, measured;
        std::vector<std::uint8_t> pxPlain, pxMeasured;
        drawApp(view, o, false, &plain, &pxPlain);
        drawApp(view, o, true, &measured, &pxMeasured);
        EXPECT_EQ(ctx->takeErrors(), "") << what;
        EXPECT_TRUE(pxPlain == pxMeasured) << what << ": measuring changed the picture";
        // (The application's window depth, not the headless renderer's exact t order, decides
        // between fragments at nearly equal depths: a box more or less, a pixel more or less.)
        expectStatsMatch(sg, measured, false, what + ", app FBO / headless");
        expectStatsMatch(sc, measured, false, what + ", app FBO / CPU");
        apps += measured.total.voxels_drawn == sg.total.voxels_drawn &&
                measured.total.pixels_covered == sg.total.pixels_covered;
        EXPECT_EQ(measured.total.nodes_visited, sg.total.nodes_visited) << what;
        EXPECT_GT(sg.total.nodes_visited, 0u) << what;
        EXPECT_EQ(sg.total.lambda, sc.total.lambda) << what;
        EXPECT_EQ(sg.total.level, sc.total.level) << what;
        EXPECT_EQ(sg.total.weight, sc.total.weight) << what;
        EXPECT_EQ(sg.total.drawn_level, sc.total.drawn_level) << what;
      }
    }
  }
  std::printf("GL scene, node granularity: %d of %d headless images identical to the CPU's, %d mixing levels; "
              "application framebuffer's measured pixels and boxes equal to the headless renderer's in %d\n",
              identical, cases, mixed, apps);
  EXPECT_GE(mixed, cases / 2);
  glDeleteFramebuffers(1, &fbo);
  glDeleteTextures(1, &color);
  glDeleteTextures(1, &depth);
}

// A constant function per instance is that instance's lambda at object granularity: the same
// frame and statistics (boxes drawn included) as SceneRenderOptions::lambdas; with only some
// instances node-granular the others keep their lambdas. On llvmpipe bit for bit (see
// GlNodeLod.ConstantFunctionIsObjectGranularity), elsewhere at most 0.05% of pixels.
TEST_F(GlSceneNode, ConstantFunctionIsObjectGranularity) {
  const bool exact = test::glRenderer() != nullptr &&
                     test::glRenderer()->contextInfo().renderer.find("llvmpipe") != std::string::npos;
  const Camera cam = sceneCamera(0.6);
  const CameraBasis view = cameraBasis(cam);
  const std::vector<double> lambdas = {5.3, 2.5, 4.0, 3.75, 6.0, 1.0};
  for (Transition tr : {Transition::Paper, Transition::Discrete}) {
    for (int mixedCase = 0; mixedCase < 2; ++mixedCase) {
      SceneRenderOptions obj;
      obj.base.transition = tr;
      obj.lambdas = lambdas;
      SceneRenderOptions node = obj;
      node.node_lods.resize(lambdas.size());
      for (std::size_t i = 0; i < lambdas.size(); ++i) {
        if (mixedCase == 1 && i % 2 == 1) continue;  // those keep their lambda
        node.node_lods[i].enabled = true;
        node.node_lods[i].form = NodeLodForm::Constant;
        node.node_lods[i].a = lambdas[i];
      }
      Frame want, got;
      SceneStats sw, sg;
      ASSERT_TRUE(renderSceneToFrame(*headless, scene, view, obj, &want, &sw).ok());
      const Error e = renderSceneToFrame(*headless, scene, view, node, &got, &sg);
      ASSERT_TRUE(e.ok()) << e.message;
      const std::string what = std::string(transitionName(tr)) + (mixedCase ? ", mixed" : ", all node");
      if (exact) {
        EXPECT_TRUE(got.color == want.color && got.ids == want.ids && got.coverage == want.coverage) << what;
        EXPECT_EQ(sg.total.nodes_visited, sw.total.nodes_visited) << what;
        EXPECT_EQ(sg.total.voxels_drawn, sw.total.voxels_drawn) << what;
        EXPECT_EQ(sg.total.pixels_covered, sw.total.pixels_covered) << what;
      } else {
        const PixelDiff pd = comparePixels(want, got, 0);
        EXPECT_LE(static_cast<double>(pd.pixels_differ + pd.coverage_differ), 0.0005 * kW * kH) << what;
      }
      ASSERT_EQ(sg.instances.size(), sw.instances.size());
      for (std::size_t i = 0; i < sg.instances.size(); ++i) {
        EXPECT_EQ(sg.instances[i].drawn_level, sw.instances[i].drawn_level) << what << " " << i;
        if (exact) {
          EXPECT_EQ(sg.instances[i].nodes_visited, sw.instances[i].nodes_visited) << what << " " << i;
        }
      }
    }
  }
}

// The CPU scene renderer's refusals: node_lod in base (per instance only) and a node_lods
// count other than the instance slots are InvalidArgument, and nothing is drawn.
TEST_F(GlSceneNode, RefusesWhatTheCpuRefuses) {
  const Camera cam = sceneCamera(1.0);
  const CameraBasis view = cameraBasis(cam);
  std::unique_ptr<SceneRenderer> cpu = makeCpuSceneRenderer();
  SceneRenderOptions base;
  base.base.node_lod.enabled = true;
  SceneRenderOptions count;
  count.node_lods.resize(2);
  for (const SceneRenderOptions* o : {&base, &count}) {
    Frame fg, fc;
    SceneStats sg, sc;
    const Error eg = renderSceneToFrame(*headless, scene, view, *o, &fg, &sg);
    const Error ec = renderSceneToFrame(*cpu, scene, view, *o, &fc, &sc);
    EXPECT_EQ(eg.code, ErrorCode::InvalidArgument) << eg.message;
    EXPECT_EQ(eg.message, ec.message);
  }
}
