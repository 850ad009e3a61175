// Camera paths of the fly-throughs (svo-render and svo-reference --path): the built-in dolly and
// orbit, and keyframe files.
#include "svo/runtime/camera_path.h"

#include "json_internal.h"

#include <glm/geometric.hpp>
#include <nlohmann/json.hpp>
#include <sys/stat.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>
#include <utility>

namespace svo::runtime {

namespace {
constexpr double kPi = 3.14159265358979323846;
}

bool parseCameraPath(std::string_view s, CameraPath* out) {
  if (s == "dolly") *out = CameraPath::Dolly;
  else if (s == "orbit") *out = CameraPath::Orbit;
  else return false;
  return true;
}

Camera pathCamera(const Camera& base, const Bounds& bounds, CameraPath path, int k, int n, UpAxis up) {
  const double fov = base.fov_deg;
  const double frameDist = framingDistance(bounds, base.width, base.height, fov, up);
  // The orbit turns the view: it keeps the whole bounding sphere's distance so that no direction
  // of the turn clips the object.
  const double orbitDist = sphereFramingDistance(bounds, base.width, base.height, fov);
  const double radius = 0.5 * glm::length(glm::dvec3(bounds.extent()));
  const double tanHalf = std::tan(fov * kPi / 360.0);
  glm::dvec3 axis = base.eye - base.target;
  axis = glm::length(axis) > 0 ? glm::normalize(axis) : glm::dvec3(0, 0, 1);
  const double u = n > 1 ? static_cast<double>(k) / static_cast<double>(n - 1) : 0.0;
  Camera cam = base;
  if (path == CameraPath::Dolly) {
    const double farDist = std::max(frameDist * 1.01, radius * static_cast<double>(base.height) / (4.0 * tanHalf));
    const double d = farDist * std::pow(frameDist / farDist, u);
    cam.eye = cam.target + axis * d;
  } else {
    const double theta = 2.0 * kPi * static_cast<double>(k) / static_cast<double>(n);
    const glm::dvec3 upn = glm::normalize(cam.up);
    const glm::dvec3 a0 = glm::normalize(axis - upn * glm::dot(axis, upn));
    const glm::dvec3 a1 = glm::cross(upn, a0);
    const double d = orbitDist * std::pow(2.0, 1.0 + std::sin(2.0 * theta));
    cam.eye = cam.target + (a0 * std::cos(theta) + a1 * std::sin(theta)) * d + upn * (glm::dot(axis, upn) * d);
  }
  return cam;
}

// ---- Keyframe paths ---------------------------------------------------------------------------
// The file is read with nlohmann::json (private to the runtime, as in scene_file.cpp); the checks
// and messages follow the scene file's: every value checked before use, the file and the JSON
// path in every message, unknown keys refused.

namespace {

using json = nlohmann::json;
using json_detail::typeName;

constexpr int kMaxDepth = 32;  // the format nests 4 deep; "extras" may nest a little more

Error invalid(const std::string& file, const std::string& where, const std::string& why) {
  return Error::make(ErrorCode::InvalidFile, file + ": " + where + ": " + why);
}

std::string vecText(const glm::dvec3& v) {
  char buf[96];
  std::snprintf(buf, sizeof buf, "%.9g,%.9g,%.9g", v.x, v.y, v.z);
  return buf;
}

Error parseVec3(const std::string& file, const std::string& where, const json& v, glm::dvec3* out) {
  if (!v.is_array()) return invalid(file, where, std::string("must be an array of 3 numbers, not ") + typeName(v));
  if (v.size() != 3) return invalid(file, where, "has " + std::to_string(v.size()) + " values, not 3 (x, y, z)");
  for (std::size_t i = 0; i < 3; ++i) {
    const std::string at = where + "[" + std::to_string(i) + "]";
    if (!v[i].is_number()) return invalid(file, at, std::string("must be a number, not ") + typeName(v[i]));
    const double d = v[i].get<double>();
    // (JSON has no infinities or NaN: the parser refuses numbers beyond double range.)
    if (!(std::fabs(d) <= kCameraPathMaxCoordinate)) return invalid(file, at, "is beyond +-1e30");
    (*out)[static_cast<glm::length_t>(i)] = d;
  }
  return {};
}

// A vector perpendicular to f (f non-zero): the up that parseKeyframe checks an up-less keyframe
// with, so that only its eye and target are judged (its up is the caller's, checked by make).
glm::dvec3 perpendicular(const glm::dvec3& f) {
  const glm::dvec3 a = std::fabs(f.x) <= std::fabs(f.y) && std::fabs(f.x) <= std::fabs(f.z) ? glm::dvec3(1, 0, 0)
                       : std::fabs(f.y) <= std::fabs(f.z)                                   ? glm::dvec3(0, 1, 0)
                                                                                            : glm::dvec3(0, 0, 1);
  return glm::cross(f, a);
}

Error parseKeyframe(const std::string& file, const std::string& at, const json& o, CameraKeyframe* k) {
  if (!o.is_object()) return invalid(file, at, std::string("must be an object, not ") + typeName(o));
  if (std::string why = json_detail::unknownKey(o, {"eye", "target", "up", "fov"}); !why.empty())
    return invalid(file, at, why);
  if (!o.contains("eye")) return invalid(file, at + ".eye", "is required");
  if (Error e = parseVec3(file, at + ".eye", o["eye"], &k->eye)) return e;
  if (!o.contains("target")) return invalid(file, at + ".target", "is required");
  if (Error e = parseVec3(file, at + ".target", o["target"], &k->target)) return e;
  if (o.contains("up")) {
    if (Error e = parseVec3(file, at + ".up", o["up"], &k->up)) return e;
    k->has_up = true;
  }
  if (o.contains("fov")) {
    const json& v = o["fov"];
    if (!v.is_number()) return invalid(file, at + ".fov", std::string("must be a number of degrees, not ") + typeName(v));
    const double d = v.get<double>();
    if (!std::isfinite(d) || d < kCameraPathMinFov || d > kCameraPathMaxFov)
      return invalid(file, at + ".fov", "must be between 0.01 and 179 degrees (the CLIs' --fov range)");
    k->fov_deg = d;
    k->has_fov = true;
  }
  Camera c;
  c.eye = k->eye;
  c.target = k->target;
  c.up = k->has_up ? k->up : perpendicular(k->target - k->eye);
  if (std::string why = validateCamera(c).message; !why.empty()) return invalid(file, at, why);
  return {};
}

Error parseRoot(const std::string& file, const json& root, std::vector<CameraKeyframe>* out) {
  if (!root.is_object()) return invalid(file, "(root)", std::string("must be a JSON object, not ") + typeName(root));
  if (std::string why = json_detail::unknownKey(root, {"format", "version", "keyframes"}); !why.empty())
    return invalid(file, "(root)", why);
  if (const auto f = root.find("format"); f != root.end()) {
    if (!f->is_string() || f->get_ref<const std::string&>() != "svo-camera-path")
      return invalid(file, "format", "must be \"svo-camera-path\" when given (this is not a camera path file)");
  }
  if (const auto v = root.find("version"); v != root.end()) {
    if (!v->is_number_integer()) return invalid(file, "version", std::string("must be an integer, not ") + typeName(*v));
    if (v->get<long long>() != 1)
      return invalid(file, "version", std::to_string(v->get<long long>()) + " is not supported (this reader reads version 1)");
  }
  const auto keys = root.find("keyframes");
  if (keys == root.end()) return invalid(file, "keyframes", "is required (an array of 1 or more keyframes)");
  if (!keys->is_array()) return invalid(file, "keyframes", std::string("must be an array, not ") + typeName(*keys));
  if (keys->empty()) return invalid(file, "keyframes", "is empty (a path needs at least 1 keyframe)");
  if (keys->size() > kMaxCameraKeyframes)
    return invalid(file, "keyframes", std::to_string(keys->size()) + " keyframes exceed the limit of " +
                                          std::to_string(kMaxCameraKeyframes));
  std::vector<CameraKeyframe> v(keys->size());
  for (std::size_t i = 0; i < v.size(); ++i)
    if (Error e = parseKeyframe(file, "keyframes[" + std::to_string(i) + "]", (*keys)[i], &v[i])) return e;
  *out = std::move(v);
  return {};
}

// Tangents (per unit of t) of a vector channel: the parabola's derivative inside, the end chord's
// slope at the ends, zero where the value is held (equal at a neighbouring keyframe).
std::vector<glm::dvec3> vecTangents(const std::vector<glm::dvec3>& v, const std::vector<double>& t) {
  const std::size_t m = v.size();
  std::vector<glm::dvec3> out(m, glm::dvec3(0.0));
  if (m < 2) return out;
  out[0] = (v[1] - v[0]) / (t[1] - t[0]);
  out[m - 1] = (v[m - 1] - v[m - 2]) / (t[m - 1] - t[m - 2]);
  for (std::size_t i = 1; i + 1 < m; ++i) {
    if (v[i] == v[i - 1] || v[i] == v[i + 1]) continue;
    const double h0 = t[i] - t[i - 1], h1 = t[i + 1] - t[i];
    out[i] = (h1 * (v[i] - v[i - 1]) / h0 + h0 * (v[i + 1] - v[i]) / h1) / (h0 + h1);
  }
  return out;
}

// Monotone tangents of a scalar channel (Fritsch-Carlson, with the end chords' slopes at the ends).
std::vector<double> monotoneTangents(const std::vector<double>& v, const std::vector<double>& t) {
  const std::size_t m = v.size();
  std::vector<double> out(m, 0.0);
  if (m < 2) return out;
  std::vector<double> h(m - 1), s(m - 1);
  for (std::size_t i = 0; i + 1 < m; ++i) {
    h[i] = t[i + 1] - t[i];
    s[i] = (v[i + 1] - v[i]) / h[i];
  }
  out[0] = s[0];
  out[m - 1] = s[m - 2];
  for (std::size_t i = 1; i + 1 < m; ++i) {
    if (!(s[i - 1] * s[i] > 0.0)) continue;  // a local extremum or a held value
    const double w1 = 2.0 * h[i] + h[i - 1], w2 = h[i] + 2.0 * h[i - 1];
    out[i] = (w1 + w2) / (w1 / s[i - 1] + w2 / s[i]);
  }
  // A Hermite segment with tangents a * s and b * s (a, b >= 0) is monotone when a^2 + b^2 <= 9.
  // Shrinking a keyframe's tangent for one segment only lowers the other segment's a^2 + b^2.
  for (std::size_t i = 0; i + 1 < m; ++i) {
    if (s[i] == 0.0) {
      out[i] = out[i + 1] = 0.0;
      continue;
    }
    const double a = out[i] / s[i], b = out[i + 1] / s[i], r = a * a + b * b;
    if (r > 9.0) {
      const double tau = 3.0 / std::sqrt(r);
      out[i] *= tau;
      out[i + 1] *= tau;
    }
  }
  return out;
}

// The cubic Hermite segment from (p0, m0) to (p1, m1) over a duration h, at u in (0, 1), written
// as p0 plus offsets so that a held value (p1 = p0, zero tangents) is p0 exactly.
template <class T>
T hermite(const T& p0, const T& m0, const T& p1, const T& m1, double h, double u) {
  const double u2 = u * u, u3 = u2 * u;
  return p0 + (3.0 * u2 - 2.0 * u3) * (p1 - p0) + ((u3 - 2.0 * u2 + u) * h) * m0 + ((u3 - u2) * h) * m1;
}

}  // namespace

Error parseCameraKeyframes(const std::string& text, const std::string& name, std::vector<CameraKeyframe>* out) {
  if (out == nullptr) return Error::make(ErrorCode::InvalidArgument, "parseCameraKeyframes: out is null");
  out->clear();
  if (text.size() > kCameraPathMaxBytes) return Error::make(ErrorCode::InvalidFile, name + ": exceeds the camera path limit of 64 MiB");
  // As in scene files: a value nested too deep stops the parse before it is stored.
  const json::parser_callback_t limits = [](int depth, json::parse_event_t, json&) {
    if (depth > kMaxDepth) throw json_detail::ParseStop{"JSON nested deeper than " + std::to_string(kMaxDepth) + " levels"};
    return true;
  };
  json root;
  if (Error e = json_detail::parseText(text, name, limits, &root)) return e;
  return parseRoot(name, root, out);
}

Error readCameraKeyframes(const std::string& path, std::vector<CameraKeyframe>* out) {
  if (out == nullptr) return Error::make(ErrorCode::InvalidArgument, "readCameraKeyframes: out is null");
  out->clear();
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0)
    return Error::make(ErrorCode::IoError, path + ": cannot open for reading (" + std::strerror(errno) + ")");
  if (S_ISDIR(st.st_mode)) return Error::make(ErrorCode::IoError, path + ": is a directory, not a camera path file");
  if (!S_ISREG(st.st_mode)) return Error::make(ErrorCode::IoError, path + ": is not a regular file");
  if (static_cast<std::uint64_t>(st.st_size) > kCameraPathMaxBytes) {
    return Error::make(ErrorCode::InvalidFile, path + ": " + std::to_string(st.st_size) +
                                                   " bytes exceed the camera path limit of 64 MiB");
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) return Error::make(ErrorCode::IoError, path + ": cannot open for reading (" + std::strerror(errno) + ")");
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) return Error::make(ErrorCode::IoError, path + ": read failed");
  return parseCameraKeyframes(ss.str(), path, out);
}

Error KeyframePath::make(const std::vector<CameraKeyframe>& keys, const Camera& base, int frames,
                         const std::string& name, KeyframePath* out) {
  if (out == nullptr) return Error::make(ErrorCode::InvalidArgument, "KeyframePath::make: out is null");
  if (keys.empty() || keys.size() > kMaxCameraKeyframes)
    return Error::make(ErrorCode::InvalidArgument, "KeyframePath::make: 1.." + std::to_string(kMaxCameraKeyframes) +
                                                       " keyframes needed, not " + std::to_string(keys.size()));
  if (frames < 1) return Error::make(ErrorCode::InvalidArgument, "KeyframePath::make: frames must be >= 1");
  const std::size_t m = keys.size();
  KeyframePath p;
  p.base_ = base;
  p.frames_ = frames;
  std::vector<glm::dvec3> eye(m), target(m), up(m);
  p.fov_.resize(m);
  for (std::size_t i = 0; i < m; ++i) {
    const CameraKeyframe& k = keys[i];
    Camera c = base;
    c.eye = eye[i] = k.eye;
    c.target = target[i] = k.target;
    c.up = k.has_up ? k.up : base.up;
    c.fov_deg = p.fov_[i] = k.has_fov ? k.fov_deg : base.fov_deg;
    if (std::string why = validateCamera(c).message; !why.empty()) {
      if (!k.has_up && why.find("up vector") != std::string::npos)
        why += " (its up " + vecText(base.up) + " is the default, --up or the up axis; give the keyframe an \"up\")";
      return invalid(name, "keyframes[" + std::to_string(i) + "]", why);
    }
    up[i] = glm::normalize(c.up);
  }
  // Times: cumulative eye-path length (header).
  std::vector<double> h(m > 1 ? m - 1 : 0);
  double total = 0.0;
  for (std::size_t i = 0; i + 1 < m; ++i) total += h[i] = glm::length(eye[i + 1] - eye[i]);
  std::size_t moving = 0;
  for (double d : h) moving += d > 1e-9 * total ? 1 : 0;
  for (double& d : h) d = moving == 0 ? 1.0 : d > 1e-9 * total ? d : total / static_cast<double>(moving);
  p.t_.assign(m, 0.0);
  for (std::size_t i = 0; i + 1 < m; ++i) p.t_[i + 1] = p.t_[i] + h[i];
  p.eyeC_ = {eye, vecTangents(eye, p.t_)};
  p.targetC_ = {target, vecTangents(target, p.t_)};
  p.upC_ = {up, vecTangents(up, p.t_)};
  p.fovM_ = monotoneTangents(p.fov_, p.t_);
  for (int k = 0; k < frames; ++k) {
    if (std::string why = validateCamera(p.camera(k)).message; !why.empty()) {
      std::string where = "frame " + std::to_string(k);
      if (m > 1) {
        const double f = static_cast<double>(k);
        std::size_t i = 0;
        while (i + 2 < m && p.keyframeFrame(i + 1) <= f) ++i;
        where += " (between keyframes " + std::to_string(i) + " and " + std::to_string(i + 1) + ")";
      }
      return invalid(name, where, why + " (the interpolated camera; add or move keyframes)");
    }
  }
  *out = std::move(p);
  return {};
}

double KeyframePath::keyframeFrame(std::size_t i) const {
  const std::size_t m = t_.size();
  if (frames_ <= 1 || m <= 1 || i == 0) return 0.0;
  if (i >= m - 1) return static_cast<double>(frames_ - 1);
  return static_cast<double>(frames_ - 1) * t_[i] / t_[m - 1];
}

Camera KeyframePath::camera(int k) const {
  Camera c = base_;
  const std::size_t m = t_.size();
  if (m == 0) return c;
  k = std::clamp(k, 0, frames_ - 1);
  std::size_t i = 0;
  double u = 0.0;
  if (m > 1 && frames_ > 1) {
    const double T = t_[m - 1];
    const double t = T * (static_cast<double>(k) / static_cast<double>(frames_ - 1));
    i = static_cast<std::size_t>(std::upper_bound(t_.begin(), t_.end(), t) - t_.begin());
    i = std::min(i == 0 ? 0 : i - 1, m - 2);
    u = std::clamp((t - t_[i]) / (t_[i + 1] - t_[i]), 0.0, 1.0);
    // A keyframe on (within 1e-6 of) this frame is its camera exactly, whatever the rounding of t.
    if (std::fabs(static_cast<double>(k) - keyframeFrame(i)) <= 1e-6) u = 0.0;
    else if (std::fabs(static_cast<double>(k) - keyframeFrame(i + 1)) <= 1e-6) u = 1.0;
  }
  if (u == 0.0 || u == 1.0) {
    const std::size_t j = u == 0.0 ? i : i + 1;
    c.eye = eyeC_.v[j];
    c.target = targetC_.v[j];
    c.up = upC_.v[j];
    c.fov_deg = fov_[j];
    return c;
  }
  const double h = t_[i + 1] - t_[i];
  auto at = [&](const Channel3& ch) { return hermite(ch.v[i], ch.m[i], ch.v[i + 1], ch.m[i + 1], h, u); };
  c.eye = at(eyeC_);
  c.target = at(targetC_);
  const glm::dvec3 up = at(upC_);
  const double ul = glm::length(up);
  // Through zero the up stays zero, which validateCamera refuses (make checks every frame).
  c.up = ul > 1e-12 ? up / ul : glm::dvec3(0.0);
  c.fov_deg = hermite(fov_[i], fovM_[i], fov_[i + 1], fovM_[i + 1], h, u);
  return c;
}

}  // namespace svo::runtime
