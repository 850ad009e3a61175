// Headless context creation on each platform, clear errors where none can be made, several
// renderers at once, calls from other threads, and shader compile errors reported with the log.
#include "gl_test_util.h"
#include "svo/runtime/image_metrics.h"

#include <epoxy/gl.h>

#include <thread>

using namespace svo;
using namespace svo::runtime;
using svo::runtime::gl::ContextOptions;
using svo::runtime::gl::GlContext;
using svo::runtime::gl::Platform;

TEST(GlContext, ParsesNames) {
  Platform p = Platform::Auto;
  EXPECT_TRUE(gl::parsePlatform("device", &p));
  EXPECT_EQ(p, Platform::Device);
  EXPECT_TRUE(gl::parsePlatform("surfaceless", &p));
  EXPECT_EQ(p, Platform::Surfaceless);
  EXPECT_FALSE(gl::parsePlatform("x11", &p));
  gl::Pipeline q = gl::Pipeline::Compute;
  EXPECT_TRUE(gl::parsePipeline("raster", &q));
  EXPECT_EQ(q, gl::Pipeline::Raster);
  EXPECT_FALSE(gl::parsePipeline("vulkan", &q));
  EXPECT_STREQ(gl::pipelineName(gl::Pipeline::Compute), "compute");
}

// Each platform either gives a 4.5 context or says why; Auto gives one wherever any does.
TEST(GlContext, CreatesOnEachPlatform) {
  SVO_GL_OR_SKIP(shared);
  int made = 0;
  for (Platform p : {Platform::Surfaceless, Platform::Device}) {
    ContextOptions o;
    o.platform = p;
    o.debug = true;
    Error err;
    std::unique_ptr<GlContext> c = GlContext::create(o, &err);
    if (!c) {
      EXPECT_EQ(err.code, ErrorCode::Unsupported) << gl::platformName(p);
      EXPECT_NE(err.message, "") << gl::platformName(p);
      std::printf("%s: %s\n", gl::platformName(p), err.message.c_str());
      continue;
    }
    ++made;
    EXPECT_TRUE(err.ok()) << err.message;
    EXPECT_NE(c->info().renderer, "");
    EXPECT_NE(c->info().version.find("4."), std::string::npos) << c->info().version;
    EXPECT_TRUE(c->info().debug);
    std::printf("%s: %s | %s | %s\n", c->info().platform.c_str(), c->info().vendor.c_str(), c->info().renderer.c_str(),
                c->info().version.c_str());
  }
  EXPECT_GE(made, 1);
}

TEST(GlContext, ImpossibleRequestIsAClearError) {
  ContextOptions o;
  o.platform = Platform::Device;
  o.device_index = 1000;
  Error err;
  std::unique_ptr<GlContext> c = GlContext::create(o, &err);
  EXPECT_EQ(c, nullptr);
  EXPECT_EQ(err.code, ErrorCode::Unsupported);
  EXPECT_NE(err.message.find("no headless OpenGL 4.5 context"), std::string::npos) << err.message;
  // The CPU backend is unaffected.
  CpuRenderer cpu;
  test::GlShape& s = test::glShapes()[0];
  Frame f;
  RenderOptions ro;
  ro.lambda = 3;
  EXPECT_EQ(cpu.render(s.obj, test::viewOf(s.obj, 32, 24, {0, 0, 1}), ro, &f).message, "");
  EXPECT_GT(f.stats.pixels_covered, 0u);
  // And the GL factory reports it the same way.
  gl::GlOptions go;
  go.context = o;
  Error why;
  EXPECT_EQ(gl::makeGlRenderer(go, &why), nullptr);
  EXPECT_EQ(why.code, ErrorCode::Unsupported);
  EXPECT_NE(why.message, "");
}

// Two renderers (two contexts) at once, and a call from another thread, give the same images.
TEST(GlContext, SeveralRenderersAndThreads) {
  SVO_GL_OR_SKIP(first);
  gl::GlOptions o;
  std::string err;
  o.context = test::testContextOptions(&err);
  o.pipeline = gl::Pipeline::Raster;
  Error why;
  std::unique_ptr<gl::GlRenderer> second = gl::GlRenderer::create(o, &why);
  ASSERT_NE(second, nullptr) << err << why.message;
  first->setPipeline(gl::Pipeline::Raster);
  test::GlShape& s = test::glShapes()[2];
  const Camera cam = test::viewOf(s.obj, 96, 64, {0.3, 0.4, 1.0});
  const Frame a = test::renderWith(*first, s.obj, cam, 3.5, Transition::Paper);
  const Frame b = test::renderWith(*second, s.obj, cam, 3.5, Transition::Paper);
  EXPECT_EQ(a.color, b.color);
  Frame c;
  std::thread t([&] { c = test::renderWith(*first, s.obj, cam, 3.5, Transition::Paper); });
  t.join();
  EXPECT_EQ(a.color, c.color);
  EXPECT_EQ(a.ids, c.ids);
  // GPU memory is reported per object and freed by evict.
  const gl::GpuMemory mem = second->memory(s.obj);
  EXPECT_GT(mem.attributes, 0u);
  EXPECT_GT(mem.coordinates, 0u);  // the raster pipeline built its coordinates
  std::uint64_t nodes = 0;
  for (std::uint32_t l = 0; l < s.obj.levelCount(); ++l) nodes += s.obj.level(l).node_count;
  EXPECT_GE(mem.attributes, 5 * nodes);
  EXPECT_LE(mem.total(), 16 * nodes + 64 * s.obj.levelCount() + 4096);
  std::printf("GPU memory of '%s' (%llu nodes, file %llu bytes): structure %llu, attributes %llu, directions %llu, "
              "coordinates %llu, total %llu bytes; targets %llu bytes at 96x64\n",
              s.name, static_cast<unsigned long long>(nodes), static_cast<unsigned long long>(s.obj.fileBytes()),
              static_cast<unsigned long long>(mem.structure), static_cast<unsigned long long>(mem.attributes),
              static_cast<unsigned long long>(mem.directions), static_cast<unsigned long long>(mem.coordinates),
              static_cast<unsigned long long>(mem.total()), static_cast<unsigned long long>(second->targetBytes()));
  second->evict(s.obj);
  EXPECT_EQ(second->memory(s.obj).total(), 0u);
  EXPECT_GT(second->targetBytes(), 0u);
}

// A camera inside a drawn box sees it at depth 0 on every pixel, like the CPU tracer.
TEST(GlContext, CameraInsideABox) {
  SVO_GL_OR_SKIP(gl);
  CpuRenderer cpu;
  test::GlShape& s = test::glShapes()[1];  // solid box
  Camera cam;
  cam.width = 64;
  cam.height = 48;
  cam.eye = glm::dvec3(0.05, 0.02, 0.03);
  cam.target = glm::dvec3(0.5, 0.1, -1.0);
  const Frame ref = test::renderWith(cpu, s.obj, cam, 1, Transition::Discrete);
  ASSERT_EQ(ref.stats.pixels_covered, 64u * 48u);
  ASSERT_EQ(ref.depth[0], 0.0f);
  for (gl::Pipeline p : {gl::Pipeline::Compute, gl::Pipeline::Raster}) {
    gl->setPipeline(p);
    const Frame f = test::renderWith(*gl, s.obj, cam, 1, Transition::Discrete);
    EXPECT_EQ(f.stats.pixels_covered, ref.stats.pixels_covered) << gl->name();
    EXPECT_EQ(f.color, ref.color) << gl->name();
    EXPECT_EQ(f.depth, ref.depth) << gl->name();
  }
}

// Compile and link errors come back as text with the driver's log, not as a crash.
TEST(GlContext, ShaderErrorsCarryTheLog) {
  SVO_GL_OR_SKIP(gl);
  EXPECT_EQ(gl->checkComputeShader("#version 450\nlayout(local_size_x = 1) in;\nvoid main() {}\n", "ok").message, "");
  const Error compile =
      gl->checkComputeShader("#version 450\nlayout(local_size_x = 1) in;\nvoid main() { undeclared = 1; }\n", "broken");
  EXPECT_EQ(compile.code, ErrorCode::BackendFailure);
  const std::string& e = compile.message;
  EXPECT_NE(e.find("shader compile error in program 'broken'"), std::string::npos) << e;
  EXPECT_NE(e.find("undeclared"), std::string::npos) << e;
  // A shader without main compiles and fails to link: the link log comes back.
  const std::string l =
      gl->checkComputeShader("#version 450\nlayout(local_size_x = 1) in;\nvoid helper() {}\n", "nomain").message;
  const std::string prefix = "program link error in 'nomain': ";
  ASSERT_EQ(l.rfind(prefix, 0), 0u) << l;
  EXPECT_GT(l.size(), prefix.size() + 4) << "the driver's log is missing: " << l;
  std::printf("link error: %s\n", l.c_str());
  // The renderer still works afterwards.
  test::GlShape& s = test::glShapes()[0];
  const Frame f = test::renderWith(*gl, s.obj, test::viewOf(s.obj, 32, 24, {0, 0, 1}), 2, Transition::Paper);
  EXPECT_GT(f.stats.pixels_covered, 0u);
}

// GL errors are caught at the call: a debug context's callback names the error with the
// driver's message, and without one the glGetError drain that ends every operation reports its
// code. Either way takeErrors() returns it once and the renderers turn it into an error string.
TEST(GlContext, GlErrorsAreReported) {
  SVO_GL_OR_SKIP(shared);
  (void)shared;
  for (bool debug : {true, false}) {
    std::string err;
    ContextOptions o = test::testContextOptions(&err);
    o.debug = debug;
    Error why;
    std::unique_ptr<GlContext> c = GlContext::create(o, &why);
    ASSERT_NE(c, nullptr) << err << why.message;
    GlContext::Binding bind(*c);
    ASSERT_TRUE(bind.ok()) << bind.error();
    EXPECT_EQ(c->takeErrors(), "");
    // A name glGenBuffers never returned: GL_INVALID_OPERATION in a core profile.
    glBindBuffer(GL_ARRAY_BUFFER, 0x7fffff00u);
    const std::string e = c->takeErrors();
    if (debug) {
      EXPECT_TRUE(c->info().debug);
      EXPECT_NE(e.find("GL debug: "), std::string::npos) << e;
    } else {
      EXPECT_FALSE(c->info().debug);
      EXPECT_NE(e.find("glGetError 0x0502"), std::string::npos) << e;  // GL_INVALID_OPERATION
    }
    EXPECT_EQ(c->takeErrors(), "");  // reported once
    std::printf("%s context: %s\n", debug ? "debug" : "non-debug", e.c_str());
  }
}
