// tests/runtime/test_lod_util.h
// Brief: helpers shared by the LOD tests: cameras on a path, the policy configurations every
// stability test runs, running a controller along a path (rendering each frame at the lambda
// it returned, so the next call sees it as the previous frame), and sequence statistics.
#pragma once

#include "shapes.h"
#include "svo/runtime/cpu_renderer.h"
#include "svo/runtime/lod.h"

#include <glm/geometric.hpp>
#include <gtest/gtest.h>

#include <algorithm>
#include <climits>
#include <cmath>
#include <string>
#include <vector>

namespace svo::lodtest {

using namespace svo::runtime;

// 160x120, fov 40, looking at the bounds' centre from `dist` along `dir`, up +y (frontCamera's
// target and up: the default camera's target is off the centre where the projection is not
// symmetric, and these tests place the eye themselves).
inline Camera atDistance(const SvoObject& obj, double dist, glm::dvec3 dir, std::uint32_t w = 160,
                         std::uint32_t h = 120, double fov = 40.0) {
  Camera c = frontCamera(obj.bounds(), w, h, fov);
  c.eye = c.target + glm::normalize(dir) * dist;
  return c;
}

struct Config {
  std::string name;
  LodParams params;
};

// Every policy configuration; `all` adds variants whose stability follows from another's
// (reduction: same answers as atomic, tested separately; paper: parked at the finest level).
inline std::vector<Config> allConfigs(bool all = true) {
  std::vector<Config> v;
  LodParams p;
  p.policy = LodPolicy::Distance;
  v.push_back({"distance", p});
  p.distance.form = DistanceForm::Log2;
  v.push_back({"distance-log2", p});
  p = LodParams{};
  p.policy = LodPolicy::FillApprox;
  v.push_back({"fill-approx", p});
  p.policy = LodPolicy::FillAccurate;
  v.push_back({"fill-accurate", p});
  p.reuse_previous_frame = true;
  v.push_back({"fill-accurate-reuse", p});
  if (all) {
    p.reuse_previous_frame = false;
    p.use_reduction = true;
    v.push_back({"fill-accurate-reduction", p});
    p = LodParams{};
    p.policy = LodPolicy::FillAccurate;
    p.fill = FillRateParams::paper();
    p.estimator = FillEstimator::Node;
    v.push_back({"fill-accurate-paper", p});
  }
  p = LodParams{};
  p.policy = LodPolicy::ScreenError;
  v.push_back({"screen-error", p});
  return v;
}

struct PathRun {
  std::vector<double> lambda;
  std::vector<LodStats> stats;
  std::vector<Frame> frames;  // empty unless rendered
};

// Evaluates every camera in turn; with `render`, renders each frame at its lambda (Paper
// transition, depth, ids and voxel counts) and passes it to the next evaluation.
inline PathRun runPath(const SvoObject& obj, Renderer& r, LodController& c, const std::vector<Camera>& path,
                   bool render) {
  PathRun run;
  for (std::size_t i = 0; i < path.size(); ++i) {
    double lambda = -1.0;
    LodStats st;
    const Frame* prev = render && i > 0 ? &run.frames.back() : nullptr;
    const std::string e = c.evaluate(path[i], prev, &lambda, &st).message;
    EXPECT_EQ(e, "") << "frame " << i;
    if (!e.empty()) break;
    run.lambda.push_back(lambda);
    run.stats.push_back(st);
    if (render) {
      RenderOptions o;
      o.lambda = lambda;
      Frame f;
      EXPECT_EQ(r.render(obj, path[i], o, &f).message, "");
      run.frames.push_back(std::move(f));
    }
  }
  return run;
}

// Direction reversals of a sequence: sign changes between successive non-zero steps.
inline int reversals(const std::vector<double>& v, double eps = 1e-12) {
  int n = 0, last = 0;
  for (std::size_t i = 1; i < v.size(); ++i) {
    const double d = v[i] - v[i - 1];
    const int s = d > eps ? 1 : (d < -eps ? -1 : 0);
    if (s == 0) continue;
    if (last != 0 && s != last) ++n;
    last = s;
  }
  return n;
}

inline std::uint32_t levelOfLambda(double l, std::uint32_t finest) {
  const double f = std::floor(l);
  if (!(f > 0.0)) return 0;
  return std::min(static_cast<std::uint32_t>(f), finest);
}

// Shortest run of frames spent in one level (floor of lambda), first and last runs excluded
// (they are cut by the path's ends); INT_MAX when there is no interior run.
inline int shortestInteriorLevelRun(const std::vector<double>& lambda, std::uint32_t finest) {
  std::vector<int> runs;
  int len = 0;
  for (std::size_t i = 0; i < lambda.size(); ++i) {
    if (i > 0 && levelOfLambda(lambda[i], finest) != levelOfLambda(lambda[i - 1], finest)) {
      runs.push_back(len);
      len = 0;
    }
    ++len;
  }
  runs.push_back(len);
  int best = INT_MAX;
  for (std::size_t i = 1; i + 1 < runs.size(); ++i) best = std::min(best, runs[i]);
  return best;
}

}  // namespace svo::lodtest
