// svo/runtime/shading.h
// Brief (API): the shading model of renderer.h as one function, shared by the CPU ray tracer and any
// other renderer that must produce the same bytes (the Embree mesh reference, svo/reference;
// the GL backend's shaders mirror it and take its light vector from lightDirection).
//   light  = lightDirection(shading, basis)
//   n      = -n if two-sided and n.x*d.x + n.y*d.y + n.z*d.z > 0 (d: the ray direction)
//   linear = srgbToLinear(base) * (ambient + diffuse * max(0, dot(n, light)))
//   pixel  = linearToSrgb(linear), rounded to 8 bits
// The sRGB curves are 4096-interval tables with linear interpolation (deterministic, well under
// 1/255 from the analytic curves).
#pragma once

#include "svo/runtime/camera.h"
#include "svo/runtime/renderer.h"

#include <glm/vec3.hpp>

#include <cstdint>

namespace svo::runtime {

// The unit world-space vector toward the light that every renderer uses for `basis`'s camera:
// LightMode::World: shading.light normalised; LightMode::Headlight: shading.headlight read in
// the camera basis, h.x * right + h.y * up - h.z * forward, normalised (float, in this order).
// `shading` must be valid (validateShading empty).
glm::vec3 lightDirection(const Shading& shading, const CameraBasis& basis);

// The two-sided rule: `normal` turned to face the viewer of a ray with direction `ray` (any
// length): -normal when normal.x*ray.x + normal.y*ray.y + normal.z*ray.z > 0, else normal.
// (Inline: the ray tracers call it once per hit.) Written out, not glm::dot, so that the GLSL
// twin computes the same sum in the same order.
inline glm::vec3 faceViewer(const glm::vec3& normal, const glm::vec3& ray) {
  const float nd = normal.x * ray.x + normal.y * ray.y + normal.z * ray.z;
  return nd > 0.0f ? -normal : normal;
}

class Shader {
 public:
  // The light is lightDirection(shading, basis); `shading` must be valid.
  Shader(const Shading& shading, const CameraBasis& basis);
  // `base`: sRGB colour in [0,1] per channel; `normal`: unit normal (world space); `ray`: the
  // pixel's ray direction (for the two-sided rule). shade(base, n, d) is
  // shadeLit(base, light(n, d)), operation for operation.
  void shade(const glm::vec3& base, const glm::vec3& normal, const glm::vec3& ray, std::uint8_t out[3]) const;
  // ambient + diffuse * max(0, dot(n', light)) with n' = faceViewer(normal, ray) when two-sided,
  // else normal: the factor the linear colour is scaled by.
  float light(const glm::vec3& normal, const glm::vec3& ray) const {
    const glm::vec3 n = two_sided_ ? faceViewer(normal, ray) : normal;
    const float d = n.x * light_.x + n.y * light_.y + n.z * light_.z;  // glm::dot's order
    const float lambert = d > 0.0f ? d : 0.0f;                         // std::max(0, d)
    return ambient_ + diffuse_ * lambert;
  }
  // The pixel for a given factor `k` (e.g. one interpolated between two normals' factors).
  void shadeLit(const glm::vec3& base, float k, std::uint8_t out[3]) const;
  const glm::vec3& lightVector() const { return light_; }  // lightDirection(shading, basis)
  bool twoSided() const { return two_sided_; }

 private:
  glm::vec3 light_;
  float ambient_;
  float diffuse_;
  bool two_sided_;
};

// The transfer curves the shader uses (tables, [0,1] in and out; inputs are clamped).
float srgbToLinearTable(float v);
float linearToSrgbTable(float v);

}  // namespace svo::runtime
