// svo/reference/reference.h
// Brief: R_mesh of ../shared/MEASURE.md: the source triangle mesh ray traced with Embree 3, with
// the SVO renderers' camera, image model and shading, so that a mesh image and an SVO image can
// be compared pixel for pixel. docs/REFERENCE.md describes it in prose.
//
// Image model (identical to svo/runtime/renderer.h and the CPU ray tracer):
//  - Pixel (x, y) shoots exactly runtime::CameraBasis::rayDirection(x, y) from the eye (float),
//    one ray per pixel through the pixel centre; depth = the ray parameter t of the first hit,
//    i.e. the linear depth along the view axis, +inf on background.
//  - Base colour: the voxelizer's attribute rule at the hit point (bake::geom::surfaceAttributes:
//    texture x material base colour x vertex colour, linear), quantised to sRGB8 exactly as the
//    bake stores voxel colours (bake::geom::linearToSrgb8), then read as byte / 255 like a node's
//    colour.
//  - Normal (NormalSource::Interpolated, default): the voxelizer's normal at the hit point (the
//    normalised interpolated vertex normal, else the triangle's geometric normal (b-a)x(c-a)).
//    NormalSource::Face: always the geometric normal (flat shading).
//  - Shading: runtime::Shader (the same function the CPU tracer calls, with the same light
//    vector runtime::lightDirection(shading, camera basis): the headlight by default): sRGB ->
//    linear, times ambient + diffuse * max(0, n . light), -> sRGB8. Both sides of a triangle are
//    hit; with Shading::two_sided (default) the normal is turned toward the viewer first
//    (runtime::faceViewer with the pixel's ray, as a voxel's normal is), so the inside of an
//    open surface is lit like its outside.
//  - Background pixels: options.background; coverage 1 where a triangle was hit.
//  - Frame::ids: the hit triangle + 1, counting triangles over parts in order (0 = background).
//  - FrameStats: rays, pixels_covered, render_ms; the other counters are 0.
// Deterministic: identical inputs give identical bytes for any thread count (Embree's closest
// hit per ray does not depend on the scheduling; robust intersection mode, so shared edges are
// watertight).
#pragma once

#include "svo/bake/error.h"
#include "svo/bake/scene.h"
#include "svo/runtime/camera.h"
#include "svo/runtime/error.h"
#include "svo/runtime/renderer.h"

#include <array>
#include <cstdint>
#include <memory>
#include <string>

namespace svo::reference {

enum class NormalSource { Interpolated, Face };

struct ReferenceOptions {
  runtime::Shading shading{};
  std::uint8_t background[3] = {0, 0, 0};  // sRGB8
  NormalSource normals = NormalSource::Interpolated;
  unsigned max_threads = 0;  // 0: all the scheduler offers; 1: the calling thread only
  bool want_depth = true;
  bool want_ids = true;
  // Pixels outside the projected rectangle of the mesh's bounds (runtime::projectedPixelRect,
  // the SVO renderers' test) are background without a ray; the image is the same either way.
  bool cull_outside_bounds = true;
};

// The point of the mesh closest to a query point.
struct ClosestPoint {
  bool found = false;
  double distance = 0.0;                 // world units
  std::uint32_t part = 0;                // index into Scene::parts
  std::uint32_t triangle = 0;            // index into that part's triangles
  std::array<double, 3> point{0, 0, 0};  // world position
  std::array<double, 3> bary{0, 0, 0};   // barycentric weights on the triangle
};

// A mesh (bake::Scene) with its Embree scene. Movable, not copyable. render() and closest() are
// const and may be called from several threads at once.
class MeshReference {
 public:
  MeshReference();
  ~MeshReference();
  MeshReference(MeshReference&&) noexcept;
  MeshReference& operator=(MeshReference&&) noexcept;
  MeshReference(const MeshReference&) = delete;
  MeshReference& operator=(const MeshReference&) = delete;

  // Takes the scene (as importScene returns it) and builds the BVH. Errors: InvalidInput (no
  // triangle, an index or attribute count out of range, a non-finite position), Internal
  // (Embree failure). Parts with no triangles are allowed (a simplified LOD may empty a part).
  static bake::Error build(bake::Scene scene, MeshReference* out);
  // importScene(path) then build(): every format libsvo reads.
  static bake::Error load(const std::string& path, MeshReference* out);

  bool empty() const { return impl_ == nullptr; }
  const bake::Scene& scene() const;
  std::uint64_t triangles() const;
  // The scene's bounds (Scene::bounds_min/max), which the bake writes into the .svo header, so
  // runtime::defaultCamera(bounds(), ...) frames the mesh exactly as svo-render frames its .svo.
  runtime::Bounds bounds() const;

  // Renders the mesh seen by `camera`; see the header comment. The runtime renderers' error type
  // (runtime/error.h), so a reference stands beside them: InvalidArgument when nothing was
  // rendered (an invalid camera or shading, runtime::validateShading; an empty reference).
  runtime::Error render(const runtime::Camera& camera, const ReferenceOptions& options,
                        runtime::Frame* frame) const;

  // Closest point of the mesh to `p` (world units), exact (double precision on the float
  // vertices). Ties go to the lowest (part, triangle), the voxelizer's tie rule.
  ClosestPoint closest(const std::array<double, 3>& p) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace svo::reference
