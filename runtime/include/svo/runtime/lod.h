// svo/runtime/lod.h
// Brief (API): per-object LOD evaluation and calibration (paper sections 4 to 6, docs/LOD.md): a
// controller that, given the camera (and, for the fill-rate policies, the renderer or the
// previous frame's buffers), returns this frame's lambda = L + w for one object.
//
// Structure (docs/LOD.md "Structure"): LodMeasure (what can be measured of the object for a
// camera in its own space), one stateless LodPolicyUnit per policy (camera, measurements,
// previous frame, last lambda -> target; its memory is a LodPolicyState), LodFilter (backlash,
// slew, dwell), and LodController composing them in the pipeline's order below. An instance's
// transform enters only through the camera (SceneLod::objectCamera).
//
// Units. Distances and sizes are world units; pixel counts and pixel footprints are pixels of
// the camera's image (Camera::width x height); lambda is in levels (0 = root, finest =
// levelCount - 1), the scale RenderOptions::lambda takes. Times are milliseconds.
//
// Policies (LodPolicy):
//  - Distance (paper Eq. 2): lambda = clamp(N - dist / x, 0, N), dist = |eye - bounds centre|.
//    DistanceForm::Log2 instead uses the projected voxel size at that distance:
//    lambda = log2(S * H / (2 dist tan(fovy/2) p_target)), S = root cell edge, H = image height.
//  - ScreenError (beyond the paper; Nanite / 3D Tiles style): the coarsest level whose voxels
//    project under p_target pixels at the NEAREST point of the object's bounds (view-axis depth),
//    continuous via the same log2 formula. A camera inside the bounds gets the finest level.
//  - FillApprox (5.1): one box of the current level's cell size centred on the bounds' centre
//    is ray cast off-screen into a viewport exactly as large as its projection (pixel centres of
//    the camera's own pixel grid, not clipped to the image) and its pixels counted.
//  - FillAccurate (5.2): the depth-and-node-id buffer (DepthIdBuffer, two uint32 channels) of
//    the current level, its minimum depth (found by reduction or by atomic minimum: the two give
//    the same pixel, see minDepthReduction/minDepthAtomic), and the pixels of that pattern node.
//    Either a separate pass (the renderer draws the current level, Transition::Discrete/Floor)
//    or, with reuse_previous_frame, the previous frame's depth and ids.
//  The two fill policies feed the fill-rate function (Eq. 4 and 5, FillRateParams).
//
// Pipeline per evaluate() call, in order (docs/LOD.md explains each choice):
//  1. Minimum boundary (5.3): if the bounds' projection covers at most min_object_pixels pixel
//     centres of the image, lambda = 0 without evaluation (and the next visible frame
//     calibrates again).
//  2. Calibration (section 6) on the first frame, after a minimum-boundary frame, and (when
//     recalibrate_on_projection_change) when the image size or fov changed. A recalibration
//     for a new fov in an image of the same size (the object was on screen) is slew-limited
//     like any other frame, so a cut or zoom that changes the fov does not pop; a new image
//     size takes the calibrated value at once (nothing at that size was drawn).
//  3. The policy's measurement gives a target (LodPolicyUnit). Degenerate input (fill-approx
//     node behind the eye plane, fill-accurate buffer with no node pixel, invalid ids) is
//     detected: the target becomes the fallback (LodFallback).
//  4. Maximum boundary (5.3): when the previous frame (passed in) drew at least
//     max_voxels_per_pixel voxels per covered pixel, lambda may not rise above that frame's
//     drawn level.
//  5. Anti-oscillation (LodFilter): a backlash (play) of hysteresisUp/Down(params) levels,
//     then the slew limit (max_lambda_step levels per frame), then a dwell: a level (floor of
//     lambda) entered less than min_frames_per_level frames ago is not left; lambda is held at
//     its edge instead. All three preserve monotone inputs, never add a direction reversal, and
//     keep a static camera's lambda constant.
#pragma once

#include "svo/runtime/camera.h"
#include "svo/runtime/error.h"
#include "svo/runtime/object.h"
#include "svo/runtime/renderer.h"

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace svo::runtime {

enum class LodPolicy { Distance, FillApprox, FillAccurate, ScreenError };
const char* lodPolicyName(LodPolicy p);  // "distance", "fill-approx", "fill-accurate", "screen-error"
bool parseLodPolicy(std::string_view s, LodPolicy* out);

enum class DistanceForm { Linear, Log2 };  // Eq. 2 as printed, or the projected-voxel log2 form
const char* distanceFormName(DistanceForm f);  // "linear", "log2"
bool parseDistanceForm(std::string_view s, DistanceForm* out);

// How the fill rate of the current level L is read from the depth/id buffer (fill-accurate).
//  - Node: the pixels of the pattern node itself (the paper). With one ray per pixel this is at
//    least 1 whenever the node is seen, so with min_rate = 1 the level never decreases.
//  - ParentQuarter (default): the pixels of the pattern node's parent region divided by 4, the
//    mean over the children a face of the parent shows. It goes below 1 pixel when the level's
//    nodes become sub-pixel. At level 0, Node is used.
enum class FillEstimator { Node, ParentQuarter };

// What the controller does when its policy's input is degenerate.
//  - Hold (default): keep the previous frame's lambda; on the first frame use ScreenError.
//  - ScreenError: use the screen-error policy's lambda for this frame.
enum class LodFallback { Hold, ScreenError };

// Eq. 2.
struct DistanceParams {
  DistanceForm form = DistanceForm::Linear;
  double levels = -1.0;   // N; < 0: the object's finest level
  double spacing = -1.0;  // x, world units between adjacent LODs; <= 0: the root cell edge S
};

// How Eq. 4's weight y follows the fill rate (M = max_rate * sum_{i=0}^{N-L} x^i below).
//  - Log (default): y = clamp(log4(4 fill / M), 0, 1): 0 when a node covers M/4 pixels, 1 at
//    M. A level rise happens at y = 1 and divides the fill rate by about 4, so the new level
//    starts near y = 0: lambda goes from just below L+1 to just above it, without a jump.
//  - Linear (the paper's Eq. 4): y = clamp(fill / M, 0, 1). After a rise the new level's y is
//    about 1/4, so lambda jumps by a quarter level at every level change (docs/LOD.md).
enum class FillWeight { Log, Linear };
const char* fillWeightName(FillWeight w);  // "log", "linear"
bool parseFillWeight(std::string_view s, FillWeight* out);

// Eq. 4 and 5: y as above with N the finest level and L the current level. fill < min_rate: L
// decreases; y = 1: L increases; else lambda = L + y. The paper's values are max_rate 16,
// min_rate 1, x 1 and the linear weight (FillRateParams::paper()); the defaults (6, 1, 0, log,
// i.e. M = 6 at every level) rise when a node covers 6 px, so that after the rise its children
// cover about 1.5 px and stay above min_rate (docs/LOD.md measures both). Valid parameters need
// max_rate >= 4 * min_rate > 0, x >= 0.
struct FillRateParams {
  double max_rate = 6.0;  // pixels
  double min_rate = 1.0;  // pixels
  double x = 0.0;
  FillWeight weight = FillWeight::Log;
  static FillRateParams paper() { return FillRateParams{16.0, 1.0, 1.0, FillWeight::Linear}; }
};
// The y of Eq. 4 for `fill` pixels at level `level` of an object whose finest level is `finest`.
double fillRateWeight(const FillRateParams& p, double fill, std::uint32_t level, std::uint32_t finest);

struct LodParams {
  LodPolicy policy = LodPolicy::ScreenError;
  DistanceParams distance;
  double pixel_target = 1.0;  // p_target, pixels (ScreenError and DistanceForm::Log2)
  FillRateParams fill;
  FillEstimator estimator = FillEstimator::ParentQuarter;
  // fill-approx: samples per pixel along each axis of its viewport (1: one ray per pixel
  // centre, the paper's count). A 6 px node counted at pixel centres moves in steps of 2 to 5
  // pixels (4 -> 6 -> 9), which made lambda stand still for a third of a level and then jump;
  // 4 x 4 samples give the covered area to 1/16 px. Fewer samples are used for large nodes
  // (at most 65536 rays; docs/LOD.md).
  std::uint32_t approx_samples = 4;
  bool reuse_previous_frame = false;  // fill-accurate: read the previous frame's depth and ids
  bool use_reduction = false;         // fill-accurate: find the minimum by reduction, not atomic
  std::uint64_t reduction_stop_pixels = 3600;  // reduction stops at this many (paper: 80x45)
  std::uint64_t min_object_pixels = 1;         // N_min (5.3)
  // 5.3 maximum; <= 0 disables the cap. When the previous frame drew at least this many
  // voxels per covered pixel, lambda may not rise above that frame's drawn level (the level
  // whose boxes were counted): the weight may still grow inside it.
  double max_voxels_per_pixel = 1.0;
  // Backlash, in levels (each 0..1; < 0: automatic): lambda may lag a rising target by up to
  // hysteresis_up and stay above a falling one by up to hysteresis_down, so a reversal of
  // direction needs the target to move by their sum. Automatic: 0.05 / 0.15 for distance and
  // screen-error (geometric inputs), 0.1 / 0.7 for the fill policies (integer pixel counts of
  // a pattern node that changes from frame to frame vary by a factor of 2 to 3). Rising
  // promptly and falling lazily errs on the side of detail (docs/LOD.md).
  double hysteresis_up = -1.0;
  double hysteresis_down = -1.0;
  std::uint32_t min_frames_per_level = 5;      // dwell, frames (0 disables)
  // Slew limit: lambda changes by at most this many levels per frame (0 disables), so a held
  // lambda (dwell, voxel cap, fallback) that is released, or a jump of the policy's target,
  // becomes a ramp over a few frames instead of a pop. Calibration frames are not limited.
  double max_lambda_step = 0.25;
  LodFallback fallback = LodFallback::Hold;
  bool recalibrate_on_projection_change = true;
  unsigned max_threads = 0;  // for the controller's own parallel loops; 0 = scheduler's choice
};
// Ok when the parameters are usable, else InvalidArgument with one sentence naming the bad field.
Error validateLodParams(const LodParams& p);
// The backlash widths in use (LodParams::hysteresis_up/down, or their automatic values).
double hysteresisUp(const LodParams& p);
double hysteresisDown(const LodParams& p);

// ---- Parameters by name (for command lines; runtime/src/lod_params.cpp) ------------------------
// Every LodParams field has a name, e.g. "policy", "pixel-target", "max-rate", "reuse-frame";
// lodParamHelp() lists them with their values and defaults, one "  --name VALUE  text" line
// each. Boolean switches ("reuse-frame") take no value.
bool isLodParam(std::string_view name);
bool lodParamTakesValue(std::string_view name);
// Sets the named field from `value` (strict: the whole string must parse, numbers finite and in
// range; C locale). Returns ok, or InvalidArgument saying why not (naming the parameter).
Error setLodParam(LodParams* p, std::string_view name, std::string_view value);
std::string lodParamHelp();

// Flags in LodStats::flags.
enum LodFlag : std::uint32_t {
  kLodCalibrated = 1u << 0,      // this frame ran calibration
  kLodBelowMinPixels = 1u << 1,  // minimum boundary: lambda 0 without evaluation
  kLodFallback = 1u << 2,        // degenerate input; the fallback policy decided
  kLodVoxelCap = 1u << 3,        // maximum boundary held lambda at the previous drawn level
  kLodDwellHeld = 1u << 4,       // the dwell kept lambda in its level
  kLodLevelUp = 1u << 5,         // Eq. 5 raised the current level
  kLodLevelDown = 1u << 6,       // Eq. 5 lowered the current level
  kLodReusedFrame = 1u << 7,     // fill-accurate read the previous frame's buffers
  kLodSeparatePass = 1u << 8,    // fill-accurate rendered its own depth/id pass(es)
  kLodSaturated = 1u << 9,       // fill-approx viewport over the cap; fill rate is its area
  kLodSlewLimited = 1u << 10,    // the slew limit kept lambda short of its target
  kLodResidentCap = 1u << 11,    // the target was above the finest resident level (streaming)
};

// ---- Node granularity (view-dependent LOD; renderer.h NodeLod, docs/LOD.md "Node granularity") ----
// The per-node lambda function of `params`' policy for `camera`: the policy's own formula with the
// node's distance (nearest point of its cell) in place of the object's.
//  - ScreenError, and Distance in the Log2 form: lambda(d) = log2(S H / (2 d tan(fovy/2) p_target))
//    (the two differ per object only in which distance they measure; per node both measure the
//    node's).
//  - Distance, Linear form (Eq. 2): lambda(d) = N - d / x.
//  - The fill-rate policies do not apply: they measure how many pixels one pattern node of the
//    current level covers and turn that into one lambda for the object; a node's own footprint
//    is exactly what the screen-error formula already gives, so a per-node fill rate would be the
//    screen-error policy under another name (docs/LOD.md). Refused, as are orthographic cameras
//    (as by the controllers).
// No temporal filter: lambda is a function of the current camera only, continuous as the camera
// moves; the controller's backlash, dwell and voxel cap act on one object-wide value and are not
// used. A camera cut changes every node's lambda at once.
// Ok on success, else InvalidArgument saying why not.
Error nodeLodFor(const SvoObject& object, const LodParams& params, const Camera& camera, NodeLod* out);

// What one evaluate() call did; cheap to copy. For svo-render's per-frame statistics.
struct LodStats {
  LodPolicy policy = LodPolicy::ScreenError;
  double lambda = 0.0;            // the returned value
  double target = 0.0;            // the policy's value before hysteresis and dwell
  // The target before the resident-level cap (equal to target for an object opened whole): what
  // the LOD asks for; a streamed object brings in levels up to ceil(wanted).
  double wanted = 0.0;
  std::uint32_t level = 0;        // the controller's current level (fill policies: Eq. 5's L)
  std::uint32_t pattern_node = 0; // SvoObject::nodeIds().id of the pattern node; 0 when none
  double fill_rate = -1.0;        // pixels (fill policies), -1 when not measured
  double weight = 0.0;            // y of Eq. 4 (fill policies)
  std::uint64_t object_pixels = 0;  // pixel centres inside the bounds' projection
  std::uint32_t passes = 0;       // depth/id passes rendered (fill-accurate)
  std::uint32_t reduction_passes = 0;  // 2x2 passes of the reduction (when used)
  std::uint32_t flags = 0;        // LodFlag bits
  double eval_ms = 0.0;           // wall time of the evaluate() call, passes included
};

// ---- Depth-and-node-id buffer (5.2) -------------------------------------------------------------
// Two uint32 channels per pixel, interleaved: rg[2p] = R = linear depth mapped from [near, far]
// onto 0 .. kDepthMax (clamped), rg[2p+1] = G = node id (SvoObject::nodeIds; 0 = none). Background
// pixels: R = kDepthBackground, G = 0.
inline constexpr std::uint32_t kDepthMax = 0xFFFFFFFEu;
inline constexpr std::uint32_t kDepthBackground = 0xFFFFFFFFu;
struct DepthIdBuffer {
  std::uint32_t width = 0;
  std::uint32_t height = 0;
  float near_depth = 0.0f;  // world units mapped to R = 0
  float far_depth = 1.0f;   // world units mapped to R = kDepthMax
  std::vector<std::uint32_t> rg;
};
// Packs a Frame's depth and ids (both must be present and width*height long; near < far,
// finite). Returns ok, or InvalidArgument saying why it could not.
Error packDepthIds(const Frame& frame, float near_depth, float far_depth, DepthIdBuffer* out);

// The pixel of minimum (R, G), lexicographic: nearest depth, ties to the smaller id.
struct MinDepthPixel {
  bool found = false;       // false when every pixel is background
  std::uint32_t depth = kDepthBackground;
  std::uint32_t id = 0;
};
// Parallel reduction: each pass replaces every 2x2 block by its minimum (edge blocks use the
// pixels they have) until at most `stop_pixels` remain (at least one pass when the buffer is
// larger), then the CPU scans the rest. *passes (optional) receives the number of passes.
MinDepthPixel minDepthReduction(const DepthIdBuffer& buffer, std::uint64_t stop_pixels,
                                unsigned max_threads = 0, std::uint32_t* passes = nullptr);
// Atomic minimum: pixels in parallel, each doing a compare-exchange fetch-min on one 64-bit word
// (R << 32 | G), as a GPU's atomicMin during rendering would.
MinDepthPixel minDepthAtomic(const DepthIdBuffer& buffer, unsigned max_threads = 0);

// ---- Fill-accurate measurement elsewhere (the GPU) -----------------------------------------------
// What a FillSource found in its depth-and-id pass.
struct FillSample {
  bool found = false;       // false when no pixel shows a node
  std::uint32_t id = 0;     // node id (SvoObject::nodeIds) of the pixel of minimum (depth, id)
  std::uint32_t reduction_passes = 0;
};
// A fill-accurate measurement that keeps the depth-and-id buffer where it was rendered, e.g.
// the OpenGL backend's reduction / atomic minimum and counting passes (gl::GlFillSource):
// nothing but a few counters comes back. LodController::setFillSource makes the controller use
// it for its separate passes instead of Renderer::render + a CPU finish.
class FillSource {
 public:
  virtual ~FillSource() = default;
  // Renders the depth/id pass of `level` (Transition::Discrete, Rounding::Floor) for `camera`,
  // depth over [near_depth, far_depth], and finds its minimum by reduction (2x2 passes until at
  // most reduction_stop_pixels remain) or atomic minimum.
  virtual Error nearest(const Camera& camera, std::uint32_t level, float near_depth, float far_depth, bool reduction,
                        std::uint64_t reduction_stop_pixels, FillSample* out) = 0;
  // Pixels of that pass whose id lies in [first_id, last_id].
  virtual Error countIds(std::uint32_t first_id, std::uint32_t last_id, std::uint64_t* pixels) = 0;
};

// ---- Measurements of one object ---------------------------------------------------------------
// What the policies measure, for a camera in the object's own space (an instance's transform
// enters only through that camera: SceneLod::objectCamera). Holds a reference to `object` (must
// outlive it), a copy of the parameters, the renderer and FillSource for fill-accurate passes
// (not owned), and the caches those need: parent tables per level (built lazily), the depth/id
// buffer and the separate pass's frame. Not thread-safe. LodController's pieces of the same
// names forward here; the contracts are documented there.
class LodMeasure {
 public:
  LodMeasure() = default;
  LodMeasure(const SvoObject& object, const LodParams& params, Renderer* renderer = nullptr);

  const SvoObject* object() const { return object_; }
  std::uint32_t finest() const { return finest_; }
  const LodParams& params() const { return params_; }
  void setParams(const LodParams& params) { params_ = params; }
  Renderer* renderer() const { return renderer_; }
  void setFillSource(FillSource* source) { fill_source_ = source; }

  std::uint64_t objectPixels(const Camera& camera) const;
  void boundsDepthRange(const Camera& camera, float* near_depth, float* far_depth) const;
  double distanceLambda(const Camera& camera) const;
  double screenErrorLambda(const Camera& camera) const;
  bool approxFillRate(const Camera& camera, std::uint32_t level, double* fill, bool* saturated = nullptr) const;
  bool accurateFillRate(const DepthIdBuffer& buffer, std::uint32_t level, double* fill, std::uint32_t* pattern_id,
                        std::uint32_t* reduction_passes = nullptr, std::uint32_t max_id_level = 0xFFFFFFFFu);
  Error depthIdPass(const Camera& camera, std::uint32_t level, DepthIdBuffer* out);

  // The fill rate of the pattern node of `level` under params().policy (FillApprox or
  // FillAccurate): fill-accurate reads `reuse` (the previous frame) when reuse_previous_frame is
  // set and it can serve the level, else its FillSource, else a pass of the renderer. Adds
  // kLodSaturated / kLodReusedFrame / kLodSeparatePass and the pass counts to *stats.
  struct Fill {
    bool ok = false;           // false: degenerate input (no node of the level seen)
    bool unavailable = false;  // no renderer and no usable previous frame
    double fill = 0.0;         // pixels
    std::uint32_t pattern = 0; // node id (SvoObject::nodeIds) of the pattern node (fill-accurate)
  };
  // *err: ok, or why the measurement failed (the renderer's or the FillSource's error).
  Fill measureFill(const Camera& camera, std::uint32_t level, const Frame* reuse, LodStats* stats, Error* err);

 private:
  Fill fillFromSource(const Camera& camera, std::uint32_t level, LodStats* stats, Error* err);
  const std::vector<std::uint32_t>* parents(std::uint32_t level);  // level >= 1
  // Index at `level` of the ancestor of node `id`; false when the id is invalid or coarser.
  bool ancestor(std::uint32_t id, std::uint32_t level, std::uint64_t* index);

  const SvoObject* object_ = nullptr;
  LodParams params_;
  Renderer* renderer_ = nullptr;
  FillSource* fill_source_ = nullptr;
  std::uint32_t finest_ = 0;
  std::vector<std::vector<std::uint32_t>> parents_;  // [level] -> parent index per node
  std::vector<bool> parents_built_;
  DepthIdBuffer buffer_;
  Frame pass_frame_;  // scratch frame of the separate depth/id pass
};

// ---- Policy units ---------------------------------------------------------------------------------
// One per LodPolicy (lodPolicyUnit), stateless: each maps (camera in the object's space, the
// object's measurements, the previous frame, the lambda drawn last frame) to this frame's
// target lambda, before the boundaries' clamp and cap and before the temporal filter. What a
// policy remembers between frames is LodPolicyState, owned by the caller (LodController), so a
// change of policy (setParams) keeps it. The instance transform enters through the camera
// (SceneLod::objectCamera maps the world camera into the object's space).
struct LodPolicyState {
  std::uint32_t level = 0;  // Eq. 5's current level L (fill policies); floor(lambda) otherwise
  std::uint64_t frames_since_level_change = 0;  // Eq. 5's dwell count
};

struct LodPolicyInput {
  const Camera* camera = nullptr;     // in the object's space
  const Frame* previous = nullptr;    // frame drawn with last frame's lambda (fill-accurate reuse)
  double current = 0.0;               // lambda drawn last frame (the filter's)
  bool has_current = false;           // false before the first frame and after a reset
  std::uint32_t rise_limit = 0xFFFFFFFFu;  // maximum boundary: Eq. 5 may not rise past this level
  LodStats* stats = nullptr;          // flags and the fill policies' fill_rate, pattern_node, weight
};

class LodPolicyUnit {
 public:
  virtual ~LodPolicyUnit() = default;
  // Calibration (section 6): the first target, with no history; sets state->level. Fill
  // policies scan the pattern node of every level; degenerate input gives screen error and
  // kLodFallback. Returns ok, or why no target was produced.
  virtual Error calibrate(const LodPolicyInput& in, LodMeasure& measure, LodPolicyState* state,
                          double* target) const = 0;
  // Every later frame. Degenerate input sets kLodFallback and gives the fallback's target
  // (LodFallback: the current lambda, or screen error).
  virtual Error target(const LodPolicyInput& in, LodMeasure& measure, LodPolicyState* state, double* target) const = 0;
  // True when state->level is the policy's own (Eq. 5); otherwise the caller keeps it at the
  // floor of the lambda drawn.
  virtual bool ownsLevel() const = 0;
};
// The unit of a policy (a static instance; FillApprox and FillAccurate share the Eq. 5 unit,
// the measurement differs by LodMeasure::params().policy).
const LodPolicyUnit& lodPolicyUnit(LodPolicy policy);

// ---- The temporal filter ---------------------------------------------------------------------
// The anti-oscillation stage of one object (or instance), on its own: it turns each frame's
// target lambda into the lambda drawn, with, in this order, a backlash of hysteresis_up/down
// levels, the slew limit, and the dwell (pipeline step 5 above; docs/LOD.md "Anti-oscillation").
// LodController runs one after its policy and boundaries; usable alone for a target of any
// origin. Cheap to copy; no allocation.
struct LodFilterParams {
  double hysteresis_up = 0.05;    // levels, 0..1: lag behind a rising target
  double hysteresis_down = 0.15;  // levels, 0..1: stay above a falling target
  double max_lambda_step = 0.25;  // levels per step; 0: no slew limit
  std::uint32_t min_frames_per_level = 5;  // dwell, steps; 0: none
  // The filter LodController runs for `p` (automatic backlash resolved: hysteresisUp/Down).
  static LodFilterParams of(const LodParams& p);
};

struct LodFilterInput {
  // A restart (a calibration): the target is taken without backlash or dwell, and the level it
  // falls in may be left at the next step (a calibrated level has no history to flicker
  // against). With `slew` the slew limit still applies from the current lambda (a
  // recalibration while the object is on screen); without it the target is taken at once.
  bool restart = false;
  bool slew = true;
  // Frames since the previous step (>= 1), for the dwell: a caller that skipped frames without
  // producing a lambda says how many have passed.
  std::uint64_t frames = 1;
  // The highest lambda that may be drawn (< 0: the finest level): a streamed object's finest
  // resident level (streaming.h). The target is clamped to it and, like the finest level, a
  // target at it is taken without backlash, so lambda reaches it; when it rises (a level
  // arrived) lambda follows within the slew limit. The output never exceeds it: a current
  // lambda above it (which StreamedObject's eviction rule prevents) drops to it at once.
  double ceiling = -1.0;
};

class LodFilter {
 public:
  // `finest`: the object's finest level; lambdas are clamped to [0, finest].
  explicit LodFilter(std::uint32_t finest = 0, const LodFilterParams& params = {})
      : finest_(finest), params_(params) {}

  // One frame: the lambda to draw for `target` (clamped to [0, finest] first), from the current
  // lambda. Backlash: out = clamp(current, target - up, target + down), a target at 0 or at the
  // finest level taken as it is; slew: |out - current| <= max_lambda_step; dwell: a level
  // (floor of lambda) entered fewer than min_frames_per_level frames ago is not left, lambda is
  // held at its edge (L, or L + 1 - 1e-6). The first step after construction or reset() is a
  // restart without slew whatever `in` says. *flags (optional) gets kLodSlewLimited and
  // kLodDwellHeld OR-ed in when they acted. A constant target gives a constant lambda; a
  // monotone target sequence a monotone lambda sequence.
  double step(double target, const LodFilterInput& in = {}, std::uint32_t* flags = nullptr);

  // Forgets the state: lambda 0, not started.
  void reset();
  // New parameters from the next step on; the state (lambda, level, dwell count) is kept.
  void setParams(const LodFilterParams& params) { params_ = params; }
  const LodFilterParams& params() const { return params_; }
  std::uint32_t finest() const { return finest_; }

  bool started() const { return started_; }
  double lambda() const { return lambda_; }        // last step's output (0 before the first)
  std::uint32_t level() const { return level_; }   // the level the dwell holds (floor of lambda)
  std::uint64_t framesInLevel() const { return frames_in_level_; }

 private:
  std::uint32_t finest_ = 0;
  LodFilterParams params_;
  bool started_ = false;
  double lambda_ = 0.0;      // current lambda: also the backlash position
  std::uint32_t level_ = 0;  // floor of lambda_ as the dwell sees it
  std::uint64_t frames_in_level_ = 0;  // frames since level_ was entered
};

// ---- The controller --------------------------------------------------------------------------
// The composition of the units above, one per object (and per view): a LodMeasure of the
// object, the unit of params.policy with its LodPolicyState, the calibration trigger (first
// frame, projection change), the two boundaries, and a LodFilter; evaluate() runs them in the
// pipeline's order (top of this file). Holds a reference to `object` (which must outlive it) and,
// for fill-accurate, a renderer for its own passes (not owned; must outlive it; may be null
// only when reuse_previous_frame is set AND every call passes a usable previous frame — the
// first frame and a resolution change otherwise fail with a message). Not thread-safe; the
// memory it allocates: a depth/id buffer of the image size (fill-accurate) and, for the
// ParentQuarter estimator or frame reuse, one uint32 parent index per node of the levels used.
class LodController {
 public:
  LodController(const SvoObject& object, const LodParams& params, Renderer* renderer = nullptr);

  // Empty when the controller can run (object open, parameters valid), else why not.
  const std::string& error() const { return error_; }
  const LodParams& params() const { return measure_.params(); }

  // Computes this frame's lambda into *lambda (in [0, finest]) and the statistics into *stats
  // (optional). `previous` is the frame rendered with the previous call's lambda (or null):
  // used for the maximum boundary and, with reuse_previous_frame, as the depth/id source (it
  // must then carry depth and ids; a frame of another size is not reused). Returns ok, or why
  // no lambda was produced: InvalidArgument for a bad camera or a controller that cannot run
  // (error()), else the renderer's or FillSource's error; *lambda is then unchanged.
  Error evaluate(const Camera& camera, const Frame* previous, double* lambda, LodStats* stats = nullptr);

  // Forgets all state: the next evaluate() calibrates again.
  void reset();

  // Replaces the parameters at run time, keeping the temporal state: the current lambda, the
  // backlash position, Eq. 5's level and the dwell counters (and the calibration: no new
  // calibration is run because of the change). The next evaluate() moves from the current
  // lambda under the NEW backlash, slew limit and dwell, so a change of pixel target, policy or
  // slew limit ramps instead of popping. The parameters are validated as the constructor does
  // (validateLodParams; fill-accurate without a renderer needs reuse_previous_frame); on failure
  // nothing changes and the error says why. A controller whose constructor failed only because
  // of its parameters becomes usable.
  Error setParams(const LodParams& params);

  // Fill-accurate separate passes through `source` (not owned; must outlive the controller;
  // null: back to the renderer): the same pattern node and fill rate as the renderer's pass
  // and CPU finish, for both estimators (a parent region is a range of consecutive ids in a
  // pass of one level). Frame reuse (reuse_previous_frame) still reads the previous Frame.
  void setFillSource(FillSource* source) { measure_.setFillSource(source); }

  // ---- Pieces, public for tests and tools ----
  // Pixel centres of the image inside the projection of the object's bounds (rectangle of the
  // projected corners clipped to the image); the whole image when the bounds cross the eye
  // plane, 0 when they lie behind it.
  std::uint64_t objectPixels(const Camera& camera) const { return measure_.objectPixels(camera); }
  // Eq. 2 (either form) and the screen-error lambda, unclamped by hysteresis.
  double distanceLambda(const Camera& camera) const { return measure_.distanceLambda(camera); }
  double screenErrorLambda(const Camera& camera) const { return measure_.screenErrorLambda(camera); }
  // Fill-approx: pixels of a cell of `level` centred on the bounds (fractional with
  // approx_samples > 1: covered samples / samples per pixel). False when the cell lies
  // behind the eye plane (degenerate). A cell reaching the eye plane, or one whose viewport
  // exceeds 2^20 pixels, is not ray cast: *saturated is set and *fill is
  // max(image pixels, 2^20) or the viewport's area (both far above any sensible max_rate).
  bool approxFillRate(const Camera& camera, std::uint32_t level, double* fill,
                      bool* saturated = nullptr) const {
    return measure_.approxFillRate(camera, level, fill, saturated);
  }
  // Fill-accurate on a given buffer: pattern node (nearest pixel's node mapped to `level`) and
  // its fill rate under the estimator. The buffer's ids must be of `level` or finer. False when
  // no pixel shows a node of `level` or finer (degenerate). Errors (bad ids) also return false.
  // Pixels with ids finer than `max_id_level` (default: the finest level) are not counted;
  // parent tables are built only for the levels up to it.
  bool accurateFillRate(const DepthIdBuffer& buffer, std::uint32_t level, double* fill,
                        std::uint32_t* pattern_id, std::uint32_t* reduction_passes = nullptr,
                        std::uint32_t max_id_level = 0xFFFFFFFFu) {
    return measure_.accurateFillRate(buffer, level, fill, pattern_id, reduction_passes, max_id_level);
  }
  // Renders the depth/id pass of `level` (Discrete, Floor) and packs it; needs a renderer.
  Error depthIdPass(const Camera& camera, std::uint32_t level, DepthIdBuffer* out) {
    return measure_.depthIdPass(camera, level, out);
  }
  // View-axis depth range of the bounds' corners, near clamped to >= 0.
  void boundsDepthRange(const Camera& camera, float* near_depth, float* far_depth) const {
    measure_.boundsDepthRange(camera, near_depth, far_depth);
  }

 private:
  LodMeasure measure_;       // the object, the parameters, renderer and fill source, caches
  LodPolicyState policy_;    // Eq. 5's level and dwell count (kept across a change of policy)
  LodFilter filter_;         // backlash, slew, dwell; holds the last returned lambda
  std::string error_;
  std::uint32_t finest_ = 0;
  bool calibrated_ = false;
  std::uint64_t frames_since_step_ = 0;  // frames since filter_'s last step (failed ones count)
  std::uint32_t last_width_ = 0, last_height_ = 0;
  double last_fov_ = 0.0;
  bool last_ortho_ = false;  // the last camera was orthographic
};

}  // namespace svo::runtime
