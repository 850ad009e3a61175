// svo/bake/scene.h
// Brief: the triangle scene every importer produces and the voxelizer consumes. World units are
// the source file's units after node transforms. Colours are linear RGB in [0,1].
#pragma once

#include "svo/format/up_axis.h"

#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace svo::bake {

// An RGBA8 image in sRGB (as stored in the source), sampled by the voxelizer.
struct Texture {
  int width = 0;
  int height = 0;
  std::vector<std::uint8_t> rgba;  // width * height * 4, row 0 = top (glTF uv v=0)
  // glTF sampler wrap modes: 10497 REPEAT, 33071 CLAMP_TO_EDGE, 33648 MIRRORED_REPEAT.
  int wrap_s = 10497;
  int wrap_t = 10497;
  std::string name;  // for messages
};

struct Material {
  std::array<float, 4> base_color{1, 1, 1, 1};  // linear RGBA factor
  int texture = -1;                              // index into Scene::textures, or -1
  std::string name;
};

// One triangle list. Optional attributes are empty when the source has none.
struct MeshPart {
  std::vector<std::array<float, 3>> positions;  // world space
  std::vector<std::array<float, 3>> normals;    // world space, per vertex (optional)
  std::vector<std::array<float, 4>> colors;     // linear RGBA per vertex (optional)
  std::vector<std::array<float, 2>> uvs;        // texcoords of the material's texture (optional)
  std::vector<std::array<std::uint32_t, 3>> triangles;  // indices into the vertex arrays
  int material = -1;                            // index into Scene::materials, or -1 (white)
  std::string name;                             // "mesh 'name' primitive 0" for messages
};

struct ImportStats {
  std::uint64_t triangles = 0;            // triangles kept
  std::uint64_t degenerate_triangles = 0;  // dropped (zero area)
  std::uint64_t scene_nodes = 0;          // glTF nodes visited (0 for single-mesh formats)
  std::uint64_t meshes = 0;
  std::uint64_t textures = 0;
};

struct Scene {
  std::vector<MeshPart> parts;
  std::vector<Material> materials;
  std::vector<Texture> textures;
  std::vector<std::string> warnings;  // each names the item and the reason
  ImportStats stats;
  // World-space bounds of all kept positions (valid when stats.triangles > 0).
  std::array<float, 3> bounds_min{0, 0, 0};
  std::array<float, 3> bounds_max{0, 0, 0};
  // The up axis of the source format (importScene: sourceUpAxis(path)); svo-bake records it
  // in the .svo metadata, svo-reference frames the default view with it.
  format::UpAxis up_axis = format::UpAxis::PosY;
  // Set when the scene is one brick's share of a larger one (loadBrickScene, svo/bake/brick.h):
  // the larger scene's count of triangles the voxelizer keeps (non-degenerate on the bake's grid)
  // and of those it skips, which its results depend on (OpenVDB's small-mesh subdivision of large
  // triangles, the degenerate count in its stats). 0 for a whole scene.
  std::uint64_t whole_scene_triangles = 0;
  std::uint64_t whole_scene_degenerate = 0;
};

// A glTF file kept as instances (importInstancedScene): each distinct mesh once, in its own
// mesh space, and the nodes that place it.
struct InstancedMesh {
  int gltf_mesh = -1;  // index into the file's meshes
  std::string name;    // the mesh's name in the file ("" when it has none)
  Scene scene;         // its triangles (mesh space: no node transform), materials and textures
};

struct MeshInstance {
  std::size_t mesh = 0;  // index into InstancedScene::meshes
  int gltf_node = -1;    // the node's index in the file
  std::string node_name;  // "" when the node has none
  // The node's world transform (the hierarchy's matrices or TRS composed), column-major, affine
  // with an invertible linear part.
  std::array<double, 16> to_world{1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
};

struct InstancedScene {
  std::vector<InstancedMesh> meshes;     // in order of first use by the traversal
  std::vector<MeshInstance> instances;   // nodes with a mesh, depth first, children in order
  std::vector<std::string> warnings;     // all of them (the meshes' Scene::warnings are moved here)
  ImportStats stats;                     // totals over the distinct meshes; meshes = distinct meshes
  format::UpAxis up_axis = format::UpAxis::PosY;
};

}  // namespace svo::bake
