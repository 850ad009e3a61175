// Headless EGL context creation: surfaceless platform first, then the device platform.
#include "svo/runtime/gl/context.h"

#include <epoxy/egl.h>
#include <epoxy/gl.h>

#include <cstring>
#include <map>
#include <mutex>
#include <vector>

namespace svo::runtime::gl {

const char* platformName(Platform p) {
  switch (p) {
    case Platform::Auto: return "auto";
    case Platform::Surfaceless: return "surfaceless";
    case Platform::Device: return "device";
  }
  return "?";
}

bool parsePlatform(std::string_view s, Platform* out) {
  if (s == "auto") *out = Platform::Auto;
  else if (s == "surfaceless") *out = Platform::Surfaceless;
  else if (s == "device") *out = Platform::Device;
  else return false;
  return true;
}

namespace {

// eglTerminate ends a display for every user in the process, so displays are reference
// counted here: the last GlContext on a display terminates it.
std::mutex& displayMutex() {
  static std::mutex m;
  return m;
}
std::map<EGLDisplay, int>& displayRefs() {
  static std::map<EGLDisplay, int> refs;
  return refs;
}
void retainDisplay(EGLDisplay d) {
  std::lock_guard<std::mutex> lock(displayMutex());
  ++displayRefs()[d];
}
void releaseDisplay(EGLDisplay d) {
  std::lock_guard<std::mutex> lock(displayMutex());
  auto it = displayRefs().find(d);
  if (it == displayRefs().end()) return;
  if (--it->second == 0) {
    displayRefs().erase(it);
    eglTerminate(d);
  }
}

bool hasExtension(const char* list, const char* name) {
  if (list == nullptr) return false;
  const std::size_t n = std::strlen(name);
  for (const char* p = list; (p = std::strstr(p, name)) != nullptr; p += n) {
    const bool startOk = p == list || p[-1] == ' ';
    const bool endOk = p[n] == ' ' || p[n] == '\0';
    if (startOk && endOk) return true;
  }
  return false;
}

std::string eglErrorName(EGLint e) {
  switch (e) {
    case EGL_SUCCESS: return "EGL_SUCCESS";
    case EGL_NOT_INITIALIZED: return "EGL_NOT_INITIALIZED";
    case EGL_BAD_ACCESS: return "EGL_BAD_ACCESS";
    case EGL_BAD_ALLOC: return "EGL_BAD_ALLOC";
    case EGL_BAD_ATTRIBUTE: return "EGL_BAD_ATTRIBUTE";
    case EGL_BAD_CONFIG: return "EGL_BAD_CONFIG";
    case EGL_BAD_CONTEXT: return "EGL_BAD_CONTEXT";
    case EGL_BAD_DISPLAY: return "EGL_BAD_DISPLAY";
    case EGL_BAD_MATCH: return "EGL_BAD_MATCH";
    case EGL_BAD_PARAMETER: return "EGL_BAD_PARAMETER";
    default: {
      char buf[32];
      std::snprintf(buf, sizeof buf, "EGL error 0x%04x", static_cast<unsigned>(e));
      return buf;
    }
  }
}

void GLAPIENTRY debugCallback(GLenum source, GLenum type, GLuint id, GLenum severity, GLsizei length,
                              const GLchar* message, const void* user) {
  (void)source;
  (void)id;
  (void)length;
  if (type != GL_DEBUG_TYPE_ERROR && severity != GL_DEBUG_SEVERITY_HIGH) return;
  auto* ctx = static_cast<GlContext*>(const_cast<void*>(user));
  ctx->recordError(std::string("GL debug: ") + (message ? message : "(no message)"));
}

// Tries to create a 4.5 core context on an initialised display. Returns the context or null
// with *why set.
EGLContext createOn(EGLDisplay display, bool debug, std::string* why) {
  const char* ext = eglQueryString(display, EGL_EXTENSIONS);
  if (!hasExtension(ext, "EGL_KHR_surfaceless_context")) {
    *why = "the display lacks EGL_KHR_surfaceless_context";
    return EGL_NO_CONTEXT;
  }
  if (eglBindAPI(EGL_OPENGL_API) != EGL_TRUE) {
    *why = "eglBindAPI(EGL_OPENGL_API) failed: " + eglErrorName(eglGetError());
    return EGL_NO_CONTEXT;
  }
  EGLConfig config = nullptr;
  if (!hasExtension(ext, "EGL_KHR_no_config_context")) {
    const EGLint attrs[] = {EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT, EGL_SURFACE_TYPE, EGL_PBUFFER_BIT, EGL_NONE};
    EGLint n = 0;
    if (eglChooseConfig(display, attrs, &config, 1, &n) != EGL_TRUE || n < 1) {
      *why = "no EGL config supports desktop OpenGL";
      return EGL_NO_CONTEXT;
    }
  }
  std::vector<EGLint> attrs = {EGL_CONTEXT_MAJOR_VERSION, 4, EGL_CONTEXT_MINOR_VERSION, 5,
                               EGL_CONTEXT_OPENGL_PROFILE_MASK, EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT};
  if (debug) {
    attrs.push_back(EGL_CONTEXT_OPENGL_DEBUG);
    attrs.push_back(EGL_TRUE);
  }
  attrs.push_back(EGL_NONE);
  EGLContext c = eglCreateContext(display, config, EGL_NO_CONTEXT, attrs.data());
  if (c == EGL_NO_CONTEXT) {
    *why = "eglCreateContext for OpenGL 4.5 core failed: " + eglErrorName(eglGetError());
    return EGL_NO_CONTEXT;
  }
  return c;
}

}  // namespace

std::unique_ptr<GlContext> GlContext::create(const ContextOptions& options, Error* error) {
  Error dummy;
  if (error == nullptr) error = &dummy;
  *error = Error::none();
  const char* client = eglQueryString(EGL_NO_DISPLAY, EGL_EXTENSIONS);
  if (client == nullptr) {
    *error = Error::make(ErrorCode::Unsupported,
                         "EGL offers no client extensions (EGL 1.5 or EGL_EXT_client_extensions needed): " +
                             eglErrorName(eglGetError()));
    return nullptr;
  }
  if (!hasExtension(client, "EGL_EXT_platform_base")) {
    *error =
        Error::make(ErrorCode::Unsupported, "EGL lacks EGL_EXT_platform_base: no headless platform can be selected");
    return nullptr;
  }
  std::vector<std::string> tried;

  struct Candidate {
    EGLDisplay display;
    std::string name;
  };
  auto attempt = [&](const Candidate& cand) -> std::unique_ptr<GlContext> {
    EGLint major = 0, minor = 0;
    if (cand.display == EGL_NO_DISPLAY) {
      tried.push_back(cand.name + ": no display");
      return nullptr;
    }
    if (eglInitialize(cand.display, &major, &minor) != EGL_TRUE) {
      tried.push_back(cand.name + ": eglInitialize failed (" + eglErrorName(eglGetError()) + ")");
      return nullptr;
    }
    retainDisplay(cand.display);
    std::string why;
    EGLContext c = createOn(cand.display, options.debug, &why);
    if (c == EGL_NO_CONTEXT) {
      tried.push_back(cand.name + ": " + why);
      releaseDisplay(cand.display);
      return nullptr;
    }
    std::unique_ptr<GlContext> ctx(new GlContext());
    ctx->display_ = cand.display;
    ctx->context_ = c;
    ctx->info_.platform = cand.name;
    Binding bind(*ctx);
    if (!bind.ok()) {
      tried.push_back(cand.name + ": " + bind.error());
      return nullptr;
    }
    if (epoxy_gl_version() < 45) {
      const char* v = reinterpret_cast<const char*>(glGetString(GL_VERSION));
      tried.push_back(cand.name + ": context reports OpenGL " + (v ? v : "?") + ", 4.5 needed");
      return nullptr;
    }
    auto str = [](GLenum e) {
      const char* s = reinterpret_cast<const char*>(glGetString(e));
      return std::string(s ? s : "");
    };
    ctx->info_.vendor = str(GL_VENDOR);
    ctx->info_.renderer = str(GL_RENDERER);
    ctx->info_.version = str(GL_VERSION);
    if (options.debug && epoxy_has_gl_extension("GL_KHR_debug")) {
      glEnable(GL_DEBUG_OUTPUT);
      glEnable(GL_DEBUG_OUTPUT_SYNCHRONOUS);
      glDebugMessageCallback(debugCallback, ctx.get());
      ctx->info_.debug = true;
    }
    return ctx;
  };

  // The device platform's devices, and which of them are hardware: a device whose extensions
  // lack EGL_MESA_device_software (Mesa's llvmpipe device has it; NVIDIA's GPUs do not).
  const bool devicePlatform =
      hasExtension(client, "EGL_EXT_platform_device") && hasExtension(client, "EGL_EXT_device_enumeration");
  std::vector<EGLDeviceEXT> devices;
  std::vector<bool> hardware;
  if (devicePlatform && options.platform != Platform::Surfaceless) {
    EGLint count = 0;
    if (eglQueryDevicesEXT(0, nullptr, &count) == EGL_TRUE && count > 0) {
      devices.resize(static_cast<std::size_t>(count));
      if (eglQueryDevicesEXT(count, devices.data(), &count) != EGL_TRUE) count = 0;
      devices.resize(static_cast<std::size_t>(count));
    }
    const bool query = hasExtension(client, "EGL_EXT_device_query");
    for (EGLDeviceEXT dev : devices) {
      const char* ext = query ? eglQueryDeviceStringEXT(dev, EGL_EXTENSIONS) : nullptr;
      hardware.push_back(ext != nullptr && !hasExtension(ext, "EGL_MESA_device_software"));
    }
  }
  // Tries the enumerated devices of one kind (hardware or software), or all (both true).
  bool deviceIndexReported = false;
  auto tryDevices = [&](bool wantHardware, bool wantSoftware) -> std::unique_ptr<GlContext> {
    if (!devicePlatform) {
      tried.push_back("device: EGL_EXT_platform_device or EGL_EXT_device_enumeration not offered");
      return nullptr;
    }
    if (devices.empty()) {
      tried.push_back("device: EGL enumerates no devices");
      return nullptr;
    }
    if (options.device_index >= static_cast<int>(devices.size())) {
      if (!deviceIndexReported)
        tried.push_back("device: index " + std::to_string(options.device_index) + " requested, " +
                        std::to_string(devices.size()) + " device(s) enumerated");
      deviceIndexReported = true;
      return nullptr;
    }
    for (std::size_t i = 0; i < devices.size(); ++i) {
      if (options.device_index >= 0 && static_cast<int>(i) != options.device_index) continue;
      if (hardware[i] ? !wantHardware : !wantSoftware) continue;
      EGLDisplay d = eglGetPlatformDisplayEXT(EGL_PLATFORM_DEVICE_EXT, devices[i], nullptr);
      if (auto ctx = attempt({d, "device " + std::to_string(i)})) return ctx;
    }
    return nullptr;
  };

  // Auto: a hardware device first (on a machine with an NVIDIA GPU and Mesa both installed,
  // Mesa's surfaceless platform would otherwise give llvmpipe), then the surfaceless platform,
  // then the remaining (software) devices.
  if (options.platform == Platform::Auto && devicePlatform && !devices.empty()) {
    bool anyHardware = false;
    for (bool h : hardware) anyHardware = anyHardware || h;
    if (anyHardware)
      if (auto ctx = tryDevices(true, false)) return ctx;
  }
  if (options.platform == Platform::Auto || options.platform == Platform::Surfaceless) {
    if (hasExtension(client, "EGL_MESA_platform_surfaceless")) {
      EGLDisplay d = eglGetPlatformDisplayEXT(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, nullptr);
      if (auto ctx = attempt({d, "surfaceless"})) return ctx;
    } else {
      tried.push_back("surfaceless: EGL_MESA_platform_surfaceless not offered");
    }
  }
  if (options.platform == Platform::Auto) {
    if (auto ctx = tryDevices(false, true)) return ctx;
  } else if (options.platform == Platform::Device) {
    if (auto ctx = tryDevices(true, true)) return ctx;
  }
  std::string joined;
  for (const std::string& t : tried) joined += (joined.empty() ? "" : "; ") + t;
  *error = Error::make(ErrorCode::Unsupported, "no headless OpenGL 4.5 context could be created (" +
                                                   (joined.empty() ? std::string("nothing tried") : joined) + ")");
  return nullptr;
}

GlContext::~GlContext() {
  EGLDisplay d = static_cast<EGLDisplay>(display_);
  if (d == EGL_NO_DISPLAY) return;
  if (eglGetCurrentContext() == static_cast<EGLContext>(context_))
    eglMakeCurrent(d, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
  if (context_ != nullptr) eglDestroyContext(d, static_cast<EGLContext>(context_));
  releaseDisplay(d);
}

GlContext::Binding::Binding(GlContext& c) : c_(c) {
  EGLContext ctx = static_cast<EGLContext>(c.context_);
  if (eglGetCurrentContext() == ctx) {
    ok_ = true;
    return;
  }
  if (eglMakeCurrent(static_cast<EGLDisplay>(c.display_), EGL_NO_SURFACE, EGL_NO_SURFACE, ctx) != EGL_TRUE) {
    error_ = "eglMakeCurrent failed (" + eglErrorName(eglGetError()) +
             "; is the context current on another thread?)";
    return;
  }
  ok_ = true;
  release_ = true;
}

GlContext::Binding::~Binding() {
  if (release_) eglMakeCurrent(static_cast<EGLDisplay>(c_.display_), EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
}

void GlContext::recordError(const std::string& message) {
  if (errors_.size() > 4096) return;  // enough to diagnose; do not grow without bound
  errors_ += (errors_.empty() ? "" : "; ") + message;
}

std::string GlContext::takeErrors() {
  for (GLenum e = glGetError(); e != GL_NO_ERROR; e = glGetError()) {
    char buf[48];
    std::snprintf(buf, sizeof buf, "glGetError 0x%04x", static_cast<unsigned>(e));
    recordError(buf);
  }
  std::string out;
  out.swap(errors_);
  return out;
}

}  // namespace svo::runtime::gl
