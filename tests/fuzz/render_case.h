// The renderer fuzz case: bytes -> a VALID but odd tree, a camera and render options -> a CPU
// render whose frame must keep every promise of renderer.h. Used by the libFuzzer target
// (fuzz_render_valid.cpp) and by the gtest that replays committed inputs
// (tests/runtime/test_fuzz_regressions.cpp). docs/FUZZING.md.
//
// The bytes choose: a resolution 1..65536; leaves as a list of cells, a dense block (a full
// grid), or a sparse lattice (every parent of a leaf misses seven children); colours and normals;
// optionally arbitrary fade indices 0..14 and parent attributes; voxel size, grid origin and
// bounds from denormal to FLT_MAX, bounds inverted or far from the grid. The tree is serialized
// and opened with full validation, which must accept it. Then a camera (default view, inside the
// grid, far away, degenerate), an image up to 32x24, lambda (0, finest, an integer, between, or
// anything) and every RenderOptions choice (the lighting too). The render must refuse exactly when
// validateCamera/validateOptions do, else give a frame that passes checkFrame
// (tests/runtime/frame_checks.h), and with two threads the same frame as with one.
#pragma once

#include "../format/test_trees.h"
#include "../runtime/frame_checks.h"
#include "byte_reader.h"
#include "svo/format/slab.h"
#include "svo/runtime/cpu_renderer.h"

#include <algorithm>
#include <cfloat>
#include <cmath>
#include <string>
#include <vector>

namespace svo::fuzz {

namespace render_case_detail {

inline float pickFloat(ByteReader& in, bool positive) {
  static const float kTable[] = {0.5f, 1.0f, 1e-3f, 1e-20f, 1e-38f, FLT_MIN, 1e-45f /* denormal */,
                                 1e6f, 1e20f, 1e30f, 1e38f, FLT_MAX, 3.0f, 1000.25f};
  constexpr unsigned kCount = sizeof kTable / sizeof kTable[0];
  const unsigned k = in.range(0, kCount + 1);
  float v = k < kCount ? kTable[k] : k == kCount ? in.raw<float>() : 0.0f;
  if (!std::isfinite(v)) v = 1.0f;
  if (positive) return v > 0.0f ? v : (v < 0.0f ? -v : 1.0f);
  return in.flag() ? -v : v;
}

inline std::vector<test::Leaf> pickLeaves(ByteReader& in, std::uint32_t res) {
  std::vector<test::Leaf> leaves;
  auto leaf = [&](std::uint32_t x, std::uint32_t y, std::uint32_t z) {
    test::Leaf l{x, y, z, {0, 0, 0}, 0};
    l.rgb = {in.raw<std::uint8_t>(), in.raw<std::uint8_t>(), in.raw<std::uint8_t>()};
    l.normal = in.raw<std::uint16_t>();
    leaves.push_back(l);
  };
  const unsigned mode = in.range(0, 2);
  if (mode == 0) {  // a list of cells (duplicates collapse)
    const unsigned count = in.range(1, 48);
    for (unsigned i = 0; i < count; ++i) {
      const std::uint32_t x = in.range(0, res - 1), y = in.range(0, res - 1), z = in.range(0, res - 1);
      leaf(x, y, z);
    }
    return leaves;
  }
  // A block of cells, every `stride`-th along each axis (stride 1: dense; >= 2: every parent of
  // a leaf misses seven children). At most 16^3 leaves.
  const std::uint32_t stride = mode == 1 ? 1u : std::min<std::uint32_t>(res, 1u << in.range(1, 4));
  const std::uint32_t maxSide = std::min<std::uint32_t>(16, std::max<std::uint32_t>(1, res / stride));
  std::uint32_t side[3], origin[3];
  for (int a = 0; a < 3; ++a) {
    side[a] = in.range(1, maxSide);
    origin[a] = in.range(0, res - (side[a] - 1) * stride - 1);
  }
  for (std::uint32_t z = 0; z < side[2]; ++z)
    for (std::uint32_t y = 0; y < side[1]; ++y)
      for (std::uint32_t x = 0; x < side[0]; ++x) leaf(origin[0] + x * stride, origin[1] + y * stride, origin[2] + z * stride);
  return leaves;
}

inline glm::dvec3 pickPoint(ByteReader& in, const runtime::Bounds& grid) {
  const glm::dvec3 lo(grid.min), hi(grid.max);
  switch (in.range(0, 3)) {
    case 0: {  // inside (or on) the grid
      const double fx = in.unit(), fy = in.unit(), fz = in.unit();
      return lo + (hi - lo) * glm::dvec3(fx, fy, fz);
    }
    case 1: {  // around the grid, up to a few grid sizes away
      const double fx = in.between(-4.0, 5.0), fy = in.between(-4.0, 5.0), fz = in.between(-4.0, 5.0);
      return lo + (hi - lo) * glm::dvec3(fx, fy, fz);
    }
    case 2: {
      const float x = pickFloat(in, false), y = pickFloat(in, false), z = pickFloat(in, false);
      return glm::dvec3(x, y, z);
    }
    default: {
      const double x = in.raw<double>(), y = in.raw<double>(), z = in.raw<double>();
      return glm::dvec3(x, y, z);
    }
  }
}

inline bool sameFrame(const runtime::Frame& a, const runtime::Frame& b) {
  auto same = [](float x, float y) { return x == y || (std::isnan(x) && std::isnan(y)); };
  return a.color == b.color && a.coverage == b.coverage && a.ids == b.ids && a.depth.size() == b.depth.size() &&
         std::equal(a.depth.begin(), a.depth.end(), b.depth.begin(), same) &&
         a.stats.voxels_drawn == b.stats.voxels_drawn && a.stats.nodes_visited == b.stats.nodes_visited;
}

}  // namespace render_case_detail

// Empty when the case keeps every promise, else what broke.
inline std::string renderFuzzCase(const std::uint8_t* data, std::size_t size) {
  using namespace render_case_detail;
  ByteReader in(data, size);
  const std::uint32_t res = 1u << in.range(0, 16);
  format::Tree tree = test::buildTree(res, pickLeaves(in, res));
  if (in.flag())  // arbitrary (valid) fade indices, including 7..13 and 14
    for (auto& level : tree.levels)
      for (auto& f : level.fade) f = static_cast<std::uint8_t>(in.range(0, format::kDirectionsPerSlot - 1));
  if (in.flag())  // arbitrary parent attributes
    for (std::size_t l = 0; l + 1 < tree.levels.size(); ++l) {
      for (auto& c : tree.levels[l].colors) c = in.raw<std::uint8_t>();
      for (auto& nv : tree.levels[l].normals) nv = in.raw<std::uint16_t>();
    }
  tree.voxel_size = pickFloat(in, true);
  for (int a = 0; a < 3; ++a) tree.grid_origin[a] = pickFloat(in, false);
  switch (in.range(0, 2)) {
    case 0:  // the grid's extent, as far as it is finite
      for (int a = 0; a < 3; ++a) {
        tree.bounds_min[a] = tree.grid_origin[a];
        const float hi = tree.grid_origin[a] + static_cast<float>(res) * tree.voxel_size;
        tree.bounds_max[a] = std::isfinite(hi) ? hi : FLT_MAX;
      }
      break;
    case 1:  // anything finite: inverted, far away, FLT_MAX
      for (int a = 0; a < 3; ++a) {
        tree.bounds_min[a] = pickFloat(in, false);
        tree.bounds_max[a] = pickFloat(in, false);
      }
      break;
    default:
      break;  // buildTree's
  }
  std::vector<std::uint8_t> bytes;
  if (format::Error e = format::serialize(tree, &bytes)) return "serialize refused a valid tree: " + e.message;
  runtime::SvoObject object;
  if (runtime::Error e = runtime::SvoObject::fromBytes(std::move(bytes), &object))
    return "full validation refused a valid tree: " + e.message;

  runtime::Camera cam;
  cam.width = in.range(1, 32);
  cam.height = in.range(1, 24);
  const runtime::Bounds grid = object.gridBounds();
  if (in.flag()) {
    const bool ofGrid = in.flag();
    cam = runtime::defaultCamera(ofGrid ? grid : object.bounds(), cam.width, cam.height);
  } else {
    cam.eye = pickPoint(in, grid);
    cam.target = pickPoint(in, grid);
    static const glm::dvec3 kUps[] = {{0, 1, 0}, {1, 0, 0}, {0, 0, 1}, {0, -1, 0}};
    if (in.flag()) {
      cam.up = kUps[in.range(0, 3)];
    } else {
      const double x = in.raw<double>(), y = in.raw<double>(), z = in.raw<double>();
      cam.up = glm::dvec3(x, y, z);
    }
    cam.fov_deg = in.between(0.005, 179.5);
  }

  runtime::RenderOptions opt;
  const double finest = object.finestLevel();
  switch (in.range(0, 4)) {
    case 0: opt.lambda = 0.0; break;
    case 1: opt.lambda = finest; break;
    case 2: opt.lambda = std::floor(in.unit() * finest); break;
    case 3: opt.lambda = in.unit() * finest; break;
    default: opt.lambda = in.raw<double>(); break;  // usually out of range
  }
  opt.transition = static_cast<runtime::Transition>(in.range(0, 2));
  opt.rounding = in.flag() ? runtime::Rounding::Floor : runtime::Rounding::Nearest;
  opt.shrink = in.flag() ? runtime::ShrinkCurve::Linear : runtime::ShrinkCurve::Area;
  switch (in.range(0, 2)) {
    case 0: opt.shape = runtime::ShrinkShape::Clustered; break;
    case 1: opt.shape = runtime::ShrinkShape::Uniform; break;
    default: opt.shape = runtime::ShrinkShape::AlongFade; break;
  }
  opt.want_depth = in.flag();
  opt.want_ids = in.flag();
  opt.count_voxels = in.flag();
  opt.background[0] = in.raw<std::uint8_t>();
  opt.max_threads = 1;
  const bool twoThreads = in.flag();
  // The lighting, read after every older choice so that the committed inputs keep their cases
  // (past the end: the default headlight, two-sided): the light mode, a raw vector for it (zero,
  // non-finite and overflowing ones must be refused) and one-sided.
  if (in.flag()) {
    opt.shading.mode = in.flag() ? runtime::LightMode::World : runtime::LightMode::Headlight;
    glm::vec3& v = opt.shading.mode == runtime::LightMode::World ? opt.shading.light : opt.shading.headlight;
    v.x = in.raw<float>();
    v.y = in.raw<float>();
    v.z = in.raw<float>();
  }
  opt.shading.two_sided = !in.flag();
  // Voxel shapes (format 1.1 slabs, docs/RUNTIME.md "Voxel shape: slabs"), read last for the
  // same reason: arbitrary canonical slab bytes on every level (the tree is serialized again),
  // drawn or ignored (VoxelShape::Cube).
  if (in.flag()) {
    for (auto& level : tree.levels) {
      level.slabs.resize(level.nodeCount());
      for (auto& b : level.slabs) {
        b = in.raw<std::uint8_t>();
        if (!format::isCanonicalSlab(b)) b = format::kSlabFull;
      }
    }
    std::vector<std::uint8_t> shaped;
    if (format::Error e = format::serialize(tree, &shaped)) return "serialize refused a valid shaped tree: " + e.message;
    if (runtime::Error e = runtime::SvoObject::fromBytes(std::move(shaped), &object))
      return "full validation refused a valid shaped tree: " + e.message;
    if (!object.hasSlabs()) return "a shaped tree has no slabs";
    opt.voxel_shape = in.flag() ? runtime::VoxelShape::Cube : runtime::VoxelShape::Auto;
  }

  runtime::CpuRenderer renderer;
  runtime::Frame frame;
  const std::string err = renderer.render(object, cam, opt, &frame).message;
  const bool valid = runtime::validateCamera(cam).ok() && runtime::validateOptions(object, opt).ok();
  if (err.empty() != valid) return "render result disagrees with validation: '" + err + "'";
  if (!err.empty()) return {};
  if (std::string bad = test::checkFrame(object, cam, opt, frame); !bad.empty()) return bad;
  if (twoThreads) {
    opt.max_threads = 2;
    runtime::Frame again;
    if (renderer.render(object, cam, opt, &again)) return "the two-thread render failed";
    if (!sameFrame(frame, again)) return "two threads give another frame than one";
  }
  return {};
}

}  // namespace svo::fuzz
