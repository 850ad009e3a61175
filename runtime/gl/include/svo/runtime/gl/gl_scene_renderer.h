// svo/runtime/gl/gl_scene_renderer.h
// Brief (API): draws a scene of instances (scene.h) with the APPLICATION's OpenGL 4.5 context into
// the application's framebuffer (or colour and depth textures it passes), depth-tested
// against its depth attachment, so voxel objects and the application's own meshes occlude
// each other. No EGL or window-system call is made: whatever context is current on the
// calling thread is used (the headless GlContext of context.h is one way to get one).
//
// Pipeline (docs/GL.md, "Rendering into the application's context"): the raster pipeline of
// gl_renderer.h per visible instance: the drawn level's boxes as instanced cubes placed by the
// instance transform; the fragment shader intersects the pixel's ray with the exact box in
// the instance's object space (scene.h's object-space basis, so t is the world view depth) and
// writes gl_FragDepth = the window depth OpenGL would write for the same projection
// (camera.h's windowDepth, with the context's glDepthRange and glClipControl depth mode).
// The fixed-function depth test against the application's attachment then decides occlusion,
// both between instances and against whatever the application drew. Instances are culled on
// the CPU through a BVH over their world boxes kept between calls (GlCulling), so a frame's CPU
// cost follows what is visible; GlTargets::measure adds a key pass for pixel and voxel counts.
//
// GL state: every piece of state the call changes is saved first and restored before it
// returns (listed in docs/GL.md); the application's pending glGetError flags are not
// consumed. Objects of the context it creates: programs, buffers, one vertex array and one
// framebuffer (for GlTargets' textures), with GlTargets::measure a second framebuffer with a
// key and a depth texture, all released by the destructor, which must run with the same
// context (or one sharing its objects) current.
#pragma once

#include "svo/runtime/error.h"
#include "svo/runtime/gl/context.h"
#include "svo/runtime/gl/gl_renderer.h"
#include "svo/runtime/scene.h"

#include <cstdint>
#include <memory>
#include <string>

namespace svo::runtime::gl {

// Where and how the scene is drawn. Names are GL object names of the current context.
struct GlTargets {
  // The draw framebuffer: an application FBO name, or 0 for the default framebuffer. Ignored
  // when color_texture or depth_texture is set.
  std::uint32_t framebuffer = 0;
  // Alternatively, GL_TEXTURE_2D names (level 0) that the renderer attaches to its own FBO:
  // a colour texture (any colour-renderable format; 0: no colour is written) and a depth
  // texture (GL_DEPTH_COMPONENT* or a depth-stencil format; 0: no depth test).
  std::uint32_t color_texture = 0;
  std::uint32_t depth_texture = 0;
  // In GL window coordinates: (x, y) is the LOWER-LEFT corner, as glViewport takes it; w and h
  // must equal the view's width and height (the camera's image maps onto it pixel for pixel).
  Rect viewport;
  Rect scissor;  // GL window coordinates; w = h = 0: no scissor
  // The depth test against the framebuffer's depth attachment: OpenGL's fixed-function test
  // with this function and write mask (the application's own state is put back afterwards).
  // Off (depth_test false or no depth attachment): the voxels are drawn over what is there,
  // nearest voxel first among themselves only when a depth attachment exists.
  bool depth_test = true;
  DepthFunc depth_func = DepthFunc::Less;
  bool depth_write = true;
  bool write_color = true;
  // Measured statistics (with a non-null stats): per instance pixels_covered (pixels whose final
  // value in the framebuffer is this instance's fragment) and voxels_drawn (distinct boxes of
  // it among those pixels), and the totals, over viewport ∩ scissor ∩ framebuffer: scene.h's
  // definitions, equal to makeGlSceneRenderer's and the CPU's for the same scene, view and
  // depth buffer (docs/GL.md, "Measured statistics"). The draws run a second time into the
  // renderer's own key attachment, depth-tested against a copy of the framebuffer's depth
  // taken before the first (glBlitFramebuffer), and the keys are read back (a GPU sync), so
  // it costs about a second frame: off by default. Unsupported on multisampled framebuffers.
  bool measure = false;
};

// How the CPU finds the instances to draw. Both give the same culled set (a test holds them to
// it); Linear is the reference and the benchmark's baseline.
enum class GlCulling {
  // The frustum walked through a BVH over the instances' world boxes at their coarsest clip
  // box (kept between calls, rebuilt or refitted when scene.revision() changes): a static
  // scene's frame costs what is visible plus a pass over the lambdas, not a test per instance.
  Bvh,
  // The exact test of every alive, visible instance, each frame.
  Linear,
};

struct GlSceneOptions {
  // Drain glGetError before and after the call and report errors raised inside it. Off by
  // default: draining also clears error flags the application raised before the call.
  bool check_errors = false;
  GlCulling culling = GlCulling::Bvh;
};

// Not derived from scene.h's SceneRenderer: that interface writes caller-owned CPU buffers,
// this one GL framebuffers. Not thread-safe; use it on the thread whose context is current.
class GlSceneRenderer {
 public:
  // Compiles the programs and creates the buffers on the CURRENT context (OpenGL 4.5 core or
  // compatibility, 11 storage blocks per stage). Null with *error (one sentence: which limit,
  // which compile log) when it cannot.
  static std::unique_ptr<GlSceneRenderer> create(const GlSceneOptions& options, Error* error);
  ~GlSceneRenderer();
  GlSceneRenderer(const GlSceneRenderer&) = delete;
  GlSceneRenderer& operator=(const GlSceneRenderer&) = delete;

  const char* name() const { return "gl-scene"; }

  // Draws every visible instance of `scene` seen by `view` into `targets` with the current
  // context. `view` needs a window-depth row (proj_zz / proj_zw: a camera with near > 0, or
  // basisFromMatrices). options.base.transition Paper, Center or Discrete. CrossFade is
  // Unsupported here: each of its two passes must composite over the framebuffer's ORIGINAL
  // colour and depth and the blend weight comes from the instance each pixel shows, so it
  // would need copies of the application's attachments (any format, renderbuffers and MSAA
  // included), two id passes and a blend pass writing back through the application's depth
  // state; makeGlSceneRenderer below does it on CPU buffers (scene.h renderSceneCrossFade).
  // options.lambdas per instance handle, else base.lambda,
  // clamped to each object's finest level; options.node_lods: an instance's own node-granular
  // function, from the eye in its object's space, as the CPU scene renderer draws it (its box
  // list built on the GPU before its draw; docs/GL.md "Node granularity"). Colour is written
  // as the CPU's sRGB8 bytes (b/255 into the attachment, GL_FRAMEBUFFER_SRGB off during the
  // call, so an RGBA8 or SRGB8_ALPHA8 attachment holds exactly the CPU's bytes), alpha 1. Each object is uploaded once on first
  // use and shared by all its instances. Stats: per instance culled, lambda, drawn level and
  // nodes_visited (boxes submitted; a node-granular instance's list read back after the draws),
  // bvh_nodes_visited (boxes the culling walk tested); with
  // targets.measure also pixels_covered and voxels_drawn per instance and in total, and
  // total.rays the pixels of viewport ∩ scissor ∩ framebuffer (without it: the two counts are
  // 0 and rays is the view's width x height).
  Error renderScene(const Scene& scene, const CameraBasis& view, const SceneRenderOptions& options,
                    const GlTargets& targets, SceneStats* stats);

  // Frees an object's GPU buffers (it is uploaded again on next use). Current context needed.
  void evict(const SvoObject& object);
  // Bytes held for the object (zero when not uploaded); total over all objects.
  GpuMemory memory(const SvoObject& object) const;
  std::uint64_t objectBytes() const;

 private:
  struct Impl;
  friend class GlTargetSceneRenderer;
  GlSceneRenderer();
  // renderScene, or with `ids` the program that also writes gl_common.h's id attachments
  // (kSceneIdOutputs) and the depth t * 2^-k (no window-depth row needed).
  Error draw(const Scene& scene, const CameraBasis& view, const SceneRenderOptions& options, const GlTargets& targets,
             bool ids, SceneStats* stats);
  std::unique_ptr<Impl> impl_;
};

// ---- The scene.h SceneRenderer on the GPU ---------------------------------------------------
// makeGlSceneRenderer: the same pipeline behind scene.h's SceneRenderer interface, writing the
// caller's CPU buffers (RenderTargets), so that it can stand wherever makeCpuSceneRenderer()
// does (renderSceneToFrame, svo-render --scene). It owns a headless GlContext (context.h) and a
// GlSceneRenderer, made current for each call (any thread, one call at a time: calls are
// serialised; a context the caller had current on the thread is current again afterwards,
// also after create and destruction). Per call it draws every instance into its own framebuffer of the camera's size
// (RGBA8 colour, R32UI user id, R32UI node id, RG32UI instance handle + 1 and box key, R32F
// view depth t, DEPTH_COMPONENT32F ordered as t), nearest fragment first, reads it back and
// writes the targets on the CPU exactly as the CPU scene renderer does: viewport, scissor,
// strides, clear, RGB8/RGBA8, Linear or Window depth (windowDepth of the read-back t), the
// depth test with depth_func against what the targets hold and depth_write. So compositing
// over a pre-filled colour and depth buffer needs no upload, and the result is the CPU's
// wherever both find the same nearest box per pixel (docs/GL.md lists where they can differ).
// Stats: as the CPU's (pixels_covered and voxels_drawn per instance from the read-back keys,
// same definitions), except nodes_visited (boxes submitted) and bvh_nodes_visited (0).
// Views without a window-depth row (near 0) are fine. RenderTargets::instance_handles is
// written too; Transition::CrossFade is scene.h's renderSceneCrossFade: two discrete passes
// through this renderer into its own scratch copies of the region, blended on the CPU.
struct GlSceneRendererOptions {
  ContextOptions context;
  GlSceneOptions scene;
};
// Null with *error (which step failed: no EGL, no device, no OpenGL 4.5, a compile log).
std::unique_ptr<SceneRenderer> makeGlSceneRenderer(const GlSceneRendererOptions& options, Error* error);

}  // namespace svo::runtime::gl
