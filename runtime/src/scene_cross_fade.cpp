// Transition::CrossFade for scenes (scene.h, renderSceneCrossFade): two discrete scene renders
// through any SceneRenderer, each into its own copy of the targets' region, blended per pixel
// with the weight of the instance the pixel shows.
#include "svo/runtime/scene.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>

namespace svo::runtime {

namespace {

// The level pair of one instance's lambda (splitLod with the cross-fade's rule: floor).
struct FadeSplit {
  double lambda = 0.0;  // clamped to the object's finest level
  LodSplit lod;
  bool fades = false;  // level L + 1 is rendered too
};

FadeSplit fadeSplit(const SvoObject& object, double lambda) {
  FadeSplit f;
  f.lambda = std::min(lambda, static_cast<double>(object.finestLevel()));
  f.lod = splitLod(object.levelCount(), f.lambda, Transition::CrossFade, Rounding::Floor);
  f.fades = f.lod.transition && f.lod.weight > 0.0f;
  return f;
}

}  // namespace

Error renderSceneCrossFade(SceneRenderer& backend, const Scene& scene, const CameraBasis& view,
                           const SceneRenderOptions& options, const RenderTargets& targets, SceneStats* stats,
                           SceneCrossFadeScratch* scratch) {
  const auto start = std::chrono::steady_clock::now();
  if (!scratch) return Error::make(ErrorCode::InvalidArgument, "the scene cross-fade needs a scratch");
  if (Error e = validateBasis(view)) return e;
  if (Error e = validateTargets(targets, view)) return e;
  const RenderOptions& base = options.base;
  if (base.node_lod.enabled || std::any_of(options.node_lods.begin(), options.node_lods.end(),
                                           [](const NodeLod& n) { return n.enabled; }))
    return Error::make(ErrorCode::InvalidArgument,
                       "node-granular LOD does not support the cross-fade transition (it blends two whole-scene renders)");
  const std::size_t slots = scene.instanceSlots();
  if (!options.lambdas.empty() && options.lambdas.size() != slots)
    return Error::make(ErrorCode::InvalidArgument, "per-instance lambdas: " + std::to_string(options.lambdas.size()) +
                                                       " given for " + std::to_string(slots) + " instance slots");

  // ---- Per instance: its levels in the two passes and its weight ----
  SceneCrossFadeScratch& s = *scratch;
  s.lambdas[0].assign(slots, 0.0);
  s.lambdas[1].assign(slots, 0.0);
  s.weight.assign(slots, 0.0f);
  bool anyFade = false;
  for (InstanceHandle h = 0; h < slots; ++h) {
    const InstanceRecord& r = scene.instance(h);
    if (!r.alive || !r.visible) continue;
    const double lambda = options.lambdas.empty() ? base.lambda : options.lambdas[h];
    if (!std::isfinite(lambda) || lambda < 0.0)
      return Error::make(ErrorCode::InvalidArgument,
                         "lambda of instance handle " + std::to_string(h) + " must be finite and >= 0");
    const FadeSplit f = fadeSplit(scene.object(r.object), lambda);
    s.lambdas[0][h] = static_cast<double>(f.lod.level);
    s.lambdas[1][h] = static_cast<double>(f.lod.level + (f.fades ? 1u : 0u));
    s.weight[h] = f.fades ? f.lod.weight : 0.0f;
    anyFade = anyFade || f.fades;
  }
  SceneRenderOptions pass = options;
  pass.base.transition = Transition::Discrete;
  pass.base.rounding = Rounding::Floor;
  pass.node_lods.clear();

  // Per-instance statistics of the cross-fade from a pass's: own lambda, weight, B's level.
  auto fixInstance = [&](InstanceStats* is) {
    const InstanceRecord& r = scene.instance(is->handle);
    const FadeSplit f = fadeSplit(scene.object(r.object), options.lambdas.empty() ? base.lambda : options.lambdas[is->handle]);
    is->lambda = f.lambda;
    is->weight = s.weight[is->handle];
    is->drawn_level = f.lod.level + (f.fades ? 1u : 0u);
  };
  auto fixTotal = [&](SceneStats* st) {
    FrameStats& t = st->total;
    if (!st->instances.empty()) {
      const InstanceStats& first = st->instances.front();
      t.lambda = first.lambda;
      t.level = static_cast<std::uint32_t>(s.lambdas[0][first.handle]);
      t.weight = first.weight;
      t.drawn_level = first.drawn_level;
    }
    t.render_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  };

  const std::uint32_t W = view.width, H = view.height;
  const TargetRegion region = targetRegion(targets, W, H);
  if (!anyFade || region.empty()) {
    // Nothing blends (or no pixel is touched): one discrete render straight into the targets.
    pass.lambdas = s.lambdas[0];
    if (Error e = backend.renderScene(scene, view, pass, targets, stats)) return e;
    if (stats) {
      for (InstanceStats& is : stats->instances) fixInstance(&is);
      fixTotal(stats);
    }
    return {};
  }

  // ---- The two passes, each over its own copy of the region ----
  const std::uint32_t rw = static_cast<std::uint32_t>(region.x1 - region.x0);
  const std::uint32_t rh = static_cast<std::uint32_t>(region.y1 - region.y0);
  const std::size_t n = static_cast<std::size_t>(rw) * rh;
  const long long tx0 = static_cast<long long>(region.viewport.x) + region.x0;  // region's first target pixel
  const long long ty0 = static_cast<long long>(region.viewport.y) + region.y0;
  const std::size_t channels = targets.color_format == ColorFormat::RGBA8 ? 4 : 3;
  const bool windowDepthMode = targets.depth && targets.depth_mode == DepthMode::Window;
  const bool reversed = windowDepthMode && reversedDepth(view);
  const float farValue = clearDepthValue(targets, view);
  constexpr float kInf = std::numeric_limits<float>::infinity();
  for (int k = 0; k < 2; ++k) {
    if (targets.color) s.color[k].resize(3 * n);
    s.depth[k].resize(n);
    s.coverage[k].resize(n);
    s.handles[k].resize(n);
    if (targets.instance_ids) s.instance_ids[k].resize(n);
    if (targets.node_ids) s.node_ids[k].resize(n);
  }
  // Pass A's copy: what the region holds (after the clear), then B's the same.
  for (std::uint32_t y = 0; y < rh; ++y) {
    const std::size_t ty = static_cast<std::size_t>(ty0 + y), row = static_cast<std::size_t>(y) * rw;
    for (std::uint32_t x = 0; x < rw; ++x) {
      const std::size_t tx = static_cast<std::size_t>(tx0 + x);
      if (targets.color) {
        const std::uint8_t* c = targets.clear ? base.background : targets.color + ty * targets.color_stride + channels * tx;
        std::memcpy(&s.color[0][3 * (row + x)], c, 3);
      }
      s.depth[0][row + x] = !targets.depth ? kInf : targets.clear ? farValue : targets.depth[ty * targets.depth_stride + tx];
    }
  }
  std::fill(s.coverage[0].begin(), s.coverage[0].end(), std::uint8_t{0});
  std::fill(s.handles[0].begin(), s.handles[0].end(), kInvalidHandle);
  if (targets.color) s.color[1] = s.color[0];
  s.depth[1] = s.depth[0];
  s.coverage[1] = s.coverage[0];
  s.handles[1] = s.handles[0];

  SceneStats passStats[2];
  for (int k = 0; k < 2; ++k) {
    RenderTargets t;
    t.width = rw;
    t.height = rh;
    t.color = targets.color ? s.color[k].data() : nullptr;
    t.color_stride = 3 * static_cast<std::size_t>(rw);
    t.color_format = ColorFormat::RGB8;
    t.depth = s.depth[k].data();
    t.depth_stride = rw;
    if (targets.depth) {
      t.depth_mode = targets.depth_mode;
      t.clip_depth = targets.clip_depth;
      t.depth_func = targets.depth_func;
    }  // else linear depth from +inf with Less: every nearest hit passes, as with no depth test
    t.depth_write = true;  // the scratch's: the blend needs each pass's hit depth
    t.instance_ids = targets.instance_ids ? s.instance_ids[k].data() : nullptr;
    t.instance_id_stride = rw;
    t.node_ids = targets.node_ids ? s.node_ids[k].data() : nullptr;
    t.node_id_stride = rw;
    t.coverage = s.coverage[k].data();
    t.coverage_stride = rw;
    t.instance_handles = s.handles[k].data();
    t.instance_handle_stride = rw;
    // Camera pixel (region.x0, region.y0) lands on scratch pixel (0, 0).
    t.viewport = {static_cast<std::int32_t>(-region.x0), static_cast<std::int32_t>(-region.y0), W, H};
    pass.lambdas = s.lambdas[k];
    if (Error e = backend.renderScene(scene, view, pass, t, stats ? &passStats[k] : nullptr)) return e;
  }
  for (int k = 0; k < 2; ++k)
    for (std::size_t p = 0; p < n; ++p)
      if (s.coverage[k][p] && s.handles[k][p] >= slots)
        return Error::make(ErrorCode::Unsupported, std::string("the scene renderer '") + backend.name() +
                                                       "' does not write instance handles, which the cross-fade needs");

  // ---- The blend into the targets ----
  s.pixels.assign(slots, 0);
  std::uint64_t covered = 0;
  for (std::uint32_t y = 0; y < rh; ++y) {
    const std::size_t ty = static_cast<std::size_t>(ty0 + y), row = static_cast<std::size_t>(y) * rw;
    for (std::uint32_t x = 0; x < rw; ++x) {
      const std::size_t tx = static_cast<std::size_t>(tx0 + x), p = row + x;
      std::uint8_t* cptr = targets.color ? targets.color + ty * targets.color_stride + channels * tx : nullptr;
      float* dptr = targets.depth ? targets.depth + ty * targets.depth_stride + tx : nullptr;
      std::uint32_t* iptr = targets.instance_ids ? targets.instance_ids + ty * targets.instance_id_stride + tx : nullptr;
      std::uint32_t* nptr = targets.node_ids ? targets.node_ids + ty * targets.node_id_stride + tx : nullptr;
      std::uint8_t* vptr = targets.coverage ? targets.coverage + ty * targets.coverage_stride + tx : nullptr;
      std::uint32_t* hptr =
          targets.instance_handles ? targets.instance_handles + ty * targets.instance_handle_stride + tx : nullptr;
      const bool ca = s.coverage[0][p] != 0, cb = s.coverage[1][p] != 0;
      if (!ca && !cb) {
        if (targets.clear) {
          if (cptr) {
            std::memcpy(cptr, base.background, 3);
            if (channels == 4) cptr[3] = 0;
          }
          if (dptr) *dptr = farValue;
          if (iptr) *iptr = 0;
          if (nptr) *nptr = 0;
          if (vptr) *vptr = 0;
          if (hptr) *hptr = kInvalidHandle;
        }
        continue;
      }
      const float da = s.depth[0][p], db = s.depth[1][p];
      const bool bNearer = reversed ? db > da : db < da;
      const int near = !ca ? 1 : !cb ? 0 : bNearer ? 1 : 0;
      const std::uint32_t h = s.handles[near][p];
      const float w = s.weight[h];
      const int dom = w >= 0.5f ? (cb ? 1 : 0) : (ca ? 0 : 1);
      if (cptr) {
        for (int c = 0; c < 3; ++c) {
          const float a = s.color[0][3 * p + c], b = s.color[1][3 * p + c];
          cptr[c] = static_cast<std::uint8_t>(std::lround((1.0f - w) * a + w * b));
        }
        if (channels == 4) cptr[3] = 255;
      }
      if (dptr && targets.depth_write) *dptr = s.depth[near][p];
      if (iptr) *iptr = s.instance_ids[dom][p];
      if (nptr) *nptr = s.node_ids[dom][p];
      if (vptr) *vptr = 1;
      if (hptr) *hptr = s.handles[dom][p];
      ++s.pixels[h];
      ++covered;
    }
  }
  if (!stats) return {};

  // ---- Statistics: both passes summed (instances in handle order in each) ----
  SceneStats& st = *stats;
  st = std::move(passStats[0]);
  const SceneStats& sb = passStats[1];
  std::size_t j = 0;
  std::uint64_t voxels = 0;
  st.visible_instances = 0;
  for (InstanceStats& is : st.instances) {
    while (j < sb.instances.size() && sb.instances[j].handle < is.handle) ++j;
    if (j < sb.instances.size() && sb.instances[j].handle == is.handle) {
      const InstanceStats& b = sb.instances[j];
      is.culled = is.culled && b.culled;
      // An instance that does not fade drew the same boxes in both passes: counted once.
      if (s.weight[is.handle] > 0.0f) is.voxels_drawn += b.voxels_drawn;
      is.nodes_visited += b.nodes_visited;
    }
    voxels += is.voxels_drawn;
    fixInstance(&is);
    is.pixels_covered = s.pixels[is.handle];
    st.visible_instances += is.culled ? 0u : 1u;
  }
  st.bvh_nodes_visited += sb.bvh_nodes_visited;
  FrameStats& t = st.total;
  t.rays += sb.total.rays;
  t.nodes_visited += sb.total.nodes_visited;
  t.beam_nodes += sb.total.beam_nodes;
  t.voxels_drawn = voxels;
  t.pixels_covered = covered;
  fixTotal(&st);
  return {};
}

}  // namespace svo::runtime
