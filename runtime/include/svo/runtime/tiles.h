// svo/runtime/tiles.h
// Brief (internal helper: shared by the CPU renderers and tools; an application does not need it): the frame set-up and the 16x16-tile parallel loop that every CPU renderer producing a
// runtime::Frame shares (the SVO ray tracer, the Embree mesh reference in svo/reference).
#pragma once

#include "svo/runtime/renderer.h"

#include <cstdint>
#include <functional>

namespace svo::runtime {

// Sizes *frame to width x height and clears it: colour 0, coverage 0, depth +inf (when
// want_depth, else empty), ids 0 (when want_ids, else empty). Stats are left alone.
void prepareFrame(std::uint32_t width, std::uint32_t height, bool want_depth, bool want_ids, Frame* frame);

// The same, with every pixel's colour set to `background` (sRGB8) instead of 0: a renderer that
// starts from it writes only the pixels it traces, and skips the ones it culls.
void prepareFrame(std::uint32_t width, std::uint32_t height, bool want_depth, bool want_ids,
                  const std::uint8_t background[3], Frame* frame);

// The run [*begin, *end) of the v in [lo, hi) where inside(v) holds, for a predicate that holds
// on one contiguous run (a pixel rectangle's rows or columns); *begin == *end when on none.
template <class Inside>
void insideRun(std::uint32_t lo, std::uint32_t hi, const Inside& inside, std::uint32_t* begin, std::uint32_t* end) {
  std::uint32_t b = lo;
  while (b < hi && !inside(b)) ++b;
  std::uint32_t e = b;
  while (e < hi && inside(e)) ++e;
  *begin = b;
  *end = e;
}

inline constexpr std::uint32_t kTileSize = 16;  // pixels per tile side

// Calls tile(x0, y0, x1, y1) once for every kTileSize x kTileSize tile [x0, x1) x [y0, y1) of a
// width x height image (edge tiles are smaller), in any order and concurrently, on a TBB task
// arena of `max_threads` threads (0: all the scheduler offers; 1: the calling thread only).
void forEachTile(std::uint32_t width, std::uint32_t height, unsigned max_threads,
                 const std::function<void(std::uint32_t x0, std::uint32_t y0, std::uint32_t x1, std::uint32_t y1)>& tile);

}  // namespace svo::runtime
