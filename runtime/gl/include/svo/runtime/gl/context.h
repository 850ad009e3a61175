// svo/runtime/gl/context.h
// Brief (API): a headless OpenGL 4.5 core context through EGL, with no window and no display server.
// Platform order (Platform::Auto): the hardware devices of EGL_EXT_platform_device first (those
// EGL_EXT_device_enumeration lists without EGL_MESA_device_software: NVIDIA's headless path), then
// EGL_MESA_platform_surfaceless (Mesa: llvmpipe or a Mesa GPU driver), then the software devices.
// So a machine with an NVIDIA GPU and Mesa both installed gets the GPU, not llvmpipe. The
// context is made current with no surface (EGL_KHR_surfaceless_context); every image is
// rendered into framebuffer objects.
//
// Failure is an error string, never a crash or an abort: a machine without EGL, without a
// usable device or without OpenGL 4.5 gets a sentence saying which step failed, and the CPU
// backend stays usable.
#pragma once

#include "svo/runtime/error.h"

#include <memory>
#include <string>
#include <string_view>

namespace svo::runtime::gl {

enum class Platform { Auto, Surfaceless, Device };
const char* platformName(Platform p);                    // "auto", "surfaceless", "device"
bool parsePlatform(std::string_view s, Platform* out);  // false on anything else

struct ContextOptions {
  Platform platform = Platform::Auto;
  // Platform::Device only: which enumerated device (0-based); -1 tries each in turn.
  int device_index = -1;
  // A debug context with a synchronous KHR_debug callback: every GL error is recorded with its
  // message at the call that raised it (GlContext::takeErrors). On by default in builds
  // without NDEBUG.
#ifdef NDEBUG
  bool debug = false;
#else
  bool debug = true;
#endif
};

struct ContextInfo {
  std::string platform;  // "surfaceless" or "device N"
  std::string vendor;    // GL_VENDOR
  std::string renderer;  // GL_RENDERER, e.g. "llvmpipe (LLVM 15.0.6, 256 bits)"
  std::string version;   // GL_VERSION
  bool debug = false;
};

// Owns an EGL display connection and context. Not copyable or movable (the debug callback
// holds its address). A context is current on at most one thread at a time: use Binding.
class GlContext {
 public:
  // Returns null and sets *error (code Unsupported, one sentence) when no context can be created.
  static std::unique_ptr<GlContext> create(const ContextOptions& options, Error* error);
  ~GlContext();
  GlContext(const GlContext&) = delete;
  GlContext& operator=(const GlContext&) = delete;

  const ContextInfo& info() const { return info_; }

  // Makes the context current on the calling thread for the scope and releases it afterwards
  // if it was not current before. ok() is false (and error() says why) when EGL refused,
  // e.g. because another thread holds the context.
  class Binding {
   public:
    explicit Binding(GlContext& c);
    ~Binding();
    Binding(const Binding&) = delete;
    Binding& operator=(const Binding&) = delete;
    bool ok() const { return ok_; }
    const std::string& error() const { return error_; }

   private:
    GlContext& c_;
    bool ok_ = false;
    bool release_ = false;
    std::string error_;
  };

  // GL errors (debug callback messages of type error, or glGetError codes) recorded since the
  // last call, joined by "; " (empty: none). Call with the context current.
  std::string takeErrors();
  // Records a message (used by the debug callback and by the glGetError checks).
  void recordError(const std::string& message);

 private:
  GlContext() = default;
  void* display_ = nullptr;  // EGLDisplay
  void* context_ = nullptr;  // EGLContext
  ContextInfo info_;
  std::string errors_;
};

}  // namespace svo::runtime::gl
