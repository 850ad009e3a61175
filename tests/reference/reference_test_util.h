// Helpers of the mesh reference tests: analytic scenes (reusing the bake tests' builders) and
// bakes in memory.
#pragma once

#include "../bake/bake_test_util.h"
#include "svo/bake/bake.h"
#include "svo/format/format.h"
#include "svo/runtime/object.h"

#include <gtest/gtest.h>

#include <array>
#include <string>
#include <vector>

namespace svo::reference::testutil {

using bake::testutil::boxScene;
using bake::testutil::sphereScene;
using bake::testutil::updateBounds;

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
