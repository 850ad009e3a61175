// An application outside the project: opens a .svo file through the installed package and,
// when the package has svo::runtime_gl, renders it with the OpenGL backend (headless EGL).
#include <svo/format/format.h>
#ifdef SVO_CONSUMER_GL
#include <svo/runtime/camera.h>
#include <svo/runtime/gl/gl_renderer.h>
#include <svo/runtime/object.h>
#endif

#include <cstdio>
#include <string>

int main(int argc, char** argv) {
  if (argc != 2) return 1;
  svo::format::MappedFile f;
  if (svo::format::Error e = svo::format::MappedFile::open(argv[1], &f)) {
    std::fprintf(stderr, "%s\n", e.message.c_str());
    return 1;
  }
  if (svo::format::Error e = f.view().validateFull()) {
    std::fprintf(stderr, "%s\n", e.message.c_str());
    return 1;
  }
  std::printf("levels=%u leaves=%llu\n", f.view().levelCount(),
              static_cast<unsigned long long>(f.view().header().leaf_count));
#ifdef SVO_CONSUMER_GL
  // No context (no EGL, no OpenGL 4.5) is reported, not fatal: the CPU backend stays usable.
  svo::runtime::SvoObject obj;
  if (svo::runtime::Error e = svo::runtime::SvoObject::open(argv[1], &obj)) {
    std::fprintf(stderr, "%s\n", e.message.c_str());
    return 1;
  }
  svo::runtime::Error err;
  auto gl = svo::runtime::gl::GlRenderer::create(svo::runtime::gl::GlOptions{}, &err);
  if (!gl) {
    std::printf("gl=unavailable (%s: %s)\n", svo::runtime::errorCodeName(err.code), err.message.c_str());
    return 0;
  }
  svo::runtime::RenderOptions o;
  o.lambda = 2.5;
  svo::runtime::Frame frame;
  if (svo::runtime::Error e = gl->render(obj, svo::runtime::defaultCamera(obj.bounds(), 64, 48), o, &frame)) {
    std::fprintf(stderr, "gl render: %s\n", e.message.c_str());
    return 1;
  }
  std::printf("gl=ok covered=%llu\n", static_cast<unsigned long long>(frame.stats.pixels_covered));
#endif
  return 0;
}
