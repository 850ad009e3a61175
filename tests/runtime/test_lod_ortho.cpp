// LOD for orthographic cameras (docs/LOD.md, "Policies"): a voxel of edge h covers
// h H / ortho_height pixels at every depth, so the geometric policies follow the zoom and ignore
// the distance, the fill policies measure with parallel rays, and scenes seen through an
// orthographic camera (an engine's map or shadow view) get their LOD and budget.
#include "test_lod_util.h"

#include "svo/runtime/scene.h"
#include "svo/runtime/scene_lod.h"

#include <gtest/gtest.h>

#include <cmath>
#include <memory>

using namespace svo;
using namespace svo::runtime;
using namespace svo::lodtest;

namespace {

// A call's message ("" on success), for assertions that print it.
std::string msg(const Error& e) { return e.message; }

Camera orthoCamera(const SvoObject& obj, double dist, double height, std::uint32_t w = 160, std::uint32_t h = 120) {
  Camera c = atDistance(obj, dist, glm::dvec3(0.3, 0.4, 1.0), w, h);
  c.projection = Projection::Orthographic;
  c.ortho_height = height;
  return c;
}

}  // namespace

// Screen error and the log2 distance form: lambda = log2(S H / (ortho_height p)), whatever the
// distance; halving the height is one level finer; the same footprint as a perspective camera
// whose frustum is ortho_height tall at the bounds' nearest depth gives the same lambda.
TEST(LodOrtho, GeometricPoliciesFollowTheZoomNotTheDistance) {
  SvoObject obj = test::toObject(test::solidBox(64), "box64");
  const double S = obj.cellSize(0);
  for (double p : {1.0, 2.0}) {
    LodParams lp;
    lp.pixel_target = p;
    lp.distance.form = DistanceForm::Log2;
    LodController c(obj, lp);
    ASSERT_EQ(c.error(), "");
    const Camera a = orthoCamera(obj, 5.0, 40.0 * S);
    const double expect = std::log2(S * 120.0 / (40.0 * S * p));
    EXPECT_NEAR(c.screenErrorLambda(a), expect, 1e-9) << p;
    EXPECT_NEAR(c.distanceLambda(a), expect, 1e-9) << p;
    Camera far = a;
    far.eye = far.target + (a.eye - a.target) * 50.0;
    EXPECT_NEAR(c.screenErrorLambda(far), expect, 1e-9) << "distance must not matter";
    Camera zoom = a;
    zoom.ortho_height *= 0.5;
    EXPECT_NEAR(c.screenErrorLambda(zoom), expect + 1.0, 1e-9);
    // Perspective camera at the same footprint at the nearest depth of the bounds.
    Camera persp = a;
    persp.projection = Projection::Perspective;
    const Bounds b = obj.bounds();
    const glm::dvec3 f = glm::normalize(persp.target - persp.eye);
    double zmin = 1e30;
    for (int k = 0; k < 8; ++k) {
      const glm::dvec3 q((k & 1) ? b.max.x : b.min.x, (k & 2) ? b.max.y : b.min.y, (k & 4) ? b.max.z : b.min.z);
      zmin = std::min(zmin, glm::dot(q - persp.eye, f));
    }
    persp.fov_deg = 2.0 * std::atan(a.ortho_height / (2.0 * zmin)) * 180.0 / M_PI;
    EXPECT_NEAR(c.screenErrorLambda(persp), c.screenErrorLambda(a), 1e-6);
  }
}

// The bounds' projection is the parallel one: the covered pixels of a render lie inside it and
// fill most of it for a box seen face on, and it does not shrink with distance.
TEST(LodOrtho, ObjectPixelsAreTheParallelProjection) {
  SvoObject obj = test::toObject(test::solidBox(32), "box32");
  LodController c(obj, LodParams{});
  ASSERT_EQ(c.error(), "");
  Camera cam = frontCamera(obj.bounds(), 160, 120, 40.0);
  cam.projection = Projection::Orthographic;
  const Bounds b = obj.bounds();
  cam.ortho_height = 2.0 * (b.max.y - b.min.y);
  const std::uint64_t px = c.objectPixels(cam);
  // Box extent x: (bmax - bmin) * H / ortho_height pixels; y: half the image.
  const double ex = (b.max.x - b.min.x) * 120.0 / cam.ortho_height, ey = 60.0;
  EXPECT_NEAR(static_cast<double>(px), ex * ey, 2.0 * (ex + ey) + 4.0);
  Camera far = cam;
  far.eye = far.target + (cam.eye - cam.target) * 20.0;
  EXPECT_EQ(c.objectPixels(far), px);
  CpuRenderer cpu;
  RenderOptions o;
  o.lambda = obj.finestLevel();
  Frame f;
  ASSERT_EQ(msg(cpu.render(obj, cam, o, &f)), "");
  std::uint64_t covered = 0;
  for (std::uint8_t v : f.coverage) covered += v;
  EXPECT_LE(covered, px);
  EXPECT_GT(static_cast<double>(covered), 0.5 * static_cast<double>(px));
}

// Fill-approx and fill-accurate under a zoom with the footprint of LodStability.DollyInIsMonotone's
// dolly (ortho_height = the perspective frustum's height at the dolly's distance, 70 frames,
// rendering each frame at the lambda it returned): every call succeeds, lambda ends more than two
// levels finer and stays within 1.5 levels of screen error; fill-approx never moves against the
// zoom. Fill-accurate steps back once, by 0.068 levels at frame 33 (measured): its nearest pixel
// falls on a level-4 node that shows 1 px (a sliver) instead of the 5 px of the node before, its
// target drops to 4.0 and the backlash (0.7 levels for the fill policies) pulls lambda from 4.768
// to 4.7. The perspective dolly's nearest pixels miss such slivers; the bound here is 0.1 level
// and at most two reversals.
TEST(LodOrtho, FillPoliciesFollowAZoom) {
  SvoObject obj = test::toObject(test::sphereShell(64), "sphere64");
  CpuRenderer cpu;
  const double tanY = std::tan(20.0 * M_PI / 180.0);  // atDistance's fov 40
  for (LodPolicy policy : {LodPolicy::FillApprox, LodPolicy::FillAccurate}) {
    LodParams lp;
    lp.policy = policy;
    LodController c(obj, lp, &cpu);
    ASSERT_EQ(c.error(), "");
    double first = -1.0, last = -1.0, prevLambda = -1.0;
    std::vector<double> lambdas;
    Frame prev;
    bool havePrev = false;
    for (int k = 0; k < 70; ++k) {
      const double d = 50.0 * std::pow(0.955, k);
      const Camera cam = orthoCamera(obj, d, 2.0 * d * tanY);
      double lambda = -1.0;
      LodStats st;
      ASSERT_EQ(msg(c.evaluate(cam, havePrev ? &prev : nullptr, &lambda, &st)), "")
          << lodPolicyName(policy) << " frame " << k;
      if (prevLambda >= 0.0) {
        const double slack = policy == LodPolicy::FillApprox ? 1e-9 : 0.1;
        EXPECT_GE(lambda, prevLambda - slack) << lodPolicyName(policy) << " frame " << k;
      }
      lambdas.push_back(lambda);
      EXPECT_LE(std::fabs(lambda - c.screenErrorLambda(cam)), 1.5) << lodPolicyName(policy) << " frame " << k;
      if (k == 0) first = lambda;
      last = lambda;
      prevLambda = lambda;
      RenderOptions o;
      o.lambda = lambda;
      ASSERT_EQ(msg(cpu.render(obj, cam, o, &prev)), "");
      havePrev = true;
    }
    EXPECT_GT(last - first, 2.0) << lodPolicyName(policy);
    EXPECT_LE(reversals(lambdas), policy == LodPolicy::FillApprox ? 0 : 2) << lodPolicyName(policy);
  }
}

// A switch between the projections at a fixed image size recalibrates (as a new fov does); a
// new ortho_height does not (it is the parallel view's dolly).
TEST(LodOrtho, ProjectionSwitchRecalibratesAZoomDoesNot) {
  SvoObject obj = test::toObject(test::sphereShell(64), "sphere64");
  CpuRenderer cpu;
  LodParams lp;
  lp.policy = LodPolicy::FillApprox;
  LodController c(obj, lp, &cpu);
  ASSERT_EQ(c.error(), "");
  Camera cam = orthoCamera(obj, 4.0, 3.0);
  double lambda = 0.0;
  LodStats st;
  ASSERT_EQ(msg(c.evaluate(cam, nullptr, &lambda, &st)), "");
  EXPECT_TRUE(st.flags & kLodCalibrated);
  ASSERT_EQ(msg(c.evaluate(cam, nullptr, &lambda, &st)), "");
  EXPECT_FALSE(st.flags & kLodCalibrated);
  cam.ortho_height = 2.9;
  ASSERT_EQ(msg(c.evaluate(cam, nullptr, &lambda, &st)), "");
  EXPECT_FALSE(st.flags & kLodCalibrated) << "a new ortho_height";
  cam.projection = Projection::Perspective;
  ASSERT_EQ(msg(c.evaluate(cam, nullptr, &lambda, &st)), "");
  EXPECT_TRUE(st.flags & kLodCalibrated) << "orthographic -> perspective";
  ASSERT_EQ(msg(c.evaluate(cam, nullptr, &lambda, &st)), "");
  EXPECT_FALSE(st.flags & kLodCalibrated);
  cam.projection = Projection::Orthographic;
  ASSERT_EQ(msg(c.evaluate(cam, nullptr, &lambda, &st)), "");
  EXPECT_TRUE(st.flags & kLodCalibrated) << "perspective -> orthographic";
}

// A scene through an orthographic camera: SceneLod evaluates every instance (it failed before),
// nearer and farther instances of one object get the same lambda (the footprint does not depend
// on depth), and a voxel budget holds.
TEST(LodOrtho, SceneLodWithAnOrthographicCamera) {
  auto obj = std::make_shared<SvoObject>(test::toObject(test::sphereShell(64), "sphere64"));
  Scene scene;
  ObjectHandle oh = 0;
  ASSERT_FALSE(scene.addObject(obj, &oh));
  for (int i = 0; i < 4; ++i) {
    InstanceHandle ih = 0;
    ASSERT_FALSE(scene.addInstance(oh, Transform::translation(2.5f * static_cast<float>(i) - 3.75f, 0.0f,
                                                              -6.0f * static_cast<float>(i)),
                                   static_cast<std::uint32_t>(i + 1), &ih));
  }
  Camera cam;
  cam.eye = glm::dvec3(0.0, 0.0, 10.0);
  cam.target = glm::dvec3(0.0, 0.0, 0.0);
  cam.up = glm::dvec3(0.0, 1.0, 0.0);
  cam.width = 320;
  cam.height = 120;
  cam.projection = Projection::Orthographic;
  cam.ortho_height = 4.0;
  cam.far_depth = 100.0;
  SceneLodParams sp;
  sp.lod.policy = LodPolicy::ScreenError;
  SceneLod lod(sp);
  std::vector<double> lambdas;
  SceneLodStats st;
  ASSERT_EQ(msg(lod.evaluate(scene, cam, nullptr, &lambdas, &st)), "");
  ASSERT_EQ(lambdas.size(), 4u);
  for (int i = 1; i < 4; ++i) EXPECT_NEAR(lambdas[i], lambdas[0], 1e-9) << i;
  EXPECT_NEAR(lambdas[0], std::log2(obj->cellSize(0) * 120.0 / 4.0), 1e-6);
  // A budget of a quarter of the unbudgeted estimate binds and is met by the estimate.
  const double unbudgeted = st.est_voxels_target;
  ASSERT_GT(unbudgeted, 0.0);
  sp.budget_voxels = static_cast<std::uint64_t>(unbudgeted / 4.0);
  SceneLod budgeted(sp);
  ASSERT_EQ(msg(budgeted.evaluate(scene, cam, nullptr, &lambdas, &st)), "");
  EXPECT_TRUE(st.budget_cut);
  EXPECT_TRUE(st.budget_met);
  EXPECT_LE(st.est_voxels_budgeted, static_cast<double>(sp.budget_voxels));
  for (int i = 0; i < 4; ++i) EXPECT_LT(lambdas[i], std::log2(obj->cellSize(0) * 120.0 / 4.0)) << i;
}
