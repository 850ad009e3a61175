// svo/runtime/camera_path.h
// Brief (measurement helper: used by the tools, tests and benchmarks; an application does not need it): the camera paths of svo-render's and svo-reference's --path (fly-throughs of
// ../shared/MEASURE.md), so that the SVO and the mesh reference are rendered along the very same
// cameras.
#pragma once

#include "svo/runtime/camera.h"

#include <string_view>

namespace svo::runtime {

enum class CameraPath { Dolly, Orbit };
// "dolly", "orbit"; false on anything else.
bool parseCameraPath(std::string_view s, CameraPath* out);

// Camera of frame k of n (0 <= k < n) along `path`, from `base` (the framed camera: its target is
// the centre, its eye gives the view axis) for an object of `bounds`:
//  - Dolly: along the view axis from far (the object's bounding sphere about 4 px tall, at least
//    1.01 framing distances) to the framing distance of the default view for up axis `up`
//    (framingDistance), geometric steps (frame n-1 is at the framing distance).
//  - Orbit: one turn about the up axis, at a distance 2^(1 + sin(2 theta)) bounding-sphere
//    framing distances (sphereFramingDistance: no direction of the turn clips the object; 1x to
//    4x, +-1 level around 2x, two cycles per turn), theta = 2 pi k / n.
// Only the eye changes.
Camera pathCamera(const Camera& base, const Bounds& bounds, CameraPath path, int k, int n,
                  UpAxis up = UpAxis::PosY);

}  // namespace svo::runtime
