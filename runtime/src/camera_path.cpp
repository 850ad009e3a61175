// Camera paths of the fly-throughs (svo-render and svo-reference --path).
#include "svo/runtime/camera_path.h"

#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>

namespace svo::runtime {

namespace {
constexpr double kPi = 3.14159265358979323846;
}

bool parseCameraPath(std::string_view s, CameraPath* out) {
  if (s == "dolly") *out = CameraPath::Dolly;
  else if (s == "orbit") *out = CameraPath::Orbit;
  else return false;
  return true;
}

Camera pathCamera(const Camera& base, const Bounds& bounds, CameraPath path, int k, int n, UpAxis up) {
  const double fov = base.fov_deg;
  const double frameDist = framingDistance(bounds, base.width, base.height, fov, up);
  // The orbit turns the view: it keeps the whole bounding sphere's distance so that no direction
  // of the turn clips the object.
  const double orbitDist = sphereFramingDistance(bounds, base.width, base.height, fov);
  const double radius = 0.5 * glm::length(glm::dvec3(bounds.extent()));
  const double tanHalf = std::tan(fov * kPi / 360.0);
  glm::dvec3 axis = base.eye - base.target;
  axis = glm::length(axis) > 0 ? glm::normalize(axis) : glm::dvec3(0, 0, 1);
  const double u = n > 1 ? static_cast<double>(k) / static_cast<double>(n - 1) : 0.0;
  Camera cam = base;
  if (path == CameraPath::Dolly) {
    const double farDist = std::max(frameDist * 1.01, radius * static_cast<double>(base.height) / (4.0 * tanHalf));
    const double d = farDist * std::pow(frameDist / farDist, u);
    cam.eye = cam.target + axis * d;
  } else {
    const double theta = 2.0 * kPi * static_cast<double>(k) / static_cast<double>(n);
    const glm::dvec3 upn = glm::normalize(cam.up);
    const glm::dvec3 a0 = glm::normalize(axis - upn * glm::dot(axis, upn));
    const glm::dvec3 a1 = glm::cross(upn, a0);
    const double d = orbitDist * std::pow(2.0, 1.0 + std::sin(2.0 * theta));
    cam.eye = cam.target + (a0 * std::cos(theta) + a1 * std::sin(theta)) * d + upn * (glm::dot(axis, upn) * d);
  }
  return cam;
}

}  // namespace svo::runtime
