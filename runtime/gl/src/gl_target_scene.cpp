// scene.h's SceneRenderer on the GPU (gl_scene_renderer.h, makeGlSceneRenderer): a headless
// context, the GlSceneRenderer's id program into an own framebuffer, read back, then the
// targets written on the CPU with the CPU scene renderer's rules (region, clear, depth test,
// formats) and its statistics computed from the read-back keys.
#include "svo/runtime/gl/gl_scene_renderer.h"

#include "gl_common.h"

#include <epoxy/egl.h>
#include <epoxy/gl.h>
#include <glm/geometric.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <mutex>
#include <string>
#include <vector>

namespace svo::runtime::gl {

using detail::kSceneIdOutputs;

namespace {

// Whatever context was current on the thread before a call (an application's own) is current
// again after it: GlContext::Binding alone would leave none current.
struct RestoreCurrent {
  EGLDisplay display = eglGetCurrentDisplay();
  EGLSurface draw = eglGetCurrentSurface(EGL_DRAW), read = eglGetCurrentSurface(EGL_READ);
  EGLContext context = eglGetCurrentContext();
  RestoreCurrent() = default;
  RestoreCurrent(const RestoreCurrent&) = delete;
  RestoreCurrent& operator=(const RestoreCurrent&) = delete;
  ~RestoreCurrent() {
    if (context != EGL_NO_CONTEXT && eglGetCurrentContext() != context) eglMakeCurrent(display, draw, read, context);
  }
};

}  // namespace

class GlTargetSceneRenderer final : public SceneRenderer {
 public:
  static std::unique_ptr<SceneRenderer> create(const GlSceneRendererOptions& options, Error* error);
  ~GlTargetSceneRenderer() override;
  const char* name() const override { return "gl"; }
  Error renderScene(const Scene& scene, const CameraBasis& view, const SceneRenderOptions& options,
                    const RenderTargets& targets, SceneStats* stats) override;

 private:
  GlTargetSceneRenderer() = default;
  Error resize(std::uint32_t w, std::uint32_t h);
  void releaseTargets();

  std::mutex mutex_;
  // Transition::CrossFade: renderSceneCrossFade's scratch, guarded apart from mutex_ (its two
  // passes come back into renderScene, which takes mutex_).
  std::mutex xfadeMutex_;
  SceneCrossFadeScratch xfade_;
  std::unique_ptr<GlContext> ctx_;
  std::unique_ptr<GlSceneRenderer> scene_;
  bool check_errors_ = false;
  GLint max_size_ = 0;
  GLuint fbo_ = 0;
  GLuint tex_[1 + kSceneIdOutputs] = {};  // colour, user id, node id, handle + key, t
  GLuint depth_ = 0;
  std::uint32_t w_ = 0, h_ = 0;
  // Read-back images (GL rows: bottom first) and the statistics' scratch.
  std::vector<std::uint8_t> rgba_;
  std::vector<std::uint32_t> user_, node_, handleKey_;
  std::vector<float> t_;
  std::vector<std::uint64_t> keys_;
  std::vector<std::uint64_t> distinct_;
};

std::unique_ptr<SceneRenderer> makeGlSceneRenderer(const GlSceneRendererOptions& options, Error* error) {
  return GlTargetSceneRenderer::create(options, error);
}

std::unique_ptr<SceneRenderer> GlTargetSceneRenderer::create(const GlSceneRendererOptions& options, Error* error) {
  Error dummy;
  if (error == nullptr) error = &dummy;
  *error = Error::none();
  // Before GlContext::create, which makes the new context current to probe it and then leaves
  // none current.
  const RestoreCurrent restore;
  Error why;
  std::unique_ptr<GlContext> ctx = GlContext::create(options.context, &why);
  if (!ctx) {
    *error = Error::make(why.code, "no OpenGL context: " + why.message);
    return nullptr;
  }
  std::unique_ptr<GlTargetSceneRenderer> r(new GlTargetSceneRenderer());
  {
    GlContext::Binding bind(*ctx);
    if (!bind.ok()) {
      *error = Error::make(ErrorCode::BackendFailure, "cannot make the OpenGL context current: " + bind.error());
      return nullptr;
    }
    r->scene_ = GlSceneRenderer::create(options.scene, error);
    if (!r->scene_) return nullptr;
    GLint tex = 0, rb = 0, fw = 0, fh = 0;
    glGetIntegerv(GL_MAX_TEXTURE_SIZE, &tex);
    glGetIntegerv(GL_MAX_RENDERBUFFER_SIZE, &rb);
    glGetIntegerv(GL_MAX_FRAMEBUFFER_WIDTH, &fw);
    glGetIntegerv(GL_MAX_FRAMEBUFFER_HEIGHT, &fh);
    r->max_size_ = std::min(std::min(tex, rb), std::min(fw, fh));
    glCreateFramebuffers(1, &r->fbo_);
  }
  r->check_errors_ = options.scene.check_errors;
  r->ctx_ = std::move(ctx);
  return r;
}

GlTargetSceneRenderer::~GlTargetSceneRenderer() {
  if (!ctx_) return;
  const RestoreCurrent restore;
  GlContext::Binding bind(*ctx_);
  if (!bind.ok()) return;  // the context goes away with its objects
  scene_.reset();
  releaseTargets();
  if (fbo_ != 0) glDeleteFramebuffers(1, &fbo_);
}

void GlTargetSceneRenderer::releaseTargets() {
  for (GLuint& t : tex_)
    if (t != 0) glDeleteTextures(1, &t), t = 0;
  if (depth_ != 0) glDeleteTextures(1, &depth_), depth_ = 0;
  w_ = h_ = 0;
}

Error GlTargetSceneRenderer::resize(std::uint32_t w, std::uint32_t h) {
  if (w == w_ && h == h_) return Error::none();
  if (w > static_cast<std::uint32_t>(max_size_) || h > static_cast<std::uint32_t>(max_size_))
    return Error::make(ErrorCode::Unsupported, "camera image " + std::to_string(w) + "x" + std::to_string(h) +
                                                   " exceeds the GPU's framebuffer limit of " +
                                                   std::to_string(max_size_) + " pixels per side");
  releaseTargets();
  const GLenum formats[1 + kSceneIdOutputs] = {GL_RGBA8, GL_R32UI, GL_R32UI, GL_RG32UI, GL_R32F};
  GLenum bufs[1 + kSceneIdOutputs];
  for (int i = 0; i <= kSceneIdOutputs; ++i) {
    glCreateTextures(GL_TEXTURE_2D, 1, &tex_[i]);
    glTextureStorage2D(tex_[i], 1, formats[i], static_cast<GLsizei>(w), static_cast<GLsizei>(h));
    glNamedFramebufferTexture(fbo_, static_cast<GLenum>(GL_COLOR_ATTACHMENT0 + i), tex_[i], 0);
    bufs[i] = static_cast<GLenum>(GL_COLOR_ATTACHMENT0 + i);
  }
  glCreateTextures(GL_TEXTURE_2D, 1, &depth_);
  glTextureStorage2D(depth_, 1, GL_DEPTH_COMPONENT32F, static_cast<GLsizei>(w), static_cast<GLsizei>(h));
  glNamedFramebufferTexture(fbo_, GL_DEPTH_ATTACHMENT, depth_, 0);
  glNamedFramebufferDrawBuffers(fbo_, 1 + kSceneIdOutputs, bufs);
  const GLenum status = glCheckNamedFramebufferStatus(fbo_, GL_DRAW_FRAMEBUFFER);
  if (status != GL_FRAMEBUFFER_COMPLETE) {
    char buf[80];
    std::snprintf(buf, sizeof buf, "the id framebuffer is incomplete (status 0x%04x)", static_cast<unsigned>(status));
    releaseTargets();
    return Error::make(ErrorCode::BackendFailure, buf);
  }
  w_ = w;
  h_ = h;
  return Error::none();
}

Error GlTargetSceneRenderer::renderScene(const Scene& scene, const CameraBasis& view, const SceneRenderOptions& options,
                                         const RenderTargets& targets, SceneStats* stats) {
  if (options.base.transition == Transition::CrossFade) {
    // Two discrete renders through this renderer, blended on the CPU (scene.h).
    std::lock_guard<std::mutex> lock(xfadeMutex_);
    return renderSceneCrossFade(*this, scene, view, options, targets, stats, &xfade_);
  }
  const auto start = std::chrono::steady_clock::now();
  std::lock_guard<std::mutex> lock(mutex_);
  // ---- Checks before anything is drawn or written (the rest are GlSceneRenderer's) ----
  if (Error e = validateBasis(view)) return e;
  if (Error e = validateTargets(targets, view)) return e;

  const RestoreCurrent restore;
  GlContext::Binding bind(*ctx_);
  if (!bind.ok()) return Error::make(ErrorCode::BackendFailure, "cannot make the OpenGL context current: " + bind.error());
  const std::uint32_t W = view.width, H = view.height;
  if (Error e = resize(W, H); e) return e;

  // ---- Draw: nearest fragment per pixel, every attachment cleared to "nothing" ----
  const GLuint zero[4] = {0, 0, 0, 0};
  const float zerof[4] = {0, 0, 0, 0}, one = 1.0f;
  glClearNamedFramebufferfv(fbo_, GL_COLOR, 0, zerof);
  for (GLint i = 1; i <= 3; ++i) glClearNamedFramebufferuiv(fbo_, GL_COLOR, i, zero);
  glClearNamedFramebufferfv(fbo_, GL_COLOR, 4, zerof);
  glClearNamedFramebufferfv(fbo_, GL_DEPTH, 0, &one);
  GlTargets gt;
  gt.framebuffer = fbo_;
  gt.viewport = {0, 0, W, H};
  SceneStats drawn;
  if (Error e = scene_->draw(scene, view, options, gt, true, &drawn); e) return e;

  // ---- Read back (whole images; GL rows bottom first) ----
  const std::size_t n = static_cast<std::size_t>(W) * H;
  const auto bytes = [](std::size_t count, std::size_t size) { return static_cast<GLsizei>(count * size); };
  glPixelStorei(GL_PACK_ALIGNMENT, 4);
  if (targets.color) {
    rgba_.resize(4 * n);
    glGetTextureImage(tex_[0], 0, GL_RGBA, GL_UNSIGNED_BYTE, bytes(n, 4), rgba_.data());
  }
  if (targets.instance_ids) {
    user_.resize(n);
    glGetTextureImage(tex_[1], 0, GL_RED_INTEGER, GL_UNSIGNED_INT, bytes(n, 4), user_.data());
  }
  if (targets.node_ids) {
    node_.resize(n);
    glGetTextureImage(tex_[2], 0, GL_RED_INTEGER, GL_UNSIGNED_INT, bytes(n, 4), node_.data());
  }
  handleKey_.resize(2 * n);
  glGetTextureImage(tex_[3], 0, GL_RG_INTEGER, GL_UNSIGNED_INT, bytes(n, 8), handleKey_.data());
  t_.resize(n);
  glGetTextureImage(tex_[4], 0, GL_RED, GL_FLOAT, bytes(n, 4), t_.data());
  if (check_errors_) {
    std::string errs;
    for (GLenum e = glGetError(); e != GL_NO_ERROR; e = glGetError()) {
      char buf[32];
      std::snprintf(buf, sizeof buf, "%s0x%04x", errs.empty() ? "" : ", ", static_cast<unsigned>(e));
      errs += buf;
    }
    if (!errs.empty()) return Error::make(ErrorCode::BackendFailure, "OpenGL error while reading the scene back: " + errs);
  }

  // ---- The targets, by the CPU scene renderer's rules (scene_renderer.cpp) ----
  const TargetRegion region = targetRegion(targets, W, H);
  const Rect vp = region.viewport;
  const long long rx0 = region.x0, ry0 = region.y0, rx1 = region.x1, ry1 = region.y1;
  const bool windowDepthMode = targets.depth_mode == DepthMode::Window;
  const float farValue = clearDepthValue(targets, view);
  const std::size_t channels = targets.color_format == ColorFormat::RGBA8 ? 4 : 3;
  const std::uint8_t* bg = options.base.background;
  keys_.assign(n, 0);
  std::uint64_t rays = 0;
  for (long long y = ry0; y < ry1; ++y) {
    const std::size_t ty = static_cast<std::size_t>(vp.y + y);
    const std::size_t row = static_cast<std::size_t>(H - 1 - static_cast<std::uint32_t>(y)) * W;  // GL row
    for (long long x = rx0; x < rx1; ++x) {
      const std::size_t tx = static_cast<std::size_t>(vp.x + x);
      ++rays;
      float* dptr = targets.depth ? targets.depth + ty * targets.depth_stride + tx : nullptr;
      std::uint8_t* cptr = targets.color ? targets.color + ty * targets.color_stride + channels * tx : nullptr;
      std::uint32_t* iptr = targets.instance_ids ? targets.instance_ids + ty * targets.instance_id_stride + tx : nullptr;
      std::uint32_t* nptr = targets.node_ids ? targets.node_ids + ty * targets.node_id_stride + tx : nullptr;
      std::uint8_t* vptr = targets.coverage ? targets.coverage + ty * targets.coverage_stride + tx : nullptr;
      std::uint32_t* hptr =
          targets.instance_handles ? targets.instance_handles + ty * targets.instance_handle_stride + tx : nullptr;
      if (targets.clear) {
        if (cptr) {
          for (int ch = 0; ch < 3; ++ch) cptr[ch] = bg[ch];
          if (channels == 4) cptr[3] = 0;
        }
        if (dptr) *dptr = farValue;
        if (iptr) *iptr = 0;
        if (nptr) *nptr = 0;
        if (vptr) *vptr = 0;
        if (hptr) *hptr = kInvalidHandle;
      }
      const std::size_t g = row + static_cast<std::size_t>(x);
      const std::uint32_t handle1 = handleKey_[2 * g];
      if (handle1 == 0) continue;
      const float t = t_[g];
      const float z = windowDepthMode ? windowDepth(view, t, targets.clip_depth) : t;
      if (dptr && !depthTestPasses(targets.depth_func, z, *dptr)) continue;
      if (dptr && targets.depth_write) *dptr = z;
      if (cptr) {
        for (int ch = 0; ch < 3; ++ch) cptr[ch] = rgba_[4 * g + static_cast<std::size_t>(ch)];
        if (channels == 4) cptr[3] = 255;
      }
      if (iptr) *iptr = user_[g];
      if (nptr) *nptr = node_[g];
      if (vptr) *vptr = 1;
      if (hptr) *hptr = handle1 - 1;
      keys_[static_cast<std::size_t>(y) * W + static_cast<std::size_t>(x)] =
          (static_cast<std::uint64_t>(handle1) << 32) | handleKey_[2 * g + 1];
    }
  }
  if (!stats) return Error::none();

  // ---- Statistics: the CPU's definitions over the pixels written ----
  std::vector<std::uint64_t> pixelsPer(scene.instanceSlots(), 0), voxelsPer(scene.instanceSlots(), 0);
  distinct_.clear();
  std::uint64_t prev = 0, covered = 0;
  for (std::uint64_t k : keys_) {
    if (k == 0) {
      prev = 0;
      continue;
    }
    ++covered;
    ++pixelsPer[(k >> 32) - 1];
    if (k != prev) distinct_.push_back(k);
    prev = k;
  }
  std::sort(distinct_.begin(), distinct_.end());
  distinct_.erase(std::unique(distinct_.begin(), distinct_.end()), distinct_.end());
  for (std::uint64_t k : distinct_) ++voxelsPer[(k >> 32) - 1];
  SceneStats& st = *stats;
  st = std::move(drawn);
  for (InstanceStats& is : st.instances) {
    is.pixels_covered = pixelsPer[is.handle];
    is.voxels_drawn = voxelsPer[is.handle];
  }
  FrameStats& total = st.total;
  if (!st.instances.empty()) {
    const InstanceStats& first = st.instances.front();
    const SvoObject& object = scene.object(scene.instance(first.handle).object);
    LodSplit lod = splitLod(object.levelCount(), first.lambda, options.base.transition, options.base.rounding);
    if (!options.node_lods.empty() && options.node_lods[first.handle].enabled) {
      // Node granularity: the root's split, as the instance's stats carry it (lambda = level + w).
      lod.weight = static_cast<float>(first.weight);
      lod.level = static_cast<std::uint32_t>(std::lround(first.lambda - first.weight));
      lod.drawn_level = first.drawn_level;
    }
    total.lambda = first.lambda;
    total.level = lod.level;
    total.weight = lod.weight;
    total.drawn_level = lod.drawn_level;
  }
  total.rays = rays;
  total.voxels_drawn = distinct_.size();
  total.pixels_covered = covered;
  st.bvh_nodes_visited = 0;
  total.render_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  return Error::none();
}

}  // namespace svo::runtime::gl
