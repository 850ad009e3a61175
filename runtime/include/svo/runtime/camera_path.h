// svo/runtime/camera_path.h
// Brief (measurement helper: used by the tools, tests and benchmarks; an application does not need it): the camera paths of svo-render's and svo-reference's --path (fly-throughs of
// ../shared/MEASURE.md), so that the SVO and the mesh reference are rendered along the very same
// cameras: the built-in dolly and orbit, and keyframe paths read from a JSON file
// (formats/svo-camera-path.schema.json) and interpolated by one spline rule.
#pragma once

#include "svo/runtime/camera.h"
#include "svo/runtime/error.h"

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace svo::runtime {

enum class CameraPath { Dolly, Orbit };
// "dolly", "orbit"; false on anything else (the CLIs read anything else as a keyframe file).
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

// ---- Keyframe paths (--path FILE.json; docs/RUNTIME.md, "Keyframe paths") -------------------
// The file: {"keyframes": [{"eye": [x,y,z], "target": [x,y,z], "up": [x,y,z], "fov": deg}, ...]}
// in world units, "up" and "fov" optional per keyframe (absent: the caller's default, i.e. the
// command line's --up / up axis and --fov). Optional "format": "svo-camera-path" and
// "version": 1 at the root; "extras" (any JSON, ignored) at the root and in every keyframe; every
// other key is an error.
inline constexpr std::size_t kMaxCameraKeyframes = 100000;
inline constexpr std::uint64_t kCameraPathMaxBytes = std::uint64_t{64} << 20;  // the JSON text
inline constexpr double kCameraPathMaxCoordinate = 1e30;  // |eye|, |target|, |up| components
// The fov range of a keyframe: the CLIs' --fov range (and validateCamera's).
inline constexpr double kCameraPathMinFov = 0.01, kCameraPathMaxFov = 179.0;

struct CameraKeyframe {
  glm::dvec3 eye{0.0, 0.0, 1.0};
  glm::dvec3 target{0.0, 0.0, 0.0};
  bool has_up = false;  // false: the default up (KeyframePath::make's base.up)
  glm::dvec3 up{0.0, 1.0, 0.0};
  bool has_fov = false;  // false: the default fov (base.fov_deg)
  double fov_deg = 45.0;
};

// Parses and checks a keyframe file's text: JSON syntax, types, exactly 3 finite numbers per
// vector (components at most kCameraPathMaxCoordinate in magnitude), fov in
// [kCameraPathMinFov, kCameraPathMaxFov], 1..kMaxCameraKeyframes keyframes, no unknown keys, and
// per keyframe eye != target, up non-zero and not parallel to the view direction (validateCamera's
// rules, where up is given). `name` stands for the file in messages. InvalidFile on failure, the
// message "<name>: <JSON path>: <reason>" ("path.json: keyframes[2].eye: has 2 values, not 3");
// *out is left empty then.
[[nodiscard]] Error parseCameraKeyframes(const std::string& text, const std::string& name,
                                         std::vector<CameraKeyframe>* out);
// The same on the file at `path`: IoError when it cannot be read (or is a directory), InvalidFile
// as above (and for a file over kCameraPathMaxBytes).
[[nodiscard]] Error readCameraKeyframes(const std::string& path, std::vector<CameraKeyframe>* out);

// The cameras of a keyframe path over `frames` frames, smooth (C1) in time. The rule:
//  - Defaults: a keyframe without up takes base.up, without fov base.fov_deg; every other camera
//    field (image size, projection, ...) is base's. Ups are normalised.
//  - Times: keyframe i sits at time t_i, t_0 = 0, t_{i+1} = t_i + h_i with h_i the distance
//    between the eyes of keyframes i and i+1 (cumulative eye-path length, so that the eye moves at
//    about constant speed and its speed does not jump at a keyframe). A segment whose eye does not
//    move (h_i <= 1e-9 of the total length L: a pan or zoom from one spot) lasts as long as the
//    mean of the segments that do, L / (their number), instead; when no eye moves at all every
//    segment lasts 1 (uniform times).
//    Frame k (0 <= k < frames) is at time T * k / (frames - 1), T = t_last: frame 0 is the first
//    keyframe, frame frames-1 the last, and a keyframe whose frame position (frames-1) * t_i / T
//    is within 1e-6 of a whole frame k is exactly that frame's camera. One frame: the first
//    keyframe. One keyframe: the same camera in every frame.
//  - Eye, target and up: per component, the cubic Hermite spline through the keyframes in t whose
//    tangent at an inner keyframe is the derivative of the parabola through it and its two
//    neighbours (non-uniform Catmull-Rom: (h_i s_{i-1} + h_{i-1} s_i) / (h_{i-1} + h_i), s the
//    chord slopes (V_{i+1} - V_i) / h_i), and at the ends the end chord's slope (the path leaves
//    the first keyframe heading at the second, never backwards; two keyframes give a straight
//    line at constant speed). A value equal at two neighbouring keyframes is held: its tangent is
//    zero at both, so it stays exactly still over that segment (a fixed target, a constant up, an
//    eye that stops while the view pans). The interpolated up is normalised again.
//  - Fov: the same times, with monotone tangents (Fritsch-Carlson: zero at a keyframe that is a
//    local extremum, the weighted harmonic mean of the chord slopes elsewhere, limited so that
//    each segment is monotone), so the fov never leaves the range of its two keyframes.
// Tangents are one value per keyframe, shared by its two segments: position and velocity are
// continuous at every keyframe.
class KeyframePath {
 public:
  // Builds the path and checks every frame's camera (validateCamera): a keyframe whose default up
  // is parallel to its view direction, or a frame where the interpolation gives a bad camera (the
  // target passing through the eye, up through zero or along the view), is InvalidFile naming
  // `name`, the keyframe or the frame and the reason. `frames` >= 1; `keys` non-empty (as
  // parseCameraKeyframes gives them; InvalidArgument otherwise).
  [[nodiscard]] static Error make(const std::vector<CameraKeyframe>& keys, const Camera& base, int frames,
                                  const std::string& name, KeyframePath* out);
  // Camera of frame k, 0 <= k < frames() (clamped).
  Camera camera(int k) const;
  int frames() const { return frames_; }
  std::size_t keyframes() const { return t_.size(); }
  // Frame position of keyframe i (fractional where it falls between frames).
  double keyframeFrame(std::size_t i) const;

 private:
  struct Channel3 {
    std::vector<glm::dvec3> v, m;  // values and tangents (per unit of t) per keyframe
  };
  Camera base_;
  int frames_ = 1;
  std::vector<double> t_;  // keyframe times
  Channel3 eyeC_, targetC_, upC_;
  std::vector<double> fov_, fovM_;
};

}  // namespace svo::runtime
