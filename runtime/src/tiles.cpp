// Frame set-up and the tile loop shared by the CPU renderers (tiles.h).
#include "svo/runtime/tiles.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <limits>

namespace svo::runtime {

void prepareFrame(std::uint32_t W, std::uint32_t H, bool want_depth, bool want_ids, Frame* frame) {
  static constexpr std::uint8_t kBlack[3] = {0, 0, 0};
  prepareFrame(W, H, want_depth, want_ids, kBlack, frame);
}

void prepareFrame(std::uint32_t W, std::uint32_t H, bool want_depth, bool want_ids, const std::uint8_t background[3],
                  Frame* frame) {
  const std::size_t n = static_cast<std::size_t>(W) * H;
  frame->width = W;
  frame->height = H;
  if (background[0] == background[1] && background[1] == background[2]) {
    frame->color.assign(3 * n, background[0]);
  } else {
    frame->color.resize(3 * n);
    std::uint8_t* c = frame->color.data();
    for (std::size_t p = 0; p < n; ++p, c += 3) {
      c[0] = background[0];
      c[1] = background[1];
      c[2] = background[2];
    }
  }
  frame->coverage.assign(n, 0);
  if (want_depth) frame->depth.assign(n, std::numeric_limits<float>::infinity());
  else frame->depth.clear();
  if (want_ids) frame->ids.assign(n, 0);
  else frame->ids.clear();
}

void forEachTile(std::uint32_t W, std::uint32_t H, unsigned max_threads,
                 const std::function<void(std::uint32_t, std::uint32_t, std::uint32_t, std::uint32_t)>& tile) {
  const std::uint32_t tilesX = (W + kTileSize - 1) / kTileSize, tilesY = (H + kTileSize - 1) / kTileSize;
  auto body = [&](const tbb::blocked_range<std::uint32_t>& r) {
    for (std::uint32_t t = r.begin(); t != r.end(); ++t) {
      const std::uint32_t x0 = (t % tilesX) * kTileSize, y0 = (t / tilesX) * kTileSize;
      tile(x0, y0, std::min(x0 + kTileSize, W), std::min(y0 + kTileSize, H));
    }
  };
  const tbb::blocked_range<std::uint32_t> range(0, tilesX * tilesY, 1);
  if (max_threads == 1) {
    body(range);
  } else {
    tbb::task_arena arena(max_threads == 0 ? tbb::task_arena::automatic : static_cast<int>(max_threads));
    arena.execute([&] { tbb::parallel_for(range, body, tbb::simple_partitioner()); });
  }
}

}  // namespace svo::runtime
