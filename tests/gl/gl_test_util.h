// tests/gl/gl_test_util.h
// Brief: shared helpers of the OpenGL backend tests: one renderer per process (created on
// first use with a debug context so that every GL error fails the call that raised it), the
// runtime tests' analytic shapes, and the cameras. Without a context the tests skip, unless
// SVO_REQUIRE_GL=1 is set in the environment (CI on llvmpipe sets it), where they fail.
#pragma once

#include "shapes.h"
#include "svo/runtime/cpu_renderer.h"
#include "svo/runtime/gl/context.h"
#include "svo/runtime/gl/gl_renderer.h"
#include "svo/runtime/gl/gl_scene_renderer.h"

#include <glm/geometric.hpp>
#include <gtest/gtest.h>

#include <cstdlib>
#include <memory>
#include <string>
#include <vector>

namespace svo::test {

inline bool requireGl() {
  const char* v = std::getenv("SVO_REQUIRE_GL");
  return v != nullptr && std::string(v) == "1";
}

// The tests' context options: a debug context, on the platform SVO_GL_PLATFORM names
// (auto, surfaceless or device; default auto), e.g. SVO_GL_PLATFORM=device on an NVIDIA machine.
inline runtime::gl::ContextOptions testContextOptions(std::string* error) {
  runtime::gl::ContextOptions o;
  o.debug = true;
  if (const char* p = std::getenv("SVO_GL_PLATFORM"); p != nullptr && *p != '\0')
    if (!runtime::gl::parsePlatform(p, &o.platform))
      *error = std::string("SVO_GL_PLATFORM=") + p + " is not a platform";
  return o;
}

// The process-wide GL renderer, or null (with the reason in *why).
inline runtime::gl::GlRenderer* glRenderer(std::string* why = nullptr) {
  static std::string error;
  static std::unique_ptr<runtime::gl::GlRenderer> r = []() -> std::unique_ptr<runtime::gl::GlRenderer> {
    runtime::gl::GlOptions o;
    o.context = testContextOptions(&error);
    if (!error.empty()) return nullptr;
    runtime::Error failure;
    std::unique_ptr<runtime::gl::GlRenderer> made = runtime::gl::GlRenderer::create(o, &failure);
    error = failure.message;
    return made;
  }();
  if (why) *why = error;
  return r.get();
}

// The "application's" own headless context of the scene tests (GlContext is only one way to
// get a context; GlSceneRenderer just uses whatever is current), one per process, or null with
// the reason in *why.
inline runtime::gl::GlContext* sharedAppContext(std::string* why) {
  static std::string error;
  static std::unique_ptr<runtime::gl::GlContext> ctx = [] {
    runtime::gl::ContextOptions o = testContextOptions(&error);
    if (!error.empty()) return std::unique_ptr<runtime::gl::GlContext>();
    runtime::Error failure;
    std::unique_ptr<runtime::gl::GlContext> c = runtime::gl::GlContext::create(o, &failure);
    error = failure.message;
    return c;
  }();
  *why = error;
  return ctx.get();
}

// The process's headless GL SceneRenderer (makeGlSceneRenderer, errors checked after every
// call), or null with the reason in *why.
inline runtime::SceneRenderer* sharedGlSceneRenderer(std::string* why) {
  static std::string error;
  static std::unique_ptr<runtime::SceneRenderer> r = []() -> std::unique_ptr<runtime::SceneRenderer> {
    runtime::gl::GlSceneRendererOptions o;
    o.context = testContextOptions(&error);
    o.scene.check_errors = true;
    if (!error.empty()) return nullptr;
    runtime::Error e;
    std::unique_ptr<runtime::SceneRenderer> out = runtime::gl::makeGlSceneRenderer(o, &e);
    if (!out) error = e.message;
    return out;
  }();
  *why = error;
  return r.get();
}

#define SVO_GL_OR_SKIP(var)                                                              \
  std::string var##_why;                                                                 \
  ::svo::runtime::gl::GlRenderer* var = ::svo::test::glRenderer(&var##_why);             \
  if (var == nullptr) {                                                                  \
    if (::svo::test::requireGl()) FAIL() << "SVO_REQUIRE_GL=1 but: " << var##_why;       \
    GTEST_SKIP() << "no OpenGL 4.5 context: " << var##_why;                              \
  }

struct GlShape {
  const char* name;
  runtime::SvoObject obj;
};

// Small shapes (resolution 32: levels 0..5) keep llvmpipe fast.
inline std::vector<GlShape>& glShapes() {
  static std::vector<GlShape> s = [] {
    std::vector<GlShape> v;
    v.push_back({"sphere", toObject(sphereShell(32), "sphere")});
    v.push_back({"box", toObject(solidBox(32), "box")});
    v.push_back({"plate", toObject(tiltedPlate(32), "plate")});
    return v;
  }();
  return s;
}

inline runtime::Camera viewOf(const runtime::SvoObject& obj, std::uint32_t w, std::uint32_t h, glm::dvec3 dir) {
  runtime::Camera c = runtime::defaultCamera(obj.bounds(), w, h, 40.0);
  const double d = glm::length(c.eye - c.target);
  c.eye = c.target + glm::normalize(dir) * d;
  return c;
}

inline runtime::Frame renderWith(runtime::Renderer& r, const runtime::SvoObject& obj, const runtime::Camera& cam,
                                 double lambda, runtime::Transition t, bool beam = true,
                                 unsigned packetLanes = 8, bool startNode = true) {
  runtime::RenderOptions o;
  o.lambda = lambda;
  o.transition = t;
  o.beam = beam;
  o.packet_lanes = packetLanes;
  o.start_node = startNode;
  runtime::Frame f;
  const std::string e = r.render(obj, cam, o, &f).message;
  EXPECT_EQ(e, "") << r.name();
  return f;
}

}  // namespace svo::test
