// svo/runtime/camera.h
// Brief: a pinhole camera in the object's world units, and the primary-ray convention every
// backend shares.
#pragma once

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

// The default view of svo-render: looking from the +z side toward -z at the centre of
// `bounds`, up = +y, at the distance where the bounds' enclosing sphere just fits the smaller
// of the two fields of view.
Camera defaultCamera(const Bounds& bounds, std::uint32_t width, std::uint32_t height,
                     double fov_deg = 45.0);
// Distance from the centre at which the default camera sits (same rule as defaultCamera).
double framingDistance(const Bounds& bounds, std::uint32_t width, std::uint32_t height,
                       double fov_deg);

// The camera of svo-render's (and svo-reference's) camera flags: defaultCamera(bounds, ...), then
// `target` (when non-null) replaces the target and `eye` (when non-null) the eye; with a target
// but no eye, the eye sits on the +z side of the target at the default framing distance. `up`
// replaces the up vector. The result is not validated (call validateCamera).
Camera framedCamera(const Bounds& bounds, std::uint32_t width, std::uint32_t height, double fov_deg,
                    const glm::dvec3* eye, const glm::dvec3* target, const glm::dvec3& up);

}  // namespace svo::runtime
