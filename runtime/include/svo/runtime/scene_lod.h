// svo/runtime/scene_lod.h
// Brief (API): LOD for a whole scene (docs/LOD.md, "Scenes and the budget"): every instance of a Scene
// gets its own lambda each frame from its own LodController (any policy, evaluated in the
// object's space), then an optional scene budget (voxels drawn per frame, and/or milliseconds
// with feedback) coarsens where it costs least in screen-space error, then a slew limit keeps
// every instance's lambda within max_lambda_step of the value drawn last frame, so neither a
// change of budget nor a camera cut pops. The output feeds SceneRenderOptions::lambdas.
//
// Per frame, per alive and visible instance h (handle order):
//  1. The world camera is mapped into the object's space by the instance's to_object transform
//     (objectCamera: eye and target as points, up as a vector; exact for rigid transforms with
//     a uniform scale; with a non-uniform scale, see objectCamera) and the instance's controller
//     evaluates it: target_h, with the controller's own backlash, dwell and slew. Controllers are
//     created when an instance appears and dropped when it is removed (or its slot is reused
//     for another object); hidden instances keep theirs, reset.
//  2. Budget. The error of drawing instance h at lambda is the world footprint of one voxel of
//     that level in pixels, e_h(lambda) = 2^(G_h - lambda), G_h = log2(S s_max H / (2 z tan(fov/2)))
//     (S root cell edge, s_max the transform's largest stretch, z the nearest view depth of the
//     instance's world box; orthographic: log2(S s_max H / ortho_height)). One error threshold e*
//     is found (bisection) so that lambda_h = min(target_h, G_h - log2 e*) keeps the estimated
//     voxels under the budget: instances are coarsened in order of their current error, the
//     smallest first, and all end at the same error e* (the minimum of sum(pixels x error) for
//     a cost of pixels / error^2 voxels; docs/LOD.md). Instances already coarser keep theirs.
//  3. Slew: final_h moves from last frame's final_h by at most lod.max_lambda_step. An instance
//     that was not on screen last frame (new, hidden, culled or zero pixels in `previous`)
//     takes its budgeted lambda at once: nothing was drawn that could pop.
//
// Voxel-cost estimate of instance h at lambda (voxelEstimate): the voxels of the level the
// renderer draws for lambda (splitLod with params.transition / rounding), est(l):
//  - from the previous frame when `previous` has the instance on screen with voxels V at drawn
//    level D: V * 4^(l - D);
//  - else analytic: A * 4^(l - G_h), the bounds' projected pixels A over one voxel's pixel area;
//  capped by the level's capacity (node count; with a transition, the child slots of the level
//  above: real plus redundant boxes) and by the pixels it may cover, max(A, last frame's
//  pixels_covered) (one ray per pixel sees at most one box), at least 1 when that is > 0; 0
//  for an instance off screen. At the level drawn last frame, on a static camera, the estimate
//  is last frame's count exactly.
//
// Not thread-safe. Holds the objects of its controllers alive (shared_ptr from the Scene).
#pragma once

#include "svo/runtime/camera.h"
#include "svo/runtime/error.h"
#include "svo/runtime/lod.h"
#include "svo/runtime/renderer.h"
#include "svo/runtime/scene.h"

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace svo::runtime {

struct SceneLodParams {
  // Every instance's policy and its own anti-oscillation (LodController). lod.max_lambda_step
  // is also the scene's slew limit on the final lambda (0 disables both).
  LodParams lod;
  // Voxels drawn per frame (the sum of SceneStats::instances[].voxels_drawn) the estimate must
  // stay under; 0 = no voxel budget.
  std::uint64_t budget_voxels = 0;
  // Frame time, ms; 0 = off. With feedback from SceneStats::total.render_ms of the frame passed
  // as `previous`: the voxel budget this implies is multiplied each frame by
  // (budget_ms / measured)^ms_gain, the factor clamped to [0.5, 2], and kept between 1 voxel
  // and twice the unbudgeted estimate (no wind-up while the budget does not bind). With both
  // budgets the smaller one holds.
  double budget_ms = 0.0;
  double ms_gain = 0.5;  // 0 < gain <= 1
  // What the renderer will draw, for the voxel estimate (which level a lambda draws).
  Transition transition = Transition::Paper;
  Rounding rounding = Rounding::Nearest;
};
// Ok when usable, else InvalidArgument with one sentence naming the bad field
// (validateLodParams for .lod).
Error validateSceneLodParams(const SceneLodParams& params);

// One instance's result (SceneLodStats::instances).
struct InstanceLod {
  InstanceHandle handle = kInvalidHandle;
  std::uint32_t user_id = 0;
  bool evaluated = false;      // alive and visible (hidden instances get lambda 0, not evaluated)
  bool from_previous = false;  // voxel estimate scaled from the previous frame (else analytic)
  double target = 0.0;         // the controller's lambda
  double budgeted = 0.0;       // after the budget
  double lambda = 0.0;         // final, after the slew limit (the value written to *lambdas)
  double geometric = 0.0;      // G: the level whose voxels project to 1 pixel (unclamped)
  double error_px = 0.0;       // e(lambda): one voxel's footprint at the final lambda, pixels
  std::uint64_t object_pixels = 0;  // pixel centres inside the bounds' projection
  double est_voxels_target = 0.0;   // estimate at target, budgeted and final lambda
  double est_voxels_budgeted = 0.0;
  double est_voxels = 0.0;
  LodStats lod;  // the controller's statistics
};

struct SceneLodStats {
  std::vector<InstanceLod> instances;  // one per alive instance, handle order
  double est_voxels_target = 0.0;      // sums over instances
  double est_voxels_budgeted = 0.0;
  double est_voxels = 0.0;
  double budget_voxels = 0.0;  // the voxel budget in force this frame (0: none)
  double error_px = 0.0;       // e* when the budget cut, else 0
  bool budget_cut = false;     // the budget lowered at least one lambda
  bool budget_met = true;      // false: even lambda 0 everywhere is estimated over the budget
  double eval_ms = 0.0;
};

class SceneLod {
 public:
  // `renderer` (not owned, may be null): fill-accurate's separate depth/id passes, one render of
  // the object alone in its own space per instance and pass. Check error() after construction.
  explicit SceneLod(const SceneLodParams& params = {}, Renderer* renderer = nullptr);
  ~SceneLod();
  SceneLod(const SceneLod&) = delete;
  SceneLod& operator=(const SceneLod&) = delete;

  const std::string& error() const { return error_; }
  const SceneLodParams& params() const { return params_; }

  // Replaces the parameters (policy, budget, slew) keeping every instance's smoothing: the
  // controllers get LodController::setParams, the final lambdas stay, so the next evaluate()
  // ramps from them. On failure nothing changes.
  Error setParams(const SceneLodParams& params);

  // This frame's lambda of every instance into *lambdas (resized to scene.instanceSlots(),
  // indexed by handle; 0 for removed and hidden instances). `previous`: the SceneStats of the
  // frame rendered with the previous call's lambdas (or null): the voxel estimate, the
  // controllers' maximum boundary, the ms feedback and "was it on screen". `previousFrame`
  // (optional): that frame's pixels with Frame::instance_ids (renderSceneToFrame), read by
  // fill-accurate with lod.reuse_previous_frame: each instance sees the pixels whose instance
  // id is its user id (user ids must then be unique), node ids being the object's; otherwise
  // fill-accurate needs the renderer. Returns InvalidArgument for a bad camera or null output;
  // a controller's failure names the instance. On failure *lambdas and the final lambdas are
  // unchanged (controllers evaluated before the failing one have advanced).
  Error evaluate(const Scene& scene, const Camera& worldCamera, const SceneStats* previous,
                 std::vector<double>* lambdas, SceneLodStats* stats = nullptr,
                 const Frame* previousFrame = nullptr);

  // Forgets every instance's state (controllers, final lambdas, the ms feedback).
  void reset();

  // ---- Pieces, public for tests and tools ----
  // The world camera seen from an object placed with inverse transform `toObject`: eye and
  // target as points, up as a vector; fov, image size, shift and jitter unchanged; near, far and
  // ortho_height scaled by the length of the mapped unit view direction. For a rigid transform
  // with uniform scale this is the same view (every pixel's ray is the world ray in object
  // coordinates). With a non-uniform scale or shear the object-space view is not a pinhole of
  // orthonormal axes; this camera keeps the mapped eye and view axis and an isotropic fov, so
  // distances are measured in the object's own units along the mapped view: lambda is that of
  // the scale along the view direction, and voxels stretched across it (scale s_max against
  // s_view) project up to s_max / s_view larger than the policy assumed (at most
  // log2(s_max / s_min) levels too coarse). The budget's error uses s_max (conservative).
  static Camera objectCamera(const Camera& world, const Transform& toObject);
  // The estimate of the last evaluate() for instance `h` at `lambda` (0 when h was not
  // evaluated).
  double voxelEstimate(InstanceHandle h, double lambda) const;
  // Controllers alive (one per evaluated or hidden alive instance seen by the last evaluate()).
  std::size_t controllerCount() const;

 private:
  struct Entry;
  double estimateAt(const Entry& e, double lambda) const;

  SceneLodParams params_;
  Renderer* renderer_ = nullptr;
  std::string error_;
  std::vector<std::unique_ptr<Entry>> entries_;  // by handle
  double ms_budget_ = 0.0;  // the voxel budget the ms feedback arrived at (0: not started)
  Frame scratch_;           // per-instance view of the previous frame
};

// View-dependent LOD for a scene (SceneRenderOptions::node_lods; docs/LOD.md "Node granularity"):
// per alive and visible instance, the node lambda function of `params`' policy (nodeLodFor)
// for the world camera mapped into the object's space (SceneLod::objectCamera), made
// conservative for a non-uniform scale: a node's world distance is at least s_min times its
// object distance and its voxels at most s_max times their object size, so the Log2 form adds
// log2(s_max / s_min) and the linear form scales its distance by s_min (exact for rigid
// transforms with a uniform scale, where both corrections vanish). Other slots get a disabled
// entry. Fails for the fill-rate policies and orthographic cameras, as nodeLodFor does.
Error sceneNodeLods(const Scene& scene, const LodParams& params, const Camera& world, std::vector<NodeLod>* out);

}  // namespace svo::runtime
