// Camera validation, basis and the default framing rule.
#include "svo/runtime/camera.h"

#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>
#include <limits>

namespace svo::runtime {

namespace {
bool finite(const glm::dvec3& v) { return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z); }
constexpr double kPi = 3.14159265358979323846;
}  // namespace

Error validateCamera(const Camera& c) {
  if (c.width < 1 || c.width > kMaxImageSide)
    return Error::make(ErrorCode::InvalidArgument,
                       "image width " + std::to_string(c.width) + " is outside 1.." + std::to_string(kMaxImageSide));
  if (c.height < 1 || c.height > kMaxImageSide)
    return Error::make(ErrorCode::InvalidArgument,
                       "image height " + std::to_string(c.height) + " is outside 1.." + std::to_string(kMaxImageSide));
  if (static_cast<std::uint64_t>(c.width) * c.height > kMaxImagePixels)
    return Error::make(ErrorCode::InvalidArgument, "image of " + std::to_string(c.width) + "x" +
                                                       std::to_string(c.height) + " pixels exceeds " +
                                                       std::to_string(kMaxImagePixels) + " pixels");
  if (c.projection != Projection::Perspective && c.projection != Projection::Orthographic)
    return Error::make(ErrorCode::InvalidArgument, "projection must be perspective or orthographic");
  if (c.projection == Projection::Perspective) {
    if (!std::isfinite(c.fov_deg) || !(c.fov_deg >= 0.01) || !(c.fov_deg <= 179.0))
      return Error::make(ErrorCode::InvalidArgument, "vertical field of view must be between 0.01 and 179 degrees");
  } else if (!std::isfinite(c.ortho_height) || !(c.ortho_height > 0.0) || !(c.ortho_height <= 1e30)) {
    return Error::make(ErrorCode::InvalidArgument, "orthographic image height must be finite and positive");
  }
  if (!std::isfinite(c.near_depth) || !(c.near_depth >= 0.0) || !(c.near_depth < 1e30))
    return Error::make(ErrorCode::InvalidArgument, "near depth must be finite and >= 0");
  if (std::isnan(c.far_depth) || !(c.far_depth > c.near_depth))
    return Error::make(ErrorCode::InvalidArgument,
                       "far depth must be greater than the near depth (it may be infinite)");
  for (double v : {c.shift_x, c.shift_y, c.jitter_x, c.jitter_y})
    if (!std::isfinite(v) || !(std::fabs(v) <= 1e6))
      return Error::make(ErrorCode::InvalidArgument, "projection shift and jitter must be finite pixel offsets");
  if (!finite(c.eye) || !finite(c.target) || !finite(c.up))
    return Error::make(ErrorCode::InvalidArgument, "eye, target and up must be finite");
  const glm::dvec3 f = c.target - c.eye;
  const double len = glm::length(f);
  if (!(len > 1e-9 * std::max(1.0, glm::length(c.eye))))
    return Error::make(ErrorCode::InvalidArgument, "eye and target coincide");
  const double ul = glm::length(c.up);
  if (!(ul > 0.0)) return Error::make(ErrorCode::InvalidArgument, "up vector is zero");
  const double s = glm::length(glm::cross(f / len, c.up / ul));
  if (!(s > 1e-6)) return Error::make(ErrorCode::InvalidArgument, "up vector is parallel to the view direction");
  return {};
}

CameraBasis cameraBasis(const Camera& c) {
  const glm::dvec3 f = glm::normalize(c.target - c.eye);
  const glm::dvec3 r = glm::normalize(glm::cross(f, c.up));
  const glm::dvec3 u = glm::cross(r, f);
  CameraBasis b;
  b.eye = glm::vec3(c.eye);
  b.forward = glm::vec3(f);
  b.right = glm::vec3(r);
  b.up = glm::vec3(u);
  b.tan_half_fov_y = static_cast<float>(std::tan(c.fov_deg * kPi / 360.0));
  b.aspect = static_cast<float>(static_cast<double>(c.width) / static_cast<double>(c.height));
  b.width = c.width;
  b.height = c.height;
  b.projection = c.projection;
  const bool ortho = c.projection == Projection::Orthographic;
  const double tanY = ortho ? 0.5 * c.ortho_height : std::tan(c.fov_deg * kPi / 360.0);
  if (ortho) b.tan_half_fov_y = static_cast<float>(tanY);
  // A shift of k pixels moves the window by k / (H / 2) of the half height.
  b.shift_x = static_cast<float>(c.shift_x * 2.0 * tanY / static_cast<double>(c.height));
  b.shift_y = static_cast<float>(c.shift_y * 2.0 * tanY / static_cast<double>(c.height));
  b.jitter_x = static_cast<float>(c.jitter_x);
  b.jitter_y = static_cast<float>(c.jitter_y);
  b.near_depth = static_cast<float>(c.near_depth);
  b.far_depth = static_cast<float>(c.far_depth);
  // The depth row of glm::perspective / glm::ortho (right-handed, clip z in [-1, 1]).
  const double n = c.near_depth, fa = c.far_depth;
  if (ortho) {
    if (std::isfinite(fa)) {
      b.proj_zz = static_cast<float>(-2.0 / (fa - n));
      b.proj_zw = static_cast<float>(-(fa + n) / (fa - n));
    }
  } else if (n > 0.0) {
    if (std::isfinite(fa)) {
      b.proj_zz = static_cast<float>(-(fa + n) / (fa - n));
      b.proj_zw = static_cast<float>(-2.0 * fa * n / (fa - n));
    } else {
      b.proj_zz = -1.0f;
      b.proj_zw = static_cast<float>(-2.0 * n);
    }
  }
  return b;
}

const char* projectionName(Projection p) {
  return p == Projection::Orthographic ? "orthographic" : "perspective";
}

// With shift = jitter = 0 these are the classic pinhole's float operations exactly (adding a
// zero changes no value), so images rendered before the general projection stay identical.
glm::vec2 CameraBasis::viewPlane(float x, float y) const {
  const float sx = ((x + 0.5f + jitter_x) / static_cast<float>(width) * 2.0f - 1.0f) * tan_half_fov_y * aspect + shift_x;
  const float sy = (1.0f - (y + 0.5f + jitter_y) / static_cast<float>(height) * 2.0f) * tan_half_fov_y + shift_y;
  return {sx, sy};
}

glm::vec3 CameraBasis::rayDirection(std::uint32_t x, std::uint32_t y) const {
  if (projection == Projection::Orthographic) return forward;
  const glm::vec2 s = viewPlane(static_cast<float>(x), static_cast<float>(y));
  return forward + s.x * right + s.y * up;
}

glm::vec3 CameraBasis::rayOrigin(std::uint32_t x, std::uint32_t y) const {
  if (projection != Projection::Orthographic) return eye;
  const glm::vec2 s = viewPlane(static_cast<float>(x), static_cast<float>(y));
  return eye + s.x * right + s.y * up;
}

namespace {
bool allFinite(const float* m, int n) {
  for (int i = 0; i < n; ++i)
    if (!std::isfinite(m[i])) return false;
  return true;
}
// Ray parameter t at which the depth row gives z_ndc = z (perspective: z = -P10 + P14 / t;
// orthographic: z = -P10 t + P14); +infinity where the plane is at infinity.
double planeDepth(bool ortho, double zz, double zw, double z) {
  if (ortho) return zz == 0.0 ? std::numeric_limits<double>::infinity() : (zw - z) / zz;
  const double den = z + zz;
  return den == 0.0 ? std::numeric_limits<double>::infinity() : zw / den;
}
}  // namespace

Error basisFromMatrices(const float view[16], const float proj[16], std::uint32_t width, std::uint32_t height,
                        CameraBasis* out, ClipDepth clip) {
  if (!view || !proj || !out)
    return Error::make(ErrorCode::InvalidArgument, "view and projection matrices are required");
  if (width < 1 || width > kMaxImageSide || height < 1 || height > kMaxImageSide ||
      static_cast<std::uint64_t>(width) * height > kMaxImagePixels)
    return Error::make(ErrorCode::InvalidArgument, "image of " + std::to_string(width) + "x" + std::to_string(height) +
                                                       " pixels is outside 1.." + std::to_string(kMaxImageSide) +
                                                       " per side and " + std::to_string(kMaxImagePixels) + " in all");
  if (!allFinite(view, 16) || !allFinite(proj, 16))
    return Error::make(ErrorCode::InvalidArgument, "view and projection matrices must be finite");
  if (view[3] != 0.0f || view[7] != 0.0f || view[11] != 0.0f || view[15] != 1.0f)
    return Error::make(ErrorCode::InvalidArgument, "view matrix is not affine (its last row must be 0 0 0 1)");
  // Rows of the rotation part: right, up, and back (the camera looks down -z).
  const glm::dvec3 r(view[0], view[4], view[8]), u(view[1], view[5], view[9]), k(view[2], view[6], view[10]);
  const double err = std::max({std::fabs(glm::dot(r, r) - 1.0), std::fabs(glm::dot(u, u) - 1.0),
                               std::fabs(glm::dot(k, k) - 1.0), std::fabs(glm::dot(r, u)),
                               std::fabs(glm::dot(r, k)), std::fabs(glm::dot(u, k))});
  if (!(err < 1e-4))
    return Error::make(ErrorCode::InvalidArgument,
                       "view matrix must be a rotation and a translation (no scale or shear)");
  if (!(glm::dot(glm::cross(r, u), k) > 0.0))
    return Error::make(ErrorCode::InvalidArgument, "view matrix must not mirror (its rotation has determinant -1)");
  const glm::dvec3 t(view[12], view[13], view[14]);
  const glm::dvec3 eye = -(t.x * r + t.y * u + t.z * k);

  CameraBasis b;
  const bool persp = proj[11] == -1.0f && proj[15] == 0.0f && proj[3] == 0.0f && proj[7] == 0.0f &&
                     proj[12] == 0.0f && proj[13] == 0.0f;
  const bool ortho = proj[3] == 0.0f && proj[7] == 0.0f && proj[11] == 0.0f && proj[15] == 1.0f;
  if (!persp && !ortho)
    return Error::make(ErrorCode::InvalidArgument,
                       "projection matrix is neither perspective (P[11] = -1, P[15] = 0) nor orthographic (P[11] = 0, "
                       "P[15] = 1)");
  if (proj[1] != 0.0f || proj[2] != 0.0f || proj[4] != 0.0f || proj[6] != 0.0f)
    return Error::make(ErrorCode::InvalidArgument, "projection matrix has a rotated or skewed image plane");
  if (!(proj[0] > 0.0f) || !(proj[5] > 0.0f))
    return Error::make(ErrorCode::InvalidArgument,
                       "projection matrix flips or collapses the image (P[0] and P[5] must be > 0)");
  if (persp ? proj[14] == 0.0f : proj[10] == 0.0f)
    return Error::make(ErrorCode::InvalidArgument, "projection matrix has no depth range (P[10] or P[14] is 0)");
  b.projection = persp ? Projection::Perspective : Projection::Orthographic;
  b.eye = glm::vec3(eye);
  b.right = glm::vec3(r);
  b.up = glm::vec3(u);
  b.forward = glm::vec3(-k);
  b.width = width;
  b.height = height;
  const double p0 = proj[0], p5 = proj[5];
  b.tan_half_fov_y = static_cast<float>(1.0 / p5);
  b.aspect = static_cast<float>(p5 / p0);
  if (persp) {
    b.shift_x = static_cast<float>(proj[8] / p0);
    b.shift_y = static_cast<float>(proj[9] / p5);
  } else {
    b.shift_x = static_cast<float>(-proj[12] / p0);
    b.shift_y = static_cast<float>(-proj[13] / p5);
  }
  b.proj_zz = proj[10];
  b.proj_zw = proj[14];
  const double lo = clip == ClipDepth::ZeroToOne ? 0.0 : -1.0;
  double ta = planeDepth(ortho, proj[10], proj[14], lo), tb = planeDepth(ortho, proj[10], proj[14], 1.0);
  if (std::isnan(ta) || std::isnan(tb))
    return Error::make(ErrorCode::InvalidArgument, "projection matrix gives no depth range");
  if (ta > tb) std::swap(ta, tb);
  if (persp && !(ta > 0.0))
    return Error::make(ErrorCode::InvalidArgument, "projection matrix puts the near plane at or behind the eye");
  if (!(tb > ta)) return Error::make(ErrorCode::InvalidArgument, "projection matrix has an empty depth range");
  b.near_depth = static_cast<float>(std::max(0.0, ta));
  b.far_depth = static_cast<float>(tb);
  *out = b;
  return {};
}

float windowDepth(const CameraBasis& basis, float t, ClipDepth clip) {
  if (!(t < std::numeric_limits<float>::infinity())) return reversedDepth(basis) ? 0.0f : 1.0f;
  const float zc = basis.proj_zz * -t + basis.proj_zw;
  const float zn = basis.orthographic() ? zc : zc / t;
  return clip == ClipDepth::ZeroToOne ? zn : 0.5f * zn + 0.5f;
}

bool reversedDepth(const CameraBasis& basis) {
  // d z_ndc / dt: perspective -P14 / t^2, orthographic -P10; negative means reversed.
  return basis.orthographic() ? basis.proj_zz > 0.0f : basis.proj_zw > 0.0f;
}

glm::dvec3 upAxisVector(UpAxis up) {
  switch (up) {
    case UpAxis::PosX: return {1, 0, 0};
    case UpAxis::NegX: return {-1, 0, 0};
    case UpAxis::PosY: return {0, 1, 0};
    case UpAxis::NegY: return {0, -1, 0};
    case UpAxis::PosZ: return {0, 0, 1};
    case UpAxis::NegZ: return {0, 0, -1};
  }
  return {0, 1, 0};
}

glm::dvec3 frontVector(UpAxis up) {
  switch (up) {
    case UpAxis::PosX: return {0, 0, 1};
    case UpAxis::NegX: return {0, 0, 1};
    case UpAxis::PosY: return {0, 0, 1};
    case UpAxis::NegY: return {0, 0, -1};
    case UpAxis::PosZ: return {0, -1, 0};
    case UpAxis::NegZ: return {0, 1, 0};
  }
  return {0, 0, 1};
}

glm::dvec3 defaultViewDirection(UpAxis up) {
  const glm::dvec3 u = upAxisVector(up), f = frontVector(up), r = glm::cross(u, f);
  const double az = kDefaultAzimuthDeg * kPi / 180.0, el = kDefaultElevationDeg * kPi / 180.0;
  return glm::normalize(std::cos(el) * (std::cos(az) * f + std::sin(az) * r) + std::sin(el) * u);
}

namespace {
// The box to frame: `bounds`, or a unit cube around its centre when it is empty or not finite.
void framingBox(const Bounds& bounds, glm::dvec3* lo, glm::dvec3* hi) {
  *lo = glm::dvec3(bounds.min);
  *hi = glm::dvec3(bounds.max);
  const glm::dvec3 e = *hi - *lo;
  const double len = glm::length(e);
  if (!(len > 0.0) || !std::isfinite(len) || !(e.x >= 0 && e.y >= 0 && e.z >= 0)) {
    glm::dvec3 c = 0.5 * (*lo + *hi);
    if (!finite(c)) c = glm::dvec3(0.0);
    *lo = c - 0.5;
    *hi = c + 0.5;
  }
}

// The offset o along one image axis that centres the projections (a_i - o) / z_i of the corners:
// max + min = 0. The sum falls strictly as o grows, from >= 0 at o = min a to <= 0 at o = max a.
double centringOffset(const double a[8], const double z[8]) {
  double lo = a[0], hi = a[0];
  for (int i = 1; i < 8; ++i) {
    lo = std::min(lo, a[i]);
    hi = std::max(hi, a[i]);
  }
  for (int it = 0; it < 200 && hi > lo; ++it) {
    const double o = 0.5 * (lo + hi);
    if (o <= lo || o >= hi) break;
    double mx = -1e300, mn = 1e300;
    for (int i = 0; i < 8; ++i) {
      const double s = (a[i] - o) / z[i];
      mx = std::max(mx, s);
      mn = std::min(mn, s);
    }
    if (mx + mn > 0.0) lo = o;
    else hi = o;
  }
  return 0.5 * (lo + hi);
}
}  // namespace

Camera framedAlong(const Bounds& bounds, std::uint32_t width, std::uint32_t height, double fov_deg,
                   const glm::dvec3& viewDir, const glm::dvec3& up, double fill) {
  Camera c;
  c.width = width;
  c.height = height;
  c.fov_deg = fov_deg;
  c.up = up;
  glm::dvec3 lo, hi;
  framingBox(bounds, &lo, &hi);
  const glm::dvec3 centre = 0.5 * (lo + hi);
  // The camera basis of cameraBasis(): forward, right, orthogonal up.
  const glm::dvec3 f = -glm::normalize(viewDir);
  const glm::dvec3 r = glm::normalize(glm::cross(f, up));
  const glm::dvec3 u = glm::cross(r, f);
  const double tanY = std::tan(fov_deg * kPi / 360.0);
  const double tanX = tanY * static_cast<double>(width) / static_cast<double>(std::max<std::uint32_t>(height, 1));
  const double m = std::min(1.0, std::max(1e-3, fill));
  // Corners relative to the centre, in (r, u, f) coordinates; the eye is centre + ex r + ey u +
  // ez f with ez < 0. |px - ex| <= m tanX (pz - ez) for all corners gives, summing the two
  // one-sided bounds, ez <= -(max(px - m tanX pz) + max(-px - m tanX pz)) / (2 m tanX).
  double px[8], py[8], pz[8];
  double ax = -1e300, bx = -1e300, ay = -1e300, by = -1e300, nearest = 1e300;
  for (unsigned k = 0; k < 8; ++k) {
    const glm::dvec3 p = glm::dvec3((k & 1u) ? hi.x : lo.x, (k & 2u) ? hi.y : lo.y, (k & 4u) ? hi.z : lo.z) - centre;
    px[k] = glm::dot(p, r);
    py[k] = glm::dot(p, u);
    pz[k] = glm::dot(p, f);
    ax = std::max(ax, px[k] - m * tanX * pz[k]);
    bx = std::max(bx, -px[k] - m * tanX * pz[k]);
    ay = std::max(ay, py[k] - m * tanY * pz[k]);
    by = std::max(by, -py[k] - m * tanY * pz[k]);
    nearest = std::min(nearest, pz[k]);
  }
  double ez = std::min(-(ax + bx) / (2.0 * m * tanX), -(ay + by) / (2.0 * m * tanY));
  // Never inside the bounding sphere: at wide fields of view the fit alone can put the eye on a
  // corner of a flat box (every corner still "inside" the frame, seen from zero distance).
  ez = std::min(ez, -0.5 * glm::length(hi - lo));
  // And every corner strictly in front of the eye.
  ez = std::min(ez, nearest - 1e-6 * glm::length(hi - lo));
  double zk[8];
  for (unsigned k = 0; k < 8; ++k) zk[k] = pz[k] - ez;
  const double ex = centringOffset(px, zk), ey = centringOffset(py, zk);
  c.target = centre + ex * r + ey * u;
  c.eye = c.target + ez * f;
  return c;
}

Camera defaultCamera(const Bounds& bounds, std::uint32_t width, std::uint32_t height, double fov_deg, UpAxis up) {
  return framedAlong(bounds, width, height, fov_deg, defaultViewDirection(up), upAxisVector(up));
}

double framingDistance(const Bounds& bounds, std::uint32_t width, std::uint32_t height, double fov_deg,
                       UpAxis up) {
  const Camera c = defaultCamera(bounds, width, height, fov_deg, up);
  return glm::length(c.eye - c.target);
}

double sphereFramingDistance(const Bounds& bounds, std::uint32_t width, std::uint32_t height, double fov_deg) {
  double r = 0.5 * glm::length(glm::dvec3(bounds.extent()));
  if (!(r > 0.0) || !std::isfinite(r)) r = 1.0;
  const double halfY = fov_deg * kPi / 360.0;
  const double aspect = static_cast<double>(width) / static_cast<double>(std::max<std::uint32_t>(height, 1));
  const double halfX = std::atan(std::tan(halfY) * aspect);
  return r / std::sin(std::min(halfX, halfY));
}

Camera frontCamera(const Bounds& bounds, std::uint32_t width, std::uint32_t height, double fov_deg) {
  Camera c;
  c.width = width;
  c.height = height;
  c.fov_deg = fov_deg;
  const glm::dvec3 centre(bounds.center());
  c.target = centre;
  c.eye = centre + glm::dvec3(0.0, 0.0, sphereFramingDistance(bounds, width, height, fov_deg));
  c.up = glm::dvec3(0.0, 1.0, 0.0);
  return c;
}

Camera framedCamera(const Bounds& bounds, std::uint32_t width, std::uint32_t height, double fov_deg,
                    const glm::dvec3* eye, const glm::dvec3* target, const glm::dvec3* up, UpAxis upAxis) {
  Camera c = defaultCamera(bounds, width, height, fov_deg, upAxis);
  if (target && !eye) {
    const double d = glm::length(c.eye - c.target);
    c.target = *target;
    c.eye = c.target + defaultViewDirection(upAxis) * d;
  } else if (eye) {
    c.eye = *eye;
    c.target = target ? *target : glm::dvec3(bounds.center());
  }
  if (up) c.up = *up;
  return c;
}

bool projectedPixelRect(const CameraBasis& basis, const glm::vec3& boxMin, const glm::vec3& boxMax, float rect[4]) {
  rect[0] = -1e30f;
  rect[1] = 1e30f;
  rect[2] = -1e30f;
  rect[3] = 1e30f;
  const float W = static_cast<float>(basis.width), H = static_cast<float>(basis.height);
  float x0 = 1e30f, x1 = -1e30f, y0 = 1e30f, y1 = -1e30f;
  for (unsigned corner = 0; corner < 8; ++corner) {
    const glm::vec3 c((corner & 1u) ? boxMax.x : boxMin.x, (corner & 2u) ? boxMax.y : boxMin.y,
                      (corner & 4u) ? boxMax.z : boxMin.z);
    const glm::vec3 v = c - basis.eye;
    float sx, sy;
    if (basis.orthographic()) {
      sx = (glm::dot(v, basis.right) - basis.shift_x) / (basis.tan_half_fov_y * basis.aspect);
      sy = (glm::dot(v, basis.up) - basis.shift_y) / basis.tan_half_fov_y;
    } else {
      const float z = glm::dot(v, basis.forward);
      if (!(z > 1e-6f * (1.0f + glm::length(v)))) return false;
      sx = (glm::dot(v, basis.right) / z - basis.shift_x) / (basis.tan_half_fov_y * basis.aspect);
      sy = (glm::dot(v, basis.up) / z - basis.shift_y) / basis.tan_half_fov_y;
    }
    const float px = (sx + 1.0f) * 0.5f * W - 0.5f - basis.jitter_x;
    const float py = (1.0f - sy) * 0.5f * H - 0.5f - basis.jitter_y;
    x0 = std::min(x0, px);
    x1 = std::max(x1, px);
    y0 = std::min(y0, py);
    y1 = std::max(y1, py);
  }
  rect[0] = x0 - 1.0f;
  rect[1] = x1 + 1.0f;
  rect[2] = y0 - 1.0f;
  rect[3] = y1 + 1.0f;
  return true;
}

}  // namespace svo::runtime
