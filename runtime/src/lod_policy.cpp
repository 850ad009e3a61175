// The policy units (LodPolicyUnit, lod.h): distance (Eq. 2), screen error, and the fill-rate
// function over fill-approx or fill-accurate measurements (Eq. 4 and 5, calibration of section 6).
#include "lod_internal.h"
#include "svo/runtime/lod.h"

#include <algorithm>

namespace svo::runtime {

using lod_detail::clampLambda;
using lod_detail::kBelowNext;
using lod_detail::levelOf;

namespace {

// What a degenerate frame's target is (LodFallback).
double fallbackTarget(const LodPolicyInput& in, const LodMeasure& m) {
  if (m.params().fallback == LodFallback::Hold && in.has_current) return in.current;
  return m.screenErrorLambda(*in.camera);
}

// A geometric policy: the same formula every frame, no history of its own.
class GeometricUnit : public LodPolicyUnit {
 public:
  explicit GeometricUnit(bool distance) : distance_(distance) {}
  Error calibrate(const LodPolicyInput& in, LodMeasure& m, LodPolicyState* s, double* target) const override {
    *target = lambdaOf(in, m);
    s->level = levelOf(*target, m.finest());
    return {};
  }
  Error target(const LodPolicyInput& in, LodMeasure& m, LodPolicyState*, double* target) const override {
    *target = lambdaOf(in, m);
    return {};
  }
  bool ownsLevel() const override { return false; }

 private:
  double lambdaOf(const LodPolicyInput& in, const LodMeasure& m) const {
    return distance_ ? m.distanceLambda(*in.camera) : m.screenErrorLambda(*in.camera);
  }
  bool distance_;
};

// Eq. 4 and 5 over LodMeasure::measureFill (fill-approx or fill-accurate by the parameters).
class FillUnit : public LodPolicyUnit {
 public:
  Error calibrate(const LodPolicyInput& in, LodMeasure& m, LodPolicyState* s, double* target) const override;
  Error target(const LodPolicyInput& in, LodMeasure& m, LodPolicyState* s, double* target) const override;
  bool ownsLevel() const override { return true; }
};

double fillTarget(std::uint32_t level, double y, std::uint32_t finest) {
  return level >= finest ? static_cast<double>(finest) : static_cast<double>(level) + std::min(y, 1.0 - kBelowNext);
}

Error FillUnit::calibrate(const LodPolicyInput& in, LodMeasure& ms, LodPolicyState* s, double* target) const {
  const Camera& camera = *in.camera;
  LodStats* st = in.stats;
  const std::uint32_t finest = ms.finest();
  const FillRateParams& fp = ms.params().fill;
  // Section 6: the pattern node of every level and its fill rate; fill rates shrink about 4x
  // per level, so the scan stops at the first level below min_rate. No previous frame: the
  // calibration measures afresh.
  std::uint32_t best = 0;
  double bestFill = -1.0;
  std::uint32_t bestPattern = 0;
  for (std::uint32_t l = 0; l <= finest; ++l) {
    Error err;
    const LodMeasure::Fill m = ms.measureFill(camera, l, nullptr, st, &err);
    if (err) return err;
    if (m.unavailable)
      return Error::make(ErrorCode::InvalidArgument,
                         "fill-accurate calibration needs a renderer for its depth/id passes");
    if (!m.ok) {
      // No node of this level on screen (or the approximate node crosses the eye plane): the
      // coarser levels seen so far are only boxes reaching into an empty view. Degenerate.
      st->flags |= kLodFallback;
      *target = ms.screenErrorLambda(camera);
      s->level = levelOf(*target, finest);
      return {};
    }
    if (l == 0 || m.fill >= fp.min_rate) {
      best = l;
      bestFill = m.fill;
      bestPattern = m.pattern;
    }
    if (m.fill < fp.min_rate) break;
  }
  s->level = best;
  st->fill_rate = bestFill;
  st->pattern_node = bestPattern;
  const double y = fillRateWeight(fp, bestFill, best, finest);
  st->weight = y;
  *target = fillTarget(best, y, finest);
  return {};
}

Error FillUnit::target(const LodPolicyInput& in, LodMeasure& ms, LodPolicyState* s, double* target) const {
  const Camera& camera = *in.camera;
  const Frame* previous = in.previous;
  LodStats* st = in.stats;
  const std::uint32_t finest = ms.finest();
  const std::uint32_t riseLimit = std::min(in.rise_limit, finest);
  const FillRateParams& fp = ms.params().fill;
  std::uint32_t& level = s->level;
  Error err;
  LodMeasure::Fill m = ms.measureFill(camera, level, previous, st, &err);
  if (err) return err;
  if (!m.ok) {
    st->flags |= kLodFallback;
    *target = fallbackTarget(in, ms);
    return {};
  }
  const bool mayChange = s->frames_since_level_change >= ms.params().min_frames_per_level;
  double y = fillRateWeight(fp, m.fill, level, finest);
  // Eq. 5. A change is repeated within the frame while the newly measured level still asks
  // for it (a fast dolly or a cut), so the dwell limits how often the level changes, not how
  // far.
  if (m.fill < fp.min_rate && level > 0) {
    if (mayChange) {  // decrease
      s->frames_since_level_change = 0;
      st->flags |= kLodLevelDown;
      while (m.fill < fp.min_rate && level > 0) {
        const double before = m.fill;
        --level;
        m = ms.measureFill(camera, level, previous, st, &err);
        if (err) return err;
        if (!m.ok) {
          m.fill = 4.0 * before;  // a parent covers about 4 children's pixels
          break;
        }
      }
      y = fillRateWeight(fp, m.fill, level, finest);
    } else {
      st->flags |= kLodDwellHeld;
      y = 0.0;
    }
  } else if (y >= 1.0 && level < finest) {
    if (mayChange && level < riseLimit) {  // increase
      s->frames_since_level_change = 0;
      st->flags |= kLodLevelUp;
      const std::uint32_t riseFrom = level;
      bool degenerate = false;
      while (y >= 1.0 && level < riseLimit) {
        const LodMeasure::Fill coarser = m;
        ++level;
        m = ms.measureFill(camera, level, previous, st, &err);
        if (err) return err;
        if (!m.ok) {
          // Nothing of the finer level on screen: this step is undone; if it was the first,
          // the frame is degenerate (the coarser node was a box reaching into an empty view).
          --level;
          m = coarser;
          degenerate = level == riseFrom;
          break;
        }
        y = fillRateWeight(fp, m.fill, level, finest);
      }
      if (degenerate) {
        st->flags = (st->flags & ~static_cast<std::uint32_t>(kLodLevelUp)) | kLodFallback;
        st->fill_rate = m.fill;
        *target = fallbackTarget(in, ms);
        return {};
      }
    } else {
      st->flags |= level >= riseLimit ? kLodVoxelCap : kLodDwellHeld;
    }
  }
  st->fill_rate = m.fill;
  st->pattern_node = m.pattern;
  st->weight = y;
  *target = fillTarget(level, y, finest);
  return {};
}

}  // namespace

const LodPolicyUnit& lodPolicyUnit(LodPolicy policy) {
  static const GeometricUnit distance(true), screenError(false);
  static const FillUnit fill;
  switch (policy) {
    case LodPolicy::Distance: return distance;
    case LodPolicy::ScreenError: return screenError;
    case LodPolicy::FillApprox:
    case LodPolicy::FillAccurate: return fill;
  }
  return screenError;
}

}  // namespace svo::runtime
