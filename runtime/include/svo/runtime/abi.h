// svo/runtime/abi.h
// Brief (API): compile-time checks that the application sees the runtime's public structs with
// the layout the library was built with. The structs hold glm::vec3 / glm::dvec3 (Camera,
// CameraBasis, Bounds, Shading); GLM_FORCE_* configuration macros (GLM_FORCE_DEFAULT_ALIGNED_GENTYPES
// with SIMD, GLM_FORCE_AVX, ...) give those types 16- or 32-byte sizes and alignments, which
// changed sizeof(Camera) from 88 to 128 bytes in a trial: a silent ABI break. Such a build now
// fails here with this message instead. Included by every header that exposes a GLM type.
#pragma once

#include <glm/vec3.hpp>

static_assert(sizeof(glm::vec3) == 3 * sizeof(float) && alignof(glm::vec3) == alignof(float),
              "svo runtime: glm::vec3 must be 3 packed floats (a GLM_FORCE_* option changed its layout; "
              "build the application without it or in a translation unit that does not include svo headers)");
static_assert(sizeof(glm::dvec3) == 3 * sizeof(double) && alignof(glm::dvec3) == alignof(double),
              "svo runtime: glm::dvec3 must be 3 packed doubles (a GLM_FORCE_* option changed its layout)");
