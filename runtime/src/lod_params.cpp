// LodParams by name: the table command lines use to set and document the LOD parameters.
#include "svo/runtime/lod.h"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <limits>

namespace svo::runtime {

namespace {

enum class Kind { Number, Count, Switch, Choice };

struct ParamInfo {
  const char* name;
  Kind kind;
  const char* values;  // for help: "N", "PX", or the choices
  const char* help;
  double lo, hi;       // Number/Count range
};

constexpr double kInf = std::numeric_limits<double>::infinity();

const ParamInfo kParams[] = {
    {"policy", Kind::Choice, "distance|fill-approx|fill-accurate|screen-error",
     "how lambda is chosen (default screen-error)", 0, 0},
    {"distance-form", Kind::Choice, "linear|log2", "distance: Eq. 2 as printed (default) or the log2 voxel size", 0, 0},
    {"distance-levels", Kind::Number, "N", "distance: N of Eq. 2 (default: the finest level)", 0, 64},
    {"distance-spacing", Kind::Number, "X", "distance: x of Eq. 2, world units per level (default: root cell edge)",
     0, kInf},
    {"pixel-target", Kind::Number, "PX", "screen-error and log2 distance: voxel footprint in pixels (default 1)", 1e-6,
     1e6},
    {"max-rate", Kind::Number, "PX", "fill: maxRate of Eq. 4 (default 6; paper 16)", 1e-6, 1e9},
    {"min-rate", Kind::Number, "PX", "fill: minRate of Eq. 5 (default 1)", 1e-6, 1e9},
    {"fill-x", Kind::Number, "X", "fill: x of Eq. 4's series (default 0; paper 1)", 0, 1e3},
    {"fill-weight", Kind::Choice, "log|linear", "fill: Eq. 4's weight, log4 of the rate (default) or linear (paper)",
     0, 0},
    {"estimator", Kind::Choice, "parent-quarter|node",
     "fill-accurate: parent region / 4 (default) or the pattern node's own pixels (paper)", 0, 0},
    {"approx-samples", Kind::Count, "K", "fill-approx: K x K samples per pixel of its viewport (default 4; paper 1)", 1,
     16},
    {"reuse-frame", Kind::Switch, "", "fill-accurate: read the previous frame's depth and ids, no separate pass", 0, 0},
    {"min-search", Kind::Choice, "atomic|reduction", "fill-accurate: minimum depth by atomic minimum (default) or 2x2 reduction",
     0, 0},
    {"reduction-stop", Kind::Count, "N", "reduction: stop at this many pixels, finish on the CPU (default 3600)", 1,
     1e12},
    {"min-pixels", Kind::Count, "N", "N_min: objects covering at most N pixels get level 0 (default 1)", 0, 1e12},
    {"max-voxels-per-pixel", Kind::Number, "R",
     "voxels drawn >= R x pixels covered: lambda stays within the drawn level (default 1; 0 off)",
     0, 1e6},
    {"hysteresis-up", Kind::Number, "L", "backlash below a rising target, levels (default: automatic)", 0, 1},
    {"hysteresis-down", Kind::Number, "L", "backlash above a falling target, levels (default: automatic)", 0, 1},
    {"dwell", Kind::Count, "N", "frames a level is kept at least (default 5; 0 off)", 0, 1e6},
    {"max-step", Kind::Number, "L", "slew limit: most levels lambda moves per frame (default 0.25; 0 off)", 0, 64},
    {"fallback", Kind::Choice, "hold|screen-error", "on degenerate input: keep lambda (default) or use screen error", 0,
     0},
};

const ParamInfo* find(std::string_view name) {
  for (const ParamInfo& p : kParams)
    if (name == p.name) return &p;
  return nullptr;
}

bool parseNumber(std::string_view v, double* out) {
  if (v.empty()) return false;
  double d = 0.0;
  const char* end = v.data() + v.size();
  const auto r = std::from_chars(v.data(), end, d);
  if (r.ec != std::errc() || r.ptr != end || !std::isfinite(d)) return false;
  *out = d;
  return true;
}

}  // namespace

bool isLodParam(std::string_view name) { return find(name) != nullptr; }

bool lodParamTakesValue(std::string_view name) {
  const ParamInfo* p = find(name);
  return p != nullptr && p->kind != Kind::Switch;
}

Error setLodParam(LodParams* lp, std::string_view name, std::string_view value) {
  const ParamInfo* p = find(name);
  const std::string n = "--" + std::string(name);
  if (!p) return Error::make(ErrorCode::InvalidArgument, "unknown LOD parameter '" + n + "'");
  double d = 0.0;
  if (p->kind == Kind::Number || p->kind == Kind::Count) {
    if (!parseNumber(value, &d) || d < p->lo || d > p->hi || (p->kind == Kind::Count && d != std::floor(d))) {
      char range[96];
      std::snprintf(range, sizeof range, "%s between %g and %g", p->kind == Kind::Count ? "an integer" : "a number",
                    p->lo, p->hi);
      return Error::make(ErrorCode::InvalidArgument, n + " needs " + range + " (got '" + std::string(value) + "')");
    }
  }
  const std::string bad = n + " must be " + std::string(p->values) + " (got '" + std::string(value) + "')";
  if (name == "policy") {
    if (!parseLodPolicy(value, &lp->policy)) return Error::make(ErrorCode::InvalidArgument, bad);
  } else if (name == "distance-form") {
    if (!parseDistanceForm(value, &lp->distance.form)) return Error::make(ErrorCode::InvalidArgument, bad);
  } else if (name == "distance-levels") {
    lp->distance.levels = d;
  } else if (name == "distance-spacing") {
    if (!(d > 0.0)) return Error::make(ErrorCode::InvalidArgument, n + " needs a number > 0");
    lp->distance.spacing = d;
  } else if (name == "pixel-target") {
    lp->pixel_target = d;
  } else if (name == "max-rate") {
    lp->fill.max_rate = d;
  } else if (name == "min-rate") {
    lp->fill.min_rate = d;
  } else if (name == "fill-x") {
    lp->fill.x = d;
  } else if (name == "fill-weight") {
    if (!parseFillWeight(value, &lp->fill.weight)) return Error::make(ErrorCode::InvalidArgument, bad);
  } else if (name == "estimator") {
    if (value == "parent-quarter") lp->estimator = FillEstimator::ParentQuarter;
    else if (value == "node") lp->estimator = FillEstimator::Node;
    else
      return Error::make(ErrorCode::InvalidArgument, bad);
  } else if (name == "approx-samples") {
    lp->approx_samples = static_cast<std::uint32_t>(d);
  } else if (name == "reuse-frame") {
    lp->reuse_previous_frame = true;
  } else if (name == "min-search") {
    if (value == "atomic") lp->use_reduction = false;
    else if (value == "reduction") lp->use_reduction = true;
    else
      return Error::make(ErrorCode::InvalidArgument, bad);
  } else if (name == "reduction-stop") {
    lp->reduction_stop_pixels = static_cast<std::uint64_t>(d);
  } else if (name == "min-pixels") {
    lp->min_object_pixels = static_cast<std::uint64_t>(d);
  } else if (name == "max-voxels-per-pixel") {
    lp->max_voxels_per_pixel = d;
  } else if (name == "hysteresis-up") {
    lp->hysteresis_up = d;
  } else if (name == "hysteresis-down") {
    lp->hysteresis_down = d;
  } else if (name == "dwell") {
    lp->min_frames_per_level = static_cast<std::uint32_t>(d);
  } else if (name == "max-step") {
    lp->max_lambda_step = d;
  } else if (name == "fallback") {
    if (value == "hold") lp->fallback = LodFallback::Hold;
    else if (value == "screen-error") lp->fallback = LodFallback::ScreenError;
    else
      return Error::make(ErrorCode::InvalidArgument, bad);
  }
  return {};
}

std::string lodParamHelp() {
  std::string out;
  for (const ParamInfo& p : kParams) {
    std::string flag = "  --" + std::string(p.name);
    if (p.kind != Kind::Switch) flag += " " + std::string(p.values);
    if (flag.size() < 26) flag.resize(26, ' ');
    else flag += "\n" + std::string(26, ' ');
    out += flag + p.help + "\n";
  }
  return out;
}

}  // namespace svo::runtime
