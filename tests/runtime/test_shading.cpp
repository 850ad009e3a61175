// The lighting of renderer.h / shading.h: the headlight that moves with the camera, the fixed
// world light, two-sided lighting of open surfaces, and their validation (CPU tracer; the GL
// backend's twin is tests/gl/test_gl_shading.cpp, the mesh reference's tests/reference).
#include "shapes.h"
#include "svo/runtime/cpu_renderer.h"
#include "svo/runtime/shading.h"

#include <glm/geometric.hpp>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>

using namespace svo;
using namespace svo::runtime;

namespace {

Camera lookAt(glm::dvec3 eye, glm::dvec3 target, glm::dvec3 up, std::uint32_t w, std::uint32_t h) {
  Camera c;
  c.eye = eye;
  c.target = target;
  c.up = up;
  c.fov_deg = 40.0;
  c.width = w;
  c.height = h;
  return c;
}

Frame render(const SvoObject& obj, const Camera& cam, const RenderOptions& o) {
  Frame f;
  EXPECT_EQ(CpuRenderer().render(obj, cam, o, &f).message, "");
  return f;
}

// Mean of the channel mean over covered pixels.
double meanCovered(const Frame& f) {
  double sum = 0;
  std::uint64_t n = 0;
  for (std::size_t p = 0; p < f.coverage.size(); ++p) {
    if (!f.coverage[p]) continue;
    sum += (f.color[3 * p] + f.color[3 * p + 1] + f.color[3 * p + 2]) / 3.0;
    ++n;
  }
  return n ? sum / static_cast<double>(n) : 0.0;
}

}  // namespace

// The headlight is the camera-space vector read in the camera basis, so it keeps the same angle
// to the view axis for every camera; the world light ignores the camera.
TEST(Shading, HeadlightFollowsTheCamera) {
  const Shading head{};
  EXPECT_EQ(head.mode, LightMode::Headlight);
  const double hl = std::sqrt(0.35 * 0.35 + 1.0);
  const Camera cams[] = {lookAt({0, 0, 3}, {0, 0, 0}, {0, 1, 0}, 64, 48),
                         lookAt({0, 0, -3}, {0, 0, 0}, {0, 1, 0}, 64, 48),
                         lookAt({2, -1.5, 0.7}, {0.1, 0.2, 0.3}, {0, 0, 1}, 80, 40),
                         lookAt({-1, 4, 2}, {0, 0, 0}, {0.3, 1, 0}, 32, 32)};
  for (const Camera& c : cams) {
    const CameraBasis b = cameraBasis(c);
    const glm::vec3 l = lightDirection(head, b);
    EXPECT_NEAR(glm::length(l), 1.0f, 1e-6f);
    EXPECT_NEAR(glm::dot(l, -b.forward), 1.0 / hl, 1e-6);  // about 19 degrees off the view axis
    EXPECT_NEAR(glm::dot(l, b.up), 0.35 / hl, 1e-6);         // above it
    EXPECT_NEAR(glm::dot(l, b.right), 0.0, 1e-6);
    Shading world;
    world.mode = LightMode::World;
    world.light = glm::vec3(0.0f, 2.0f, 0.0f);
    EXPECT_EQ(lightDirection(world, b), glm::vec3(0.0f, 1.0f, 0.0f));
  }
  // Looking down -z with up +y, camera space is world space: the light is normalize(0, 0.35, 1).
  const glm::vec3 l = lightDirection(head, cameraBasis(cams[0]));
  EXPECT_NEAR(l.x, 0.0f, 1e-7f);
  EXPECT_NEAR(l.y, 0.35 / hl, 1e-6);
  EXPECT_NEAR(l.z, 1.0 / hl, 1e-6);
  // From -z the light comes from -z too (the old fixed light came from +z: ambient only).
  EXPECT_NEAR(lightDirection(head, cameraBasis(cams[1])).z, -1.0 / hl, 1e-6);
}

// The two-sided rule: a normal and its mirror receive exactly the same light; one-sided, a
// normal facing away from the light gets the ambient term alone.
TEST(Shading, TwoSidedGivesMirroredNormalsTheSameFactor) {
  const CameraBasis b = cameraBasis(lookAt({0.4, 0.2, 3}, {0, 0, 0}, {0, 1, 0}, 64, 48));
  Shading two{}, one{};
  one.two_sided = false;
  const Shader s2(two, b), s1(one, b);
  std::mt19937 rng(7);
  std::normal_distribution<float> g(0.0f, 1.0f);
  int flipped = 0;
  for (int i = 0; i < 2000; ++i) {
    const glm::vec3 n = glm::normalize(glm::vec3(g(rng), g(rng), g(rng)));
    const glm::vec3 d = b.rayDirection(static_cast<std::uint32_t>(i % 64), static_cast<std::uint32_t>(i % 48));
    const float nd = n.x * d.x + n.y * d.y + n.z * d.z;
    ASSERT_EQ(s2.light(n, d), s2.light(-n, d)) << i;
    const glm::vec3 facing = faceViewer(n, d);
    EXPECT_LE(facing.x * d.x + facing.y * d.y + facing.z * d.z, 0.0f);
    EXPECT_EQ(s2.light(n, d), s1.light(facing, d));
    if (nd > 0.0f) {
      ++flipped;
      EXPECT_EQ(facing, -n);
    } else {
      EXPECT_EQ(facing, n);
      EXPECT_EQ(s1.light(n, d), s2.light(n, d));
    }
    if (glm::dot(n, s1.lightVector()) <= 0.0f) {
      EXPECT_EQ(s1.light(n, d), one.ambient);
    }
  }
  EXPECT_GT(flipped, 500);
}

// The first complaint: under the fixed world light a view from -z was flat ambient
// grey. With the headlight a symmetric white sphere shell looks the same from every side.
TEST(Shading, HeadlightLightsAViewFromBehindLikeTheFront) {
  const SvoObject obj = test::toObject(test::plainShell(32, 2.0f), "closed shell");
  RenderOptions head;
  head.lambda = obj.finestLevel();
  RenderOptions fixed = head;
  fixed.shading.mode = LightMode::World;  // the old default light direction
  double mh[4], mf[4];
  const glm::dvec3 eyes[4] = {{0, 0, 3}, {0, 0, -3}, {3, 0, 0}, {-3, 0, 0}};
  for (int k = 0; k < 4; ++k) {
    const Camera cam = lookAt(eyes[k], {0, 0, 0}, {0, 1, 0}, 96, 72);
    const Frame fh = render(obj, cam, head);
    mh[k] = meanCovered(fh);
    mf[k] = meanCovered(render(obj, cam, fixed));
    int lo = 255, hi = 0;
    for (std::size_t p = 0; p < fh.coverage.size(); ++p)
      if (fh.coverage[p]) lo = std::min<int>(lo, fh.color[3 * p]), hi = std::max<int>(hi, fh.color[3 * p]);
    EXPECT_GE(hi - lo, 80) << "view " << k << ": the headlit sphere shades from centre to rim";
    EXPECT_LE(hi, 232) << "ambient + diffuse = 0.8 keeps white below saturation";
  }
  std::printf("mean brightness +z -z +x -x: headlight %.2f %.2f %.2f %.2f; fixed world light %.2f %.2f %.2f %.2f\n",
              mh[0], mh[1], mh[2], mh[3], mf[0], mf[1], mf[2], mf[3]);
  for (int k = 1; k < 4; ++k) EXPECT_NEAR(mh[k], mh[0], 0.005 * mh[0]) << "view " << k;
  // The old light: the view from -z is far darker than the one from +z.
  EXPECT_LT(mf[1], 0.8 * mf[0]);
}

// The second complaint: the inside of an open surface seen through a hole. Two-sided,
// the inner wall is lit as if its normals pointed the other way (an inward-normal copy renders
// the same, up to the 16-bit normal quantisation); one-sided it gets the ambient term alone.
TEST(Shading, InsideOfAnOpenShellIsLitLikeTheOutside) {
  const SvoObject out = test::toObject(test::plainShell(32, 0.3f, 1.0f), "open shell");
  const SvoObject in = test::toObject(test::plainShell(32, 0.3f, -1.0f), "open shell, inward normals");
  const Camera cam = lookAt({0, 0, 3.2}, {0, 0, 0}, {0, 1, 0}, 96, 96);
  for (double lambda : {5.0, 4.5, 4.0}) {
    RenderOptions two;
    two.lambda = lambda;
    RenderOptions one = two;
    one.shading.two_sided = false;
    const Frame o2 = render(out, cam, two), i2 = render(in, cam, two), o1 = render(out, cam, one),
                i1 = render(in, cam, one);
    ASSERT_EQ(o2.coverage, i2.coverage);
    std::uint8_t ambient[3];
    Shader(one.shading, cameraBasis(cam)).shadeLit(glm::vec3(1.0f), one.shading.ambient, ambient);
    int inner = 0, covered = 0, differ = 0;
    double sumOut = 0, sumIn = 0;
    for (std::size_t p = 0; p < o2.coverage.size(); ++p) {
      if (!o2.coverage[p]) continue;
      ++covered;
      // Quantised outward and inward normals are not exact mirrors: a few levels apart, and on
      // the silhouette (normal across the ray) the rule may turn one and not the other.
      int diff = 0;
      for (int c = 0; c < 3; ++c) diff = std::max(diff, std::abs(o2.color[3 * p + c] - i2.color[3 * p + c]));
      if (diff > 3) ++differ;
      // The far inner wall (z < -0.45, normals well away from the headlight): 3.2 + 0.45 deep.
      if (o2.depth[p] < 3.65f) continue;
      ++inner;
      sumOut += o2.color[3 * p];
      sumIn += i2.color[3 * p];
      EXPECT_EQ(o1.color[3 * p], ambient[0]) << "one-sided: the inner wall gets ambient light only";
      EXPECT_GT(i1.color[3 * p], ambient[0] + 10) << "inward normals face the viewer";
    }
    ASSERT_GT(inner, 1000) << "the hole shows the inner wall";
    EXPECT_LE(differ, covered / 100) << "lambda " << lambda;
    EXPECT_NEAR(sumOut / inner, sumIn / inner, 0.5) << "lambda " << lambda;
    EXPECT_GT(sumOut / inner, ambient[0] + 60.0) << "lambda " << lambda << ": two-sided lights the inside";
  }
}

// Validation of the shading: the active mode's vector finite and non-zero, the terms >= 0.
TEST(Shading, Validation) {
  Shading s;
  EXPECT_EQ(validateShading(s).message, "");
  s.light = glm::vec3(0.0f);  // unused under the headlight
  EXPECT_EQ(validateShading(s).message, "");
  s.mode = LightMode::World;
  EXPECT_EQ(validateShading(s).message,
            "light direction must be finite and non-zero, with a length between 1e-15 and 1e15");
  s.light = glm::vec3(INFINITY, 0.0f, 0.0f);
  EXPECT_NE(validateShading(s).message, "");
  s = Shading{};
  s.headlight = glm::vec3(0.0f, NAN, 1.0f);
  EXPECT_EQ(validateShading(s).message,
            "headlight direction must be finite and non-zero, with a length between 1e-15 and 1e15");
  s = Shading{};
  s.diffuse = NAN;
  EXPECT_EQ(validateShading(s).message, "ambient and diffuse must be finite and >= 0");
}
