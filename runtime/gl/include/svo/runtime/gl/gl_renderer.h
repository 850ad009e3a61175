// svo/runtime/gl/gl_renderer.h
// Brief (API): the OpenGL 4.5 backend behind the Renderer interface, with two pipelines that draw
// the same images as the CPU ray tracer (renderer.h's transitions, box geometry, shading, ids
// and depth), and the paper's GPU measurements for LOD evaluation (section 5.2 and 5.1).
//
// Pipelines (docs/GL.md):
//  - Compute: one compute-shader invocation per pixel runs the CPU tracer's parametric
//    front-to-back octree traversal over the uploaded level buffers, down to the drawn level.
//  - Raster: the drawn level's boxes as instanced cubes (for a transition, 8 instances per
//    level-L node: its real children and its redundant slots); the vertex shader places each
//    box (redundant boxes shrunk toward their fade direction: the mask rule's index, or the
//    stored nibble of a 1.0/1.1 file, into the direction table) and interpolates its attributes; the fragment shader intersects the
//    pixel's ray with the exact box (a ray-box impostor: coverage and depth are the CPU's
//    ray rule, not the rasterizer's edge rule) and writes depth through gl_FragDepth. Under
//    node granularity the boxes are a list that compute passes build per frame for the node
//    cut, drawn by one indirect draw.
//
// Upload. An object's level sections (masks, ranks, colours, normals, the fade nibbles of a
// 1.0/1.1 file (a 1.2 file has none: the shaders derive them from the masks), the direction
// table) are copied to GPU buffers byte for byte on first use and kept until
// evict() or destruction; the raster pipeline adds a per-node coordinate buffer (4 bytes per
// node for levels up to 1024^3, 8 beyond) built on first raster use. memory() reports the bytes.
// Objects are recognised by their data pointer, size and header checksum, so a destroyed
// object whose address is reused by different content is uploaded again.
//
// Render targets (resized to the camera): RGBA8UI colour, R32F depth, RG32UI depth-and-id
// (R = depthCode(t), G = node id; background R = kDepthCodeBackground, G = 0: the layout of
// lod.h's DepthIdBuffer) and R32UI box key (for the distinct-voxel count).
//
// Threads. Calls are serialised by a mutex; the context is made current on the calling thread
// for the call and released afterwards, so any thread may call (one at a time).
#pragma once

#include "svo/runtime/gl/context.h"
#include "svo/runtime/lod.h"
#include "svo/runtime/renderer.h"

#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <vector>

namespace svo::runtime::gl {

enum class Pipeline { Raster, Compute };
const char* pipelineName(Pipeline p);                    // "raster", "compute"
bool parsePipeline(std::string_view s, Pipeline* out);  // false on anything else

// R channel of the depth-and-id target: linear depth t (world units) mapped from
// [near, far] onto 0 .. kDepthCodeMax, clamped; the same float operations as the shaders
// ((t - near) * inv_range, clamp to [0,1], times kDepthCodeScale). inv_range = 1 / (far - near).
inline constexpr float kDepthCodeScale = 4294967040.0f;  // largest float below 2^32
inline constexpr std::uint32_t kDepthCodeMax = 4294967040u;
inline constexpr std::uint32_t kDepthCodeBackground = 0xFFFFFFFFu;
inline std::uint32_t depthCode(float t, float near_depth, float inv_range) {
  float u = (t - near_depth) * inv_range;
  u = u < 0.0f ? 0.0f : (u > 1.0f ? 1.0f : u);
  return static_cast<std::uint32_t>(u * kDepthCodeScale);
}

// GPU bytes held for one uploaded object.
struct GpuMemory {
  std::uint64_t structure = 0;   // masks + ranks + level table
  std::uint64_t attributes = 0;  // colours + normals
  std::uint64_t directions = 0;  // fade nibbles (1.0/1.1 files; 16 bytes for 1.2) + direction table
  std::uint64_t coordinates = 0; // raster pipeline's per-node coordinates (0 until used)
  std::uint64_t shape = 0;       // the slab bytes and their decode head (0 until drawn with slabs)
  std::uint64_t total() const { return structure + attributes + directions + coordinates + shape; }
};

// Every GPU byte the renderer has allocated (buffers, textures, renderbuffers), by owner, as
// requested from GL (the sizes passed to glNamedBufferStorage / glTextureStorage2D /
// glNamedRenderbufferStorage). Driver overheads (alignment, shader binaries) are not included.
struct GpuAllocation {
  std::uint64_t objects = 0;  // every uploaded object's buffers (sum of memory(object).total())
  std::uint64_t targets = 0;  // render targets and the reduction chain (targetBytes())
  std::uint64_t fixed = 0;    // the renderer's own buffers: uniforms, sRGB tables, counters,
                              // cube indices, the distinct-box bitset (grows with the instances)
  std::uint64_t total() const { return objects + targets + fixed; }
};

// The driver's own view of GPU memory (GL_NVX_gpu_memory_info, NVIDIA); available = false
// elsewhere (Mesa offers no such query).
struct DriverMemory {
  bool available = false;
  std::uint64_t dedicated_bytes = 0;          // GL_GPU_MEMORY_INFO_DEDICATED_VIDMEM_NVX
  std::uint64_t total_available_bytes = 0;    // GL_GPU_MEMORY_INFO_TOTAL_AVAILABLE_MEMORY_NVX
  std::uint64_t current_available_bytes = 0;  // GL_GPU_MEMORY_INFO_CURRENT_AVAILABLE_VIDMEM_NVX
};

// GPU time of the last call's passes by GL timer queries (GL_TIME_ELAPSED), milliseconds;
// -1 when GlOptions::gpu_timing is off or the call ran no such passes. Each pass is timed
// between the read-backs that separate them, so CPU round trips are not included.
struct GpuTimes {
  double pass_ms = -1.0;  // the rendering pass: trace or raster, plus the statistics pass
                          // (render(), draw(), the depth-and-id pass of measurePattern())
  double eval_ms = -1.0;  // the measurement passes (measurePattern(), measureLastFrame(),
                          // approximatePatternPixels())
};

// How the minimum of the depth-and-id target is found (the paper's two ways).
enum class MinDepthMethod {
  Reduction,  // compute passes keeping the minimum (R, G) of each 2x2 block, finished on the CPU
  Atomic,     // atomicMin of R into a storage buffer during rendering, then the smallest id
              // among the pixels at that depth (one compute pass)
};

// The pixel of minimum (R, G), lexicographic: nearest depth code, ties to the smaller id.
struct MinDepth {
  bool found = false;  // false when every pixel is background
  std::uint32_t depth = kDepthCodeBackground;
  std::uint32_t id = 0;
};

// The depth-and-id target read back: rg[2p] = R, rg[2p+1] = G, rows top first.
struct DepthIdImage {
  std::uint32_t width = 0, height = 0;
  float near_depth = 0.0f, far_depth = 1.0f;
  std::vector<std::uint32_t> rg;
};

// One accurate-pattern-node measurement on the GPU (paper 5.2).
struct PatternMeasure {
  MinDepth min;                      // the nearest pixel's (R, G); found = false: no node seen
  std::uint64_t fill_pixels = 0;     // pixels whose id is min.id (compute pass, atomic counter)
  std::uint64_t object_pixels = 0;   // covered pixels, by occlusion query (GL_SAMPLES_PASSED)
  std::uint32_t reduction_passes = 0;  // 2x2 passes run (Reduction)
  float near_depth = 0.0f, far_depth = 1.0f;  // the depth-code range used
  double wall_ms = 0.0;              // wall time of the evaluation passes (not the render),
                                     // read-backs included
  double timer_ms = -1.0;            // their GPU time (GpuTimes::eval_ms; -1 without gpu_timing)
};

struct GlOptions {
  Pipeline pipeline = Pipeline::Compute;
  ContextOptions context;
  // Time the passes with GL timer queries (lastGpuTimes()). Off by default: reading a query
  // result waits for the GPU.
  bool gpu_timing = false;
};

class GlRenderer final : public Renderer {
 public:
  // Creates the context, compiles every program and checks the limits. Null with *error set
  // when anything fails: Unsupported when no context can be created (no GL 4.5, no EGL device),
  // BackendFailure for a compile or link error (with its log).
  static std::unique_ptr<GlRenderer> create(const GlOptions& options, Error* error);
  ~GlRenderer() override;
  GlRenderer(const GlRenderer&) = delete;
  GlRenderer& operator=(const GlRenderer&) = delete;

  const char* name() const override;  // "gl-compute" or "gl-raster"
  Pipeline pipeline() const { return pipeline_; }
  void setPipeline(Pipeline p) { pipeline_ = p; }  // not while another thread is in a call
  const ContextInfo& contextInfo() const;

  // Renders like CpuRenderer: same Frame contents and statistics, except
  // FrameStats::nodes_visited, which for the raster pipeline counts the boxes submitted
  // (instances) instead of cells a ray tested. render_ms includes the read-back.
  // RenderOptions::node_lod (node granularity) is drawn by both pipelines with the CPU
  // renderer's rule: the compute pipeline per ray, the raster pipeline from the node cut's box
  // list built on the GPU each frame (nodes_visited: the list's boxes; docs/GL.md "Node
  // granularity"), in draw() and measurePattern() too.
  Error render(const SvoObject& object, const Camera& camera, const RenderOptions& options, Frame* frame) override;

  // Renders into the GPU targets like render() but reads no image back: the statistics are
  // filled (voxels_drawn, pixels_covered, ...), render_ms is the wall time up to glFinish.
  // The target then serves measureLastFrame() and readDepthIds(). Transition::CrossFade is
  // refused (it blends two read-back images; render() composes it).
  Error draw(const SvoObject& object, const Camera& camera, const RenderOptions& options, FrameStats* stats);

  // Uploads now (render does it on first use). Returns ok or why not (Unsupported: a level
  // larger than the GPU's storage-block limit; InvalidFile: inconsistent masks).
  Error upload(const SvoObject& object);
  // Frees the object's GPU buffers (no-op when not uploaded).
  void evict(const SvoObject& object);
  // Bytes held for the object (zero when not uploaded).
  GpuMemory memory(const SvoObject& object) const;
  // Render-target bytes at the current size.
  std::uint64_t targetBytes() const;
  // Everything this renderer holds on the GPU now.
  GpuAllocation allocated() const;
  // GL_NVX_gpu_memory_info where the driver offers it (available = false otherwise).
  DriverMemory driverMemory();
  // GPU times of the last render(), draw(), measurement or approximate-node call.
  GpuTimes lastGpuTimes() const;

  // Compiles and links a compute shader (complete GLSL source) on this renderer's context and
  // deletes it again: ok on success, else BackendFailure with "shader compile error in program
  // 'NAME': LOG" or the link log. The renderer's own programs are checked the same way by create().
  Error checkComputeShader(const std::string& source, const char* name);

  // ---- Paper 5.2: the accurate pattern node on the GPU ----
  // Renders the depth-and-id pass of `options` (the LOD controller passes the current level
  // with Transition::Discrete) without reading images back, then measures it. The depth code
  // range is [near_depth, far_depth] (lod.h's LodController::boundsDepthRange gives the
  // bounds' range). With Atomic the minimum is taken during rendering; with Reduction, 2x2
  // passes run until at most `reduction_stop_pixels` remain (3600: 1280x720 -> 80x45, the
  // paper's 4 passes), then the CPU scans the rest.
  Error measurePattern(const SvoObject& object, const Camera& camera, const RenderOptions& options, float near_depth,
                       float far_depth, MinDepthMethod method, std::uint64_t reduction_stop_pixels,
                       PatternMeasure* out);
  // The same measurement on the target the previous render() or measurePattern() left (the
  // paper's reuse of the previous frame). The atomic minimum is only available when that
  // render recorded it (measurePattern with Atomic); otherwise Atomic falls back to an atomic
  // pass over the stored target. Fails when nothing was rendered yet.
  Error measureLastFrame(MinDepthMethod method, std::uint64_t reduction_stop_pixels, PatternMeasure* out);
  // Pixels of the last target whose id lies in [first_id, last_id] (one compute pass, an
  // atomic counter): a node's pixels, or a parent region's (its children's ids are
  // consecutive). Fails when nothing was rendered yet.
  Error countLastFrameIds(std::uint32_t first_id, std::uint32_t last_id, std::uint64_t* pixels);
  // Reads the last target back (for a CPU finish such as lod.h's estimators).
  Error readDepthIds(DepthIdImage* out);

  // ---- Paper 5.1: the approximate pattern node ----
  // Renders one box of cell size `cell` (world units) centred on `center` into a viewport as
  // large as its projection on the camera's pixel grid (not clipped to the image; one pixel of
  // margin) and counts the pixel centres whose primary ray hits it with an occlusion query
  // (GL_SAMPLES_PASSED). *ok = false (and *pixels = 0, no error) when the box crosses the eye
  // plane; an error when the viewport would exceed `max_viewport_pixels` or the GPU's
  // framebuffer limits.
  Error approximatePatternPixels(const Camera& camera, const glm::vec3& center, float cell,
                                 std::uint64_t max_viewport_pixels, std::uint64_t* pixels, bool* ok);

 private:
  struct Impl;
  explicit GlRenderer(std::unique_ptr<GlContext> ctx);
  std::unique_ptr<GlContext> ctx_;
  std::unique_ptr<Impl> impl_;
  Pipeline pipeline_ = Pipeline::Compute;
  mutable std::mutex mutex_;
};

// lod.h's FillSource on a GlRenderer: the LodController's fill-accurate measurement on the GPU
// (measurePattern's depth-and-id pass and minimum, countLastFrameIds for the node or parent
// region) with nothing read back but a few counters. Both references must outlive it.
class GlFillSource final : public FillSource {
 public:
  GlFillSource(GlRenderer& renderer, const SvoObject& object) : renderer_(&renderer), object_(&object) {}
  Error nearest(const Camera& camera, std::uint32_t level, float near_depth, float far_depth, bool reduction,
                std::uint64_t reduction_stop_pixels, FillSample* out) override;
  Error countIds(std::uint32_t first_id, std::uint32_t last_id, std::uint64_t* pixels) override;

 private:
  GlRenderer* renderer_;
  const SvoObject* object_;
};

// Convenience: a renderer or null, with the reason in *error.
std::unique_ptr<Renderer> makeGlRenderer(const GlOptions& options, Error* error);

}  // namespace svo::runtime::gl
