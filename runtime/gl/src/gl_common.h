// Internal pieces shared by the headless GlRenderer and the GlSceneRenderer (which draws with
// the application's current context): the uniform block's C++ mirror, program compilation,
// buffer creation, the per-object GPU buffers and their cache, and the per-object uniforms.
// Every function here needs a current GL 4.5 context.
#pragma once

#include "svo/runtime/gl/gl_renderer.h"
#include "svo/runtime/object.h"
#include "svo/runtime/renderer.h"

#include <epoxy/gl.h>
#include <glm/vec3.hpp>

#include <cstdint>
#include <map>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

namespace svo::runtime::gl {

namespace detail {

// Storage-buffer bindings (shaders.h).
enum BufferBinding : GLuint {
  kBindMasks = 0, kBindRanks, kBindColors, kBindNormals, kBindFade, kBindLevels, kBindLut,
  kBindDirs, kBindCoords, kBindCounters, kBindSeen, kBindBeam, kBindSlabs,
  // Node granularity in the raster pipeline (shaders.h kNodeCutCompute): the box list the
  // vertex stage reads, and the cut passes' scratch and draw command.
  kBindBoxes, kBindCutState, kBindCutGroups, kBindCutCommand
};
inline constexpr GLuint kBindingCount = kBindCutCommand + 1;
// Storage blocks the slab variants need (shaders.h kSlab: binding 12 besides the others): the
// compute ray caster with its tile beam, and the raster vertex stage.
inline constexpr GLint kSlabComputeBlocks = 13, kSlabVertexBlocks = 12;

// The scene raster program with ids (shaders.h kSceneIdsDefine) writes colour attachment 0 and
// these four more: 1 R32UI user id, 2 R32UI node id, 3 RG32UI (instance handle + 1, box key),
// 4 R32F view depth t.
inline constexpr GLint kSceneIdOutputs = 4;

// std140 mirror of shaders::kCommon's FrameU.
struct FrameUniforms {
  float eye[4], forward[4], right[4], up[4], light[4], grid_min[4], grid_max[4];
  float cam[4], depth[4], shade[4];
  std::uint32_t size[4], mode[4], extra[4];
  std::int32_t rect[4];
  float box_min[4], box_max[4];
  float clip_min[4], clip_max[4];
  float pix_rect[4];
  float view_proj[16];
  // The general camera and the scene renderer (defaults: the classic camera of GlRenderer).
  float depth_row[4];   // xyz: covector of the view depth t = dot(xyz, p - eye); w: its length
  float proj[4];        // shift_x, shift_y (view-plane units), jitter_x, jitter_y (pixels)
  float range[4];       // near, far (rays hit t in [near, far]), window-depth scale, offset
  float win[4];         // proj_zz, proj_zw, rows-down flag (clip origin upper left), unused
  std::uint32_t flags[4];  // orthographic, world normals (normal_mat), viewport x, viewport y
  float normal_mat[16];    // world normal = normalize(mat3(normal_mat) * object normal)
};
static_assert(sizeof(FrameUniforms) == 16 * 19 + 64 + 16 * 5 + 64, "std140 layout of FrameU");
// The fields GlRenderer's classic camera needs beyond the original block (no shift, jitter or
// near plane; rays to infinity; object normals).
void setClassicCamera(FrameUniforms* u, const glm::vec3& forward);

struct LevelInfoGpu {
  std::uint32_t mask_off, rank_off, color_off, normal_off, fade_off, coord_off, node_count, redundant_count;
  std::uint32_t id_base;  // format::NodeIds::base: the id of the level's node 0
};
// fade_off of a level without stored fade indices (format 1.2): the shaders' fadeIndexAt uses
// the mask rule (shaders.h kFadeFromMasks), and no fade byte of the level is uploaded.
inline constexpr std::uint32_t kFadeOffFromMasks = 0xFFFFFFFFu;
static_assert(sizeof(LevelInfoGpu) == 36, "std430 layout of LevelInfo");

void set3(float* dst, const glm::vec3& v, float w = 0.0f);
std::uint64_t align16(std::uint64_t v);

// The sRGB tables of cpu_renderer.cpp, built by the same float expressions.
std::vector<float> srgbLuts();

// Compiles and links the stages (each a list of source strings) into *out. Empty on success,
// else "shader compile error in program 'NAME': LOG" or the link log.
std::string compileProgram(const std::vector<std::pair<GLenum, std::vector<const char*>>>& stages,
                           const char* name, GLuint* out);

// Bytes a makeBuffer(bytes, ...) call allocates.
std::uint64_t bufferBytes(std::uint64_t bytes);
// An immutable-storage buffer (dynamic storage bit set) of at least 16 bytes, by DSA: no
// binding point is changed.
GLuint makeBuffer(std::uint64_t bytes, const void* data, GLbitfield flags = 0);

// One object's level sections on the GPU (docs/GL.md "Upload and GPU memory").
struct GpuObject {
  const std::uint8_t* data = nullptr;
  std::size_t size = 0;
  std::uint64_t checksum = 0;
  std::uint32_t levels = 0;
  std::vector<std::uint64_t> nodes;  // per level
  std::vector<LevelInfoGpu> info;
  GLuint masks = 0, ranks = 0, colors = 0, normals = 0, fade = 0, level_table = 0, dirs = 0, coords = 0;
  GLuint slabs = 0;  // the slab buffer (shaders.h kSlab), built on the first draw with slabs
  GpuMemory mem;
  void destroy();
  // Binds the object's buffers to their storage-buffer points (coords and slabs: `fallback`
  // until built).
  void bind(GLuint fallback) const;
};

// Uploaded objects, recognised by data pointer, size and header checksum (a destroyed object
// whose address is reused by different content is uploaded again).
class ObjectCache {
 public:
  GLint max_ssbo = 0;  // GL_MAX_SHADER_STORAGE_BLOCK_SIZE
  // The object's buffers, uploaded on first use; with `coordinates`, also the raster
  // pipeline's node coordinates; with `slabs`, also the slab buffer (the object must have
  // slabs: SvoObject::hasSlabs). Empty or why not (a GPU limit, inconsistent masks).
  std::string get(const SvoObject& object, bool coordinates, GpuObject** out, bool slabs = false);
  const GpuObject* find(const SvoObject& object) const;
  void evict(const SvoObject& object);
  void destroyAll();
  std::uint64_t totalBytes() const;
  GpuMemory memory(const SvoObject& object) const;

 private:
  using Key = std::tuple<const std::uint8_t*, std::size_t, std::uint64_t>;
  static Key keyOf(const SvoObject& object);
  std::string upload(const SvoObject& object, GpuObject** out);
  std::string buildCoordinates(const SvoObject& object, GpuObject* o);
  std::string buildSlabs(const SvoObject& object, GpuObject* o);
  std::map<Key, GpuObject> objects_;
};

// The uniforms of one object drawn at `lod` with `options`, seen by `basis` (the object-space
// basis for a scene instance) with the light vector `light`: eye, basis vectors, light, grid,
// clip box and its pixel rectangle, weights, shading, sizes, modes, background, flags. The
// depth fields, the view-projection and the general-camera fields are the caller's. `clip`:
// the ray clip box, null for clipBox(object, lod) (node granularity passes its own).
// Whether `object` is drawn with its slabs under `options` (renderer.h VoxelShape: Auto and the
// file has them).
bool drawsSlabs(const SvoObject& object, const RenderOptions& options);

void fillObjectUniforms(FrameUniforms* u, const SvoObject& object, const LodSplit& lod, const RenderOptions& options,
                        const CameraBasis& basis, const glm::vec3& light, const Bounds* clip = nullptr);

// std140 mirror of shaders::kNodeLod's NodeU (node granularity).
struct NodeUniforms {
  std::uint32_t node[4];  // form, always bits, level count, transition
  std::uint32_t opt[4];   // shrink linear, rounding nearest
  float eye[4];           // eye - grid minimum
  float fn[4];            // floor(a), a - floor(a), b
  float cell[format::kMaxLevels][4];  // cell edges, near2
};
static_assert(sizeof(NodeUniforms) == 64 + 16 * format::kMaxLevels, "std140 layout of NodeU");
static_assert(format::kMaxLevels <= 32, "always[] is one bit per level");

// What node granularity needs besides the uniforms: the root's split (drawn level, stats) and
// the clip box.
struct NodeFrame {
  LodSplit root;
  Bounds clip;
};

// The CPU tracers' node-LOD setup (cpu_trace.h initNodeLod, so the thresholds are the same bit
// for bit) for `object` drawn with `options` (node_lod enabled) from `eye` in the object's
// space, into the shader's uniforms; also the root's split and the clip box initNodeLod sets.
void fillNodeUniforms(const SvoObject& object, const RenderOptions& options, const glm::vec3& eye, NodeUniforms* u,
                      NodeFrame* f);

// Node granularity in the raster pipeline (shaders.h kNodeCutCompute, docs/GL.md "Node
// granularity"): the program that builds a frame's box list for a node cut on the GPU, and its
// scratch buffers. The caller owns the list and the draw command.
class NodeCut {
 public:
  ~NodeCut() = default;
  // Compiles the program; empty or the compile error.
  std::string init();
  void destroy();
  // The parent levels' nodes of `o` (levels 0 .. count - 2): the list holds at most 8 per node.
  static std::uint64_t parentNodes(const GpuObject& o);
  // Empty, or why a box list of `o` cannot be built here (record indices past 32 bits, a list
  // over the storage-block limit `max_ssbo`).
  static std::string check(const GpuObject& o, GLint max_ssbo);
  // Bytes of the list of `o` at most (8 bytes a box).
  static std::uint64_t listBytes(const GpuObject& o) { return 64 * parentNodes(o); }
  // Builds the list of `o` into [list_offset, + listBytes) of `list` and its
  // DrawElementsIndirectCommand (20 bytes) at `command_offset` of `command`, with NodeU at
  // uniform binding 1 and the object's buffers bound (GpuObject::bind). Changes the program
  // and storage bindings kBindBoxes .. kBindCutCommand; ends with the barriers the indirect draw
  // and its vertex stage need.
  void build(const GpuObject& o, GLuint list, GLintptr list_offset, GLuint command, GLintptr command_offset);
  std::uint64_t scratchBytes() const { return state_bytes_ + groups_bytes_; }

 private:
  GLuint prog_ = 0, state_ = 0, groups_ = 0;
  std::uint64_t state_bytes_ = 0, groups_bytes_ = 0;
};

// `*buffer` (a makeBuffer buffer of `*bytes`) grown to at least `need` bytes (contents lost).
void ensureBuffer(GLuint* buffer, std::uint64_t* bytes, std::uint64_t need);

}  // namespace detail
}  // namespace svo::runtime::gl
