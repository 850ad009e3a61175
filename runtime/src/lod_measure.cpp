// LodMeasure (lod.h): what the policies measure for a camera in the object's space: the bounds'
// projection, the distance and screen-error lambdas, fill-approx's off-screen viewport and
// fill-accurate's depth/id pass with its pattern node and fill rate.
#include "lod_internal.h"
#include "svo/runtime/lod.h"

#include <glm/geometric.hpp>
#include <tbb/blocked_range.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <cmath>
#include <limits>

namespace svo::runtime {

using lod_detail::clampLambda;
using lod_detail::inArena;
using lod_detail::kPi;

namespace {

// Fill-approx viewports larger than this many pixels are not ray cast (the node then covers
// far more than any sensible max_rate; its rectangle's area is reported, kLodSaturated).
constexpr std::uint64_t kMaxApproxPixels = 1u << 20;
// Rays the supersampled fill-approx count may cast (LodParams::approx_samples).
constexpr double kMaxApproxSamples = 65536.0;

// The camera in double precision, same basis and ray rule as cameraBasis(). Orthographic:
// tanY is half the image height in world units (as in CameraBasis), rays are parallel to f and
// start on the eye plane, and a point's view-plane coordinates are not divided by its depth.
struct View {
  glm::dvec3 eye, f, r, u;
  double tanY = 1.0, aspect = 1.0;
  double W = 1.0, H = 1.0;
  bool ortho = false;
};
View viewOf(const Camera& c) {
  View v;
  v.eye = c.eye;
  v.f = glm::normalize(c.target - c.eye);
  v.r = glm::normalize(glm::cross(v.f, c.up));
  v.u = glm::cross(v.r, v.f);
  v.ortho = c.projection == Projection::Orthographic;
  v.tanY = v.ortho ? 0.5 * c.ortho_height : std::tan(c.fov_deg * kPi / 360.0);
  v.W = static_cast<double>(c.width);
  v.H = static_cast<double>(c.height);
  v.aspect = v.W / v.H;
  return v;
}

// Projection of an axis-aligned box: view-axis depth range and, when entirely in front of the
// eye plane (z > zEps; orthographic: not entirely behind it, the projection being finite
// everywhere), the rectangle of the projected corners in pixel coordinates (pixel x's centre is
// at x).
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
  p.inFront = v.ortho ? !p.allBehind : p.zmin > zEps;
  if (!p.inFront) return p;
  p.x0 = p.y0 = std::numeric_limits<double>::infinity();
  p.x1 = p.y1 = -p.x0;
  for (const glm::dvec3& c : corners) {
    const glm::dvec3 d = c - v.eye;
    const double z = v.ortho ? 1.0 : glm::dot(d, v.f);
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

}  // namespace

LodMeasure::LodMeasure(const SvoObject& object, const LodParams& params, Renderer* renderer)
    : object_(&object), params_(params), renderer_(renderer) {
  if (object.empty()) return;
  finest_ = object.fileFinestLevel();  // a streamed object's levels above the resident ones are not read
  parents_.resize(object.fileLevelCount());
  parents_built_.assign(object.fileLevelCount(), false);
}

const std::vector<std::uint32_t>* LodMeasure::parents(std::uint32_t level) {
  if (level < 1 || level > finest_ || level > object_->finestLevel()) return nullptr;  // not resident: not cached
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

bool LodMeasure::ancestor(std::uint32_t id, std::uint32_t level, std::uint64_t* index) {
  if (id == 0) return false;
  const format::NodeIds& ids = object_->nodeIds();
  std::uint32_t l = ids.level(id);
  std::uint64_t i = ids.index(id);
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

std::uint64_t LodMeasure::objectPixels(const Camera& camera) const {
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

void LodMeasure::boundsDepthRange(const Camera& camera, float* nearDepth, float* farDepth) const {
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

double LodMeasure::distanceLambda(const Camera& camera) const {
  const Bounds b = object_->bounds();
  const double dist = glm::length(camera.eye - glm::dvec3(b.center()));
  const double S = object_->cellSize(0);
  if (params_.distance.form == DistanceForm::Linear) {
    const double N = params_.distance.levels < 0.0 ? static_cast<double>(finest_) : params_.distance.levels;
    const double x = params_.distance.spacing > 0.0 ? params_.distance.spacing : S;
    const double l = std::min(std::max(N - dist / x, 0.0), N);  // Eq. 2
    return clampLambda(l, finest_);
  }
  // Orthographic: one pixel is ortho_height / H world units at every distance, so the
  // logarithmic form is the screen-error lambda.
  if (camera.projection == Projection::Orthographic) return screenErrorLambda(camera);
  const double tanY = std::tan(camera.fov_deg * kPi / 360.0);
  const double d = std::max(dist, 1e-9 * S);
  return clampLambda(std::log2(S * camera.height / (2.0 * d * tanY * params_.pixel_target)), finest_);
}

double LodMeasure::screenErrorLambda(const Camera& camera) const {
  const View v = viewOf(camera);
  const Bounds b = object_->bounds();
  const BoxProjection p = projectBox(v, glm::dvec3(b.min), glm::dvec3(b.max), 0.0);
  const double S = object_->cellSize(0);
  // Orthographic: the root cell spans S * H / ortho_height pixels wherever it is.
  if (v.ortho) return clampLambda(std::log2(S * v.H / (2.0 * v.tanY * params_.pixel_target)), finest_);
  const double zFloor = 1e-9 * S;
  const double z = std::max(p.zmin, zFloor);  // inside or crossing the eye plane: finest
  return clampLambda(std::log2(S * v.H / (2.0 * z * v.tanY * params_.pixel_target)), finest_);
}

bool LodMeasure::approxFillRate(const Camera& camera, std::uint32_t level, double* fill, bool* saturated) const {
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
          const bool hit = v.ortho ? rayHitsBox(v.eye + sx * v.r + sy * v.u, v.f, lo, hi)
                                   : rayHitsBox(v.eye, v.f + sx * v.r + sy * v.u, lo, hi);
          if (hit) ++count;
        }
      }
    }
  }
  *fill = static_cast<double>(count) / (kd * kd);
  return true;
}

Error LodMeasure::depthIdPass(const Camera& camera, std::uint32_t level, DepthIdBuffer* out) {
  if (!renderer_)
    return Error::make(ErrorCode::InvalidArgument, "fill-accurate needs a renderer for its depth/id pass");
  RenderOptions o;
  o.lambda = static_cast<double>(std::min(level, finest_));
  o.transition = Transition::Discrete;
  o.rounding = Rounding::Floor;
  o.want_depth = true;
  o.want_ids = true;
  o.count_voxels = false;
  o.max_threads = params_.max_threads;
  if (Error e = renderer_->render(*object_, camera, o, &pass_frame_)) {
    e.message = std::string(renderer_->name()) + " renderer: " + e.message;  // the renderer's code
    return e;
  }
  float n, f;
  boundsDepthRange(camera, &n, &f);
  return packDepthIds(pass_frame_, n, f, out);
}

bool LodMeasure::accurateFillRate(const DepthIdBuffer& b, std::uint32_t level, double* fill,
                                     std::uint32_t* patternId, std::uint32_t* reductionPasses,
                                     std::uint32_t maxIdLevel) {
  level = std::min(level, finest_);
  maxIdLevel = std::max(std::min(maxIdLevel, finest_), level);
  if (reductionPasses) *reductionPasses = 0;
  const MinDepthPixel m = params_.use_reduction
                              ? minDepthReduction(b, params_.reduction_stop_pixels, params_.max_threads, reductionPasses)
                              : minDepthAtomic(b, params_.max_threads);
  if (!m.found) return false;
  const format::NodeIds& ids = object_->nodeIds();
  if (ids.level(m.id) > maxIdLevel) return false;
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
  const std::uint32_t targetId = ids.id(countLevel, target);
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
                std::uint32_t l = ids.level(id);
                std::uint64_t i = ids.index(id);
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
  *patternId = ids.id(level, pattern);
  return true;
}

LodMeasure::Fill LodMeasure::measureFill(const Camera& camera, std::uint32_t level, const Frame* reuse, LodStats* st,
                                         Error* err) {
  Fill m;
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
    if (packDepthIds(*reuse, n, f, &buffer_).ok()) {
      st->flags |= kLodReusedFrame;
      std::uint32_t rp = 0;
      m.ok = accurateFillRate(buffer_, level, &m.fill, &m.pattern, &rp,
                              std::max(reuse->stats.level, reuse->stats.drawn_level));
      st->reduction_passes += rp;
      return m;
    }
  }
  if (fill_source_) return fillFromSource(camera, level, st, err);
  if (!renderer_) {
    // Reuse-only controller and a frame that cannot serve this level: no measurement.
    m.unavailable = true;
    return m;
  }
  if (Error e = depthIdPass(camera, level, &buffer_)) {
    *err = std::move(e);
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
LodMeasure::Fill LodMeasure::fillFromSource(const Camera& camera, std::uint32_t level, LodStats* st, Error* err) {
  Fill m;
  level = std::min(level, finest_);
  float n, f;
  boundsDepthRange(camera, &n, &f);
  FillSample s;
  if (Error e = fill_source_->nearest(camera, level, n, f, params_.use_reduction, params_.reduction_stop_pixels, &s)) {
    *err = std::move(e);
    return m;
  }
  st->flags |= kLodSeparatePass;
  ++st->passes;
  st->reduction_passes += s.reduction_passes;
  const format::NodeIds& ids = object_->nodeIds();
  if (!s.found || ids.level(s.id) != level) return m;
  const std::uint64_t pattern = ids.index(s.id);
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
  if (Error e = fill_source_->countIds(ids.id(level, lo), ids.id(level, hi), &count)) {
    *err = std::move(e);
    return m;
  }
  m.ok = true;
  m.fill = quarter ? static_cast<double>(count) / 4.0 : static_cast<double>(count);
  m.pattern = ids.id(level, pattern);
  return m;
}

}  // namespace svo::runtime
