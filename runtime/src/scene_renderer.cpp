// The CPU scene renderer (scene.h): per frame the visible instances' contexts and world boxes,
// a BVH over them, then per pixel a world ray that walks the BVH nearest box first and traces
// each candidate object in its own space (cpu_trace.h), depth-tested against the targets.
#include "svo/runtime/scene.h"
#include "svo/runtime/shading.h"
#include "svo/runtime/tiles.h"

#include "cpu_trace.h"

#include <glm/geometric.hpp>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>
#include <glm/mat3x3.hpp>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <utility>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace svo::runtime {

namespace {

constexpr unsigned kKeyShift = 35;                           // voxel keys: instance index above bit 35
constexpr std::uint64_t kMaxSceneInstances = 1ull << 28;     // bits 35..62
constexpr int kStack = 64;                                   // BVH traversal stack
struct StackItem {
  std::uint32_t node;
  float entry;  // ray parameter where the ray enters the node's box
};

// The ray parameter whose window depth is `z` (the inverse of windowDepth), +inf past the far
// end of a perspective projection.
float depthToT(const CameraBasis& b, float z, ClipDepth clip) {
  const double zn = clip == ClipDepth::ZeroToOne ? z : 2.0 * static_cast<double>(z) - 1.0;
  double t;
  if (b.orthographic()) {
    t = (static_cast<double>(b.proj_zw) - zn) / b.proj_zz;
  } else {
    const double den = zn + b.proj_zz;
    t = den == 0.0 ? std::numeric_limits<double>::infinity() : b.proj_zw / den;
    if (t < 0.0) t = std::numeric_limits<double>::infinity();  // beyond an infinite far plane
  }
  return static_cast<float>(t);
}

struct Instance {
  InstanceHandle handle = kInvalidHandle;
  const InstanceRecord* rec = nullptr;
  detail::Context cx;
  bool identity = true;
  double lambda = 0.0;
  bool culled = false;
  Bounds box;  // world
  // The box's projected pixel rectangle (x0, x1, y0, y1; all of the image's plane when the box
  // crosses the eye plane).
  float rect[4] = {-1e30f, 1e30f, -1e30f, 1e30f};
  // The lowest depth of the box's corners along the view direction, in ray-parameter units: a
  // lower bound of t over the box for every ray when right and up are orthogonal to forward.
  float zmin = 0.0f;
  // The eye in the object's space (to_object.point(eye)): every ray of a perspective basis starts
  // at the eye, so its object-space origin is this one point.
  glm::vec3 eyeObject{0.0f};
};

// CameraBasis::rayDirection with its viewPlane, inlined here (the same expressions, so the same
// bits): one per pixel.
inline glm::vec3 rayDirectionOf(const CameraBasis& b, std::uint32_t x, std::uint32_t y) {
  if (b.projection == Projection::Orthographic) return b.forward;
  const float sx = ((static_cast<float>(x) + 0.5f + b.jitter_x) / static_cast<float>(b.width) * 2.0f - 1.0f) *
                       b.tan_half_fov_y * b.aspect +
                   b.shift_x;
  const float sy =
      (1.0f - (static_cast<float>(y) + 0.5f + b.jitter_y) / static_cast<float>(b.height) * 2.0f) * b.tan_half_fov_y +
      b.shift_y;
  return b.forward + sx * b.right + sy * b.up;
}

// Transform::vector, inlined here (the same expression, so the same bits): the rays of every
// candidate are mapped into its object's space.
inline glm::vec3 mapVector(const Transform& t, const glm::vec3& v) {
  const float* m = t.m;
  return {m[0] * v.x + m[4] * v.y + m[8] * v.z, m[1] * v.x + m[5] * v.y + m[9] * v.z,
          m[2] * v.x + m[6] * v.y + m[10] * v.z};
}

// Is the world box outside the view (behind the eye plane, past far, or off the image)?
// `rect` gets the box's projected pixel rectangle (projectedPixelRect; left as it is when the box
// lies beyond the near or far plane), `*zminOut` its corners' lowest depth.
bool outsideView(const CameraBasis& view, const Bounds& box, float rect[4], float* zminOut) {
  float zmin = std::numeric_limits<float>::infinity(), zmax = -std::numeric_limits<float>::infinity();
  const glm::vec3 fwd = glm::normalize(view.forward);
  const float flen = glm::length(view.forward);
  for (unsigned k = 0; k < 8; ++k) {
    const glm::vec3 c((k & 1u) ? box.max.x : box.min.x, (k & 2u) ? box.max.y : box.min.y,
                      (k & 4u) ? box.max.z : box.min.z);
    const float z = glm::dot(c - view.eye, fwd) / flen;  // in ray-parameter units
    zmin = std::min(zmin, z);
    zmax = std::max(zmax, z);
  }
  *zminOut = zmin;
  const float slack = 1e-4f * (1.0f + std::fabs(zmax) + std::fabs(zmin));
  if (zmax < view.near_depth - slack) return true;
  if (zmin > view.far_depth + slack) return true;
  if (!projectedPixelRect(view, box.min, box.max, rect)) return false;  // crosses the eye plane
  const float W = static_cast<float>(view.width), H = static_cast<float>(view.height);
  return rect[1] < -0.5f || rect[0] > W - 0.5f || rect[3] < -0.5f || rect[2] > H - 0.5f;
}

// A tile's candidate: a drawn instance whose world box the tile's frustum may touch, with a
// lower bound of the ray parameter t over its box (its Instance::zmin less a margin) and its
// tile beam, made on first use.
struct TileCand {
  std::uint32_t di = 0;
  float lb = 0.0f;
  bool beamDone = false;
  detail::BeamRange beam;
};

// Per-thread scratch of the tile culling, reused across tiles and frames: per BVH node and per
// leaf item the stamp of the last tile that found it in its frustum (so nothing is cleared per
// tile), and per item its index among that tile's candidates.
struct TileScratch {
  std::uint32_t stamp = 0;
  std::vector<std::uint32_t> nodeStamp, itemStamp, candOf;
  std::vector<TileCand> cands;
  std::vector<std::uint64_t> keys;  // the tile's voxel keys (statistics)
  // The candidates' boxes and bounds in list order, in blocks of four lanes (the lanes past the
  // last candidate are masked off): min x y z, max x y z, then lb.
  std::vector<float> soa;
  // A new stamp for a tile over a BVH of `nodes` nodes and `items` items.
  std::uint32_t next(std::size_t nodes, std::size_t items) {
    if (++stamp == 0) {  // wrapped: forget every old stamp
      std::fill(nodeStamp.begin(), nodeStamp.end(), 0u);
      std::fill(itemStamp.begin(), itemStamp.end(), 0u);
      stamp = 1;
    }
    if (nodeStamp.size() < nodes) nodeStamp.resize(nodes, 0u);
    if (itemStamp.size() < items) {
      itemStamp.resize(items, 0u);
      candOf.resize(items, 0u);
    }
    return stamp;
  }
};
TileScratch& tileScratch() {
  thread_local TileScratch s;
  return s;
}

// At most this many candidates (every tile of the benchmark's views: at K = 4096 a tile that
// touches anything touches about 6 instances on average and 63 at most), a tile's rays test the
// candidates' boxes four at a time in order of their lower bounds instead of walking the
// instance BVH, which tested about 16 boxes per ray through a stack (docs/BENCHMARKS.md, scene
// scale curve). More (a singular basis gives every item to one tile): the BVH walk.
constexpr std::size_t kListMax = 128;
// An instance whose projected box overlaps a tile by fewer pixels than this is traced in that
// tile without the tile beam.
constexpr float kBeamMinPixels = 64.0f;

// The distinct voxel keys of each drawn instance (its drawn index is in the key's top bits) among
// `keys` (the tiles' keys, repeats across and within tiles included) into voxelsPer (sized to the
// drawn count), on at most `max_threads` threads (0: all); `scratch` is reused. The keys are
// grouped by instance first (a counting sort) and each group is sorted alone: at K = 4096 about
// 3,000 short groups, cheaper than sorting each tile's keys and then all of them. The counts do
// not depend on the order or the thread count.
void countDistinctKeys(const std::vector<std::uint64_t>& keys, unsigned max_threads,
                       std::vector<std::uint64_t>* scratch, std::vector<std::uint64_t>* voxelsPer) {
  const std::size_t n = voxelsPer->size();
  std::vector<std::size_t> first(n + 1, 0);
  auto group = [](std::uint64_t k) { return static_cast<std::size_t>((k >> kKeyShift) & (kMaxSceneInstances - 1)); };
  for (std::uint64_t k : keys) ++first[group(k) + 1];
  for (std::size_t i = 0; i < n; ++i) first[i + 1] += first[i];
  scratch->resize(keys.size());
  {
    std::vector<std::size_t> next(first.begin(), first.end() - 1);
    for (std::uint64_t k : keys) (*scratch)[next[group(k)]++] = k;
  }
  auto sortGroup = [&](std::size_t i) {
    const auto b = scratch->begin() + static_cast<std::ptrdiff_t>(first[i]);
    const auto e = scratch->begin() + static_cast<std::ptrdiff_t>(first[i + 1]);
    std::sort(b, e);
    (*voxelsPer)[i] = static_cast<std::uint64_t>(std::unique(b, e) - b);
  };
  if (max_threads == 1 || keys.size() < 4096) {
    for (std::size_t i = 0; i < n; ++i) sortGroup(i);
    return;
  }
  tbb::task_arena arena(max_threads == 0 ? tbb::task_arena::automatic : static_cast<int>(max_threads));
  arena.execute([&] {
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 1), [&](const tbb::blocked_range<std::size_t>& r) {
      for (std::size_t i = r.begin(); i < r.end(); ++i) sortGroup(i);
    });
  });
}

// fn(i) for i in [0, n) on at most `max_threads` threads (0: all); serially for small n.
template <class Fn>
void parallelFor(std::size_t n, unsigned max_threads, const Fn& fn) {
  if (n < 256 || max_threads == 1) {
    for (std::size_t i = 0; i < n; ++i) fn(i);
    return;
  }
  tbb::task_arena arena(max_threads == 0 ? tbb::task_arena::automatic : static_cast<int>(max_threads));
  arena.execute([&] {
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 64), [&](const tbb::blocked_range<std::size_t>& r) {
      for (std::size_t i = r.begin(); i < r.end(); ++i) fn(i);
    });
  });
}

class CpuSceneRenderer final : public SceneRenderer {
 public:
  const char* name() const override { return "cpu"; }
  Error renderScene(const Scene& scene, const CameraBasis& view, const SceneRenderOptions& options,
                    const RenderTargets& targets, SceneStats* stats) override;

 private:
  std::vector<Instance> insts_;
  std::vector<std::uint32_t> drawn_;     // indices into insts_ of the traced instances
  std::vector<Bounds> boxes_;            // their world boxes, BVH input
  // The redundant-box tables, one per (object, lambda) pair of the frame: storage that only
  // grows and is never cleared (initContext writes every entry; a budget gives thousands of
  // instances a lambda of their own, and zeroing 2.9 KB per table every frame cost ~1 ms).
  std::unique_ptr<detail::BoxFracTable[]> tables_;
  std::size_t tableCap_ = 0;
  std::vector<detail::Context> protos_;  // per table: the context initContext made with it
  std::vector<detail::NodeCx> nodes_;    // node granularity: per such instance, its NodeCx
  Bvh bvh_;
  std::vector<std::uint64_t> distinct_;  // the frame's voxel keys (consecutive repeats dropped per tile)
  std::vector<std::uint64_t> keyScratch_;  // countDistinctKeys' grouped copy
  SceneCrossFadeScratch xfade_;            // Transition::CrossFade's two passes
};

Error CpuSceneRenderer::renderScene(const Scene& scene, const CameraBasis& view, const SceneRenderOptions& options,
                                    const RenderTargets& targets, SceneStats* stats) {
  const auto start = std::chrono::steady_clock::now();
  const RenderOptions& base = options.base;
  if (Error e = validateBasis(view)) return e;
  if (Error e = validateTargets(targets, view)) return e;
  if (Error e = validateShading(base.shading)) return e;
  if (base.transition == Transition::CrossFade)
    return renderSceneCrossFade(*this, scene, view, options, targets, stats, &xfade_);
  if (Error e = validateSceneNodeLods(scene, view, options)) return e;
  if (!options.lambdas.empty() && options.lambdas.size() != scene.instanceSlots())
    return Error::make(ErrorCode::InvalidArgument, "per-instance lambdas: " + std::to_string(options.lambdas.size()) +
                                                       " given for " + std::to_string(scene.instanceSlots()) +
                                                       " instance slots");
  if (scene.instanceCount() > kMaxSceneInstances)
    return Error::make(ErrorCode::Unsupported, "scene has more than 2^28 instances");

  // ---- Instances: lambda, context, world box, culling -----------------------------------------
  insts_.clear();
  drawn_.clear();
  boxes_.clear();
  // Serially: each lambda checked, each (object, lambda) pair given one context prototype
  // (its redundant-box table shared by every instance with that pair), each node-granular
  // instance its NodeCx slot. Then in parallel: the prototypes (a budget gives most instances a
  // lambda of their own, about 0.75 us each), then the instances (contexts, world boxes,
  // culling), each independent of the others, so the same for any thread count.
  struct Pending {
    InstanceHandle handle;
    std::uint32_t proto;
    std::int64_t node;  // index into nodes_, or -1
    double lambda;
  };
  std::vector<Pending> pending;
  std::vector<std::pair<std::uint32_t, double>> protoSpec;  // (object, lambda)
  std::map<std::pair<std::uint32_t, std::uint64_t>, std::uint32_t> tableOf;  // (object, lambda bits)
  std::size_t nodeCount = 0;
  for (InstanceHandle h = 0; h < scene.instanceSlots(); ++h) {
    const InstanceRecord& r = scene.instance(h);
    if (!r.alive || !r.visible) continue;
    const SvoObject& obj = scene.object(r.object);
    double lambda = options.lambdas.empty() ? base.lambda : options.lambdas[h];
    if (!std::isfinite(lambda) || lambda < 0.0)
      return Error::make(ErrorCode::InvalidArgument,
                         "lambda of instance handle " + std::to_string(h) + " must be finite and >= 0");
    lambda = std::min(lambda, static_cast<double>(obj.finestLevel()));
    std::uint64_t bits;
    std::memcpy(&bits, &lambda, sizeof bits);
    const auto key = std::make_pair(r.object, bits);
    auto it = tableOf.find(key);
    if (it == tableOf.end()) {
      it = tableOf.emplace(key, static_cast<std::uint32_t>(protoSpec.size())).first;
      protoSpec.emplace_back(r.object, lambda);
    }
    const bool node = !options.node_lods.empty() && options.node_lods[h].enabled;
    pending.push_back({h, it->second, node ? static_cast<std::int64_t>(nodeCount++) : -1, lambda});
  }
  if (protoSpec.size() > tableCap_) {
    tableCap_ = std::max(protoSpec.size(), 2 * tableCap_);
    tables_.reset(new detail::BoxFracTable[tableCap_]);  // default-initialised: not zeroed
  }
  protos_.resize(protoSpec.size());
  nodes_.assign(nodeCount, detail::NodeCx{});
  insts_.assign(pending.size(), Instance{});
  parallelFor(protoSpec.size(), base.max_threads, [&](std::size_t i) {
    detail::initContext(scene.object(protoSpec[i].first), base, protoSpec[i].second, &tables_[i], &protos_[i]);
  });
  parallelFor(pending.size(), base.max_threads, [&](std::size_t k) {
    const Pending& p = pending[k];
    const InstanceRecord& r = scene.instance(p.handle);
    Instance& in = insts_[k];
    in.handle = p.handle;
    in.rec = &r;
    in.lambda = p.lambda;
    in.cx = protos_[p.proto];  // same object and lambda: the same context, table shared
    in.identity = r.to_world.isIdentity();
    if (!in.identity) {
      in.cx.worldNormals = true;
      glm::mat3 n;
      for (int c = 0; c < 3; ++c)
        for (int rr = 0; rr < 3; ++rr) n[c][rr] = r.to_object.m[rr * 4 + c];  // transpose of the inverse
      in.cx.normalMatrix = n;
    }
    if (p.node >= 0) {
      // The instance's own lambda function, from the eye in the object's space.
      RenderOptions no = base;
      no.node_lod = options.node_lods[p.handle];
      const glm::vec3 eye = in.identity ? view.eye : r.to_object.point(view.eye);
      detail::initNodeLod(scene.object(r.object), no, eye, &nodes_[static_cast<std::size_t>(p.node)], &in.cx);
      in.lambda = static_cast<double>(in.cx.lod.level) + in.cx.lod.weight;
    }
    in.eyeObject = in.identity ? view.eye : r.to_object.point(view.eye);
    Bounds clip;
    clip.min = in.cx.clipMin;
    clip.max = in.cx.clipMax;
    in.box = in.identity ? clip : transformBounds(r.to_world, clip);
    in.culled = outsideView(view, in.box, in.rect, &in.zmin);
  });
  for (std::uint32_t i = 0; i < insts_.size(); ++i) {
    if (insts_[i].culled) continue;
    insts_[i].cx.keyBase = static_cast<std::uint64_t>(drawn_.size()) << kKeyShift;
    drawn_.push_back(i);
    boxes_.push_back(insts_[i].box);
  }
  bvh_.build(boxes_);

  const Shader shader(base.shading, view);
  for (Instance& in : insts_) in.cx.shader = &shader;

  // ---- Pixels ------------------------------------------------------------------------------
  const std::uint32_t W = view.width, H = view.height;
  const TargetRegion region = targetRegion(targets, W, H);
  const Rect vp = region.viewport;
  const long long rx0 = region.x0, ry0 = region.y0, rx1 = region.x1, ry1 = region.y1;
  const bool anyPixel = !region.empty();
  const bool wantKeys = base.count_voxels || stats != nullptr;
  distinct_.clear();
  std::vector<std::uint64_t> pixelsPer(drawn_.size(), 0);
  std::uint64_t coveredTotal = 0;

  const bool windowDepthMode = targets.depth_mode == DepthMode::Window;
  const bool reversed = windowDepthMode && reversedDepth(view);
  const float farValue = clearDepthValue(targets, view);
  const bool lessFunc = targets.depth_func == DepthFunc::Less || targets.depth_func == DepthFunc::LessEqual;
  // Whether the test keeps the nearer surface (then the stored depth bounds the ray).
  const bool nearerPasses = targets.depth_func != DepthFunc::Always && (lessFunc != reversed);
  const std::size_t channels = targets.color_format == ColorFormat::RGBA8 ? 4 : 3;
  const detail::TraceFn traceObject = detail::pickTrace(false), traceNode = detail::pickTrace(true);
  const detail::PacketTracer packetObject = detail::pickPacketTracer(base.packet_lanes, false),
                             packetNode = detail::pickPacketTracer(base.packet_lanes, true);
  const float tNear = view.near_depth, tFar = view.far_depth;
  constexpr float kInfT = std::numeric_limits<float>::infinity();
  const bool useBeam = base.beam;
  const bool perspective = !view.orthographic();  // every ray starts at the eye (rayOrigin)
  // The candidates' lower bounds of t hold when t is the depth along forward (in units of its
  // length) for every ray: right and up orthogonal to forward (every basis made here is).
  const glm::vec3 fwdUnit = glm::normalize(view.forward);
  const bool boundsValid = std::fabs(glm::dot(view.right, fwdUnit)) <= 1e-6f * glm::length(view.right) &&
                           std::fabs(glm::dot(view.up, fwdUnit)) <= 1e-6f * glm::length(view.up);
  std::atomic<std::uint64_t> beamTotal{0};
  std::atomic<std::uint64_t> visitedTotal{0}, bvhTotal{0}, rayTotal{0};
  std::vector<std::uint64_t> visitedPer(drawn_.size(), 0);
  std::mutex visitedMutex;

  // One row of cleared colour pixels, copied into each tile row (the clear below).
  std::vector<std::uint8_t> clearRow;
  if (targets.clear && targets.color) {
    clearRow.resize(channels * static_cast<std::size_t>(W));
    for (std::size_t i = 0; i < W; ++i) {
      for (std::size_t ch = 0; ch < 3; ++ch) clearRow[channels * i + ch] = base.background[ch];
      if (channels == 4) clearRow[channels * i + 3] = 0;
    }
  }

  if (anyPixel) {
    const std::uint32_t X0 = static_cast<std::uint32_t>(rx0), Y0 = static_cast<std::uint32_t>(ry0);
    const std::uint32_t RW = static_cast<std::uint32_t>(rx1 - rx0), RH = static_cast<std::uint32_t>(ry1 - ry0);
    forEachTile(RW, RH, base.max_threads, [&](std::uint32_t ax0, std::uint32_t ay0, std::uint32_t ax1, std::uint32_t ay1) {
      std::uint64_t visited = 0, bvhVisited = 0, rays = 0;
      TileScratch& ts = tileScratch();
      std::vector<std::pair<std::uint32_t, std::uint64_t>> perInstance;  // (drawn index, visits)
      // Statistics: the tile's voxel keys (consecutive repeats dropped) and pixels per instance.
      std::vector<std::uint64_t>& tileKeys = ts.keys;
      std::vector<std::pair<std::uint32_t, std::uint64_t>> tilePixels;
      tileKeys.clear();
      StackItem stack[kStack];
      std::uint64_t beamNodes = 0;
      const std::uint32_t px0 = X0 + ax0, py0 = Y0 + ay0, px1 = X0 + ax1, py1 = Y0 + ay1;
      // Tile culling: the BVH nodes and items whose world box the tile's frustum may touch
      // (the others cannot be hit by any ray of the tile, so skipping them changes no hit); the
      // items become the tile's candidates. A tile that touches none traces nothing. The
      // frustum walk's box tests count as BVH nodes.
      const std::uint32_t stamp = ts.next(bvh_.nodes.size(), bvh_.items.size());
      std::uint32_t* const nodeStamp = ts.nodeStamp.data();
      std::uint32_t* const itemStamp = ts.itemStamp.data();
      std::uint32_t* const candOf = ts.candOf.data();
      std::vector<TileCand>& cands = ts.cands;
      cands.clear();
      auto addCand = [&](std::uint32_t pos) {
        TileCand c;
        c.di = bvh_.items[pos];
        const float z = insts_[drawn_[c.di]].zmin;
        c.lb = z - 1e-4f * (1.0f + std::fabs(z));
        itemStamp[pos] = stamp;
        candOf[pos] = static_cast<std::uint32_t>(cands.size());
        cands.push_back(c);
      };
      if (!bvh_.empty()) {
        detail::TileFrustum tf;
        if (!detail::tileFrustum(view, px0, py0, px1, py1, &tf)) {
          std::fill(nodeStamp, nodeStamp + bvh_.nodes.size(), stamp);
          for (std::uint32_t pos = 0; pos < bvh_.items.size(); ++pos) addCand(pos);
        } else {
          std::uint32_t todo[kStack];
          int nt = 0;
          todo[nt++] = 0;
          bool overflow = false;
          while (nt > 0) {
            const std::uint32_t ni = todo[--nt];
            const BvhNode& node = bvh_.nodes[ni];
            ++bvhVisited;
            if (!detail::frustumMayTouch(tf, glm::vec3(node.min[0], node.min[1], node.min[2]),
                                         glm::vec3(node.max[0], node.max[1], node.max[2])))
              continue;
            nodeStamp[ni] = stamp;
            if (node.count == 0) {
              if (nt + 2 > kStack) {  // cannot happen for a median-split tree of < 2^28 items
                overflow = true;
                break;
              }
              todo[nt++] = node.first;
              todo[nt++] = node.first + 1;
              continue;
            }
            for (std::uint32_t k = 0; k < node.count; ++k) {
              const Bounds& b = boxes_[bvh_.items[node.first + k]];
              if (node.count == 1 || detail::frustumMayTouch(tf, b.min, b.max)) addCand(node.first + k);
            }
          }
          if (overflow) {
            cands.clear();
            std::fill(nodeStamp, nodeStamp + bvh_.nodes.size(), stamp);
            for (std::uint32_t pos = 0; pos < bvh_.items.size(); ++pos) addCand(pos);
          }
        }
      }
      // Few candidates: the rays test them in order of their lower bounds (ties by drawn
      // index, so the order is the same for every thread count) and stop at the first whose
      // bound is past the nearest hit; many: the rays walk the BVH over the tile's nodes.
      const bool listMode = cands.size() <= kListMax;
      const std::size_t blocks = (cands.size() + 3) / 4;
      float* soa = nullptr;
      if (listMode) {
        std::sort(cands.begin(), cands.end(), [](const TileCand& l, const TileCand& r) {
          return l.lb < r.lb || (l.lb == r.lb && l.di < r.di);
        });
        ts.soa.assign(blocks * 28, 0.0f);
        soa = ts.soa.data();
        for (std::size_t i = 0; i < cands.size(); ++i) {
          float* b = soa + (i / 4) * 28 + (i % 4);
          for (int k = 0; k < 3; ++k) {
            b[4 * k] = boxes_[cands[i].di].min[k];
            b[4 * (3 + k)] = boxes_[cands[i].di].max[k];
          }
          b[24] = cands[i].lb;
        }
      }
      // The tile beam per candidate (cpu_trace.h), walked on first use in the instance's space,
      // where the instance covers enough of the tile for the walk to pay (a far instance that
      // covers a few of the tile's pixels costs more to walk than its rays save; the beam only
      // ever changes which cells are tested, never a hit).
      auto beamOf = [&](TileCand& c, const Instance& in) -> const detail::BeamRange& {
        if (!c.beamDone) {
          c.beamDone = true;
          c.beam.any = true;
          c.beam.lo = -kInfT;
          c.beam.hi = kInfT;
          const float ow = std::min(in.rect[1] + 0.5f, static_cast<float>(px1)) -
                           std::max(in.rect[0] - 0.5f, static_cast<float>(px0));
          const float oh = std::min(in.rect[3] + 0.5f, static_cast<float>(py1)) -
                           std::max(in.rect[2] - 0.5f, static_cast<float>(py0));
          const bool worth = ow > 0.0f && oh > 0.0f && ow * oh >= kBeamMinPixels;
          detail::TileFrustum fr;
          if (useBeam && worth && in.cx.lod.drawn_level > 0 &&
              detail::tileFrustum(in.identity ? view : objectBasis(view, in.rec->to_object), px0, py0, px1, py1, &fr))
            c.beam = detail::beamRange(in.cx, fr, &beamNodes);
        }
        return c.beam;
      };
      // Per pixel: its target pointers and the bound the stored depth puts on its ray (the
      // clear is done per tile below; prologue: false when nothing can pass there); the depth test
      // and the writes of its nearest hit (epilogue).
      struct Pixel {
        float* dptr = nullptr;
        std::uint8_t* cptr = nullptr;
        std::uint32_t* iptr = nullptr;
        std::uint32_t* nptr = nullptr;
        std::uint8_t* vptr = nullptr;
        std::uint32_t* hptr = nullptr;
        float stored = 0.0f;
        float tBound = 0.0f;
      };
      auto prologue = [&](std::uint32_t x, std::uint32_t y, Pixel* p) -> bool {
        const std::size_t ty = static_cast<std::size_t>(static_cast<long long>(vp.y) + y);
        const std::size_t tx = static_cast<std::size_t>(static_cast<long long>(vp.x) + x);
        ++rays;
        p->dptr = targets.depth ? targets.depth + ty * targets.depth_stride + tx : nullptr;
        p->cptr = targets.color ? targets.color + ty * targets.color_stride + channels * tx : nullptr;
        p->iptr = targets.instance_ids ? targets.instance_ids + ty * targets.instance_id_stride + tx : nullptr;
        p->nptr = targets.node_ids ? targets.node_ids + ty * targets.node_id_stride + tx : nullptr;
        p->vptr = targets.coverage ? targets.coverage + ty * targets.coverage_stride + tx : nullptr;
        p->hptr = targets.instance_handles ? targets.instance_handles + ty * targets.instance_handle_stride + tx : nullptr;
        p->stored = p->dptr ? *p->dptr : farValue;
        p->tBound = tFar;
        if (p->dptr && nearerPasses) {
          float tb = windowDepthMode ? depthToT(view, p->stored, targets.clip_depth) : p->stored;
          if (windowDepthMode) tb = tb * (1.0f + 1e-5f) + 1e-30f;  // conservative: exact test below
          else if (targets.depth_func == DepthFunc::LessEqual) tb = std::nextafter(tb, std::numeric_limits<float>::infinity());
          if (!(tb > tNear)) return false;  // nothing can pass (also NaN)
          p->tBound = std::min(p->tBound, tb);
        }
        return true;
      };
      auto epilogue = [&](const Pixel& p, const detail::Hit& best, std::uint32_t bestDrawn) {
        if (bestDrawn == 0xFFFFFFFFu) return;
        const float z = windowDepthMode ? windowDepth(view, best.t, targets.clip_depth) : best.t;
        if (p.dptr && !depthTestPasses(targets.depth_func, z, p.stored)) return;
        if (p.dptr && targets.depth_write) *p.dptr = z;
        if (p.cptr) {
          shader.shadeLit(best.color, best.light, p.cptr);
          if (channels == 4) p.cptr[3] = 255;
        }
        if (p.iptr) *p.iptr = insts_[drawn_[bestDrawn]].rec->user_id;
        if (p.nptr) *p.nptr = best.id;
        if (p.vptr) *p.vptr = 1;
        if (p.hptr) *p.hptr = insts_[drawn_[bestDrawn]].handle;
        if (wantKeys) {
          if (tileKeys.empty() || tileKeys.back() != best.key) tileKeys.push_back(best.key);
          if (!tilePixels.empty() && tilePixels.back().first == bestDrawn) ++tilePixels.back().second;
          else tilePixels.emplace_back(bestDrawn, 1);
        }
      };
      auto rayOf = [&](std::uint32_t x, std::uint32_t y, glm::vec3* o, glm::vec3* d, glm::vec3* inv) {
        *o = view.rayOrigin(x, y);
        *d = rayDirectionOf(view, x, y);
        for (int a = 0; a < 3; ++a) {
          float da = (*d)[a];
          if (std::fabs(da) < 1e-20f) da = 1e-20f;
          (*inv)[a] = 1.0f / da;
        }
      };
      // One ray against a block of four candidates' boxes (SSE2 where built for it): the per-axis
      // slab arithmetic of the one-box test below, lane by lane, so the same boxes pass. Bit k
      // of the result: box k is entered at entry[k] at or before min(its exit, tEnd).
      auto test4 = [&](const float* b, const glm::vec3& o, const glm::vec3& inv, float tEnd, float* entry) {
#if defined(__SSE2__)
        __m128 t0 = _mm_set1_ps(tNear), t1 = _mm_set1_ps(tEnd);
        for (int a = 0; a < 3; ++a) {
          const __m128 oa = _mm_set1_ps(o[a]), ia = _mm_set1_ps(inv[a]);
          const __m128 p = _mm_mul_ps(_mm_sub_ps(_mm_load_ps(b + 4 * a), oa), ia);
          const __m128 q = _mm_mul_ps(_mm_sub_ps(_mm_load_ps(b + 4 * (3 + a)), oa), ia);
          t0 = _mm_max_ps(t0, _mm_min_ps(p, q));
          t1 = _mm_min_ps(t1, _mm_max_ps(p, q));
        }
        _mm_storeu_ps(entry, t0);
        return static_cast<unsigned>(_mm_movemask_ps(_mm_cmple_ps(t0, t1)));
#else
        unsigned m = 0;
        for (unsigned l = 0; l < 4; ++l) {
          float e0 = tNear, e1 = tEnd;
          for (int a = 0; a < 3; ++a) {
            float p = (b[4 * a + l] - o[a]) * inv[a], q = (b[4 * (3 + a) + l] - o[a]) * inv[a];
            if (p > q) std::swap(p, q);
            e0 = std::max(e0, p);
            e1 = std::min(e1, q);
          }
          entry[l] = e0;
          if (e0 <= e1) m |= 1u << l;
        }
        return m;
#endif
      };
      auto addVisits = [&](std::uint32_t di, std::uint64_t v) {
        visited += v;
        if (!perInstance.empty() && perInstance.back().first == di) perInstance.back().second += v;
        else perInstance.emplace_back(di, v);
      };
      const std::size_t count = cands.size();
      // The clear, row by row over the tile before its rays (each pixel belongs to one tile, so
      // it comes before that pixel's writes as a per-pixel clear would).
      if (targets.clear) {
        const std::size_t tx0 = static_cast<std::size_t>(static_cast<long long>(vp.x) + px0);
        const std::size_t n = px1 - px0;
        for (std::uint32_t y = py0; y < py1; ++y) {
          const std::size_t ty = static_cast<std::size_t>(static_cast<long long>(vp.y) + y);
          if (targets.color) {
            std::memcpy(targets.color + ty * targets.color_stride + channels * tx0, clearRow.data(), channels * n);
          }
          if (targets.depth) std::fill_n(targets.depth + ty * targets.depth_stride + tx0, n, farValue);
          if (targets.instance_ids)
            std::fill_n(targets.instance_ids + ty * targets.instance_id_stride + tx0, n, std::uint32_t{0});
          if (targets.node_ids) std::fill_n(targets.node_ids + ty * targets.node_id_stride + tx0, n, std::uint32_t{0});
          if (targets.coverage) std::fill_n(targets.coverage + ty * targets.coverage_stride + tx0, n, std::uint8_t{0});
          if (targets.instance_handles)
            std::fill_n(targets.instance_handles + ty * targets.instance_handle_stride + tx0, n, kInvalidHandle);
        }
      }
      if (cands.empty()) {
        rays += static_cast<std::uint64_t>(px1 - px0) * (py1 - py0);  // as if each pixel had been looked at
      } else if (listMode && packetObject.fn != nullptr) {
        // Packets (docs/RUNTIME.md "Packets" and "Scenes"): the tile in blocks of the packet's
        // size; per candidate, in the list's order, the lanes whose ray enters its box before
        // their own nearest hit are traced together in the instance's space. A lane's hit is
        // the one-ray tracer's: the packet's far limit is the largest of the lanes' limits,
        // and the first hit along a ray does not depend on the far limit, so a lane keeps a
        // hit only when it is nearer than its own.
        const std::uint32_t pw = packetObject.width, ph = packetObject.height, lanesPer = pw * ph;
        Pixel px[8];
        glm::vec3 ro[8], rd[8], rinv[8], oo[8], od[8];
        float tEnd[8];
        detail::Hit best[8], hits[8];
        std::uint32_t bestDrawn[8], lx[8], ly[8];
        for (std::uint32_t by = py0; by < py1; by += ph) {
          for (std::uint32_t bx = px0; bx < px1; bx += pw) {
            unsigned active = 0;
            for (unsigned l = 0; l < lanesPer; ++l) {
              lx[l] = bx + l % pw;
              ly[l] = by + l / pw;
              bestDrawn[l] = 0xFFFFFFFFu;
              if (lx[l] >= px1 || ly[l] >= py1 || !prologue(lx[l], ly[l], &px[l])) continue;
              active |= 1u << l;
              rayOf(lx[l], ly[l], &ro[l], &rd[l], &rinv[l]);
              tEnd[l] = px[l].tBound;
            }
            for (std::size_t bi = 0; bi < blocks && active != 0; ++bi) {
              const float* b = soa + bi * 28;
              float far = -kInfT;
              for (unsigned l = 0; l < lanesPer; ++l)
                if (active >> l & 1u) far = std::max(far, tEnd[l]);
              if (boundsValid && !(b[24] < far)) break;  // the block's first bound is its lowest
              float entry[8][4];
              unsigned masks[8] = {};
              for (unsigned l = 0; l < lanesPer; ++l)
                if (active >> l & 1u) masks[l] = test4(b, ro[l], rinv[l], tEnd[l], entry[l]);
              const std::size_t lanes = std::min<std::size_t>(4, count - bi * 4);
              bvhVisited += lanes * static_cast<std::uint64_t>(__builtin_popcount(active));
              for (unsigned k = 0; k < lanes; ++k) {
                unsigned want = 0;
                float wantFar = -kInfT;
                for (unsigned l = 0; l < lanesPer; ++l) {
                  if ((masks[l] >> k & 1u) && entry[l][k] <= tEnd[l]) {
                    want |= 1u << l;
                    wantFar = std::max(wantFar, tEnd[l]);
                  }
                }
                if (want == 0) continue;
                TileCand& c = cands[bi * 4 + k];
                const Instance& in = insts_[drawn_[c.di]];
                const detail::BeamRange& br = beamOf(c, in);
                if (!br.any) continue;  // no ray of this tile can hit the instance
                const unsigned first = static_cast<unsigned>(__builtin_ctz(want));
                for (unsigned l = 0; l < lanesPer; ++l) {
                  const unsigned src = (want >> l & 1u) ? l : first;  // lanes not traced: any finite ray
                  oo[l] = in.identity ? ro[src] : perspective ? in.eyeObject : in.rec->to_object.point(ro[src]);
                  od[l] = in.identity ? rd[src] : mapVector(in.rec->to_object, rd[src]);
                }
                std::uint64_t v = 0;
                const detail::PacketTracer& pt = in.cx.node != nullptr ? packetNode : packetObject;
                const unsigned got = __builtin_popcount(want) == 1
                                         ? detail::kPacketFallback
                                         : pt.fn(in.cx, oo, od, want, tNear, wantFar, br.lo, br.hi, hits, &v);
                if (got == detail::kPacketFallback) {
                  const detail::TraceFn trace = in.cx.node != nullptr ? traceNode : traceObject;
                  for (unsigned l = 0; l < lanesPer; ++l) {
                    if (!(want >> l & 1u)) continue;
                    detail::Hit h;
                    if (trace(in.cx, oo[l], od[l], tNear, tEnd[l], br.lo, br.hi, &h, &v) && h.t < tEnd[l]) {
                      best[l] = h;
                      bestDrawn[l] = c.di;
                      tEnd[l] = h.t;
                    }
                  }
                } else {
                  for (unsigned l = 0; l < lanesPer; ++l) {
                    if ((got >> l & 1u) && hits[l].t < tEnd[l]) {
                      best[l] = hits[l];
                      bestDrawn[l] = c.di;
                      tEnd[l] = hits[l].t;
                    }
                  }
                }
                addVisits(c.di, v);
              }
            }
            for (unsigned l = 0; l < lanesPer; ++l)
              if (active >> l & 1u) epilogue(px[l], best[l], bestDrawn[l]);
          }
        }
      } else {
        for (std::uint32_t y = py0; y < py1; ++y) {
          for (std::uint32_t x = px0; x < px1; ++x) {
            Pixel p;
            if (!prologue(x, y, &p)) continue;
            glm::vec3 o, d, inv;
            rayOf(x, y, &o, &d, &inv);
            detail::Hit best, hit;
            std::uint32_t bestDrawn = 0xFFFFFFFFu;
            float tEnd = p.tBound;
            auto slab = [&](const float* mn, const float* mx, float tMaxNow, float* entry) {
              float t0 = tNear, t1 = tMaxNow;
              for (int a = 0; a < 3; ++a) {
                float pa = (mn[a] - o[a]) * inv[a], qa = (mx[a] - o[a]) * inv[a];
                if (pa > qa) std::swap(pa, qa);
                t0 = std::max(t0, pa);
                t1 = std::min(t1, qa);
              }
              *entry = t0;
              return t0 <= t1;
            };
            // Trace candidate c in its object's space; a nearer hit shortens the ray.
            auto traceCand = [&](TileCand& c) {
              const Instance& in = insts_[drawn_[c.di]];
              const detail::BeamRange& br = beamOf(c, in);
              if (!br.any) return;  // no ray of this tile can hit the instance
              const glm::vec3 oo = in.identity ? o : perspective ? in.eyeObject : in.rec->to_object.point(o);
              const glm::vec3 od = in.identity ? d : mapVector(in.rec->to_object, d);
              std::uint64_t v = 0;
              const detail::TraceFn trace = in.cx.node != nullptr ? traceNode : traceObject;
              if (trace(in.cx, oo, od, tNear, tEnd, br.lo, br.hi, &hit, &v) && hit.t < tEnd) {
                best = hit;
                bestDrawn = c.di;
                tEnd = hit.t;
              }
              addVisits(c.di, v);
            };
            if (listMode) {
              // A lane's entry is checked against the nearest hit again before it is traced, as
              // the one-box test would.
              for (std::size_t bi = 0; bi < blocks; ++bi) {
                const float* b = soa + bi * 28;
                if (boundsValid && !(b[24] < tEnd)) break;  // the block's first bound is its lowest
                float entry[4];
                const unsigned hitMask = test4(b, o, inv, tEnd, entry);
                const std::size_t lanes = std::min<std::size_t>(4, count - bi * 4);
                bvhVisited += lanes;
                for (unsigned l = 0; l < lanes; ++l) {
                  if (boundsValid && !(b[24 + l] < tEnd)) break;
                  if ((hitMask >> l & 1u) && entry[l] <= tEnd) traceCand(cands[bi * 4 + l]);
                }
              }
            } else {
              // Each node's box is tested once, from its parent: the children hit are pushed
              // with their entry t, farther first, and a popped node whose entry is beyond the
              // best hit so far is skipped without a test. A leaf's items are tested against
              // their own world boxes before the ray is mapped into the object.
              int sp = 0;
              float rootEntry;
              ++bvhVisited;
              if (nodeStamp[0] == stamp && slab(bvh_.nodes[0].min, bvh_.nodes[0].max, tEnd, &rootEntry))
                stack[sp++] = {0u, rootEntry};
              while (sp > 0) {
                const StackItem it = stack[--sp];
                if (!(it.entry < tEnd)) continue;
                const BvhNode& node = bvh_.nodes[it.node];
                if (node.count == 0) {
                  const BvhNode& na = bvh_.nodes[node.first];
                  const BvhNode& nb = bvh_.nodes[node.first + 1];
                  float ea, eb;
                  const bool oa = nodeStamp[node.first] == stamp, ob = nodeStamp[node.first + 1] == stamp;
                  bvhVisited += static_cast<std::uint64_t>(oa) + static_cast<std::uint64_t>(ob);
                  const bool ha = oa && slab(na.min, na.max, tEnd, &ea), hb = ob && slab(nb.min, nb.max, tEnd, &eb);
                  if (sp + 2 > kStack) continue;  // cannot happen for a median-split tree of < 2^28 items
                  if (ha && hb) {
                    if (ea <= eb) {
                      stack[sp++] = {node.first + 1, eb};
                      stack[sp++] = {node.first, ea};
                    } else {
                      stack[sp++] = {node.first, ea};
                      stack[sp++] = {node.first + 1, eb};
                    }
                  } else if (ha) {
                    stack[sp++] = {node.first, ea};
                  } else if (hb) {
                    stack[sp++] = {node.first + 1, eb};
                  }
                  continue;
                }
                for (std::uint32_t k = 0; k < node.count; ++k) {
                  if (itemStamp[node.first + k] != stamp) continue;
                  TileCand& c = cands[candOf[node.first + k]];
                  float ei;
                  if (node.count > 1 && !slab(&boxes_[c.di].min.x, &boxes_[c.di].max.x, tEnd, &ei)) continue;
                  traceCand(c);
                }
              }
            }
            epilogue(p, best, bestDrawn);
          }
        }
      }
      visitedTotal.fetch_add(visited, std::memory_order_relaxed);
      beamTotal.fetch_add(beamNodes, std::memory_order_relaxed);
      bvhTotal.fetch_add(bvhVisited, std::memory_order_relaxed);
      rayTotal.fetch_add(rays, std::memory_order_relaxed);
      if ((stats && !perInstance.empty()) || !tileKeys.empty()) {
        std::lock_guard<std::mutex> lock(visitedMutex);
        if (stats)
          for (const auto& pv : perInstance) visitedPer[pv.first] += pv.second;
        distinct_.insert(distinct_.end(), tileKeys.begin(), tileKeys.end());
        for (const auto& pp : tilePixels) {
          pixelsPer[pp.first] += pp.second;
          coveredTotal += pp.second;
        }
      }
    });
  }

  if (!stats) return {};
  // ---- Statistics ----------------------------------------------------------------------------
  SceneStats& st = *stats;
  st = SceneStats{};
  std::vector<std::uint64_t> voxelsPer(drawn_.size(), 0);
  // The tiles' keys: a voxel seen by several pixels or tiles counts once.
  countDistinctKeys(distinct_, base.max_threads, &keyScratch_, &voxelsPer);
  std::uint64_t voxelsTotal = 0;
  for (std::uint64_t v : voxelsPer) voxelsTotal += v;
  const std::uint64_t covered = coveredTotal;
  std::vector<std::uint32_t> drawnIndexOf(insts_.size(), 0xFFFFFFFFu);
  for (std::uint32_t di = 0; di < drawn_.size(); ++di) drawnIndexOf[drawn_[di]] = di;
  for (std::uint32_t i = 0; i < insts_.size(); ++i) {
    const Instance& in = insts_[i];
    InstanceStats is;
    is.handle = in.handle;
    is.user_id = in.rec->user_id;
    is.lambda = in.lambda;
    is.weight = in.cx.lod.weight;
    is.drawn_level = in.cx.lod.drawn_level;
    is.culled = in.culled;
    const std::uint32_t di = drawnIndexOf[i];
    if (di != 0xFFFFFFFFu) {
      is.pixels_covered = pixelsPer[di];
      is.voxels_drawn = voxelsPer[di];
      is.nodes_visited = visitedPer[di];
    }
    st.instances.push_back(is);
  }
  st.visible_instances = static_cast<std::uint32_t>(drawn_.size());
  st.bvh_nodes_visited = bvhTotal.load();
  FrameStats& t = st.total;
  if (!insts_.empty()) {
    t.lambda = insts_[0].lambda;
    t.level = insts_[0].cx.lod.level;
    t.weight = insts_[0].cx.lod.weight;
    t.drawn_level = insts_[0].cx.lod.drawn_level;
  }
  t.rays = rayTotal.load();
  t.nodes_visited = visitedTotal.load();
  t.beam_nodes = beamTotal.load();
  t.voxels_drawn = voxelsTotal;
  t.pixels_covered = covered;
  t.render_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  return {};
}

}  // namespace

std::unique_ptr<SceneRenderer> makeCpuSceneRenderer() { return std::make_unique<CpuSceneRenderer>(); }

Error renderSceneToFrame(SceneRenderer& renderer, const Scene& scene, const CameraBasis& view,
                         const SceneRenderOptions& options, Frame* frame, SceneStats* stats) {
  if (!frame) return Error::make(ErrorCode::InvalidArgument, "no frame to render into");
  if (Error e = validateBasis(view)) return e;
  const auto start = std::chrono::steady_clock::now();
  const std::uint32_t W = view.width, H = view.height;
  const std::size_t n = static_cast<std::size_t>(W) * H;
  frame->width = W;
  frame->height = H;
  // Sized only: the render clears every pixel (RenderTargets::clear), so filling them here too
  // would write the frame twice.
  frame->color.resize(3 * n);
  frame->coverage.resize(n);
  frame->instance_ids.resize(n);
  if (options.base.want_depth) frame->depth.resize(n);
  else frame->depth.clear();
  if (options.base.want_ids) frame->ids.resize(n);
  else frame->ids.clear();
  RenderTargets t;
  t.width = W;
  t.height = H;
  t.color = frame->color.data();
  t.color_stride = 3 * static_cast<std::size_t>(W);
  t.depth = options.base.want_depth ? frame->depth.data() : nullptr;
  t.depth_stride = W;
  t.instance_ids = frame->instance_ids.data();
  t.instance_id_stride = W;
  t.node_ids = options.base.want_ids ? frame->ids.data() : nullptr;
  t.node_id_stride = W;
  t.coverage = frame->coverage.data();
  t.coverage_stride = W;
  t.clear = true;
  SceneStats local;
  SceneStats* st = stats ? stats : &local;
  if (Error e = renderer.renderScene(scene, view, options, t, st); e) return e;
  frame->stats = st->total;
  frame->stats.render_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  return {};
}

}  // namespace svo::runtime
