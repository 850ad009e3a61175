// SceneLod (runtime/include/svo/runtime/scene_lod.h): per-instance LOD in object space, the scene
// budget (estimate, ordering by screen-space error), the slew limit on budget changes and camera
// cuts, instances coming and going, parameters changed at run time, the ms feedback, and
// fill-accurate per instance from the shared scene frame.
#include "shapes.h"
#include "svo/runtime/cpu_renderer.h"
#include "svo/runtime/scene.h"
#include "svo/runtime/scene_lod.h"

#include <glm/geometric.hpp>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <memory>

using namespace svo;
using namespace svo::runtime;

namespace {

std::shared_ptr<const SvoObject> shell(std::uint32_t res) {
  return std::make_shared<const SvoObject>(test::toObject(test::sphereShell(res), "sphere" + std::to_string(res)));
}

// 160x120, fov 40, from +z toward -z.
Camera sceneCamera(double z = 4.0, std::uint32_t w = 160, std::uint32_t h = 120) {
  Camera c;
  c.eye = {0.0, 0.0, z};
  c.target = {0.0, 0.0, z - 1.0};
  c.up = {0.0, 1.0, 0.0};
  c.fov_deg = 40.0;
  c.width = w;
  c.height = h;
  return c;
}

InstanceHandle add(Scene* s, ObjectHandle o, const Transform& t, std::uint32_t id) {
  InstanceHandle h = kInvalidHandle;
  EXPECT_FALSE(s->addInstance(o, t, id, &h));
  return h;
}

// Renders the scene at `lambdas` (Paper transition) into *frame; returns the stats.
SceneStats render(SceneRenderer& r, const Scene& s, const Camera& cam, const std::vector<double>& lambdas,
                  Frame* frame) {
  SceneRenderOptions o;
  o.lambdas = lambdas;
  SceneStats st;
  EXPECT_FALSE(renderSceneToFrame(r, s, cameraBasis(cam), o, frame, &st));
  return st;
}

const InstanceLod& inst(const SceneLodStats& st, InstanceHandle h) {
  for (const InstanceLod& i : st.instances)
    if (i.handle == h) return i;
  ADD_FAILURE() << "no instance " << h;
  return st.instances.front();
}

// Mean absolute difference of two sRGB8 images, per channel value in [0, 1].
double imageStep(const Frame& a, const Frame& b) {
  double s = 0.0;
  for (std::size_t i = 0; i < a.color.size(); ++i) s += std::fabs(double(a.color[i]) - double(b.color[i]));
  return s / (255.0 * static_cast<double>(a.color.size()));
}

// A row of instances of the 64^3 shell at depths 2..~20 in front of the camera.
struct Row {
  Scene scene;
  std::vector<InstanceHandle> h;
};
void buildRow(Row* row, std::shared_ptr<const SvoObject> obj, int n) {
  ObjectHandle o = 0;
  ASSERT_FALSE(row->scene.addObject(obj, &o));
  for (int i = 0; i < n; ++i) {
    const float z = -2.0f * std::pow(1.45f, static_cast<float>(i));
    const float x = (static_cast<float>(i % 3) - 1.0f) * 0.35f * std::fabs(z);
    row->h.push_back(add(&row->scene, o, Transform::translation(x, 0.0f, z), 100u + static_cast<std::uint32_t>(i)));
  }
}

}  // namespace

// The object camera of a rigid transform with uniform scale is the world view: an instance
// scaled by 2 at twice the distance gets the lambda of the unscaled one (every policy that is
// geometric), and its G, and the camera's rays map onto each other.
TEST(SceneLod, ObjectCameraIsTheWorldViewForSimilarities) {
  auto obj = shell(64);
  Scene a, b;
  ObjectHandle oa = 0, ob = 0;
  ASSERT_FALSE(a.addObject(obj, &oa));
  ASSERT_FALSE(b.addObject(obj, &ob));
  const Transform rot = Transform::rotation(30.0f, 0.0f, 1.0f, 0.0f);
  add(&a, oa, Transform::translation(0.2f, 0.0f, -3.0f) * rot, 1);
  add(&b, ob, Transform::translation(0.4f, 0.0f, -10.0f) * rot * Transform::scale(2.0f, 2.0f, 2.0f), 1);
  // Camera at z = 4: distances 7 and 14.
  const Camera cam = sceneCamera(4.0);
  for (LodPolicy pol : {LodPolicy::ScreenError, LodPolicy::FillApprox}) {
    SceneLodParams p;
    p.lod.policy = pol;
    SceneLod la(p), lb(p);
    std::vector<double> va, vb;
    SceneLodStats sa, sb;
    ASSERT_FALSE(la.evaluate(a, cam, nullptr, &va, &sa));
    ASSERT_FALSE(lb.evaluate(b, cam, nullptr, &vb, &sb));
    EXPECT_NEAR(va[0], vb[0], 1e-4) << lodPolicyName(pol);
    EXPECT_NEAR(sa.instances[0].geometric, sb.instances[0].geometric, 1e-4);
  }
  const Camera oc = SceneLod::objectCamera(cam, b.instance(0).to_object);
  const CameraBasis wb = cameraBasis(cam), obb = cameraBasis(oc);
  for (std::uint32_t y : {0u, 60u, 119u})
    for (std::uint32_t x : {0u, 80u, 159u}) {
      const glm::vec3 mapped = glm::normalize(b.instance(0).to_object.vector(wb.rayDirection(x, y)));
      const glm::vec3 own = glm::normalize(obb.rayDirection(x, y));
      EXPECT_NEAR(glm::length(mapped - own), 0.0f, 1e-5f) << x << "," << y;
    }
}

// The budget holds by the estimate, frame after frame (analytic on the first frame, scaled from
// the previous frame after); without a budget the lambdas are the controllers' targets; at the
// level drawn last frame (static camera) the estimate is the voxels counted.
TEST(SceneLod, BudgetRespectedByTheEstimate) {
  Row row;
  buildRow(&row, shell(64), 7);
  const Camera cam = sceneCamera(4.0);
  auto r = makeCpuSceneRenderer();
  SceneLodParams p;
  SceneLod lod(p);
  std::vector<double> lambdas;
  SceneLodStats st;
  Frame frame;
  ASSERT_FALSE(lod.evaluate(row.scene, cam, nullptr, &lambdas, &st));
  EXPECT_FALSE(st.budget_cut);
  for (const InstanceLod& i : st.instances) EXPECT_EQ(i.budgeted, i.target);
  SceneStats prev = render(*r, row.scene, cam, lambdas, &frame);
  ASSERT_FALSE(lod.evaluate(row.scene, cam, &prev, &lambdas, &st));
  for (const InstanceStats& is : prev.instances) {
    if (is.culled || is.voxels_drawn == 0) continue;
    EXPECT_EQ(lod.voxelEstimate(is.handle, is.lambda), static_cast<double>(is.voxels_drawn)) << is.handle;
  }
  const double full = st.est_voxels_target;
  ASSERT_GT(full, 1000.0);

  p.budget_voxels = static_cast<std::uint64_t>(full / 5.0);
  ASSERT_FALSE(lod.setParams(p));
  for (int f = 0; f < 20; ++f) {
    prev = render(*r, row.scene, cam, lambdas, &frame);
    ASSERT_FALSE(lod.evaluate(row.scene, cam, &prev, &lambdas, &st));
    EXPECT_TRUE(st.budget_cut);
    EXPECT_TRUE(st.budget_met);
    EXPECT_LE(st.est_voxels_budgeted, static_cast<double>(p.budget_voxels)) << "frame " << f;
    double sum = 0.0;
    for (const InstanceLod& i : st.instances) {
      EXPECT_LE(i.budgeted, i.target + 1e-12);
      sum += lod.voxelEstimate(i.handle, i.budgeted);
    }
    EXPECT_DOUBLE_EQ(sum, st.est_voxels_budgeted);
  }
  // Settled (slew done): the final lambdas are the budgeted ones and the frame drawn with them
  // stays near the budget (the estimate scales by 4 per level; the count is what was drawn).
  prev = render(*r, row.scene, cam, lambdas, &frame);
  EXPECT_LE(static_cast<double>(prev.total.voxels_drawn), 1.5 * static_cast<double>(p.budget_voxels));
  for (const InstanceLod& i : st.instances) EXPECT_NEAR(i.lambda, i.budgeted, 1e-9);
}

// Coarsening follows the screen-space error, smallest first. A near instance of a coarse
// object (16^3, clamped at its finest level, voxels about 5 px) and a far one of a fine object
// (its target at 1 px): a budget a little under the total coarsens only the far one; a tight
// budget brings both to the same error. Two instances of one object at different depths, both
// at 1 px, lose the same number of levels (equal log-error).
TEST(SceneLod, CoarsensWhereItCostsLeastErrorFirst) {
  auto coarse = shell(16);
  auto fine = shell(64);
  Scene s;
  ObjectHandle oc = 0, of = 0;
  ASSERT_FALSE(s.addObject(coarse, &oc));
  ASSERT_FALSE(s.addObject(fine, &of));
  const InstanceHandle hn = add(&s, oc, Transform::translation(-0.6f, 0.0f, 1.0f), 1);
  const InstanceHandle hf = add(&s, of, Transform::translation(0.8f, 0.0f, -12.0f), 2);
  const Camera cam = sceneCamera(4.0);
  SceneLodParams p;
  p.lod.max_lambda_step = 0.0;  // look at the budget's own answer
  SceneLod lod(p);
  std::vector<double> l;
  SceneLodStats st;
  ASSERT_FALSE(lod.evaluate(s, cam, nullptr, &l, &st));
  const InstanceLod n0 = inst(st, hn), f0 = inst(st, hf);
  ASSERT_EQ(n0.target, 4.0) << "near coarse instance clamped at its finest level";
  const double nearErr = std::exp2(n0.geometric - n0.target), farErr = std::exp2(f0.geometric - f0.target);
  ASSERT_GT(nearErr, 2.0);
  ASSERT_NEAR(farErr, 1.0, 1e-6);
  ASSERT_LT(f0.target, 6.0);

  p.budget_voxels = static_cast<std::uint64_t>(st.est_voxels_target - 0.3 * f0.est_voxels_target);
  ASSERT_FALSE(lod.setParams(p));
  ASSERT_FALSE(lod.evaluate(s, cam, nullptr, &l, &st));
  EXPECT_EQ(inst(st, hn).budgeted, n0.target) << "the near instance already shows big voxels";
  EXPECT_LT(inst(st, hf).budgeted, f0.target - 0.1);
  EXPECT_LT(std::exp2(inst(st, hf).geometric - inst(st, hf).budgeted), nearErr) << "stops before the near error";

  p.budget_voxels = static_cast<std::uint64_t>(0.2 * st.est_voxels_target);
  ASSERT_FALSE(lod.setParams(p));
  ASSERT_FALSE(lod.evaluate(s, cam, nullptr, &l, &st));
  ASSERT_TRUE(st.budget_met);
  ASSERT_GT(inst(st, hf).budgeted, 0.0) << "not clamped at the root (its error would be below e*)";
  const double en = std::exp2(inst(st, hn).geometric - inst(st, hn).budgeted);
  const double ef = std::exp2(inst(st, hf).geometric - inst(st, hf).budgeted);
  EXPECT_LT(inst(st, hn).budgeted, n0.target);
  EXPECT_NEAR(en / ef, 1.0, 1e-6) << "both at the budget's error e*";
  EXPECT_NEAR(en, st.error_px, 1e-6 * en);

  // Same object, two depths, both at 1 px: equal level reductions.
  Scene s2;
  ObjectHandle o2 = 0;
  ASSERT_FALSE(s2.addObject(fine, &o2));
  const InstanceHandle a = add(&s2, o2, Transform::translation(-0.5f, 0.0f, -4.0f), 1);
  const InstanceHandle b = add(&s2, o2, Transform::translation(1.5f, 0.0f, -14.0f), 2);
  SceneLodParams p2;
  p2.lod.max_lambda_step = 0.0;
  SceneLod lod2(p2);
  ASSERT_FALSE(lod2.evaluate(s2, cam, nullptr, &l, &st));
  ASSERT_LT(inst(st, a).target, 6.0);
  p2.budget_voxels = static_cast<std::uint64_t>(0.2 * st.est_voxels_target);
  ASSERT_FALSE(lod2.setParams(p2));
  ASSERT_FALSE(lod2.evaluate(s2, cam, nullptr, &l, &st));
  const double da = inst(st, a).target - inst(st, a).budgeted, db = inst(st, b).target - inst(st, b).budgeted;
  EXPECT_GT(da, 0.5);
  EXPECT_NEAR(da, db, 1e-6);
}

// Budget up and down on a static camera: every instance's lambda moves within the slew limit
// each frame (those on screen; an occluded one may jump), and the image changes gradually: over
// the 12 frames after each budget change the largest frame-to-frame step S_k (mean absolute
// difference) is at most 4 times the mean step (C of docs/LOD.md; a pop puts all the change in
// one frame, C = 12; measured worst 3.55, for a change of 1.2 levels that the slew spreads over
// 5 frames). The same run without the slew limit pops (worst C 12), so the limit holds it.
TEST(SceneLod, BudgetChangesOnAStaticCameraDoNotPop) {
  for (bool slew : {true, false}) {
    Row row;
    buildRow(&row, shell(64), 7);
    const Camera cam = sceneCamera(4.0);
    auto r = makeCpuSceneRenderer();
    SceneLodParams p;
    if (!slew) p.lod.max_lambda_step = 0.0;
    SceneLod lod(p);
    std::vector<double> l, last;
    SceneLodStats st;
    Frame frame, before;
    ASSERT_FALSE(lod.evaluate(row.scene, cam, nullptr, &l, &st));
    SceneStats prev = render(*r, row.scene, cam, l, &frame);
    for (int f = 0; f < 8; ++f) {  // settle
      ASSERT_FALSE(lod.evaluate(row.scene, cam, &prev, &l, &st));
      prev = render(*r, row.scene, cam, l, &frame);
    }
    const double full = st.est_voxels_target;
    double worstC = 0.0;
    for (double fraction : {0.08, 1.0, 0.3, 0.05, 0.0}) {
      p.budget_voxels = static_cast<std::uint64_t>(fraction * full);
      ASSERT_FALSE(lod.setParams(p));
      std::vector<double> steps;
      const std::vector<double> start = l;
      for (int f = 0; f < 12; ++f) {
        last = l;
        before = frame;
        ASSERT_FALSE(lod.evaluate(row.scene, cam, &prev, &l, &st));
        // Instances on screen in the frame the lambdas were evaluated against move within the
        // slew limit (an occluded one may jump: nothing of it is drawn).
        if (slew) {
          for (const InstanceStats& is : prev.instances)
            if (is.pixels_covered > 0) {
              EXPECT_LE(std::fabs(l[is.handle] - last[is.handle]), 0.25 + 1e-9) << fraction << " " << f;
            }
        }
        prev = render(*r, row.scene, cam, l, &frame);
        steps.push_back(imageStep(before, frame));
      }
      double moved = 0.0;
      for (const InstanceStats& is : prev.instances)
        if (is.pixels_covered > 0) moved = std::max(moved, std::fabs(l[is.handle] - start[is.handle]));
      double mx = 0.0, mean = 0.0;
      for (double s : steps) {
        mx = std::max(mx, s);
        mean += s / static_cast<double>(steps.size());
      }
      ASSERT_GT(mean, 0.0) << "budget " << fraction << " changed nothing";
      worstC = std::max(worstC, mx / mean);
      std::printf("[ measured ] budget %.2f: largest lambda change %.2f, C %.2f\n", fraction, moved, mx / mean);
    }
    if (slew) {
      EXPECT_LE(worstC, 4.0);
    } else {
      EXPECT_GT(worstC, 8.0);
    }
    std::printf("[ measured ] budget up/down, %s: worst C = %.2f\n", slew ? "slew 0.25" : "no slew", worstC);
  }
}

// A camera cut (near to far and back) with the budget on: within the slew limit every frame.
TEST(SceneLod, CameraCutWithTheBudgetOnIsSlewLimited) {
  Row row;
  buildRow(&row, shell(64), 5);
  auto r = makeCpuSceneRenderer();
  SceneLodParams p;
  p.budget_voxels = 4000;
  SceneLod lod(p);
  std::vector<double> l, last;
  SceneLodStats st;
  Frame frame;
  SceneStats prev;
  const SceneStats* pp = nullptr;
  int checked = 0;
  for (int f = 0; f < 40; ++f) {
    const Camera cam = sceneCamera(f < 10 || f >= 25 ? 4.0 : 30.0);
    last = l;
    ASSERT_FALSE(lod.evaluate(row.scene, cam, pp, &l, &st));
    if (pp) {
      // On screen in the previous frame: within the slew limit (one that was culled or fully
      // occluded may take its new lambda at once).
      for (const InstanceStats& is : pp->instances)
        if (is.pixels_covered > 0) {
          EXPECT_LE(std::fabs(l[is.handle] - last[is.handle]), 0.25 + 1e-9) << "frame " << f;
          ++checked;
        }
    }
    prev = render(*r, row.scene, cam, l, &frame);
    pp = &prev;
  }
  EXPECT_GT(checked, 100);
}

// Instances come and go: one controller per alive instance; a removed slot's lambda is 0; a
// slot reused by a new instance of another object starts afresh (no slew from the old one);
// instances that stay keep their smoothing.
TEST(SceneLod, InstancesAddedAndRemoved) {
  auto fine = shell(64);
  auto coarse = shell(16);
  Scene s;
  ObjectHandle of = 0, oc = 0;
  ASSERT_FALSE(s.addObject(fine, &of));
  ASSERT_FALSE(s.addObject(coarse, &oc));
  const InstanceHandle a = add(&s, of, Transform::translation(0.0f, 0.0f, -2.0f), 1);
  const InstanceHandle b = add(&s, of, Transform::translation(1.0f, 0.0f, -20.0f), 2);
  const InstanceHandle c = add(&s, of, Transform::translation(-1.0f, 0.0f, -8.0f), 3);
  SceneLod lod;
  std::vector<double> l;
  SceneLodStats st;
  Camera cam = sceneCamera(4.0);
  ASSERT_FALSE(lod.evaluate(s, cam, nullptr, &l, &st));
  EXPECT_EQ(lod.controllerCount(), 3u);
  const double la = l[a];
  ASSERT_FALSE(s.removeInstance(b));
  InstanceHandle d = add(&s, oc, Transform::translation(0.5f, 0.0f, 1.5f), 4);  // may reuse b's slot
  InstanceHandle e = add(&s, of, Transform::translation(0.0f, 1.0f, -6.0f), 5);
  ASSERT_FALSE(s.setVisible(c, false));
  cam = sceneCamera(3.0);  // a move that raises a's target a little
  ASSERT_FALSE(lod.evaluate(s, cam, nullptr, &l, &st));
  ASSERT_EQ(l.size(), s.instanceSlots());
  EXPECT_EQ(lod.controllerCount(), 4u);  // a, c (hidden, kept), d, e
  EXPECT_EQ(l[c], 0.0) << "hidden";
  EXPECT_FALSE(inst(st, c).evaluated);
  EXPECT_EQ(l[d], inst(st, d).target) << "new instance: its own target at once";
  EXPECT_EQ(l[e], inst(st, e).target);
  EXPECT_LE(std::fabs(l[a] - la), 0.25 + 1e-9);
  for (InstanceHandle h = 0; h < s.instanceSlots(); ++h)
    if (!s.instance(h).alive) {
      EXPECT_EQ(l[h], 0.0);
    }
  ASSERT_FALSE(s.removeInstance(a));
  ASSERT_FALSE(lod.evaluate(s, cam, nullptr, &l, &st));
  EXPECT_EQ(lod.controllerCount(), 3u);
  EXPECT_EQ(l[a], 0.0);
  (void)d;
}

// SceneLod::setParams keeps the smoothing: a pixel target of 1 -> 4 px ramps every instance
// down within the slew limit, with no recalibration; bad parameters change nothing.
TEST(SceneLod, SetParamsKeepsSmoothing) {
  Row row;
  buildRow(&row, shell(64), 5);
  const Camera cam = sceneCamera(4.0);
  SceneLodParams p;
  SceneLod lod(p);
  std::vector<double> l, last;
  SceneLodStats st;
  for (int f = 0; f < 5; ++f) ASSERT_FALSE(lod.evaluate(row.scene, cam, nullptr, &l, &st));
  const std::vector<double> settled = l;
  SceneLodParams bad = p;
  bad.budget_ms = -1.0;
  EXPECT_TRUE(lod.setParams(bad));
  bad = p;
  bad.lod.pixel_target = 0.0;
  EXPECT_TRUE(lod.setParams(bad));
  EXPECT_EQ(lod.params().lod.pixel_target, 1.0);
  p.lod.pixel_target = 4.0;
  ASSERT_FALSE(lod.setParams(p));
  for (int f = 0; f < 15; ++f) {
    last = l;
    ASSERT_FALSE(lod.evaluate(row.scene, cam, nullptr, &l, &st));
    for (const InstanceLod& i : st.instances) {
      EXPECT_FALSE(i.lod.flags & kLodCalibrated);
      EXPECT_LE(std::fabs(l[i.handle] - last[i.handle]), 0.25 + 1e-9);
    }
  }
  int lowered = 0;
  for (InstanceHandle h : row.h)
    if (settled[h] > 1.0) {
      EXPECT_NEAR(l[h], std::max(settled[h] - 2.0, 0.0), 0.2) << h;  // within the backlash (0.15)
      ++lowered;
    }
  EXPECT_GE(lowered, 2);
}

// The ms budget: while the measured frame time is over budget the voxel budget in force shrinks
// (by (budget / measured)^gain per frame, at most 2x), and grows back when under, never beyond
// twice the unbudgeted estimate. Fabricated frame times: the feedback is a pure function of them.
TEST(SceneLod, MillisecondBudgetFeedback) {
  Row row;
  buildRow(&row, shell(64), 5);
  const Camera cam = sceneCamera(4.0);
  SceneLodParams p;
  p.budget_ms = 10.0;
  SceneLod lod(p);
  std::vector<double> l;
  SceneLodStats st;
  ASSERT_FALSE(lod.evaluate(row.scene, cam, nullptr, &l, &st));
  const double full = st.est_voxels_target;
  EXPECT_NEAR(st.budget_voxels, full, 1e-6 * full);
  SceneStats fake;
  fake.total.render_ms = 40.0;  // 4x over: factor (1/4)^0.5 = 0.5 a frame
  double b = st.budget_voxels;
  for (int f = 0; f < 4; ++f) {
    ASSERT_FALSE(lod.evaluate(row.scene, cam, &fake, &l, &st));
    EXPECT_NEAR(st.budget_voxels, 0.5 * b, 1e-6 * b);
    b = st.budget_voxels;
  }
  EXPECT_TRUE(st.budget_cut);
  fake.total.render_ms = 2.5;  // 4x under: x2 a frame, up to 2x the unbudgeted estimate
  for (int f = 0; f < 10; ++f) ASSERT_FALSE(lod.evaluate(row.scene, cam, &fake, &l, &st));
  EXPECT_NEAR(st.budget_voxels, 2.0 * st.est_voxels_target, 1e-6 * st.budget_voxels);
  EXPECT_FALSE(st.budget_cut);
  p.budget_voxels = 1000;  // both: the smaller holds
  ASSERT_FALSE(lod.setParams(p));
  ASSERT_FALSE(lod.evaluate(row.scene, cam, &fake, &l, &st));
  EXPECT_EQ(st.budget_voxels, 1000.0);
}

// Fill-accurate per instance from the shared scene frame: each instance reads the pixels whose
// instance id is its user id. Two instances apart on screen give, frame by frame, the lambdas
// each gets in a scene of its own (same pixels, same pattern nodes).
TEST(SceneLod, FillAccurateReadsTheSceneFrame) {
  auto obj = shell(64);
  const Transform ta = Transform::translation(-1.1f, 0.0f, 0.0f);
  const Transform tb = Transform::translation(1.6f, 0.3f, -3.0f) * Transform::rotation(25.0f, 0.0f, 1.0f, 0.0f);
  Scene both, onlyA, onlyB;
  ObjectHandle o = 0;
  ASSERT_FALSE(both.addObject(obj, &o));
  ASSERT_FALSE(onlyA.addObject(obj, &o));
  ASSERT_FALSE(onlyB.addObject(obj, &o));
  const InstanceHandle a = add(&both, o, ta, 7), b = add(&both, o, tb, 9);
  add(&onlyA, o, ta, 7);
  add(&onlyB, o, tb, 9);
  SceneLodParams p;
  p.lod.policy = LodPolicy::FillAccurate;
  p.lod.reuse_previous_frame = true;
  CpuRenderer passes;  // first frame's calibration
  SceneLod lBoth(p, &passes), lA(p, &passes), lB(p, &passes);
  auto r = makeCpuSceneRenderer();
  Frame fBoth, fA, fB;
  SceneStats sBoth, sA, sB;
  std::vector<double> vBoth, vA, vB;
  SceneLodStats st;
  for (int f = 0; f < 12; ++f) {
    const Camera cam = sceneCamera(5.0 - 0.25 * f);  // a dolly: the levels change
    ASSERT_FALSE(lBoth.evaluate(both, cam, f ? &sBoth : nullptr, &vBoth, &st, f ? &fBoth : nullptr));
    if (f > 0) {
      EXPECT_TRUE(inst(st, a).lod.flags & kLodReusedFrame) << f;
      EXPECT_TRUE(inst(st, b).lod.flags & kLodReusedFrame) << f;
    }
    ASSERT_FALSE(lA.evaluate(onlyA, cam, f ? &sA : nullptr, &vA, nullptr, f ? &fA : nullptr));
    ASSERT_FALSE(lB.evaluate(onlyB, cam, f ? &sB : nullptr, &vB, nullptr, f ? &fB : nullptr));
    EXPECT_EQ(vBoth[a], vA[0]) << "frame " << f;
    EXPECT_EQ(vBoth[b], vB[0]) << "frame " << f;
    sBoth = render(*r, both, cam, vBoth, &fBoth);
    sA = render(*r, onlyA, cam, vA, &fA);
    sB = render(*r, onlyB, cam, vB, &fB);
  }
}
