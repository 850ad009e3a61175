// Camera validation, basis and the default framing rule.
#include "svo/runtime/camera.h"

#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>

namespace svo::runtime {

namespace {
bool finite(const glm::dvec3& v) { return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z); }
constexpr double kPi = 3.14159265358979323846;
}  // namespace

std::string validateCamera(const Camera& c) {
  if (c.width < 1 || c.width > kMaxImageSide)
    return "image width " + std::to_string(c.width) + " is outside 1.." + std::to_string(kMaxImageSide);
  if (c.height < 1 || c.height > kMaxImageSide)
    return "image height " + std::to_string(c.height) + " is outside 1.." + std::to_string(kMaxImageSide);
  if (static_cast<std::uint64_t>(c.width) * c.height > kMaxImagePixels)
    return "image of " + std::to_string(c.width) + "x" + std::to_string(c.height) + " pixels exceeds " +
           std::to_string(kMaxImagePixels) + " pixels";
  if (!std::isfinite(c.fov_deg) || !(c.fov_deg >= 0.01) || !(c.fov_deg <= 179.0))
    return "vertical field of view must be between 0.01 and 179 degrees";
  if (!finite(c.eye) || !finite(c.target) || !finite(c.up)) return "eye, target and up must be finite";
  const glm::dvec3 f = c.target - c.eye;
  const double len = glm::length(f);
  if (!(len > 1e-9 * std::max(1.0, glm::length(c.eye)))) return "eye and target coincide";
  const double ul = glm::length(c.up);
  if (!(ul > 0.0)) return "up vector is zero";
  const double s = glm::length(glm::cross(f / len, c.up / ul));
  if (!(s > 1e-6)) return "up vector is parallel to the view direction";
  return {};
}

CameraBasis cameraBasis(const Camera& c) {
  const glm::dvec3 f = glm::normalize(c.target - c.eye);
  const glm::dvec3 r = glm::normalize(glm::cross(f, c.up));
  const glm::dvec3 u = glm::cross(r, f);
  CameraBasis b;
  b.eye = glm::vec3(c.eye);
  b.forward = glm::vec3(f);
  b.right = glm::vec3(r);
  b.up = glm::vec3(u);
  b.tan_half_fov_y = static_cast<float>(std::tan(c.fov_deg * kPi / 360.0));
  b.aspect = static_cast<float>(static_cast<double>(c.width) / static_cast<double>(c.height));
  b.width = c.width;
  b.height = c.height;
  return b;
}

glm::vec3 CameraBasis::rayDirection(std::uint32_t x, std::uint32_t y) const {
  const float sx = ((static_cast<float>(x) + 0.5f) / static_cast<float>(width) * 2.0f - 1.0f) *
                   tan_half_fov_y * aspect;
  const float sy = (1.0f - (static_cast<float>(y) + 0.5f) / static_cast<float>(height) * 2.0f) *
                   tan_half_fov_y;
  return forward + sx * right + sy * up;
}

double framingDistance(const Bounds& bounds, std::uint32_t width, std::uint32_t height, double fov_deg) {
  double r = 0.5 * glm::length(glm::dvec3(bounds.extent()));
  if (!(r > 0.0) || !std::isfinite(r)) r = 1.0;
  const double halfY = fov_deg * kPi / 360.0;
  const double aspect = static_cast<double>(width) / static_cast<double>(std::max<std::uint32_t>(height, 1));
  const double halfX = std::atan(std::tan(halfY) * aspect);
  return r / std::sin(std::min(halfX, halfY));
}

Camera defaultCamera(const Bounds& bounds, std::uint32_t width, std::uint32_t height, double fov_deg) {
  Camera c;
  c.width = width;
  c.height = height;
  c.fov_deg = fov_deg;
  const glm::dvec3 centre(bounds.center());
  c.target = centre;
  c.eye = centre + glm::dvec3(0.0, 0.0, framingDistance(bounds, width, height, fov_deg));
  c.up = glm::dvec3(0.0, 1.0, 0.0);
  return c;
}

Camera framedCamera(const Bounds& bounds, std::uint32_t width, std::uint32_t height, double fov_deg,
                    const glm::dvec3* eye, const glm::dvec3* target, const glm::dvec3& up) {
  Camera c = defaultCamera(bounds, width, height, fov_deg);
  if (target) c.target = *target;
  if (eye) c.eye = *eye;
  else if (target) c.eye = c.target + glm::dvec3(0, 0, glm::length(c.eye - glm::dvec3(bounds.center())));
  c.up = up;
  return c;
}

bool projectedPixelRect(const CameraBasis& basis, const glm::vec3& boxMin, const glm::vec3& boxMax, float rect[4]) {
  rect[0] = -1e30f;
  rect[1] = 1e30f;
  rect[2] = -1e30f;
  rect[3] = 1e30f;
  const float W = static_cast<float>(basis.width), H = static_cast<float>(basis.height);
  float x0 = 1e30f, x1 = -1e30f, y0 = 1e30f, y1 = -1e30f;
  for (unsigned corner = 0; corner < 8; ++corner) {
    const glm::vec3 c((corner & 1u) ? boxMax.x : boxMin.x, (corner & 2u) ? boxMax.y : boxMin.y,
                      (corner & 4u) ? boxMax.z : boxMin.z);
    const glm::vec3 v = c - basis.eye;
    const float z = glm::dot(v, basis.forward);
    if (!(z > 1e-6f * (1.0f + glm::length(v)))) return false;
    const float sx = glm::dot(v, basis.right) / z / (basis.tan_half_fov_y * basis.aspect);
    const float sy = glm::dot(v, basis.up) / z / basis.tan_half_fov_y;
    const float px = (sx + 1.0f) * 0.5f * W - 0.5f;
    const float py = (1.0f - sy) * 0.5f * H - 0.5f;
    x0 = std::min(x0, px);
    x1 = std::max(x1, px);
    y0 = std::min(y0, py);
    y1 = std::max(y1, py);
  }
  rect[0] = x0 - 1.0f;
  rect[1] = x1 + 1.0f;
  rect[2] = y0 - 1.0f;
  rect[3] = y1 + 1.0f;
  return true;
}

}  // namespace svo::runtime
