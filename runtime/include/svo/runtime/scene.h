// svo/runtime/scene.h
// Brief (API): a scene of instances (shared, immutable objects placed by affine transforms) with one
// acceleration structure over their world bounds, and the targets a scene renders into
// (caller-owned colour, depth and id buffers with stride, viewport and scissor, depth-tested
// against what they already hold). docs/RUNTIME.md ("Scenes") describes the model in prose.
//
// Traversal structure (shared by every backend and by the LOD code):
//  1. The view is a CameraBasis (camera.h): from a Camera, or from an engine's view and
//     projection matrices (basisFromMatrices).
//  2. Per frame, each visible instance gets its object-space basis: the view's basis mapped by
//     the inverse of the instance transform (objectBasis below). Because an affine map keeps the
//     ray parameter, a hit's t in object space IS the world view depth: depth tests between
//     instances, and against the application's depth buffer, compare the same quantity.
//  3. A world ray walks the BVH over the instances' world boxes (the transform of each object's
//     clip box at its drawn level), nearest box first, and traces each candidate object in its
//     own space with the t range [near, min(far, best hit so far, depth-buffer value)]: the
//     single-object tracer unchanged, given (origin, direction, tMin, tMax).
//  4. A pixel's result is (t, colour, instance user id, node id); renderers write it through the
//     depth test into the targets.
#pragma once

#include "svo/runtime/camera.h"
#include "svo/runtime/error.h"
#include "svo/runtime/object.h"
#include "svo/runtime/renderer.h"

#include <cstddef>
#include <cstdint>
#include <memory>
#include <vector>

namespace svo::runtime {

// Column-major 4x4 affine transform (object -> world), as glm::value_ptr(mat4) gives it: the
// last row must be (0, 0, 0, 1). Rotation, non-uniform scale and shear are allowed; the linear
// part must be invertible (|det| > 1e-30 and a finite inverse).
struct Transform {
  float m[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  static Transform identity() { return {}; }
  static Transform translation(float x, float y, float z);
  static Transform scale(float x, float y, float z);
  // Rotation by `degrees` about the unit axis (ax, ay, az).
  static Transform rotation(float degrees, float ax, float ay, float az);
  Transform operator*(const Transform& b) const;  // this * b: b applied first
  glm::vec3 point(const glm::vec3& p) const;
  glm::vec3 vector(const glm::vec3& v) const;
  // Ok when usable (finite, affine, invertible), else InvalidArgument with one sentence.
  Error validate() const;
  // Inverse of a valid transform.
  Transform inverse() const;
  bool isIdentity() const;
};

// The basis seen from an object placed by `toWorld`: eye mapped by the inverse (a point),
// forward/right/up by the inverse's linear part. Exact (bit-identical basis) for the identity.
CameraBasis objectBasis(const CameraBasis& world, const Transform& toObject);
// World axis-aligned box of box `b` under `t` (the 8 corners transformed).
Bounds transformBounds(const Transform& t, const Bounds& b);

using ObjectHandle = std::uint32_t;
using InstanceHandle = std::uint32_t;
inline constexpr std::uint32_t kInvalidHandle = 0xFFFFFFFFu;

// One instance as renderers read it.
struct InstanceRecord {
  ObjectHandle object = kInvalidHandle;
  Transform to_world;
  Transform to_object;  // inverse of to_world
  std::uint32_t user_id = 0;
  bool visible = true;
  bool alive = false;  // false: removed (its handle is free for reuse)
};

// Not thread-safe for modification; rendering only reads it (several renders of one scene may
// run concurrently while nobody modifies it). Objects are shared: the scene keeps them alive.
class Scene {
 public:
  Scene();
  ~Scene();
  Scene(Scene&&) noexcept;
  Scene& operator=(Scene&&) noexcept;
  Scene(const Scene&) = delete;
  Scene& operator=(const Scene&) = delete;

  // Adds an opened object (must be non-empty; a fully validated one: renderers follow its
  // child indices). The same object added twice gets two handles to one shared object.
  Error addObject(std::shared_ptr<const SvoObject> object, ObjectHandle* out);
  std::size_t objectCount() const;
  const SvoObject& object(ObjectHandle h) const;  // h < objectCount()
  std::shared_ptr<const SvoObject> objectPtr(ObjectHandle h) const;

  Error addInstance(ObjectHandle object, const Transform& toWorld, std::uint32_t userId, InstanceHandle* out);
  Error removeInstance(InstanceHandle h);
  Error setTransform(InstanceHandle h, const Transform& toWorld);
  Error setVisible(InstanceHandle h, bool visible);
  // Handles run 0 .. instanceSlots()-1; removed ones have alive = false.
  std::size_t instanceSlots() const;
  std::size_t instanceCount() const;  // alive instances
  const InstanceRecord& instance(InstanceHandle h) const;  // h < instanceSlots()

  // World box of everything visible (header bounds of each object, transformed); empty box
  // (min = max = 0) when nothing is visible.
  Bounds worldBounds() const;
  // Changed by every modification to a value no scene of the process has had before (one
  // counter for all scenes, starting at 1), so renderers and controllers key caches on it.
  std::uint64_t revision() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// ---- The acceleration structure -------------------------------------------------------------
// A binary BVH over boxes (built by median split on the longest axis of the centroids: the same
// boxes give the same tree). Leaves hold up to 4 items. Built per frame by the renderers from
// the visible instances' world boxes at their drawn levels (O(n log n), about 1 ms for 4096),
// or refitted when only the boxes changed (refit()).
struct BvhNode {
  float min[3], max[3];
  std::uint32_t first = 0;  // leaf: first item index in Bvh::items; inner: left child (right = first + 1)
  std::uint32_t count = 0;  // leaf: item count (>= 1); inner: 0
};
struct Bvh {
  std::vector<BvhNode> nodes;      // nodes[0] is the root when non-empty
  std::vector<std::uint32_t> items;  // caller's box indices, leaf-ordered
  void build(const std::vector<Bounds>& boxes);
  // Same topology, boxes recomputed bottom-up from `boxes` (same count as at build).
  void refit(const std::vector<Bounds>& boxes);
  bool empty() const { return nodes.empty(); }
};

// ---- Render targets ----------------------------------------------------------------------------
// Caller-owned buffers of a width x height surface. Any pointer may be null (not written, or
// for depth: no test and no write). Strides are in ELEMENTS per row (bytes for colour), at
// least width * channels; rows top first. The camera's image (basis width x height) is mapped
// onto `viewport` (x, y, w, h in target pixels, y down; w/h must equal the basis size), and
// only pixels inside `scissor` ∩ viewport ∩ surface are touched: no pixel outside is read or
// written, and nothing is allocated per pixel per call.
enum class ColorFormat { RGB8, RGBA8 };  // sRGB8; RGBA8 writes alpha 255 where a node is drawn
enum class DepthFunc { Less, LessEqual, Greater, GreaterEqual, Always };
struct Rect {
  std::int32_t x = 0, y = 0;
  std::uint32_t w = 0, h = 0;
};
struct RenderTargets {
  std::uint32_t width = 0, height = 0;
  std::uint8_t* color = nullptr;
  std::size_t color_stride = 0;  // bytes per row
  ColorFormat color_format = ColorFormat::RGB8;
  float* depth = nullptr;
  std::size_t depth_stride = 0;  // floats per row
  DepthMode depth_mode = DepthMode::Linear;
  ClipDepth clip_depth = ClipDepth::NegativeOneToOne;
  DepthFunc depth_func = DepthFunc::Less;
  bool depth_write = true;
  std::uint32_t* instance_ids = nullptr;  // user id of the instance drawn (untouched elsewhere)
  std::size_t instance_id_stride = 0;
  std::uint32_t* node_ids = nullptr;      // renderer.h "Node ids" of the node drawn
  std::size_t node_id_stride = 0;
  std::uint8_t* coverage = nullptr;       // set to 1 where a node is drawn (untouched elsewhere)
  std::size_t coverage_stride = 0;
  // The InstanceHandle of the instance drawn (untouched elsewhere; a clear writes
  // kInvalidHandle). Unlike user ids, handles are unique: the scene cross-fade reads them to
  // give each pixel its instance's weight.
  std::uint32_t* instance_handles = nullptr;
  std::size_t instance_handle_stride = 0;
  Rect viewport;           // w = h = 0: the whole surface
  Rect scissor;            // w = h = 0: no scissor
  // Clear the viewport∩scissor first (colour to background, depth to the far value of the
  // depth convention, ids 0, coverage 0). Off: draw over what is there (compositing).
  bool clear = false;
};
// Ok when the targets are usable with `basis`, else InvalidArgument with one sentence.
Error validateTargets(const RenderTargets& targets, const CameraBasis& basis);
// The pixels a render touches, the rule every scene renderer applies: the viewport (the whole
// surface when w = h = 0) ∩ scissor ∩ surface, as camera pixels [x0, x1) x [y0, y1); camera
// pixel (x, y) is target pixel (viewport.x + x, viewport.y + y). Empty when x0 >= x1 or
// y0 >= y1. `targets` must be valid for a camera of `width` x `height`.
struct TargetRegion {
  Rect viewport;
  std::int64_t x0 = 0, y0 = 0, x1 = 0, y1 = 0;
  bool empty() const { return x0 >= x1 || y0 >= y1; }
};
TargetRegion targetRegion(const RenderTargets& targets, std::uint32_t width, std::uint32_t height);
// The depth a cleared pixel holds in the targets' convention (what glClearDepth would hold):
// +infinity for linear depth, 1 for window depth (0 with a reversed-Z projection).
float clearDepthValue(const RenderTargets& targets, const CameraBasis& basis);
// Ok when a renderer can use `basis` (image size within camera.h's limits, every field
// finite, positive field of view and aspect, non-zero forward, 0 <= near < far), else
// InvalidArgument with one sentence. Every scene renderer checks its view with it.
Error validateBasis(const CameraBasis& basis);
// The test of `f` for an incoming depth against the stored one (as glDepthFunc).
bool depthTestPasses(DepthFunc f, float incoming, float stored);

// ---- Rendering a scene --------------------------------------------------------------------
struct InstanceStats {
  InstanceHandle handle = kInvalidHandle;
  std::uint32_t user_id = 0;
  double lambda = 0.0;
  double weight = 0.0;               // w of lambda's split (renderer.h LodSplit) for the transition drawn
  std::uint32_t drawn_level = 0;
  bool culled = false;               // outside the view: not traced
  std::uint64_t pixels_covered = 0;  // pixels this instance won (after the depth test)
  std::uint64_t voxels_drawn = 0;    // distinct boxes of it seen in >= 1 pixel
  std::uint64_t nodes_visited = 0;
};
struct SceneStats {
  FrameStats total;                      // totals; lambda/level fields are those of the first instance
  std::vector<InstanceStats> instances;  // one per alive, visible instance, handle order
  std::uint64_t bvh_nodes_visited = 0;  // instance-BVH boxes tested: the tiles' frustum walks and the rays' slab tests
  std::uint32_t visible_instances = 0;   // not culled
};

struct SceneRenderOptions {
  RenderOptions base;  // transition, shading, background, threads, count_voxels; base.lambda
                       // for instances without their own
  // Per-instance lambda indexed by handle (size instanceSlots()), e.g. from SceneLod; empty:
  // base.lambda for all (clamped to each object's finest level).
  std::vector<double> lambdas;
  // View-dependent LOD per instance (renderer.h NodeLod), indexed by handle (size
  // instanceSlots()), each in its object's space (sceneNodeLods in scene_lod.h makes them from
  // one policy and the world camera); empty: every instance at its lambda. An entry that is not
  // enabled draws that instance at its lambda. CPU scene renderer, perspective views.
  std::vector<NodeLod> node_lods;
};
// Ok when options.node_lods (and base) ask for node granularity as every scene renderer takes
// it: per instance, never in base (InvalidArgument), one entry per instance slot or none, finite
// parameters (a linear form's b > 0), distance forms only in a perspective view (Unsupported).
Error validateSceneNodeLods(const Scene& scene, const CameraBasis& view, const SceneRenderOptions& options);

class SceneRenderer {
 public:
  virtual ~SceneRenderer() = default;
  virtual const char* name() const = 0;
  // Draws every visible instance of `scene` seen by `view` into `targets`. Deterministic for
  // any thread count. Stats optional. options.base.transition CrossFade: renderSceneCrossFade
  // below (the backends forward to it).
  virtual Error renderScene(const Scene& scene, const CameraBasis& view, const SceneRenderOptions& options,
                            const RenderTargets& targets, SceneStats* stats) = 0;
};

// ---- Transition::CrossFade for scenes ---------------------------------------------------------
// The single-object cross-fade (renderer.h, renderCrossFade) with one weight per instance.
// Instance h has lambda_h = L_h + w_h (its SceneRenderOptions::lambdas entry or base.lambda,
// clamped to its object's finest level; w_h = 0 at the finest level). Two discrete scene
// renders through `backend` (transition Discrete, rounding Floor), each composited over its
// own copy of the targets' pixels (viewport ∩ scissor ∩ surface; after the clear when
// targets.clear), so each sees the application's depth and colour as a plain render would:
//   A: every instance at level L_h;
//   B: every instance with w_h > 0 at L_h + 1, the others at L_h (as in A).
// Per pixel, where A or B drew a voxel (after the depth test):
//  - the pixel's instance is that of the nearer of the two hits (view depth; A on a tie), or
//    of the only pass that drew; w = that instance's w_h;
//  - colour = round((1 - w) * C_A + w * C_B) per sRGB8 channel, C_X being pass X's result,
//    i.e. its voxel's colour or, where X drew nothing, what the pixel held before (so a
//    voxel covered by one level only fades into the application's colour, the background
//    after a clear: renderCrossFade's rule); RGBA8 alpha 255;
//  - depth (when written: targets.depth_write) the nearer hit's; coverage 1;
//  - instance id, node id and instance handle those of the dominant pass, B for w >= 0.5 and
//    A below, where it drew, else the other's.
// Pixels where neither drew keep their values (cleared ones after a clear). A pixel that shows
// the same instance in both passes is exactly the single-object cross-fade of that instance;
// where the two passes show different instances (one instance's level-L silhouette over
// another), the nearer one's weight is used, and such pixels can step by up to the other's
// transition when the nearer instance crosses a whole level (docs/RUNTIME.md, "Cross-fade in
// scenes"). With no instance in transition (every w_h = 0) it is one plain discrete render
// into the targets. Node-granular LOD (node_lods) is refused (InvalidArgument), as for objects.
// Stats: per instance its own lambda and w_h, drawn_level B's, culled when culled in both,
// nodes_visited the sum of both passes, voxels_drawn too for an instance that fades (as
// renderCrossFade sums; one that does not drew the same boxes twice and counts them once),
// pixels_covered the pixels whose instance (rule above) it is; total: the passes' sums of
// rays, nodes, beam nodes and BVH nodes, voxels_drawn the instances' sum, pixels_covered the
// pixels either drew,
// lambda/level/weight/drawn_level of the first instance, render_ms of the whole call.
// `backend` must write RenderTargets::instance_handles (the CPU and GL scene renderers do).
// Errors (as renderScene's, or a pass's) leave the targets untouched: the passes draw only
// into `scratch`, which the caller keeps between calls (buffers the size of the region, grown
// and never shrunk: no allocation per call once warm). One scratch per concurrent call.
struct SceneCrossFadeScratch {
  std::vector<std::uint8_t> color[2], coverage[2];
  std::vector<float> depth[2];
  std::vector<std::uint32_t> instance_ids[2], node_ids[2], handles[2];
  std::vector<float> weight;              // per handle
  std::vector<double> lambdas[2];         // per handle, the passes' levels
  std::vector<std::uint64_t> pixels;      // per handle
};
Error renderSceneCrossFade(SceneRenderer& backend, const Scene& scene, const CameraBasis& view,
                           const SceneRenderOptions& options, const RenderTargets& targets, SceneStats* stats,
                           SceneCrossFadeScratch* scratch);

// The CPU ray tracer for scenes (cpu_renderer.h's traversal per object). Keeps scratch between
// calls (BVH, per-instance contexts, voxel keys), so one CpuSceneRenderer should not be used
// from two threads at once; create one per thread.
std::unique_ptr<SceneRenderer> makeCpuSceneRenderer();

// Convenience: renders into a Frame it sizes (colour, coverage, linear depth, node ids and
// instance ids in Frame::instance_ids), cleared to the background first.
Error renderSceneToFrame(SceneRenderer& renderer, const Scene& scene, const CameraBasis& view,
                         const SceneRenderOptions& options, Frame* frame, SceneStats* stats);

}  // namespace svo::runtime
