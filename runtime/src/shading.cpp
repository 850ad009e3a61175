// The shading model of renderer.h (see shading.h): sRGB tables and the Lambert term.
#include "svo/runtime/shading.h"

#include <glm/geometric.hpp>

#include <algorithm>
#include <array>
#include <cmath>

namespace svo::runtime {

namespace {

// sRGB transfer functions as 4096-interval lookup tables with linear interpolation: exact
// at the table points, deterministic, and well under 1/255 from the analytic curves.
constexpr int kLutSize = 4096;

float srgbToLinearExact(float v) {
  return v <= 0.04045f ? v / 12.92f : std::pow((v + 0.055f) / 1.055f, 2.4f);
}
float linearToSrgbExact(float v) {
  return v <= 0.0031308f ? v * 12.92f : 1.055f * std::pow(v, 1.0f / 2.4f) - 0.055f;
}

struct Luts {
  std::array<float, kLutSize + 1> decode{};
  std::array<float, kLutSize + 1> encode{};
  Luts() {
    for (int i = 0; i <= kLutSize; ++i) {
      const float x = static_cast<float>(i) / static_cast<float>(kLutSize);
      decode[static_cast<std::size_t>(i)] = srgbToLinearExact(x);
      encode[static_cast<std::size_t>(i)] = linearToSrgbExact(x);
    }
  }
};
const Luts& luts() {
  static const Luts l;
  return l;
}

inline float lutEval(const std::array<float, kLutSize + 1>& t, float x) {
  x = std::min(std::max(x, 0.0f), 1.0f) * static_cast<float>(kLutSize);
  const int i = std::min(static_cast<int>(x), kLutSize - 1);
  const float f = x - static_cast<float>(i);
  const std::size_t k = static_cast<std::size_t>(i);
  return t[k] + (t[k + 1] - t[k]) * f;
}

// std::round for the clamped value, without the library call: for s in [0, 255] the integer
// part is exact and s - i is exact, so i + (s - i >= 0.5) is round-half-away-from-zero.
inline std::uint8_t toByte(float v) {
  const float s = std::min(std::max(v, 0.0f), 1.0f) * 255.0f;
  const int i = static_cast<int>(s);
  return static_cast<std::uint8_t>(i + (s - static_cast<float>(i) >= 0.5f ? 1 : 0));
}

}  // namespace

float srgbToLinearTable(float v) { return lutEval(luts().decode, v); }
float linearToSrgbTable(float v) { return lutEval(luts().encode, v); }

glm::vec3 lightDirection(const Shading& shading, const CameraBasis& basis) {
  glm::vec3 v = shading.light;
  if (shading.mode == LightMode::Headlight) {
    const glm::vec3& h = shading.headlight;
    v = h.x * basis.right + h.y * basis.up - h.z * basis.forward;
  }
  return v / std::sqrt(glm::dot(v, v));
}

Shader::Shader(const Shading& shading, const CameraBasis& basis)
    : light_(lightDirection(shading, basis)),
      ambient_(shading.ambient),
      diffuse_(shading.diffuse),
      two_sided_(shading.two_sided) {
  luts();  // build the tables before any parallel use
}

void Shader::shade(const glm::vec3& base, const glm::vec3& normal, const glm::vec3& ray,
                   std::uint8_t out[3]) const {
  shadeLit(base, light(normal, ray), out);
}

void Shader::shadeLit(const glm::vec3& base, float k, std::uint8_t out[3]) const {
  const Luts& lut = luts();
  for (int ch = 0; ch < 3; ++ch) {
    const float lin = lutEval(lut.decode, base[ch]) * k;
    out[ch] = toByte(lutEval(lut.encode, lin));
  }
}

}  // namespace svo::runtime
