// The scene renderer on the application's current OpenGL context (gl_scene_renderer.h): the
// raster pipeline's shaders and upload (gl_common.h, shaders.h) per visible instance, drawn
// into the application's framebuffer through its depth test, with the GL state it changes
// saved and restored.
#include "svo/runtime/gl/gl_scene_renderer.h"

#include "gl_common.h"
#include "shaders.h"
#include "svo/runtime/shading.h"

#include <epoxy/gl.h>
#include <glm/mat3x3.hpp>
#include <glm/matrix.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

namespace svo::runtime::gl {

using namespace detail;

namespace {

GLenum glDepthFuncOf(DepthFunc f) {
  switch (f) {
    case DepthFunc::Less: return GL_LESS;
    case DepthFunc::LessEqual: return GL_LEQUAL;
    case DepthFunc::Greater: return GL_GREATER;
    case DepthFunc::GreaterEqual: return GL_GEQUAL;
    case DepthFunc::Always: return GL_ALWAYS;
  }
  return GL_LESS;
}

// Storage-buffer and uniform-buffer points the programs use.
constexpr GLuint kSsboPoints = kBindingCount;

// Everything renderScene changes, as it was before the call.
struct SavedState {
  GLint program = 0, vao = 0, draw_fbo = 0;
  GLfloat viewport[4] = {0, 0, 0, 0};
  GLint scissor_box[4] = {0, 0, 0, 0};
  GLboolean scissor_test = GL_FALSE;
  GLboolean depth_test = GL_FALSE, depth_mask = GL_TRUE;
  GLint depth_func = GL_LESS;
  GLboolean blend0 = GL_FALSE;
  GLboolean cull = GL_FALSE;
  GLint cull_mode = GL_BACK, front_face = GL_CCW;
  GLboolean stencil_test = GL_FALSE, framebuffer_srgb = GL_FALSE, depth_clamp = GL_FALSE,
            rasterizer_discard = GL_FALSE, logic_op = GL_FALSE;
  GLint polygon_mode[2] = {GL_FILL, GL_FILL};
  std::vector<std::array<GLboolean, 4>> color_mask;  // per draw buffer
  std::vector<GLboolean> clip_distance;
  GLint ubo_generic = 0, ssbo_generic = 0, draw_indirect = 0;
  GLint ubo[2] = {0, 0};  // uniform points 0 (FrameU) and 1 (NodeU)
  GLint64 ubo_start[2] = {0, 0}, ubo_size[2] = {0, 0};
  GLuint points = kSsboPoints;  // those of kSsboPoints this GL has
  GLint ssbo[kSsboPoints] = {};
  GLint64 ssbo_start[kSsboPoints] = {}, ssbo_size[kSsboPoints] = {};

  void save(GLint maxDrawBuffers, GLint maxClip, GLint maxBindings) {
    glGetIntegerv(GL_CURRENT_PROGRAM, &program);
    glGetIntegerv(GL_VERTEX_ARRAY_BINDING, &vao);
    glGetIntegerv(GL_DRAW_FRAMEBUFFER_BINDING, &draw_fbo);
    glGetFloati_v(GL_VIEWPORT, 0, viewport);
    glGetIntegeri_v(GL_SCISSOR_BOX, 0, scissor_box);
    scissor_test = glIsEnabledi(GL_SCISSOR_TEST, 0);
    depth_test = glIsEnabled(GL_DEPTH_TEST);
    glGetBooleanv(GL_DEPTH_WRITEMASK, &depth_mask);
    glGetIntegerv(GL_DEPTH_FUNC, &depth_func);
    blend0 = glIsEnabledi(GL_BLEND, 0);
    cull = glIsEnabled(GL_CULL_FACE);
    glGetIntegerv(GL_CULL_FACE_MODE, &cull_mode);
    glGetIntegerv(GL_FRONT_FACE, &front_face);
    stencil_test = glIsEnabled(GL_STENCIL_TEST);
    framebuffer_srgb = glIsEnabled(GL_FRAMEBUFFER_SRGB);
    depth_clamp = glIsEnabled(GL_DEPTH_CLAMP);
    rasterizer_discard = glIsEnabled(GL_RASTERIZER_DISCARD);
    logic_op = glIsEnabled(GL_COLOR_LOGIC_OP);
    glGetIntegerv(GL_POLYGON_MODE, polygon_mode);
    color_mask.resize(static_cast<std::size_t>(maxDrawBuffers));
    for (GLint i = 0; i < maxDrawBuffers; ++i)
      glGetBooleani_v(GL_COLOR_WRITEMASK, static_cast<GLuint>(i), color_mask[static_cast<std::size_t>(i)].data());
    clip_distance.resize(static_cast<std::size_t>(maxClip));
    for (GLint i = 0; i < maxClip; ++i)
      clip_distance[static_cast<std::size_t>(i)] = glIsEnabled(static_cast<GLenum>(GL_CLIP_DISTANCE0 + i));
    glGetIntegerv(GL_UNIFORM_BUFFER_BINDING, &ubo_generic);
    glGetIntegerv(GL_SHADER_STORAGE_BUFFER_BINDING, &ssbo_generic);
    glGetIntegerv(GL_DRAW_INDIRECT_BUFFER_BINDING, &draw_indirect);
    for (GLuint i = 0; i < 2; ++i) {
      glGetIntegeri_v(GL_UNIFORM_BUFFER_BINDING, i, &ubo[i]);
      glGetInteger64i_v(GL_UNIFORM_BUFFER_START, i, &ubo_start[i]);
      glGetInteger64i_v(GL_UNIFORM_BUFFER_SIZE, i, &ubo_size[i]);
    }
    points = std::min(kSsboPoints, static_cast<GLuint>(std::max(maxBindings, 0)));
    for (GLuint i = 0; i < points; ++i) {
      glGetIntegeri_v(GL_SHADER_STORAGE_BUFFER_BINDING, i, &ssbo[i]);
      glGetInteger64i_v(GL_SHADER_STORAGE_BUFFER_START, i, &ssbo_start[i]);
      glGetInteger64i_v(GL_SHADER_STORAGE_BUFFER_SIZE, i, &ssbo_size[i]);
    }
  }

  static void setEnabled(GLenum cap, GLboolean on) { on ? glEnable(cap) : glDisable(cap); }
  static void bindIndexed(GLenum target, GLuint index, GLint buffer, GLint64 start, GLint64 size) {
    // A whole-buffer binding reads back as start 0, size 0.
    if (buffer != 0 && size > 0)
      glBindBufferRange(target, index, static_cast<GLuint>(buffer), static_cast<GLintptr>(start),
                        static_cast<GLsizeiptr>(size));
    else
      glBindBufferBase(target, index, static_cast<GLuint>(buffer));
  }

  void restore() const {
    for (GLuint i = 0; i < points; ++i)
      bindIndexed(GL_SHADER_STORAGE_BUFFER, i, ssbo[i], ssbo_start[i], ssbo_size[i]);
    for (GLuint i = 0; i < 2; ++i) bindIndexed(GL_UNIFORM_BUFFER, i, ubo[i], ubo_start[i], ubo_size[i]);
    glBindBuffer(GL_DRAW_INDIRECT_BUFFER, static_cast<GLuint>(draw_indirect));
    // The indexed binds also set the generic points: put those back last.
    glBindBuffer(GL_SHADER_STORAGE_BUFFER, static_cast<GLuint>(ssbo_generic));
    glBindBuffer(GL_UNIFORM_BUFFER, static_cast<GLuint>(ubo_generic));
    for (std::size_t i = 0; i < clip_distance.size(); ++i)
      setEnabled(static_cast<GLenum>(GL_CLIP_DISTANCE0 + i), clip_distance[i]);
    for (std::size_t i = 0; i < color_mask.size(); ++i)
      glColorMaski(static_cast<GLuint>(i), color_mask[i][0], color_mask[i][1], color_mask[i][2], color_mask[i][3]);
    glPolygonMode(GL_FRONT_AND_BACK, static_cast<GLenum>(polygon_mode[0]));
    setEnabled(GL_COLOR_LOGIC_OP, logic_op);
    setEnabled(GL_RASTERIZER_DISCARD, rasterizer_discard);
    setEnabled(GL_DEPTH_CLAMP, depth_clamp);
    setEnabled(GL_FRAMEBUFFER_SRGB, framebuffer_srgb);
    setEnabled(GL_STENCIL_TEST, stencil_test);
    glFrontFace(static_cast<GLenum>(front_face));
    glCullFace(static_cast<GLenum>(cull_mode));
    setEnabled(GL_CULL_FACE, cull);
    blend0 ? glEnablei(GL_BLEND, 0) : glDisablei(GL_BLEND, 0);
    glDepthFunc(static_cast<GLenum>(depth_func));
    glDepthMask(depth_mask);
    setEnabled(GL_DEPTH_TEST, depth_test);
    scissor_test ? glEnablei(GL_SCISSOR_TEST, 0) : glDisablei(GL_SCISSOR_TEST, 0);
    glScissorIndexed(0, scissor_box[0], scissor_box[1], scissor_box[2], scissor_box[3]);
    glViewportIndexedf(0, viewport[0], viewport[1], viewport[2], viewport[3]);
    glBindFramebuffer(GL_DRAW_FRAMEBUFFER, static_cast<GLuint>(draw_fbo));
    glBindVertexArray(static_cast<GLuint>(vao));
    // A current program the application had already deleted went away when ours was bound
    // (GL deletes it once no context uses it): nothing can restore it, so none is bound.
    glUseProgram(glIsProgram(static_cast<GLuint>(program)) ? static_cast<GLuint>(program) : 0u);
  }
};

// One instance's draw, prepared before any state is changed.
struct Draw {
  const GpuObject* object;
  std::size_t ubo_offset;
  GLsizei boxes;
  bool mirrored;  // the transform flips handedness: the cube's winding is reversed
  std::uint32_t user_id;
  InstanceHandle handle;
  bool slabs;  // drawn with the slab variant (the object's voxel shapes)
  // Node granularity (SceneRenderOptions::node_lods) with a box list: its NodeU at node_offset
  // of the node uniform buffer, its draw command at command_offset of the command buffer.
  bool cut = false;
  std::size_t node_offset = 0, command_offset = 0;
};

Error gpuError(const std::string& what) { return Error::make(ErrorCode::BackendFailure, what); }

// The pixel-pack state the key read-back (GlTargets::measure) uses, as the application had it.
struct SavedPack {
  GLint buffer = 0, alignment = 4, row_length = 0, skip_rows = 0, skip_pixels = 0, image_height = 0, skip_images = 0;
  GLboolean swap_bytes = GL_FALSE, lsb_first = GL_FALSE;
  void save() {
    glGetIntegerv(GL_PIXEL_PACK_BUFFER_BINDING, &buffer);
    glGetIntegerv(GL_PACK_ALIGNMENT, &alignment);
    glGetIntegerv(GL_PACK_ROW_LENGTH, &row_length);
    glGetIntegerv(GL_PACK_SKIP_ROWS, &skip_rows);
    glGetIntegerv(GL_PACK_SKIP_PIXELS, &skip_pixels);
    glGetIntegerv(GL_PACK_IMAGE_HEIGHT, &image_height);
    glGetIntegerv(GL_PACK_SKIP_IMAGES, &skip_images);
    glGetBooleanv(GL_PACK_SWAP_BYTES, &swap_bytes);
    glGetBooleanv(GL_PACK_LSB_FIRST, &lsb_first);
  }
  static void setDefaults() {
    glBindBuffer(GL_PIXEL_PACK_BUFFER, 0);
    glPixelStorei(GL_PACK_ALIGNMENT, 4);
    glPixelStorei(GL_PACK_ROW_LENGTH, 0);
    glPixelStorei(GL_PACK_SKIP_ROWS, 0);
    glPixelStorei(GL_PACK_SKIP_PIXELS, 0);
    glPixelStorei(GL_PACK_IMAGE_HEIGHT, 0);
    glPixelStorei(GL_PACK_SKIP_IMAGES, 0);
    glPixelStorei(GL_PACK_SWAP_BYTES, GL_FALSE);
    glPixelStorei(GL_PACK_LSB_FIRST, GL_FALSE);
  }
  void restore() const {
    glPixelStorei(GL_PACK_ALIGNMENT, alignment);
    glPixelStorei(GL_PACK_ROW_LENGTH, row_length);
    glPixelStorei(GL_PACK_SKIP_ROWS, skip_rows);
    glPixelStorei(GL_PACK_SKIP_PIXELS, skip_pixels);
    glPixelStorei(GL_PACK_IMAGE_HEIGHT, image_height);
    glPixelStorei(GL_PACK_SKIP_IMAGES, skip_images);
    glPixelStorei(GL_PACK_SWAP_BYTES, swap_bytes);
    glPixelStorei(GL_PACK_LSB_FIRST, lsb_first);
    glBindBuffer(GL_PIXEL_PACK_BUFFER, static_cast<GLuint>(buffer));
  }
};

// Width and height of one framebuffer attachment's image; false when nothing is attached.
bool attachmentSize(GLuint fbo, GLenum attachment, GLint* w, GLint* h) {
  GLint type = GL_NONE, name = 0, level = 0;
  glGetNamedFramebufferAttachmentParameteriv(fbo, attachment, GL_FRAMEBUFFER_ATTACHMENT_OBJECT_TYPE, &type);
  if (type != GL_TEXTURE && type != GL_RENDERBUFFER) return false;
  glGetNamedFramebufferAttachmentParameteriv(fbo, attachment, GL_FRAMEBUFFER_ATTACHMENT_OBJECT_NAME, &name);
  if (type == GL_RENDERBUFFER) {
    glGetNamedRenderbufferParameteriv(static_cast<GLuint>(name), GL_RENDERBUFFER_WIDTH, w);
    glGetNamedRenderbufferParameteriv(static_cast<GLuint>(name), GL_RENDERBUFFER_HEIGHT, h);
    return true;
  }
  glGetNamedFramebufferAttachmentParameteriv(fbo, attachment, GL_FRAMEBUFFER_ATTACHMENT_TEXTURE_LEVEL, &level);
  glGetTextureLevelParameteriv(static_cast<GLuint>(name), level, GL_TEXTURE_WIDTH, w);
  glGetTextureLevelParameteriv(static_cast<GLuint>(name), level, GL_TEXTURE_HEIGHT, h);
  return true;
}

// The sized internal format of a framebuffer's depth buffer (GL_NONE: none), so that the key
// pass's copy has the same format (glBlitFramebuffer copies depth between equal formats only);
// false for a depth buffer no sized format describes.
bool depthFormatOf(GLuint fbo, GLenum* format) {
  const GLenum att = fbo == 0 ? GL_DEPTH : GL_DEPTH_ATTACHMENT;
  *format = GL_NONE;
  GLint type = GL_NONE;
  glGetNamedFramebufferAttachmentParameteriv(fbo, att, GL_FRAMEBUFFER_ATTACHMENT_OBJECT_TYPE, &type);
  if (type == GL_NONE) return true;
  GLint bits = 0, stencil = 0, component = GL_NONE;
  glGetNamedFramebufferAttachmentParameteriv(fbo, att, GL_FRAMEBUFFER_ATTACHMENT_DEPTH_SIZE, &bits);
  if (bits == 0) return true;
  glGetNamedFramebufferAttachmentParameteriv(fbo, att, GL_FRAMEBUFFER_ATTACHMENT_STENCIL_SIZE, &stencil);
  glGetNamedFramebufferAttachmentParameteriv(fbo, att, GL_FRAMEBUFFER_ATTACHMENT_COMPONENT_TYPE, &component);
  if (component == GL_FLOAT && bits == 32) *format = stencil > 0 ? GL_DEPTH32F_STENCIL8 : GL_DEPTH_COMPONENT32F;
  else if (component == GL_UNSIGNED_NORMALIZED && bits == 24) *format = stencil > 0 ? GL_DEPTH24_STENCIL8 : GL_DEPTH_COMPONENT24;
  else if (component == GL_UNSIGNED_NORMALIZED && bits == 16 && stencil == 0) *format = GL_DEPTH_COMPONENT16;
  else if (component == GL_UNSIGNED_NORMALIZED && bits == 32 && stencil == 0) *format = GL_DEPTH_COMPONENT32;
  return *format != GL_NONE;
}

// A frustum plane in world space: a point p is outside when dot(n, p - eye) + d > 0.
struct Plane {
  glm::dvec3 n;
  double d;
};

// Whether the box lies wholly outside the plane by more than a relative 1e-6 of the terms
// (the slack for rounding between this world-space test of float boxes and the exact test of
// each instance in its object space, so that a box skipped here is always culled there).
bool outsidePlane(const Plane& pl, const glm::dvec3& eye, const float* mn, const float* mx) {
  double v = pl.d, scale = std::fabs(pl.d);
  for (int a = 0; a < 3; ++a) {
    const double lo = static_cast<double>(mn[a]) - eye[a], hi = static_cast<double>(mx[a]) - eye[a];
    const double na = pl.n[a];
    v += na * (na > 0.0 ? lo : hi);
    scale += std::fabs(na) * std::max(std::fabs(lo), std::fabs(hi));
  }
  return v > 1e-6 * scale;
}

}  // namespace

struct GlSceneRenderer::Impl {
  GlSceneOptions options;
  ObjectCache objects;
  GLuint prog = 0, prog_ids = 0, vao = 0, cube = 0, lut = 0, dummy = 0, ubo = 0, own_fbo = 0;
  // The slab variants (shaders.h kSlabOn) of prog and prog_ids, compiled on first use.
  GLuint prog_slab = 0, prog_ids_slab = 0;
  // GlTargets::measure: the program variant with the key output (shaders.h kSceneMeasureDefine)
  // and its slab variant, compiled on first use; the key pass's framebuffer, its RG32UI key
  // texture and a depth texture of the application's depth format, grown on demand.
  GLuint prog_meas = 0, prog_meas_slab = 0;
  GLuint meas_fbo = 0, meas_key = 0, meas_depth = 0;
  GLsizei meas_w = 0, meas_h = 0;
  GLenum meas_depth_format = GL_NONE;
  GLint max_draw_buffers = 8, max_clip = 8, max_color_attachments = 8;
  GLint max_vertex_blocks = 0, max_bindings = 0;
  std::uint64_t ubo_bytes = 0;
  GLint ubo_align = 256, ssbo_align = 256;
  std::vector<std::uint8_t> staging;
  // Node granularity (SceneRenderOptions::node_lods): the raster programs that read a box list,
  // [plain, ids, keys][cube, slabs], compiled on first use; the cut passes (gl_common.h NodeCut)
  // that build each node-granular instance's list into `boxes` (one instance at a time, before
  // its draw) and its command into `commands`; the instances' NodeU blocks.
  GLuint prog_node[3][2] = {};
  NodeCut cut;
  GLuint node_ubo = 0, boxes = 0, commands = 0;
  std::uint64_t node_ubo_bytes = 0, boxes_bytes = 0, commands_bytes = 0;
  std::vector<std::uint8_t> node_staging;
  std::vector<std::uint32_t> command_words;
  std::vector<Draw> draws;
  std::vector<std::uint32_t> meas_keys;  // read back: (handle + 1, box key) per pixel
  std::vector<std::uint64_t> meas_distinct, meas_pixels, meas_voxels;
  // Culling. bvh_*: the alive, visible instances at scene revision bvh_revision, their world
  // boxes (coarsest clip box, padded) and the BVH over them; `visible` the same list made per
  // call by the linear culling; the instances whose exact test runs, and their stats.
  std::uint64_t bvh_revision = 0;  // Scene revisions start at 1: 0 is "none"
  std::vector<InstanceHandle> bvh_handles, visible, candidates;
  std::vector<Bounds> bvh_boxes;
  Bvh bvh;
  std::vector<std::uint32_t> walk;
  std::vector<InstanceStats> tested;
};

GlSceneRenderer::GlSceneRenderer() : impl_(std::make_unique<Impl>()) {}

GlSceneRenderer::~GlSceneRenderer() {
  Impl& m = *impl_;
  m.objects.destroyAll();
  if (m.prog != 0) glDeleteProgram(m.prog);
  if (m.prog_ids != 0) glDeleteProgram(m.prog_ids);
  if (m.prog_slab != 0) glDeleteProgram(m.prog_slab);
  if (m.prog_ids_slab != 0) glDeleteProgram(m.prog_ids_slab);
  if (m.prog_meas != 0) glDeleteProgram(m.prog_meas);
  if (m.prog_meas_slab != 0) glDeleteProgram(m.prog_meas_slab);
  for (auto& kind : m.prog_node)
    for (GLuint p : kind)
      if (p != 0) glDeleteProgram(p);
  m.cut.destroy();
  GLuint bufs[] = {m.cube, m.lut, m.dummy, m.ubo, m.node_ubo, m.boxes, m.commands};
  for (GLuint b : bufs)
    if (b != 0) glDeleteBuffers(1, &b);
  if (m.vao != 0) glDeleteVertexArrays(1, &m.vao);
  if (m.own_fbo != 0) glDeleteFramebuffers(1, &m.own_fbo);
  if (m.meas_fbo != 0) glDeleteFramebuffers(1, &m.meas_fbo);
  if (m.meas_key != 0) glDeleteTextures(1, &m.meas_key);
  if (m.meas_depth != 0) glDeleteTextures(1, &m.meas_depth);
}

std::unique_ptr<GlSceneRenderer> GlSceneRenderer::create(const GlSceneOptions& options, Error* error) {
  Error dummyError;
  if (error == nullptr) error = &dummyError;
  *error = Error::none();
  GLint major = 0, minor = 0;
  glGetIntegerv(GL_MAJOR_VERSION, &major);
  glGetIntegerv(GL_MINOR_VERSION, &minor);
  if (major * 10 + minor < 45) {
    *error = Error::make(ErrorCode::Unsupported, "the current OpenGL context is version " + std::to_string(major) +
                                                     "." + std::to_string(minor) + " (or none is current); 4.5 is needed");
    return nullptr;
  }
  GLint maxBlocks = 0, maxVertexBlocks = 0;
  glGetIntegerv(GL_MAX_FRAGMENT_SHADER_STORAGE_BLOCKS, &maxBlocks);
  glGetIntegerv(GL_MAX_VERTEX_SHADER_STORAGE_BLOCKS, &maxVertexBlocks);
  if (maxBlocks < static_cast<GLint>(kBindBeam + 1) || maxVertexBlocks < static_cast<GLint>(kBindBeam + 1)) {
    *error = Error::make(ErrorCode::Unsupported, "the GL implementation offers " + std::to_string(maxVertexBlocks) +
                                                     " vertex and " + std::to_string(maxBlocks) +
                                                     " fragment storage blocks; 11 are needed");
    return nullptr;
  }
  std::unique_ptr<GlSceneRenderer> r(new GlSceneRenderer());
  Impl& m = *r->impl_;
  m.options = options;
  m.max_vertex_blocks = maxVertexBlocks;
  glGetIntegerv(GL_MAX_SHADER_STORAGE_BUFFER_BINDINGS, &m.max_bindings);
  glGetIntegerv(GL_MAX_SHADER_STORAGE_BLOCK_SIZE, &m.objects.max_ssbo);
  glGetIntegerv(GL_UNIFORM_BUFFER_OFFSET_ALIGNMENT, &m.ubo_align);
  glGetIntegerv(GL_SHADER_STORAGE_BUFFER_OFFSET_ALIGNMENT, &m.ssbo_align);
  m.ssbo_align = std::max(m.ssbo_align, 4);
  glGetIntegerv(GL_MAX_DRAW_BUFFERS, &m.max_draw_buffers);
  glGetIntegerv(GL_MAX_CLIP_DISTANCES, &m.max_clip);
  glGetIntegerv(GL_MAX_COLOR_ATTACHMENTS, &m.max_color_attachments);
  m.ubo_align = std::max(m.ubo_align, 16);
  using shaders::kCommon;
  const std::vector<std::pair<GLenum, std::vector<const char*>>> stages = {
      {GL_VERTEX_SHADER, {kCommon, shaders::kSlab, shaders::kRasterVertex}},
      {GL_FRAGMENT_SHADER,
       {kCommon, shaders::kSceneDefine, shaders::kSlab, shaders::kRayBox, shaders::kRasterFragment}}};
  if (std::string e = compileProgram(stages, "scene raster", &m.prog); !e.empty()) {
    *error = Error::make(ErrorCode::BackendFailure, e);
    return nullptr;
  }
  // DSA only: no binding point of the application's is changed here.
  glCreateVertexArrays(1, &m.vao);
  static const std::uint8_t kCube[36] = {0, 4, 2, 2, 4, 6, 1, 3, 5, 5, 3, 7, 0, 1, 4, 4, 1, 5,
                                         2, 6, 3, 3, 6, 7, 0, 2, 1, 1, 2, 3, 4, 5, 6, 6, 5, 7};
  m.cube = makeBuffer(sizeof kCube, kCube);
  glVertexArrayElementBuffer(m.vao, m.cube);
  const std::vector<float> luts = srgbLuts();
  m.lut = makeBuffer(luts.size() * sizeof(float), luts.data());
  m.dummy = makeBuffer(16, nullptr);
  glCreateFramebuffers(1, &m.own_fbo);
  return r;
}

void GlSceneRenderer::evict(const SvoObject& object) { impl_->objects.evict(object); }
GpuMemory GlSceneRenderer::memory(const SvoObject& object) const { return impl_->objects.memory(object); }
std::uint64_t GlSceneRenderer::objectBytes() const { return impl_->objects.totalBytes(); }

Error GlSceneRenderer::renderScene(const Scene& scene, const CameraBasis& view, const SceneRenderOptions& options,
                                   const GlTargets& targets, SceneStats* stats) {
  return draw(scene, view, options, targets, false, stats);
}

Error GlSceneRenderer::draw(const Scene& scene, const CameraBasis& view, const SceneRenderOptions& options,
                            const GlTargets& targets, bool ids, SceneStats* stats) {
  Impl& m = *impl_;
  const RenderOptions& base = options.base;
  const bool measuring = !ids && targets.measure && stats != nullptr;
  // ---- Checks (nothing drawn, no state touched on failure) ----
  if (view.width < 1 || view.height < 1)
    return Error::make(ErrorCode::InvalidArgument, "the view has an empty image");
  if (!ids && view.proj_zz == 0.0f && view.proj_zw == 0.0f)
    return Error::make(ErrorCode::InvalidArgument,
                       "the view has no window-depth row (a perspective camera needs near_depth > 0)");
  if (targets.viewport.w != view.width || targets.viewport.h != view.height)
    return Error::make(ErrorCode::InvalidArgument,
                       "the viewport is " + std::to_string(targets.viewport.w) + "x" + std::to_string(targets.viewport.h) +
                           " but the view is " + std::to_string(view.width) + "x" + std::to_string(view.height));
  if (base.transition == Transition::CrossFade)
    return Error::make(ErrorCode::Unsupported,
                       "the cross-fade transition blends two images and cannot be drawn into a framebuffer");
  // Node granularity per instance: the checks every scene renderer makes.
  if (Error e = validateSceneNodeLods(scene, view, options)) return e;
  if (Error e = validateShading(base.shading)) return e;
  if (!options.lambdas.empty() && options.lambdas.size() != scene.instanceSlots())
    return Error::make(ErrorCode::InvalidArgument, "lambdas has " + std::to_string(options.lambdas.size()) +
                                                       " entries for " + std::to_string(scene.instanceSlots()) +
                                                       " instance slots");
  // Compiled on first use: the ids variant (only the headless SceneRenderer, makeGlSceneRenderer,
  // needs it), the measuring variant (GlTargets::measure) and the slab variants (only scenes
  // with a drawn object that has voxel shapes).
  auto compileVariant = [&](bool withIds, bool withKeys, bool slab, GLuint* out, bool node = false) -> Error {
    if (*out != 0) return Error::none();
    if (node && m.max_bindings <= static_cast<GLint>(kBindCutCommand))
      return Error::make(ErrorCode::Unsupported, "node-granular LOD needs storage-buffer binding " +
                                                     std::to_string(kBindCutCommand) + "; this GL offers " +
                                                     std::to_string(m.max_bindings) + " bindings");
    if (slab && (m.max_vertex_blocks < kSlabVertexBlocks || m.max_bindings <= static_cast<GLint>(kBindSlabs)))
      return Error::make(ErrorCode::Unsupported,
                         "drawing the voxel shapes (slabs) needs " + std::to_string(kSlabVertexBlocks) +
                             " vertex storage blocks and binding " + std::to_string(kBindSlabs) + "; this GL offers " +
                             std::to_string(m.max_vertex_blocks) + " blocks and " + std::to_string(m.max_bindings) +
                             " bindings (draw with voxel_shape cube)");
    const char* kCommon = shaders::kCommon;
    std::vector<const char*> vs = {kCommon}, fs = {kCommon, shaders::kSceneDefine};
    if (node) vs.push_back(shaders::kNodeLodOn);
    if (withIds) fs.push_back(shaders::kSceneIdsDefine);
    if (withKeys) fs.push_back(shaders::kSceneMeasureDefine);
    if (slab) {
      vs.push_back(shaders::kSlabOn);
      fs.push_back(shaders::kSlabOn);
    }
    if (node) vs.push_back(shaders::kNodeLod);
    vs.insert(vs.end(), {shaders::kSlab, shaders::kRasterVertex});
    fs.insert(fs.end(), {shaders::kSlab, shaders::kRayBox, shaders::kRasterFragment});
    const std::string name = std::string("scene raster") + (withIds ? " with ids" : "") +
                             (withKeys ? " with keys" : "") + (slab ? " and slabs" : "") + (node ? ", node cut" : "");
    if (std::string e = compileProgram({{GL_VERTEX_SHADER, vs}, {GL_FRAGMENT_SHADER, fs}}, name.c_str(), out);
        !e.empty())
      return Error::make(ErrorCode::BackendFailure, e);
    return Error::none();
  };
  if (ids)
    if (Error e = compileVariant(true, false, false, &m.prog_ids); e) return e;
  if (measuring)
    if (Error e = compileVariant(false, true, false, &m.prog_meas); e) return e;
  if (m.options.check_errors)
    while (glGetError() != GL_NO_ERROR) {
    }

  // ---- The context's depth convention ----
  GLint clipOrigin = GL_LOWER_LEFT, clipDepth = GL_NEGATIVE_ONE_TO_ONE;
  glGetIntegerv(GL_CLIP_ORIGIN, &clipOrigin);
  glGetIntegerv(GL_CLIP_DEPTH_MODE, &clipDepth);
  GLfloat depthRange[2] = {0.0f, 1.0f};
  glGetFloatv(GL_DEPTH_RANGE, depthRange);
  const bool zeroToOne = clipDepth == GL_ZERO_TO_ONE;
  const float winScale = zeroToOne ? depthRange[1] - depthRange[0] : (depthRange[1] - depthRange[0]) * 0.5f;
  const float winOffset = zeroToOne ? depthRange[0] : (depthRange[1] + depthRange[0]) * 0.5f;

  // ---- Candidates: the alive, visible instances, or those the BVH walk cannot rule out ----
  const bool ortho = view.orthographic();
  // The frustum's clip rows in world terms (camera.h's pixel rule, shift and jitter
  // included): p - eye = a * right + b * up + t * forward, x = kx a + cx t (orthographic:
  // + cx), y likewise, w = t (1). The exact per-instance test below is the same in object
  // space (an affine map keeps a, b and t).
  const double kx = 1.0 / (static_cast<double>(view.tan_half_fov_y) * view.aspect);
  const double ky = 1.0 / static_cast<double>(view.tan_half_fov_y);
  const double cx = -static_cast<double>(view.shift_x) * kx - 2.0 * view.jitter_x / view.width;
  const double cy = -static_cast<double>(view.shift_y) * ky + 2.0 * view.jitter_y / view.height;
  std::uint64_t bvhTested = 0;
  const std::vector<InstanceHandle>* visible = &m.visible;
  m.candidates.clear();
  if (m.options.culling == GlCulling::Linear) {
    m.visible.clear();
    for (InstanceHandle h = 0; h < scene.instanceSlots(); ++h)
      if (scene.instance(h).alive && scene.instance(h).visible) m.visible.push_back(h);
    m.candidates = m.visible;
  } else {
    if (scene.revision() != m.bvh_revision) {
      // Rebuilt when the set of instances changed, refitted when only transforms did. Each box
      // is the instance's clip box at the coarsest level (which holds the clip box of every
      // level, clipBox), transformed and padded by a relative 1e-5 against rounding.
      m.visible.clear();
      for (InstanceHandle h = 0; h < scene.instanceSlots(); ++h)
        if (scene.instance(h).alive && scene.instance(h).visible) m.visible.push_back(h);
      m.bvh_boxes.resize(m.visible.size());
      for (std::size_t i = 0; i < m.visible.size(); ++i) {
        const InstanceRecord& rec = scene.instance(m.visible[i]);
        Bounds b = transformBounds(rec.to_world, clipBox(scene.object(rec.object), LodSplit{}));
        float size = 0.0f;
        for (int a = 0; a < 3; ++a)
          size = std::max({size, b.max[a] - b.min[a], std::fabs(b.min[a]), std::fabs(b.max[a])});
        b.min -= glm::vec3(1e-5f * size);
        b.max += glm::vec3(1e-5f * size);
        m.bvh_boxes[i] = b;
      }
      if (m.visible == m.bvh_handles && m.bvh.items.size() == m.bvh_boxes.size()) m.bvh.refit(m.bvh_boxes);
      else m.bvh.build(m.bvh_boxes);
      m.bvh_handles.swap(m.visible);
      m.bvh_revision = scene.revision();
    }
    visible = &m.bvh_handles;
    const glm::dmat3 basisMat(glm::dvec3(view.right), glm::dvec3(view.up), glm::dvec3(view.forward));
    const glm::dmat3 inv = glm::inverse(basisMat);
    const glm::dvec3 rowA(inv[0][0], inv[1][0], inv[2][0]);
    const glm::dvec3 rowB(inv[0][1], inv[1][1], inv[2][1]);
    const glm::dvec3 rowT(inv[0][2], inv[1][2], inv[2][2]);
    Plane planes[6];
    int planeCount = 0;
    if (ortho) {
      planes[planeCount++] = {kx * rowA, cx - 1.0};
      planes[planeCount++] = {-kx * rowA, -cx - 1.0};
      planes[planeCount++] = {ky * rowB, cy - 1.0};
      planes[planeCount++] = {-ky * rowB, -cy - 1.0};
    } else {
      planes[planeCount++] = {kx * rowA + (cx - 1.0) * rowT, 0.0};
      planes[planeCount++] = {-kx * rowA - (cx + 1.0) * rowT, 0.0};
      planes[planeCount++] = {ky * rowB + (cy - 1.0) * rowT, 0.0};
      planes[planeCount++] = {-ky * rowB - (cy + 1.0) * rowT, 0.0};
    }
    planes[planeCount++] = {-rowT, static_cast<double>(view.near_depth)};
    if (std::isfinite(view.far_depth)) planes[planeCount++] = {rowT, -static_cast<double>(view.far_depth)};
    const glm::dvec3 eye(view.eye);
    auto outside = [&](const float* mn, const float* mx) {
      for (int k = 0; k < planeCount; ++k)
        if (outsidePlane(planes[k], eye, mn, mx)) return true;
      return false;
    };
    m.walk.clear();
    if (!m.bvh.empty()) m.walk.push_back(0);
    while (!m.walk.empty()) {
      const BvhNode& node = m.bvh.nodes[m.walk.back()];
      m.walk.pop_back();
      ++bvhTested;
      if (outside(node.min, node.max)) continue;
      if (node.count == 0) {
        m.walk.push_back(node.first + 1);
        m.walk.push_back(node.first);
        continue;
      }
      for (std::uint32_t k = 0; k < node.count; ++k) {
        const std::uint32_t item = m.bvh.items[node.first + k];
        const Bounds& b = m.bvh_boxes[item];
        if (node.count > 1) {
          ++bvhTested;
          const float mn[3] = {b.min.x, b.min.y, b.min.z}, mx[3] = {b.max.x, b.max.y, b.max.z};
          if (outside(mn, mx)) continue;
        }
        m.candidates.push_back(m.bvh_handles[item]);
      }
    }
    std::sort(m.candidates.begin(), m.candidates.end());  // drawn in handle order, as the linear loop
  }
  // Every alive, visible instance's lambda is checked, culled or not (one pass over a list).
  for (InstanceHandle h : *visible) {
    const double lambda = options.lambdas.empty() ? base.lambda : options.lambdas[h];
    if (!std::isfinite(lambda) || lambda < 0.0)
      return Error::make(ErrorCode::InvalidArgument, "instance " + std::to_string(h) + " has lambda " +
                                                         std::to_string(lambda) + "; it must be finite and >= 0");
  }
  auto lodOf = [&](InstanceHandle h, const SvoObject& object, double* lambda) {
    *lambda = std::min(options.lambdas.empty() ? base.lambda : options.lambdas[h],
                       static_cast<double>(object.finestLevel()));
    return splitLod(object.levelCount(), *lambda, base.transition, base.rounding);
  };
  // Node granularity: an instance's own lambda function, from the eye in the object's space (the
  // CPU scene renderer's rule): its NodeU, the root's split (its lambda in the stats) and the
  // clip box.
  auto isNode = [&](InstanceHandle h) { return !options.node_lods.empty() && options.node_lods[h].enabled; };
  auto nodeOf = [&](InstanceHandle h, const InstanceRecord& rec, const SvoObject& object, NodeUniforms* nu,
                    NodeFrame* nf) {
    RenderOptions no = base;
    no.node_lod = options.node_lods[h];
    const glm::vec3 eye = rec.to_world.isIdentity() ? view.eye : rec.to_object.point(view.eye);
    fillNodeUniforms(object, no, eye, nu, nf);
  };
  const std::size_t nodeStride = (sizeof(NodeUniforms) + static_cast<std::size_t>(m.ubo_align) - 1) /
                                 static_cast<std::size_t>(m.ubo_align) * static_cast<std::size_t>(m.ubo_align);
  const std::size_t commandStride =
      (20 + static_cast<std::size_t>(m.ssbo_align) - 1) / static_cast<std::size_t>(m.ssbo_align) *
      static_cast<std::size_t>(m.ssbo_align);
  m.node_staging.clear();
  std::size_t cuts = 0;
  std::uint64_t listBytes = 0;  // the largest box list of an instance

  // ---- Per candidate: LOD, object-space basis, the exact culling test, uniforms ----
  const glm::vec3 light = lightDirection(base.shading, view);
  const std::size_t stride =
      (sizeof(FrameUniforms) + static_cast<std::size_t>(m.ubo_align) - 1) / static_cast<std::size_t>(m.ubo_align) *
      static_cast<std::size_t>(m.ubo_align);
  m.draws.clear();
  m.staging.clear();
  m.tested.clear();
  SceneStats st;
  std::uint64_t boxesTotal = 0;
  double tMaxDrawn = 0.0;  // ids: the largest view depth of a drawn instance's clip box
  for (InstanceHandle h : m.candidates) {
    const InstanceRecord& rec = scene.instance(h);
    const SvoObject& object = scene.object(rec.object);
    double lambda = 0.0;
    LodSplit lod = lodOf(h, object, &lambda);
    const bool node = isNode(h);
    NodeUniforms nu{};
    NodeFrame nf{};
    if (node) {
      nodeOf(h, rec, object, &nu, &nf);
      lod = nf.root;
      lambda = static_cast<double>(lod.level) + lod.weight;
    }
    InstanceStats is;
    is.handle = h;
    is.user_id = rec.user_id;
    is.lambda = lambda;
    is.weight = lod.weight;
    is.drawn_level = lod.drawn_level;

    const CameraBasis ob = objectBasis(view, rec.to_object);
    // Object point p -> (a, b, t): p - eye = a * right + b * up + t * forward (the basis is not
    // orthonormal in object space; t is the world view depth).
    const glm::dmat3 basisMat(glm::dvec3(ob.right), glm::dvec3(ob.up), glm::dvec3(ob.forward));
    const glm::dmat3 inv = glm::inverse(basisMat);
    const glm::dvec3 rowA(inv[0][0], inv[1][0], inv[2][0]);
    const glm::dvec3 rowB(inv[0][1], inv[1][1], inv[2][1]);
    const glm::dvec3 rowT(inv[0][2], inv[1][2], inv[2][2]);
    const glm::dvec3 eyeO(ob.eye);
    const Bounds clip = node ? nf.clip : clipBox(object, lod);
    double tMin = std::numeric_limits<double>::infinity(), tMax = -tMin;
    for (int k = 0; k < 8; ++k) {
      const glm::dvec3 c((k & 1) ? clip.max.x : clip.min.x, (k & 2) ? clip.max.y : clip.min.y,
                         (k & 4) ? clip.max.z : clip.min.z);
      const double t = glm::dot(rowT, c - eyeO);
      tMin = std::min(tMin, t);
      tMax = std::max(tMax, t);
    }
    // Clip rows (homogeneous, over (p - eye)): camera.h's pixel rule, shift and jitter
    // included, so that the rasterized cube lands on the pixels whose rays the fragment tests.
    const double nearClip = 0.5 * std::max(static_cast<double>(view.near_depth), tMin);
    glm::dvec3 rx, ry, rz, rw;
    double kx0, ky0, kz0, kw0;  // constant terms (orthographic)
    if (ortho) {
      rx = kx * rowA, ry = ky * rowB, rz = glm::dvec3(0.0), rw = glm::dvec3(0.0);
      kx0 = cx, ky0 = cy, kz0 = 0.5, kw0 = 1.0;
    } else {
      rx = kx * rowA + cx * rowT, ry = ky * rowB + cy * rowT, rz = rowT, rw = rowT;
      kx0 = 0.0, ky0 = 0.0, kz0 = -(zeroToOne ? 1.0 : 2.0) * nearClip, kw0 = 0.0;
    }
    // Culling: all of the clip box outside one frustum plane, or before near / beyond far.
    bool culled = tMax < static_cast<double>(view.near_depth) || tMin > static_cast<double>(view.far_depth);
    if (!culled) {
      int outside[4] = {0, 0, 0, 0};
      for (int k = 0; k < 8; ++k) {
        const glm::dvec3 c((k & 1) ? clip.max.x : clip.min.x, (k & 2) ? clip.max.y : clip.min.y,
                           (k & 4) ? clip.max.z : clip.min.z);
        const glm::dvec3 q = c - eyeO;
        const double x = glm::dot(rx, q) + kx0, y = glm::dot(ry, q) + ky0, w = glm::dot(rw, q) + kw0;
        outside[0] += x > w;
        outside[1] += x < -w;
        outside[2] += y > w;
        outside[3] += y < -w;
      }
      for (int o : outside) culled = culled || o == 8;
    }
    is.culled = culled;
    if (!culled) {
      GpuObject* gpu = nullptr;
      const bool slabs = drawsSlabs(object, base);
      // A box list unless the root alone is drawn (one box, as at object granularity).
      const bool cutList = node && lod.drawn_level > 0;
      if (slabs && !cutList)
        if (Error e = compileVariant(ids, measuring, true, ids ? &m.prog_ids_slab : measuring ? &m.prog_meas_slab : &m.prog_slab);
            e)
          return e;
      if (cutList) {
        if (Error e = compileVariant(ids, measuring, slabs, &m.prog_node[ids ? 1 : measuring ? 2 : 0][slabs ? 1 : 0], true);
            e)
          return e;
        if (std::string e = m.cut.init(); !e.empty()) return Error::make(ErrorCode::BackendFailure, e);
      }
      if (std::string e = m.objects.get(object, true, &gpu, slabs); !e.empty()) return gpuError(e);
      if (cutList)
        if (std::string e = NodeCut::check(*gpu, m.objects.max_ssbo); !e.empty())
          return Error::make(ErrorCode::Unsupported, e);
      FrameUniforms u{};
      fillObjectUniforms(&u, object, lod, base, ob, light, node ? &nf.clip : nullptr);
      u.size[0] = view.width;
      u.size[1] = view.height;
      const double footprint = std::max(glm::length(glm::dvec3(ob.right)), glm::length(glm::dvec3(ob.up)));
      u.shade[2] = static_cast<float>(2.0 * ob.tan_half_fov_y / view.height * footprint);
      set3(u.depth_row, glm::vec3(rowT), static_cast<float>(glm::length(rowT)));
      u.proj[0] = ob.shift_x;
      u.proj[1] = ob.shift_y;
      u.proj[2] = ob.jitter_x;
      u.proj[3] = ob.jitter_y;
      u.range[0] = view.near_depth;
      u.range[1] = view.far_depth;
      u.range[2] = winScale;
      u.range[3] = winOffset;
      u.win[0] = view.proj_zz;
      u.win[1] = view.proj_zw;
      u.win[2] = clipOrigin == GL_UPPER_LEFT ? 1.0f : 0.0f;
      u.flags[0] = ortho ? 1u : 0u;
      // As the CPU scene renderer: world normals for a transformed instance only.
      u.flags[1] = rec.to_world.isIdentity() ? 0u : 1u;
      u.flags[2] = static_cast<std::uint32_t>(targets.viewport.x);
      u.flags[3] = static_cast<std::uint32_t>(targets.viewport.y);
      // Object -> clip, column-major: rows (rx | -rx.eye + kx0), ...
      const glm::dvec3 rows[4] = {rx, ry, rz, rw};
      const double consts[4] = {kx0, ky0, kz0, kw0};
      for (int r = 0; r < 4; ++r) {
        for (int c = 0; c < 3; ++c) u.view_proj[c * 4 + r] = static_cast<float>(rows[r][c]);
        u.view_proj[12 + r] = static_cast<float>(consts[r] - glm::dot(rows[r], eyeO));
      }
      // World normal = (to_object's linear part)^T * object normal.
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) u.normal_mat[j * 4 + i] = rec.to_object.m[i * 4 + j];
      const std::size_t offset = m.staging.size();
      m.staging.resize(offset + stride, 0);
      std::memcpy(m.staging.data() + offset, &u, sizeof u);
      // A box list's length is known after its draw (read back with the stats).
      const std::uint64_t boxes =
          cutList ? 0 : lod.transition ? 8 * gpu->nodes[lod.level] : gpu->nodes[lod.drawn_level];
      const Transform& tw = rec.to_world;
      const double det = static_cast<double>(tw.m[0]) * (static_cast<double>(tw.m[5]) * tw.m[10] - static_cast<double>(tw.m[9]) * tw.m[6]) -
                         static_cast<double>(tw.m[4]) * (static_cast<double>(tw.m[1]) * tw.m[10] - static_cast<double>(tw.m[9]) * tw.m[2]) +
                         static_cast<double>(tw.m[8]) * (static_cast<double>(tw.m[1]) * tw.m[6] - static_cast<double>(tw.m[5]) * tw.m[2]);
      m.draws.push_back(Draw{gpu, offset, static_cast<GLsizei>(boxes), det < 0.0, rec.user_id, h, slabs});
      if (cutList) {
        Draw& d = m.draws.back();
        d.cut = true;
        d.node_offset = m.node_staging.size();
        d.command_offset = cuts++ * commandStride;
        m.node_staging.resize(d.node_offset + nodeStride, 0);
        std::memcpy(m.node_staging.data() + d.node_offset, &nu, sizeof nu);
        listBytes = std::max(listBytes, NodeCut::listBytes(*gpu));
      }
      tMaxDrawn = std::max(tMaxDrawn, tMax);
      is.nodes_visited = boxes;
      boxesTotal += boxes;
      ++st.visible_instances;
    }
    m.tested.push_back(is);
  }
  if (stats != nullptr) {
    // One entry per alive, visible instance in handle order: the tested ones as they came out,
    // the rest (ruled out by the BVH walk) culled at their lambda.
    st.instances.reserve(visible->size());
    std::size_t next = 0;
    for (InstanceHandle h : *visible) {
      if (next < m.tested.size() && m.tested[next].handle == h) {
        st.instances.push_back(m.tested[next++]);
        continue;
      }
      const InstanceRecord& rec = scene.instance(h);
      InstanceStats is;
      is.handle = h;
      is.user_id = rec.user_id;
      is.drawn_level = lodOf(h, scene.object(rec.object), &is.lambda).drawn_level;
      if (isNode(h)) {
        NodeUniforms nu{};
        NodeFrame nf{};
        nodeOf(h, rec, scene.object(rec.object), &nu, &nf);
        is.lambda = static_cast<double>(nf.root.level) + nf.root.weight;
        is.weight = nf.root.weight;
        is.drawn_level = nf.root.drawn_level;
      }
      is.culled = true;
      st.instances.push_back(is);
    }
  }

  // ---- Targets ----
  GLuint fbo = targets.framebuffer;
  const bool ownTargets = targets.color_texture != 0 || targets.depth_texture != 0;
  auto detach = [&] {
    // So that the application may delete its textures without the renderer's FBO keeping them
    // alive.
    if (!ownTargets) return;
    glNamedFramebufferTexture(m.own_fbo, GL_COLOR_ATTACHMENT0, 0, 0);
    glNamedFramebufferTexture(m.own_fbo, GL_DEPTH_ATTACHMENT, 0, 0);
  };
  if (ownTargets) {
    fbo = m.own_fbo;
    glNamedFramebufferTexture(fbo, GL_COLOR_ATTACHMENT0, targets.color_texture, 0);
    glNamedFramebufferTexture(fbo, GL_DEPTH_ATTACHMENT, targets.depth_texture, 0);
    glNamedFramebufferDrawBuffer(fbo, targets.color_texture != 0 ? GL_COLOR_ATTACHMENT0 : GL_NONE);
  }
  const GLenum status = glCheckNamedFramebufferStatus(fbo, GL_DRAW_FRAMEBUFFER);
  if (status != GL_FRAMEBUFFER_COMPLETE) {
    detach();
    char buf[96];
    std::snprintf(buf, sizeof buf, "framebuffer %u is incomplete (status 0x%04x)", fbo, static_cast<unsigned>(status));
    return Error::make(ErrorCode::InvalidArgument, buf);
  }
  // Measured statistics: the pixels counted are viewport ∩ scissor ∩ framebuffer, [x0, x1) x
  // [y0, y1) in window coordinates (the default framebuffer's size cannot be queried without
  // the window system: its region ends at the viewport's).
  GLenum depthFormat = GL_NONE;
  std::int64_t x0 = 0, y0 = 0, x1 = 0, y1 = 0;
  if (measuring) {
    GLint samples = 0;
    glGetNamedFramebufferParameteriv(fbo, GL_SAMPLES, &samples);
    if (samples > 0) {
      detach();
      return Error::make(ErrorCode::Unsupported, "measured statistics need a single-sample framebuffer; framebuffer " +
                                                     std::to_string(fbo) + " has " + std::to_string(samples) +
                                                     " samples");
    }
    if (!depthFormatOf(fbo, &depthFormat)) {
      detach();
      return Error::make(ErrorCode::Unsupported,
                         "measured statistics: the depth buffer of framebuffer " + std::to_string(fbo) +
                             " has no sized depth format to copy it into");
    }
    std::int64_t fw = static_cast<std::int64_t>(targets.viewport.x) + targets.viewport.w;
    std::int64_t fh = static_cast<std::int64_t>(targets.viewport.y) + targets.viewport.h;
    if (fbo != 0) {
      std::vector<GLenum> atts = {GL_DEPTH_ATTACHMENT, GL_STENCIL_ATTACHMENT};
      for (GLint i = 0; i < m.max_color_attachments; ++i) atts.push_back(static_cast<GLenum>(GL_COLOR_ATTACHMENT0 + i));
      for (GLenum a : atts) {
        GLint w = 0, h = 0;
        if (!attachmentSize(fbo, a, &w, &h)) continue;
        fw = std::min<std::int64_t>(fw, w);
        fh = std::min<std::int64_t>(fh, h);
      }
    }
    x0 = std::max<std::int64_t>(0, targets.viewport.x);
    y0 = std::max<std::int64_t>(0, targets.viewport.y);
    x1 = fw;
    y1 = fh;
    if (targets.scissor.w > 0 && targets.scissor.h > 0) {
      x0 = std::max<std::int64_t>(x0, targets.scissor.x);
      y0 = std::max<std::int64_t>(y0, targets.scissor.y);
      x1 = std::min<std::int64_t>(x1, static_cast<std::int64_t>(targets.scissor.x) + targets.scissor.w);
      y1 = std::min<std::int64_t>(y1, static_cast<std::int64_t>(targets.scissor.y) + targets.scissor.h);
    }
    x1 = std::max(x1, x0);
    y1 = std::max(y1, y0);
    // The key pass's framebuffer: at least x1 x y1 (the same window coordinates as the
    // application's, so that both passes rasterize the same pixels), the key at attachment 1
    // (the program's location 1) and a depth texture of the application's depth format.
    if (m.meas_fbo == 0) {
      glCreateFramebuffers(1, &m.meas_fbo);
      const GLenum bufs[2] = {GL_NONE, GL_COLOR_ATTACHMENT1};
      glNamedFramebufferDrawBuffers(m.meas_fbo, 2, bufs);
    }
    if (x1 > m.meas_w || y1 > m.meas_h || depthFormat != m.meas_depth_format) {
      const GLsizei w = static_cast<GLsizei>(std::max<std::int64_t>({x1, m.meas_w, 1}));
      const GLsizei h = static_cast<GLsizei>(std::max<std::int64_t>({y1, m.meas_h, 1}));
      if (m.meas_key != 0) glDeleteTextures(1, &m.meas_key);
      if (m.meas_depth != 0) glDeleteTextures(1, &m.meas_depth);
      m.meas_key = m.meas_depth = 0;
      glCreateTextures(GL_TEXTURE_2D, 1, &m.meas_key);
      glTextureStorage2D(m.meas_key, 1, GL_RG32UI, w, h);
      glNamedFramebufferTexture(m.meas_fbo, GL_COLOR_ATTACHMENT1, m.meas_key, 0);
      if (depthFormat != GL_NONE) {
        glCreateTextures(GL_TEXTURE_2D, 1, &m.meas_depth);
        glTextureStorage2D(m.meas_depth, 1, depthFormat, w, h);
      }
      glNamedFramebufferTexture(m.meas_fbo, GL_DEPTH_ATTACHMENT, m.meas_depth, 0);
      m.meas_w = w;
      m.meas_h = h;
      m.meas_depth_format = depthFormat;
      const GLenum ms = glCheckNamedFramebufferStatus(m.meas_fbo, GL_DRAW_FRAMEBUFFER);
      if (ms != GL_FRAMEBUFFER_COMPLETE) {
        detach();
        char buf[96];
        std::snprintf(buf, sizeof buf, "the key framebuffer is incomplete (status 0x%04x)", static_cast<unsigned>(ms));
        return gpuError(buf);
      }
    }
  }
  const bool keyPass = measuring && !m.draws.empty() && x1 > x0 && y1 > y0;

  // ---- Draw, with the application's state saved and restored ----
  if (!m.draws.empty()) {
    if (m.staging.size() > m.ubo_bytes) {
      if (m.ubo != 0) glDeleteBuffers(1, &m.ubo);
      m.ubo_bytes = std::max<std::uint64_t>(m.staging.size(), 2 * m.ubo_bytes);
      m.ubo = makeBuffer(m.ubo_bytes, nullptr);
    }
    glNamedBufferSubData(m.ubo, 0, static_cast<GLsizeiptr>(m.staging.size()), m.staging.data());
    if (cuts > 0) {
      ensureBuffer(&m.node_ubo, &m.node_ubo_bytes, m.node_staging.size());
      glNamedBufferSubData(m.node_ubo, 0, static_cast<GLsizeiptr>(m.node_staging.size()), m.node_staging.data());
      ensureBuffer(&m.boxes, &m.boxes_bytes, listBytes);
      ensureBuffer(&m.commands, &m.commands_bytes, cuts * commandStride);
    }
    SavedState saved;
    saved.save(m.max_draw_buffers, m.max_clip, m.max_bindings);
    SavedPack savedPack;
    if (keyPass) savedPack.save();
    glBindFramebuffer(GL_DRAW_FRAMEBUFFER, fbo);
    glViewportIndexedf(0, static_cast<float>(targets.viewport.x), static_cast<float>(targets.viewport.y),
                       static_cast<float>(targets.viewport.w), static_cast<float>(targets.viewport.h));
    if (targets.scissor.w > 0 && targets.scissor.h > 0) {
      glEnablei(GL_SCISSOR_TEST, 0);
      glScissorIndexed(0, targets.scissor.x, targets.scissor.y, static_cast<GLsizei>(targets.scissor.w),
                       static_cast<GLsizei>(targets.scissor.h));
    } else {
      glDisablei(GL_SCISSOR_TEST, 0);
    }
    if (targets.depth_test) glEnable(GL_DEPTH_TEST);
    else glDisable(GL_DEPTH_TEST);
    glDepthFunc(glDepthFuncOf(targets.depth_func));
    glDepthMask(targets.depth_write ? GL_TRUE : GL_FALSE);
    glDisablei(GL_BLEND, 0);
    glEnable(GL_CULL_FACE);
    glCullFace(GL_FRONT);  // back faces only: a camera inside a box still gets its fragments
    glDisable(GL_STENCIL_TEST);
    glDisable(GL_FRAMEBUFFER_SRGB);
    glDisable(GL_DEPTH_CLAMP);
    glDisable(GL_RASTERIZER_DISCARD);
    glDisable(GL_COLOR_LOGIC_OP);
    glPolygonMode(GL_FRONT_AND_BACK, GL_FILL);
    const GLboolean c = targets.write_color ? GL_TRUE : GL_FALSE;
    glColorMaski(0, c, c, c, c);
    const GLint idOutputs = ids ? kSceneIdOutputs : 0;
    for (GLint i = 1; i < m.max_draw_buffers; ++i) {
      const GLboolean on = i <= idOutputs ? GL_TRUE : GL_FALSE;
      glColorMaski(static_cast<GLuint>(i), on, on, on, on);
    }
    for (GLint i = 0; i < m.max_clip; ++i) glDisable(static_cast<GLenum>(GL_CLIP_DISTANCE0 + i));
    const GLuint progCube = ids ? m.prog_ids : measuring ? m.prog_meas : m.prog;
    const GLuint progSlab = ids ? m.prog_ids_slab : measuring ? m.prog_meas_slab : m.prog_slab;
    if (ids) {
      // t * scale < 0.5 for every fragment (t <= the clip boxes' largest depth): a power of two,
      // so the depth test orders the fragments exactly as their t.
      int e = 0;
      std::frexp(std::max(tMaxDrawn, 1e-30), &e);
      const float scale = static_cast<float>(std::ldexp(1.0, -(e + 1)));
      glProgramUniform1f(progCube, 1, scale);
      if (progSlab != 0) glProgramUniform1f(progSlab, 1, scale);
      for (GLuint p : m.prog_node[1])
        if (p != 0) glProgramUniform1f(p, 1, scale);
    }
    // The key pass starts from the depth buffer as the application left it: copied before the
    // first pass changes it (a blit is subject to the scissor test only, not to write masks).
    if (keyPass && depthFormat != GL_NONE && targets.depth_test)
      glBlitNamedFramebuffer(fbo, m.meas_fbo, static_cast<GLint>(x0), static_cast<GLint>(y0), static_cast<GLint>(x1),
                             static_cast<GLint>(y1), static_cast<GLint>(x0), static_cast<GLint>(y0),
                             static_cast<GLint>(x1), static_cast<GLint>(y1), GL_DEPTH_BUFFER_BIT, GL_NEAREST);
    GLuint bound = progCube;
    glUseProgram(bound);
    glBindVertexArray(m.vao);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindLut, m.lut);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindCounters, m.dummy);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindSeen, m.dummy);
    auto drawAll = [&] {
      for (const Draw& d : m.draws) {
        if (d.boxes == 0 && !d.cut) continue;
        glBindBufferRange(GL_UNIFORM_BUFFER, 0, m.ubo, static_cast<GLintptr>(d.ubo_offset),
                          static_cast<GLsizeiptr>(sizeof(FrameUniforms)));
        d.object->bind(m.dummy);
        if (d.cut) {
          // The instance's box list (into the one list buffer, so one instance at a time), then
          // its indirect draw.
          glBindBufferRange(GL_UNIFORM_BUFFER, 1, m.node_ubo, static_cast<GLintptr>(d.node_offset),
                            static_cast<GLsizeiptr>(sizeof(NodeUniforms)));
          m.cut.build(*d.object, m.boxes, 0, m.commands, static_cast<GLintptr>(d.command_offset));
          const GLuint prog = m.prog_node[ids ? 1 : measuring ? 2 : 0][d.slabs ? 1 : 0];
          glUseProgram(bound = prog);
          if (ids || measuring) glProgramUniform2ui(prog, 0, d.user_id, d.handle + 1u);
          glFrontFace(d.mirrored ? GL_CW : GL_CCW);
          glBindBuffer(GL_DRAW_INDIRECT_BUFFER, m.commands);
          glDrawElementsIndirect(GL_TRIANGLES, GL_UNSIGNED_BYTE,
                                 reinterpret_cast<const void*>(static_cast<std::uintptr_t>(d.command_offset)));
          continue;
        }
        const GLuint prog = d.slabs ? progSlab : progCube;
        if (prog != bound) glUseProgram(bound = prog);
        if (ids || measuring) glProgramUniform2ui(prog, 0, d.user_id, d.handle + 1u);
        glFrontFace(d.mirrored ? GL_CW : GL_CCW);
        glDrawElementsInstanced(GL_TRIANGLES, 36, GL_UNSIGNED_BYTE, nullptr, d.boxes);
      }
    };
    drawAll();
    if (keyPass) {
      // The same program, draws, order and fragment state into the key attachment: each pixel
      // ends with the key of the fragment that ended in the application's framebuffer.
      glBindFramebuffer(GL_DRAW_FRAMEBUFFER, m.meas_fbo);
      glColorMaski(1, GL_TRUE, GL_TRUE, GL_TRUE, GL_TRUE);
      const GLuint zero[4] = {0, 0, 0, 0};
      glClearNamedFramebufferuiv(m.meas_fbo, GL_COLOR, 1, zero);
      drawAll();
      SavedPack::setDefaults();
      const std::size_t rw = static_cast<std::size_t>(x1 - x0), rh = static_cast<std::size_t>(y1 - y0);
      m.meas_keys.resize(2 * rw * rh);
      glGetTextureSubImage(m.meas_key, 0, static_cast<GLint>(x0), static_cast<GLint>(y0), 0, static_cast<GLsizei>(rw),
                           static_cast<GLsizei>(rh), 1, GL_RG_INTEGER, GL_UNSIGNED_INT,
                           static_cast<GLsizei>(m.meas_keys.size() * sizeof(std::uint32_t)), m.meas_keys.data());
      savedPack.restore();
    }
    saved.restore();
  }
  detach();
  if (m.options.check_errors) {
    std::string errs;
    for (GLenum e = glGetError(); e != GL_NO_ERROR; e = glGetError()) {
      char buf[32];
      std::snprintf(buf, sizeof buf, "%s0x%04x", errs.empty() ? "" : ", ", static_cast<unsigned>(e));
      errs += buf;
    }
    if (!errs.empty()) return gpuError("OpenGL error while drawing the scene: " + errs);
  }

  if (stats != nullptr) {
    if (cuts > 0) {
      // The box lists' lengths: each instance's command, read back once after the draws.
      m.command_words.resize(cuts * commandStride / 4);
      glGetNamedBufferSubData(m.commands, 0, static_cast<GLsizeiptr>(cuts * commandStride), m.command_words.data());
      std::size_t at = 0;
      for (const Draw& d : m.draws) {
        if (!d.cut) continue;
        const std::uint64_t n = m.command_words[d.command_offset / 4 + 1];
        boxesTotal += n;
        while (at < st.instances.size() && st.instances[at].handle != d.handle) ++at;
        if (at < st.instances.size()) st.instances[at].nodes_visited = n;
      }
    }
    st.total.rays = static_cast<std::uint64_t>(view.width) * view.height;
    st.total.nodes_visited = boxesTotal;
    st.bvh_nodes_visited = bvhTested;
    if (!st.instances.empty()) {
      st.total.lambda = st.instances.front().lambda;
      st.total.drawn_level = st.instances.front().drawn_level;
    }
    if (measuring) {
      // scene.h's definitions, counted as makeGlSceneRenderer counts its read-back keys.
      st.total.rays = static_cast<std::uint64_t>(x1 - x0) * static_cast<std::uint64_t>(y1 - y0);
      if (keyPass) {
        m.meas_pixels.assign(scene.instanceSlots(), 0);
        m.meas_voxels.assign(scene.instanceSlots(), 0);
        m.meas_distinct.clear();
        std::uint64_t prev = 0, covered = 0;
        for (std::size_t i = 0; i + 1 < m.meas_keys.size(); i += 2) {
          const std::uint64_t k = (static_cast<std::uint64_t>(m.meas_keys[i]) << 32) | m.meas_keys[i + 1];
          if (m.meas_keys[i] == 0) {
            prev = 0;
            continue;
          }
          ++covered;
          ++m.meas_pixels[m.meas_keys[i] - 1];
          if (k != prev) m.meas_distinct.push_back(k);
          prev = k;
        }
        std::sort(m.meas_distinct.begin(), m.meas_distinct.end());
        m.meas_distinct.erase(std::unique(m.meas_distinct.begin(), m.meas_distinct.end()), m.meas_distinct.end());
        for (std::uint64_t k : m.meas_distinct) ++m.meas_voxels[(k >> 32) - 1];
        for (InstanceStats& is : st.instances) {
          is.pixels_covered = m.meas_pixels[is.handle];
          is.voxels_drawn = m.meas_voxels[is.handle];
        }
        st.total.pixels_covered = covered;
        st.total.voxels_drawn = m.meas_distinct.size();
      }
    }
    *stats = std::move(st);
  }
  return Error::none();
}

}  // namespace svo::runtime::gl
