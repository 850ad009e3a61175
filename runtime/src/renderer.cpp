// Backend-independent parts of the renderer interface: LOD split, option checks, names.
#include "svo/runtime/renderer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

namespace svo::runtime {

const char* transitionName(Transition t) {
  switch (t) {
    case Transition::Paper: return "paper";
    case Transition::Center: return "center";
    case Transition::Discrete: return "discrete";
    case Transition::CrossFade: return "cross-fade";
  }
  return "?";
}

bool parseTransition(std::string_view s, Transition* out) {
  if (s == "paper") *out = Transition::Paper;
  else if (s == "center") *out = Transition::Center;
  else if (s == "discrete") *out = Transition::Discrete;
  else if (s == "cross-fade") *out = Transition::CrossFade;
  else return false;
  return true;
}

const char* voxelShapeName(VoxelShape v) {
  switch (v) {
    case VoxelShape::Auto: return "auto";
    case VoxelShape::Cube: return "cube";
  }
  return "?";
}

bool parseVoxelShape(std::string_view s, VoxelShape* out) {
  if (s == "auto") *out = VoxelShape::Auto;
  else if (s == "cube") *out = VoxelShape::Cube;
  else return false;
  return true;
}

float shrinkScale(ShrinkCurve curve, float w) {
  if (!(w > 0.0f)) return 1.0f;
  if (w >= 1.0f) return 0.0f;
  return curve == ShrinkCurve::Linear ? 1.0f - w : std::sqrt(1.0f - w);
}

LodSplit splitLod(std::uint32_t levelCount, double lambda, Transition t, Rounding r) {
  const std::uint32_t finest = levelCount == 0 ? 0 : levelCount - 1;
  if (!(lambda > 0.0)) lambda = 0.0;
  if (lambda > static_cast<double>(finest)) lambda = static_cast<double>(finest);
  LodSplit s;
  s.level = static_cast<std::uint32_t>(std::floor(lambda));
  if (s.level >= finest) {
    s.level = finest;
    s.weight = 0.0f;
  } else {
    s.weight = static_cast<float>(lambda - static_cast<double>(s.level));
    if (s.weight >= 1.0f) s.weight = std::nextafter(1.0f, 0.0f);
  }
  if (t == Transition::Discrete) {
    std::uint32_t d = s.level;
    if (r == Rounding::Nearest && lambda - static_cast<double>(s.level) >= 0.5) d = s.level + 1;
    s.drawn_level = d > finest ? finest : d;
    s.transition = false;
  } else if (s.level == finest) {
    s.drawn_level = finest;
    s.transition = false;
  } else {
    s.drawn_level = s.level + 1;
    s.transition = true;
  }
  return s;
}

double NodeLod::lambdaAt(double d) const {
  if (form == NodeLodForm::Constant) return a;
  if (form == NodeLodForm::Linear) return a - b * d;
  return d > 0.0 ? a - std::log2(d) : std::numeric_limits<double>::infinity();
}

double NodeLod::distanceFor(double value) const {
  if (form == NodeLodForm::Constant) return a >= value ? std::numeric_limits<double>::infinity() : -1.0;
  if (form == NodeLodForm::Linear) {
    const double d = (a - value) / b;
    return d >= 0.0 ? d : -1.0;
  }
  return std::exp2(a - value);
}

Error validateOptions(const SvoObject& object, const RenderOptions& o) {
  if (object.empty()) return Error::make(ErrorCode::InvalidArgument, "no object is open");
  if (o.voxel_shape != VoxelShape::Auto && o.voxel_shape != VoxelShape::Cube)
    return Error::make(ErrorCode::InvalidArgument, "voxel shape must be Auto or Cube");
  if (o.node_lod.enabled) {
    const NodeLod& n = o.node_lod;
    if (!std::isfinite(n.a) || !std::isfinite(n.b))
      return Error::make(ErrorCode::InvalidArgument, "node LOD parameters must be finite");
    if (n.form == NodeLodForm::Linear && !(n.b > 0.0))
      return Error::make(ErrorCode::InvalidArgument, "node LOD (linear form) needs b > 0");
    if (o.transition == Transition::CrossFade)
      return Error::make(
          ErrorCode::InvalidArgument,
          "node-granular LOD does not support the cross-fade transition (it blends two whole-object renders)");
    return validateShading(o.shading);
  }
  const double finest = static_cast<double>(object.finestLevel());
  if (!std::isfinite(o.lambda) || o.lambda < 0.0 || o.lambda > finest)
    return Error::make(ErrorCode::InvalidArgument, "lod " + std::to_string(o.lambda) + " is outside 0.." +
                                                       std::to_string(object.finestLevel()) + " (the object's levels)");
  return validateShading(o.shading);
}

Error validateShading(const Shading& s) {
  const bool head = s.mode == LightMode::Headlight;
  if (!head && s.mode != LightMode::World)
    return Error::make(ErrorCode::InvalidArgument, "light mode must be Headlight or World");
  const glm::vec3& v = head ? s.headlight : s.light;
  // The squared length in float, as lightDirection normalises (the headlight after turning it
  // into world space): kept far from float underflow and overflow so that the unit vector is
  // always finite.
  const float l2 = v.x * v.x + v.y * v.y + v.z * v.z;
  if (!std::isfinite(v.x) || !std::isfinite(v.y) || !std::isfinite(v.z) || !(l2 >= 1e-30f && l2 <= 1e30f))
    return Error::make(ErrorCode::InvalidArgument,
                       std::string(head ? "headlight" : "light") +
                           " direction must be finite and non-zero, with a length between 1e-15 and 1e15");
  if (!std::isfinite(s.ambient) || !std::isfinite(s.diffuse) || s.ambient < 0.0f || s.diffuse < 0.0f)
    return Error::make(ErrorCode::InvalidArgument, "ambient and diffuse must be finite and >= 0");
  return {};
}

Bounds clipBox(const SvoObject& object, const LodSplit& lod) {
  const Bounds grid = object.gridBounds();
  Bounds clip = grid;
  const Bounds b = object.bounds();
  const std::uint32_t clipLevel = lod.transition ? lod.level : lod.drawn_level;
  const float cs = object.cellSize(clipLevel);
  for (int a = 0; a < 3; ++a)
    if (!(std::isfinite(b.min[a]) && std::isfinite(b.max[a]) && b.min[a] <= b.max[a])) return clip;
  for (int a = 0; a < 3; ++a) {
    const float lo = grid.min[a] + (std::floor((b.min[a] - grid.min[a]) / cs) - 1.0f) * cs;
    const float hi = grid.min[a] + (std::ceil((b.max[a] - grid.min[a]) / cs) + 1.0f) * cs;
    clip.min[a] = std::max(grid.min[a], lo);
    clip.max[a] = std::min(grid.max[a], hi);
  }
  return clip;
}

Error renderCrossFade(Renderer& backend, const SvoObject& object, const Camera& camera, const RenderOptions& options,
                      Frame* frame) {
  const auto start = std::chrono::steady_clock::now();
  if (Error e = validateOptions(object, options)) return e;
  const LodSplit lod = splitLod(object.levelCount(), options.lambda, Transition::CrossFade, Rounding::Floor);
  RenderOptions o = options;
  o.transition = Transition::Discrete;
  o.rounding = Rounding::Floor;
  o.lambda = static_cast<double>(lod.level);
  if (Error e = backend.render(object, camera, o, frame)) return e;
  FrameStats st = frame->stats;
  st.lambda = options.lambda;
  st.weight = lod.weight;
  if (lod.transition && lod.weight > 0.0f) {
    Frame hi;
    o.lambda = static_cast<double>(lod.level + 1);
    if (Error e = backend.render(object, camera, o, &hi)) return e;
    const float w = lod.weight;
    const bool hiDominant = w >= 0.5f;
    const std::size_t n = frame->coverage.size();
    std::uint64_t covered = 0;
    for (std::size_t p = 0; p < n; ++p) {
      for (std::size_t c = 0; c < 3; ++c) {
        const float a = frame->color[3 * p + c], b = hi.color[3 * p + c];
        frame->color[3 * p + c] = static_cast<std::uint8_t>(std::lround((1.0f - w) * a + w * b));
      }
      const bool ca = frame->coverage[p] != 0, cb = hi.coverage[p] != 0;
      if (!frame->depth.empty()) frame->depth[p] = std::min(frame->depth[p], hi.depth[p]);
      if (!frame->ids.empty() && cb && (hiDominant || !ca)) frame->ids[p] = hi.ids[p];
      frame->coverage[p] = (ca || cb) ? 1 : 0;
      covered += (ca || cb) ? 1 : 0;
    }
    st.drawn_level = lod.drawn_level;
    st.rays += hi.stats.rays;
    st.nodes_visited += hi.stats.nodes_visited;
    st.voxels_drawn += hi.stats.voxels_drawn;
    st.pixels_covered = covered;
  }
  st.render_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  frame->stats = st;
  return {};
}

}  // namespace svo::runtime
