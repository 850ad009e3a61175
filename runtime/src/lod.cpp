// LOD: names and parameters, the fill-rate function, the depth/id buffer with its two minimum
// searches, and LodController, the composition of the units (measurements: lod_measure.cpp;
// policy units: lod_policy.cpp; temporal filter: lod_filter.cpp).
#include "svo/runtime/lod.h"

#include "lod_internal.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>

namespace svo::runtime {

using lod_detail::clampLambda;
using lod_detail::kBelowNext;
using lod_detail::inArena;
using lod_detail::levelOf;

namespace {

inline std::uint64_t keyOf(std::uint32_t r, std::uint32_t g) {
  return (static_cast<std::uint64_t>(r) << 32) | g;
}
MinDepthPixel pixelOf(std::uint64_t key) {
  MinDepthPixel m;
  m.depth = static_cast<std::uint32_t>(key >> 32);
  m.id = static_cast<std::uint32_t>(key & 0xFFFFFFFFu);
  m.found = m.id != 0;
  return m;
}

}  // namespace

// ---- Names ------------------------------------------------------------------------------------
const char* lodPolicyName(LodPolicy p) {
  switch (p) {
    case LodPolicy::Distance: return "distance";
    case LodPolicy::FillApprox: return "fill-approx";
    case LodPolicy::FillAccurate: return "fill-accurate";
    case LodPolicy::ScreenError: return "screen-error";
  }
  return "?";
}
bool parseLodPolicy(std::string_view s, LodPolicy* out) {
  if (s == "distance") *out = LodPolicy::Distance;
  else if (s == "fill-approx") *out = LodPolicy::FillApprox;
  else if (s == "fill-accurate") *out = LodPolicy::FillAccurate;
  else if (s == "screen-error") *out = LodPolicy::ScreenError;
  else return false;
  return true;
}
const char* distanceFormName(DistanceForm f) { return f == DistanceForm::Linear ? "linear" : "log2"; }
bool parseDistanceForm(std::string_view s, DistanceForm* out) {
  if (s == "linear") *out = DistanceForm::Linear;
  else if (s == "log2") *out = DistanceForm::Log2;
  else return false;
  return true;
}

const char* fillWeightName(FillWeight w) { return w == FillWeight::Log ? "log" : "linear"; }
bool parseFillWeight(std::string_view s, FillWeight* out) {
  if (s == "log") *out = FillWeight::Log;
  else if (s == "linear") *out = FillWeight::Linear;
  else return false;
  return true;
}

double fillRateWeight(const FillRateParams& p, double fill, std::uint32_t level, std::uint32_t finest) {
  const std::uint32_t n = finest > level ? finest - level : 0;
  double sum = 0.0, term = 1.0;  // x^0 = 1, also for x = 0
  for (std::uint32_t i = 0; i <= n; ++i) {
    sum += term;
    term *= p.x;
  }
  const double ratio = fill / (p.max_rate * sum);
  const double y = p.weight == FillWeight::Linear ? ratio : std::log(4.0 * ratio) / std::log(4.0);
  if (!(y > 0.0)) return 0.0;  // also fill 0 (log -inf) and NaN
  return y > 1.0 ? 1.0 : y;
}

namespace {
bool fillPolicy(const LodParams& p) {
  return p.policy == LodPolicy::FillApprox || p.policy == LodPolicy::FillAccurate;
}
}  // namespace
double hysteresisUp(const LodParams& p) {
  if (p.hysteresis_up >= 0.0) return p.hysteresis_up;
  return fillPolicy(p) ? 0.1 : 0.05;
}
double hysteresisDown(const LodParams& p) {
  if (p.hysteresis_down >= 0.0) return p.hysteresis_down;
  return fillPolicy(p) ? 0.7 : 0.15;
}

Error validateLodParams(const LodParams& p) {
  auto finite = [](double v) { return std::isfinite(v); };
  if (p.policy == LodPolicy::Distance) {
    if (!finite(p.distance.levels))
      return Error::make(ErrorCode::InvalidArgument, "distance levels (N) must be finite");
    if (!finite(p.distance.spacing))
      return Error::make(ErrorCode::InvalidArgument, "distance spacing (x) must be finite");
  }
  if (!finite(p.pixel_target) || !(p.pixel_target > 0.0))
    return Error::make(ErrorCode::InvalidArgument, "pixel target must be a finite number > 0");
  const FillRateParams& f = p.fill;
  if (!finite(f.min_rate) || !(f.min_rate > 0.0))
    return Error::make(ErrorCode::InvalidArgument, "fill min-rate must be a finite number > 0");
  if (!finite(f.max_rate) || !(f.max_rate >= 4.0 * f.min_rate))
    return Error::make(ErrorCode::InvalidArgument,
                       "fill max-rate must be finite and at least 4 x min-rate (else a level rise is undone at once)");
  if (!finite(f.x) || f.x < 0.0) return Error::make(ErrorCode::InvalidArgument, "fill x must be a finite number >= 0");
  if (!finite(p.hysteresis_up) || p.hysteresis_up > 1.0 || !finite(p.hysteresis_down) || p.hysteresis_down > 1.0)
    return Error::make(ErrorCode::InvalidArgument,
                       "hysteresis must be finite and at most 1 level (negative: automatic)");
  if (!finite(p.max_voxels_per_pixel))
    return Error::make(ErrorCode::InvalidArgument, "max voxels per pixel must be finite");
  if (p.reduction_stop_pixels < 1)
    return Error::make(ErrorCode::InvalidArgument, "reduction stop size must be at least 1 pixel");
  if (p.approx_samples < 1 || p.approx_samples > 16)
    return Error::make(ErrorCode::InvalidArgument, "fill-approx samples must be 1 to 16 per pixel axis");
  if (!finite(p.max_lambda_step) || p.max_lambda_step < 0.0)
    return Error::make(ErrorCode::InvalidArgument, "max lambda step must be a finite number >= 0 (0: no slew limit)");
  return {};
}

// ---- Depth/id buffer ------------------------------------------------------------------------
Error packDepthIds(const Frame& frame, float nearDepth, float farDepth, DepthIdBuffer* out) {
  const std::size_t n = static_cast<std::size_t>(frame.width) * frame.height;
  if (frame.depth.size() != n || frame.ids.size() != n)
    return Error::make(ErrorCode::InvalidArgument,
                       "frame has no depth or id buffer of its size (render with want_depth and want_ids)");
  if (!std::isfinite(nearDepth) || !std::isfinite(farDepth) || !(farDepth > nearDepth))
    return Error::make(ErrorCode::InvalidArgument, "depth range must be finite with near < far");
  out->width = frame.width;
  out->height = frame.height;
  out->near_depth = nearDepth;
  out->far_depth = farDepth;
  out->rg.resize(2 * n);
  const double scale = static_cast<double>(kDepthMax) / (static_cast<double>(farDepth) - nearDepth);
  std::uint32_t* rg = out->rg.data();
  const float* depth = frame.depth.data();
  const std::uint32_t* ids = frame.ids.data();
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 4096), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t p = r.begin(); p != r.end(); ++p) {
      const float d = depth[p];
      const std::uint32_t id = ids[p];
      if (id == 0 || !std::isfinite(d)) {
        rg[2 * p] = kDepthBackground;
        rg[2 * p + 1] = 0;
        continue;
      }
      double q = (static_cast<double>(d) - nearDepth) * scale;
      q = std::min(std::max(q, 0.0), static_cast<double>(kDepthMax));
      rg[2 * p] = static_cast<std::uint32_t>(std::llround(q));
      rg[2 * p + 1] = id;
    }
  });
  return {};
}

MinDepthPixel minDepthReduction(const DepthIdBuffer& b, std::uint64_t stopPixels, unsigned maxThreads,
                                std::uint32_t* passes) {
  std::uint32_t w = b.width, h = b.height;
  std::uint32_t count = 0;
  if (stopPixels < 1) stopPixels = 1;
  std::vector<std::uint64_t> cur, next;
  bool fromSource = true;  // pass 0 reads the two-channel buffer itself
  auto at = [&](std::uint32_t x, std::uint32_t y) -> std::uint64_t {
    if (fromSource) {
      const std::size_t p = static_cast<std::size_t>(y) * b.width + x;
      return keyOf(b.rg[2 * p], b.rg[2 * p + 1]);
    }
    return cur[static_cast<std::size_t>(y) * w + x];
  };
  inArena(maxThreads, [&] {
    while (static_cast<std::uint64_t>(w) * h > stopPixels) {
      const std::uint32_t nw = (w + 1) / 2, nh = (h + 1) / 2;
      next.assign(static_cast<std::size_t>(nw) * nh, ~std::uint64_t{0});
      tbb::parallel_for(tbb::blocked_range<std::uint32_t>(0, nh, 8), [&](const tbb::blocked_range<std::uint32_t>& r) {
        for (std::uint32_t y = r.begin(); y != r.end(); ++y) {
          for (std::uint32_t x = 0; x < nw; ++x) {
            const std::uint32_t sx = 2 * x, sy = 2 * y;
            std::uint64_t m = at(sx, sy);
            if (sx + 1 < w) m = std::min(m, at(sx + 1, sy));
            if (sy + 1 < h) {
              m = std::min(m, at(sx, sy + 1));
              if (sx + 1 < w) m = std::min(m, at(sx + 1, sy + 1));
            }
            next[static_cast<std::size_t>(y) * nw + x] = m;
          }
        }
      });
      cur.swap(next);
      fromSource = false;
      w = nw;
      h = nh;
      ++count;
    }
  });
  std::uint64_t best = ~std::uint64_t{0};
  for (std::uint32_t y = 0; y < h; ++y)
    for (std::uint32_t x = 0; x < w; ++x) best = std::min(best, at(x, y));
  if (passes) *passes = count;
  if (b.width == 0 || b.height == 0) return MinDepthPixel{};
  return pixelOf(best);
}

MinDepthPixel minDepthAtomic(const DepthIdBuffer& b, unsigned maxThreads) {
  const std::size_t n = static_cast<std::size_t>(b.width) * b.height;
  std::atomic<std::uint64_t> best{~std::uint64_t{0}};
  const std::uint32_t* rg = b.rg.data();
  inArena(maxThreads, [&] {
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 1024), [&](const tbb::blocked_range<std::size_t>& r) {
      for (std::size_t p = r.begin(); p != r.end(); ++p) {
        const std::uint64_t key = keyOf(rg[2 * p], rg[2 * p + 1]);
        std::uint64_t seen = best.load(std::memory_order_relaxed);
        while (key < seen && !best.compare_exchange_weak(seen, key, std::memory_order_relaxed)) {
        }
      }
    });
  });
  if (n == 0) return MinDepthPixel{};
  return pixelOf(best.load());
}

// ---- Controller -----------------------------------------------------------------------------
namespace {
// validateLodParams plus what the controller's setup adds.
Error controllerParamsError(const LodParams& p, const Renderer* renderer) {
  if (Error e = validateLodParams(p)) return e;
  if (p.policy == LodPolicy::FillAccurate && renderer == nullptr && !p.reuse_previous_frame)
    return Error::make(ErrorCode::InvalidArgument,
                       "fill-accurate needs a renderer for its depth/id pass (or reuse_previous_frame)");
  return {};
}
}  // namespace

LodController::LodController(const SvoObject& object, const LodParams& params, Renderer* renderer)
    : measure_(object, params, renderer) {
  if (object.empty()) {
    error_ = "no object is open";
    return;
  }
  // The file's finest level: a streamed object's resident levels cap each frame's target instead.
  finest_ = object.fileFinestLevel();
  filter_ = LodFilter(finest_, LodFilterParams::of(params));
  error_ = controllerParamsError(params, renderer).message;
}

Error LodController::setParams(const LodParams& params) {
  if (measure_.object() == nullptr || measure_.object()->empty())
    return Error::make(ErrorCode::InvalidArgument, "no object is open");
  if (Error e = controllerParamsError(params, measure_.renderer())) return e;
  const bool wasFill = lodPolicyUnit(measure_.params().policy).ownsLevel();
  measure_.setParams(params);
  filter_.setParams(LodFilterParams::of(params));
  error_.clear();
  // Eq. 5's level of a fill policy starts from the level being drawn when the policy becomes
  // one (the other policies keep level = floor(lambda) already).
  if (!wasFill && lodPolicyUnit(params.policy).ownsLevel()) policy_.level = levelOf(filter_.lambda(), finest_);
  return Error::none();
}

void LodController::reset() {
  calibrated_ = false;
  policy_ = LodPolicyState{};
  filter_.reset();
  frames_since_step_ = 0;
}

Error LodController::evaluate(const Camera& camera, const Frame* previous, double* lambda, LodStats* stats) {
  const auto start = std::chrono::steady_clock::now();
  if (!error_.empty()) return Error::make(ErrorCode::InvalidArgument, error_);
  if (Error e = validateCamera(camera)) return e;
  // The policies' projections are those of the symmetric pinhole or of the centred orthographic
  // view (LodMeasure); a sub-pixel shift (a TAA jitter put into the matrix) changes no
  // measurement noticeably, more would.
  if (std::fabs(camera.shift_x) > 1.0 || std::fabs(camera.shift_y) > 1.0)
    return Error::make(ErrorCode::InvalidArgument,
                       "LOD evaluation needs a centred projection (shift of at most one pixel)");
  const LodParams& params = measure_.params();
  const LodPolicyUnit& unit = lodPolicyUnit(params.policy);
  LodStats st;
  st.policy = params.policy;
  st.object_pixels = measure_.objectPixels(camera);
  auto finish = [&](double out) {
    if (!unit.ownsLevel()) policy_.level = filter_.level();  // fill policies: Eq. 5's own L
    *lambda = out;
    st.lambda = out;
    st.level = policy_.level;
    st.eval_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
    if (stats) *stats = st;
    return Error::none();
  };
  LodPolicyInput in;
  in.camera = &camera;
  in.current = filter_.lambda();
  in.has_current = calibrated_;
  in.stats = &st;
  // A streamed object's finest resident level (the file's finest for an object opened whole):
  // the target is capped there and the filter takes it as its ceiling, so a level that arrives
  // is entered within the slew limit, and none that is not resident is ever returned.
  const std::uint32_t resident = std::min(measure_.object()->finestLevel(), finest_);
  auto capResident = [&](double t) {
    st.wanted = t;
    if (t > static_cast<double>(resident)) {
      st.flags |= kLodResidentCap;
      return static_cast<double>(resident);
    }
    return t;
  };

  // 1. Minimum boundary.
  if (st.object_pixels <= params.min_object_pixels) {
    st.flags |= kLodBelowMinPixels;
    reset();
    return finish(0.0);
  }

  // 2. Calibration. A recalibration for a new fov or a switch between the two projections in
  // the same image (a zoom, or a cut) happens while the object is on screen: lambda ramps from
  // the value being drawn (the filter's restart with slew). The first frame, the first after a minimum-boundary frame and a new
  // image size have nothing on screen at this size to pop from: they take the calibrated value
  // at once. A calibrated level may be left at once, by the filter's and by Eq. 5's dwell.
  const bool sizeChanged = camera.width != last_width_ || camera.height != last_height_;
  // A new ortho_height is not one: in a parallel view it is the only way to come closer, what
  // a dolly is to a perspective view, and a zoom animated over many frames would otherwise
  // recalibrate on every one of them and skip the backlash and the dwell.
  const bool ortho = camera.projection == Projection::Orthographic;
  const bool projectionChanged =
      calibrated_ && params.recalibrate_on_projection_change &&
      (sizeChanged || ortho != last_ortho_ || (!ortho && camera.fov_deg != last_fov_));
  last_width_ = camera.width;
  last_height_ = camera.height;
  last_fov_ = camera.fov_deg;
  last_ortho_ = ortho;
  if (!calibrated_ || projectionChanged) {
    st.flags |= kLodCalibrated;
    double target = 0.0;
    if (Error e = unit.calibrate(in, measure_, &policy_, &target)) return e;
    st.target = target = capResident(clampLambda(target, finest_));
    LodFilterInput fin;
    fin.ceiling = static_cast<double>(resident);
    fin.restart = true;
    fin.slew = !sizeChanged;
    const double out = filter_.step(target, fin, &st.flags);
    frames_since_step_ = 0;
    calibrated_ = true;
    policy_.frames_since_level_change = params.min_frames_per_level;
    return finish(out);
  }
  ++frames_since_step_;  // counted here, so that a frame failing below still counts for the dwell
  ++policy_.frames_since_level_change;

  // 4 (needed by 3). Maximum boundary from the previous frame's counters: this frame may not
  // draw a finer level than the previous frame's drawn level D (whose boxes the counts are
  // of): lambda stays below D (a transition at lambda in [D-1, D) draws D's boxes), but it may
  // still rise inside that range, and Eq. 5 may not rise past D - 1. (Holding lambda at the
  // previous frame's value instead made it lag up to a level behind its target, then jump.)
  const bool capped = previous != nullptr && params.max_voxels_per_pixel > 0.0 &&
                      previous->stats.pixels_covered > 0 &&
                      static_cast<double>(previous->stats.voxels_drawn) >=
                          params.max_voxels_per_pixel * static_cast<double>(previous->stats.pixels_covered);
  const std::uint32_t capLevel = capped ? std::min(previous->stats.drawn_level, finest_) : finest_;
  const double capLambda =
      capLevel >= finest_ ? static_cast<double>(finest_) : std::max(static_cast<double>(capLevel) - kBelowNext, 0.0);
  in.rise_limit = capLevel >= finest_ ? finest_ : (capLevel > 0 ? capLevel - 1 : 0);
  in.rise_limit = std::min(in.rise_limit, resident);
  in.previous = previous;

  // 3. The policy's target, clamped and capped.
  double target = filter_.lambda();
  if (Error e = unit.target(in, measure_, &policy_, &target)) return e;
  target = clampLambda(target, finest_);
  if (capped && target > capLambda) {
    target = capLambda;
    st.flags |= kLodVoxelCap;
  }
  st.target = target = capResident(target);

  // 5. Backlash, slew, dwell.
  LodFilterInput fin;
  fin.ceiling = static_cast<double>(resident);
  fin.frames = frames_since_step_;
  const double out = filter_.step(target, fin, &st.flags);
  frames_since_step_ = 0;
  return finish(out);
}

}  // namespace svo::runtime
