// svo/runtime/camera.h
// Brief (API): a pinhole camera in the object's world units, and the primary-ray convention every
// backend shares.
#pragma once

#include "svo/format/up_axis.h"
#include "svo/runtime/object.h"

#include <glm/vec2.hpp>
#include <glm/vec3.hpp>

#include <cstdint>
#include <limits>
#include <string>

namespace svo::runtime {

inline constexpr std::uint32_t kMaxImageSide = 16384;        // pixels, per axis
inline constexpr std::uint64_t kMaxImagePixels = 1ull << 26;  // 8192 x 8192

// Eye, target and up in world units; vertical field of view in degrees (0 < fov < 180);
// image size in pixels (1 .. kMaxImageSide per side, at most kMaxImagePixels in all).
enum class Projection { Perspective, Orthographic };
const char* projectionName(Projection p);  // "perspective", "orthographic"

// The projection fields after `height` default to the classic symmetric pinhole with no
// near/far clipping, so a Camera{eye, target, up, fov, w, h} renders as it always did.
//  - Orthographic: ortho_height is the full image height in world units (fov_deg unused); rays
//    are parallel to the view axis and start on the eye plane.
//  - near_depth / far_depth: view-axis depth range a ray may hit (near >= 0, far > near; far may
//    be +infinity). Window depth (DepthMode::Window) needs near > 0 for perspective.
//  - shift_x / shift_y: off-centre projection, the principal point moved by this many pixels
//    (+x right, +y up), the image window sliding with it (an asymmetric frustum).
//  - jitter_x / jitter_y: sub-pixel offset of every pixel's sample position, in pixels (+x
//    right, +y DOWN, i.e. image rows), e.g. a TAA sequence in [-0.5, 0.5].
struct Camera {
  glm::dvec3 eye{0.0, 0.0, 1.0};
  glm::dvec3 target{0.0, 0.0, 0.0};
  glm::dvec3 up{0.0, 1.0, 0.0};
  double fov_deg = 45.0;
  std::uint32_t width = 640;
  std::uint32_t height = 480;
  Projection projection = Projection::Perspective;
  double ortho_height = 1.0;
  double near_depth = 0.0;
  double far_depth = std::numeric_limits<double>::infinity();
  double shift_x = 0.0, shift_y = 0.0;
  double jitter_x = 0.0, jitter_y = 0.0;
};

// Ok when the camera is usable, else InvalidArgument with one sentence naming the bad field.
Error validateCamera(const Camera& camera);

// The camera's orthonormal basis and the per-pixel ray rule. Pixel (x, y), with y = 0 the top
// row, shoots the ray eye + t * d where
//   d = forward + ((x + 0.5) / W * 2 - 1) * tan(fov/2) * (W/H) * right
//               + (1 - (y + 0.5) / H * 2) * tan(fov/2) * upOrtho,
// so d has a forward component of exactly 1 and the ray parameter t IS the linear depth along
// the view axis (distance from the eye's image plane), in world units.
//
// The general form (every projection; the classic camera is the case shift = jitter = 0):
//   sx = ((x + 0.5 + jitter_x) / W * 2 - 1) * tan_half_fov_y * aspect + shift_x
//   sy = (1 - (y + 0.5 + jitter_y) / H * 2) * tan_half_fov_y + shift_y
//   perspective:  origin = eye,                          d = forward + sx * right + sy * up
//   orthographic: origin = eye + sx * right + sy * up,   d = forward
// with shift_x/y here in view-plane units (the pixel shift of Camera times 2 tan / H), and for
// orthographic tan_half_fov_y = half the image height in world units. The basis need not be
// orthonormal: an instance's object-space basis (scene.h) is this basis mapped by the inverse
// of its transform (points for eye, vectors for forward/right/up), which keeps the ray
// parameter t, so t is the world view depth in every space.
struct CameraBasis {
  glm::vec3 eye{0.0f};
  glm::vec3 forward{0.0f, 0.0f, -1.0f};
  glm::vec3 right{1.0f, 0.0f, 0.0f};
  glm::vec3 up{0.0f, 1.0f, 0.0f};
  float tan_half_fov_y = 1.0f;
  float aspect = 1.0f;  // width / height
  std::uint32_t width = 1;
  std::uint32_t height = 1;
  Projection projection = Projection::Perspective;
  float shift_x = 0.0f, shift_y = 0.0f;    // view-plane units (above)
  float jitter_x = 0.0f, jitter_y = 0.0f;  // pixels
  float near_depth = 0.0f;                                       // rays hit t in [near, far]
  float far_depth = std::numeric_limits<float>::infinity();
  // The projection matrix's depth row (column-major P[10], P[14], the OpenGL convention
  // z_clip = proj_zz * z_view + proj_zw, z_view = -t) for DepthMode::Window; set by
  // cameraBasis (glm::perspective / glm::ortho of near and far; infinite far: -1, -2 near) and
  // taken as given by basisFromMatrices. Both 0 when no window depth can be formed (near 0).
  float proj_zz = 0.0f, proj_zw = 0.0f;
  glm::vec3 rayDirection(std::uint32_t x, std::uint32_t y) const;
  glm::vec3 rayOrigin(std::uint32_t x, std::uint32_t y) const;
  // (sx, sy) above at pixel-centre coordinates (x, y), which may lie outside the image (the
  // tile beam's frustum reaches one pixel beyond its tile).
  glm::vec2 viewPlane(float x, float y) const;
  bool orthographic() const { return projection == Projection::Orthographic; }
};
// The camera must be valid (validateCamera empty).
CameraBasis cameraBasis(const Camera& camera);

// ---- Matrices (an engine's camera) ----------------------------------------------------------
// A basis from an OpenGL-convention view matrix (world -> eye, camera looking down -z) and
// projection matrix (glm::perspective / frustum / ortho or any matrix of those shapes:
// perspective when P[11] = -1 and P[15] = 0, orthographic when P[3] = P[7] = P[11] = 0 and
// P[15] = 1; off-centre entries P[8], P[9] (perspective) or P[12], P[13] (orthographic)
// become the shift, which is also where a TAA jitter put into the matrix goes), both
// column-major float[16] as glm::value_ptr gives them, for a width x height image. Near and
// far follow from the matrix (reversed-Z and infinite-far matrices included: whichever of the
// two planes is nearer is near). Empty on success, else one sentence (a singular or sheared view
// matrix, a projection of another shape, non-finite entries, a bad image size), code InvalidArgument.
// `clip` says which clip-space depth range the matrix was made for (GL's default [-1, 1], or
// [0, 1] for glClipControl(..., GL_ZERO_TO_ONE) and most reversed-Z setups): near and far are
// where z_ndc reaches its two ends.
enum class ClipDepth { NegativeOneToOne, ZeroToOne };
Error basisFromMatrices(const float view[16], const float projection[16], std::uint32_t width, std::uint32_t height,
                        CameraBasis* out, ClipDepth clip = ClipDepth::NegativeOneToOne);

// ---- Depth output --------------------------------------------------------------------------
// Linear: the view-axis depth t (world units; +infinity on background), as Frame::depth has
// always been. Window: what OpenGL writes to a depth buffer for the same projection,
// z_ndc = (proj_zz * -t + proj_zw) / w_clip (w_clip = t perspective, 1 orthographic), then
// z_window = 0.5 * z_ndc + 0.5 (ClipDepth::NegativeOneToOne, GL's default) or z_ndc
// (ClipDepth::ZeroToOne, glClipControl(GL_LOWER_LEFT, GL_ZERO_TO_ONE)); a reversed-Z matrix
// gives reversed values by itself. Background: the far value of the convention (1, or 0 for a
// reversed matrix), i.e. what glClearDepth would hold.
enum class DepthMode { Linear, Window };
float windowDepth(const CameraBasis& basis, float t, ClipDepth clip);
// True when the basis's depth row maps near to a larger window depth than far (reversed Z).
bool reversedDepth(const CameraBasis& basis);

// Rectangle {x0, x1, y0, y1} in pixel-centre coordinates (pixel (i, j) is at (i, j); y down)
// that holds the projection of the box [boxMin, boxMax], plus one pixel of margin. A pixel
// outside it cannot see the box. When part of the box is at or behind the eye plane the
// rectangle is unbounded (+-1e30) and the function returns false. Shared by every backend so
// that all of them skip exactly the same pixels.
bool projectedPixelRect(const CameraBasis& basis, const glm::vec3& boxMin, const glm::vec3& boxMax, float rect[4]);

// ---- The default view (docs/RUNTIME.md, "Default camera") ------------------------------------
// Every CLI, test helper and benchmark that does not place the camera itself uses this rule, and
// the GL backend takes its camera from them, so all renderers show an object the same way.
//
// The up axis (format::UpAxis: recorded by svo-bake in the .svo metadata, from the source format
// or --up-axis; files without it are +y) picks a frame: up U, front F (the side the object is
// expected to face) and right R = U x F, a proper rotation of the glTF frame (+y up, front +z):
//   +y: F +z, R +x    -y: F -z, R +x    +z: F -y, R +x    -z: F +y, R +x
//   +x: F +z, R -y    -x: F +z, R +y
// The view direction (from the object toward the eye) is the three-quarter view
//   cos(elevation) * (cos(azimuth) * F + sin(azimuth) * R) + sin(elevation) * U
// with azimuth 45 degrees (from the front toward the right) and elevation 30 degrees: front,
// side and top all visible, no axis-aligned face seen edge-on (each axis has a component of at
// least 0.5), the front dominating the top.
using format::UpAxis;
inline constexpr double kDefaultAzimuthDeg = 45.0;
inline constexpr double kDefaultElevationDeg = 30.0;
// Fraction of the limiting image axis (the one the bounds fill first) that the projected bounds
// box spans in the default framing: 5% margin on each side.
inline constexpr double kDefaultFill = 0.9;

glm::dvec3 upAxisVector(UpAxis up);  // unit
glm::dvec3 frontVector(UpAxis up);   // unit, perpendicular to upAxisVector(up)
// Unit vector from the object toward the eye of the default view.
glm::dvec3 defaultViewDirection(UpAxis up);

// The camera looking along -viewDir (viewDir: from the object toward the eye, not parallel to
// `up`) with up vector `up`, placed at the smallest distance at which all 8 corners of `bounds`
// project inside the image, and shifted sideways so that the projected box is centred: it spans
// exactly `fill` (0 < fill <= 1) of the image along the limiting axis and is centred on both.
// The target is the point of the optical axis at the depth of the box centre (the box centre
// itself when the projection is symmetric). The eye stays outside the bounding sphere (its
// distance to the target is at least half the box diagonal): at wide fields of view (about 80
// degrees and more) the fit alone could put the eye on a corner of a flat box, and there the
// projected box fills less than `fill`. Solved per corner: |x_c| <= fill * tan(fov_x / 2) *
// z_c for every corner and both axes is linear in the eye position, which gives the depth in
// closed form; the sideways offset is found by bisection. Empty bounds (zero extent) are framed
// as a cube of side 1 around their centre.
Camera framedAlong(const Bounds& bounds, std::uint32_t width, std::uint32_t height, double fov_deg,
                   const glm::dvec3& viewDir, const glm::dvec3& up, double fill = kDefaultFill);

// The default view: framedAlong(bounds, ..., defaultViewDirection(up), upAxisVector(up)).
Camera defaultCamera(const Bounds& bounds, std::uint32_t width, std::uint32_t height,
                     double fov_deg = 45.0, UpAxis up = UpAxis::PosY);
// Distance from the default camera's eye to its target (same rule as defaultCamera).
double framingDistance(const Bounds& bounds, std::uint32_t width, std::uint32_t height,
                       double fov_deg, UpAxis up = UpAxis::PosY);

// The view every renderer used before the three-quarter default: from the +z side toward -z at
// the centre of `bounds`, up +y, at sphereFramingDistance. Kept for tests and benchmarks whose
// figures were measured in that setting and are not about the default view.
Camera frontCamera(const Bounds& bounds, std::uint32_t width, std::uint32_t height, double fov_deg = 45.0);
// Distance at which the bounds' enclosing sphere just fits the smaller of the two fields of
// view: the object stays inside the frame from every direction (svo-render's orbit uses it).
double sphereFramingDistance(const Bounds& bounds, std::uint32_t width, std::uint32_t height, double fov_deg);

// The camera of svo-render's (and svo-reference's) camera flags. Without `eye` and `target`:
// defaultCamera(bounds, ..., upAxis). With `target` only: the eye along the default view
// direction from it, at framingDistance. With `eye` only: looking at the centre of `bounds`.
// `up` (when non-null) replaces the up vector, which is otherwise upAxisVector(upAxis). The
// result is not validated (call validateCamera).
Camera framedCamera(const Bounds& bounds, std::uint32_t width, std::uint32_t height, double fov_deg,
                    const glm::dvec3* eye, const glm::dvec3* target, const glm::dvec3* up,
                    UpAxis upAxis = UpAxis::PosY);

}  // namespace svo::runtime
