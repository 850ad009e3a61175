// The default camera (docs/RUNTIME.md, "Default camera"): the three-quarter view per up axis,
// framing to the projected bounds, framedCamera's flag rules, and the up axis an object reports
// from its metadata.
#include "shapes.h"
#include "svo/format/up_axis.h"
#include "svo/runtime/camera.h"
#include "svo/runtime/cpu_renderer.h"

#include <glm/geometric.hpp>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

namespace svo::runtime {
namespace {

constexpr UpAxis kAxes[] = {UpAxis::PosX, UpAxis::NegX, UpAxis::PosY, UpAxis::NegY, UpAxis::PosZ, UpAxis::NegZ};

// The normalised image coordinates of the 8 corners under the ray rule of cameraBasis (x, y in
// [-1, 1] at the image edges), in double precision; z > 0 when in front of the eye.
struct Projection {
  double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300, zmin = 1e300;
};
Projection project(const Camera& c, const Bounds& b) {
  const glm::dvec3 f = glm::normalize(c.target - c.eye);
  const glm::dvec3 r = glm::normalize(glm::cross(f, c.up));
  const glm::dvec3 u = glm::cross(r, f);
  const double ty = std::tan(c.fov_deg * 3.14159265358979323846 / 360.0);
  const double tx = ty * static_cast<double>(c.width) / static_cast<double>(c.height);
  Projection p;
  for (unsigned k = 0; k < 8; ++k) {
    const glm::dvec3 q((k & 1u) ? b.max.x : b.min.x, (k & 2u) ? b.max.y : b.min.y, (k & 4u) ? b.max.z : b.min.z);
    const glm::dvec3 v = q - c.eye;
    const double z = glm::dot(v, f);
    p.zmin = std::min(p.zmin, z);
    const double x = glm::dot(v, r) / (z * tx), y = glm::dot(v, u) / (z * ty);
    p.x0 = std::min(p.x0, x);
    p.x1 = std::max(p.x1, x);
    p.y0 = std::min(p.y0, y);
    p.y1 = std::max(p.y1, y);
  }
  return p;
}

Bounds box(glm::vec3 lo, glm::vec3 hi) { return Bounds{lo, hi}; }

struct NamedBox {
  const char* name;
  Bounds bounds;
};
std::vector<NamedBox> boxes() {
  return {
      {"cube off the origin", box({2, -3, 4}, {4, -1, 6})},
      {"plate thin in y", box({-1, -0.01f, -1}, {1, 0.01f, 1})},
      {"plate thin in z", box({-1, -1, 0}, {1, 1, 0})},  // zero thickness
      {"plate thin in x", box({-0.005f, -2, -1}, {0.005f, 2, 1})},
      {"long rod along x", box({-10, -0.2f, -0.2f}, {10, 0.2f, 0.2f})},
      {"z-up box", box({-0.5f, -0.7f, 0}, {0.5f, 0.7f, 3})},
      {"point", box({1, 2, 3}, {1, 2, 3})},  // framed as a unit cube
  };
}

TEST(DefaultCamera, ThreeQuarterViewPerUpAxis) {
  const double s30 = 0.5, c30 = std::sqrt(3.0) / 2.0, s45 = std::sqrt(0.5);
  for (UpAxis a : kAxes) {
    const glm::dvec3 up = upAxisVector(a), front = frontVector(a), right = glm::cross(up, front);
    const glm::dvec3 d = defaultViewDirection(a);
    SCOPED_TRACE(format::upAxisName(a));
    EXPECT_NEAR(glm::length(d), 1.0, 1e-12);
    EXPECT_NEAR(glm::dot(front, up), 0.0, 1e-12);
    // 30 degrees above the horizon, 45 degrees from the front toward the right.
    EXPECT_NEAR(glm::dot(d, up), s30, 1e-12);
    EXPECT_NEAR(glm::dot(d, front), c30 * s45, 1e-12);
    EXPECT_NEAR(glm::dot(d, right), c30 * s45, 1e-12);
    // (right, up, front) is a rotation of the glTF frame (+x, +y, +z): determinant +1.
    EXPECT_NEAR(glm::dot(glm::cross(right, up), front), 1.0, 1e-12);
  }
  // The frames named in camera.h: +y up looks from +x+y+z, +z up from +x-y+z.
  const double h = c30 * s45;
  const glm::dvec3 dy = defaultViewDirection(UpAxis::PosY), dz = defaultViewDirection(UpAxis::PosZ);
  EXPECT_NEAR(dy.x, h, 1e-12);
  EXPECT_NEAR(dy.y, s30, 1e-12);
  EXPECT_NEAR(dy.z, h, 1e-12);
  EXPECT_NEAR(dz.x, h, 1e-12);
  EXPECT_NEAR(dz.y, -h, 1e-12);
  EXPECT_NEAR(dz.z, s30, 1e-12);
  EXPECT_EQ(glm::cross(upAxisVector(UpAxis::PosX), frontVector(UpAxis::PosX)), glm::dvec3(0, -1, 0));
  EXPECT_EQ(glm::cross(upAxisVector(UpAxis::NegX), frontVector(UpAxis::NegX)), glm::dvec3(0, 1, 0));
}

// All 8 corners inside the image, the projected rectangle spanning kDefaultFill of the limiting
// axis and centred on both, from the default direction, for every shape, up axis, aspect and fov.
TEST(DefaultCamera, FramesTheProjectedBounds) {
  const std::uint32_t sizes[][2] = {{640, 480}, {480, 640}, {97, 61}, {64, 64}};
  int sphereLimitedCases = 0, cases = 0;
  for (const NamedBox& nb : boxes())
    for (UpAxis a : kAxes)
      for (const auto& wh : sizes)
        for (double fov : {20.0, 45.0, 90.0}) {
          ++cases;
          SCOPED_TRACE(std::string(nb.name) + " up " + format::upAxisName(a) + " " + std::to_string(wh[0]) + "x" +
                       std::to_string(wh[1]) + " fov " + std::to_string(fov));
          const Camera c = defaultCamera(nb.bounds, wh[0], wh[1], fov, a);
          ASSERT_EQ(validateCamera(c).message, "");
          EXPECT_EQ(c.width, wh[0]);
          EXPECT_EQ(c.fov_deg, fov);
          EXPECT_EQ(c.up, upAxisVector(a));
          const glm::dvec3 dir = glm::normalize(c.eye - c.target);
          EXPECT_NEAR(glm::dot(dir, defaultViewDirection(a)), 1.0, 1e-12);
          EXPECT_NEAR(framingDistance(nb.bounds, wh[0], wh[1], fov, a), glm::length(c.eye - c.target), 1e-9);
          Bounds b = nb.bounds;
          if (glm::length(b.extent()) == 0.0f) b = box(b.min - 0.5f, b.max + 0.5f);
          const Projection p = project(c, b);
          EXPECT_GT(p.zmin, 0.0);
          const double eps = 1e-9;
          EXPECT_GE(p.x0, -kDefaultFill - eps);
          EXPECT_LE(p.x1, kDefaultFill + eps);
          EXPECT_GE(p.y0, -kDefaultFill - eps);
          EXPECT_LE(p.y1, kDefaultFill + eps);
          const double fill = 0.5 * std::max(p.x1 - p.x0, p.y1 - p.y0);
          // The fill is exact unless the eye was kept outside the bounding sphere (distance =
          // half the diagonal), which only happens at wide fields of view.
          const double radius = 0.5 * glm::length(glm::dvec3(b.extent()));
          const bool sphereLimited = std::fabs(glm::length(c.eye - c.target) - radius) < 1e-9 * radius;
          if (!sphereLimited) {
            EXPECT_GE(fill, kDefaultFill - 1e-6);
          }
          if (fov <= 45.0) {
            EXPECT_FALSE(sphereLimited);
          }
          sphereLimitedCases += sphereLimited ? 1 : 0;
          EXPECT_NEAR(p.x0 + p.x1, 0.0, 1e-6);
          EXPECT_NEAR(p.y0 + p.y1, 0.0, 1e-6);
        }
  // Measured: 38 of the 504 cases keep the sphere distance, all at 90 degrees (flat plates, the rod).
  std::printf("%d of %d cases keep the bounding-sphere distance\n", sphereLimitedCases, cases);
  EXPECT_LT(sphereLimitedCases, cases / 10);
}

// The old rule (frontCamera: from +z, bounding sphere) left most of the frame empty; the new one
// fills it: the projected bounds rectangle covers a larger part of the image for every box.
TEST(DefaultCamera, FillsMoreThanTheFrontView) {
  for (const NamedBox& nb : boxes()) {
    if (glm::length(nb.bounds.extent()) == 0.0f) continue;
    const Projection old = project(frontCamera(nb.bounds, 640, 480, 45.0), nb.bounds);
    const Projection now = project(defaultCamera(nb.bounds, 640, 480, 45.0), nb.bounds);
    const double oldArea = 0.25 * (old.x1 - old.x0) * (old.y1 - old.y0);
    const double newArea = 0.25 * (now.x1 - now.x0) * (now.y1 - now.y0);
    std::printf("%-20s projected bounds cover %5.1f%% of the image (front view %5.1f%%)\n", nb.name,
                100.0 * newArea, 100.0 * oldArea);
    EXPECT_GT(newArea, 1.25 * oldArea) << nb.name;  // measured: 1.3x (the z-thin plate, face-on before) .. 200x
  }
}

// A thin plate lying in each axis plane is seen face-on enough to cover a large part of the
// image, where the front view (the old default) showed the y-thin plate as a line.
TEST(DefaultCamera, ThinPlateIsNotSeenEdgeOn) {
  const std::array<float, 3> halves[] = {{0.8f, 0.03f, 0.8f}, {0.8f, 0.8f, 0.03f}, {0.03f, 0.8f, 0.8f}};
  CpuRenderer renderer;
  RenderOptions o;
  o.want_depth = o.want_ids = false;
  const std::uint32_t W = 160, H = 120;
  for (const auto& half : halves) {
    const SvoObject obj = test::toObject(test::solidBox(64, half));
    o.lambda = static_cast<double>(obj.finestLevel());
    SCOPED_TRACE(std::to_string(half[0]) + "," + std::to_string(half[1]) + "," + std::to_string(half[2]));
    Frame f;
    ASSERT_EQ(renderer.render(obj, defaultCamera(obj.bounds(), W, H, 45.0), o, &f).message, "");
    const double fraction = static_cast<double>(f.stats.pixels_covered) / (W * H);
    EXPECT_GT(fraction, 0.25);
    if (half[1] < 0.1f) {
      Frame old;
      ASSERT_EQ(renderer.render(obj, frontCamera(obj.bounds(), W, H, 45.0), o, &old).message, "");
      EXPECT_LT(static_cast<double>(old.stats.pixels_covered) / (W * H), 0.05);  // edge-on: a line
    }
  }
}

TEST(FramedCamera, FlagRules) {
  const Bounds b = box({-1, 0, 2}, {3, 1, 5});
  const glm::dvec3 centre(b.center());
  const Camera def = defaultCamera(b, 200, 100, 45.0, UpAxis::PosZ);
  // No flags: the default camera.
  Camera c = framedCamera(b, 200, 100, 45.0, nullptr, nullptr, nullptr, UpAxis::PosZ);
  EXPECT_EQ(c.eye, def.eye);
  EXPECT_EQ(c.target, def.target);
  EXPECT_EQ(c.up, glm::dvec3(0, 0, 1));
  // --target only: same direction and distance from the given target.
  const glm::dvec3 t(10, 20, 30);
  c = framedCamera(b, 200, 100, 45.0, nullptr, &t, nullptr, UpAxis::PosZ);
  EXPECT_EQ(c.target, t);
  const glm::dvec3 off = c.eye - c.target;
  EXPECT_NEAR(glm::length(off), framingDistance(b, 200, 100, 45.0, UpAxis::PosZ), 1e-9);
  EXPECT_NEAR(glm::dot(glm::normalize(off), defaultViewDirection(UpAxis::PosZ)), 1.0, 1e-12);
  // --eye only: looks at the centre of the bounds.
  const glm::dvec3 e(0, -9, 3);
  c = framedCamera(b, 200, 100, 45.0, &e, nullptr, nullptr, UpAxis::PosZ);
  EXPECT_EQ(c.eye, e);
  EXPECT_EQ(c.target, centre);
  // --eye and --target; --up replaces the up vector.
  const glm::dvec3 up(1, 0, 0);
  c = framedCamera(b, 200, 100, 45.0, &e, &t, &up, UpAxis::PosZ);
  EXPECT_EQ(c.eye, e);
  EXPECT_EQ(c.target, t);
  EXPECT_EQ(c.up, up);
  c = framedCamera(b, 200, 100, 45.0, nullptr, nullptr, &up, UpAxis::PosY);
  EXPECT_EQ(c.eye, defaultCamera(b, 200, 100, 45.0).eye);
  EXPECT_EQ(c.up, up);
}

// An object's up axis comes from the metadata's "up_axis"; files without it are +y.
TEST(SvoObjectUpAxis, ReadFromMetadata) {
  format::Tree t = test::solidBox(8);
  {
    const SvoObject obj = test::toObject(t);  // shapes write {"generator":...} only
    EXPECT_FALSE(obj.upAxisRecorded());
    EXPECT_EQ(obj.upAxis(), UpAxis::PosY);
  }
  t.metadata = "{\"generator\":{\"tool\":\"svo-bake\"},\"up_axis\":\"+z\"}";
  {
    const SvoObject obj = test::toObject(t);
    EXPECT_TRUE(obj.upAxisRecorded());
    EXPECT_EQ(obj.upAxis(), UpAxis::PosZ);
  }
  t.metadata = "{\"up_axis\":\"z\"}";  // not one of the names
  {
    const SvoObject obj = test::toObject(t);
    EXPECT_FALSE(obj.upAxisRecorded());
    EXPECT_EQ(obj.upAxis(), UpAxis::PosY);
  }
  EXPECT_EQ(SvoObject().upAxis(), UpAxis::PosY);
}

}  // namespace
}  // namespace svo::runtime
