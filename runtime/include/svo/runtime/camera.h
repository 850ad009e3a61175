// svo/runtime/camera.h
// Brief: a pinhole camera in the object's world units, and the primary-ray convention every
// backend shares.
#pragma once

#include "svo/format/up_axis.h"
#include "svo/runtime/object.h"

#include <glm/vec3.hpp>

#include <cstdint>
#include <string>

namespace svo::runtime {

inline constexpr std::uint32_t kMaxImageSide = 16384;        // pixels, per axis
inline constexpr std::uint64_t kMaxImagePixels = 1ull << 26;  // 8192 x 8192

// Eye, target and up in world units; vertical field of view in degrees (0 < fov < 180);
// image size in pixels (1 .. kMaxImageSide per side, at most kMaxImagePixels in all).
struct Camera {
  glm::dvec3 eye{0.0, 0.0, 1.0};
  glm::dvec3 target{0.0, 0.0, 0.0};
  glm::dvec3 up{0.0, 1.0, 0.0};
  double fov_deg = 45.0;
  std::uint32_t width = 640;
  std::uint32_t height = 480;
};

// Empty when the camera is usable, else one sentence naming the bad field.
std::string validateCamera(const Camera& camera);

// The camera's orthonormal basis and the per-pixel ray rule. Pixel (x, y), with y = 0 the top
// row, shoots the ray eye + t * d where
//   d = forward + ((x + 0.5) / W * 2 - 1) * tan(fov/2) * (W/H) * right
//               + (1 - (y + 0.5) / H * 2) * tan(fov/2) * upOrtho,
// so d has a forward component of exactly 1 and the ray parameter t IS the linear depth along
// the view axis (distance from the eye's image plane), in world units.
struct CameraBasis {
  glm::vec3 eye{0.0f};
  glm::vec3 forward{0.0f, 0.0f, -1.0f};
  glm::vec3 right{1.0f, 0.0f, 0.0f};
  glm::vec3 up{0.0f, 1.0f, 0.0f};
  float tan_half_fov_y = 1.0f;
  float aspect = 1.0f;  // width / height
  std::uint32_t width = 1;
  std::uint32_t height = 1;
  glm::vec3 rayDirection(std::uint32_t x, std::uint32_t y) const;
};
// The camera must be valid (validateCamera empty).
CameraBasis cameraBasis(const Camera& camera);

// Rectangle {x0, x1, y0, y1} in pixel-centre coordinates (pixel (i, j) is at (i, j); y down)
// that holds the projection of the box [boxMin, boxMax], plus one pixel of margin. A pixel
// outside it cannot see the box. When part of the box is at or behind the eye plane the
// rectangle is unbounded (+-1e30) and the function returns false. Shared by every backend so
// that all of them skip exactly the same pixels.
bool projectedPixelRect(const CameraBasis& basis, const glm::vec3& boxMin, const glm::vec3& boxMax, float rect[4]);

// ---- The default view (docs/RUNTIME.md, "Default camera") ------------------------------------
// Every CLI, test helper and benchmark that does not place the camera itself uses this rule, and
// the GL backend takes its camera from them, so all renderers show an object the same way.
//
// The up axis (format::UpAxis: recorded by svo-bake in the .svo metadata, from the source format
// or --up-axis; files without it are +y) picks a frame: up U, front F (the side the object is
// expected to face) and right R = U x F, a proper rotation of the glTF frame (+y up, front +z):
//   +y: F +z, R +x    -y: F -z, R +x    +z: F -y, R +x    -z: F +y, R +x
//   +x: F +z, R -y    -x: F +z, R +y
// The view direction (from the object toward the eye) is the three-quarter view
//   cos(elevation) * (cos(azimuth) * F + sin(azimuth) * R) + sin(elevation) * U
// with azimuth 45 degrees (from the front toward the right) and elevation 30 degrees: front,
// side and top all visible, no axis-aligned face seen edge-on (each axis has a component of at
// least 0.5), the front dominating the top.
using format::UpAxis;
inline constexpr double kDefaultAzimuthDeg = 45.0;
inline constexpr double kDefaultElevationDeg = 30.0;
// Fraction of the limiting image axis (the one the bounds fill first) that the projected bounds
// box spans in the default framing: 5% margin on each side.
inline constexpr double kDefaultFill = 0.9;

glm::dvec3 upAxisVector(UpAxis up);  // unit
glm::dvec3 frontVector(UpAxis up);   // unit, perpendicular to upAxisVector(up)
// Unit vector from the object toward the eye of the default view.
glm::dvec3 defaultViewDirection(UpAxis up);

// The camera looking along -viewDir (viewDir: from the object toward the eye, not parallel to
// `up`) with up vector `up`, placed at the smallest distance at which all 8 corners of `bounds`
// project inside the image, and shifted sideways so that the projected box is centred: it spans
// exactly `fill` (0 < fill <= 1) of the image along the limiting axis and is centred on both.
// The target is the point of the optical axis at the depth of the box centre (the box centre
// itself when the projection is symmetric). The eye stays outside the bounding sphere (its
// distance to the target is at least half the box diagonal): at wide fields of view (about 80
// degrees and more) the fit alone could put the eye on a corner of a flat box, and there the
// projected box fills less than `fill`. Solved per corner: |x_c| <= fill * tan(fov_x / 2) *
// z_c for every corner and both axes is linear in the eye position, which gives the depth in
// closed form; the sideways offset is found by bisection. Empty bounds (zero extent) are framed
// as a cube of side 1 around their centre.
Camera framedAlong(const Bounds& bounds, std::uint32_t width, std::uint32_t height, double fov_deg,
                   const glm::dvec3& viewDir, const glm::dvec3& up, double fill = kDefaultFill);

// The default view: framedAlong(bounds, ..., defaultViewDirection(up), upAxisVector(up)).
Camera defaultCamera(const Bounds& bounds, std::uint32_t width, std::uint32_t height,
                     double fov_deg = 45.0, UpAxis up = UpAxis::PosY);
// Distance from the default camera's eye to its target (same rule as defaultCamera).
double framingDistance(const Bounds& bounds, std::uint32_t width, std::uint32_t height,
                       double fov_deg, UpAxis up = UpAxis::PosY);

// The view every renderer used before the three-quarter default: from the +z side toward -z at
// the centre of `bounds`, up +y, at sphereFramingDistance. Kept for tests and benchmarks whose
// figures were measured in that setting and are not about the default view.
Camera frontCamera(const Bounds& bounds, std::uint32_t width, std::uint32_t height, double fov_deg = 45.0);
// Distance at which the bounds' enclosing sphere just fits the smaller of the two fields of
// view: the object stays inside the frame from every direction (svo-render's orbit uses it).
double sphereFramingDistance(const Bounds& bounds, std::uint32_t width, std::uint32_t height, double fov_deg);

// The camera of svo-render's (and svo-reference's) camera flags. Without `eye` and `target`:
// defaultCamera(bounds, ..., upAxis). With `target` only: the eye along the default view
// direction from it, at framingDistance. With `eye` only: looking at the centre of `bounds`.
// `up` (when non-null) replaces the up vector, which is otherwise upAxisVector(upAxis). The
// result is not validated (call validateCamera).
Camera framedCamera(const Bounds& bounds, std::uint32_t width, std::uint32_t height, double fov_deg,
                    const glm::dvec3* eye, const glm::dvec3* target, const glm::dvec3* up,
                    UpAxis upAxis = UpAxis::PosY);

}  // namespace svo::runtime
