// The CPU object renderer: one object, one camera, into a Frame; the traversal itself is in
// cpu_trace.cpp (shared with the scene renderer), shading and per-frame statistics here.
#include "svo/runtime/cpu_renderer.h"
#include "svo/runtime/shading.h"
#include "svo/runtime/tiles.h"

#include "cpu_trace.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <limits>
#include <vector>

namespace svo::runtime {

std::unique_ptr<Renderer> makeCpuRenderer() { return std::make_unique<CpuRenderer>(); }

Error CpuRenderer::render(const SvoObject& object, const Camera& camera, const RenderOptions& options, Frame* frame) {
  if (options.transition == Transition::CrossFade) return renderCrossFade(*this, object, camera, options, frame);
  const auto start = std::chrono::steady_clock::now();
  if (Error e = validateCamera(camera)) return e;
  if (Error e = validateOptions(object, options)) return e;

  detail::Context cx;
  detail::BoxFracTable boxFrac;
  detail::initContext(object, options, options.lambda, &boxFrac, &cx);
  const CameraBasis basis = cameraBasis(camera);
  detail::NodeCx nodeCx;
  const bool nodeMode = options.node_lod.enabled;
  if (nodeMode) detail::initNodeLod(object, options, glm::vec3(basis.eye), &nodeCx, &cx);
  const std::uint32_t W = camera.width, H = camera.height;
  // Pixels outside the clip box's projected rectangle cannot hit anything: background without
  // tracing (see projectedPixelRect).
  float rect[4];
  projectedPixelRect(basis, cx.clipMin, cx.clipMax, rect);
  const float rectX0 = rect[0], rectX1 = rect[1], rectY0 = rect[2], rectY1 = rect[3];
  const std::size_t n = static_cast<std::size_t>(W) * H;
  // Background everywhere first: the tiles below write only the pixels they trace.
  prepareFrame(W, H, options.want_depth, options.want_ids, options.background, frame);
  // The pixels inside the rectangle, [kx0, kx1) x [ky0, ky1): the only ones traced. The voxel
  // count's box keys cover them, row-major.
  std::uint32_t kx0, kx1, ky0, ky1;
  insideRun(0, W, [&](std::uint32_t x) { const float f = static_cast<float>(x); return f >= rectX0 && f <= rectX1; },
            &kx0, &kx1);
  insideRun(0, H, [&](std::uint32_t y) { const float f = static_cast<float>(y); return f >= rectY0 && f <= rectY1; },
            &ky0, &ky1);
  const std::size_t kw = kx1 - kx0;
  std::vector<std::uint64_t> keys;
  if (options.count_voxels) keys.assign(kw * (ky1 - ky0), 0);

  const Shader shader(options.shading, basis);  // the light of this camera (lightDirection)
  cx.shader = &shader;

  std::atomic<std::uint64_t> visitedTotal{0}, coveredTotal{0};
  const detail::TraceFn trace = detail::pickTrace(nodeMode);
  const detail::PacketTracer packet = detail::pickPacketTracer(options.packet_lanes, nodeMode);
  const float tNear = basis.near_depth, tFar = basis.far_depth;

  const bool useBeam = options.beam && cx.lod.drawn_level > 0;
  std::atomic<std::uint64_t> beamTotal{0};
  constexpr float kInf = std::numeric_limits<float>::infinity();

  forEachTile(W, H, options.max_threads, [&](std::uint32_t x0, std::uint32_t y0, std::uint32_t x1, std::uint32_t y1) {
    std::uint64_t visited = 0, covered = 0, beamNodes = 0;
    // Tiles wholly outside the projected rectangle are background (no beam either); the others
    // get the beam's range of t (cpu_trace.h), or, with none, no ray is traced.
    const bool tileInside = static_cast<float>(x1 - 1) >= rectX0 && static_cast<float>(x0) <= rectX1 &&
                            static_cast<float>(y1 - 1) >= rectY0 && static_cast<float>(y0) <= rectY1;
    if (!tileInside) return;  // background, set by prepareFrame
    detail::BeamRange range;
    range.any = true;
    range.lo = -kInf;
    range.hi = kInf;
    detail::TileFrustum fr;
    if (useBeam && detail::tileFrustum(basis, x0, y0, x1, y1, &fr)) range = detail::beamRange(cx, fr, &beamNodes);
    if (!range.any) {  // the beam found the tile empty: background
      beamTotal.fetch_add(beamNodes, std::memory_order_relaxed);
      return;
    }
    // The tile's columns and rows inside the rectangle: the pixels outside it are background.
    const std::uint32_t xa = std::clamp(kx0, x0, x1), xb = std::clamp(kx1, xa, x1);
    const std::uint32_t ya = std::clamp(ky0, y0, y1), yb = std::clamp(ky1, ya, y1);
    if (xa == xb || ya == yb) {
      beamTotal.fetch_add(beamNodes, std::memory_order_relaxed);
      return;
    }
    // The block's start node (cpu_trace.h tileStartNode) on a copy of the context.
    detail::Context tileCx = cx;
    detail::StartNode startNode;
    if (options.start_node && useBeam && range.any &&
        detail::tileStartNode(cx, basis, x0, y0, x1, y1, std::max(range.lo, tNear), &startNode))
      tileCx.start = &startNode;
    auto write = [&](std::uint32_t x, std::uint32_t y, const detail::Hit* hit) {
      const std::size_t p = static_cast<std::size_t>(y) * W + x;
      if (hit != nullptr) {
        ++covered;
        shader.shadeLit(hit->color, hit->light, &frame->color[3 * p]);
        frame->coverage[p] = 1;
        if (options.want_depth) frame->depth[p] = hit->t;
        if (options.want_ids) frame->ids[p] = hit->id;
        if (options.count_voxels) keys[static_cast<std::size_t>(y - ky0) * kw + (x - kx0)] = hit->key;
      }  // else background, set by prepareFrame
    };
    auto inRect = [&](std::uint32_t x, std::uint32_t y) { return x >= xa && x < xb && y >= ya && y < yb; };
    auto one = [&](std::uint32_t x, std::uint32_t y) {
      detail::Hit hit;
      const bool found = inRect(x, y) && trace(tileCx, basis.rayOrigin(x, y), basis.rayDirection(x, y), tNear, tFar,
                                               range.lo, range.hi, &hit, &visited);
      write(x, y, found ? &hit : nullptr);
    };
    if (packet.fn == nullptr) {
      for (std::uint32_t y = ya; y < yb; ++y)
        for (std::uint32_t x = xa; x < xb; ++x) one(x, y);
    } else {
      // Blocks of the packet's size; lanes outside the image or the rectangle are not traced.
      // The blocks are those of the whole tile (the same lanes together), less the ones wholly
      // outside the rectangle.
      const std::uint32_t pw = packet.width, ph = packet.height, lanesPer = pw * ph;
      for (std::uint32_t y = y0 + (ya - y0) / ph * ph; y < yb; y += ph) {
        for (std::uint32_t x = x0 + (xa - x0) / pw * pw; x < xb; x += pw) {
          std::uint32_t px[8], py[8];
          glm::vec3 ro[8], rd[8];
          unsigned lanes = 0;
          for (unsigned l = 0; l < lanesPer; ++l) {
            px[l] = x + l % pw;
            py[l] = y + l / pw;
            if (px[l] >= x1 || py[l] >= y1) continue;
            if (inRect(px[l], py[l])) {
              lanes |= 1u << l;
              ro[l] = basis.rayOrigin(px[l], py[l]);
              rd[l] = basis.rayDirection(px[l], py[l]);
            }
          }
          detail::Hit hits[8];
          const unsigned got =
              lanes == 0 ? 0u : packet.fn(tileCx, ro, rd, lanes, tNear, tFar, range.lo, range.hi, hits, &visited);
          for (unsigned l = 0; l < lanesPer; ++l) {
            if (px[l] >= x1 || py[l] >= y1) continue;
            if (got == detail::kPacketFallback) one(px[l], py[l]);
            else write(px[l], py[l], ((got >> l) & 1u) ? &hits[l] : nullptr);
          }
        }
      }
    }
    beamTotal.fetch_add(beamNodes, std::memory_order_relaxed);
    visitedTotal.fetch_add(visited, std::memory_order_relaxed);
    coveredTotal.fetch_add(covered, std::memory_order_relaxed);
  });

  FrameStats& st = frame->stats;
  st = FrameStats{};
  // Node granularity: the root's split (the finest any node asks for).
  st.lambda = nodeMode ? static_cast<double>(cx.lod.level) + cx.lod.weight : options.lambda;
  st.level = cx.lod.level;
  st.weight = cx.lod.weight;
  st.drawn_level = cx.lod.drawn_level;
  st.rays = n;
  st.nodes_visited = visitedTotal.load();
  st.beam_nodes = beamTotal.load();
  st.pixels_covered = coveredTotal.load();
  if (options.count_voxels) {
    // Distinct boxes: drop runs of equal keys along rows first (boxes larger than a pixel),
    // then count what remains in an open-addressing set (keys are never 0), which costs less
    // than sorting them (Wuson at its finest level, 320x240: 3.22 -> 2.98 ms a frame; 2.90 uncounted).
    std::vector<std::uint64_t> distinct;
    std::uint64_t prev = 0;
    for (std::size_t p = 0; p < keys.size(); ++p) {
      const std::uint64_t k = keys[p];
      if (k != 0 && k != prev) distinct.push_back(k);
      prev = k;
    }
    std::size_t cap = 16;
    while (cap < 2 * distinct.size()) cap <<= 1;
    std::vector<std::uint64_t> set(cap, 0);
    std::uint64_t count = 0;
    for (const std::uint64_t k : distinct) {
      std::uint64_t h = k * 0x9E3779B97F4A7C15ull;  // Fibonacci hashing: the high bits mix
      std::size_t i = static_cast<std::size_t>(h >> 32) & (cap - 1);
      while (set[i] != 0 && set[i] != k) i = (i + 1) & (cap - 1);
      if (set[i] == 0) {
        set[i] = k;
        ++count;
      }
    }
    st.voxels_drawn = count;
  }
  st.render_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  return {};
}

}  // namespace svo::runtime
