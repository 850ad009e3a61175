// LOD evaluation and calibration: the four policies, the fill-rate function, the boundary
// conditions, the depth/id buffer with its two minimum searches, and the anti-oscillation stage.
#include "svo/runtime/lod.h"

#include "lod_internal.h"

#include <glm/geometric.hpp>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>

namespace svo::runtime {

using lod_detail::clampLambda;
using lod_detail::kBelowNext;
using lod_detail::kPi;
using lod_detail::levelOf;

namespace {

// Fill-approx viewports larger than this many pixels are not ray cast (the node then covers
// far more than any sensible max_rate; its rectangle's area is reported, kLodSaturated).
constexpr std::uint64_t kMaxApproxPixels = 1u << 20;
// Rays the supersampled fill-approx count may cast (LodParams::approx_samples).
constexpr double kMaxApproxSamples = 65536.0;

template <class F>
void inArena(unsigned maxThreads, F&& f) {
  if (maxThreads == 1) {
    f();
    return;
  }
  tbb::task_arena arena(maxThreads == 0 ? tbb::task_arena::automatic : static_cast<int>(maxThreads));
  arena.execute(f);
}

// The camera in double precision, same basis and ray rule as cameraBasis().
struct View {
  glm::dvec3 eye, f, r, u;
  double tanY = 1.0, aspect = 1.0;
  double W = 1.0, H = 1.0;
};
View viewOf(const Camera& c) {
  View v;
  v.eye = c.eye;
  v.f = glm::normalize(c.target - c.eye);
  v.r = glm::normalize(glm::cross(v.f, c.up));
  v.u = glm::cross(v.r, v.f);
  v.tanY = std::tan(c.fov_deg * kPi / 360.0);
  v.W = static_cast<double>(c.width);
  v.H = static_cast<double>(c.height);
  v.aspect = v.W / v.H;
  return v;
}

// Projection of an axis-aligned box: view-axis depth range and, when entirely in front of the
// eye plane (z > zEps), the rectangle of the projected corners in pixel coordinates (pixel x's
// centre is at x).
struct BoxProjection {
  double zmin = 0.0, zmax = 0.0;
  bool inFront = false;   // every corner at z > zEps
  bool allBehind = false; // every corner at z <= 0
  double x0 = 0.0, x1 = 0.0, y0 = 0.0, y1 = 0.0;
};
BoxProjection projectBox(const View& v, const glm::dvec3& lo, const glm::dvec3& hi, double zEps) {
  BoxProjection p;
  p.zmin = std::numeric_limits<double>::infinity();
  p.zmax = -p.zmin;
  glm::dvec3 corners[8];
  for (int k = 0; k < 8; ++k) {
    corners[k] = glm::dvec3((k & 1) ? hi.x : lo.x, (k & 2) ? hi.y : lo.y, (k & 4) ? hi.z : lo.z);
    const double z = glm::dot(corners[k] - v.eye, v.f);
    p.zmin = std::min(p.zmin, z);
    p.zmax = std::max(p.zmax, z);
  }
  p.allBehind = p.zmax <= 0.0;
  p.inFront = p.zmin > zEps;
  if (!p.inFront) return p;
  p.x0 = p.y0 = std::numeric_limits<double>::infinity();
  p.x1 = p.y1 = -p.x0;
  for (const glm::dvec3& c : corners) {
    const glm::dvec3 d = c - v.eye;
    const double z = glm::dot(d, v.f);
    const double sx = glm::dot(d, v.r) / z, sy = glm::dot(d, v.u) / z;
    const double px = (sx / (v.tanY * v.aspect) + 1.0) * 0.5 * v.W - 0.5;
    const double py = (1.0 - sy / v.tanY) * 0.5 * v.H - 0.5;
    p.x0 = std::min(p.x0, px);
    p.x1 = std::max(p.x1, px);
    p.y0 = std::min(p.y0, py);
    p.y1 = std::max(p.y1, py);
  }
  return p;
}

// Integer pixel-centre range [a, b] inside [lo, hi] (empty when a > b).
void centreRange(double lo, double hi, double* a, double* b) {
  *a = std::ceil(lo);
  *b = std::floor(hi);
}

bool rayHitsBox(const glm::dvec3& o, const glm::dvec3& d, const glm::dvec3& lo, const glm::dvec3& hi) {
  double te = -std::numeric_limits<double>::infinity(), tx = std::numeric_limits<double>::infinity();
  for (int a = 0; a < 3; ++a) {
    if (std::fabs(d[a]) < 1e-300) {
      if (o[a] < lo[a] || o[a] > hi[a]) return false;
      continue;
    }
    const double inv = 1.0 / d[a];
    double t0 = (lo[a] - o[a]) * inv, t1 = (hi[a] - o[a]) * inv;
    if (t0 > t1) std::swap(t0, t1);
    te = std::max(te, t0);
    tx = std::min(tx, t1);
  }
  return te < tx && tx > 0.0;
}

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

std::string validateLodParams(const LodParams& p) {
  auto finite = [](double v) { return std::isfinite(v); };
  if (p.policy == LodPolicy::Distance) {
    if (!finite(p.distance.levels)) return "distance levels (N) must be finite";
    if (!finite(p.distance.spacing)) return "distance spacing (x) must be finite";
  }
  if (!finite(p.pixel_target) || !(p.pixel_target > 0.0)) return "pixel target must be a finite number > 0";
  const FillRateParams& f = p.fill;
  if (!finite(f.min_rate) || !(f.min_rate > 0.0)) return "fill min-rate must be a finite number > 0";
  if (!finite(f.max_rate) || !(f.max_rate >= 4.0 * f.min_rate))
    return "fill max-rate must be finite and at least 4 x min-rate (else a level rise is undone at once)";
  if (!finite(f.x) || f.x < 0.0) return "fill x must be a finite number >= 0";
  if (!finite(p.hysteresis_up) || p.hysteresis_up > 1.0 || !finite(p.hysteresis_down) || p.hysteresis_down > 1.0)
    return "hysteresis must be finite and at most 1 level (negative: automatic)";
  if (!finite(p.max_voxels_per_pixel)) return "max voxels per pixel must be finite";
  if (p.reduction_stop_pixels < 1) return "reduction stop size must be at least 1 pixel";
  if (p.approx_samples < 1 || p.approx_samples > 16) return "fill-approx samples must be 1 to 16 per pixel axis";
  if (!finite(p.max_lambda_step) || p.max_lambda_step < 0.0)
    return "max lambda step must be a finite number >= 0 (0: no slew limit)";
  return {};
}

// ---- Depth/id buffer ------------------------------------------------------------------------
std::string packDepthIds(const Frame& frame, float nearDepth, float farDepth, DepthIdBuffer* out) {
  const std::size_t n = static_cast<std::size_t>(frame.width) * frame.height;
  if (frame.depth.size() != n || frame.ids.size() != n)
    return "frame has no depth or id buffer of its size (render with want_depth and want_ids)";
  if (!std::isfinite(nearDepth) || !std::isfinite(farDepth) || !(farDepth > nearDepth))
    return "depth range must be finite with near < far";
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
std::string controllerParamsError(const LodParams& p, const Renderer* renderer) {
  if (std::string e = validateLodParams(p); !e.empty()) return e;
  if (p.policy == LodPolicy::FillAccurate && renderer == nullptr && !p.reuse_previous_frame)
    return "fill-accurate needs a renderer for its depth/id pass (or reuse_previous_frame)";
  return {};
}
}  // namespace

LodController::LodController(const SvoObject& object, const LodParams& params, Renderer* renderer)
    : object_(&object), params_(params), renderer_(renderer) {
  if (object.empty()) {
    error_ = "no object is open";
    return;
  }
  finest_ = object.finestLevel();
  filter_ = LodFilter(finest_, LodFilterParams::of(params));
  parents_.resize(object.levelCount());
  parents_built_.assign(object.levelCount(), false);
  error_ = controllerParamsError(params, renderer);
}

Error LodController::setParams(const LodParams& params) {
  if (object_ == nullptr || object_->empty()) return Error::make(ErrorCode::InvalidArgument, "no object is open");
  if (std::string e = controllerParamsError(params, renderer_); !e.empty())
    return Error::make(ErrorCode::InvalidArgument, std::move(e));
  const bool wasFill = fillPolicy(params_);
  params_ = params;
  filter_.setParams(LodFilterParams::of(params_));
  error_.clear();
  // Eq. 5's level of a fill policy starts from the level being drawn when the policy becomes
  // one (the other policies keep level_ = floor(lambda) already).
  if (!wasFill && fillPolicy(params_)) level_ = levelOf(filter_.lambda(), finest_);
  return Error::none();
}

void LodController::reset() {
  calibrated_ = false;
  level_ = 0;
  filter_.reset();
  frames_since_step_ = 0;
  frames_since_fill_change_ = 0;
}

const std::vector<std::uint32_t>* LodController::parents(std::uint32_t level) {
  if (level < 1 || level > finest_) return nullptr;
  std::vector<std::uint32_t>& p = parents_[level];
  if (!parents_built_[level]) {
    const format::LevelView& up = object_->level(level - 1);
    const std::uint64_t count = object_->level(level).node_count;
    p.clear();
    p.reserve(static_cast<std::size_t>(count));
    for (std::uint64_t i = 0; i < up.node_count; ++i) {
      const int k = __builtin_popcount(up.mask(i));
      for (int c = 0; c < k && p.size() < count; ++c) p.push_back(static_cast<std::uint32_t>(i));
    }
    parents_built_[level] = true;
    if (p.size() != count) {
      // Masks disagree with the level's node count (the quick validation does not check it):
      // the table cannot be trusted, and reuse / ParentQuarter report degenerate input.
      p.clear();
    }
  }
  return p.empty() ? nullptr : &p;
}

bool LodController::ancestor(std::uint32_t id, std::uint32_t level, std::uint64_t* index) {
  if (id == 0) return false;
  std::uint32_t l = format::nodeIdLevel(id);
  std::uint64_t i = format::nodeIdIndex(id);
  if (l > finest_ || l < level || i >= object_->level(l).node_count) return false;
  while (l > level) {
    const std::vector<std::uint32_t>* p = parents(l);
    if (!p) return false;
    i = (*p)[static_cast<std::size_t>(i)];
    --l;
  }
  *index = i;
  return true;
}

std::uint64_t LodController::objectPixels(const Camera& camera) const {
  const View v = viewOf(camera);
  const Bounds b = object_->bounds();
  const BoxProjection p = projectBox(v, glm::dvec3(b.min), glm::dvec3(b.max), 0.0);
  if (p.allBehind) return 0;
  if (!p.inFront) return static_cast<std::uint64_t>(camera.width) * camera.height;
  double ax, bx, ay, by;
  centreRange(std::max(p.x0, 0.0), std::min(p.x1, v.W - 1.0), &ax, &bx);
  centreRange(std::max(p.y0, 0.0), std::min(p.y1, v.H - 1.0), &ay, &by);
  if (ax > bx || ay > by) return 0;
  return static_cast<std::uint64_t>(bx - ax + 1.0) * static_cast<std::uint64_t>(by - ay + 1.0);
}

void LodController::boundsDepthRange(const Camera& camera, float* nearDepth, float* farDepth) const {
  const View v = viewOf(camera);
  const Bounds b = object_->bounds();
  const BoxProjection p = projectBox(v, glm::dvec3(b.min), glm::dvec3(b.max), 0.0);
  double n = std::max(p.zmin, 0.0), f = std::max(p.zmax, 0.0);
  // A voxel-size margin: box faces of coarse levels stick out of the mesh bounds.
  const double margin = object_->cellSize(0);
  n = std::max(n - margin, 0.0);
  f = f + margin;
  *nearDepth = static_cast<float>(n);
  *farDepth = static_cast<float>(f);
  if (!(*farDepth > *nearDepth)) *farDepth = std::nextafter(*nearDepth, std::numeric_limits<float>::infinity());
}

double LodController::distanceLambda(const Camera& camera) const {
  const Bounds b = object_->bounds();
  const double dist = glm::length(camera.eye - glm::dvec3(b.center()));
  const double S = object_->cellSize(0);
  if (params_.distance.form == DistanceForm::Linear) {
    const double N = params_.distance.levels < 0.0 ? static_cast<double>(finest_) : params_.distance.levels;
    const double x = params_.distance.spacing > 0.0 ? params_.distance.spacing : S;
    const double l = std::min(std::max(N - dist / x, 0.0), N);  // Eq. 2
    return clampLambda(l, finest_);
  }
  const double tanY = std::tan(camera.fov_deg * kPi / 360.0);
  const double d = std::max(dist, 1e-9 * S);
  return clampLambda(std::log2(S * camera.height / (2.0 * d * tanY * params_.pixel_target)), finest_);
}

double LodController::screenErrorLambda(const Camera& camera) const {
  const View v = viewOf(camera);
  const Bounds b = object_->bounds();
  const BoxProjection p = projectBox(v, glm::dvec3(b.min), glm::dvec3(b.max), 0.0);
  const double S = object_->cellSize(0);
  const double zFloor = 1e-9 * S;
  const double z = std::max(p.zmin, zFloor);  // inside or crossing the eye plane: finest
  return clampLambda(std::log2(S * v.H / (2.0 * z * v.tanY * params_.pixel_target)), finest_);
}

bool LodController::approxFillRate(const Camera& camera, std::uint32_t level, double* fill, bool* saturated) const {
  if (saturated) *saturated = false;
  const View v = viewOf(camera);
  const double h = object_->cellSize(std::min(level, finest_));
  const glm::dvec3 c(object_->bounds().center());
  const glm::dvec3 lo = c - 0.5 * h, hi = c + 0.5 * h;
  const BoxProjection p = projectBox(v, lo, hi, 1e-6 * h);
  if (p.allBehind) return false;  // degenerate: the node is behind the eye
  if (!p.inFront) {
    // The node reaches the eye plane: it covers at least the whole image.
    if (saturated) *saturated = true;
    *fill = std::max(v.W * v.H, static_cast<double>(kMaxApproxPixels));
    return true;
  }
  double ax, bx, ay, by;
  centreRange(p.x0, p.x1, &ax, &bx);
  centreRange(p.y0, p.y1, &ay, &by);
  const double centreArea = ax > bx || ay > by ? 0.0 : (bx - ax + 1.0) * (by - ay + 1.0);
  if (centreArea > static_cast<double>(kMaxApproxPixels)) {
    if (saturated) *saturated = true;
    *fill = centreArea;
    return true;
  }
  // k x k samples per pixel, offsets in [0, 1) from the pixel's corner at x - 0.5 in the
  // coordinates where pixel x's centre is at x (k = 1: the centre itself). With k > 1 the
  // viewport is every pixel the projection touches; k shrinks so that at most
  // kMaxApproxSamples rays are cast.
  std::uint32_t k = std::max<std::uint32_t>(1, params_.approx_samples);
  const double tx0 = std::ceil(p.x0 - 0.5), tx1 = std::floor(p.x1 + 0.5);
  const double ty0 = std::ceil(p.y0 - 0.5), ty1 = std::floor(p.y1 + 0.5);
  const double touched = tx0 > tx1 || ty0 > ty1 ? 0.0 : (tx1 - tx0 + 1.0) * (ty1 - ty0 + 1.0);
  while (k > 1 && touched * k * k > static_cast<double>(kMaxApproxSamples)) --k;
  if (k > 1) {
    ax = tx0;
    bx = tx1;
    ay = ty0;
    by = ty1;
  }
  if (ax > bx || ay > by) {
    *fill = 0.0;
    return true;
  }
  // The off-screen viewport: sample points of the camera's pixel grid, possibly outside the
  // image, each ray cast against the one box.
  std::uint64_t count = 0;
  const double kx = 2.0 / v.W * v.tanY * v.aspect, ky = 2.0 / v.H * v.tanY;
  const double kd = static_cast<double>(k);
  for (double y = ay; y <= by; y += 1.0) {
    for (double x = ax; x <= bx; x += 1.0) {
      for (std::uint32_t j = 0; j < k; ++j) {
        for (std::uint32_t i = 0; i < k; ++i) {
          // A sheared k x k grid: the k^2 samples of a pixel have k^2 distinct x and y
          // offsets, so an edge sweeping across the pixel meets them one at a time (a square
          // grid meets a whole column at once, and the symmetric edges of a centred node both
          // at the same time).
          const double ox = (static_cast<double>(i) + (static_cast<double>(j) + 0.5) / kd) / kd;
          const double oy = (static_cast<double>(j) + (static_cast<double>(i) + 0.5) / kd) / kd;
          const double sx = (x + ox) * kx - v.tanY * v.aspect;
          const double sy = (1.0 - (y + oy) * ky / v.tanY) * v.tanY;
          const glm::dvec3 d = v.f + sx * v.r + sy * v.u;
          if (rayHitsBox(v.eye, d, lo, hi)) ++count;
        }
      }
    }
  }
  *fill = static_cast<double>(count) / (kd * kd);
  return true;
}

std::string LodController::depthIdPass(const Camera& camera, std::uint32_t level, DepthIdBuffer* out) {
  if (!renderer_) return "fill-accurate needs a renderer for its depth/id pass";
  RenderOptions o;
  o.lambda = static_cast<double>(std::min(level, finest_));
  o.transition = Transition::Discrete;
  o.rounding = Rounding::Floor;
  o.want_depth = true;
  o.want_ids = true;
  o.count_voxels = false;
  o.max_threads = params_.max_threads;
  if (std::string e = renderer_->render(*object_, camera, o, &pass_frame_); !e.empty())
    return std::string(renderer_->name()) + " renderer: " + e;
  float n, f;
  boundsDepthRange(camera, &n, &f);
  return packDepthIds(pass_frame_, n, f, out);
}

bool LodController::accurateFillRate(const DepthIdBuffer& b, std::uint32_t level, double* fill,
                                     std::uint32_t* patternId, std::uint32_t* reductionPasses,
                                     std::uint32_t maxIdLevel) {
  level = std::min(level, finest_);
  maxIdLevel = std::max(std::min(maxIdLevel, finest_), level);
  if (reductionPasses) *reductionPasses = 0;
  const MinDepthPixel m = params_.use_reduction
                              ? minDepthReduction(b, params_.reduction_stop_pixels, params_.max_threads, reductionPasses)
                              : minDepthAtomic(b, params_.max_threads);
  if (!m.found) return false;
  if (format::nodeIdLevel(m.id) > maxIdLevel) return false;
  std::uint64_t pattern = 0;
  if (!ancestor(m.id, level, &pattern)) return false;
  const bool quarter = params_.estimator == FillEstimator::ParentQuarter && level >= 1;
  const std::uint32_t countLevel = quarter ? level - 1 : level;
  std::uint64_t target = pattern;
  if (quarter) {
    const std::vector<std::uint32_t>* p = parents(level);
    if (!p) return false;
    target = (*p)[static_cast<std::size_t>(pattern)];
  }
  // Make sure every table the count needs exists before the parallel loop (parents() builds
  // lazily and is not thread-safe).
  for (std::uint32_t l = countLevel + 1; l <= maxIdLevel; ++l)
    if (!parents(l)) return false;
  const std::uint32_t targetId = format::nodeId(countLevel, target);
  const std::size_t n = static_cast<std::size_t>(b.width) * b.height;
  const std::uint32_t* rg = b.rg.data();
  std::uint64_t count = 0;
  inArena(params_.max_threads, [&] {
    count = tbb::parallel_reduce(
        tbb::blocked_range<std::size_t>(0, n, 4096), std::uint64_t{0},
        [&](const tbb::blocked_range<std::size_t>& r, std::uint64_t acc) {
          std::uint32_t lastId = 0;
          bool lastMatch = false;
          for (std::size_t p = r.begin(); p != r.end(); ++p) {
            const std::uint32_t id = rg[2 * p + 1];
            if (id == 0) continue;
            if (id != lastId) {
              lastId = id;
              if (id == targetId) {
                lastMatch = true;
              } else {
                std::uint32_t l = format::nodeIdLevel(id);
                std::uint64_t i = format::nodeIdIndex(id);
                lastMatch = false;
                if (l <= maxIdLevel && l > countLevel && i < object_->level(l).node_count) {
                  while (l > countLevel) {
                    i = parents_[l][static_cast<std::size_t>(i)];
                    --l;
                  }
                  lastMatch = i == target;
                }
              }
            }
            if (lastMatch) ++acc;
          }
          return acc;
        },
        [](std::uint64_t a, std::uint64_t c) { return a + c; });
  });
  *fill = quarter ? static_cast<double>(count) / 4.0 : static_cast<double>(count);
  *patternId = format::nodeId(level, pattern);
  return true;
}

LodController::Measure LodController::measureFill(const Camera& camera, std::uint32_t level, const Frame* reuse,
                                                  LodStats* st, std::string* err) {
  Measure m;
  if (params_.policy == LodPolicy::FillApprox) {
    bool sat = false;
    m.ok = approxFillRate(camera, level, &m.fill, &sat);
    if (sat) st->flags |= kLodSaturated;
    return m;
  }
  const bool reusable = params_.reuse_previous_frame && reuse != nullptr && reuse->width == camera.width &&
                        reuse->height == camera.height &&
                        std::min(reuse->stats.level, reuse->stats.drawn_level) >= level;
  if (reusable) {
    float n, f;
    boundsDepthRange(camera, &n, &f);
    if (packDepthIds(*reuse, n, f, &buffer_).empty()) {
      st->flags |= kLodReusedFrame;
      std::uint32_t rp = 0;
      m.ok = accurateFillRate(buffer_, level, &m.fill, &m.pattern, &rp,
                              std::max(reuse->stats.level, reuse->stats.drawn_level));
      st->reduction_passes += rp;
      return m;
    }
  }
  if (fill_source_) return measureFillSource(camera, level, st, err);
  if (!renderer_) {
    // Reuse-only controller and a frame that cannot serve this level: no measurement.
    m.unavailable = true;
    return m;
  }
  if (std::string e = depthIdPass(camera, level, &buffer_); !e.empty()) {
    *err = e;
    return m;
  }
  st->flags |= kLodSeparatePass;
  ++st->passes;
  std::uint32_t rp = 0;
  m.ok = accurateFillRate(buffer_, level, &m.fill, &m.pattern, &rp, level);
  st->reduction_passes += rp;
  return m;
}

// accurateFillRate's result from a FillSource: the nearest pixel's node must be of `level` (the
// pass draws that level); ParentQuarter counts the ids of its parent's children, which are
// consecutive in the level (children are stored parent by parent).
LodController::Measure LodController::measureFillSource(const Camera& camera, std::uint32_t level, LodStats* st,
                                                        std::string* err) {
  Measure m;
  level = std::min(level, finest_);
  float n, f;
  boundsDepthRange(camera, &n, &f);
  FillSample s;
  if (std::string e = fill_source_->nearest(camera, level, n, f, params_.use_reduction, params_.reduction_stop_pixels,
                                            &s);
      !e.empty()) {
    *err = e;
    return m;
  }
  st->flags |= kLodSeparatePass;
  ++st->passes;
  st->reduction_passes += s.reduction_passes;
  if (!s.found || format::nodeIdLevel(s.id) != level) return m;
  const std::uint64_t pattern = format::nodeIdIndex(s.id);
  if (pattern >= object_->level(level).node_count) return m;
  std::uint64_t lo = pattern, hi = pattern;
  const bool quarter = params_.estimator == FillEstimator::ParentQuarter && level >= 1;
  if (quarter) {
    const std::vector<std::uint32_t>* p = parents(level);
    if (!p || pattern >= p->size()) return m;
    const std::uint32_t parent = (*p)[static_cast<std::size_t>(pattern)];
    while (lo > 0 && (*p)[static_cast<std::size_t>(lo - 1)] == parent) --lo;
    while (hi + 1 < p->size() && (*p)[static_cast<std::size_t>(hi + 1)] == parent) ++hi;
  }
  std::uint64_t count = 0;
  if (std::string e = fill_source_->countIds(format::nodeId(level, lo), format::nodeId(level, hi), &count); !e.empty()) {
    *err = e;
    return m;
  }
  m.ok = true;
  m.fill = quarter ? static_cast<double>(count) / 4.0 : static_cast<double>(count);
  m.pattern = format::nodeId(level, pattern);
  return m;
}

double LodController::fallbackTarget(const Camera& camera) const {
  if (params_.fallback == LodFallback::Hold && calibrated_) return filter_.lambda();
  return screenErrorLambda(camera);
}

std::string LodController::calibrate(const Camera& camera, LodStats* st, double* target) {
  st->flags |= kLodCalibrated;
  switch (params_.policy) {
    case LodPolicy::Distance:
      *target = distanceLambda(camera);
      level_ = levelOf(*target, finest_);
      return {};
    case LodPolicy::ScreenError:
      *target = screenErrorLambda(camera);
      level_ = levelOf(*target, finest_);
      return {};
    case LodPolicy::FillApprox:
    case LodPolicy::FillAccurate:
      break;
  }
  // Section 6: the pattern node of every level and its fill rate; fill rates shrink about 4x
  // per level, so the scan stops at the first level below min_rate.
  std::uint32_t best = 0;
  double bestFill = -1.0;
  std::uint32_t bestPattern = 0;
  for (std::uint32_t l = 0; l <= finest_; ++l) {
    std::string err;
    const Measure m = measureFill(camera, l, nullptr, st, &err);
    if (!err.empty()) return err;
    if (m.unavailable) return "fill-accurate calibration needs a renderer for its depth/id passes";
    if (!m.ok) {
      // No node of this level on screen (or the approximate node crosses the eye plane): the
      // coarser levels seen so far are only boxes reaching into an empty view. Degenerate.
      st->flags |= kLodFallback;
      *target = screenErrorLambda(camera);
      level_ = levelOf(*target, finest_);
      return {};
    }
    if (l == 0 || m.fill >= params_.fill.min_rate) {
      best = l;
      bestFill = m.fill;
      bestPattern = m.pattern;
    }
    if (m.fill < params_.fill.min_rate) break;
  }
  level_ = best;
  st->fill_rate = bestFill;
  st->pattern_node = bestPattern;
  const double y = fillRateWeight(params_.fill, bestFill, best, finest_);
  st->weight = y;
  *target = best >= finest_ ? static_cast<double>(finest_) : static_cast<double>(best) + std::min(y, 1.0 - kBelowNext);
  return {};
}

std::string LodController::evaluate(const Camera& camera, const Frame* previous, double* lambda, LodStats* stats) {
  const auto start = std::chrono::steady_clock::now();
  if (!error_.empty()) return error_;
  if (std::string e = validateCamera(camera); !e.empty()) return e;
  // The policies' projections are those of the symmetric pinhole; a sub-pixel shift (a TAA
  // jitter put into the matrix) changes no measurement noticeably, more would.
  if (camera.projection != Projection::Perspective)
    return "LOD evaluation needs a perspective camera (set lambda yourself for orthographic views)";
  if (std::fabs(camera.shift_x) > 1.0 || std::fabs(camera.shift_y) > 1.0)
    return "LOD evaluation needs a centred projection (shift of at most one pixel)";
  LodStats st;
  st.policy = params_.policy;
  st.object_pixels = objectPixels(camera);
  auto finish = [&](double out) {
    *lambda = out;
    st.lambda = out;
    st.level = level_;
    st.eval_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
    if (stats) *stats = st;
    return std::string();
  };

  // 1. Minimum boundary.
  if (st.object_pixels <= params_.min_object_pixels) {
    st.flags |= kLodBelowMinPixels;
    reset();
    return finish(0.0);
  }

  // 2. Calibration.
  const bool sizeChanged = camera.width != last_width_ || camera.height != last_height_;
  const bool projectionChanged = calibrated_ && params_.recalibrate_on_projection_change &&
                                 (sizeChanged || camera.fov_deg != last_fov_);
  last_width_ = camera.width;
  last_height_ = camera.height;
  last_fov_ = camera.fov_deg;
  if (!calibrated_ || projectionChanged) {
    double target = 0.0;
    if (std::string e = calibrate(camera, &st, &target); !e.empty()) return e;
    target = clampLambda(target, finest_);
    st.target = target;
    // A recalibration for a new fov in the same image (a zoom, or a cut) happens while the
    // object is on screen: lambda ramps from the value being drawn like any other frame. The
    // first frame, the first after a minimum-boundary frame and a new image size have nothing
    // on screen at this size to pop from: they take the calibrated value at once. A
    // calibrated level may be left at once (the dwell guards against flicker between
    // evaluated levels, and a first frame has no history to flicker against).
    LodFilterInput fin;
    fin.restart = true;
    fin.slew = calibrated_ && !sizeChanged;
    const double out = filter_.step(target, fin, &st.flags);
    frames_since_step_ = 0;
    calibrated_ = true;
    if (!fillPolicy(params_)) level_ = filter_.level();
    frames_since_fill_change_ = params_.min_frames_per_level;
    return finish(out);
  }
  ++frames_since_step_;  // counted here, so that a frame failing below still counts for the dwell
  ++frames_since_fill_change_;
  const std::uint64_t dwell = params_.min_frames_per_level;

  // 4 (needed by 3). Maximum boundary from the previous frame's counters.
  // Capped: this frame may not draw a finer level than the previous frame's drawn level D
  // (whose boxes the counts are of): lambda stays below D (a transition at lambda in
  // [D-1, D) draws D's boxes), but it may still rise inside that range. (Holding lambda at the
  // previous frame's value instead made it lag up to a level behind its target, then jump.)
  const bool capped = previous != nullptr && params_.max_voxels_per_pixel > 0.0 &&
                      previous->stats.pixels_covered > 0 &&
                      static_cast<double>(previous->stats.voxels_drawn) >=
                          params_.max_voxels_per_pixel * static_cast<double>(previous->stats.pixels_covered);
  const std::uint32_t capLevel = capped ? std::min(previous->stats.drawn_level, finest_) : finest_;
  // The highest lambda and the highest Eq. 5 level (lambda = L + y draws L + 1) the cap allows.
  const double capLambda =
      capLevel >= finest_ ? static_cast<double>(finest_) : std::max(static_cast<double>(capLevel) - kBelowNext, 0.0);
  const std::uint32_t riseLimit = capLevel >= finest_ ? finest_ : (capLevel > 0 ? capLevel - 1 : 0);

  // 3. The policy's target.
  double target = filter_.lambda();
  switch (params_.policy) {
    case LodPolicy::Distance: target = distanceLambda(camera); break;
    case LodPolicy::ScreenError: target = screenErrorLambda(camera); break;
    case LodPolicy::FillApprox:
    case LodPolicy::FillAccurate: {
      std::string err;
      Measure m = measureFill(camera, level_, previous, &st, &err);
      if (!err.empty()) return err;
      if (!m.ok) {
        st.flags |= kLodFallback;
        target = fallbackTarget(camera);
        break;
      }
      const FillRateParams& fp = params_.fill;
      const bool mayChange = frames_since_fill_change_ >= dwell;
      double y = fillRateWeight(fp, m.fill, level_, finest_);
      // Eq. 5. A change is repeated within the frame while the newly measured level still
      // asks for it (a fast dolly or a cut), so the dwell limits how often the level changes,
      // not how far.
      if (m.fill < fp.min_rate && level_ > 0) {
        if (mayChange) {  // decrease
          frames_since_fill_change_ = 0;
          st.flags |= kLodLevelDown;
          while (m.fill < fp.min_rate && level_ > 0) {
            const double before = m.fill;
            --level_;
            m = measureFill(camera, level_, previous, &st, &err);
            if (!err.empty()) return err;
            if (!m.ok) {
              m.fill = 4.0 * before;  // a parent covers about 4 children's pixels
              break;
            }
          }
          y = fillRateWeight(fp, m.fill, level_, finest_);
        } else {
          st.flags |= kLodDwellHeld;
          y = 0.0;
        }
      } else if (y >= 1.0 && level_ < finest_) {
        if (mayChange && level_ < riseLimit) {  // increase
          frames_since_fill_change_ = 0;
          st.flags |= kLodLevelUp;
          const std::uint32_t riseFrom = level_;
          bool degenerate = false;
          while (y >= 1.0 && level_ < riseLimit) {
            const Measure coarser = m;
            ++level_;
            m = measureFill(camera, level_, previous, &st, &err);
            if (!err.empty()) return err;
            if (!m.ok) {
              // Nothing of the finer level on screen: this step is undone; if it was the
              // first, the frame is degenerate (the coarser node was a box reaching into an
              // empty view).
              --level_;
              m = coarser;
              degenerate = level_ == riseFrom;
              break;
            }
            y = fillRateWeight(fp, m.fill, level_, finest_);
          }
          if (degenerate) {
            st.flags = (st.flags & ~static_cast<std::uint32_t>(kLodLevelUp)) | kLodFallback;
            st.fill_rate = m.fill;
            target = fallbackTarget(camera);
            break;
          }
        } else {
          st.flags |= level_ >= riseLimit ? kLodVoxelCap : kLodDwellHeld;
        }
      }
      st.fill_rate = m.fill;
      st.pattern_node = m.pattern;
      st.weight = y;
      target = level_ >= finest_ ? static_cast<double>(finest_)
                                 : static_cast<double>(level_) + std::min(y, 1.0 - kBelowNext);
      break;
    }
  }
  target = clampLambda(target, finest_);
  if (capped && target > capLambda) {
    target = capLambda;
    st.flags |= kLodVoxelCap;
  }
  st.target = target;

  // 5. Backlash, slew, dwell.
  LodFilterInput fin;
  fin.frames = frames_since_step_;
  const double out = filter_.step(target, fin, &st.flags);
  frames_since_step_ = 0;
  if (!fillPolicy(params_)) level_ = levelOf(out, finest_);  // fill policies: Eq. 5's own L
  return finish(out);
}

}  // namespace svo::runtime
