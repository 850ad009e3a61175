// Node granularity (RenderOptions::node_lod; docs/GL.md "Node granularity") in the GL compute
// ray caster and the raster pipeline (the box list of the node cut, kNodeCutCompute, drawn
// indirectly) against the CPU object renderer's (tests/runtime/test_node_lod.cpp):
//  - shapes seen near and far, a walk over a heightfield and a close view of a baked mesh (with
//    its slabs), with the screen-error function, paper, center and discrete, in both pipelines:
//    PipelinesMatchCpu's bounds (PSNR >= 40 dB, coverage differing on <= 0.5% of pixels, ids
//    and depth on >= 99.5% of the pixels both cover) and the same drawn level, covered pixels,
//    distinct boxes and (compute) cells tested;
//  - a constant lambda function draws what the GL object-granular frame draws at that lambda,
//    in both pipelines (the raster pipeline's box list is then the object-granular instances);
//  - the tile beam changes the cells tested, never the image;
//  - the raster pipeline's list is the same every frame, drawn by render() and draw().
#include "baked_models.h"
#include "gl_test_util.h"
#include "svo/runtime/image_metrics.h"
#include "svo/runtime/lod.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <set>
#include <string>

using namespace svo;
using namespace svo::runtime;
using svo::runtime::gl::Pipeline;

namespace {

constexpr std::uint32_t kW = 128, kH = 96;

// The screen-error function of a camera (lod.h nodeLodFor) with pixel target p.
NodeLod screenError(const SvoObject& obj, const Camera& cam, double p) {
  LodParams lp;
  lp.policy = LodPolicy::ScreenError;
  lp.pixel_target = p;
  NodeLod n;
  EXPECT_EQ(nodeLodFor(obj, lp, cam, &n).message, "");
  return n;
}

// The ground of test_node_lod.cpp (test::heightfield at 256^3); a walker's eye
// just above it looking ahead and down.
const SvoObject& ground() {
  static const SvoObject o = test::toObject(test::heightfield(256), "ground256");
  return o;
}
Camera walkCamera(double s, std::uint32_t w = 160, std::uint32_t h = 90) {
  Camera c;
  c.width = w;
  c.height = h;
  c.fov_deg = 60.0;
  c.up = glm::dvec3(0, 0, 1);
  c.eye = glm::dvec3(-0.95 + s, -0.9 + 0.4 * s, 0.0);
  c.target = c.eye + glm::dvec3(1.0, 0.45, -0.22);
  return c;
}

// The default view of `obj` from `dir`, moved to `scale` of its distance.
Camera closer(const SvoObject& obj, std::uint32_t w, std::uint32_t h, glm::dvec3 dir, double scale) {
  Camera c = test::viewOf(obj, w, h, dir);
  c.eye = c.target + (c.eye - c.target) * scale;
  return c;
}

// Levels of the nodes the pixels show (ids), to check that a case mixes levels.
std::set<std::uint32_t> levelsShown(const SvoObject& obj, const Frame& f) {
  std::set<std::uint32_t> s;
  for (std::size_t i = 0; i < f.ids.size(); ++i)
    if (f.coverage[i]) s.insert(obj.nodeIds().level(f.ids[i]));
  return s;
}

struct Tally {
  int total = 0, identical = 0, mixed = 0;
  double worstPsnr = std::numeric_limits<double>::infinity(), worstCov = 0.0;
};

// The GL frame `f` against the CPU's `ref` (and, for the cells tested, the CPU's one-ray walk
// `oneRay` with the same beam setting): PipelinesMatchCpu's bounds.
// The raster pipeline (`raster`) reports the boxes it drew instead of cells tested: at most 8
// per parent node of `obj`.
void expectMatchesCpu(const SvoObject& obj, const Frame& ref, const Frame& oneRay, const Frame& f, bool raster,
                      const std::string& what, Tally* t) {
  ASSERT_EQ(f.width, ref.width) << what;
  ASSERT_EQ(f.color.size(), ref.color.size()) << what;
  const double n = static_cast<double>(ref.width) * ref.height;
  const double psnr = psnrSrgb(ref, f);
  const PixelDiff pd = comparePixels(ref, f, 1);
  ASSERT_GT(pd.covered_union, 300u) << what;
  EXPECT_GE(psnr, 40.0) << what;
  EXPECT_LE(static_cast<double>(pd.coverage_differ), 0.005 * n) << what;
  std::uint64_t both = 0, idDiff = 0, depthDiff = 0;
  for (std::size_t i = 0; i < f.coverage.size(); ++i) {
    if (!f.coverage[i] || !ref.coverage[i]) continue;
    ++both;
    if (f.ids[i] != ref.ids[i]) ++idDiff;
    if (std::fabs(f.depth[i] - ref.depth[i]) > 1e-4f * std::max(1.0f, ref.depth[i])) ++depthDiff;
  }
  EXPECT_LE(static_cast<double>(idDiff), 0.005 * static_cast<double>(both)) << what;
  EXPECT_LE(static_cast<double>(depthDiff), 0.005 * static_cast<double>(both)) << what;
  EXPECT_EQ(f.stats.drawn_level, ref.stats.drawn_level) << what;
  EXPECT_EQ(f.stats.level, ref.stats.level) << what;
  EXPECT_EQ(f.stats.lambda, ref.stats.lambda) << what;
  EXPECT_NEAR(static_cast<double>(f.stats.pixels_covered), static_cast<double>(ref.stats.pixels_covered), 0.005 * n)
      << what;
  EXPECT_NEAR(static_cast<double>(f.stats.voxels_drawn), static_cast<double>(ref.stats.voxels_drawn),
              0.02 * static_cast<double>(ref.stats.voxels_drawn) + 2.0)
      << what;
  if (raster) {
    std::uint64_t parents = 0;
    for (std::uint32_t l = 0; l + 1 < obj.levelCount(); ++l) parents += obj.level(l).node_count;
    EXPECT_GE(f.stats.nodes_visited, f.stats.voxels_drawn) << what;
    EXPECT_LE(f.stats.nodes_visited, 8 * parents) << what;
  } else {
    EXPECT_NEAR(static_cast<double>(f.stats.nodes_visited), static_cast<double>(oneRay.stats.nodes_visited),
                0.01 * static_cast<double>(oneRay.stats.nodes_visited))
        << what;
  }
  ++t->total;
  if (pd.pixels_differ == 0 && pd.coverage_differ == 0 && idDiff == 0 && depthDiff == 0) ++t->identical;
  if (levelsShown(obj, ref).size() >= 2) ++t->mixed;
  t->worstPsnr = std::min(t->worstPsnr, psnr);
  t->worstCov = std::max(t->worstCov, static_cast<double>(pd.coverage_differ) / n);
}

// One case: `o` (node_lod set) rendered by the CPU (default packets and beam, and one ray at a
// time for the cell count) and by both GL pipelines (tallied in t[0] compute, t[1] raster).
void compareCase(gl::GlRenderer& gl, const SvoObject& obj, const Camera& cam, const RenderOptions& o,
                 const std::string& what, Tally t[2]) {
  CpuRenderer cpu;
  Frame ref, oneRay;
  ASSERT_EQ(cpu.render(obj, cam, o, &ref).message, "") << what;
  RenderOptions one = o;
  one.packet_lanes = 1;
  one.start_node = false;  // the GL caster walks every ray from the root
  ASSERT_EQ(cpu.render(obj, cam, one, &oneRay).message, "") << what;
  for (Pipeline p : {Pipeline::Compute, Pipeline::Raster}) {
    gl.setPipeline(p);
    Frame f;
    ASSERT_EQ(gl.render(obj, cam, o, &f).message, "") << what << " " << gl.name();
    expectMatchesCpu(obj, ref, oneRay, f, p == Pipeline::Raster, what + " " + gl.name(), &t[p == Pipeline::Raster]);
  }
  gl.setPipeline(Pipeline::Compute);
}

void printTally(const char* name, const Tally t[2]) {
  for (int k = 0; k < 2; ++k)
    std::printf("%s, %s: %d of %d GL images identical to the CPU's (colour, coverage, ids, depth), %d mixing levels; "
                "worst PSNR %.2f dB, worst coverage difference %.4f%%\n",
                name, k == 0 ? "compute" : "raster", t[k].identical, t[k].total, t[k].mixed, t[k].worstPsnr,
                100.0 * t[k].worstCov);
}

}  // namespace

// The test shapes (resolution 32) and a sphere shell at 64, far and near, two pixel targets,
// three transitions.
TEST(GlNodeLod, ShapesMatchCpu) {
  SVO_GL_OR_SKIP(gl);
  gl->setPipeline(Pipeline::Compute);
  static const SvoObject sphere64 = test::toObject(test::sphereShell(64), "sphere64");
  std::vector<std::pair<std::string, const SvoObject*>> objects;
  for (test::GlShape& s : test::glShapes()) objects.push_back({s.name, &s.obj});
  objects.push_back({"sphere64", &sphere64});
  Tally t[2];
  for (const auto& [name, obj] : objects) {
    for (double scale : {1.0, 0.5}) {
      const Camera cam = closer(*obj, kW, kH, {0.3, 0.4, 1.0}, scale);
      for (double p : {4.0, 9.0}) {
        for (Transition tr : {Transition::Paper, Transition::Center, Transition::Discrete}) {
          RenderOptions o;
          o.transition = tr;
          o.node_lod = screenError(*obj, cam, p);
          compareCase(*gl, *obj, cam, o,
                      name + " scale " + std::to_string(scale) + " p " + std::to_string(p) + " " + transitionName(tr),
                      t);
        }
      }
    }
  }
  printTally("shapes", t);
  EXPECT_GE(t[0].mixed, t[0].total / 2);  // most cases draw several levels in one frame
}

// A walk over the ground: the near ground at the finest level, the far at coarse ones, in one
// frame; the paper and discrete transitions, the screen-error function and the distance
// policy's linear form (Eq. 2), a rounding floor case and the linear shrink curve.
TEST(GlNodeLod, WalkOverHeightfieldMatchesCpu) {
  SVO_GL_OR_SKIP(gl);
  gl->setPipeline(Pipeline::Compute);
  const SvoObject& obj = ground();
  Tally t[2];
  for (int k = 0; k < 4; ++k) {
    const Camera cam = walkCamera(0.3 * k);
    for (int variant = 0; variant < 4; ++variant) {
      RenderOptions o;
      o.transition = variant == 1 ? Transition::Discrete : Transition::Paper;
      o.node_lod = screenError(obj, cam, 1.0);
      if (variant == 2) {
        LodParams lp;
        lp.policy = LodPolicy::Distance;
        lp.distance.form = DistanceForm::Linear;
        lp.distance.spacing = 0.25;
        ASSERT_EQ(nodeLodFor(obj, lp, cam, &o.node_lod).message, "");
        ASSERT_EQ(o.node_lod.form, NodeLodForm::Linear);
      }
      if (variant == 3) {
        o.transition = Transition::Discrete;
        o.rounding = Rounding::Floor;
        o.node_lod = screenError(obj, cam, 2.0);
      }
      if (variant == 0 && k % 2 == 1) o.shrink = ShrinkCurve::Linear;
      compareCase(*gl, obj, cam, o, "walk frame " + std::to_string(k) + " variant " + std::to_string(variant), t);
    }
  }
  printTally("walk", t);
  EXPECT_EQ(t[0].mixed, t[0].total);
}

// A close view of a baked mesh (as test_node_lod.cpp's tracers-agree case).
TEST(GlNodeLod, BakedMeshCloseViewMatchesCpu) {
  SVO_GL_OR_SKIP(gl);
  gl->setPipeline(Pipeline::Compute);
  const SvoObject* obj = test::baked("OBJ/spider.obj", 128);
  if (obj == nullptr) GTEST_SKIP() << "svo-bake or assimp-testmodels missing";
  Camera cam = defaultCamera(obj->bounds(), 150, 100, 45.0);
  cam.eye = cam.target + (cam.eye - cam.target) * 0.3;
  Tally t[2];
  for (Transition tr : {Transition::Paper, Transition::Center, Transition::Discrete}) {
    for (double p : {1.0, 3.0}) {
      RenderOptions o;
      o.transition = tr;
      o.node_lod = screenError(*obj, cam, p);
      // The baked file has slabs (format 1.1): both backends draw them (the default shape).
      compareCase(*gl, *obj, cam, o, std::string("spider ") + transitionName(tr) + " p " + std::to_string(p), t);
    }
  }
  printTally("spider", t);
  EXPECT_GE(t[0].mixed, 1);
}

// A lambda function that is the same everywhere (NodeLodForm::Constant) is object granularity
// at that lambda, in both pipelines (the raster pipeline's box list is then the object-granular
// instances, in their order: the cells tested or boxes drawn are equal too). On llvmpipe (IEEE
// sqrt) bit for bit, statistics included; elsewhere the redundant boxes' scale sqrt(1 - w) is
// the shader's own sqrt under node granularity and the CPU's for object granularity, which may
// move a box edge by an ulp: at most 0.05% of pixels.
TEST(GlNodeLod, ConstantFunctionIsObjectGranularity) {
  SVO_GL_OR_SKIP(gl);
  const bool exact = gl->contextInfo().renderer.find("llvmpipe") != std::string::npos;
  for (Pipeline pipeline : {Pipeline::Compute, Pipeline::Raster}) {
  gl->setPipeline(pipeline);
  int cases = 0, identical = 0;
  for (test::GlShape& s : test::glShapes()) {
    const double f = s.obj.finestLevel();
    for (double scale : {1.0, 0.4}) {
      const Camera cam = closer(s.obj, kW, kH, {-0.8, 0.2, 0.5}, scale);
      for (double lambda : {0.0, 0.3, 2.0, 2.3, f - 1.6, f - 0.5, f - 0.3, f}) {
        for (Transition tr : {Transition::Paper, Transition::Center, Transition::Discrete}) {
          for (Rounding r : {Rounding::Nearest, Rounding::Floor}) {
            if (r == Rounding::Floor && tr != Transition::Discrete) continue;
            RenderOptions o;
            o.lambda = lambda;
            o.transition = tr;
            o.rounding = r;
            o.shape = lambda == f - 1.6 ? ShrinkShape::AlongFade : ShrinkShape::Clustered;
            Frame want, got;
            ASSERT_EQ(gl->render(s.obj, cam, o, &want).message, "");
            RenderOptions n = o;
            n.lambda = f;  // not used under node granularity (nor its clip box)
            n.node_lod.enabled = true;
            n.node_lod.form = NodeLodForm::Constant;
            n.node_lod.a = lambda;
            ASSERT_EQ(gl->render(s.obj, cam, n, &got).message, "");
            const std::string what = std::string(s.name) + " scale " + std::to_string(scale) + " lambda " +
                                     std::to_string(lambda) + " " + transitionName(tr) +
                                     (r == Rounding::Floor ? " floor" : "") + " " + gl->name();
            ++cases;
            const bool same = got.color == want.color && got.ids == want.ids && got.depth == want.depth &&
                              got.coverage == want.coverage;
            identical += same;
            EXPECT_EQ(got.stats.drawn_level, want.stats.drawn_level) << what;
            EXPECT_EQ(got.stats.level, want.stats.level) << what;
            EXPECT_DOUBLE_EQ(got.stats.lambda, static_cast<double>(want.stats.level) + want.stats.weight) << what;
            if (exact) {
              EXPECT_TRUE(same) << what;
              EXPECT_EQ(got.stats.voxels_drawn, want.stats.voxels_drawn) << what;
              EXPECT_EQ(got.stats.nodes_visited, want.stats.nodes_visited) << what;
              EXPECT_EQ(got.stats.pixels_covered, want.stats.pixels_covered) << what;
            } else {
              const PixelDiff pd = comparePixels(want, got, 0);
              EXPECT_LE(static_cast<double>(pd.pixels_differ + pd.coverage_differ), 0.0005 * kW * kH) << what;
            }
          }
        }
      }
    }
  }
  std::printf("constant function, %s: %d of %d GL images identical to object granularity (%s)\n", gl->name(),
              identical, cases, gl->contextInfo().renderer.c_str());
  }
  gl->setPipeline(Pipeline::Compute);
}

// The tile beam under node granularity (kBeamCompute stops at the nodes whose DrawState is
// drawn): the same images with and without it, never more cells; without it the cells are the
// CPU's one-ray walk from the root.
TEST(GlNodeLod, TileBeamSameImagesFewerCells) {
  SVO_GL_OR_SKIP(gl);
  gl->setPipeline(Pipeline::Compute);
  CpuRenderer cpu;
  int fewer = 0, cases = 0;
  std::vector<std::pair<std::string, std::pair<const SvoObject*, Camera>>> views;
  for (test::GlShape& s : test::glShapes())
    views.push_back({s.name, {&s.obj, closer(s.obj, kW, kH, {0.3, 0.4, 1.0}, 0.35)}});
  views.push_back({"ground", {&ground(), walkCamera(0.5)}});
  for (const auto& [name, v] : views) {
    const SvoObject& obj = *v.first;
    const Camera& cam = v.second;
    for (Transition tr : {Transition::Paper, Transition::Discrete}) {
      RenderOptions o;
      o.transition = tr;
      o.node_lod = screenError(obj, cam, 2.0);
      RenderOptions off = o;
      off.beam = false;
      Frame a, b, root;
      ASSERT_EQ(gl->render(obj, cam, o, &a).message, "");
      ASSERT_EQ(gl->render(obj, cam, off, &b).message, "");
      const std::string what = name + " " + transitionName(tr);
      EXPECT_EQ(a.color, b.color) << what;
      EXPECT_EQ(a.ids, b.ids) << what;
      EXPECT_EQ(a.depth, b.depth) << what;
      EXPECT_EQ(a.coverage, b.coverage) << what;
      EXPECT_EQ(a.stats.voxels_drawn, b.stats.voxels_drawn) << what;
      EXPECT_LE(a.stats.nodes_visited, b.stats.nodes_visited) << what;
      fewer += a.stats.nodes_visited < b.stats.nodes_visited;
      ++cases;
      off.packet_lanes = 1;
      ASSERT_EQ(cpu.render(obj, cam, off, &root).message, "");
      EXPECT_NEAR(static_cast<double>(b.stats.nodes_visited), static_cast<double>(root.stats.nodes_visited),
                  0.01 * static_cast<double>(root.stats.nodes_visited))
          << what;
    }
  }
  std::printf("tile beam, node granularity: fewer cells tested in %d of %d cases\n", fewer, cases);
  EXPECT_GT(fewer, 0);
}

// The raster pipeline's box list (built on the GPU each frame, no atomic append): the same
// image, ids, depth and statistics on a repeat and between render() and draw(), on the baked
// spider with its slabs; at most the boxes of the object-granular frame nearest the finest
// level, and fewer from farther away. Cross-fade is refused by both pipelines (validateOptions).
TEST(GlNodeLod, RasterListIsRepeatableAndDrawn) {
  SVO_GL_OR_SKIP(gl);
  const SvoObject* obj = test::baked("OBJ/spider.obj", 128);
  if (obj == nullptr) GTEST_SKIP() << "svo-bake or assimp-testmodels missing";
  ASSERT_TRUE(obj->hasSlabs());
  Camera cam = defaultCamera(obj->bounds(), 150, 100, 45.0);
  cam.eye = cam.target + (cam.eye - cam.target) * 0.3;
  gl->setPipeline(Pipeline::Raster);
  for (Transition tr : {Transition::Paper, Transition::Discrete}) {
    RenderOptions o;
    o.transition = tr;
    o.node_lod = screenError(*obj, cam, 2.0);
    Frame a, b, finest;
    ASSERT_EQ(gl->render(*obj, cam, o, &a).message, "");
    ASSERT_EQ(gl->render(*obj, cam, o, &b).message, "");
    const std::string what = transitionName(tr);
    EXPECT_EQ(a.color, b.color) << what;
    EXPECT_EQ(a.ids, b.ids) << what;
    EXPECT_EQ(a.depth, b.depth) << what;
    EXPECT_EQ(a.stats.nodes_visited, b.stats.nodes_visited) << what;
    EXPECT_EQ(a.stats.voxels_drawn, b.stats.voxels_drawn) << what;
    EXPECT_GT(a.stats.pixels_covered, 1000u) << what;
    FrameStats st;
    ASSERT_EQ(gl->draw(*obj, cam, o, &st).message, "");
    EXPECT_EQ(st.nodes_visited, a.stats.nodes_visited) << what;
    EXPECT_EQ(st.voxels_drawn, a.stats.voxels_drawn) << what;
    EXPECT_EQ(st.pixels_covered, a.stats.pixels_covered) << what;
    RenderOptions f = o;
    f.node_lod = NodeLod{};
    f.lambda = obj->finestLevel() - 0.5;  // 8 boxes per node of the level above the finest (paper)
    ASSERT_EQ(gl->render(*obj, cam, f, &finest).message, "");
    EXPECT_LE(a.stats.nodes_visited, 8 * obj->level(obj->finestLevel() - 1).node_count) << what;
    Camera far = cam;
    far.eye = cam.target + (cam.eye - cam.target) * 8.0;
    RenderOptions fo = o;
    fo.node_lod = screenError(*obj, far, 2.0);
    Frame farFrame;
    ASSERT_EQ(gl->render(*obj, far, fo, &farFrame).message, "");
    EXPECT_LT(farFrame.stats.nodes_visited, a.stats.nodes_visited) << what;
    std::printf("spider 128^3, raster, %s: node cut %llu boxes close, %llu 8x farther; object lambda %.1f %llu\n",
                what.c_str(), static_cast<unsigned long long>(a.stats.nodes_visited),
                static_cast<unsigned long long>(farFrame.stats.nodes_visited), f.lambda,
                static_cast<unsigned long long>(finest.stats.nodes_visited));
  }
  for (Pipeline p : {Pipeline::Compute, Pipeline::Raster}) {
    gl->setPipeline(p);
    RenderOptions x;
    x.node_lod = screenError(*obj, cam, 2.0);
    x.transition = Transition::CrossFade;
    Frame f;
    EXPECT_NE(gl->render(*obj, cam, x, &f).message.find("cross-fade"), std::string::npos) << gl->name();
  }
  gl->setPipeline(Pipeline::Compute);
}
