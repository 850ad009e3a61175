// The OpenGL 4.5 backend: upload, the compute and raster pipelines, read-back, statistics,
// and the paper's GPU measurements (reduction, atomic minimum, pattern count, queries).
#include "svo/runtime/gl/gl_renderer.h"

#include "cpu_trace.h"
#include "gl_common.h"
#include "shaders.h"
#include "svo/runtime/shading.h"

#include <epoxy/gl.h>
#include <glm/geometric.hpp>
#include <glm/gtc/matrix_transform.hpp>
#include <glm/gtc/type_ptr.hpp>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <cstring>
#include <limits>
#include <map>
#include <tuple>
#include <utility>

namespace svo::runtime::gl {

const char* pipelineName(Pipeline p) { return p == Pipeline::Raster ? "raster" : "compute"; }

namespace {
// The codes of this backend's failures (error.h): a GL error or a refused binding is the
// backend's, a GPU limit is Unsupported, a bad argument the caller's.
Error glFailure(std::string m) { return Error::make(ErrorCode::BackendFailure, std::move(m)); }
Error unsupported(std::string m) { return Error::make(ErrorCode::Unsupported, std::move(m)); }
Error invalidArgument(std::string m) { return Error::make(ErrorCode::InvalidArgument, std::move(m)); }
}  // namespace

bool parsePipeline(std::string_view s, Pipeline* out) {
  if (s == "raster") *out = Pipeline::Raster;
  else if (s == "compute") *out = Pipeline::Compute;
  else return false;
  return true;
}

using namespace detail;

namespace {

using Clock = std::chrono::steady_clock;
double msSince(Clock::time_point t) { return std::chrono::duration<double, std::milli>(Clock::now() - t).count(); }

struct Counters {
  std::uint32_t min_depth, min_id, covered, voxels, visited_lo, visited_hi, fill, pad;
};

struct Pass {
  const SvoObject* object;
  const Camera* camera;
  const RenderOptions* options;
  float code_near, code_far;  // depth-code range
  bool atomic;                // record the atomic minimum while rendering
};

GLuint makeTexture(GLenum format, std::uint32_t w, std::uint32_t h) {
  GLuint t = 0;
  glCreateTextures(GL_TEXTURE_2D, 1, &t);
  glTextureStorage2D(t, 1, format, static_cast<GLsizei>(w), static_cast<GLsizei>(h));
  glTextureParameteri(t, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
  glTextureParameteri(t, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
  return t;
}

}  // namespace

struct GlRenderer::Impl {
  GLuint vao = 0;
  GLuint prog_trace = 0, prog_raster = 0, prog_stats = 0, prog_reduce = 0, prog_scan = 0, prog_covered = 0,
         prog_approx = 0, prog_beam = 0;
  // The ray caster and its tile beam with node granularity (shaders.h kNodeLodOn).
  GLuint prog_trace_node = 0, prog_beam_node = 0;
  // The slab variants (shaders.h kSlabOn), compiled on the first frame that draws slabs: the
  // ray caster (object and node granularity) and the raster program.
  GLuint prog_trace_slab = 0, prog_trace_node_slab = 0, prog_raster_slab = 0;
  // Node granularity in the raster pipeline, compiled on its first frame: the raster program
  // reading the box list (and its slab variant), and the passes that build the list
  // (gl_common.h NodeCut) into `boxes` with its indirect draw command in `command`.
  GLuint prog_raster_node = 0, prog_raster_node_slab = 0;
  NodeCut cut;
  GLuint boxes = 0, command = 0;
  std::uint64_t boxes_bytes = 0, command_bytes = 0;
  Error nodeRasterProgram(bool slab, GLuint* out);
  GLint max_compute_blocks = 0, max_vertex_blocks = 0, max_bindings = 0;
  Error slabPrograms(Pipeline pipeline, bool node, GLuint* out);
  GLuint ubo = 0, lut = 0, counters = 0, seen = 0, dummy = 0, cube = 0, beam = 0;
  GLuint node_ubo = 0;  // NodeUniforms, uniform binding 1
  std::uint64_t seen_bytes = 0, beam_bytes = 0;
  GLuint query = 0;
  GLuint empty_fbo = 0;  // attachment-less framebuffer for the query passes
  std::uint64_t fixed_bytes = 0;  // ubo, node_ubo, lut, counters, dummy, cube (seen_bytes apart)

  // GPU timing (GlOptions::gpu_timing): one GL_TIME_ELAPSED query, run as consecutive
  // segments between read-backs and summed into `timer_sum`.
  GLuint timer = 0;
  double timer_sum = -1.0;
  GpuTimes times;
  void timerReset() { timer_sum = timer != 0 ? 0.0 : -1.0; }
  void timerBegin() {
    if (timer != 0) glBeginQuery(GL_TIME_ELAPSED, timer);
  }
  void timerEnd() {
    if (timer == 0) return;
    glEndQuery(GL_TIME_ELAPSED);
    GLuint64 ns = 0;
    glGetQueryObjectui64v(timer, GL_QUERY_RESULT, &ns);
    timer_sum += static_cast<double>(ns) * 1e-6;
  }

  // Targets.
  std::uint32_t tw = 0, th = 0;
  GLuint fbo = 0, tex_color = 0, tex_depth = 0, tex_depthid = 0, tex_key = 0, rb_depth = 0;
  std::vector<GLuint> reduce_tex;
  std::vector<std::pair<std::uint32_t, std::uint32_t>> reduce_size;

  // What the last render left in the target.
  bool have_last = false;
  bool last_atomic = false;
  float last_near = 0.0f, last_far = 1.0f;

  ObjectCache objects;

  ~Impl() = default;

  void destroyTargets() {
    GLuint texs[] = {tex_color, tex_depth, tex_depthid, tex_key};
    for (GLuint t : texs)
      if (t != 0) glDeleteTextures(1, &t);
    for (GLuint t : reduce_tex) glDeleteTextures(1, &t);
    reduce_tex.clear();
    reduce_size.clear();
    if (rb_depth != 0) glDeleteRenderbuffers(1, &rb_depth);
    if (fbo != 0) glDeleteFramebuffers(1, &fbo);
    tex_color = tex_depth = tex_depthid = tex_key = rb_depth = fbo = 0;
    tw = th = 0;
  }

  Error ensureTargets(std::uint32_t w, std::uint32_t h) {
    if (w == tw && h == th && fbo != 0) return {};
    destroyTargets();
    tex_color = makeTexture(GL_RGBA8UI, w, h);
    tex_depth = makeTexture(GL_R32F, w, h);
    tex_depthid = makeTexture(GL_RG32UI, w, h);
    tex_key = makeTexture(GL_R32UI, w, h);
    glCreateRenderbuffers(1, &rb_depth);
    glNamedRenderbufferStorage(rb_depth, GL_DEPTH_COMPONENT32F, static_cast<GLsizei>(w), static_cast<GLsizei>(h));
    glCreateFramebuffers(1, &fbo);
    glNamedFramebufferTexture(fbo, GL_COLOR_ATTACHMENT0, tex_color, 0);
    glNamedFramebufferTexture(fbo, GL_COLOR_ATTACHMENT1, tex_depth, 0);
    glNamedFramebufferTexture(fbo, GL_COLOR_ATTACHMENT2, tex_depthid, 0);
    glNamedFramebufferTexture(fbo, GL_COLOR_ATTACHMENT3, tex_key, 0);
    glNamedFramebufferRenderbuffer(fbo, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER, rb_depth);
    const GLenum bufs[] = {GL_COLOR_ATTACHMENT0, GL_COLOR_ATTACHMENT1, GL_COLOR_ATTACHMENT2, GL_COLOR_ATTACHMENT3};
    glNamedFramebufferDrawBuffers(fbo, 4, bufs);
    const GLenum status = glCheckNamedFramebufferStatus(fbo, GL_FRAMEBUFFER);
    if (status != GL_FRAMEBUFFER_COMPLETE) {
      destroyTargets();
      char buf[96];
      std::snprintf(buf, sizeof buf, "render target of %ux%u is incomplete (status 0x%04x)", w, h,
                    static_cast<unsigned>(status));
      return glFailure(buf);
    }
    tw = w;
    th = h;
    // Reduction chain: halve (rounding up) down to one pixel; passes use a prefix of it.
    std::uint32_t rw = w, rh = h;
    while (rw > 1 || rh > 1) {
      rw = (rw + 1) / 2;
      rh = (rh + 1) / 2;
      reduce_tex.push_back(makeTexture(GL_RG32UI, rw, rh));
      reduce_size.emplace_back(rw, rh);
    }
    have_last = false;
    return {};
  }

  std::uint64_t targetBytes() const {
    std::uint64_t b = static_cast<std::uint64_t>(tw) * th * (4 + 4 + 8 + 4 + 4);
    for (const auto& s : reduce_size) b += static_cast<std::uint64_t>(s.first) * s.second * 8;
    return b;
  }

  void ensureSeen(std::uint64_t bits) {
    const std::uint64_t bytes = align16((bits + 31) / 32 * 4);
    if (bytes <= seen_bytes && seen != 0) return;
    if (seen != 0) glDeleteBuffers(1, &seen);
    seen = makeBuffer(bytes, nullptr);
    seen_bytes = bytes;
  }

  // One float per 16 x 16 tile (the tile beam's low bound, shaders.h kBeamCompute).
  void ensureBeam(std::uint32_t w, std::uint32_t h) {
    const std::uint64_t bytes = align16(static_cast<std::uint64_t>((w + 15) / 16) * ((h + 15) / 16) * 4);
    if (bytes <= beam_bytes && beam != 0) return;
    if (beam != 0) glDeleteBuffers(1, &beam);
    beam = makeBuffer(bytes, nullptr);
    beam_bytes = bytes;
  }

  void resetCounters() {
    const Counters c{0xFFFFFFFFu, 0xFFFFFFFFu, 0, 0, 0, 0, 0, 0};
    glNamedBufferSubData(counters, 0, sizeof c, &c);
  }
  Counters readCounters() {
    Counters c{};
    glGetNamedBufferSubData(counters, 0, sizeof c, &c);
    return c;
  }

  void bindCommon() {
    glBindBufferBase(GL_UNIFORM_BUFFER, 0, ubo);
    glBindBufferBase(GL_UNIFORM_BUFFER, 1, node_ubo);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindLut, lut);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindCounters, counters);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindSeen, seen != 0 ? seen : dummy);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindBeam, beam != 0 ? beam : dummy);
  }
  void bindImages(bool write) {
    const GLenum access = write ? GL_WRITE_ONLY : GL_READ_ONLY;
    glBindImageTexture(0, tex_color, 0, GL_FALSE, 0, access, GL_RGBA8UI);
    glBindImageTexture(1, tex_depth, 0, GL_FALSE, 0, access, GL_R32F);
    glBindImageTexture(2, tex_depthid, 0, GL_FALSE, 0, access, GL_RG32UI);
    glBindImageTexture(3, tex_key, 0, GL_FALSE, 0, access, GL_R32UI);
  }
  void dispatchImage(std::uint32_t w, std::uint32_t h) { glDispatchCompute((w + 7) / 8, (h + 7) / 8, 1); }

  MinDepth reduce(std::uint64_t stop_pixels, std::uint32_t* passes);
  MinDepth atomicResolve(bool need_min_pass);
  std::uint64_t countId(std::uint32_t lo, std::uint32_t hi);
  std::uint64_t coveredByQuery();
  Error renderPass(Pipeline pipeline, const Pass& p, FrameStats* st);
  Error framePass(Pipeline pipeline, const SvoObject& object, const Camera& camera, const RenderOptions& options,
                  FrameStats* st);
};

// The slab variant of the program a frame of `pipeline` (node: node granularity) runs,
// compiled on first use; or why this GL cannot run it.
Error GlRenderer::Impl::slabPrograms(Pipeline pipeline, bool node, GLuint* out) {
  using shaders::kCommon;
  using shaders::kSlab;
  using shaders::kSlabOn;
  const GLint needed = pipeline == Pipeline::Compute ? kSlabComputeBlocks : kSlabVertexBlocks;
  const GLint offered = pipeline == Pipeline::Compute ? max_compute_blocks : max_vertex_blocks;
  if (offered < needed || max_bindings <= static_cast<GLint>(kBindSlabs))
    return unsupported(std::string("drawing the file's voxel shapes (slabs) needs ") + std::to_string(needed) + " " +
                       (pipeline == Pipeline::Compute ? "compute" : "vertex") + " storage blocks and binding " +
                       std::to_string(kBindSlabs) + "; this GL offers " + std::to_string(offered) + " blocks and " +
                       std::to_string(max_bindings) + " bindings (render with voxel_shape cube)");
  if (pipeline == Pipeline::Raster && node) return nodeRasterProgram(true, out);
  GLuint* p = pipeline == Pipeline::Raster ? &prog_raster_slab : node ? &prog_trace_node_slab : &prog_trace_slab;
  if (*p == 0) {
    std::vector<std::pair<GLenum, std::vector<const char*>>> stages;
    if (pipeline == Pipeline::Raster)
      stages = {{GL_VERTEX_SHADER, {kCommon, kSlabOn, kSlab, shaders::kRasterVertex}},
                {GL_FRAGMENT_SHADER, {kCommon, kSlabOn, kSlab, shaders::kRayBox, shaders::kRasterFragment}}};
    else if (node)
      stages = {{GL_COMPUTE_SHADER, {kCommon, shaders::kNodeLodOn, kSlabOn, shaders::kNodeLod, kSlab,
                                     shaders::kTraceCompute}}};
    else
      stages = {{GL_COMPUTE_SHADER, {kCommon, kSlabOn, shaders::kNodeLod, kSlab, shaders::kTraceCompute}}};
    const char* name = pipeline == Pipeline::Raster ? "raster-slab" : node ? "trace-node-slab" : "trace-slab";
    if (std::string e = compileProgram(stages, name, p); !e.empty()) return glFailure(e);
  }
  *out = *p;
  return {};
}

// The raster program of node granularity (slab: its slab variant) and the cut passes, compiled
// on first use; or why this GL cannot run them.
Error GlRenderer::Impl::nodeRasterProgram(bool slab, GLuint* out) {
  if (max_bindings <= static_cast<GLint>(kBindCutCommand))
    return unsupported("node granularity in the raster pipeline needs storage-buffer binding " +
                       std::to_string(kBindCutCommand) + "; this GL offers " + std::to_string(max_bindings) +
                       " bindings (render with the compute pipeline)");
  if (std::string e = cut.init(); !e.empty()) return glFailure(e);
  GLuint* p = slab ? &prog_raster_node_slab : &prog_raster_node;
  if (*p == 0) {
    using shaders::kCommon;
    std::vector<const char*> vs = {kCommon, shaders::kNodeLodOn}, fs = {kCommon};
    if (slab) {
      vs.push_back(shaders::kSlabOn);
      fs.push_back(shaders::kSlabOn);
    }
    vs.insert(vs.end(), {shaders::kNodeLod, shaders::kSlab, shaders::kRasterVertex});
    fs.insert(fs.end(), {shaders::kSlab, shaders::kRayBox, shaders::kRasterFragment});
    if (std::string e = compileProgram({{GL_VERTEX_SHADER, vs}, {GL_FRAGMENT_SHADER, fs}},
                                       slab ? "raster-node-slab" : "raster-node", p);
        !e.empty())
      return glFailure(e);
  }
  *out = *p;
  return {};
}

MinDepth GlRenderer::Impl::reduce(std::uint64_t stop_pixels, std::uint32_t* passes) {
  timerBegin();
  glUseProgram(prog_reduce);
  GLuint src = tex_depthid;
  std::uint32_t sw = tw, sh = th;
  std::uint32_t n = 0;
  while (static_cast<std::uint64_t>(sw) * sh > std::max<std::uint64_t>(stop_pixels, 1) && n < reduce_tex.size()) {
    glBindImageTexture(4, src, 0, GL_FALSE, 0, GL_READ_ONLY, GL_RG32UI);
    glBindImageTexture(5, reduce_tex[n], 0, GL_FALSE, 0, GL_WRITE_ONLY, GL_RG32UI);
    glUniform2ui(0, sw, sh);
    const auto dst = reduce_size[n];
    dispatchImage(dst.first, dst.second);
    glMemoryBarrier(GL_SHADER_IMAGE_ACCESS_BARRIER_BIT | GL_TEXTURE_UPDATE_BARRIER_BIT);
    src = reduce_tex[n];
    sw = dst.first;
    sh = dst.second;
    ++n;
  }
  timerEnd();
  std::vector<std::uint32_t> rg(2 * static_cast<std::size_t>(sw) * sh);
  glGetTextureImage(src, 0, GL_RG_INTEGER, GL_UNSIGNED_INT, static_cast<GLsizei>(rg.size() * 4), rg.data());
  MinDepth m;
  for (std::size_t p = 0; p < rg.size(); p += 2) {
    if (rg[p + 1] == 0) continue;
    if (!m.found || rg[p] < m.depth || (rg[p] == m.depth && rg[p + 1] < m.id)) {
      m.found = true;
      m.depth = rg[p];
      m.id = rg[p + 1];
    }
  }
  if (passes) *passes = n;
  return m;
}

MinDepth GlRenderer::Impl::atomicResolve(bool need_min_pass) {
  timerBegin();
  glUseProgram(prog_scan);
  glBindImageTexture(2, tex_depthid, 0, GL_FALSE, 0, GL_READ_ONLY, GL_RG32UI);
  glUniform1ui(1, 0u);
  if (need_min_pass) {
    glUniform1ui(0, 0u);
    dispatchImage(tw, th);
    glMemoryBarrier(GL_SHADER_STORAGE_BARRIER_BIT);
  }
  glUniform1ui(0, 1u);
  dispatchImage(tw, th);
  glMemoryBarrier(GL_SHADER_STORAGE_BARRIER_BIT | GL_BUFFER_UPDATE_BARRIER_BIT);
  timerEnd();
  const Counters c = readCounters();
  MinDepth m;
  if (c.min_id != 0xFFFFFFFFu && c.min_id != 0u) {
    m.found = true;
    m.depth = c.min_depth;
    m.id = c.min_id;
  }
  return m;
}

std::uint64_t GlRenderer::Impl::countId(std::uint32_t lo, std::uint32_t hi) {
  timerBegin();
  const std::uint32_t zero = 0;
  glNamedBufferSubData(counters, offsetof(Counters, fill), sizeof zero, &zero);
  glUseProgram(prog_scan);
  glBindImageTexture(2, tex_depthid, 0, GL_FALSE, 0, GL_READ_ONLY, GL_RG32UI);
  glUniform1ui(0, 2u);
  glUniform1ui(1, lo);
  glUniform1ui(2, hi);
  dispatchImage(tw, th);
  glMemoryBarrier(GL_SHADER_STORAGE_BARRIER_BIT | GL_BUFFER_UPDATE_BARRIER_BIT);
  timerEnd();
  return readCounters().fill;
}

std::uint64_t GlRenderer::Impl::coveredByQuery() {
  timerBegin();
  glBindFramebuffer(GL_FRAMEBUFFER, empty_fbo);
  glNamedFramebufferParameteri(empty_fbo, GL_FRAMEBUFFER_DEFAULT_WIDTH, static_cast<GLint>(tw));
  glNamedFramebufferParameteri(empty_fbo, GL_FRAMEBUFFER_DEFAULT_HEIGHT, static_cast<GLint>(th));
  glViewport(0, 0, static_cast<GLsizei>(tw), static_cast<GLsizei>(th));
  glDisable(GL_DEPTH_TEST);
  glUseProgram(prog_covered);
  glBindVertexArray(vao);
  glBindTextureUnit(0, tex_depthid);
  glBeginQuery(GL_SAMPLES_PASSED, query);
  glDrawArrays(GL_TRIANGLES, 0, 3);
  glEndQuery(GL_SAMPLES_PASSED);
  timerEnd();
  GLuint64 samples = 0;
  glGetQueryObjectui64v(query, GL_QUERY_RESULT, &samples);
  glBindFramebuffer(GL_FRAMEBUFFER, 0);
  return samples;
}

// ---- GlRenderer -------------------------------------------------------------------------------

GlRenderer::GlRenderer(std::unique_ptr<GlContext> ctx) : ctx_(std::move(ctx)), impl_(std::make_unique<Impl>()) {}

GlRenderer::~GlRenderer() {
  if (!ctx_ || !impl_) return;
  GlContext::Binding bind(*ctx_);
  if (!bind.ok()) return;  // the context goes away with its objects anyway
  Impl& m = *impl_;
  m.objects.destroyAll();
  m.destroyTargets();
  GLuint progs[] = {m.prog_trace,      m.prog_raster,     m.prog_stats,           m.prog_reduce,
                    m.prog_scan,       m.prog_covered,    m.prog_approx,          m.prog_beam,
                    m.prog_trace_node, m.prog_beam_node,  m.prog_trace_slab,      m.prog_trace_node_slab,
                    m.prog_raster_slab, m.prog_raster_node, m.prog_raster_node_slab};
  for (GLuint p : progs)
    if (p != 0) glDeleteProgram(p);
  m.cut.destroy();
  GLuint bufs[] = {m.ubo, m.node_ubo, m.lut, m.counters, m.seen, m.dummy, m.cube, m.beam, m.boxes, m.command};
  for (GLuint b : bufs)
    if (b != 0) glDeleteBuffers(1, &b);
  if (m.query != 0) glDeleteQueries(1, &m.query);
  if (m.timer != 0) glDeleteQueries(1, &m.timer);
  if (m.empty_fbo != 0) glDeleteFramebuffers(1, &m.empty_fbo);
  if (m.vao != 0) glDeleteVertexArrays(1, &m.vao);
}

std::unique_ptr<GlRenderer> GlRenderer::create(const GlOptions& options, Error* error) {
  Error dummy;
  if (error == nullptr) error = &dummy;
  std::unique_ptr<GlContext> ctx = GlContext::create(options.context, error);
  if (!ctx) return nullptr;
  std::unique_ptr<GlRenderer> r(new GlRenderer(std::move(ctx)));
  r->pipeline_ = options.pipeline;
  GlContext::Binding bind(*r->ctx_);
  if (!bind.ok()) {
    *error = glFailure(bind.error());
    return nullptr;
  }
  Impl& m = *r->impl_;
  glGetIntegerv(GL_MAX_SHADER_STORAGE_BLOCK_SIZE, &m.objects.max_ssbo);
  GLint maxBlocks = 0;
  glGetIntegerv(GL_MAX_FRAGMENT_SHADER_STORAGE_BLOCKS, &maxBlocks);
  GLint maxVertexBlocks = 0;
  glGetIntegerv(GL_MAX_VERTEX_SHADER_STORAGE_BLOCKS, &maxVertexBlocks);
  GLint maxComputeBlocks = 0;
  glGetIntegerv(GL_MAX_COMPUTE_SHADER_STORAGE_BLOCKS, &maxComputeBlocks);
  m.max_compute_blocks = maxComputeBlocks;
  m.max_vertex_blocks = maxVertexBlocks;
  glGetIntegerv(GL_MAX_SHADER_STORAGE_BUFFER_BINDINGS, &m.max_bindings);
  if (maxComputeBlocks < 12) {
    *error = unsupported("the GL implementation offers " + std::to_string(maxComputeBlocks) +
                         " compute storage blocks; 12 are needed (the ray caster with its tile beam)");
    return nullptr;
  }
  if (maxBlocks < 11 || maxVertexBlocks < 11) {
    *error = unsupported("the GL implementation offers " + std::to_string(maxVertexBlocks) + " vertex and " +
                         std::to_string(maxBlocks) + " fragment storage blocks; 11 are needed");
    return nullptr;
  }
  using shaders::kCommon;
  struct P {
    GLuint* out;
    const char* name;
    std::vector<std::pair<GLenum, std::vector<const char*>>> stages;
  };
  const P progs[] = {
      {&m.prog_trace, "trace",
       {{GL_COMPUTE_SHADER, {kCommon, shaders::kNodeLod, shaders::kSlab, shaders::kTraceCompute}}}},
      {&m.prog_beam, "beam", {{GL_COMPUTE_SHADER, {kCommon, shaders::kNodeLod, shaders::kBeamCompute}}}},
      {&m.prog_trace_node, "trace-node",
       {{GL_COMPUTE_SHADER,
         {kCommon, shaders::kNodeLodOn, shaders::kNodeLod, shaders::kSlab, shaders::kTraceCompute}}}},
      {&m.prog_beam_node, "beam-node",
       {{GL_COMPUTE_SHADER, {kCommon, shaders::kNodeLodOn, shaders::kNodeLod, shaders::kBeamCompute}}}},
      {&m.prog_raster, "raster",
       {{GL_VERTEX_SHADER, {kCommon, shaders::kSlab, shaders::kRasterVertex}},
        {GL_FRAGMENT_SHADER, {kCommon, shaders::kSlab, shaders::kRayBox, shaders::kRasterFragment}}}},
      {&m.prog_stats, "stats", {{GL_COMPUTE_SHADER, {kCommon, shaders::kStatsCompute}}}},
      {&m.prog_reduce, "reduce", {{GL_COMPUTE_SHADER, {kCommon, shaders::kReduceCompute}}}},
      {&m.prog_scan, "scan", {{GL_COMPUTE_SHADER, {kCommon, shaders::kScanCompute}}}},
      {&m.prog_covered, "covered", {{GL_VERTEX_SHADER, {kCommon, shaders::kFullscreenVertex}},
                                    {GL_FRAGMENT_SHADER, {kCommon, shaders::kCoveredFragment}}}},
      {&m.prog_approx, "approx", {{GL_VERTEX_SHADER, {kCommon, shaders::kFullscreenVertex}},
                                  {GL_FRAGMENT_SHADER, {kCommon, shaders::kRayBox, shaders::kApproxFragment}}}},
  };
  for (const P& p : progs) {
    if (std::string e = compileProgram(p.stages, p.name, p.out); !e.empty()) {
      *error = glFailure(e);
      return nullptr;
    }
  }
  glCreateVertexArrays(1, &m.vao);
  {
    // The cube's 12 triangles over corners v = x | y << 1 | z << 2, counter-clockwise seen
    // from outside (faces -x, +x, -y, +y, -z, +z).
    static const std::uint8_t kCube[36] = {0, 4, 2, 2, 4, 6, 1, 3, 5, 5, 3, 7, 0, 1, 4, 4, 1, 5,
                                           2, 6, 3, 3, 6, 7, 0, 2, 1, 1, 2, 3, 4, 5, 6, 6, 5, 7};
    m.cube = makeBuffer(sizeof kCube, kCube);
    m.fixed_bytes += bufferBytes(sizeof kCube);
    glVertexArrayElementBuffer(m.vao, m.cube);
  }
  m.ubo = makeBuffer(sizeof(FrameUniforms), nullptr);
  m.node_ubo = makeBuffer(sizeof(NodeUniforms), nullptr);
  m.fixed_bytes += bufferBytes(sizeof(NodeUniforms));
  const std::vector<float> luts = srgbLuts();
  m.lut = makeBuffer(luts.size() * sizeof(float), luts.data());
  m.counters = makeBuffer(sizeof(Counters), nullptr);
  m.dummy = makeBuffer(16, nullptr);
  m.fixed_bytes += bufferBytes(sizeof(FrameUniforms)) + bufferBytes(luts.size() * sizeof(float)) +
                   bufferBytes(sizeof(Counters)) + bufferBytes(16);
  glCreateQueries(GL_SAMPLES_PASSED, 1, &m.query);
  if (options.gpu_timing) glCreateQueries(GL_TIME_ELAPSED, 1, &m.timer);
  glCreateFramebuffers(1, &m.empty_fbo);
  glPixelStorei(GL_PACK_ALIGNMENT, 1);
  if (std::string e = r->ctx_->takeErrors(); !e.empty()) {
    *error = glFailure("OpenGL errors while setting up the renderer: " + e);
    return nullptr;
  }
  return r;
}

std::unique_ptr<Renderer> makeGlRenderer(const GlOptions& options, Error* error) {
  return GlRenderer::create(options, error);
}

const char* GlRenderer::name() const { return pipeline_ == Pipeline::Raster ? "gl-raster" : "gl-compute"; }

const ContextInfo& GlRenderer::contextInfo() const { return ctx_->info(); }

Error GlRenderer::checkComputeShader(const std::string& source, const char* name) {
  std::lock_guard<std::mutex> lock(mutex_);
  GlContext::Binding bind(*ctx_);
  if (!bind.ok()) return glFailure(bind.error());
  GLuint prog = 0;
  std::string e = compileProgram({{GL_COMPUTE_SHADER, {source.c_str()}}}, name, &prog);
  if (prog != 0) glDeleteProgram(prog);
  ctx_->takeErrors();  // a failed compile is reported above, not as a GL error
  return Error::fromMessage(std::move(e), ErrorCode::BackendFailure);
}

Error GlRenderer::upload(const SvoObject& object) {
  if (object.empty()) return invalidArgument("no object is open");
  std::lock_guard<std::mutex> lock(mutex_);
  GlContext::Binding bind(*ctx_);
  if (!bind.ok()) return glFailure(bind.error());
  GpuObject* o = nullptr;
  // The cache's refusals are GPU limits (a level over the storage-block size, more nodes than
  // ids address); a file full validation passed cannot have inconsistent masks.
  const std::string e = impl_->objects.get(object, pipeline_ == Pipeline::Raster, &o);
  const std::string g = ctx_->takeErrors();
  if (!e.empty()) return unsupported(e);
  if (!g.empty()) return glFailure("OpenGL error during upload: " + g);
  return {};
}

void GlRenderer::evict(const SvoObject& object) {
  if (object.empty()) return;
  std::lock_guard<std::mutex> lock(mutex_);
  GlContext::Binding bind(*ctx_);
  if (!bind.ok()) return;
  impl_->objects.evict(object);
}

GpuMemory GlRenderer::memory(const SvoObject& object) const {
  if (object.empty()) return {};
  std::lock_guard<std::mutex> lock(mutex_);
  return impl_->objects.memory(object);
}

std::uint64_t GlRenderer::targetBytes() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return impl_->targetBytes();
}

GpuAllocation GlRenderer::allocated() const {
  std::lock_guard<std::mutex> lock(mutex_);
  GpuAllocation a;
  a.objects = impl_->objects.totalBytes();
  a.targets = impl_->targetBytes();
  a.fixed = impl_->fixed_bytes + impl_->seen_bytes + impl_->beam_bytes + impl_->boxes_bytes + impl_->command_bytes +
            impl_->cut.scratchBytes();
  return a;
}

DriverMemory GlRenderer::driverMemory() {
  std::lock_guard<std::mutex> lock(mutex_);
  DriverMemory d;
  GlContext::Binding bind(*ctx_);
  if (!bind.ok() || !epoxy_has_gl_extension("GL_NVX_gpu_memory_info")) return d;
  GLint kb[3] = {0, 0, 0};
  glGetIntegerv(GL_GPU_MEMORY_INFO_DEDICATED_VIDMEM_NVX, &kb[0]);
  glGetIntegerv(GL_GPU_MEMORY_INFO_TOTAL_AVAILABLE_MEMORY_NVX, &kb[1]);
  glGetIntegerv(GL_GPU_MEMORY_INFO_CURRENT_AVAILABLE_VIDMEM_NVX, &kb[2]);
  if (!ctx_->takeErrors().empty()) return d;
  d.available = true;
  d.dedicated_bytes = static_cast<std::uint64_t>(kb[0]) * 1024;
  d.total_available_bytes = static_cast<std::uint64_t>(kb[1]) * 1024;
  d.current_available_bytes = static_cast<std::uint64_t>(kb[2]) * 1024;
  return d;
}

GpuTimes GlRenderer::lastGpuTimes() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return impl_->times;
}

namespace {

// The camera's and the options' checks, as CpuRenderer makes them, and the cameras GL cannot draw.
Error validateFrame(const SvoObject& object, const Camera& camera, const RenderOptions& options) {
  if (Error e = validateCamera(camera)) return e;
  if (camera.projection != Projection::Perspective || camera.shift_x != 0.0 || camera.shift_y != 0.0 ||
      camera.jitter_x != 0.0 || camera.jitter_y != 0.0 || camera.near_depth != 0.0 ||
      camera.far_depth != std::numeric_limits<double>::infinity())
    return unsupported(
        "the GL backend draws the symmetric perspective camera only (no orthographic, off-centre, jittered or "
        "near/far-clipped camera; the CPU backend draws them)");
  return validateOptions(object, options);
}

// The view-axis depth range of the grid's corners (near clamped to >= 0).
void gridDepthRange(const Bounds& g, const CameraBasis& b, float* zmin, float* zmax) {
  *zmin = std::numeric_limits<float>::infinity();
  *zmax = -std::numeric_limits<float>::infinity();
  for (int k = 0; k < 8; ++k) {
    const glm::vec3 c((k & 1) ? g.max.x : g.min.x, (k & 2) ? g.max.y : g.min.y, (k & 4) ? g.max.z : g.min.z);
    const float z = glm::dot(c - b.eye, b.forward);
    *zmin = std::min(*zmin, z);
    *zmax = std::max(*zmax, z);
  }
}

}  // namespace

// Renders into the targets (no read-back). Returns ok or why not; fills the stats
// that the GPU counts.
Error GlRenderer::Impl::renderPass(Pipeline pipeline, const Pass& p, FrameStats* st) {
  Impl& m = *this;
  const SvoObject& object = *p.object;
  const Camera& camera = *p.camera;
  const RenderOptions& options = *p.options;
  // Node granularity: the root's split stands for the frame's (drawn level, statistics); every
  // node's own is the shader's. The compute pipeline walks the cut per ray; the raster pipeline
  // draws the box list the cut passes build (unless the root alone is drawn: one box, as at
  // object granularity).
  const bool nodeMode = options.node_lod.enabled;
  const CameraBasis basis = cameraBasis(camera);
  NodeUniforms nu{};
  NodeFrame nf{};
  if (nodeMode) fillNodeUniforms(object, options, glm::vec3(basis.eye), &nu, &nf);
  const LodSplit lod =
      nodeMode ? nf.root : splitLod(object.levelCount(), options.lambda, options.transition, options.rounding);
  const bool cutList = nodeMode && pipeline == Pipeline::Raster && lod.drawn_level > 0;
  // Voxel shape: the slab variant of the program (and the slab buffer) where the file has slabs.
  const bool slabs = drawsSlabs(object, options);
  GLuint slabProg = 0, nodeProg = 0;
  if (slabs)
    if (Error e = m.slabPrograms(pipeline, nodeMode && (pipeline == Pipeline::Compute || cutList), &slabProg)) return e;
  if (cutList && !slabs)
    if (Error e = m.nodeRasterProgram(false, &nodeProg)) return e;
  GpuObject* o = nullptr;
  if (std::string e = m.objects.get(object, pipeline == Pipeline::Raster, &o, slabs); !e.empty())
    return unsupported(e);  // a GPU limit (see upload())
  if (cutList)
    if (std::string e = NodeCut::check(*o, m.objects.max_ssbo); !e.empty()) return unsupported(e);
  if (Error e = m.ensureTargets(camera.width, camera.height)) return e;
  const Bounds grid = object.gridBounds();
  float zmin = 0.0f, zmax = 0.0f;
  gridDepthRange(grid, basis, &zmin, &zmax);

  FrameUniforms u{};
  // The CPU tracer's light vector (shading.h).
  fillObjectUniforms(&u, object, lod, options, basis, lightDirection(options.shading, basis),
                     nodeMode ? &nf.clip : nullptr);
  setClassicCamera(&u, basis.forward);
  const float codeRange = p.code_far - p.code_near;
  u.depth[0] = p.code_near;
  u.depth[1] = codeRange > 0.0f ? 1.0f / codeRange : 0.0f;
  const float testNear = std::max(zmin, 0.0f);
  const float testRange = zmax - testNear;
  u.depth[2] = testNear;
  u.depth[3] = testRange > 0.0f ? 1.0f / testRange : 0.0f;
  u.mode[2] = p.atomic ? 1u : 0u;
  // The tile beam (compute pipeline): a pass per 16 x 16 tile before the rays.
  const bool useBeam = pipeline == Pipeline::Compute && options.beam && lod.drawn_level > 0;
  u.extra[3] = useBeam ? 1u : 0u;
  if (useBeam) m.ensureBeam(camera.width, camera.height);

  // Boxes: 8 per level-L node in a transition, else the drawn level's nodes. Under node
  // granularity the distinct-box keys span every parent of every level (shaders.h nodeBoxKey).
  const std::uint64_t objectBoxes = lod.transition ? 8 * o->nodes[lod.level] : o->nodes[lod.drawn_level];
  std::uint64_t instances = objectBoxes;
  if (nodeMode) {
    instances = 0;
    for (std::uint32_t l = 0; l + 1 < o->levels; ++l) instances += 8 * o->nodes[l];
    if (options.count_voxels && (instances >= 0xFFFFFFFFull || align16((instances + 1 + 31) / 32 * 4) >
                                                                   static_cast<std::uint64_t>(m.objects.max_ssbo)))
      return unsupported("counting the distinct boxes of a node-granular frame needs one bit per box of every level (" +
                         std::to_string(instances) +
                         "), more than this GPU's storage-block limit or 32-bit keys allow; "
                         "render with count_voxels off");
    glNamedBufferSubData(m.node_ubo, 0, sizeof nu, &nu);
  }
  if (pipeline == Pipeline::Raster) {
    const float extent = glm::length(grid.extent());
    const float farClip = std::max(zmax, 0.0f) * 1.01f + 1e-3f * extent;
    float nearClip = zmin > 0.0f ? 0.5f * zmin : 1e-5f * extent;
    nearClip = std::min(nearClip, 0.5f * farClip);
    const glm::mat4 proj = glm::perspective(static_cast<float>(camera.fov_deg * 3.14159265358979323846 / 180.0),
                                            basis.aspect, nearClip, farClip);
    const glm::mat4 view = glm::lookAt(basis.eye, basis.eye + basis.forward, basis.up);
    const glm::mat4 vp = proj * view;
    std::memcpy(u.view_proj, glm::value_ptr(vp), sizeof u.view_proj);
  }
  glNamedBufferSubData(m.ubo, 0, sizeof u, &u);
  m.resetCounters();
  if (options.count_voxels) {
    m.ensureSeen(instances + 1);
    glClearNamedBufferSubData(m.seen, GL_R32UI, 0, static_cast<GLsizeiptr>(align16((instances + 1 + 31) / 32 * 4)),
                              GL_RED_INTEGER, GL_UNSIGNED_INT, nullptr);
  }
  m.bindCommon();
  o->bind(m.dummy);
  m.timerReset();
  m.timerBegin();

  if (pipeline == Pipeline::Compute) {
    if (useBeam) {
      glUseProgram(nodeMode ? m.prog_beam_node : m.prog_beam);
      glDispatchCompute(((camera.width + 15) / 16 + 7) / 8, ((camera.height + 15) / 16 + 7) / 8, 1);
      glMemoryBarrier(GL_SHADER_STORAGE_BARRIER_BIT);
    }
    glUseProgram(slabs ? slabProg : nodeMode ? m.prog_trace_node : m.prog_trace);
    m.bindImages(true);
    m.dispatchImage(camera.width, camera.height);
  } else {
    glBindFramebuffer(GL_FRAMEBUFFER, m.fbo);
    glViewport(0, 0, static_cast<GLsizei>(camera.width), static_cast<GLsizei>(camera.height));
    const GLuint bg[4] = {options.background[0], options.background[1], options.background[2], 255};
    glClearNamedFramebufferuiv(m.fbo, GL_COLOR, 0, bg);
    const float inf[4] = {std::numeric_limits<float>::infinity(), 0, 0, 0};
    glClearNamedFramebufferfv(m.fbo, GL_COLOR, 1, inf);
    const GLuint none[4] = {kDepthCodeBackground, 0, 0, 0};
    glClearNamedFramebufferuiv(m.fbo, GL_COLOR, 2, none);
    const GLuint zero[4] = {0, 0, 0, 0};
    glClearNamedFramebufferuiv(m.fbo, GL_COLOR, 3, zero);
    const float one = 1.0f;
    glClearNamedFramebufferfv(m.fbo, GL_DEPTH, 0, &one);
    glEnable(GL_DEPTH_TEST);
    glDepthFunc(GL_LESS);
    glDepthMask(GL_TRUE);
    glEnable(GL_CULL_FACE);
    glCullFace(GL_FRONT);
    glFrontFace(GL_CCW);
    glDisable(GL_BLEND);
    if (zmax > 0.0f && cutList) {
      // The frame's box list, then one indirect draw of it (no read-back in between).
      ensureBuffer(&m.boxes, &m.boxes_bytes, NodeCut::listBytes(*o));
      ensureBuffer(&m.command, &m.command_bytes, 20);
      m.cut.build(*o, m.boxes, 0, m.command, 0);
      glUseProgram(slabs ? slabProg : nodeProg);
      glBindVertexArray(m.vao);
      glBindBuffer(GL_DRAW_INDIRECT_BUFFER, m.command);
      glDrawElementsIndirect(GL_TRIANGLES, GL_UNSIGNED_BYTE, nullptr);
      glBindBuffer(GL_DRAW_INDIRECT_BUFFER, 0);
    } else if (zmax > 0.0f && objectBoxes > 0) {
      glUseProgram(slabs ? slabProg : m.prog_raster);
      glBindVertexArray(m.vao);
      glDrawElementsInstanced(GL_TRIANGLES, 36, GL_UNSIGNED_BYTE, nullptr, static_cast<GLsizei>(objectBoxes));
    }
    glDisable(GL_CULL_FACE);
    glBindFramebuffer(GL_FRAMEBUFFER, 0);
  }
  glMemoryBarrier(GL_ALL_BARRIER_BITS);
  glUseProgram(m.prog_stats);
  m.bindImages(false);
  m.dispatchImage(camera.width, camera.height);
  glMemoryBarrier(GL_ALL_BARRIER_BITS);
  m.timerEnd();
  m.times = GpuTimes{};
  m.times.pass_ms = m.timer_sum;
  const Counters c = m.readCounters();

  m.have_last = true;
  m.last_atomic = p.atomic;
  m.last_near = p.code_near;
  m.last_far = p.code_far;

  *st = FrameStats{};
  // Node granularity: the root's split (the finest any node asks for), as CpuRenderer reports it.
  st->lambda = nodeMode ? static_cast<double>(lod.level) + lod.weight : options.lambda;
  st->level = lod.level;
  st->weight = lod.weight;
  st->drawn_level = lod.drawn_level;
  st->rays = static_cast<std::uint64_t>(camera.width) * camera.height;
  // The raster pipeline: the boxes it drew (node granularity: the box list's length).
  std::uint64_t drawnBoxes = objectBoxes;
  if (cutList) {
    std::uint32_t n = 0;
    if (zmax > 0.0f) glGetNamedBufferSubData(m.command, 4, sizeof n, &n);
    drawnBoxes = n;
  }
  st->nodes_visited = pipeline == Pipeline::Compute
                          ? (static_cast<std::uint64_t>(c.visited_hi) << 32 | c.visited_lo)
                          : drawnBoxes;
  st->voxels_drawn = options.count_voxels ? c.voxels : 0;
  st->pixels_covered = c.covered;
  return {};
}

// The frame pass of render() and draw(), with the renderer locked and its context current:
// depth codes over the grid's view-depth range, no atomic minimum.
Error GlRenderer::Impl::framePass(Pipeline pipeline, const SvoObject& object, const Camera& camera,
                                  const RenderOptions& options, FrameStats* st) {
  const CameraBasis basis = cameraBasis(camera);
  float zmin = 0.0f, zmax = 0.0f;
  gridDepthRange(object.gridBounds(), basis, &zmin, &zmax);
  const float codeNear = std::max(zmin, 0.0f);
  const float codeFar = std::max(zmax, codeNear + 1e-6f);
  const Pass p{&object, &camera, &options, codeNear, codeFar, false};
  return renderPass(pipeline, p, st);
}

Error GlRenderer::draw(const SvoObject& object, const Camera& camera, const RenderOptions& options, FrameStats* stats) {
  if (options.transition == Transition::CrossFade)
    return invalidArgument("the cross-fade transition blends two read-back images: use render(), not draw()");
  const auto start = Clock::now();
  if (Error e = validateFrame(object, camera, options)) return e;
  std::lock_guard<std::mutex> lock(mutex_);
  GlContext::Binding bind(*ctx_);
  if (!bind.ok()) return glFailure(bind.error());
  FrameStats st;
  if (Error e = impl_->framePass(pipeline_, object, camera, options, &st)) {
    ctx_->takeErrors();
    return e;
  }
  glFinish();
  if (std::string e = ctx_->takeErrors(); !e.empty()) return glFailure("OpenGL error during rendering: " + e);
  st.render_ms = msSince(start);
  *stats = st;
  return {};
}

Error GlRenderer::render(const SvoObject& object, const Camera& camera, const RenderOptions& options, Frame* frame) {
  if (options.transition == Transition::CrossFade) return renderCrossFade(*this, object, camera, options, frame);
  const auto start = Clock::now();
  if (Error e = validateFrame(object, camera, options)) return e;
  std::lock_guard<std::mutex> lock(mutex_);
  GlContext::Binding bind(*ctx_);
  if (!bind.ok()) return glFailure(bind.error());
  Impl& m = *impl_;
  FrameStats st;
  if (Error e = impl_->framePass(pipeline_, object, camera, options, &st)) {
    ctx_->takeErrors();
    return e;
  }
  const std::uint32_t W = camera.width, H = camera.height;
  const std::size_t n = static_cast<std::size_t>(W) * H;
  frame->width = W;
  frame->height = H;
  std::vector<std::uint8_t> rgba(4 * n);
  glGetTextureImage(m.tex_color, 0, GL_RGBA_INTEGER, GL_UNSIGNED_BYTE, static_cast<GLsizei>(rgba.size()), rgba.data());
  std::vector<std::uint32_t> rg(2 * n);
  glGetTextureImage(m.tex_depthid, 0, GL_RG_INTEGER, GL_UNSIGNED_INT, static_cast<GLsizei>(rg.size() * 4), rg.data());
  std::vector<float> depth;
  if (options.want_depth) {
    depth.resize(n);
    glGetTextureImage(m.tex_depth, 0, GL_RED, GL_FLOAT, static_cast<GLsizei>(n * 4), depth.data());
  }
  if (std::string e = ctx_->takeErrors(); !e.empty()) return glFailure("OpenGL error during rendering: " + e);
  frame->color.resize(3 * n);
  frame->coverage.resize(n);
  if (options.want_depth) frame->depth.resize(n);
  else frame->depth.clear();
  if (options.want_ids) frame->ids.resize(n);
  else frame->ids.clear();
  for (std::uint32_t y = 0; y < H; ++y) {
    const std::size_t row = static_cast<std::size_t>(H - 1 - y) * W;  // texel rows are bottom first
    for (std::uint32_t x = 0; x < W; ++x) {
      const std::size_t t = row + x, q = static_cast<std::size_t>(y) * W + x;
      for (std::size_t ch = 0; ch < 3; ++ch) frame->color[3 * q + ch] = rgba[4 * t + ch];
      const std::uint32_t id = rg[2 * t + 1];
      frame->coverage[q] = id != 0 ? 1 : 0;
      if (options.want_ids) frame->ids[q] = id;
      if (options.want_depth) frame->depth[q] = depth[t];
    }
  }
  st.render_ms = msSince(start);
  frame->stats = st;
  return {};
}

Error GlRenderer::measurePattern(const SvoObject& object, const Camera& camera, const RenderOptions& options,
                                 float near_depth, float far_depth, MinDepthMethod method,
                                 std::uint64_t reduction_stop_pixels, PatternMeasure* out) {
  if (Error e = validateFrame(object, camera, options)) return e;
  if (!(std::isfinite(near_depth) && std::isfinite(far_depth) && far_depth > near_depth))
    return invalidArgument("depth range must be finite with near < far");
  {
    std::lock_guard<std::mutex> lock(mutex_);
    GlContext::Binding bind(*ctx_);
    if (!bind.ok()) return glFailure(bind.error());
    RenderOptions o = options;
    o.count_voxels = false;
    Pass p{&object, &camera, &o, near_depth, far_depth, method == MinDepthMethod::Atomic};
    FrameStats st;
    if (Error e = impl_->renderPass(pipeline_, p, &st)) {
      ctx_->takeErrors();
      return e;
    }
    if (std::string e = ctx_->takeErrors(); !e.empty())
      return glFailure("OpenGL error during the depth-and-id pass: " + e);
  }
  return measureLastFrame(method, reduction_stop_pixels, out);
}

Error GlRenderer::measureLastFrame(MinDepthMethod method, std::uint64_t reduction_stop_pixels, PatternMeasure* out) {
  std::lock_guard<std::mutex> lock(mutex_);
  GlContext::Binding bind(*ctx_);
  if (!bind.ok()) return glFailure(bind.error());
  Impl& m = *impl_;
  if (!m.have_last) return invalidArgument("no frame has been rendered yet");
  const auto start = Clock::now();
  *out = PatternMeasure{};
  out->near_depth = m.last_near;
  out->far_depth = m.last_far;
  // The passes read the target size from the uniform block, which an approximate-node query
  // may have overwritten since: restore it.
  const std::uint32_t size[4] = {m.tw, m.th, 0, 0};
  glNamedBufferSubData(m.ubo, offsetof(FrameUniforms, size), sizeof size, size);
  m.bindCommon();
  m.timerReset();
  if (method == MinDepthMethod::Reduction) {
    out->min = m.reduce(reduction_stop_pixels, &out->reduction_passes);
  } else {
    // The atomic minimum recorded during rendering is still in the counter buffer unless a
    // later pass reset it; without one, take it in a pass over the target.
    const bool recorded = m.last_atomic;
    if (!recorded) m.resetCounters();
    out->min = m.atomicResolve(!recorded);
    m.last_atomic = false;  // cMinId now holds the result; a repeat must redo the minimum
    m.resetCounters();
  }
  if (out->min.found) out->fill_pixels = m.countId(out->min.id, out->min.id);
  out->object_pixels = m.coveredByQuery();
  out->wall_ms = msSince(start);
  out->timer_ms = m.timer_sum;
  m.times.eval_ms = m.timer_sum;
  if (std::string e = ctx_->takeErrors(); !e.empty()) return glFailure("OpenGL error during the measurement: " + e);
  return {};
}

Error GlRenderer::countLastFrameIds(std::uint32_t first_id, std::uint32_t last_id, std::uint64_t* pixels) {
  *pixels = 0;
  std::lock_guard<std::mutex> lock(mutex_);
  GlContext::Binding bind(*ctx_);
  if (!bind.ok()) return glFailure(bind.error());
  Impl& m = *impl_;
  if (!m.have_last) return invalidArgument("no frame has been rendered yet");
  const std::uint32_t size[4] = {m.tw, m.th, 0, 0};
  glNamedBufferSubData(m.ubo, offsetof(FrameUniforms, size), sizeof size, size);
  m.bindCommon();
  m.timerReset();
  *pixels = m.countId(first_id, last_id);
  m.times.eval_ms = m.timer_sum;
  if (std::string e = ctx_->takeErrors(); !e.empty()) return glFailure("OpenGL error counting ids: " + e);
  return {};
}

Error GlFillSource::nearest(const Camera& camera, std::uint32_t level, float near_depth, float far_depth,
                            bool reduction, std::uint64_t reduction_stop_pixels, FillSample* out) {
  *out = FillSample{};
  RenderOptions o;
  o.lambda = level;
  o.transition = Transition::Discrete;
  o.rounding = Rounding::Floor;
  PatternMeasure pm;
  if (Error e = renderer_->measurePattern(*object_, camera, o, near_depth, far_depth,
                                          reduction ? MinDepthMethod::Reduction : MinDepthMethod::Atomic,
                                          reduction_stop_pixels, &pm))
    return e;
  out->found = pm.min.found;
  out->id = pm.min.id;
  out->reduction_passes = pm.reduction_passes;
  return {};
}

Error GlFillSource::countIds(std::uint32_t first_id, std::uint32_t last_id, std::uint64_t* pixels) {
  return renderer_->countLastFrameIds(first_id, last_id, pixels);
}

Error GlRenderer::readDepthIds(DepthIdImage* out) {
  std::lock_guard<std::mutex> lock(mutex_);
  GlContext::Binding bind(*ctx_);
  if (!bind.ok()) return glFailure(bind.error());
  Impl& m = *impl_;
  if (!m.have_last) return invalidArgument("no frame has been rendered yet");
  const std::size_t n = static_cast<std::size_t>(m.tw) * m.th;
  std::vector<std::uint32_t> rg(2 * n);
  glGetTextureImage(m.tex_depthid, 0, GL_RG_INTEGER, GL_UNSIGNED_INT, static_cast<GLsizei>(rg.size() * 4), rg.data());
  out->width = m.tw;
  out->height = m.th;
  out->near_depth = m.last_near;
  out->far_depth = m.last_far;
  out->rg.resize(2 * n);
  for (std::uint32_t y = 0; y < m.th; ++y)
    std::memcpy(&out->rg[2 * static_cast<std::size_t>(y) * m.tw], &rg[2 * static_cast<std::size_t>(m.th - 1 - y) * m.tw],
                2 * m.tw * sizeof(std::uint32_t));
  if (std::string e = ctx_->takeErrors(); !e.empty()) return glFailure("OpenGL error reading the target: " + e);
  return {};
}

Error GlRenderer::approximatePatternPixels(const Camera& camera, const glm::vec3& center, float cell,
                                           std::uint64_t max_viewport_pixels, std::uint64_t* pixels, bool* ok) {
  *pixels = 0;
  *ok = false;
  if (Error e = validateCamera(camera)) return e;
  if (!(cell > 0.0f) || !std::isfinite(cell) || !std::isfinite(center.x) || !std::isfinite(center.y) ||
      !std::isfinite(center.z))
    return invalidArgument("approximate pattern node needs a finite centre and a positive cell size");
  const CameraBasis b = cameraBasis(camera);
  const glm::vec3 lo = center - glm::vec3(0.5f * cell), hi = center + glm::vec3(0.5f * cell);
  // Pixel rectangle of the projected corners (pixel centres at x + 0.5), one pixel of margin.
  double x0 = std::numeric_limits<double>::infinity(), x1 = -x0, y0 = x0, y1 = -x0;
  for (int k = 0; k < 8; ++k) {
    const glm::vec3 c((k & 1) ? hi.x : lo.x, (k & 2) ? hi.y : lo.y, (k & 4) ? hi.z : lo.z);
    const glm::vec3 v = c - b.eye;
    const double z = glm::dot(v, b.forward);
    if (!(z > 0.0)) return {};  // crosses the eye plane: degenerate, *ok stays false
    const double sx = glm::dot(v, b.right) / (z * b.tan_half_fov_y * b.aspect);
    const double sy = glm::dot(v, b.up) / (z * b.tan_half_fov_y);
    const double px = (sx + 1.0) * 0.5 * camera.width;
    const double py = (1.0 - sy) * 0.5 * camera.height;
    x0 = std::min(x0, px);
    x1 = std::max(x1, px);
    y0 = std::min(y0, py);
    y1 = std::max(y1, py);
  }
  const double ix0 = std::floor(x0) - 1, ix1 = std::ceil(x1) + 1, iy0 = std::floor(y0) - 1, iy1 = std::ceil(y1) + 1;
  const double rw = ix1 - ix0, rh = iy1 - iy0;
  std::lock_guard<std::mutex> lock(mutex_);
  GlContext::Binding bind(*ctx_);
  if (!bind.ok()) return glFailure(bind.error());
  Impl& m = *impl_;
  GLint maxW = 0, maxH = 0;
  glGetIntegerv(GL_MAX_FRAMEBUFFER_WIDTH, &maxW);
  glGetIntegerv(GL_MAX_FRAMEBUFFER_HEIGHT, &maxH);
  if (rw * rh > static_cast<double>(max_viewport_pixels) || rw > maxW || rh > maxH || std::fabs(ix0) > 1e9 ||
      std::fabs(iy0) > 1e9)
    return unsupported("approximate pattern node projects to " + std::to_string(static_cast<long long>(rw)) + "x" +
                       std::to_string(static_cast<long long>(rh)) + " pixels, over the viewport limit");
  FrameUniforms u{};
  set3(u.eye, b.eye);
  set3(u.forward, b.forward);
  set3(u.right, b.right);
  set3(u.up, b.up);
  u.cam[0] = b.tan_half_fov_y;
  u.cam[1] = b.aspect;
  u.size[0] = camera.width;
  u.size[1] = camera.height;
  u.rect[0] = static_cast<std::int32_t>(ix0);
  u.rect[1] = static_cast<std::int32_t>(iy0);
  u.rect[2] = static_cast<std::int32_t>(rw);
  u.rect[3] = static_cast<std::int32_t>(rh);
  set3(u.box_min, lo);
  set3(u.box_max, hi);
  setClassicCamera(&u, b.forward);
  glNamedBufferSubData(m.ubo, 0, sizeof u, &u);
  glBindBufferBase(GL_UNIFORM_BUFFER, 0, m.ubo);
  glBindFramebuffer(GL_FRAMEBUFFER, m.empty_fbo);
  glNamedFramebufferParameteri(m.empty_fbo, GL_FRAMEBUFFER_DEFAULT_WIDTH, static_cast<GLint>(rw));
  glNamedFramebufferParameteri(m.empty_fbo, GL_FRAMEBUFFER_DEFAULT_HEIGHT, static_cast<GLint>(rh));
  glViewport(0, 0, static_cast<GLsizei>(rw), static_cast<GLsizei>(rh));
  glDisable(GL_DEPTH_TEST);
  glUseProgram(m.prog_approx);
  glBindVertexArray(m.vao);
  m.timerReset();
  m.timerBegin();
  glBeginQuery(GL_SAMPLES_PASSED, m.query);
  glDrawArrays(GL_TRIANGLES, 0, 3);
  glEndQuery(GL_SAMPLES_PASSED);
  m.timerEnd();
  m.times = GpuTimes{};
  m.times.eval_ms = m.timer_sum;
  GLuint64 samples = 0;
  glGetQueryObjectui64v(m.query, GL_QUERY_RESULT, &samples);
  glBindFramebuffer(GL_FRAMEBUFFER, 0);
  if (std::string e = ctx_->takeErrors(); !e.empty())
    return glFailure("OpenGL error in the approximate pattern node: " + e);
  *pixels = samples;
  *ok = true;
  return {};
}

}  // namespace svo::runtime::gl
