// Node granularity: the per-node lambda function of a LOD policy (lod.h nodeLodFor).
#include "svo/runtime/lod.h"

#include "lod_internal.h"

#include <cmath>

namespace svo::runtime {

Error nodeLodFor(const SvoObject& object, const LodParams& params, const Camera& camera, NodeLod* out) {
  if (object.empty()) return Error::make(ErrorCode::InvalidArgument, "no object is open");
  if (Error e = validateLodParams(params)) return e;
  if (Error e = validateCamera(camera)) return e;
  if (camera.projection != Projection::Perspective)
    return Error::make(
        ErrorCode::InvalidArgument,
        "node-granular LOD needs a perspective camera (an orthographic one has one footprint everywhere: use "
        "object granularity)");
  const double S = object.cellSize(0);
  NodeLod n;
  n.enabled = true;
  switch (params.policy) {
    case LodPolicy::FillApprox:
    case LodPolicy::FillAccurate:
      return Error::make(
          ErrorCode::InvalidArgument,
          std::string("the ") + lodPolicyName(params.policy) +
              " policy measures one pattern node for the whole object and has no per-node form; use screen-error "
              "or distance with node granularity");
    case LodPolicy::Distance:
      if (params.distance.form == DistanceForm::Linear) {
        const double N = params.distance.levels < 0.0 ? static_cast<double>(object.fileFinestLevel()) : params.distance.levels;
        const double x = params.distance.spacing > 0.0 ? params.distance.spacing : S;
        n.form = NodeLodForm::Linear;
        n.a = N;
        n.b = 1.0 / x;
        break;
      }
      [[fallthrough]];
    case LodPolicy::ScreenError: {
      const double tanY = std::tan(camera.fov_deg * lod_detail::kPi / 360.0);
      n.form = NodeLodForm::Log2;
      n.a = std::log2(S * static_cast<double>(camera.height) / (2.0 * tanY * params.pixel_target));
      break;
    }
  }
  if (!std::isfinite(n.a) || !std::isfinite(n.b))
    return Error::make(ErrorCode::InvalidArgument, "node LOD parameters are not finite for this camera");
  *out = n;
  return {};
}

}  // namespace svo::runtime
