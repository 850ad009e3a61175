#include "cli_common.h"

#include <cerrno>
#include <clocale>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <string>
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

void error(std::string_view msg) {
  std::fprintf(stderr, "%s error: %.*s\n", g_tool.c_str(), static_cast<int>(msg.size()), msg.data());
}
void warning(std::string_view msg) {
  std::fprintf(stderr, "%s warning: %.*s\n", g_tool.c_str(), static_cast<int>(msg.size()), msg.data());
}
void info(std::string_view msg) {
  std::fprintf(stderr, "%s: %.*s\n", g_tool.c_str(), static_cast<int>(msg.size()), msg.data());
}
int usageError(std::string_view msg) {
  error(msg);
  std::fprintf(stderr, "See '%s --help'.\n", g_tool.c_str());
  return kExitInvalidArguments;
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

void installSignalHandlers() {
  struct sigaction sa {};
  sa.sa_handler = onSignal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
}
std::atomic<bool>& interruptFlag() { return g_interrupt; }

bool stderrIsTerminal() { return isatty(2) != 0; }

}  // namespace svo::cli
