// svo/bake/import.h
// Brief: load a triangle mesh file into a svo::bake::Scene (world-space triangles, linear
// colours, RGBA8 sRGB textures). Formats are chosen by the file extension, case-insensitive, or
// given in ImportOptions::format:
//   .obj .off .stl        read with OpenMesh (one mesh; vertex colours, face colours and vertex
//                          normals where the file has them)
//   .ply                  read by libsvo's own PLY reader (the same: one mesh, colours, normals)
//   .gltf .glb            read with tinygltf (every mesh of every node of the default scene, node
//                          transforms, base colour factor and texture, COLOR_0, NORMAL)
// Every index, count, offset and value of the file is checked before use; bad input gives an
// Error naming the file and the reason, never a crash. docs/IMPORT.md lists the checks, the
// warnings and the decisions taken where the formats are silent.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "svo/bake/error.h"
#include "svo/bake/progress.h"
#include "svo/bake/scene.h"

namespace svo::bake {

// Limits that protect against absurd counts in untrusted files. A scene over a limit fails with
// ErrorCode::OverBudget (triangles, vertices) or InvalidInput (coordinates, texture size).
constexpr std::uint64_t kImportMaxTriangles = std::uint64_t{1} << 27;  // after instancing
constexpr std::uint64_t kImportMaxVertices = std::uint64_t{1} << 27;   // per mesh part
// World-space coordinates must satisfy |x| <= kImportMaxCoordinate (so that squared lengths and
// cross products stay finite in float); larger finite values are rejected like NaN / Inf.
constexpr double kImportMaxCoordinate = 1e15;
// Textures wider or taller than this are not decoded (warning, base colour used instead).
constexpr int kImportMaxTextureSize = 16384;

// The extensions importScene() accepts, lower case with the dot: ".obj", ".ply", ...
const std::vector<std::string>& supportedImportExtensions();

// True when the extension of `path` (case-insensitive) is one importScene() accepts.
bool isSupportedExtension(const std::string& path);

// The format names importScene() can be told to read a file as, whatever its extension
// (svo-bake --format): "gltf", "glb", "obj", "ply", "off", "stl".
const std::vector<std::string>& supportedImportFormats();

struct ImportOptions {
  // "" chooses the reader by the extension of the path; one of supportedImportFormats() reads
  // the file as that format (the extension is then ignored).
  std::string format;
};

// What the first bytes of a mesh file look like: "glb" (the GLB magic), "gltf" (a JSON object),
// "ply", "off", "stl" (ASCII "solid", or a binary STL whose triangle count matches its size),
// "obj" (the first statement is an OBJ keyword such as "v" or "f"), or "" when none fits.
// `head` is the file's first bytes (4 KiB suffice), `file_size` its size. When a reader fails
// with InvalidInput and the content looks like another format, importScene() adds the hint
// "(content looks like OFF; rename it to .off or pass --format off)" to the message.
std::string sniffMeshFormat(const std::uint8_t* head, std::size_t head_size, std::uint64_t file_size);

// The up axis a file of this extension is taken to have (case-insensitive): .gltf/.glb +y (the
// glTF 2.0 specification defines +y up), .stl +z (STL defines no axis; CAD and 3D-printing
// tools write z up), .obj .ply .off +y (no axis in the format; most such files are y up, as
// assimp-testmodels' are). Unknown extensions: +y. svo-bake --up-axis overrides what is recorded.
format::UpAxis sourceUpAxis(const std::string& path);

// Reads `path` into `*out` (replacing its contents).
// On success: out->parts hold only non-degenerate triangles with vertices referenced by them,
// out->stats, out->bounds_* and out->up_axis (sourceUpAxis of the format read: the extension, or ImportOptions::format) are filled, out->warnings
// lists what was skipped or ignored (each warning is also passed to progress->warn()). Output order is deterministic: glTF nodes in scene
// order (depth first, children in order), primitives in order; OBJ/PLY/OFF/STL faces in file order.
// Errors (out is left as an empty Scene):
//   IoError       the file (or an external glTF buffer) cannot be opened or read
//   Unsupported   unknown extension; a glTF extension required by the file that is not supported
//   InvalidInput  malformed file: parse failure, bad index / accessor / buffer view, NaN, Inf or
//                 |coordinate| > kImportMaxCoordinate, no non-degenerate triangles, ...
//   OverBudget    more than kImportMaxTriangles triangles or kImportMaxVertices vertices
//   Cancelled     progress->poll() returned false
// `progress` may be null; it gets start("import"), poll(fraction) and end().
// Thread safety: safe to call concurrently; OpenMesh reads (OBJ, OFF, STL) are serialised
// internally because OpenMesh's reader registry and log streams are process-wide.
Error importScene(const std::string& path, Scene* out, Progress* progress = nullptr);
// The same with options (a format that overrides the extension). InvalidArgument for a format
// that is not one of supportedImportFormats().
Error importScene(const std::string& path, const ImportOptions& options, Scene* out, Progress* progress = nullptr);

// A glTF 2.0 file (.gltf, .glb, or ImportOptions::format gltf/glb) kept as instances instead of
// flattened: every distinct mesh used by a node of the default scene is imported once, in its
// own mesh space, into InstancedMesh::scene (checked and finalised as importScene's scenes:
// degenerate triangles dropped, stats and bounds filled), and every node with a mesh becomes a
// MeshInstance with its composed world matrix. Decisions: a node whose world matrix is not
// finite, not affine or singular is left out with a warning (a flattened import collapses it);
// a mesh without any non-degenerate triangle (points, lines, all degenerate) is left out with its
// instances, with a warning. Order is deterministic (traversal order, as importScene).
// Errors as importScene, plus: Unsupported for any other format (OBJ, PLY, OFF and STL have no
// node hierarchy); InvalidInput when no instance with triangles remains; OverBudget when the
// distinct meshes hold more than kImportMaxTriangles triangles. On failure *out is left empty.
Error importInstancedScene(const std::string& path, const ImportOptions& options, InstancedScene* out,
                           Progress* progress = nullptr);

// File stems (and scene object names) for the meshes of an InstancedScene, parallel to
// scene.meshes: the mesh's name with every byte but [A-Za-z0-9_-] replaced by '_', leading and
// trailing '_' dropped, at most 48 bytes; "mesh<index in the file>" when that leaves nothing;
// made unique ignoring case (for case-insensitive file systems) by appending _2, _3, ...
// Deterministic: depends only on the names and their order.
std::vector<std::string> meshFileStems(const InstancedScene& scene);

}  // namespace svo::bake
