// Scenes (scene.h): transforms, the instance table, the BVH, the CPU scene renderer against the
// single-object renderer (identity and rigid transforms), occlusion between instances, caller-
// owned targets (stride, viewport, scissor, depth test, window depth) and the general camera
// (orthographic, off-centre, jitter, matrices).
#include "shapes.h"
#include "svo/runtime/cpu_renderer.h"
#include "svo/runtime/scene.h"

#include <glm/geometric.hpp>
#include <glm/gtc/matrix_transform.hpp>
#include <glm/gtc/type_ptr.hpp>
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <memory>
#include <set>

using namespace svo;
using namespace svo::runtime;

namespace {

std::shared_ptr<const SvoObject> sphere() {
  static std::shared_ptr<const SvoObject> obj =
      std::make_shared<const SvoObject>(test::toObject(test::sphereShell(64), "sphere"));
  return obj;
}
std::shared_ptr<const SvoObject> box() {
  static std::shared_ptr<const SvoObject> obj =
      std::make_shared<const SvoObject>(test::toObject(test::solidBox(32), "box"));
  return obj;
}

// A camera whose eye and target are exact floats (so moving it by a power-of-two translation is
// exact in float too).
Camera testCamera(std::uint32_t w = 96, std::uint32_t h = 72) {
  Camera c;
  c.eye = {1.5, 1.25, 3.0};
  c.target = {0.0, 0.0, 0.0};
  c.up = {0.0, 1.0, 0.0};
  c.fov_deg = 40.0;
  c.width = w;
  c.height = h;
  return c;
}

struct SceneFrame {
  Frame frame;
  SceneStats stats;
};

SceneFrame renderScene(const Scene& scene, const Camera& cam, const RenderOptions& o,
                       std::vector<double> lambdas = {}) {
  auto r = makeCpuSceneRenderer();
  SceneRenderOptions so;
  so.base = o;
  so.lambdas = std::move(lambdas);
  SceneFrame out;
  const Error e = renderSceneToFrame(*r, scene, cameraBasis(cam), so, &out.frame, &out.stats);
  EXPECT_FALSE(e) << e.message;
  return out;
}

Frame renderObject(const SvoObject& obj, const Camera& cam, const RenderOptions& o) {
  CpuRenderer r;
  Frame f;
  const std::string e = r.render(obj, cam, o, &f).message;
  EXPECT_TRUE(e.empty()) << e;
  return f;
}

glm::dvec3 apply(const Transform& t, const glm::dvec3& p, bool point) {
  const double w = point ? 1.0 : 0.0;
  return {t.m[0] * p.x + t.m[4] * p.y + t.m[8] * p.z + t.m[12] * w,
          t.m[1] * p.x + t.m[5] * p.y + t.m[9] * p.z + t.m[13] * w,
          t.m[2] * p.x + t.m[6] * p.y + t.m[10] * p.z + t.m[14] * w};
}

// The old workaround: the camera moved by the inverse of the instance transform.
Camera cameraInObject(const Camera& c, const Transform& toWorld) {
  const Transform inv = toWorld.inverse();
  Camera o = c;
  o.eye = apply(inv, c.eye, true);
  o.target = apply(inv, c.target, true);
  o.up = apply(inv, c.up, false);
  return o;
}

std::size_t countDiff(const std::vector<std::uint8_t>& a, const std::vector<std::uint8_t>& b) {
  std::size_t n = 0;
  for (std::size_t i = 0; i < std::min(a.size(), b.size()); ++i) n += a[i] != b[i];
  return n;
}

}  // namespace

// ---- Transform -----------------------------------------------------------------------------

TEST(Transform, ComposesInvertsAndValidates) {
  const Transform t = Transform::translation(1, 2, 3) * Transform::rotation(30, 0, 1, 0) * Transform::scale(2, 1, 0.5f);
  EXPECT_TRUE(t.validate().ok());
  const Transform id = t * t.inverse();
  for (int k = 0; k < 16; ++k) EXPECT_NEAR(id.m[k], Transform{}.m[k], 1e-6) << k;
  const glm::vec3 p = t.point({1, 1, 1});
  const glm::vec3 back = t.inverse().point(p);
  EXPECT_NEAR(back.x, 1.0f, 1e-5);
  EXPECT_NEAR(back.y, 1.0f, 1e-5);
  EXPECT_NEAR(back.z, 1.0f, 1e-5);
  // Vectors ignore the translation.
  const glm::vec3 v = Transform::translation(5, 5, 5).vector({1, 2, 3});
  EXPECT_EQ(v, glm::vec3(1, 2, 3));
  EXPECT_TRUE(Transform::identity().isIdentity());
  EXPECT_FALSE(t.isIdentity());

  Transform bad;
  bad.m[5] = std::numeric_limits<float>::quiet_NaN();
  EXPECT_NE(bad.validate().message.find("non-finite"), std::string::npos);
  bad = Transform{};
  bad.m[3] = 1.0f;
  EXPECT_NE(bad.validate().message.find("affine"), std::string::npos);
  EXPECT_NE(Transform::scale(1, 0, 1).validate().message.find("singular"), std::string::npos);
  EXPECT_FALSE(Transform::rotation(10, 0, 0, 0).validate().ok());  // zero axis
}

TEST(Transform, QuarterTurnsAreExactPermutations) {
  const Transform r = Transform::rotation(90, 0, 1, 0);
  for (float v : r.m) EXPECT_TRUE(v == 0.0f || v == 1.0f || v == -1.0f) << v;
  EXPECT_EQ(r.point({1, 0, 0}), glm::vec3(0, 0, -1));
  const Transform r2 = Transform::rotation(180, 1, 0, 0) * Transform::rotation(-90, 0, 0, 1);
  for (float v : r2.m) EXPECT_TRUE(v == 0.0f || v == 1.0f || v == -1.0f) << v;
}

TEST(Transform, BoundsOfRotatedBoxHoldTheCorners) {
  Bounds b{{-1, -2, -3}, {1, 2, 3}};
  const Transform t = Transform::translation(10, 0, 0) * Transform::rotation(90, 0, 0, 1);
  const Bounds w = transformBounds(t, b);
  EXPECT_NEAR(w.min.x, 8.0f, 1e-6);
  EXPECT_NEAR(w.max.x, 12.0f, 1e-6);
  EXPECT_NEAR(w.min.y, -1.0f, 1e-6);
  EXPECT_NEAR(w.max.y, 1.0f, 1e-6);
  EXPECT_NEAR(w.min.z, -3.0f, 1e-6);
  EXPECT_NEAR(w.max.z, 3.0f, 1e-6);
}

// ---- BVH ---------------------------------------------------------------------------------

TEST(Bvh, EveryItemInOneLeafAndBoxesNest) {
  std::vector<Bounds> boxes;
  std::uint32_t seed = 7;
  auto rnd = [&]() {
    seed = seed * 1664525u + 1013904223u;
    return static_cast<float>(seed >> 8) / 16777216.0f;
  };
  for (int i = 0; i < 1000; ++i) {
    const glm::vec3 c(rnd() * 100, rnd() * 10, rnd() * 100);
    boxes.push_back({c - glm::vec3(rnd() + 0.1f), c + glm::vec3(rnd() + 0.1f)});
  }
  Bvh bvh;
  bvh.build(boxes);
  ASSERT_FALSE(bvh.empty());
  std::multiset<std::uint32_t> seen;
  auto contains = [](const BvhNode& outer, const float* mn, const float* mx) {
    for (int a = 0; a < 3; ++a)
      if (mn[a] < outer.min[a] || mx[a] > outer.max[a]) return false;
    return true;
  };
  for (const BvhNode& n : bvh.nodes) {
    if (n.count > 0) {
      EXPECT_LE(n.count, 4u);
      for (std::uint32_t k = 0; k < n.count; ++k) {
        const std::uint32_t it = bvh.items[n.first + k];
        seen.insert(it);
        EXPECT_TRUE(contains(n, &boxes[it].min.x, &boxes[it].max.x));
      }
    } else {
      ASSERT_LT(n.first + 1, bvh.nodes.size());
      EXPECT_TRUE(contains(n, bvh.nodes[n.first].min, bvh.nodes[n.first].max));
      EXPECT_TRUE(contains(n, bvh.nodes[n.first + 1].min, bvh.nodes[n.first + 1].max));
    }
  }
  EXPECT_EQ(seen.size(), boxes.size());
  EXPECT_EQ(std::set<std::uint32_t>(seen.begin(), seen.end()).size(), boxes.size());
  // Deterministic, and refit follows moved boxes.
  Bvh again;
  again.build(boxes);
  EXPECT_EQ(again.items, bvh.items);
  for (Bounds& b : boxes) {
    b.min += glm::vec3(0, 50, 0);
    b.max += glm::vec3(0, 50, 0);
  }
  bvh.refit(boxes);
  EXPECT_GE(bvh.nodes[0].min[1], 49.0f);
}

// ---- Scene table -----------------------------------------------------------------------------

TEST(Scene, AddsRemovesReusesAndRejects) {
  Scene s;
  ObjectHandle o = kInvalidHandle;
  ASSERT_FALSE(s.addObject(sphere(), &o));
  EXPECT_EQ(s.addObject(std::make_shared<const SvoObject>(), nullptr).code, ErrorCode::InvalidArgument);
  InstanceHandle a, b, c;
  const std::uint64_t r0 = s.revision();
  ASSERT_FALSE(s.addInstance(o, Transform::translation(3, 0, 0), 11, &a));
  ASSERT_FALSE(s.addInstance(o, Transform{}, 12, &b));
  EXPECT_GT(s.revision(), r0);
  EXPECT_EQ(s.instanceCount(), 2u);
  EXPECT_EQ(s.addInstance(7, Transform{}, 1, &c).code, ErrorCode::InvalidArgument);
  EXPECT_EQ(s.addInstance(o, Transform::scale(0, 1, 1), 1, &c).code, ErrorCode::InvalidArgument);
  const Bounds wb = s.worldBounds();
  EXPECT_NEAR(wb.max.x, sphere()->bounds().max.x + 3.0f, 1e-5);
  ASSERT_FALSE(s.removeInstance(a));
  EXPECT_EQ(s.removeInstance(a).code, ErrorCode::InvalidArgument);
  EXPECT_EQ(s.setTransform(a, Transform{}).code, ErrorCode::InvalidArgument);
  EXPECT_FALSE(s.instance(a).alive);
  ASSERT_FALSE(s.addInstance(o, Transform{}, 13, &c));
  EXPECT_EQ(c, a);  // the freed slot is reused
  EXPECT_EQ(s.instanceSlots(), 2u);
  ASSERT_FALSE(s.setVisible(b, false));
  EXPECT_FALSE(s.instance(b).visible);
  EXPECT_EQ(s.setVisible(99, true).code, ErrorCode::InvalidArgument);
}

// ---- Rendering against the single-object renderer ------------------------------------------------

TEST(SceneRender, IdentityInstanceIsTheObjectRenderBitForBit) {
  Scene s;
  ObjectHandle o;
  ASSERT_FALSE(s.addObject(sphere(), &o));
  InstanceHandle h;
  ASSERT_FALSE(s.addInstance(o, Transform{}, 5, &h));
  const Camera cam = testCamera();
  for (Transition t : {Transition::Paper, Transition::Center, Transition::Discrete}) {
    for (double lambda : {2.0, 3.4, 4.75, 6.0}) {
      RenderOptions opt;
      opt.transition = t;
      opt.lambda = lambda;
      const Frame ref = renderObject(*sphere(), cam, opt);
      const SceneFrame sf = renderScene(s, cam, opt);
      SCOPED_TRACE(std::string(transitionName(t)) + " lambda " + std::to_string(lambda));
      EXPECT_EQ(sf.frame.color, ref.color);
      EXPECT_EQ(sf.frame.depth, ref.depth);
      EXPECT_EQ(sf.frame.ids, ref.ids);
      EXPECT_EQ(sf.frame.coverage, ref.coverage);
      EXPECT_EQ(sf.frame.stats.voxels_drawn, ref.stats.voxels_drawn);
      EXPECT_EQ(sf.frame.stats.pixels_covered, ref.stats.pixels_covered);
      for (std::size_t p = 0; p < ref.coverage.size(); ++p)
        ASSERT_EQ(sf.frame.instance_ids[p], ref.coverage[p] ? 5u : 0u);
    }
  }
}

TEST(SceneRender, RigidInstanceMatchesTheCameraMovedByTheInverse) {
  // A quarter turn and a power-of-two translation are exact in float: the instance render and
  // the old workaround trace the same rays through the object.
  const Transform t = Transform::translation(4, -2, 8) * Transform::rotation(90, 0, 1, 0);
  Scene s;
  ObjectHandle o;
  ASSERT_FALSE(s.addObject(sphere(), &o));
  ASSERT_FALSE(s.addInstance(o, t, 1, nullptr));
  Camera world = testCamera();
  world.eye = apply(t, world.eye, true);
  world.target = apply(t, world.target, true);
  world.up = apply(t, world.up, false);
  RenderOptions opt;
  opt.lambda = 4.5;
  const Frame ref = renderObject(*sphere(), cameraInObject(world, t), opt);
  const SceneFrame sf = renderScene(s, world, opt);
  EXPECT_EQ(sf.frame.coverage, ref.coverage);
  EXPECT_EQ(sf.frame.ids, ref.ids);
  EXPECT_EQ(sf.frame.depth, ref.depth);
  // Shading: the object render lights with the light turned into object space, the scene
  // render turns the normal into world space: equal up to the last bit of a normalisation.
  std::size_t off = 0;
  for (std::size_t i = 0; i < ref.color.size(); ++i) {
    EXPECT_LE(std::abs(int(sf.frame.color[i]) - int(ref.color[i])), 1) << i;
    off += sf.frame.color[i] != ref.color[i];
  }
  EXPECT_LE(off, ref.color.size() / 200);

  // A general rotation and translation: the rays differ by float rounding only.
  const Transform g = Transform::translation(0.3f, -0.7f, 1.1f) * Transform::rotation(37, 0.2f, 1, 0.4f);
  Scene s2;
  ASSERT_FALSE(s2.addObject(sphere(), &o));
  ASSERT_FALSE(s2.addInstance(o, g, 1, nullptr));
  Camera w2 = testCamera();
  w2.eye = apply(g, w2.eye, true);
  w2.target = apply(g, w2.target, true);
  w2.up = apply(g, w2.up, false);
  const Frame ref2 = renderObject(*sphere(), cameraInObject(w2, g), opt);
  const SceneFrame sf2 = renderScene(s2, w2, opt);
  const std::size_t covDiff = countDiff(sf2.frame.coverage, ref2.coverage);
  EXPECT_LE(covDiff, ref2.coverage.size() / 200) << covDiff;
  EXPECT_GT(ref2.stats.pixels_covered, ref2.coverage.size() / 10);
}

TEST(SceneRender, NonUniformScaleStretchesTheObject) {
  // Orthographic front view: pixel columns map linearly to world x, so a scale of 2 in x doubles
  // the covered width and keeps the height.
  Camera c;
  c.projection = Projection::Orthographic;
  c.ortho_height = 6.0;
  c.eye = {0, 0, 10};
  c.target = {0, 0, 0};
  c.width = 120;
  c.height = 120;
  auto extent = [&](const Frame& f, bool horizontal) {
    int lo = 1 << 30, hi = -1;
    for (std::uint32_t y = 0; y < f.height; ++y)
      for (std::uint32_t x = 0; x < f.width; ++x)
        if (f.coverage[y * f.width + x]) {
          const int v = horizontal ? int(x) : int(y);
          lo = std::min(lo, v);
          hi = std::max(hi, v);
        }
    return hi - lo + 1;
  };
  RenderOptions opt;
  opt.lambda = 5.0;
  Scene s1, s2;
  ObjectHandle o;
  ASSERT_FALSE(s1.addObject(sphere(), &o));
  ASSERT_FALSE(s1.addInstance(o, Transform{}, 1, nullptr));
  ASSERT_FALSE(s2.addObject(sphere(), &o));
  ASSERT_FALSE(s2.addInstance(o, Transform::scale(2, 1, 1), 1, nullptr));
  const Frame a = renderScene(s1, c, opt).frame, b = renderScene(s2, c, opt).frame;
  const int wa = extent(a, true), wb = extent(b, true);
  EXPECT_NEAR(wb, 2 * wa, 2) << wa << " " << wb;
  EXPECT_NEAR(extent(b, false), extent(a, false), 1);
}

TEST(SceneRender, NearerInstanceOccludesAndIdsSayWhich) {
  Scene s;
  ObjectHandle o;
  ASSERT_FALSE(s.addObject(sphere(), &o));
  ASSERT_FALSE(s.addInstance(o, Transform::translation(0, 0, 0), 100, nullptr));
  ASSERT_FALSE(s.addInstance(o, Transform::translation(0.8f, 0, -3), 200, nullptr));  // behind, to the right
  Camera cam = testCamera(128, 96);
  cam.eye = {0, 0, 5};
  cam.target = {0.4, 0, -1};
  RenderOptions opt;
  opt.lambda = 4.0;
  const SceneFrame sf = renderScene(s, cam, opt);
  // Alone, each instance's render; together, every pixel is the nearer one's.
  Scene a, b;
  ASSERT_FALSE(a.addObject(sphere(), &o));
  ASSERT_FALSE(a.addInstance(o, Transform::translation(0, 0, 0), 100, nullptr));
  ASSERT_FALSE(b.addObject(sphere(), &o));
  ASSERT_FALSE(b.addInstance(o, Transform::translation(0.8f, 0, -3), 200, nullptr));
  const Frame fa = renderScene(a, cam, opt).frame, fb = renderScene(b, cam, opt).frame;
  std::size_t both = 0;
  for (std::size_t p = 0; p < sf.frame.coverage.size(); ++p) {
    const bool ca = fa.coverage[p], cb = fb.coverage[p];
    ASSERT_EQ(sf.frame.coverage[p], ca || cb ? 1 : 0);
    if (!(ca || cb)) continue;
    const bool aWins = ca && (!cb || fa.depth[p] < fb.depth[p]);
    ASSERT_EQ(sf.frame.instance_ids[p], aWins ? 100u : 200u) << p;
    ASSERT_EQ(sf.frame.depth[p], aWins ? fa.depth[p] : fb.depth[p]);
    ASSERT_EQ(sf.frame.color[3 * p], aWins ? fa.color[3 * p] : fb.color[3 * p]);
    both += ca && cb;
  }
  EXPECT_GT(both, 100u);  // the test really overlaps them
  ASSERT_EQ(sf.stats.instances.size(), 2u);
  EXPECT_EQ(sf.stats.instances[0].pixels_covered + sf.stats.instances[1].pixels_covered, sf.frame.stats.pixels_covered);
  EXPECT_EQ(sf.stats.instances[0].voxels_drawn + sf.stats.instances[1].voxels_drawn, sf.frame.stats.voxels_drawn);
  EXPECT_GT(sf.stats.instances[1].pixels_covered, 0u);
}

// A tile's rays test its few candidate instances in a list and walk the instance BVH when it
// has many (over 128): a receding column of 180 spheres, growing with depth, puts the far ones
// (over 150) in the tile of the column's vanishing point; the other tiles get fewer. Either way every pixel must be the
// nearest of the instances rendered one at a time.
TEST(SceneRender, ManyInstancesPerTileAreTheNearestOfEachAlone) {
  constexpr int kN = 180;
  auto place = [](int i) {
    const float a = 0.7f * static_cast<float>(i);
    const float r = 0.2f + 0.02f * static_cast<float>(i);  // growing with depth, so far ones show
    return Transform::translation(0.3f * r * std::sin(a), 0.3f * r * std::cos(a), -2.0f - 0.5f * static_cast<float>(i)) *
           Transform::scale(r, r, r);
  };
  Scene s;
  ObjectHandle o;
  ASSERT_FALSE(s.addObject(sphere(), &o));
  for (int i = 0; i < kN; ++i) ASSERT_FALSE(s.addInstance(o, place(i), std::uint32_t(i + 1), nullptr));
  Camera cam = testCamera(64, 48);
  cam.eye = {0.3, 0.2, 0.5};
  cam.target = {0, 0, -40};
  RenderOptions opt;
  opt.lambda = 3.5;
  const SceneFrame sf = renderScene(s, cam, opt);
  std::vector<float> depth(sf.frame.depth.size(), std::numeric_limits<float>::infinity());
  std::vector<std::uint32_t> ids(depth.size(), 0);
  std::vector<std::uint8_t> color(sf.frame.color.size(), 0);
  for (int i = 0; i < kN; ++i) {
    Scene one;
    ASSERT_FALSE(one.addObject(sphere(), &o));
    ASSERT_FALSE(one.addInstance(o, place(i), std::uint32_t(i + 1), nullptr));
    const Frame f = renderScene(one, cam, opt).frame;
    for (std::size_t p = 0; p < depth.size(); ++p) {
      if (!f.coverage[p] || !(f.depth[p] < depth[p])) continue;
      depth[p] = f.depth[p];
      ids[p] = std::uint32_t(i + 1);
      for (int c = 0; c < 3; ++c) color[3 * p + c] = f.color[3 * p + c];
    }
  }
  std::set<std::uint32_t> seen;
  for (std::size_t p = 0; p < depth.size(); ++p) {
    ASSERT_EQ(sf.frame.coverage[p] != 0, ids[p] != 0) << p;
    if (!ids[p]) continue;
    ASSERT_EQ(sf.frame.instance_ids[p], ids[p]) << p;
    ASSERT_EQ(sf.frame.depth[p], depth[p]) << p;
    for (int c = 0; c < 3; ++c) ASSERT_EQ(sf.frame.color[3 * p + c], color[3 * p + c]) << p;
    seen.insert(ids[p]);
  }
  EXPECT_GT(seen.size(), 20u);  // far instances show beside the near ones
}

TEST(SceneRender, CullsInstancesOutsideTheViewAndUsesPerInstanceLambdas) {
  Scene s;
  ObjectHandle o;
  ASSERT_FALSE(s.addObject(sphere(), &o));
  ASSERT_FALSE(s.addInstance(o, Transform{}, 1, nullptr));
  ASSERT_FALSE(s.addInstance(o, Transform::translation(0, 0, 50), 2, nullptr));    // behind the camera
  ASSERT_FALSE(s.addInstance(o, Transform::translation(100, 0, 0), 3, nullptr));   // far off to the side
  const SceneFrame sf = renderScene(s, testCamera(), RenderOptions{}, {5.0, 2.0, 3.0});
  ASSERT_EQ(sf.stats.instances.size(), 3u);
  EXPECT_FALSE(sf.stats.instances[0].culled);
  EXPECT_TRUE(sf.stats.instances[1].culled);
  EXPECT_TRUE(sf.stats.instances[2].culled);
  EXPECT_EQ(sf.stats.instances[1].nodes_visited, 0u);
  EXPECT_EQ(sf.stats.visible_instances, 1u);
  EXPECT_EQ(sf.stats.instances[0].drawn_level, 6u);  // lambda 5 with paper draws level 6
  EXPECT_DOUBLE_EQ(sf.stats.instances[0].lambda, 5.0);
}

TEST(SceneRender, DeterministicForAnyThreadCount) {
  Scene s;
  ObjectHandle o, b;
  ASSERT_FALSE(s.addObject(sphere(), &o));
  ASSERT_FALSE(s.addObject(box(), &b));
  for (int i = 0; i < 40; ++i)
    ASSERT_FALSE(s.addInstance(i % 3 ? o : b,
                               Transform::translation(float(i % 8) * 1.5f - 5, 0, -float(i / 8) * 2) *
                                   Transform::rotation(float(i) * 17.0f, 0, 1, 0) * Transform::scale(0.6f, 0.6f, 0.6f),
                               std::uint32_t(i + 1), nullptr));
  Camera cam = testCamera(160, 90);
  cam.eye = {0, 4, 6};
  cam.target = {0, 0, -4};
  RenderOptions one;
  one.lambda = 3.6;
  one.max_threads = 1;
  RenderOptions all = one;
  all.max_threads = 0;
  const SceneFrame a = renderScene(s, cam, one), c = renderScene(s, cam, all);
  EXPECT_EQ(a.frame.color, c.frame.color);
  EXPECT_EQ(a.frame.depth, c.frame.depth);
  EXPECT_EQ(a.frame.instance_ids, c.frame.instance_ids);
  EXPECT_EQ(a.frame.stats.voxels_drawn, c.frame.stats.voxels_drawn);
  EXPECT_EQ(a.frame.stats.nodes_visited, c.frame.stats.nodes_visited);
  std::set<std::uint32_t> ids(a.frame.instance_ids.begin(), a.frame.instance_ids.end());
  EXPECT_GT(ids.size(), 20u);
}

// The scene renderer traces the rays of 2 x 2 or 4 x 2 blocks together per instance (packets);
// every pixel must be what the one-ray tracer gives, with rotated, scaled and sheared instances
// (direction signs that differ within a block in object space fall back to one ray at a time).
TEST(SceneRender, PacketsGiveTheOneRayImage) {
  Scene s;
  ObjectHandle o, b;
  ASSERT_FALSE(s.addObject(sphere(), &o));
  ASSERT_FALSE(s.addObject(box(), &b));
  for (int i = 0; i < 40; ++i) {
    Transform t = Transform::translation(float(i % 8) * 1.5f - 5, 0, -float(i / 8) * 2) *
                  Transform::rotation(float(i) * 17.0f, 0, 1, 0) * Transform::scale(0.6f, 0.6f + 0.01f * float(i), 0.6f);
    if (i % 5 == 0) t.m[4] = 0.3f;  // shear
    ASSERT_FALSE(s.addInstance(i % 3 ? o : b, t, std::uint32_t(i + 1), nullptr));
  }
  Camera cam = testCamera(150, 90);  // not a multiple of the blocks
  cam.eye = {0, 4, 6};
  cam.target = {0, 0, -4};
  for (Transition tr : {Transition::Paper, Transition::Discrete}) {
    RenderOptions one;
    one.lambda = 3.6;
    one.transition = tr;
    one.packet_lanes = 1;
    const SceneFrame ref = renderScene(s, cam, one);
    for (unsigned lanes : {4u, 8u}) {
      RenderOptions pk = one;
      pk.packet_lanes = lanes;
      const SceneFrame f = renderScene(s, cam, pk);
      EXPECT_EQ(f.frame.color, ref.frame.color) << lanes;
      EXPECT_EQ(f.frame.depth, ref.frame.depth) << lanes;
      EXPECT_EQ(f.frame.instance_ids, ref.frame.instance_ids) << lanes;
      EXPECT_EQ(f.frame.ids, ref.frame.ids) << lanes;
      EXPECT_EQ(f.frame.stats.voxels_drawn, ref.frame.stats.voxels_drawn) << lanes;
    }
    std::set<std::uint32_t> ids(ref.frame.instance_ids.begin(), ref.frame.instance_ids.end());
    EXPECT_GT(ids.size(), 20u);
  }
}

// ---- Targets -----------------------------------------------------------------------------------

TEST(SceneTargets, StrideViewportAndScissorTouchOnlyTheirPixels) {
  Scene s;
  ObjectHandle o;
  ASSERT_FALSE(s.addObject(sphere(), &o));
  ASSERT_FALSE(s.addInstance(o, Transform{}, 9, nullptr));
  const Camera cam = testCamera(64, 48);
  RenderOptions opt;
  opt.lambda = 4.0;
  const SceneFrame ref = renderScene(s, cam, opt);

  const std::uint32_t TW = 100, TH = 80;
  const std::size_t stride = 4 * TW + 12;  // padded rows
  std::vector<std::uint8_t> color(stride * TH, 77);
  std::vector<float> depth(TW * TH, std::numeric_limits<float>::infinity());
  std::vector<std::uint32_t> ids(TW * TH, 0xABCDu);
  RenderTargets t;
  t.width = TW;
  t.height = TH;
  t.color = color.data();
  t.color_stride = stride;
  t.color_format = ColorFormat::RGBA8;
  t.depth = depth.data();
  t.depth_stride = TW;
  t.instance_ids = ids.data();
  t.instance_id_stride = TW;
  t.viewport = {20, 10, 64, 48};
  t.scissor = {30, 0, 20, 80};  // columns 30..49 only
  auto r = makeCpuSceneRenderer();
  SceneRenderOptions so;
  so.base = opt;
  ASSERT_FALSE(r->renderScene(s, cameraBasis(cam), so, t, nullptr));
  for (std::uint32_t y = 0; y < TH; ++y) {
    for (std::uint32_t x = 0; x < TW; ++x) {
      const bool inside = x >= 30 && x < 50 && y >= 10 && y < 58;
      const std::uint8_t* c = &color[y * stride + 4 * x];
      if (!inside) {
        ASSERT_TRUE(c[0] == 77 && c[1] == 77 && c[2] == 77 && c[3] == 77) << x << "," << y;
        ASSERT_EQ(ids[y * TW + x], 0xABCDu);
        continue;
      }
      const std::size_t p = (y - 10) * 64 + (x - 20);
      if (ref.frame.coverage[p]) {
        ASSERT_EQ(c[0], ref.frame.color[3 * p]);
        ASSERT_EQ(c[3], 255);
        ASSERT_EQ(depth[y * TW + x], ref.frame.depth[p]);
        ASSERT_EQ(ids[y * TW + x], 9u);
      } else {
        ASSERT_EQ(c[0], 77);  // no clear: background pixels keep what was there
        ASSERT_EQ(ids[y * TW + x], 0xABCDu);
      }
    }
  }
  // The padding bytes past each row are never written.
  for (std::uint32_t y = 0; y < TH; ++y)
    for (std::size_t k = 4 * TW; k < stride; ++k) ASSERT_EQ(color[y * stride + k], 77);
}

TEST(SceneTargets, DepthTestAgainstTheApplicationsDepthLinearAndWindow) {
  Scene s;
  ObjectHandle o;
  ASSERT_FALSE(s.addObject(sphere(), &o));
  ASSERT_FALSE(s.addInstance(o, Transform{}, 3, nullptr));
  Camera cam = testCamera(80, 60);
  cam.near_depth = 0.5;
  cam.far_depth = 50.0;
  RenderOptions opt;
  opt.lambda = 4.0;
  const SceneFrame ref = renderScene(s, cam, opt);
  const CameraBasis basis = cameraBasis(cam);
  // The application's geometry: a wall at view depth d(x) sloping through the sphere, so that
  // it hides the object's left part and the object hides the wall's right part.
  float dmin = 1e30f, dmax = 0;
  for (std::size_t p = 0; p < ref.frame.depth.size(); ++p)
    if (ref.frame.coverage[p]) {
      dmin = std::min(dmin, ref.frame.depth[p]);
      dmax = std::max(dmax, ref.frame.depth[p]);
    }
  auto wall = [&](std::uint32_t x) { return dmin - 0.3f + (dmax - dmin + 0.6f) * float(x) / 79.0f; };
  for (DepthMode mode : {DepthMode::Linear, DepthMode::Window}) {
    for (ClipDepth clip : {ClipDepth::NegativeOneToOne, ClipDepth::ZeroToOne}) {
      if (mode == DepthMode::Linear && clip == ClipDepth::ZeroToOne) continue;
      std::vector<float> depth(80 * 60);
      std::vector<std::uint8_t> color(3 * 80 * 60, 5);
      for (std::uint32_t y = 0; y < 60; ++y)
        for (std::uint32_t x = 0; x < 80; ++x)
          depth[y * 80 + x] = mode == DepthMode::Linear ? wall(x) : windowDepth(basis, wall(x), clip);
      RenderTargets t;
      t.width = 80;
      t.height = 60;
      t.color = color.data();
      t.color_stride = 240;
      t.depth = depth.data();
      t.depth_stride = 80;
      t.depth_mode = mode;
      t.clip_depth = clip;
      auto r = makeCpuSceneRenderer();
      SceneRenderOptions so;
      so.base = opt;
      ASSERT_FALSE(r->renderScene(s, basis, so, t, nullptr));
      std::size_t front = 0, hidden = 0;
      for (std::uint32_t y = 0; y < 60; ++y)
        for (std::uint32_t x = 0; x < 80; ++x) {
          const std::size_t p = y * 80 + x;
          if (!ref.frame.coverage[p]) {
            ASSERT_EQ(color[3 * p], 5);
            continue;
          }
          const float dv = ref.frame.depth[p], dw = wall(x);
          if (std::fabs(dv - dw) < 1e-3f * dw) continue;  // too close to call in window depth
          if (dv < dw) {
            ++front;
            ASSERT_EQ(color[3 * p], ref.frame.color[3 * p]) << x << "," << y;
            const float want = mode == DepthMode::Linear ? dv : windowDepth(basis, dv, clip);
            ASSERT_EQ(depth[p], want);
          } else {
            ++hidden;
            ASSERT_EQ(color[3 * p], 5) << x << "," << y;
          }
        }
      EXPECT_GT(front, 50u);
      EXPECT_GT(hidden, 50u);
    }
  }
}

TEST(SceneTargets, RejectsBadTargetsAndOptions) {
  Scene s;
  ObjectHandle o;
  ASSERT_FALSE(s.addObject(sphere(), &o));
  ASSERT_FALSE(s.addInstance(o, Transform{}, 3, nullptr));
  const CameraBasis basis = cameraBasis(testCamera(32, 32));
  std::vector<std::uint8_t> color(32 * 32 * 3);
  RenderTargets t;
  t.width = 32;
  t.height = 32;
  t.color = color.data();
  t.color_stride = 50;  // < 96
  auto r = makeCpuSceneRenderer();
  SceneRenderOptions so;
  Error e = r->renderScene(s, basis, so, t, nullptr);
  EXPECT_EQ(e.code, ErrorCode::InvalidArgument);
  EXPECT_NE(e.message.find("stride"), std::string::npos);
  t.color_stride = 96;
  t.viewport = {0, 0, 16, 16};
  e = r->renderScene(s, basis, so, t, nullptr);
  EXPECT_NE(e.message.find("viewport"), std::string::npos);
  t.viewport = {};
  so.lambdas = {1.0, 2.0};
  e = r->renderScene(s, basis, so, t, nullptr);
  EXPECT_NE(e.message.find("lambdas"), std::string::npos);
  so.lambdas = {-1.0};
  EXPECT_EQ(r->renderScene(s, basis, so, t, nullptr).code, ErrorCode::InvalidArgument);
  so.lambdas.clear();
  so.base.transition = Transition::CrossFade;  // scenes cross-fade (test_scene_cross_fade.cpp)
  EXPECT_TRUE(r->renderScene(s, basis, so, t, nullptr).ok());
  so.base.transition = Transition::Paper;
  std::vector<float> depth(32 * 32);
  t.depth = depth.data();
  t.depth_stride = 32;
  t.depth_mode = DepthMode::Window;  // the camera has near 0: no window depth
  e = r->renderScene(s, basis, so, t, nullptr);
  EXPECT_NE(e.message.find("window depth"), std::string::npos);
  EXPECT_TRUE(errorCodeName(e.code) == std::string("invalid-argument"));
}

// ---- Camera: projections and matrices ---------------------------------------------------------

TEST(CameraProjection, MatricesGiveTheSameRaysAsTheCamera) {
  Camera c = testCamera(120, 80);
  c.near_depth = 0.25;
  c.far_depth = 40.0;
  const CameraBasis ref = cameraBasis(c);
  const glm::mat4 V = glm::lookAt(glm::vec3(c.eye), glm::vec3(c.target), glm::vec3(c.up));
  const glm::mat4 P = glm::perspective(glm::radians(40.0f), 120.0f / 80.0f, 0.25f, 40.0f);
  CameraBasis b;
  ASSERT_EQ(basisFromMatrices(glm::value_ptr(V), glm::value_ptr(P), 120, 80, &b).message, "");
  EXPECT_NEAR(b.near_depth, 0.25f, 1e-5);
  EXPECT_NEAR(b.far_depth, 40.0f, 1e-3);
  EXPECT_NEAR(b.proj_zz, ref.proj_zz, 1e-5);
  EXPECT_NEAR(b.proj_zw, ref.proj_zw, 1e-5);
  for (std::uint32_t y : {0u, 40u, 79u})
    for (std::uint32_t x : {0u, 77u, 119u}) {
      const glm::vec3 d0 = ref.rayDirection(x, y), d1 = b.rayDirection(x, y);
      EXPECT_LT(glm::length(d0 - d1), 1e-5f);
      EXPECT_LT(glm::length(ref.rayOrigin(x, y) - b.rayOrigin(x, y)), 1e-5f);
    }
  // windowDepth is what the matrix gives for a point at view depth t.
  for (float t : {0.25f, 1.0f, 7.5f, 40.0f}) {
    const glm::vec4 clip = P * glm::vec4(0.1f, 0.2f, -t, 1.0f);
    const float z = 0.5f * clip.z / clip.w + 0.5f;
    EXPECT_NEAR(windowDepth(b, t, ClipDepth::NegativeOneToOne), z, 1e-6) << t;
  }
  EXPECT_FALSE(reversedDepth(b));
  EXPECT_EQ(windowDepth(b, std::numeric_limits<float>::infinity(), ClipDepth::NegativeOneToOne), 1.0f);
}

TEST(CameraProjection, OffCentreReversedInfiniteAndOrthographicMatrices) {
  const glm::mat4 V = glm::lookAt(glm::vec3(0, 0, 5), glm::vec3(0, 0, 0), glm::vec3(0, 1, 0));
  // Off-centre frustum: the principal point moves; pixel rays follow x_ndc = P0 sx - P8.
  const glm::mat4 F = glm::frustum(-0.2f, 0.6f, -0.3f, 0.3f, 1.0f, 100.0f);
  CameraBasis b;
  ASSERT_EQ(basisFromMatrices(glm::value_ptr(V), glm::value_ptr(F), 80, 60, &b).message, "");
  for (std::uint32_t x : {0u, 79u}) {
    const glm::vec3 d = b.rayDirection(x, 30);
    const glm::vec4 clip = F * glm::vec4(d.x, d.y, d.z, 1.0f);  // the eye is at the view origin: d is a view point
    const float ndcX = clip.x / clip.w;
    EXPECT_NEAR(ndcX, (float(x) + 0.5f) / 80.0f * 2.0f - 1.0f, 1e-5) << x;
  }
  EXPECT_NEAR(b.near_depth, 1.0f, 1e-5);
  // Reversed-Z infinite projection for glClipControl(ZERO_TO_ONE): near maps to 1, far to 0.
  glm::mat4 R(0.0f);
  const float f = 1.0f / std::tan(glm::radians(30.0f));
  R[0][0] = f / 1.5f;
  R[1][1] = f;
  R[2][3] = -1.0f;
  R[3][2] = 0.1f;  // near
  ASSERT_EQ(basisFromMatrices(glm::value_ptr(V), glm::value_ptr(R), 90, 60, &b, ClipDepth::ZeroToOne).message, "");
  EXPECT_NEAR(b.near_depth, 0.1f, 1e-6);
  EXPECT_TRUE(std::isinf(b.far_depth));
  EXPECT_TRUE(reversedDepth(b));
  EXPECT_NEAR(windowDepth(b, 0.1f, ClipDepth::ZeroToOne), 1.0f, 1e-6);
  EXPECT_LT(windowDepth(b, 10.0f, ClipDepth::ZeroToOne), windowDepth(b, 1.0f, ClipDepth::ZeroToOne));
  // Orthographic.
  const glm::mat4 O = glm::ortho(-2.0f, 2.0f, -1.5f, 1.5f, 0.0f, 20.0f);
  ASSERT_EQ(basisFromMatrices(glm::value_ptr(V), glm::value_ptr(O), 80, 60, &b).message, "");
  EXPECT_TRUE(b.orthographic());
  EXPECT_NEAR(b.tan_half_fov_y, 1.5f, 1e-6);
  EXPECT_EQ(b.rayDirection(3, 4), b.forward);
  const glm::vec3 o0 = b.rayOrigin(0, 0);
  EXPECT_NEAR(o0.x, -2.0f + 2.0f / 80.0f, 1e-5);
  EXPECT_NEAR(o0.y, 1.5f - 1.5f / 60.0f, 1e-5);
  // Bad matrices.
  glm::mat4 S = glm::scale(V, glm::vec3(2.0f));
  EXPECT_NE(basisFromMatrices(glm::value_ptr(S), glm::value_ptr(F), 80, 60, &b).message, "");
  glm::mat4 bad = F;
  bad[2][3] = 0.5f;
  EXPECT_NE(basisFromMatrices(glm::value_ptr(V), glm::value_ptr(bad), 80, 60, &b).message, "");
  EXPECT_NE(basisFromMatrices(glm::value_ptr(V), glm::value_ptr(F), 0, 60, &b).message, "");
}

TEST(CameraProjection, JitterShiftsTheSamplesAndNearFarClip) {
  Scene s;
  ObjectHandle o;
  ASSERT_FALSE(s.addObject(sphere(), &o));
  ASSERT_FALSE(s.addInstance(o, Transform{}, 1, nullptr));
  Camera c = testCamera(64, 48);
  RenderOptions opt;
  opt.lambda = 4.0;
  const Frame plain = renderScene(s, c, opt).frame;
  c.jitter_x = 1.0;  // one pixel right: column x samples where column x + 1 did
  const Frame jit = renderScene(s, c, opt).frame;
  for (std::uint32_t y = 0; y < 48; ++y)
    for (std::uint32_t x = 0; x + 1 < 64; ++x) ASSERT_EQ(jit.coverage[y * 64 + x], plain.coverage[y * 64 + x + 1]);
  // A near plane through the sphere cuts it open: pixels see the inside or nothing, never a
  // depth below near.
  c.jitter_x = 0.0;
  float dmin = 1e30f;
  for (std::size_t p = 0; p < plain.depth.size(); ++p)
    if (plain.coverage[p]) dmin = std::min(dmin, plain.depth[p]);
  c.near_depth = dmin + 0.3;
  const Frame cut = renderScene(s, c, opt).frame;
  for (std::size_t p = 0; p < cut.depth.size(); ++p)
    if (cut.coverage[p]) {
      ASSERT_GE(cut.depth[p], float(c.near_depth));
    }
  c.near_depth = 0.0;
  c.far_depth = dmin - 0.01;  // everything past far
  const Frame none = renderScene(s, c, opt).frame;
  EXPECT_EQ(none.stats.pixels_covered, 0u);
  // The object renderer honours the same fields.
  c.far_depth = std::numeric_limits<double>::infinity();
  c.near_depth = dmin + 0.3;
  const Frame objCut = renderObject(*sphere(), c, opt);
  EXPECT_EQ(objCut.coverage, cut.coverage);
  EXPECT_EQ(objCut.depth, cut.depth);
}

TEST(CameraProjection, ValidationNamesTheBadField) {
  Camera c = testCamera();
  c.projection = Projection::Orthographic;
  c.ortho_height = -1.0;
  EXPECT_NE(validateCamera(c).message.find("orthographic"), std::string::npos);
  c = testCamera();
  c.near_depth = -1.0;
  EXPECT_NE(validateCamera(c).message.find("near"), std::string::npos);
  c = testCamera();
  c.near_depth = 2.0;
  c.far_depth = 1.0;
  EXPECT_NE(validateCamera(c).message.find("far"), std::string::npos);
  c = testCamera();
  c.jitter_x = std::numeric_limits<double>::infinity();
  EXPECT_NE(validateCamera(c).message.find("jitter"), std::string::npos);
  c = testCamera();
  c.projection = Projection::Orthographic;
  c.fov_deg = 500.0;  // unused by orthographic
  EXPECT_EQ(validateCamera(c).message, "");
  EXPECT_STREQ(projectionName(Projection::Orthographic), "orthographic");
}

// ---- API: accessors of an empty object ------------------------------------------------------

TEST(ApiQuality, EmptyObjectAccessorsAreSafe) {
  SvoObject empty;
  EXPECT_TRUE(empty.empty());
  EXPECT_EQ(empty.levelCount(), 0u);
  EXPECT_EQ(empty.finestLevel(), 0u);
  EXPECT_EQ(empty.level(0).node_count, 0u);
  EXPECT_EQ(empty.level(40).node_count, 0u);
  EXPECT_EQ(empty.header().level_count, 0u);
  EXPECT_EQ(empty.view().levelCount(), 0u);
  EXPECT_EQ(empty.direction(0, 0)[0], 0.0f);
  EXPECT_EQ(empty.direction(99, 99)[2], 0.0f);
  EXPECT_EQ(empty.bounds().extent(), glm::vec3(0.0f));
  EXPECT_EQ(empty.fileBytes(), 0u);
  EXPECT_EQ(empty.cellSize(0), 0.0f);
  CpuRenderer r;
  Frame f;
  EXPECT_NE(r.render(empty, testCamera(), RenderOptions{}, &f).message, "");
  // A scene refuses it with a code.
  Scene s;
  EXPECT_EQ(s.addObject(std::make_shared<const SvoObject>(), nullptr).code, ErrorCode::InvalidArgument);
  // And a real object's level beyond the last is empty too.
  EXPECT_EQ(sphere()->level(sphere()->levelCount()).node_count, 0u);
  static_assert(SVO_VERSION >= 100, "version macro");
}

TEST(ApiQuality, OpenObjectReturnsTheErrorCodeOfTheSceneApi) {
  std::shared_ptr<const SvoObject> obj;
  Error e = openObject(SVO_TEST_DATA_DIR "/does_not_exist.svo", &obj);
  EXPECT_EQ(e.code, ErrorCode::IoError);
  EXPECT_NE(e.message.find("does_not_exist.svo"), std::string::npos);
  e = openObject(SVO_TEST_DATA_DIR "/not_svo.txt", &obj);
  EXPECT_EQ(e.code, ErrorCode::InvalidFile);
  EXPECT_FALSE(obj);
  ASSERT_FALSE(openObject(SVO_TEST_DATA_DIR "/golden_v1_0.svo", &obj));
  ASSERT_TRUE(obj);
  EXPECT_EQ(obj->levelCount(), 4u);
  Scene s;
  EXPECT_FALSE(s.addObject(obj, nullptr));
}
