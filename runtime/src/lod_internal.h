// Internal to the runtime: helpers shared by the LOD sources (lod*.cpp).
#pragma once

#include <tbb/task_arena.h>

#include <cmath>
#include <cstdint>

namespace svo::runtime::lod_detail {

constexpr double kPi = 3.14159265358979323846;
// lambda just below the next level: the renderer draws w ~ 1, visually the next level.
constexpr double kBelowNext = 1e-6;

inline double clampLambda(double l, std::uint32_t finest) {
  if (!(l > 0.0)) return 0.0;  // also NaN
  const double f = static_cast<double>(finest);
  return l > f ? f : l;
}

inline std::uint32_t levelOf(double lambda, std::uint32_t finest) {
  const double fl = std::floor(lambda);
  if (!(fl > 0.0)) return 0;
  const std::uint32_t l = static_cast<std::uint32_t>(fl);
  return l > finest ? finest : l;
}

// Runs f in an arena of maxThreads threads (0: the scheduler's choice; 1: on this thread).
template <class F>
void inArena(unsigned maxThreads, F&& f) {
  if (maxThreads == 1) {
    f();
    return;
  }
  tbb::task_arena arena(maxThreads == 0 ? tbb::task_arena::automatic : static_cast<int>(maxThreads));
  arena.execute(f);
}


}  // namespace svo::runtime::lod_detail
