// Scene LOD: per-instance controllers in object space, the scene budget (one error threshold
// found by bisection over the voxel estimate) and the final slew limit.
#include "svo/runtime/scene_lod.h"

#include <glm/geometric.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>

namespace svo::runtime {

namespace {

constexpr double kPi = 3.14159265358979323846;

// Column-major affine 4x4 (scene.h) in double precision: p' = L p + t.
glm::dvec3 mapPoint(const Transform& t, const glm::dvec3& p) {
  const float* m = t.m;
  return {m[0] * p.x + m[4] * p.y + m[8] * p.z + m[12], m[1] * p.x + m[5] * p.y + m[9] * p.z + m[13],
          m[2] * p.x + m[6] * p.y + m[10] * p.z + m[14]};
}
glm::dvec3 mapVector(const Transform& t, const glm::dvec3& v) {
  const float* m = t.m;
  return {m[0] * v.x + m[4] * v.y + m[8] * v.z, m[1] * v.x + m[5] * v.y + m[9] * v.z,
          m[2] * v.x + m[6] * v.y + m[10] * v.z};
}

// Largest singular value of the linear part (power iteration on L^T L; the column norms' maximum
// is a lower bound and the start, exact for rotation x diagonal scale).
double maxStretch(const Transform& t) {
  glm::dvec3 cols[3] = {mapVector(t, {1, 0, 0}), mapVector(t, {0, 1, 0}), mapVector(t, {0, 0, 1})};
  int best = 0;
  for (int i = 1; i < 3; ++i)
    if (glm::length(cols[i]) > glm::length(cols[best])) best = i;
  double s = glm::length(cols[best]);
  glm::dvec3 v(0.0);
  v[best] = 1.0;
  for (int it = 0; it < 32; ++it) {
    const glm::dvec3 w = mapVector(t, v);  // L v
    const glm::dvec3 u(glm::dot(cols[0], w), glm::dot(cols[1], w), glm::dot(cols[2], w));  // L^T L v
    const double n = glm::length(u);
    if (!(n > 0.0)) break;
    v = u / n;
    s = std::max(s, glm::length(mapVector(t, v)));
  }
  return s;
}

bool finiteDouble(double v) { return std::isfinite(v); }

}  // namespace

struct SceneLod::Entry {
  std::shared_ptr<const SvoObject> object;
  std::unique_ptr<LodController> controller;
  bool has_final = false;  // final_lambda holds the value drawn last frame
  double final_lambda = 0.0;
  bool evaluated = false;  // by the last evaluate()
  std::vector<double> est;  // per drawn level, of the last evaluate()
  // maxStretch(stretch_of), kept while the instance does not move: the power iteration was
  // half of a frame's evaluation at 4096 instances.
  Transform stretch_of;
  double stretch = -1.0;  // < 0: not computed yet
};

Error validateSceneLodParams(const SceneLodParams& p) {
  if (Error e = validateLodParams(p.lod)) return e;
  if (!finiteDouble(p.budget_ms) || p.budget_ms < 0.0)
    return Error::make(ErrorCode::InvalidArgument, "budget ms must be a finite number >= 0 (0: off)");
  if (!finiteDouble(p.ms_gain) || !(p.ms_gain > 0.0) || p.ms_gain > 1.0)
    return Error::make(ErrorCode::InvalidArgument, "ms gain must be in (0, 1]");
  return {};
}

SceneLod::SceneLod(const SceneLodParams& params, Renderer* renderer) : params_(params), renderer_(renderer) {
  error_ = validateSceneLodParams(params).message;
}
SceneLod::~SceneLod() = default;

Error SceneLod::setParams(const SceneLodParams& params) {
  if (Error e = validateSceneLodParams(params)) return e;
  // Every controller must accept the parameters before any changes (all-or-nothing).
  if (params.lod.policy == LodPolicy::FillAccurate && renderer_ == nullptr && !params.lod.reuse_previous_frame)
    return Error::make(ErrorCode::InvalidArgument,
                       "fill-accurate needs a renderer for its depth/id pass (or reuse_previous_frame)");
  for (const std::unique_ptr<Entry>& e : entries_) {
    if (!e || !e->controller) continue;
    if (Error err = e->controller->setParams(params.lod); err) return err;
  }
  if (params.budget_ms <= 0.0) ms_budget_ = 0.0;
  params_ = params;
  error_.clear();
  return Error::none();
}

void SceneLod::reset() {
  entries_.clear();
  ms_budget_ = 0.0;
}

std::size_t SceneLod::controllerCount() const {
  std::size_t n = 0;
  for (const std::unique_ptr<Entry>& e : entries_)
    if (e && e->controller) ++n;
  return n;
}

Camera SceneLod::objectCamera(const Camera& world, const Transform& toObject) {
  Camera c = world;
  c.eye = mapPoint(toObject, world.eye);
  c.target = mapPoint(toObject, world.target);
  c.up = mapVector(toObject, world.up);
  const glm::dvec3 f = world.target - world.eye;
  const double fl = glm::length(f);
  const double k = fl > 0.0 ? glm::length(mapVector(toObject, f / fl)) : 1.0;
  c.ortho_height = world.ortho_height * k;
  c.near_depth = world.near_depth * k;
  c.far_depth = world.far_depth * k;  // +inf stays +inf
  return c;
}

double SceneLod::estimateAt(const Entry& e, double lambda) const {
  if (e.est.empty()) return 0.0;
  const LodSplit s = splitLod(static_cast<std::uint32_t>(e.est.size()), lambda, params_.transition, params_.rounding);
  return e.est[std::min<std::size_t>(s.drawn_level, e.est.size() - 1)];
}

double SceneLod::voxelEstimate(InstanceHandle h, double lambda) const {
  if (h >= entries_.size() || !entries_[h] || !entries_[h]->evaluated) return 0.0;
  return estimateAt(*entries_[h], lambda);
}

Error SceneLod::evaluate(const Scene& scene, const Camera& cam, const SceneStats* previous,
                         std::vector<double>* lambdas, SceneLodStats* stats, const Frame* previousFrame) {
  const auto start = std::chrono::steady_clock::now();
  if (!error_.empty()) return Error::make(ErrorCode::InvalidArgument, error_);
  if (!lambdas) return Error::make(ErrorCode::InvalidArgument, "no output vector for the lambdas");
  if (Error e = validateCamera(cam)) return e;

  const std::size_t slots = scene.instanceSlots();
  entries_.resize(slots);  // slots past the end: their instances are gone

  // The previous frame's record of each handle.
  std::vector<const InstanceStats*> prev(slots, nullptr);
  if (previous)
    for (const InstanceStats& s : previous->instances)
      if (s.handle < slots) prev[s.handle] = &s;
  const bool reuse = params_.lod.policy == LodPolicy::FillAccurate && params_.lod.reuse_previous_frame &&
                     previousFrame != nullptr && previousFrame->width == cam.width &&
                     previousFrame->height == cam.height &&
                     previousFrame->instance_ids.size() == static_cast<std::size_t>(cam.width) * cam.height &&
                     previousFrame->ids.size() == previousFrame->instance_ids.size() &&
                     previousFrame->depth.size() == previousFrame->instance_ids.size();

  const glm::dvec3 fwd = glm::normalize(cam.target - cam.eye);
  const double tanY = std::tan(cam.fov_deg * kPi / 360.0);
  const double H = static_cast<double>(cam.height);

  SceneLodStats st;
  struct Work {
    double target = 0.0, G = 0.0, budgeted = 0.0;
  };
  std::vector<Work> work(slots);
  std::vector<InstanceHandle> active;  // evaluated this frame

  for (InstanceHandle h = 0; h < slots; ++h) {
    const InstanceRecord& rec = scene.instance(h);
    std::unique_ptr<Entry>& entry = entries_[h];
    if (!rec.alive) {
      entry.reset();
      continue;
    }
    std::shared_ptr<const SvoObject> obj = scene.objectPtr(rec.object);
    if (!entry || entry->object != obj) {  // new instance, or the slot reused for another object
      entry = std::make_unique<Entry>();
      entry->object = obj;
      entry->controller = std::make_unique<LodController>(*obj, params_.lod, renderer_);
      if (!entry->controller->error().empty()) {
        const std::string msg = "instance " + std::to_string(h) + ": " + entry->controller->error();
        entry.reset();
        return Error::make(ErrorCode::InvalidArgument, msg);
      }
    }
    entry->evaluated = false;
    InstanceLod il;
    il.handle = h;
    il.user_id = rec.user_id;
    if (!rec.visible) {
      // Nothing of it is drawn: its next visible frame starts afresh (calibration, no slew).
      entry->controller->reset();
      entry->has_final = false;
      entry->est.clear();
      st.instances.push_back(il);
      continue;
    }
    const Camera oc = objectCamera(cam, rec.to_object);
    LodController& ctl = *entry->controller;

    // The controller's view of the previous frame: this instance's counters, and with frame
    // reuse its pixels.
    const Frame* ctlPrev = nullptr;
    const InstanceStats* ps = prev[h];
    if (ps) {
      scratch_.width = 0;
      scratch_.height = 0;
      scratch_.depth.clear();
      scratch_.ids.clear();
      scratch_.stats = FrameStats{};
      scratch_.stats.lambda = ps->lambda;
      scratch_.stats.level = static_cast<std::uint32_t>(std::max(0.0, std::floor(ps->lambda)));
      scratch_.stats.drawn_level = ps->drawn_level;
      scratch_.stats.voxels_drawn = ps->voxels_drawn;
      scratch_.stats.pixels_covered = ps->pixels_covered;
      if (reuse) {
        const std::size_t n = previousFrame->instance_ids.size();
        scratch_.width = cam.width;
        scratch_.height = cam.height;
        scratch_.depth.assign(n, std::numeric_limits<float>::infinity());
        scratch_.ids.assign(n, 0u);
        // World view depth t -> the object camera's depth (its forward is normalised).
        const float k = static_cast<float>(glm::length(mapVector(rec.to_object, fwd)));
        for (std::size_t p = 0; p < n; ++p) {
          if (previousFrame->instance_ids[p] != rec.user_id || previousFrame->ids[p] == 0) continue;
          scratch_.depth[p] = previousFrame->depth[p] * k;
          scratch_.ids[p] = previousFrame->ids[p];
        }
      }
      ctlPrev = &scratch_;
    }
    double target = 0.0;
    if (Error e = ctl.evaluate(oc, ctlPrev, &target, &il.lod)) {
      e.message = "instance " + std::to_string(h) + ": " + e.message;  // the controller's code
      return e;
    }

    // G: world footprint of the root cell, conservative under non-uniform scale (s_max).
    const SvoObject& o = *obj;
    const Bounds b = o.bounds();
    if (entry->stretch < 0.0 || std::memcmp(entry->stretch_of.m, rec.to_world.m, sizeof rec.to_world.m) != 0) {
      entry->stretch_of = rec.to_world;
      entry->stretch = maxStretch(rec.to_world);
    }
    const double S = static_cast<double>(o.cellSize(0)) * entry->stretch;
    double G = 0.0;
    if (cam.projection == Projection::Orthographic) {
      G = std::log2(S * H / std::max(cam.ortho_height, 1e-300));
    } else {
      double zmin = std::numeric_limits<double>::infinity();
      for (int c = 0; c < 8; ++c) {
        const glm::dvec3 corner((c & 1) ? b.max.x : b.min.x, (c & 2) ? b.max.y : b.min.y, (c & 4) ? b.max.z : b.min.z);
        zmin = std::min(zmin, glm::dot(mapPoint(rec.to_world, corner) - cam.eye, fwd));
      }
      const double z = std::max(zmin, 1e-9 * S);  // inside or crossing the eye plane: finest
      G = std::log2(S * H / (2.0 * z * tanY));
    }
    il.geometric = G;
    il.target = target;
    il.object_pixels = il.lod.object_pixels;  // what evaluate() measured for this camera

    // Voxel estimate per drawn level.
    const std::uint32_t levels = o.levelCount();
    // Pixels it may cover: the bounds' projection, or what it covered last frame (the clip box
    // of a coarse level sticks out of the bounds).
    const double A = std::max(static_cast<double>(il.object_pixels),
                              ps && !ps->culled ? static_cast<double>(ps->pixels_covered) : 0.0);
    const bool transition = params_.transition != Transition::Discrete;
    const bool fromPrev = ps && !ps->culled && ps->voxels_drawn > 0 && ps->drawn_level < levels;
    il.from_previous = fromPrev;
    entry->est.assign(levels, 0.0);
    for (std::uint32_t l = 0; l < levels; ++l) {
      if (!(A > 0.0)) break;
      double cap = static_cast<double>(o.level(l).node_count);
      if (transition && l > 0) cap = std::max(cap, 8.0 * static_cast<double>(o.level(l - 1).node_count));
      double v = fromPrev ? static_cast<double>(ps->voxels_drawn) *
                                std::pow(4.0, static_cast<double>(l) - static_cast<double>(ps->drawn_level))
                          : A * std::pow(4.0, static_cast<double>(l) - G);
      v = std::min(std::min(v, cap), A);
      entry->est[l] = std::max(v, 1.0);
    }
    entry->evaluated = true;
    work[h].target = target;
    work[h].G = G;
    active.push_back(h);
    st.instances.push_back(il);
  }

  // ---- Budget ----
  double totalTarget = 0.0;
  for (InstanceHandle h : active) totalTarget += estimateAt(*entries_[h], work[h].target);
  double budget = params_.budget_voxels > 0 ? static_cast<double>(params_.budget_voxels) : 0.0;
  if (params_.budget_ms > 0.0) {
    const double hiB = std::max(2.0 * totalTarget, 1.0);
    if (ms_budget_ <= 0.0) ms_budget_ = hiB / 2.0;
    if (previous && previous->total.render_ms > 0.0) {
      const double r = std::pow(params_.budget_ms / previous->total.render_ms, params_.ms_gain);
      ms_budget_ *= std::min(std::max(r, 0.5), 2.0);
    }
    ms_budget_ = std::min(std::max(ms_budget_, 1.0), hiB);
    budget = budget > 0.0 ? std::min(budget, ms_budget_) : ms_budget_;
  }
  st.budget_voxels = budget;
  double cut = -std::numeric_limits<double>::infinity();  // log2 e*; -inf: no cut
  auto costAt = [&](double k) {
    double sum = 0.0;
    for (InstanceHandle h : active) sum += estimateAt(*entries_[h], std::min(work[h].target, work[h].G - k));
    return sum;
  };
  if (budget > 0.0 && totalTarget > budget && !active.empty()) {
    // lambda_h(k) = min(target_h, G_h - k): k below min(G - target) cuts nothing, above
    // max(G) every lambda is 0.
    double lo = std::numeric_limits<double>::infinity(), hi = -lo;
    for (InstanceHandle h : active) {
      lo = std::min(lo, work[h].G - work[h].target);
      hi = std::max(hi, work[h].G);
    }
    hi = std::max(hi, lo) + 1.0;
    if (costAt(hi) > budget) {
      st.budget_met = false;
      cut = hi;
    } else {
      for (int it = 0; it < 64 && hi - lo > 1e-9; ++it) {
        const double mid = 0.5 * (lo + hi);
        if (costAt(mid) > budget) lo = mid;
        else hi = mid;
      }
      cut = hi;  // feasible
    }
    st.budget_cut = true;
    st.error_px = std::exp2(cut);
  }

  // ---- Slew, output ----
  std::vector<double> out(slots, 0.0);
  const double step = params_.lod.max_lambda_step;
  for (InstanceLod& il : st.instances) {
    if (il.handle >= slots) continue;
    Entry& e = *entries_[il.handle];
    if (!e.evaluated) continue;
    il.evaluated = true;
    const double finest = static_cast<double>(e.object->finestLevel());
    const Work& w = work[il.handle];
    double bl = std::min(w.target, w.G - cut);
    bl = std::min(std::max(bl, 0.0), finest);
    if (!(bl >= 0.0)) bl = 0.0;
    il.budgeted = bl;
    double fin = bl;
    // Slew from the value drawn last frame, if it was on screen. Without `previous` the
    // instance counts as on screen (the safe side).
    const InstanceStats* ps = prev[il.handle];
    const bool onScreen = previous == nullptr || (ps && !ps->culled && ps->pixels_covered > 0);
    if (e.has_final && onScreen && step > 0.0 && std::fabs(fin - e.final_lambda) > step)
      fin = fin > e.final_lambda ? e.final_lambda + step : e.final_lambda - step;
    il.lambda = fin;
    il.error_px = std::exp2(w.G - fin);
    il.est_voxels_target = estimateAt(e, w.target);
    il.est_voxels_budgeted = estimateAt(e, bl);
    il.est_voxels = estimateAt(e, fin);
    st.est_voxels_target += il.est_voxels_target;
    st.est_voxels_budgeted += il.est_voxels_budgeted;
    st.est_voxels += il.est_voxels;
    out[il.handle] = fin;
  }
  // Commit.
  for (InstanceLod& il : st.instances) {
    Entry& e = *entries_[il.handle];
    if (!e.evaluated) continue;
    e.final_lambda = il.lambda;
    e.has_final = true;
  }
  *lambdas = std::move(out);
  st.eval_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  if (stats) *stats = std::move(st);
  return Error::none();
}

Error sceneNodeLods(const Scene& scene, const LodParams& params, const Camera& world, std::vector<NodeLod>* out) {
  if (Error e = validateCamera(world)) return e;
  std::vector<NodeLod> v(scene.instanceSlots());
  for (InstanceHandle h = 0; h < scene.instanceSlots(); ++h) {
    const InstanceRecord& r = scene.instance(h);
    if (!r.alive || !r.visible) continue;
    const SvoObject& obj = scene.object(r.object);
    NodeLod n;
    if (Error e = nodeLodFor(obj, params, SceneLod::objectCamera(world, r.to_object), &n)) {
      e.message = "instance handle " + std::to_string(h) + ": " + e.message;
      return e;
    }
    const double smax = maxStretch(r.to_world), sinv = maxStretch(r.to_object);
    const double smin = sinv > 0.0 ? 1.0 / sinv : 0.0;
    if (!(smax > 0.0) || !(smin > 0.0) || !std::isfinite(smax) || !std::isfinite(smin))
      return Error::make(ErrorCode::InvalidArgument, "instance handle " + std::to_string(h) + ": singular transform");
    if (n.form == NodeLodForm::Log2) n.a += std::log2(smax / smin);
    if (n.form == NodeLodForm::Linear) n.b *= smin;
    v[h] = n;
  }
  *out = std::move(v);
  return {};
}

}  // namespace svo::runtime
