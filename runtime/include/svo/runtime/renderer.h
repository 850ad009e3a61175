// svo/runtime/renderer.h
// Brief (API): the renderer interface every backend implements (the CPU ray tracer here, a later
// OpenGL backend), the fractional-LOD transition modes, the shading model and what one render
// yields. docs/RUNTIME.md describes the model in prose.
//
// Fractional LOD. lambda = L + w with L = floor(lambda), 0 <= w < 1, 0 <= lambda <= finest.
//  - Transition::Paper (the paper's method): the nodes of level L+1 are drawn. A real child's
//    colour and normal go linearly from its parent's (w = 0) to its own (w = 1); for the normal
//    that is the light it receives (the Lambert factor below) going linearly from the parent
//    normal's to its own, not the normal vector itself: where the two point apart (a thin wall
//    whose parent averaged both sides) a lerped, renormalised vector flips at once half-way,
//    and a whole face changed brightness in one step. Every missing child slot of a level-L node is a redundant node with the
//    parent's attributes, drawn as a box of the child cell's size h scaled by
//    s = shrinkScale(w) (1 at w = 0, 0 at w = 1) that keeps its face/edge/corner toward the fade
//    direction fixed: per axis with direction component c = +-1 its extent is [lo, lo + s*h]
//    with lo = cellMin + (1 - s) * h * (1 + c) / 2, i.e. its centre moves by c * (1 - s) * h / 2;
//    across the direction (c = 0) RenderOptions::shape decides (ShrinkShape below: by default
//    toward the parent's centre). Fade index 14 (in place) shrinks about the centre.
//  - Transition::Center: the same, but every redundant node shrinks about its own centre.
//  - Transition::Discrete: only level D = round-half-up(lambda) (Rounding::Nearest, default) or
//    floor(lambda) (Rounding::Floor) is drawn, each node as its full cell; this pops.
//  - Transition::CrossFade (a baseline, not the paper): the discrete levels L and L+1 are both
//    rendered (each as Discrete would draw it) and their images blended: colour =
//    round((1 - w) * I_L + w * I_L+1) per sRGB8 channel (blended in sRGB, i.e. a dissolve of the
//    displayed images, so a pixel's value moves linearly in w); a pixel covered by only one
//    level blends that level's colour with options.background (it fades in or out). Coverage is
//    the union, depth the nearer of the two hits, the id that of the dominant level (L for
//    w < 0.5, else L+1) where it covers the pixel, else the other's. w = 0 gives discrete L
//    exactly (one render). It is composed from two renders of the backend, once for every
//    backend (renderCrossFade below); stats sum both renders' rays, nodes and voxels.
//  At lambda = finest (w = 0, no level L+1) all modes draw the finest level.
//
// Exactness. At w = 0 the 8 child-size boxes of a parent (real + redundant, all with the
// parent's attributes) tile the parent's cell, the traversal computes the shared planes
// identically for both levels, and shading depends only on the node attributes and the ray
// direction (never on the box face hit), so Paper/Center at w = 0 reproduce Discrete level L
// except on rays that graze a shared face.
//
// Shading (sRGB8 out). base = the (interpolated) sRGB colour in [0,1], decoded to linear with
// the sRGB transfer function; n = the node's normal attribute (renormalised); d = the pixel's
// ray direction (CameraBasis::rayDirection); light = lightDirection(shading, basis) of
// shading.h, the unit world vector toward the light (the headlight turned into world space by
// the camera basis, or the fixed world light);
//   two-sided (Shading::two_sided, default): if n.x*d.x + n.y*d.y + n.z*d.z > 0, n = -n
//   linear = base * (ambient + diffuse * max(0, dot(n, light)))
// (mid-transition, for a real child, the factor in brackets is the parent's and the child's
// interpolated by w, each with its own normal turned by the two-sided rule), encoded back to
// sRGB and rounded to 8 bits. Background pixels get options.background.
//
// Node ids. A pixel showing a real node writes object.nodeIds().id(level, index) of that node
// (format::NodeIds: 1 + the nodes of the levels above + index); a redundant node writes its
// PARENT's id (the level-L node whose slot it fills); background 0.
//
// Depth. Linear depth along the view axis (CameraBasis: the ray parameter t with a unit forward
// component), in world units, of the first box surface hit; +infinity on background. A camera
// inside a box sees it at depth 0.
#pragma once

#include "svo/runtime/camera.h"
#include "svo/runtime/object.h"

#include <glm/vec3.hpp>

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace svo::runtime {

enum class Transition { Paper, Center, Discrete, CrossFade };
const char* transitionName(Transition t);
// "paper", "center", "discrete", "cross-fade"; false on anything else.
bool parseTransition(std::string_view s, Transition* out);

enum class Rounding { Nearest, Floor };  // which level Transition::Discrete draws

// How a redundant node's scale follows w. Linear: s = 1 - w. Area: s = sqrt(1 - w), so the
// projected area a shrinking box uncovers grows linearly with w (the default: it spreads the
// geometric change evenly over the transition; see docs/RUNTIME.md).
enum class ShrinkCurve { Area, Linear };
float shrinkScale(ShrinkCurve curve, float w);

// How a redundant node's box shrinks under Transition::Paper. Along every axis where the fade
// direction is non-zero the box keeps its face toward the fade direction (above); the shapes
// differ across it (axes where the direction is 0):
//  - Clustered (default): the box keeps the face toward its parent's centre, i.e. the face it
//    shares with its sibling along that axis: per axis [cellMin, cellMin + s*h] in the parent's
//    upper half, [cellMax - s*h, cellMax] in the lower half. The redundant boxes of a parent stay
//    joined to each other and to their real siblings; gaps open only on the parent's cell
//    boundaries (half as many slits as Uniform; docs/RUNTIME.md, measured).
//  - Uniform: it shrinks about the cell centre, [centre - s*h/2, centre + s*h/2].
//  - AlongFade: full extent across; the box retracts into its absorbing neighbour like a piston.
// All three scale the along-fade extent by s. Fade index 14 (in place) shrinks about the centre
// in every shape; Transition::Center always shrinks uniformly about the centre.
enum class ShrinkShape { Clustered, Uniform, AlongFade };

// The shape a drawn node takes (RenderOptions::voxel_shape; docs/RUNTIME.md "Voxel shape:
// slabs"). Format 1.1 files may carry one slab byte per node (svo/format/slab.h): the node is
// drawn as its cube intersected with the slab { x : |dot(x - c, n) / s - o| <= h } along its own
// normal n (c the cell centre, s the cell edge), i.e. between the two planes
// L(x) = dot(n, x) - e_lo >= 0 and U(x) = e_hi - dot(n, x) >= 0. Its hit is the ray's entry into
// cube ∩ slab (t clamped up to tMin as for cubes); shading keeps the node's normal.
//  - Auto (default): the slabs where the file has them (SvoObject::hasSlabs), else cubes.
//  - Cube: whole cubes, the file's slabs ignored (format 1.0 rendering).
// Mid-transition (Paper, Center) a real child at weight w is cut by the blend of the plane
// coefficients (1 - w) * P_parent + w * P_child, for L and U each, both pairs first restricted to
// the child's cell (offsets clamped to the cell's range along their normal; the parent's shape
// in the child's cell at w = 0, the child's own at w = 1, continuous between); a redundant box
// is cut by its parent's planes. A whole-cube byte is the plane pair at +-(sqrt(3)/2) s about the
// centre along the node's normal, so it blends too. Node granularity uses each node's own w.
// The CPU tracers and the GL backend (both pipelines, docs/GL.md) implement it.
enum class VoxelShape { Auto, Cube };
const char* voxelShapeName(VoxelShape v);
// "auto", "cube"; false on anything else.
bool parseVoxelShape(std::string_view s, VoxelShape* out);

// Where the light comes from (Shading::mode).
//  - Headlight (default): Shading::headlight is a direction in camera space (x = right, y = up,
//    z = toward the viewer, i.e. -forward), so the light moves with the camera: a view from any
//    side is lit the same way.
//  - World: Shading::light is a fixed world-space direction toward the light.
enum class LightMode { Headlight, World };

// The default headlight: from slightly above the camera (about 19 degrees above the view axis).
inline constexpr float kHeadlightDefault[3] = {0.0f, 0.35f, 1.0f};

// The defaults ambient 0.15 + diffuse 0.65 peak at linear 0.8 (sRGB8 231 on a white surface
// facing the light) so that a headlit picture keeps its range (with 0.3 + 0.7 about half of an
// object's pixels were at 230 or above); docs/RUNTIME.md ("Shading") has the measurements.
struct Shading {
  LightMode mode = LightMode::Headlight;
  // Camera space (right, up, toward the viewer) toward the light; normalised on use. Headlight.
  glm::vec3 headlight{kHeadlightDefault[0], kHeadlightDefault[1], kHeadlightDefault[2]};
  glm::vec3 light{0.3f, 0.5f, 0.8f};  // World: direction TOWARD the light; normalised on use
  float ambient = 0.15f;
  float diffuse = 0.65f;
  // Normals are turned toward the viewer before the Lambert term, so the inside of an open
  // surface seen through a hole is lit like its outside; false: the normal as stored (the inside
  // of a shell gets only ambient light).
  bool two_sided = true;
};

// Ok when the shading is usable (the direction of the active mode finite, with a length
// between 1e-15 and 1e15; ambient and diffuse finite and >= 0), else InvalidArgument with one
// sentence.
Error validateShading(const Shading& shading);

// View-dependent LOD (RenderOptions::node_lod; docs/RUNTIME.md "Node granularity"). Instead of one
// lambda for the whole object, every node walked gets its own lambda from its distance d: the
// Euclidean distance, in the object's space, from the camera's eye to the nearest point of the
// node's cell (0 with the eye inside it),
//   Log2:     lambda(d) = a - log2(d)   (the projected-voxel form: a = log2(S H / (2 tan(fovy/2) p)))
//   Linear:   lambda(d) = a - b d       (the paper's Eq. 2: a = N, b = 1 / x)
//   Constant: lambda(d) = a             (an orthographic camera's footprint does not grow with d)
// clamped to 0..finest. A node of level l whose lambda splits (splitLod, with the options'
// transition and rounding) into a drawn level deeper than l + 1 is descended; otherwise its
// children are drawn as the transition of that split draws level l + 1 (Paper/Center: real
// children blended by the node's own w, missing slots as redundant boxes shrunk by
// shrinkScale(w); Discrete: the children as full cells). A node entered below what its own
// lambda asks (its parent was nearer) is drawn at w = 0 (Discrete: its children), which is the
// parent's picture there: lambda never drops below a level the walk already committed to.
// Siblings of a node of edge h at distance d differ by about h / (d ln 2) levels (a fraction of
// a level for any node larger than a pixel), so w is continuous across the picture up to that.
// CrossFade is refused (it needs two whole-object renders).
enum class NodeLodForm { Log2, Linear, Constant };
struct NodeLod {
  bool enabled = false;  // false: RenderOptions::lambda for the whole object (object granularity)
  NodeLodForm form = NodeLodForm::Log2;
  double a = 0.0;
  double b = 0.0;
  // lambda of a node at distance d (unclamped; +infinity at d = 0 in the Log2 form).
  double lambdaAt(double d) const;
  // The distance at which lambda(d) = value: nodes nearer than it have lambda >= value (+inf
  // when every node does, -1 when none does).
  double distanceFor(double value) const;
};

struct RenderOptions {
  double lambda = 0.0;  // 0 .. finest level
  Transition transition = Transition::Paper;
  Rounding rounding = Rounding::Nearest;
  ShrinkCurve shrink = ShrinkCurve::Area;
  ShrinkShape shape = ShrinkShape::Clustered;
  VoxelShape voxel_shape = VoxelShape::Auto;  // cubes or the file's slabs (VoxelShape above)
  Shading shading{};
  std::uint8_t background[3] = {0, 0, 0};  // sRGB8
  unsigned max_threads = 0;                // 0: all the scheduler offers; 1: single-threaded
  bool want_depth = true;                  // fill Frame::depth
  bool want_ids = true;                    // fill Frame::ids
  bool count_voxels = true;                // compute FrameStats::voxels_drawn
  // CPU tracers: the tile beam (docs/RUNTIME.md "Tile beam"). Each 8 x 8 pixel block's frustum
  // is walked through the octree once; a block it shows empty is background without tracing,
  // and every other ray skips the cells outside the t range where its block's boxes lie. The
  // image is the same bit for bit either way; only nodes_visited and the time change. false:
  // every ray walks from the root with no such bound, as the GL ray caster does (the traversal
  // whose nodes_visited the two backends compare).
  bool beam = true;
  // CPU object renderer, with the beam: each block's rays start at its start node, the deepest
  // node that holds the block's frustum just past the beam's low end, instead of the root
  // (docs/RUNTIME.md "Tile start node"). Same images bit for bit; fewer nodes_visited.
  bool start_node = true;
  // CPU object renderer: the most rays traced together as one packet (SIMD lanes walking the
  // octree together in octant order; x86-64, docs/RUNTIME.md "Packets"): 8 (4 x 2 pixels with
  // AVX where the CPU has it, else 4), 4 (2 x 2, SSE2), 1 (one ray at a time). Same images bit
  // for bit; nodes_visited counts the lanes tested per cell.
  unsigned packet_lanes = 8;
  // View-dependent LOD (NodeLod above): when enabled, lambda is the node's own and `lambda` is
  // not used for drawing (the CPU tracers; FrameStats::lambda then reports the root's).
  NodeLod node_lod;
};

// lambda split into the transition's parts; see the header comment.
struct LodSplit {
  std::uint32_t level = 0;        // L = floor(lambda)
  float weight = 0.0f;            // w = lambda - L (0 at the finest level)
  std::uint32_t drawn_level = 0;  // level whose nodes (real or redundant) are drawn
  bool transition = false;        // true when redundant nodes and interpolation are in play
};
LodSplit splitLod(std::uint32_t levelCount, double lambda, Transition t, Rounding r);

// The box every backend clips rays to: the header bounds grown to whole cells of the coarsest
// level drawn, plus one cell, inside the grid (the whole grid if the bounds are not finite).
Bounds clipBox(const SvoObject& object, const LodSplit& lod);

struct FrameStats {
  double lambda = 0.0;
  std::uint32_t level = 0;        // L
  double weight = 0.0;            // w
  std::uint32_t drawn_level = 0;
  std::uint64_t rays = 0;           // primary rays (one per pixel)
  std::uint64_t nodes_visited = 0;  // octree cells whose box a ray tested, all levels, all rays
  std::uint64_t beam_nodes = 0;     // boxes the tile beam tested (RenderOptions::beam), apart
  std::uint64_t voxels_drawn = 0;   // distinct drawn boxes (real or redundant) seen in >= 1 pixel
  std::uint64_t pixels_covered = 0;
  double render_ms = 0.0;           // wall time of the render call
};

// Row-major images, top row first, width * height pixels.
struct Frame {
  std::uint32_t width = 0;
  std::uint32_t height = 0;
  std::vector<std::uint8_t> color;    // sRGB8 RGB, 3 bytes per pixel
  std::vector<float> depth;           // see "Depth" above (empty if not requested)
  std::vector<std::uint32_t> ids;     // see "Node ids" above (empty if not requested)
  std::vector<std::uint8_t> coverage; // 1 where a node was hit, else 0
  std::vector<std::uint32_t> instance_ids;  // scene renders (scene.h): the instance's user id
                                            // where covered, else 0; empty for object renders
  FrameStats stats;
};

// Ok when the options suit `object`, else InvalidArgument with one sentence.
Error validateOptions(const SvoObject& object, const RenderOptions& options);

class Renderer {
 public:
  virtual ~Renderer() = default;
  virtual const char* name() const = 0;
  // Renders `object` seen by `camera` into *frame (buffers resized as needed). Returns ok on
  // success, else why nothing was rendered (error.h): InvalidArgument for a bad camera, options
  // or an empty object, Unsupported for input the backend cannot handle (a GPU limit),
  // BackendFailure for a GL error, OutOfMemory; *frame is then unspecified. Output is deterministic: identical inputs
  // give identical images for any thread count. Whether concurrent calls on one renderer are allowed is up to the
  // backend (the CPU renderer allows them).
  virtual Error render(const SvoObject& object, const Camera& camera, const RenderOptions& options, Frame* frame) = 0;
};

// Transition::CrossFade for any backend: renders discrete levels L and L+1 of options.lambda
// through `backend` (options.transition set to Discrete, rounding Floor) and blends them as the
// header comment says. Backends call it from render() when options.transition is CrossFade;
// same return contract as Renderer::render. frame->stats.render_ms is the wall time of both.
Error renderCrossFade(Renderer& backend, const SvoObject& object, const Camera& camera, const RenderOptions& options,
                      Frame* frame);

}  // namespace svo::runtime
