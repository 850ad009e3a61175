// tests/runtime/frame_checks.h
// Brief: what every successful render promises about its Frame, whatever the tree, camera and
// options (renderer.h): buffer sizes, coverage that agrees with colour, depth, ids and the
// statistics, and ids that name a node of a level the transition draws. Shared by the odd-tree
// tests (test_odd_trees.cpp) and the renderer fuzz target (tests/fuzz/fuzz_render_valid.cpp).
#pragma once

#include "svo/format/format.h"
#include "svo/runtime/renderer.h"

#include <cmath>
#include <cstdint>
#include <string>

namespace svo::test {

// Empty when `frame` is consistent, else a sentence naming the first broken promise.
inline std::string checkFrame(const runtime::SvoObject& object, const runtime::Camera& camera,
                              const runtime::RenderOptions& options, const runtime::Frame& frame) {
  using std::to_string;
  const std::size_t n = static_cast<std::size_t>(camera.width) * camera.height;
  if (frame.width != camera.width || frame.height != camera.height) return "frame size differs from the camera's";
  if (frame.color.size() != 3 * n || frame.coverage.size() != n) return "colour or coverage buffer has the wrong size";
  if (frame.depth.size() != (options.want_depth ? n : 0)) return "depth buffer has the wrong size";
  if (frame.ids.size() != (options.want_ids ? n : 0)) return "id buffer has the wrong size";
  const runtime::LodSplit lod =
      runtime::splitLod(object.levelCount(), options.lambda, options.transition, options.rounding);
  const runtime::FrameStats& st = frame.stats;
  if (st.drawn_level != lod.drawn_level || st.level != lod.level) return "stats name other levels than splitLod";
  std::uint64_t covered = 0;
  for (std::size_t p = 0; p < n; ++p) {
    const std::string at = "pixel " + to_string(p) + ": ";
    const std::uint8_t c = frame.coverage[p];
    if (c > 1) return at + "coverage is neither 0 nor 1";
    covered += c;
    if (c == 0) {
      for (std::size_t ch = 0; ch < 3; ++ch)
        if (frame.color[3 * p + ch] != options.background[ch]) return at + "uncovered but not background";
      if (options.want_depth && !(std::isinf(frame.depth[p]) && frame.depth[p] > 0.0f))
        return at + "uncovered but depth is not +infinity";
      if (options.want_ids && frame.ids[p] != 0) return at + "uncovered but has a node id";
      continue;
    }
    if (options.want_depth && !(std::isfinite(frame.depth[p]) && frame.depth[p] >= 0.0f))
      return at + "covered but depth " + to_string(frame.depth[p]) + " is not finite and >= 0";
    if (options.want_ids) {
      const std::uint32_t id = frame.ids[p];
      if (id == 0) return at + "covered but has no node id";
      const std::uint32_t level = object.nodeIds().level(id);
      if (level == format::kNoLevel) return at + "id " + to_string(id) + " names no node of the file";
      // Real nodes of the drawn level; under a transition also redundant slots, which carry the
      // id of their parent one level up.
      const bool levelOk = level == lod.drawn_level || (lod.transition && level + 1 == lod.drawn_level);
      if (!levelOk) return at + "id names level " + to_string(level) + ", drawn level is " + to_string(lod.drawn_level);
      if (object.nodeIds().index(id) >= object.level(level).node_count)
        return at + "id names node " + to_string(object.nodeIds().index(id)) + " past the level's end";
    }
  }
  if (st.rays != n) return "stats.rays differs from the pixel count";
  if (st.pixels_covered != covered) return "stats.pixels_covered differs from the coverage buffer";
  if (options.count_voxels && (st.voxels_drawn > covered || (covered > 0) != (st.voxels_drawn > 0)))
    return "stats.voxels_drawn inconsistent with coverage";
  return {};
}

}  // namespace svo::test
