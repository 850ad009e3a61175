// import_internal.h (private to libsvo): the pieces shared by the importers.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "svo/bake/error.h"
#include "svo/bake/progress.h"
#include "svo/bake/scene.h"

namespace svo::bake::detail {

// Maps sub-stage progress into [begin, end] of the import stage and turns a false poll() into a
// Cancelled error. A null Progress never cancels.
class ImportProgress {
 public:
  ImportProgress(Progress* p, std::string file) : p_(p), file_(std::move(file)) {}
  // fraction in [0,1] of the current sub-range; returns false when cancelled.
  bool poll(double fraction);
  void setRange(double begin, double end) { begin_ = begin; end_ = end; }
  Error cancelled() const;
  Progress* raw() const { return p_; }

 private:
  Progress* p_;
  std::string file_;
  double begin_ = 0.0;
  double end_ = 1.0;
};

// Reads a whole file. IoError (naming the file) when it cannot be opened or read.
Error readWholeFile(const std::string& path, std::vector<std::uint8_t>* bytes);
// Reads the first min(size, max_bytes) bytes of a file and its size.
Error readFileHead(const std::string& path, std::size_t max_bytes, std::vector<std::uint8_t>* head,
                   std::uint64_t* file_size);

// The importers fill `scene` with raw parts (positions may be anything); finalizeScene() then
// checks every value, drops degenerate triangles, compacts vertices and computes stats/bounds.
// `ext` (".obj", ".off", ".stl") is the format to read, from the extension or ImportOptions::format.
Error importOpenMesh(const std::string& path, const std::string& ext, Scene* scene, ImportProgress* progress);
Error importPly(const std::string& path, Scene* scene, ImportProgress* progress);        // our reader
Error importGltf(const std::string& path, bool binary, Scene* scene, ImportProgress* progress);
// Fills out->meshes (raw, not finalised), out->instances, out->warnings, stats.scene_nodes.
Error importGltfInstanced(const std::string& path, bool binary, InstancedScene* out, ImportProgress* progress);
// `allow_empty`: a scene left without triangles is not an error (stats.triangles stays 0).
Error finalizeScene(const std::string& path, Scene* scene, ImportProgress* progress, bool allow_empty = false);

// What the OBJ, PLY, OFF and STL readers produce: polygons as the file lists them, with a "has
// attribute" flag per vertex and face (colours as stored, i.e. sRGB in [0,1]).
struct PolygonMesh {
  std::vector<std::array<float, 3>> points;
  std::vector<std::array<float, 3>> vnormal;
  std::vector<std::array<float, 4>> vcolor;
  std::vector<char> has_vnormal, has_vcolor;
  std::vector<std::uint32_t> face_start{0};  // face f uses face_vertices[face_start[f], face_start[f+1])
  std::vector<std::uint32_t> face_vertices;
  std::vector<std::array<float, 4>> fcolor;
  std::vector<char> has_fcolor;
  std::uint64_t rejected_faces = 0;   // bad vertex index or fewer than 3 vertices
  std::int64_t first_nonfinite = -1;  // index of the first vertex with a NaN or infinite coordinate
};

// A PLY face handed to PlyFaceStream's sink: its vertex indices (at least 3, each in range), its
// colour as stored (sRGB in [0,1]) and whether the face element has colour properties.
using PlyFaceSink =
    std::function<Error(const std::uint32_t* face, std::size_t n, const std::array<float, 4>& colour, bool has_colour)>;

// A PLY file read the streaming way (PlyBrickPlanner, svo/bake/brick.h): open() maps the file,
// reads the header and the vertices (points; vnormal when the file has nx, ny and nz; vcolor as
// stored when the vertex element has colours; no has_* flags, no faces), and faces() streams
// the face element through a sink, as often as called, releasing the mapped pages it has read.
class PlyFaceStream {
 public:
  PlyFaceStream();
  ~PlyFaceStream();
  Error open(const std::string& path, ImportProgress* progress);
  const PolygonMesh& vertices() const;
  bool faceColours() const;  // the face element has colour properties
  // Every face in file order; *rejected counts those with fewer than 3 vertices or an index out
  // of range (skipped, as importPly does).
  Error faces(const PlyFaceSink& sink, std::uint64_t* rejected, ImportProgress* progress);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// sRGB colour as stored -> linear (alpha kept), as the importers convert vertex colours.
std::array<float, 4> toLinear(const std::array<float, 4>& c);
// finalizeScene's degenerate-triangle rule (|cross| <= 2^-23 longest edge^2).
bool degenerateTriangle(const std::array<float, 3>& a, const std::array<float, 3>& b, const std::array<float, 3>& c);
// finalizeScene's coordinate check (finite, within kImportMaxCoordinate).
bool importCoordinateOk(float v);

// One MeshPart from a PolygonMesh: polygons fan triangulated in face order, colours converted to
// linear, face colours by giving each triangle its own vertices. InvalidInput for a non-finite
// coordinate or no faces; warns about rejected faces. Progress runs over [0.5, 1].
// `ext` names the format in messages (".obj").
Error polygonMeshToScene(const std::string& path, const std::string& ext, const PolygonMesh& mesh, Scene* scene,
                         ImportProgress* progress);

// The checks every OBJ/PLY/OFF/STL file gets first: not empty, not an image, archive or GLB
// renamed to a mesh extension. `head` is the file's first bytes.
Error checkMeshFileKind(const std::string& path, const std::string& ext, const std::vector<std::uint8_t>& head,
                        std::uint64_t file_size);
// Decodes an encoded image (PNG, JPEG, ... anything OpenImageIO reads) into out->rgba
// (RGBA8, values as stored, i.e. sRGB for colour textures; grey and grey+alpha are expanded).
// `name_hint` (a file name or "x.png" built from a MIME type) chooses the decoder; the content
// is also sniffed. `reason` is empty on success; `too_large` says the image decoded as larger
// than kImportMaxTextureSize (an over-budget image, not a malformed one).
struct ImageResult {
  std::string reason;
  bool too_large = false;
};
ImageResult decodeImageMemory(const std::uint8_t* data, std::size_t size, const std::string& name_hint,
                              Texture* out);
ImageResult decodeImageFile(const std::string& path, Texture* out);

float srgbToLinear(float v);
std::string lowerExtension(const std::string& path);  // ".obj", "" when none

}  // namespace svo::bake::detail
