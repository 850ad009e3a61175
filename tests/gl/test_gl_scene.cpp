// The scene renderer on the application's own context (gl_scene_renderer.h): a mesh drawn with
// plain GL and voxel instances drawn into the same framebuffer occlude each other as a CPU
// composite says (the CPU tracer per instance, the mesh's depth computed analytically), and
// every piece of GL state the call changes is put back.
#include "gl_test_util.h"
#include "svo/runtime/gl/gl_scene_renderer.h"
#include "svo/runtime/scene.h"

#include <epoxy/gl.h>
#include <glm/gtc/matrix_transform.hpp>
#include <glm/gtc/type_ptr.hpp>

#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <string>
#include <vector>

using namespace svo;
using namespace svo::runtime;
using svo::runtime::gl::GlContext;
using svo::runtime::gl::GlSceneRenderer;
using svo::runtime::gl::GlTargets;

namespace {

constexpr std::uint32_t kW = 160, kH = 120;
constexpr std::uint8_t kMeshRgb[3] = {255, 0, 255};  // no shaded voxel of the test box is magenta
constexpr std::uint8_t kClearRgb[3] = {10, 20, 30};

GLuint compile(const char* vs, const char* fs) {
  GLuint p = glCreateProgram();
  for (auto [type, src] : {std::pair<GLenum, const char*>{GL_VERTEX_SHADER, vs}, {GL_FRAGMENT_SHADER, fs}}) {
    GLuint s = glCreateShader(type);
    glShaderSource(s, 1, &src, nullptr);
    glCompileShader(s);
    GLint ok = 0;
    glGetShaderiv(s, GL_COMPILE_STATUS, &ok);
    EXPECT_TRUE(ok) << "test shader does not compile";
    glAttachShader(p, s);
    glDeleteShader(s);
  }
  glLinkProgram(p);
  return p;
}

// The application's mesh: a quad on the plane z = kSlope * x + kOffset (world), wide enough to
// fill the view, tilted so that it passes through both instances: part of each box lies in
// front of it and part behind.
constexpr float kSlope = 0.35f, kOffset = 0.05f;

struct App {
  GLuint prog = 0, vao = 0, vbo = 0, fbo = 0, color = 0, depth = 0;
  glm::mat4 viewProj{1.0f};
  App() {
    prog = compile(R"(#version 450 core
layout(location = 0) in vec3 aPos;
layout(location = 0) uniform mat4 uMvp;
void main() { gl_Position = uMvp * vec4(aPos, 1.0); })",
                   R"(#version 450 core
layout(location = 0) out vec4 oColor;
void main() { oColor = vec4(1.0, 0.0, 1.0, 1.0); })");
    const float e = 6.0f;
    const float quad[] = {-e, -e, kSlope * -e + kOffset, e, -e, kSlope * e + kOffset, -e, e, kSlope * -e + kOffset,
                          e,  e,  kSlope * e + kOffset};
    glCreateBuffers(1, &vbo);
    glNamedBufferStorage(vbo, sizeof quad, quad, 0);
    glCreateVertexArrays(1, &vao);
    glVertexArrayVertexBuffer(vao, 0, vbo, 0, 3 * sizeof(float));
    glEnableVertexArrayAttrib(vao, 0);
    glVertexArrayAttribFormat(vao, 0, 3, GL_FLOAT, GL_FALSE, 0);
    glVertexArrayAttribBinding(vao, 0, 0);
    glCreateTextures(GL_TEXTURE_2D, 1, &color);
    glTextureStorage2D(color, 1, GL_RGBA8, kW, kH);
    glCreateTextures(GL_TEXTURE_2D, 1, &depth);
    glTextureStorage2D(depth, 1, GL_DEPTH_COMPONENT32F, kW, kH);
    glCreateFramebuffers(1, &fbo);
    glNamedFramebufferTexture(fbo, GL_COLOR_ATTACHMENT0, color, 0);
    glNamedFramebufferTexture(fbo, GL_DEPTH_ATTACHMENT, depth, 0);
    EXPECT_EQ(glCheckNamedFramebufferStatus(fbo, GL_FRAMEBUFFER), static_cast<GLenum>(GL_FRAMEBUFFER_COMPLETE));
  }
  ~App() {
    glUseProgram(0);
    glDeleteProgram(prog);
    glDeleteVertexArrays(1, &vao);
    glDeleteBuffers(1, &vbo);
    glDeleteFramebuffers(1, &fbo);
    glDeleteTextures(1, &color);
    glDeleteTextures(1, &depth);
  }
  // Clears and draws the mesh with plain GL, as an application's renderer would.
  void drawMesh() {
    const float clear[4] = {kClearRgb[0] / 255.0f, kClearRgb[1] / 255.0f, kClearRgb[2] / 255.0f, 1.0f};
    glClearNamedFramebufferfv(fbo, GL_COLOR, 0, clear);
    const float one = 1.0f;
    glClearNamedFramebufferfv(fbo, GL_DEPTH, 0, &one);
    glBindFramebuffer(GL_FRAMEBUFFER, fbo);
    glViewport(0, 0, kW, kH);
    glEnable(GL_DEPTH_TEST);
    glDepthFunc(GL_LESS);
    glDepthMask(GL_TRUE);
    glUseProgram(prog);
    glUniformMatrix4fv(0, 1, GL_FALSE, glm::value_ptr(viewProj));
    glBindVertexArray(vao);
    glDrawArrays(GL_TRIANGLE_STRIP, 0, 4);
    glBindFramebuffer(GL_FRAMEBUFFER, 0);
  }
  // Colour (RGB, rows top first) and window depth (rows top first).
  void read(std::vector<std::uint8_t>* rgb, std::vector<float>* z) {
    std::vector<std::uint8_t> rgba(4 * kW * kH);
    glGetTextureImage(color, 0, GL_RGBA, GL_UNSIGNED_BYTE, static_cast<GLsizei>(rgba.size()), rgba.data());
    std::vector<float> d(kW * kH);
    glGetTextureImage(depth, 0, GL_DEPTH_COMPONENT, GL_FLOAT, static_cast<GLsizei>(d.size() * 4), d.data());
    rgb->assign(3 * kW * kH, 0);
    z->assign(kW * kH, 0.0f);
    for (std::uint32_t y = 0; y < kH; ++y)
      for (std::uint32_t x = 0; x < kW; ++x) {
        const std::size_t t = static_cast<std::size_t>(kH - 1 - y) * kW + x, q = static_cast<std::size_t>(y) * kW + x;
        for (int c = 0; c < 3; ++c) (*rgb)[3 * q + c] = rgba[4 * t + c];
        (*z)[q] = d[t];
      }
  }
};

struct SceneSetup {
  std::shared_ptr<const SvoObject> object;
  Scene scene;
  Transform toWorld[2];
  Camera camera;
  CameraBasis view;
  glm::mat4 proj{1.0f}, viewMat{1.0f};
};

// Two instances of the solid box: one rotated about y, one rotated about a tilted axis, both
// moved (rigid transforms, so the CPU check can move its camera instead).
void makeSetup(SceneSetup* s) {
  s->object = std::make_shared<const SvoObject>(test::toObject(test::solidBox(32), "box"));
  ObjectHandle oh = kInvalidHandle;
  ASSERT_TRUE(s->scene.addObject(s->object, &oh).ok());
  s->toWorld[0] = Transform::translation(-0.75f, 0.05f, 0.0f) * Transform::rotation(35.0f, 0.0f, 1.0f, 0.0f);
  s->toWorld[1] = Transform::translation(0.75f, -0.05f, -0.1f) * Transform::rotation(-50.0f, 0.6f, 0.8f, 0.0f);
  for (std::uint32_t i = 0; i < 2; ++i) {
    InstanceHandle ih = kInvalidHandle;
    ASSERT_TRUE(s->scene.addInstance(oh, s->toWorld[i], 7 + i, &ih).ok());
  }
  Camera& c = s->camera;
  c.eye = {0.4, 1.2, 3.6};
  c.target = {0.0, 0.0, 0.0};
  c.fov_deg = 45.0;
  c.width = kW;
  c.height = kH;
  c.near_depth = 0.5;
  c.far_depth = 20.0;
  ASSERT_EQ(validateCamera(c).message, "");
  s->view = cameraBasis(c);
  s->proj = glm::perspective(static_cast<float>(glm::radians(c.fov_deg)), static_cast<float>(kW) / kH,
                             static_cast<float>(c.near_depth), static_cast<float>(c.far_depth));
  s->viewMat = glm::lookAt(glm::vec3(c.eye), glm::vec3(c.target), glm::vec3(c.up));
  // camera.h: cameraBasis sets the depth row from glm::perspective of near and far.
  EXPECT_NEAR(s->view.proj_zz, s->proj[2][2], 1e-6f * std::fabs(s->proj[2][2]));
  EXPECT_NEAR(s->view.proj_zw, s->proj[3][2], 1e-6f * std::fabs(s->proj[3][2]));
}

float windowOf(const glm::mat4& p, float t) { return 0.5f * ((p[2][2] * -t + p[3][2]) / t) + 0.5f; }

// The CPU composite: per pixel the nearest of the mesh (the ray meets the plane analytically)
// and each instance (the CPU tracer with the camera moved by the instance's inverse).
struct Composite {
  std::vector<std::uint8_t> rgb;
  std::vector<float> meshT, voxelT;  // +inf where absent
};

Composite cpuComposite(const SceneSetup& s) {
  Composite out;
  const std::size_t n = static_cast<std::size_t>(kW) * kH;
  out.meshT.assign(n, std::numeric_limits<float>::infinity());
  out.voxelT = out.meshT;
  out.rgb.assign(3 * n, 0);
  std::vector<std::uint8_t> voxelRgb(3 * n, 0);
  CpuRenderer cpu;
  for (const Transform& tw : s.toWorld) {
    const Transform inv = tw.inverse();
    Camera c = s.camera;
    const glm::vec3 eye = inv.point(glm::vec3(c.eye)), target = inv.point(glm::vec3(c.target));
    c.eye = glm::dvec3(eye);
    c.target = glm::dvec3(target);
    c.up = glm::dvec3(inv.vector(glm::vec3(c.up)));
    c.near_depth = 0.0;  // the tracer's own clipping is not under test; near is far from the boxes
    c.far_depth = std::numeric_limits<double>::infinity();
    RenderOptions o;
    o.lambda = s.object->finestLevel();
    Frame f;
    EXPECT_EQ(cpu.render(*s.object, c, o, &f).message, "");
    for (std::size_t i = 0; i < n; ++i)
      if (f.coverage[i] && f.depth[i] < out.voxelT[i]) {
        out.voxelT[i] = f.depth[i];
        for (int k = 0; k < 3; ++k) voxelRgb[3 * i + k] = f.color[3 * i + k];
      }
  }
  for (std::uint32_t y = 0; y < kH; ++y)
    for (std::uint32_t x = 0; x < kW; ++x) {
      const std::size_t i = static_cast<std::size_t>(y) * kW + x;
      const glm::vec3 d = s.view.rayDirection(x, y), o = s.view.eye;
      // Plane z - kSlope x = kOffset.
      const float denom = d.z - kSlope * d.x;
      if (std::fabs(denom) > 1e-9f) {
        const float t = (kOffset - (o.z - kSlope * o.x)) / denom;
        if (t >= s.camera.near_depth && t <= s.camera.far_depth) out.meshT[i] = t;
      }
      const std::uint8_t* src = kClearRgb;
      if (out.voxelT[i] < out.meshT[i]) src = &voxelRgb[3 * i];
      else if (std::isfinite(out.meshT[i])) src = kMeshRgb;
      for (int k = 0; k < 3; ++k) out.rgb[3 * i + k] = src[k];
    }
  return out;
}

bool isRgb(const std::uint8_t* p, const std::uint8_t* q) { return p[0] == q[0] && p[1] == q[1] && p[2] == q[2]; }

// CPU targets over the test's image size: RGB8 colour and window depth.
RenderTargets windowTargets(std::vector<std::uint8_t>* rgb, std::vector<float>* z) {
  RenderTargets t;
  t.width = kW;
  t.height = kH;
  t.color = rgb->data();
  t.color_stride = 3 * kW;
  t.depth = z->data();
  t.depth_stride = kW;
  t.depth_mode = DepthMode::Window;
  return t;
}

// Pixels where two renders differ: coverage (clear colour or not), colour by more than 1 in a
// channel, window depth by more than 2e-6; `covered` counts the reference's covered pixels.
struct ImageDiff {
  std::uint64_t covered = 0, coverage = 0, color = 0, depth = 0;
};
ImageDiff compareImages(const std::vector<std::uint8_t>& rgb, const std::vector<float>& z,
                        const std::vector<std::uint8_t>& refRgb, const std::vector<float>& refZ) {
  ImageDiff d;
  for (std::size_t i = 0; i < refZ.size(); ++i) {
    const bool g = !isRgb(&rgb[3 * i], kClearRgb), q = !isRgb(&refRgb[3 * i], kClearRgb);
    d.covered += q;
    d.coverage += g != q;
    for (int k = 0; k < 3; ++k)
      if (std::abs(int(rgb[3 * i + k]) - int(refRgb[3 * i + k])) > 1) {
        ++d.color;
        break;
      }
    if (std::fabs(z[i] - refZ[i]) > 2e-6f) ++d.depth;
  }
  return d;
}

}  // namespace

// The application's context current for the test, the scene of makeSetup, the application's
// framebuffer and mesh, and a scene renderer created on that context.
class GlScene : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string why;
    ctx = test::sharedAppContext(&why);
    if (ctx == nullptr) {
      if (test::requireGl()) FAIL() << "SVO_REQUIRE_GL=1 but: " << why;
      GTEST_SKIP() << "no OpenGL 4.5 context: " << why;
    }
    bind = std::make_unique<GlContext::Binding>(*ctx);
    ASSERT_TRUE(bind->ok()) << bind->error();
    makeSetup(&s);
    app = std::make_unique<App>();
    app->viewProj = s.proj * s.viewMat;
    Error err;
    r = GlSceneRenderer::create({}, &err);
    ASSERT_NE(r, nullptr) << err.message;
  }
  // Destroyed in reverse order: the renderer and the application's objects while the context
  // is still current.
  GlContext* ctx = nullptr;
  std::unique_ptr<GlContext::Binding> bind;
  SceneSetup s;
  std::unique_ptr<App> app;
  std::unique_ptr<GlSceneRenderer> r;
};

// Mesh first with plain GL, then two voxel instances into the same FBO with the depth test:
// the picture and the depth buffer are the CPU composite's, with occlusion in both directions.
TEST_F(GlScene, InstancesAndMeshOccludeEachOtherLikeTheCpuComposite) {
  Error err;
  app->drawMesh();
  GlTargets t;
  t.framebuffer = app->fbo;
  t.viewport = {0, 0, kW, kH};
  SceneRenderOptions o;
  o.base.lambda = s.object->finestLevel();
  SceneStats st;
  err = r->renderScene(s.scene, s.view, o, t, &st);
  ASSERT_TRUE(err.ok()) << err.message;
  EXPECT_EQ(ctx->takeErrors(), "");
  // One upload, shared by both instances.
  EXPECT_EQ(r->objectBytes(), r->memory(*s.object).total());
  EXPECT_GT(r->objectBytes(), 0u);
  ASSERT_EQ(st.instances.size(), 2u);
  EXPECT_EQ(st.visible_instances, 2u);
  EXPECT_EQ(st.instances[0].user_id, 7u);
  EXPECT_EQ(st.instances[1].user_id, 8u);

  std::vector<std::uint8_t> rgb;
  std::vector<float> z;
  app->read(&rgb, &z);
  const Composite ref = cpuComposite(s);
  std::uint64_t voxelOverMesh = 0, meshOverVoxel = 0, classDiffer = 0, decisionDiffer = 0, colorDiffer = 0,
                depthDiffer = 0, voxelPixels = 0;
  for (std::size_t i = 0; i < rgb.size() / 3; ++i) {
    const bool mesh = std::isfinite(ref.meshT[i]), voxel = std::isfinite(ref.voxelT[i]);
    const bool refVoxelWins = voxel && ref.voxelT[i] < ref.meshT[i];
    if (mesh && refVoxelWins) ++voxelOverMesh;
    if (mesh && voxel && !refVoxelWins) ++meshOverVoxel;
    const std::uint8_t* g = &rgb[3 * i];
    const bool glMesh = isRgb(g, kMeshRgb), glClear = isRgb(g, kClearRgb), glVoxel = !glMesh && !glClear;
    if (glVoxel != refVoxelWins || glMesh != (mesh && !refVoxelWins)) ++classDiffer;
    // Where both the mesh and a voxel cover the pixel and their depths are clearly apart, the
    // depth test must decide as the composite does.
    if (mesh && voxel && std::fabs(ref.voxelT[i] - ref.meshT[i]) > 1e-3f * ref.meshT[i] && glVoxel != refVoxelWins)
      ++decisionDiffer;
    if (glVoxel && refVoxelWins) {
      ++voxelPixels;
      for (int k = 0; k < 3; ++k)
        if (std::abs(int(g[k]) - int(ref.rgb[3 * i + k])) > 1) {
          ++colorDiffer;
          break;
        }
      if (std::fabs(z[i] - windowOf(s.proj, ref.voxelT[i])) > 2e-6f) ++depthDiffer;
    }
    if (glMesh && mesh && !refVoxelWins && std::fabs(z[i] - windowOf(s.proj, ref.meshT[i])) > 2e-6f) ++depthDiffer;
    if (glClear && !mesh && !voxel && z[i] != 1.0f) ++depthDiffer;
  }
  const double n = static_cast<double>(kW) * kH;
  std::printf("scene composite: %llu voxel-over-mesh, %llu mesh-over-voxel pixels; %llu class, %llu decision, "
              "%llu colour, %llu depth differences\n",
              static_cast<unsigned long long>(voxelOverMesh), static_cast<unsigned long long>(meshOverVoxel),
              static_cast<unsigned long long>(classDiffer), static_cast<unsigned long long>(decisionDiffer),
              static_cast<unsigned long long>(colorDiffer), static_cast<unsigned long long>(depthDiffer));
  EXPECT_GT(voxelOverMesh, 300u);  // occlusion both ways, in quantity
  EXPECT_GT(meshOverVoxel, 300u);
  EXPECT_LE(static_cast<double>(classDiffer), 0.005 * n);
  EXPECT_LE(static_cast<double>(decisionDiffer), 0.001 * n);
  EXPECT_LE(static_cast<double>(colorDiffer), 0.01 * static_cast<double>(voxelPixels));
  EXPECT_LE(static_cast<double>(depthDiffer), 0.005 * n);

  // The CPU scene renderer composited into targets that already hold the mesh (its colour,
  // and its window depth computed analytically) gives the same picture and depth buffer.
  std::vector<std::uint8_t> cpuRgb(3 * kW * kH);
  std::vector<float> cpuZ(kW * kH);
  for (std::size_t i = 0; i < cpuZ.size(); ++i) {
    const bool mesh = std::isfinite(ref.meshT[i]);
    cpuZ[i] = mesh ? windowOf(s.proj, ref.meshT[i]) : 1.0f;
    for (int k = 0; k < 3; ++k) cpuRgb[3 * i + k] = mesh ? kMeshRgb[k] : kClearRgb[k];
  }
  std::unique_ptr<SceneRenderer> cpuScene = makeCpuSceneRenderer();
  err = cpuScene->renderScene(s.scene, s.view, o, windowTargets(&cpuRgb, &cpuZ), nullptr);
  ASSERT_TRUE(err.ok()) << err.message;
  const ImageDiff d = compareImages(rgb, z, cpuRgb, cpuZ);
  std::printf("against the CPU scene renderer: %llu coverage, %llu colour, %llu depth differences of %llu pixels\n",
              static_cast<unsigned long long>(d.coverage), static_cast<unsigned long long>(d.color),
              static_cast<unsigned long long>(d.depth), static_cast<unsigned long long>(cpuZ.size()));
  EXPECT_LE(static_cast<double>(d.color), 0.005 * n);
  EXPECT_LE(static_cast<double>(d.depth), 0.005 * n);
}

namespace {

// The GL state renderScene may touch, read back with glGet*.
std::vector<std::pair<std::string, std::int64_t>> snapshot() {
  std::vector<std::pair<std::string, std::int64_t>> v;
  auto geti = [&](const char* name, GLenum e) {
    GLint x[4] = {0, 0, 0, 0};
    glGetIntegerv(e, x);
    v.emplace_back(name, x[0]);
  };
  auto geti4 = [&](const char* name, GLenum e) {
    GLint x[4] = {0, 0, 0, 0};
    glGetIntegerv(e, x);
    for (int k = 0; k < 4; ++k) v.emplace_back(std::string(name) + "[" + std::to_string(k) + "]", x[k]);
  };
  auto on = [&](const char* name, GLenum e) { v.emplace_back(name, glIsEnabled(e)); };
  geti("program", GL_CURRENT_PROGRAM);
  geti("vao", GL_VERTEX_ARRAY_BINDING);
  geti("draw fbo", GL_DRAW_FRAMEBUFFER_BINDING);
  geti("read fbo", GL_READ_FRAMEBUFFER_BINDING);
  geti4("viewport", GL_VIEWPORT);
  geti4("scissor box", GL_SCISSOR_BOX);
  on("scissor test", GL_SCISSOR_TEST);
  on("depth test", GL_DEPTH_TEST);
  geti("depth func", GL_DEPTH_FUNC);
  geti("depth mask", GL_DEPTH_WRITEMASK);
  on("blend", GL_BLEND);
  on("cull face", GL_CULL_FACE);
  geti("cull face mode", GL_CULL_FACE_MODE);
  geti("front face", GL_FRONT_FACE);
  on("stencil test", GL_STENCIL_TEST);
  on("framebuffer srgb", GL_FRAMEBUFFER_SRGB);
  on("depth clamp", GL_DEPTH_CLAMP);
  on("clip distance 0", GL_CLIP_DISTANCE0);
  geti("polygon mode", GL_POLYGON_MODE);
  geti4("color mask", GL_COLOR_WRITEMASK);
  {
    GLboolean m[4];
    glGetBooleani_v(GL_COLOR_WRITEMASK, 1, m);
    for (int k = 0; k < 4; ++k) v.emplace_back("color mask 1[" + std::to_string(k) + "]", m[k]);
  }
  // The key read-back of GlTargets::measure: the pixel-pack state, and the read framebuffer
  // (the depth copy is a DSA blit).
  geti("pixel pack buffer", GL_PIXEL_PACK_BUFFER_BINDING);
  geti("pack alignment", GL_PACK_ALIGNMENT);
  geti("pack row length", GL_PACK_ROW_LENGTH);
  geti("pack skip rows", GL_PACK_SKIP_ROWS);
  geti("pack skip pixels", GL_PACK_SKIP_PIXELS);
  geti("pack image height", GL_PACK_IMAGE_HEIGHT);
  geti("pack skip images", GL_PACK_SKIP_IMAGES);
  geti("pack swap bytes", GL_PACK_SWAP_BYTES);
  geti("pack lsb first", GL_PACK_LSB_FIRST);
  geti("active texture", GL_ACTIVE_TEXTURE);
  geti("texture 2d", GL_TEXTURE_BINDING_2D);
  geti("array buffer", GL_ARRAY_BUFFER_BINDING);
  geti("uniform buffer", GL_UNIFORM_BUFFER_BINDING);
  geti("storage buffer", GL_SHADER_STORAGE_BUFFER_BINDING);
  for (GLuint i = 0; i < 11; ++i) {
    GLint b = 0;
    GLint64 start = 0, size = 0;
    glGetIntegeri_v(GL_SHADER_STORAGE_BUFFER_BINDING, i, &b);
    glGetInteger64i_v(GL_SHADER_STORAGE_BUFFER_START, i, &start);
    glGetInteger64i_v(GL_SHADER_STORAGE_BUFFER_SIZE, i, &size);
    v.emplace_back("ssbo " + std::to_string(i), b);
    v.emplace_back("ssbo start " + std::to_string(i), start);
    v.emplace_back("ssbo size " + std::to_string(i), size);
  }
  {
    GLint b = 0;
    GLint64 start = 0, size = 0;
    glGetIntegeri_v(GL_UNIFORM_BUFFER_BINDING, 0, &b);
    glGetInteger64i_v(GL_UNIFORM_BUFFER_START, 0, &start);
    glGetInteger64i_v(GL_UNIFORM_BUFFER_SIZE, 0, &size);
    v.emplace_back("ubo 0", b);
    v.emplace_back("ubo start 0", start);
    v.emplace_back("ubo size 0", size);
  }
  return v;
}

}  // namespace

// Unusual application state before the call (every listed piece away from its default) is the
// same after it, read back with glGet*; the draw still lands in the target FBO.
TEST_F(GlScene, RestoresTheApplicationsGlState) {
  Error err;
  GLuint other = 0, buf = 0, tex = 0;
  glCreateFramebuffers(1, &other);
  glCreateBuffers(1, &buf);
  glNamedBufferStorage(buf, 4096, nullptr, GL_DYNAMIC_STORAGE_BIT);
  glCreateTextures(GL_TEXTURE_2D, 1, &tex);
  auto applyOdd = [&] {
    glUseProgram(app->prog);
    glBindVertexArray(app->vao);
    glBindFramebuffer(GL_DRAW_FRAMEBUFFER, other);
    glBindFramebuffer(GL_READ_FRAMEBUFFER, app->fbo);
    glViewport(3, 4, 50, 60);
    glScissor(1, 2, 30, 40);
    glEnable(GL_SCISSOR_TEST);
    glDisable(GL_DEPTH_TEST);
    glDepthFunc(GL_GEQUAL);
    glDepthMask(GL_FALSE);
    glEnable(GL_BLEND);
    glEnable(GL_CULL_FACE);
    glCullFace(GL_FRONT_AND_BACK);
    glFrontFace(GL_CW);
    glEnable(GL_STENCIL_TEST);
    glEnable(GL_FRAMEBUFFER_SRGB);
    glEnable(GL_DEPTH_CLAMP);
    glEnable(GL_CLIP_DISTANCE0);
    glPolygonMode(GL_FRONT_AND_BACK, GL_LINE);
    glColorMask(GL_TRUE, GL_FALSE, GL_TRUE, GL_FALSE);
    glActiveTexture(GL_TEXTURE3);
    glBindTexture(GL_TEXTURE_2D, tex);
    glBindBuffer(GL_ARRAY_BUFFER, app->vbo);
    glBindBufferRange(GL_UNIFORM_BUFFER, 0, buf, 256, 512);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 3, buf);
    glBindBufferRange(GL_SHADER_STORAGE_BUFFER, 8, buf, 1024, 64);
    glBindBuffer(GL_UNIFORM_BUFFER, app->vbo);
    glBindBuffer(GL_SHADER_STORAGE_BUFFER, 0);
    // A bound pixel-pack buffer and odd pack parameters would redirect or garble the key
    // read-back of GlTargets::measure if the renderer left them in place.
    glBindBuffer(GL_PIXEL_PACK_BUFFER, buf);
    glPixelStorei(GL_PACK_ALIGNMENT, 8);
    glPixelStorei(GL_PACK_ROW_LENGTH, 7);
    glPixelStorei(GL_PACK_SKIP_ROWS, 2);
    glPixelStorei(GL_PACK_SKIP_PIXELS, 3);
    glPixelStorei(GL_PACK_IMAGE_HEIGHT, 5);
    glPixelStorei(GL_PACK_SKIP_IMAGES, 1);
    glPixelStorei(GL_PACK_SWAP_BYTES, GL_TRUE);
    glPixelStorei(GL_PACK_LSB_FIRST, GL_TRUE);
  };
  auto resetDefaults = [&] {
    glUseProgram(0);
    glBindVertexArray(0);
    glBindFramebuffer(GL_FRAMEBUFFER, 0);
    glBindTexture(GL_TEXTURE_2D, 0);
    glActiveTexture(GL_TEXTURE0);
    glPolygonMode(GL_FRONT_AND_BACK, GL_FILL);
    glColorMask(GL_TRUE, GL_TRUE, GL_TRUE, GL_TRUE);
    glDepthMask(GL_TRUE);
    glDepthFunc(GL_LESS);
    glCullFace(GL_BACK);
    glFrontFace(GL_CCW);
    GLenum states[] = {GL_SCISSOR_TEST, GL_BLEND, GL_CULL_FACE, GL_STENCIL_TEST, GL_FRAMEBUFFER_SRGB, GL_DEPTH_CLAMP,
                       GL_CLIP_DISTANCE0};
    for (GLenum e : states) glDisable(e);
    glBindBuffer(GL_PIXEL_PACK_BUFFER, 0);
    glPixelStorei(GL_PACK_ALIGNMENT, 4);
    glPixelStorei(GL_PACK_ROW_LENGTH, 0);
    glPixelStorei(GL_PACK_SKIP_ROWS, 0);
    glPixelStorei(GL_PACK_SKIP_PIXELS, 0);
    glPixelStorei(GL_PACK_IMAGE_HEIGHT, 0);
    glPixelStorei(GL_PACK_SKIP_IMAGES, 0);
    glPixelStorei(GL_PACK_SWAP_BYTES, GL_FALSE);
    glPixelStorei(GL_PACK_LSB_FIRST, GL_FALSE);
  };
  auto compare = [&](const std::vector<std::pair<std::string, std::int64_t>>& before,
                     const std::vector<std::pair<std::string, std::int64_t>>& after, const char* when) {
    ASSERT_EQ(before.size(), after.size());
    for (std::size_t i = 0; i < before.size(); ++i)
      EXPECT_EQ(before[i].second, after[i].second) << when << ": " << before[i].first;
  };

  app->drawMesh();
  applyOdd();
  const auto before = snapshot();
  GlTargets t;
  t.framebuffer = app->fbo;
  t.viewport = {0, 0, kW, kH};
  SceneRenderOptions o;
  o.base.lambda = 3.5;
  err = r->renderScene(s.scene, s.view, o, t, nullptr);
  ASSERT_TRUE(err.ok()) << err.message;
  compare(before, snapshot(), "drawn");
  EXPECT_EQ(ctx->takeErrors(), "");

  // The voxels were drawn into app->fbo despite the application's state (polygon mode, masks,
  // culling, a disabled depth test): some pixel is neither the mesh nor the clear colour.
  resetDefaults();
  std::vector<std::uint8_t> rgb;
  std::vector<float> z;
  app->read(&rgb, &z);
  std::uint64_t voxels = 0;
  for (std::size_t i = 0; i < rgb.size() / 3; ++i)
    if (!isRgb(&rgb[3 * i], kMeshRgb) && !isRgb(&rgb[3 * i], kClearRgb)) ++voxels;
  EXPECT_GT(voxels, 500u);

  // The same with measured statistics (the key pass, the depth copy, the key read-back): the
  // state is restored, and the statistics equal those of the same frame drawn from default
  // state, which also equal the pixels the picture shows.
  app->drawMesh();
  applyOdd();
  compare(before, snapshot(), "test setup");
  t.measure = true;
  SceneStats odd;
  err = r->renderScene(s.scene, s.view, o, t, &odd);
  ASSERT_TRUE(err.ok()) << err.message;
  compare(before, snapshot(), "measured");
  EXPECT_EQ(ctx->takeErrors(), "");
  resetDefaults();
  app->drawMesh();
  SceneStats plain;
  err = r->renderScene(s.scene, s.view, o, t, &plain);
  ASSERT_TRUE(err.ok()) << err.message;
  ASSERT_EQ(plain.instances.size(), odd.instances.size());
  for (std::size_t i = 0; i < plain.instances.size(); ++i) {
    EXPECT_EQ(plain.instances[i].pixels_covered, odd.instances[i].pixels_covered) << i;
    EXPECT_EQ(plain.instances[i].voxels_drawn, odd.instances[i].voxels_drawn) << i;
  }
  EXPECT_EQ(plain.total.voxels_drawn, odd.total.voxels_drawn);
  EXPECT_EQ(plain.total.pixels_covered, voxels);
  glDeleteFramebuffers(1, &other);
  glDeleteBuffers(1, &buf);
  glDeleteTextures(1, &tex);
}

// Textures the application passes instead of a framebuffer give the same pixels; bad targets
// are clear errors that draw nothing.
TEST_F(GlScene, TexturesAndBadTargets) {
  Error err;
  SceneRenderOptions o;
  o.base.lambda = 4.25;
  GlTargets t;
  t.viewport = {0, 0, kW, kH};
  std::vector<std::uint8_t> viaFbo, viaTex;
  std::vector<float> zFbo, zTex;
  app->drawMesh();
  t.framebuffer = app->fbo;
  ASSERT_TRUE(r->renderScene(s.scene, s.view, o, t, nullptr).ok());
  app->read(&viaFbo, &zFbo);
  app->drawMesh();
  t.framebuffer = 0;
  t.color_texture = app->color;
  t.depth_texture = app->depth;
  ASSERT_TRUE(r->renderScene(s.scene, s.view, o, t, nullptr).ok());
  app->read(&viaTex, &zTex);
  EXPECT_EQ(viaFbo, viaTex);
  EXPECT_EQ(zFbo, zTex);

  GlTargets bad = t;
  bad.viewport = {0, 0, kW / 2, kH};
  Error e = r->renderScene(s.scene, s.view, o, bad, nullptr);
  EXPECT_EQ(e.code, ErrorCode::InvalidArgument);
  EXPECT_NE(e.message.find("viewport"), std::string::npos) << e.message;
  CameraBasis noNear = s.view;
  noNear.proj_zz = noNear.proj_zw = 0.0f;
  e = r->renderScene(s.scene, noNear, o, t, nullptr);
  EXPECT_EQ(e.code, ErrorCode::InvalidArgument);
  SceneRenderOptions fade = o;
  fade.base.transition = Transition::CrossFade;
  EXPECT_EQ(r->renderScene(s.scene, s.view, fade, t, nullptr).code, ErrorCode::Unsupported);
  EXPECT_EQ(ctx->takeErrors(), "");
}

// The general cameras (off-centre and jittered perspective, orthographic, reversed Z with
// glClipControl's zero-to-one depth) and transforms with non-uniform scale and a mirror, each
// against the CPU scene renderer drawing into cleared targets of the same depth convention.
TEST_F(GlScene, GeneralCamerasAndTransformsMatchTheCpuSceneRenderer) {
  auto object = std::make_shared<const SvoObject>(test::toObject(test::solidBox(32), "box"));
  Scene scene;
  ObjectHandle oh = kInvalidHandle;
  ASSERT_TRUE(scene.addObject(object, &oh).ok());
  const Transform placements[] = {
      Transform::translation(-0.8f, 0.2f, 0.0f) * Transform::rotation(25.0f, 0.0f, 1.0f, 0.0f) *
          Transform::scale(1.3f, 0.6f, 0.9f),
      Transform::translation(0.8f, -0.1f, -0.3f) * Transform::scale(-1.0f, 1.0f, 1.0f) *
          Transform::rotation(40.0f, 1.0f, 0.0f, 0.0f),
  };
  for (std::uint32_t i = 0; i < 2; ++i) {
    InstanceHandle ih = kInvalidHandle;
    ASSERT_TRUE(scene.addInstance(oh, placements[i], 1 + i, &ih).ok());
  }
  Error err;
  std::unique_ptr<SceneRenderer> cpu = makeCpuSceneRenderer();

  Camera base;
  base.eye = {0.6, 1.0, 3.8};
  base.target = {0.0, 0.0, 0.0};
  base.fov_deg = 45.0;
  base.width = kW;
  base.height = kH;
  base.near_depth = 0.5;
  base.far_depth = 20.0;
  struct Case {
    const char* name;
    CameraBasis view;
    bool reversed;
    double lambda;
  };
  std::vector<Case> cases;
  {
    Camera c = base;
    c.shift_x = 3.5;
    c.shift_y = -2.0;
    c.jitter_x = 0.3;
    c.jitter_y = -0.4;
    ASSERT_EQ(validateCamera(c).message, "");
    cases.push_back({"shifted, jittered perspective", cameraBasis(c), false, 5.0});
  }
  {
    Camera c = base;
    c.projection = Projection::Orthographic;
    c.ortho_height = 3.2;
    c.near_depth = 0.1;
    ASSERT_EQ(validateCamera(c).message, "");
    cases.push_back({"orthographic, lambda 3.6", cameraBasis(c), false, 3.6});
  }
  {
    // An engine's matrices: reversed Z, near and far swapped in a zero-to-one projection.
    const glm::mat4 v = glm::lookAt(glm::vec3(base.eye), glm::vec3(base.target), glm::vec3(base.up));
    const glm::mat4 p = glm::perspectiveRH_ZO(glm::radians(45.0f), static_cast<float>(kW) / kH, 30.0f, 0.3f);
    CameraBasis b;
    ASSERT_EQ(basisFromMatrices(glm::value_ptr(v), glm::value_ptr(p), kW, kH, &b, ClipDepth::ZeroToOne).message, "");
    ASSERT_TRUE(reversedDepth(b));
    cases.push_back({"reversed Z, zero-to-one clip depth", b, true, 5.0});
  }
  for (const Case& c : cases) {
    const float far = c.reversed ? 0.0f : 1.0f;
    const float clear[4] = {kClearRgb[0] / 255.0f, kClearRgb[1] / 255.0f, kClearRgb[2] / 255.0f, 1.0f};
    glClearNamedFramebufferfv(app->fbo, GL_COLOR, 0, clear);
    glClearNamedFramebufferfv(app->fbo, GL_DEPTH, 0, &far);
    if (c.reversed) glClipControl(GL_LOWER_LEFT, GL_ZERO_TO_ONE);
    GlTargets t;
    t.framebuffer = app->fbo;
    t.viewport = {0, 0, kW, kH};
    t.depth_func = c.reversed ? DepthFunc::Greater : DepthFunc::Less;
    SceneRenderOptions o;
    o.base.lambda = c.lambda;
    for (int k = 0; k < 3; ++k) o.base.background[k] = kClearRgb[k];
    err = r->renderScene(scene, c.view, o, t, nullptr);
    if (c.reversed) glClipControl(GL_LOWER_LEFT, GL_NEGATIVE_ONE_TO_ONE);
    ASSERT_TRUE(err.ok()) << c.name << ": " << err.message;
    EXPECT_EQ(ctx->takeErrors(), "") << c.name;
    std::vector<std::uint8_t> rgb;
    std::vector<float> z;
    app->read(&rgb, &z);

    std::vector<std::uint8_t> cpuRgb(3 * kW * kH);
    std::vector<float> cpuZ(kW * kH);
    RenderTargets targets = windowTargets(&cpuRgb, &cpuZ);
    targets.clip_depth = c.reversed ? ClipDepth::ZeroToOne : ClipDepth::NegativeOneToOne;
    targets.depth_func = t.depth_func;
    targets.clear = true;
    err = cpu->renderScene(scene, c.view, o, targets, nullptr);
    ASSERT_TRUE(err.ok()) << c.name << ": " << err.message;
    const ImageDiff d = compareImages(rgb, z, cpuRgb, cpuZ);
    std::printf("%s: %llu covered; %llu coverage, %llu colour, %llu depth differences\n", c.name,
                static_cast<unsigned long long>(d.covered), static_cast<unsigned long long>(d.coverage),
                static_cast<unsigned long long>(d.color), static_cast<unsigned long long>(d.depth));
    const double n = static_cast<double>(kW) * kH;
    EXPECT_GT(d.covered, 2000u) << c.name;
    EXPECT_LE(static_cast<double>(d.coverage), 0.005 * n) << c.name;
    EXPECT_LE(static_cast<double>(d.color), 0.005 * n) << c.name;
    EXPECT_LE(static_cast<double>(d.depth), 0.005 * n) << c.name;
  }
}
