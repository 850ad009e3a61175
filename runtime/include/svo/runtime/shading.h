// svo/runtime/shading.h
// Brief: the shading model of renderer.h as one function, shared by the CPU ray tracer and any
// other renderer that must produce the same bytes (the Embree mesh reference, svo/reference).
//   linear = srgbToLinear(base) * (ambient + diffuse * max(0, dot(n, light)))
//   pixel  = linearToSrgb(linear), rounded to 8 bits
// The sRGB curves are 4096-interval tables with linear interpolation (deterministic, well under
// 1/255 from the analytic curves).
#pragma once

#include "svo/runtime/renderer.h"

#include <glm/vec3.hpp>

#include <cstdint>

namespace svo::runtime {

class Shader {
 public:
  explicit Shader(const Shading& shading);
  // `base`: sRGB colour in [0,1] per channel; `normal`: unit normal (world space).
  // shade(base, n) is shadeLit(base, light(n)), operation for operation.
  void shade(const glm::vec3& base, const glm::vec3& normal, std::uint8_t out[3]) const;
  // ambient + diffuse * max(0, dot(normal, light)): the factor the linear colour is scaled by.
  float light(const glm::vec3& normal) const;
  // The pixel for a given factor `k` (e.g. one interpolated between two normals' factors).
  void shadeLit(const glm::vec3& base, float k, std::uint8_t out[3]) const;

 private:
  glm::vec3 light_;
  float ambient_;
  float diffuse_;
};

// The transfer curves the shader uses (tables, [0,1] in and out; inputs are clamped).
float srgbToLinearTable(float v);
float linearToSrgbTable(float v);

}  // namespace svo::runtime
