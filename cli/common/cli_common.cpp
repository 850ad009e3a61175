#include "cli_common.h"

#include <glm/vec3.hpp>

#include <cerrno>
#include <clocale>
#include <cmath>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <string>
#include <sys/resource.h>
#include <unistd.h>

namespace svo::cli {
namespace {
std::string g_tool = "svo";
std::atomic<bool> g_interrupt{false};
std::atomic<int> g_signals{0};

void onSignal(int) {
  if (g_signals.fetch_add(1) >= 1) _exit(kExitInterrupted);
  g_interrupt.store(true);
}
}  // namespace

void init(const char* name) {
  std::setlocale(LC_ALL, "C");
  g_tool = name;
}
const std::string& toolName() { return g_tool; }

std::string terminalSafe(std::string_view msg) {
  static const char kHex[] = "0123456789abcdef";
  std::string out;
  out.reserve(msg.size());
  std::size_t i = 0;
  auto byte = [&](std::size_t k) { return static_cast<unsigned char>(msg[k]); };
  while (i < msg.size()) {
    const unsigned char c = byte(i);
    std::size_t n = 0;  // length of a valid UTF-8 sequence at i (0: escape the byte)
    if (c >= 0x20 && c < 0x7F) {
      n = 1;
    } else if (c == '\n' || c == '\t') {
      n = 1;
    } else if (c >= 0xC2 && c <= 0xF4) {
      const std::size_t len = c < 0xE0 ? 2 : c < 0xF0 ? 3 : 4;
      std::uint32_t cp = c & (len == 2 ? 0x1Fu : len == 3 ? 0x0Fu : 0x07u);
      bool ok = i + len <= msg.size();
      for (std::size_t k = 1; ok && k < len; ++k) {
        ok = (byte(i + k) & 0xC0u) == 0x80u;
        cp = (cp << 6) | (byte(i + k) & 0x3Fu);
      }
      ok = ok && !(len == 3 && cp < 0x800) && !(len == 4 && (cp < 0x10000 || cp > 0x10FFFF)) &&
           !(cp >= 0xD800 && cp <= 0xDFFF) && !(cp >= 0x80 && cp <= 0x9F) &&
           !(cp >= 0x202A && cp <= 0x202E) && !(cp >= 0x2066 && cp <= 0x2069);  // bidi overrides
      n = ok ? len : 0;
    }
    if (n == 0) {
      out += "\\x";
      out += kHex[c >> 4];
      out += kHex[c & 15];
      ++i;
    } else {
      out.append(msg.data() + i, n);
      i += n;
    }
  }
  return out;
}

namespace {
void print(const char* prefix, std::string_view msg) {
  const std::string safe = terminalSafe(msg);
  std::fprintf(stderr, "%s%s%s\n", g_tool.c_str(), prefix, safe.c_str());
}
}  // namespace

void error(std::string_view msg) { print(" error: ", msg); }
void warning(std::string_view msg) { print(" warning: ", msg); }
void info(std::string_view msg) { print(": ", msg); }
int usageError(std::string_view msg) {
  error(msg);
  std::fprintf(stderr, "See '%s --help'.\n", g_tool.c_str());
  return kExitInvalidArguments;
}

int exitCodeFor(const runtime::Error& e) {
  switch (e.code) {
    case runtime::ErrorCode::Ok: return kExitOk;
    case runtime::ErrorCode::InvalidArgument: return kExitInvalidArguments;
    case runtime::ErrorCode::IoError: return kExitIoError;
    case runtime::ErrorCode::InvalidFile: return kExitInvalidInput;
    case runtime::ErrorCode::Unsupported: return kExitUnsupported;
    case runtime::ErrorCode::BackendFailure:
    case runtime::ErrorCode::OutOfMemory: return kExitRuntimeError;
  }
  return kExitRuntimeError;  // a code added later: still a failure
}

int fail(const runtime::Error& e, std::string_view prefix) {
  const std::string msg = std::string(prefix) + e.message;
  if (e.code == runtime::ErrorCode::InvalidArgument) return usageError(msg);
  error(msg);
  return exitCodeFor(e);
}

bool parseInt(std::string_view s, long long minValue, long long maxValue, long long* out) {
  std::string str(s);
  if (str.empty() || str.find_first_not_of("+-0123456789") != std::string::npos) return false;
  errno = 0;
  char* end = nullptr;
  long long v = std::strtoll(str.c_str(), &end, 10);
  if (errno != 0 || end != str.c_str() + str.size()) return false;
  if (v < minValue || v > maxValue) return false;
  *out = v;
  return true;
}

bool parseFloat(std::string_view s, double* out) {
  std::string str(s);
  if (str.empty() || str.find_first_of(" \t\n") != std::string::npos) return false;
  errno = 0;
  char* end = nullptr;
  double v = std::strtod(str.c_str(), &end);
  if (errno != 0 || end != str.c_str() + str.size() || !std::isfinite(v)) return false;
  *out = v;
  return true;
}

bool ArgCursor::next() {
  if (++i_ >= argc_) return false;
  arg_ = argv_[i_];
  inline_.clear();
  hasInline_ = false;
  if (arg_.rfind("--", 0) == 0) {
    const auto eq = arg_.find('=');
    if (eq != std::string::npos) {
      inline_ = arg_.substr(eq + 1);
      arg_ = arg_.substr(0, eq);
      hasInline_ = true;
    }
  }
  return true;
}

bool ArgCursor::value(std::string* out) {
  if (hasInline_) {
    *out = inline_;
    hasInline_ = false;
    return true;
  }
  if (i_ + 1 >= argc_) return false;
  *out = argv_[++i_];
  return true;
}

bool parseBytes(const std::string& s, std::uint64_t* out) {
  if (s.empty()) return false;
  std::uint64_t mult = 1;
  std::string num = s;
  const char last = s.back();
  if (last == 'K' || last == 'k') mult = 1ull << 10;
  if (last == 'M' || last == 'm') mult = 1ull << 20;
  if (last == 'G' || last == 'g') mult = 1ull << 30;
  if (last == 'T' || last == 't') mult = 1ull << 40;
  if (mult != 1) num.pop_back();
  long long v = 0;
  const long long maxV = static_cast<long long>((1ull << 62) / mult);
  if (!parseInt(num, 1, maxV, &v)) return false;
  *out = static_cast<std::uint64_t>(v) * mult;
  return true;
}

std::uint64_t physicalMemory() {
  const long pages = sysconf(_SC_PHYS_PAGES), page = sysconf(_SC_PAGESIZE);
  return pages > 0 && page > 0 ? static_cast<std::uint64_t>(pages) * static_cast<std::uint64_t>(page) : 0;
}

std::uint64_t peakRssBytes() {
  struct rusage ru {};
  getrusage(RUSAGE_SELF, &ru);
  return static_cast<std::uint64_t>(ru.ru_maxrss) * 1024u;  // Linux: kilobytes
}

double processCpuSeconds() {
  timespec ts{};
  if (clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts) != 0) return 0;
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

bool parseVec3(std::string_view s, double out[3]) {
  std::size_t a = s.find(',');
  if (a == std::string_view::npos) return false;
  std::size_t b = s.find(',', a + 1);
  if (b == std::string_view::npos || s.find(',', b + 1) != std::string_view::npos) return false;
  return parseFloat(s.substr(0, a), &out[0]) && parseFloat(s.substr(a + 1, b - a - 1), &out[1]) &&
         parseFloat(s.substr(b + 1), &out[2]);
}

const char* cameraFlagsHelp() {
  return "  --width W, --height H   image size in pixels, 1..16384 (default 640x480)\n"
         "  --eye x,y,z             eye position (default: the three-quarter view, framed)\n"
         "  --target x,y,z          point looked at (default: the framed view's centre; with --eye\n"
         "                          only: the centre of the bounds; with --target only, the eye\n"
         "                          keeps the default view direction and distance)\n"
         "  --up x,y,z              up vector (default: the up axis)\n"
         "  --up-axis AXIS          +x -x +y -y +z -z: the object's up axis for the default view\n"
         "                          (default: the file's, as above)\n"
         "  --fov DEG               vertical field of view, 0.01..179 (default 45)\n";
}

int parseCameraFlag(const std::string& a, const char* value, long long maxSide, CameraFlags* f,
                    std::string* message) {
  if (a == "--width" || a == "--height") {
    long long* dst = a == "--width" ? &f->width : &f->height;
    if (!value || !parseInt(value, 1, maxSide, dst)) {
      *message = a + " needs an integer between 1 and " + std::to_string(maxSide);
      return -1;
    }
    return 1;
  }
  if (a == "--eye" || a == "--target" || a == "--up") {
    double* dst = a == "--eye" ? f->eye : a == "--target" ? f->target : f->up;
    if (!value || !parseVec3(value, dst)) {
      *message = a + " needs three numbers x,y,z";
      return -1;
    }
    if (a == "--eye") f->have_eye = true;
    if (a == "--target") f->have_target = true;
    if (a == "--up") f->have_up = true;
    return 1;
  }
  if (a == "--up-axis") {
    if (!value || !format::parseUpAxis(value, &f->up_axis)) {
      *message = std::string("--up-axis must be one of ") + format::upAxisNames();
      return -1;
    }
    f->have_up_axis = true;
    return 1;
  }
  if (a == "--fov") {
    if (!value || !parseFloat(value, &f->fov) || f->fov < 0.01 || f->fov > 179.0) {
      *message = "--fov needs degrees between 0.01 and 179";
      return -1;
    }
    return 1;
  }
  return 0;
}

const char* cameraPathFileHelp() {
  return "  --path FILE.json        any value but dolly and orbit names a keyframe file\n"
         "                          (formats/svo-camera-path.schema.json, docs/RUNTIME.md \"Keyframe\n"
         "                          paths\"): {\"keyframes\": [{\"eye\": [x,y,z], \"target\": [x,y,z],\n"
         "                          \"up\": [x,y,z], \"fov\": DEG}, ...]}, up and fov optional (default:\n"
         "                          --up or the up axis, --fov); a C1 spline through the keyframes,\n"
         "                          frame 0 at the first and N-1 at the last, timed by the eye's path\n"
         "                          length; not with --eye or --target. An unreadable file exits 2,\n"
         "                          an invalid one 3\n";
}

int parseCameraPathFlag(const char* value, CameraPathFlag* f, std::string* message) {
  if (value == nullptr || *value == '\0') {
    *message = "--path needs dolly, orbit or a keyframe file (FILE.json)";
    return -1;
  }
  f->value = value;
  f->builtin = runtime::parseCameraPath(f->value, &f->path);
  return 1;
}

int readCameraPathFile(CameraPathFlag* f) {
  if (!f->file()) return kExitOk;
  if (runtime::Error e = runtime::readCameraKeyframes(f->value, &f->keys); e) {
    error(e.message);
    return e.code == runtime::ErrorCode::IoError ? kExitIoError : kExitInvalidInput;
  }
  return kExitOk;
}

int makeKeyframePath(const CameraPathFlag& f, const runtime::Camera& base, int frames, runtime::KeyframePath* out) {
  if (runtime::Error e = runtime::KeyframePath::make(f.keys, base, frames, f.value, out); e) {
    error(e.message);
    return e.code == runtime::ErrorCode::IoError ? kExitIoError : kExitInvalidInput;
  }
  return kExitOk;
}

const char* shadingFlagsHelp() {
  return "  --light x,y,z           fixed light: world direction toward it (default: a headlight from\n"
         "                          slightly above the camera, camera-space 0,0.35,1, that moves with it)\n"
         "  --one-sided             no two-sided lighting: normals are not turned toward the viewer, so\n"
         "                          the inside of an open surface gets ambient light only\n"
         "  --ambient A             ambient term, >= 0 (default 0.15)\n"
         "  --diffuse D             diffuse (Lambert) term, >= 0 (default 0.65)\n";
}

int parseShadingFlag(const std::string& a, const char* value, ShadingFlags* f, std::string* message) {
  if (a == "--light") {
    const double* l = f->light;
    if (!value || !parseVec3(value, f->light) || (l[0] == 0.0 && l[1] == 0.0 && l[2] == 0.0) ||
        std::fabs(l[0]) > 1e30 || std::fabs(l[1]) > 1e30 || std::fabs(l[2]) > 1e30) {
      *message = "--light needs a finite, non-zero direction x,y,z";
      return -1;
    }
    f->have_light = true;
    return 2;
  }
  if (a == "--one-sided") {
    f->one_sided = true;
    return 1;
  }
  if (a == "--ambient" || a == "--diffuse") {
    double* dst = a == "--ambient" ? &f->ambient : &f->diffuse;
    if (!value || !parseFloat(value, dst) || *dst < 0.0 || *dst > 1e6) {
      *message = a + " needs a number between 0 and 1e6";
      return -1;
    }
    (a == "--ambient" ? f->have_ambient : f->have_diffuse) = true;
    return 2;
  }
  return 0;
}

void installSignalHandlers() {
  struct sigaction sa {};
  sa.sa_handler = onSignal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
}
std::atomic<bool>& interruptFlag() { return g_interrupt; }

bool stderrIsTerminal() { return isatty(2) != 0; }

void applyShadingFlags(const ShadingFlags& f, runtime::Shading* s) {
  if (f.have_light) {
    s->mode = runtime::LightMode::World;
    s->light = glm::vec3(static_cast<float>(f.light[0]), static_cast<float>(f.light[1]), static_cast<float>(f.light[2]));
  }
  s->two_sided = !f.one_sided;
  if (f.have_ambient) s->ambient = static_cast<float>(f.ambient);
  if (f.have_diffuse) s->diffuse = static_cast<float>(f.diffuse);
}

}  // namespace svo::cli
