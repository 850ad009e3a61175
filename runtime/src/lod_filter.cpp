// The temporal filter: backlash, slew limit, dwell (LodFilter, lod.h).
#include "lod_internal.h"
#include "svo/runtime/lod.h"

#include <algorithm>
#include <cmath>

namespace svo::runtime {

using lod_detail::clampLambda;
using lod_detail::kBelowNext;
using lod_detail::levelOf;

LodFilterParams LodFilterParams::of(const LodParams& p) {
  LodFilterParams f;
  f.hysteresis_up = hysteresisUp(p);
  f.hysteresis_down = hysteresisDown(p);
  f.max_lambda_step = p.max_lambda_step;
  f.min_frames_per_level = p.min_frames_per_level;
  return f;
}

void LodFilter::reset() {
  started_ = false;
  lambda_ = 0.0;
  level_ = 0;
  frames_in_level_ = 0;
}

double LodFilter::step(double target, const LodFilterInput& in, std::uint32_t* flags) {
  std::uint32_t fl = 0;
  const double top = in.ceiling >= 0.0 ? std::min(in.ceiling, static_cast<double>(finest_)) : static_cast<double>(finest_);
  target = std::min(clampLambda(target, finest_), top);
  const double step = params_.max_lambda_step;
  const std::uint64_t dwell = params_.min_frames_per_level;
  double out = target;
  if (in.restart || !started_) {
    if (started_ && in.slew && step > 0.0 && std::fabs(out - lambda_) > step) {
      out = out > lambda_ ? lambda_ + step : lambda_ - step;
      fl |= kLodSlewLimited;
    }
    level_ = levelOf(out, finest_);
    frames_in_level_ = dwell;  // the restart's level may be left at once
  } else {
    frames_in_level_ += in.frames;
    // The ends of the range cannot be overshot, so a target at 0 or at the finest level is
    // taken as it is (otherwise the backlash would keep lambda h short of the finest level).
    out = std::min(std::max(lambda_, target - params_.hysteresis_up), target + params_.hysteresis_down);
    if (target <= 0.0 || target >= top) out = target;
    out = clampLambda(out, finest_);
    if (step > 0.0 && std::fabs(out - lambda_) > step) {
      out = out > lambda_ ? lambda_ + step : lambda_ - step;
      fl |= kLodSlewLimited;
    }
    const std::uint32_t newLevel = levelOf(out, finest_);
    if (newLevel != level_) {
      if (frames_in_level_ < dwell) {
        out = newLevel < level_ ? static_cast<double>(level_) : static_cast<double>(level_) + 1.0 - kBelowNext;
        fl |= kLodDwellHeld;
      } else {
        level_ = newLevel;
        frames_in_level_ = 0;
      }
    }
  }
  if (out > top) out = top;  // only when the current lambda was above a lowered ceiling
  started_ = true;
  lambda_ = out;
  if (flags) *flags |= fl;
  return out;
}

}  // namespace svo::runtime
