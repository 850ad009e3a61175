// Helpers of the mesh reference tests: analytic scenes (reusing the bake tests' builders) and
// bakes in memory.
#pragma once

#include <algorithm>  // before bake_test_util.h, which uses std::min/max of lists

#include "../bake/bake_test_util.h"
#include "svo/bake/bake.h"
#include "svo/format/format.h"
#include "svo/runtime/object.h"

#include <gtest/gtest.h>

#include <array>
#include <string>
#include <vector>

namespace svo::reference::testutil {

using bake::testutil::sphereScene;
using bake::testutil::updateBounds;

// Axis-aligned box [lo, hi] (per axis), 12 triangles wound outward, no normals.
inline bake::Scene boxScene(std::array<float, 3> lo, std::array<float, 3> hi) {
  bake::Scene s;
  bake::MeshPart p;
  for (int i = 0; i < 8; ++i) p.positions.push_back({(i & 1) ? hi[0] : lo[0], (i & 2) ? hi[1] : lo[1], (i & 4) ? hi[2] : lo[2]});
  const std::uint32_t q[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& f : q) {
    p.triangles.push_back({f[0], f[1], f[2]});
    p.triangles.push_back({f[0], f[2], f[3]});
  }
  p.name = "box";
  s.parts.push_back(p);
  updateBounds(&s);
  return s;
}

// Bakes `scene` at `resolution` into an opened SvoObject.
inline void bakeToObject(const bake::Scene& scene, std::uint32_t resolution, runtime::SvoObject* obj) {
  bake::BakeOptions bo;
  bo.resolution = resolution;
  format::Tree tree;
  ASSERT_FALSE(bake::bake(bo, scene, &tree, nullptr, nullptr)) << "bake failed";
  std::vector<std::uint8_t> bytes;
  ASSERT_FALSE(format::serialize(tree, &bytes));
  ASSERT_FALSE(runtime::SvoObject::fromBytes(std::move(bytes), obj, false, "test"));
}

}  // namespace svo::reference::testutil
