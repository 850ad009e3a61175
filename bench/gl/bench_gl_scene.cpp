// bench-gl-scene: the GL scene renderer on the application's context (gl_scene_renderer.h):
// the CPU-side cost of culling K scattered instances, GlCulling::Linear (the exact test of
// every instance) against GlCulling::Bvh (the frustum walked through the cached instance
// BVH), and the frame cost of GlTargets::measure (docs/GL.md, "Measured statistics"). Not
// part of the test suite.
//
//   bench-gl-scene FILE.svo [--count=4096] [--width=1280] [--height=720] [benchmark flags]
//
// cull/<mode>/<view>: renderScene at lambda 0 (one box per drawn instance, so that the draws
// cost little), stats off, timed without the GPU's work (glFinish outside the timing), into an
// own FBO of the view's size; views: "none" (looking up from above the field: nothing
// visible), "few" (eye in the field, far plane at 4% of the field: a few), "ground" (the same
// with a far far plane: about half), "all" (overview). On llvmpipe the draw calls of "ground"
// and "all" (thousands) dominate their time; "none" and "few" show the culling. Counters:
// instances drawn, BVH boxes tested.
// frame/<measure off|on>: 16 instances in a 4 x 4 grid at the finest level seen from above,
// wall time per frame with glFinish (iterations chosen by wall time), stats on in both.
// The scene follows scripts/make-scene's rule (T(position) R_y(yaw) S(scale) T(-bottom centre),
// seeded). Exit codes: 0 ok, 1 usage, 2 file, 4 GL error.
#include "svo/runtime/gl/context.h"
#include "svo/runtime/gl/gl_scene_renderer.h"
#include "svo/runtime/scene.h"

#include <benchmark/benchmark.h>
#include <epoxy/gl.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <random>
#include <string>
#include <vector>

using namespace svo::runtime;
using svo::runtime::gl::GlSceneRenderer;

namespace {

std::uint32_t g_width = 1280, g_height = 720, g_count = 4096;
std::shared_ptr<const SvoObject> g_object;
float g_size = 1.0f;  // the object's largest bounds extent

void scatter(Scene* scene, ObjectHandle oh, std::uint32_t count, float region, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  const Bounds b = g_object->bounds();
  for (std::uint32_t i = 0; i < count; ++i) {
    const float yaw = 360.0f * u(rng), s = 0.7f + 0.6f * u(rng);
    const float x = region * (u(rng) - 0.5f), z = region * (u(rng) - 0.5f);
    const Transform t = Transform::translation(x, 0.0f, z) * Transform::rotation(yaw, 0.0f, 1.0f, 0.0f) *
                        Transform::scale(s, s, s) *
                        Transform::translation(-0.5f * (b.min.x + b.max.x), -b.min.y, -0.5f * (b.min.z + b.max.z));
    InstanceHandle h = kInvalidHandle;
    if (Error e = scene->addInstance(oh, t, i + 1, &h)) {
      std::fprintf(stderr, "bench-gl-scene: %s\n", e.message.c_str());
      std::exit(4);
    }
  }
}

struct Target {
  GLuint fbo = 0, color = 0, depth = 0;
  void make(std::uint32_t w, std::uint32_t h) {
    glCreateTextures(GL_TEXTURE_2D, 1, &color);
    glTextureStorage2D(color, 1, GL_RGBA8, static_cast<GLsizei>(w), static_cast<GLsizei>(h));
    glCreateTextures(GL_TEXTURE_2D, 1, &depth);
    glTextureStorage2D(depth, 1, GL_DEPTH_COMPONENT32F, static_cast<GLsizei>(w), static_cast<GLsizei>(h));
    glCreateFramebuffers(1, &fbo);
    glNamedFramebufferTexture(fbo, GL_COLOR_ATTACHMENT0, color, 0);
    glNamedFramebufferTexture(fbo, GL_DEPTH_ATTACHMENT, depth, 0);
  }
  void clear() const {
    const float c[4] = {0, 0, 0, 1}, one = 1.0f;
    glClearNamedFramebufferfv(fbo, GL_COLOR, 0, c);
    glClearNamedFramebufferfv(fbo, GL_DEPTH, 0, &one);
  }
};

std::unique_ptr<gl::GlContext> g_ctx;
std::unique_ptr<gl::GlContext::Binding> g_bind;
Target g_target;

CameraBasis viewOf(const std::string& which, float region) {
  Camera c;
  c.width = g_width;
  c.height = g_height;
  c.fov_deg = 50.0;
  c.near_depth = 0.05 * g_size;
  c.far_depth = 10.0 * region;
  if (which == "none") {
    c.eye = {0.0, 4.0 * g_size, 0.0};
    c.target = {0.0, 40.0 * g_size, 0.01 * g_size};
  } else if (which == "few") {  // the ground view with a near far plane
    c.eye = {-0.3 * region, 0.8 * g_size, 0.1 * region};
    c.target = {0.2 * region, 0.5 * g_size, -0.05 * region};
    c.far_depth = 0.04 * region;
  } else if (which == "ground") {
    c.eye = {-0.3 * region, 0.8 * g_size, 0.1 * region};
    c.target = {0.2 * region, 0.5 * g_size, -0.05 * region};
  } else {
    c.eye = {0.0, 0.7 * region, 0.8 * region};
    c.target = {0.0, 0.0, 0.0};
  }
  return cameraBasis(c);
}

void BM_Cull(benchmark::State& state, gl::GlCulling culling, std::string which) {
  Scene scene;
  ObjectHandle oh = kInvalidHandle;
  if (Error e = scene.addObject(g_object, &oh)) {
    state.SkipWithError(e.message.c_str());
    return;
  }
  const float region = 2.5f * g_size * std::sqrt(static_cast<float>(g_count));
  scatter(&scene, oh, g_count, region, 14);
  gl::GlSceneOptions so;
  so.culling = culling;
  Error err;
  std::unique_ptr<GlSceneRenderer> r = GlSceneRenderer::create(so, &err);
  if (!r) {
    state.SkipWithError(err.message.c_str());
    return;
  }
  const CameraBasis view = viewOf(which, region);
  gl::GlTargets t;
  t.framebuffer = g_target.fbo;
  t.viewport = {0, 0, g_width, g_height};
  SceneRenderOptions o;
  o.base.lambda = 0.0;
  SceneStats st;
  g_target.clear();
  if (Error e = r->renderScene(scene, view, o, t, &st)) {  // first call: upload, compile, BVH build
    state.SkipWithError(e.message.c_str());
    return;
  }
  glFinish();
  for (auto _ : state) {
    if (Error e = r->renderScene(scene, view, o, t, nullptr)) {
      state.SkipWithError(e.message.c_str());
      return;
    }
    state.PauseTiming();
    glFinish();
    state.ResumeTiming();
  }
  state.counters["instances"] = static_cast<double>(g_count);
  state.counters["drawn"] = st.visible_instances;
  state.counters["bvh_boxes"] = static_cast<double>(st.bvh_nodes_visited);
}

void BM_Frame(benchmark::State& state, bool measure) {
  Scene scene;
  ObjectHandle oh = kInvalidHandle;
  if (Error e = scene.addObject(g_object, &oh)) {
    state.SkipWithError(e.message.c_str());
    return;
  }
  const Bounds b = g_object->bounds();
  for (int i = 0; i < 16; ++i) {
    const float x = 1.3f * g_size * static_cast<float>(i % 4 - 1.5), z = 1.3f * g_size * static_cast<float>(i / 4 - 1.5);
    const Transform tr = Transform::translation(x, 0.0f, z) * Transform::rotation(23.0f * static_cast<float>(i), 0.0f, 1.0f, 0.0f) *
                         Transform::translation(-0.5f * (b.min.x + b.max.x), -b.min.y, -0.5f * (b.min.z + b.max.z));
    InstanceHandle h = kInvalidHandle;
    if (Error e = scene.addInstance(oh, tr, static_cast<std::uint32_t>(i + 1), &h)) {
      state.SkipWithError(e.message.c_str());
      return;
    }
  }
  Error err;
  std::unique_ptr<GlSceneRenderer> r = GlSceneRenderer::create({}, &err);
  if (!r) {
    state.SkipWithError(err.message.c_str());
    return;
  }
  Camera c;
  c.width = g_width;
  c.height = g_height;
  c.fov_deg = 45.0;
  c.eye = {0.0, 4.0 * g_size, 4.5 * g_size};
  c.target = {0.0, 0.0, 0.0};
  c.near_depth = 0.05 * g_size;
  c.far_depth = 100.0 * g_size;
  const CameraBasis view = cameraBasis(c);
  gl::GlTargets t;
  t.framebuffer = g_target.fbo;
  t.viewport = {0, 0, g_width, g_height};
  t.measure = measure;
  SceneRenderOptions o;
  o.base.lambda = g_object->finestLevel();
  SceneStats st;
  for (int warm = 0; warm < 2; ++warm) {
    g_target.clear();
    if (Error e = r->renderScene(scene, view, o, t, &st)) {
      state.SkipWithError(e.message.c_str());
      return;
    }
    glFinish();
  }
  for (auto _ : state) {
    state.PauseTiming();
    g_target.clear();
    glFinish();
    state.ResumeTiming();
    if (Error e = r->renderScene(scene, view, o, t, &st)) {
      state.SkipWithError(e.message.c_str());
      return;
    }
    glFinish();
  }
  state.counters["boxes"] = static_cast<double>(st.total.nodes_visited);
  state.counters["pixels"] = static_cast<double>(st.total.pixels_covered);
  state.counters["voxels"] = static_cast<double>(st.total.voxels_drawn);
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<char*> rest;
  std::string file;
  for (int i = 0; i < argc; ++i) {
    const char* a = argv[i];
    if (i > 0 && std::strncmp(a, "--width=", 8) == 0) g_width = static_cast<std::uint32_t>(std::strtoul(a + 8, nullptr, 10));
    else if (i > 0 && std::strncmp(a, "--height=", 9) == 0) g_height = static_cast<std::uint32_t>(std::strtoul(a + 9, nullptr, 10));
    else if (i > 0 && std::strncmp(a, "--count=", 8) == 0) g_count = static_cast<std::uint32_t>(std::strtoul(a + 8, nullptr, 10));
    else if (i > 0 && a[0] != '-' && file.empty()) file = a;
    else rest.push_back(argv[i]);
  }
  if (file.empty() || g_width < 1 || g_height < 1 || g_count < 1) {
    std::fprintf(stderr, "usage: bench-gl-scene FILE.svo [--count=N] [--width=W --height=H] [benchmark flags]\n");
    return 1;
  }
  if (Error e = openObject(file, &g_object)) {
    std::fprintf(stderr, "bench-gl-scene: %s\n", e.message.c_str());
    return 2;
  }
  const Bounds b = g_object->bounds();
  g_size = std::max({b.max.x - b.min.x, b.max.y - b.min.y, b.max.z - b.min.z, 1e-6f});
  Error err;
  g_ctx = gl::GlContext::create({}, &err);
  if (!g_ctx) {
    std::fprintf(stderr, "bench-gl-scene: no OpenGL context: %s\n", err.message.c_str());
    return 4;
  }
  g_bind = std::make_unique<gl::GlContext::Binding>(*g_ctx);
  if (!g_bind->ok()) {
    std::fprintf(stderr, "bench-gl-scene: %s\n", g_bind->error().c_str());
    return 4;
  }
  g_target.make(g_width, g_height);
  std::printf("GL_RENDERER %s; %u instances, %ux%u\n", reinterpret_cast<const char*>(glGetString(GL_RENDERER)), g_count,
              g_width, g_height);
  int n = static_cast<int>(rest.size());
  benchmark::Initialize(&n, rest.data());
  for (const char* view : {"none", "few", "ground", "all"}) {
    benchmark::RegisterBenchmark((std::string("cull/linear/") + view).c_str(), BM_Cull, gl::GlCulling::Linear,
                                 std::string(view))
        ->Unit(benchmark::kMicrosecond);
    benchmark::RegisterBenchmark((std::string("cull/bvh/") + view).c_str(), BM_Cull, gl::GlCulling::Bvh,
                                 std::string(view))
        ->Unit(benchmark::kMicrosecond);
  }
  benchmark::RegisterBenchmark("frame/measure off", BM_Frame, false)->Unit(benchmark::kMillisecond)->UseRealTime();
  benchmark::RegisterBenchmark("frame/measure on", BM_Frame, true)->Unit(benchmark::kMillisecond)->UseRealTime();
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  g_bind.reset();
  g_ctx.reset();
  return 0;
}
