// Tests of svo::bake::importScene on the assimp sample models and on files generated into a
// temporary directory (malformed, degenerate, hand-computed node hierarchies).
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include <unistd.h>

#include "svo/bake/import.h"

namespace fs = std::filesystem;
using svo::bake::ErrorCode;
using svo::bake::importScene;
using svo::bake::Scene;

namespace {

const fs::path kModels = SVO_ASSIMP_MODELS_DIR;

#define REQUIRE_MODELS()                                                      \
  do {                                                                        \
    if (!fs::is_directory(kModels)) {                                         \
      GTEST_SKIP() << kModels << " is absent";                                \
    }                                                                         \
  } while (0)

std::string model(const std::string& rel) { return (kModels / rel).string(); }

class TempDir {
 public:
  TempDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = fs::temp_directory_path() /
            ("svo_import_" + std::string(info->test_suite_name()) + "_" + info->name() + "_" +
             std::to_string(::getpid()));
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  std::string file(const std::string& name) const { return (path_ / name).string(); }
  std::string write(const std::string& name, const std::string& content) const {
    std::ofstream out(file(name), std::ios::binary);
    out.write(content.data(), static_cast<std::streamsize>(content.size()));
    return file(name);
  }
  std::string write(const std::string& name, const std::vector<std::uint8_t>& content) const {
    return write(name, std::string(content.begin(), content.end()));
  }

 private:
  fs::path path_;
};

std::vector<std::uint8_t> readBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::vector<std::uint8_t>(std::istreambuf_iterator<char>(in), {});
}

bool hasWarning(const Scene& s, const std::string& needle) {
  for (const auto& w : s.warnings)
    if (w.find(needle) != std::string::npos) return true;
  return false;
}

std::string allWarnings(const Scene& s) {
  std::string r;
  for (const auto& w : s.warnings) r += w + "\n";
  return r;
}

// Expects `code` and a message that names the file (and `needle`, when given).
void expectError(const std::string& path, ErrorCode code, const std::string& needle = "") {
  Scene scene;
  const auto err = importScene(path, &scene);
  EXPECT_EQ(err.code, code) << path << ": " << err.message;
  EXPECT_NE(err.message.find(path), std::string::npos) << err.message;
  if (!needle.empty()) {
    EXPECT_NE(err.message.find(needle), std::string::npos) << err.message;
  }
  EXPECT_TRUE(scene.parts.empty());
  EXPECT_EQ(scene.stats.triangles, 0u);
}

Scene importOk(const std::string& path) {
  Scene scene;
  const auto err = importScene(path, &scene);
  EXPECT_FALSE(err) << err.message;
  return scene;
}

std::size_t totalVertices(const Scene& s) {
  std::size_t n = 0;
  for (const auto& p : s.parts) n += p.positions.size();
  return n;
}

// ---- A small glTF writer for generated cases --------------------------------------------------

struct Gltf {
  nlohmann::json j = {{"asset", {{"version", "2.0"}}}};
  std::vector<std::uint8_t> bin;

  template <class T>
  int view(const std::vector<T>& data, int stride = 0) {
    while (bin.size() % 4 != 0) bin.push_back(0);
    const std::size_t off = bin.size();
    const auto* p = reinterpret_cast<const std::uint8_t*>(data.data());
    bin.insert(bin.end(), p, p + data.size() * sizeof(T));
    nlohmann::json v = {{"buffer", 0}, {"byteOffset", off}, {"byteLength", data.size() * sizeof(T)}};
    if (stride != 0) v["byteStride"] = stride;
    j["bufferViews"].push_back(v);
    return static_cast<int>(j["bufferViews"].size()) - 1;
  }
  int accessor(int view_index, int component_type, std::size_t count, const std::string& type,
               bool normalized = false, std::size_t byte_offset = 0) {
    nlohmann::json a = {{"bufferView", view_index},
                        {"componentType", component_type},
                        {"count", count},
                        {"type", type},
                        {"byteOffset", byte_offset}};
    if (normalized) a["normalized"] = true;
    j["accessors"].push_back(a);
    return static_cast<int>(j["accessors"].size()) - 1;
  }
  int positions(const std::vector<float>& xyz) {
    return accessor(view(xyz), 5126, xyz.size() / 3, "VEC3");
  }
  int indices(const std::vector<std::uint32_t>& idx) {
    return accessor(view(idx), 5125, idx.size(), "SCALAR");
  }
  // A mesh with one primitive; returns the mesh index.
  int mesh(const nlohmann::json& attributes, int indices_accessor = -1, int mode = 4,
           const std::string& name = "") {
    nlohmann::json prim = {{"attributes", attributes}, {"mode", mode}};
    if (indices_accessor >= 0) prim["indices"] = indices_accessor;
    nlohmann::json m = {{"primitives", nlohmann::json::array({prim})}};
    if (!name.empty()) m["name"] = name;
    j["meshes"].push_back(m);
    return static_cast<int>(j["meshes"].size()) - 1;
  }
  int node(const nlohmann::json& n) {
    j["nodes"].push_back(n);
    return static_cast<int>(j["nodes"].size()) - 1;
  }
  void scene(const std::vector<int>& roots) {
    j["scenes"] = nlohmann::json::array({{{"nodes", roots}}});
    j["scene"] = 0;
  }
  // Writes name.gltf + name.bin into dir; returns the .gltf path.
  std::string writeGltf(const TempDir& dir, const std::string& name) {
    nlohmann::json out = j;
    if (!bin.empty()) out["buffers"] = nlohmann::json::array({{{"byteLength", bin.size()}, {"uri", name + ".bin"}}});
    dir.write(name + ".bin", bin);
    return dir.write(name + ".gltf", out.dump());
  }
  std::vector<std::uint8_t> glb() const {
    nlohmann::json out = j;
    std::vector<std::uint8_t> b = bin;
    while (b.size() % 4 != 0) b.push_back(0);
    if (!b.empty()) out["buffers"] = nlohmann::json::array({{{"byteLength", b.size()}}});
    std::string js = out.dump();
    while (js.size() % 4 != 0) js.push_back(' ');
    std::vector<std::uint8_t> r;
    auto u32 = [&](std::uint32_t v) {
      for (int i = 0; i < 4; ++i) r.push_back(static_cast<std::uint8_t>(v >> (8 * i)));
    };
    const std::uint32_t total = static_cast<std::uint32_t>(12 + 8 + js.size() + (b.empty() ? 0 : 8 + b.size()));
    r.insert(r.end(), {'g', 'l', 'T', 'F'});
    u32(2);
    u32(total);
    u32(static_cast<std::uint32_t>(js.size()));
    u32(0x4E4F534A);
    r.insert(r.end(), js.begin(), js.end());
    if (!b.empty()) {
      u32(static_cast<std::uint32_t>(b.size()));
      u32(0x004E4942);
      r.insert(r.end(), b.begin(), b.end());
    }
    return r;
  }
};

// Unit right triangle in the z=0 plane plus a second one: a quad [0,1]^2.
const std::vector<float> kQuad = {0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0};
const std::vector<std::uint32_t> kQuadIdx = {0, 1, 2, 0, 2, 3};

Gltf quadGltf() {
  Gltf g;
  const int pos = g.positions(kQuad);
  const int idx = g.indices(kQuadIdx);
  const int m = g.mesh({{"POSITION", pos}}, idx, 4, "quad");
  g.scene({g.node({{"mesh", m}})});
  return g;
}

void expectNear3(const std::array<float, 3>& a, double x, double y, double z, double tol = 1e-5) {
  EXPECT_NEAR(a[0], x, tol);
  EXPECT_NEAR(a[1], y, tol);
  EXPECT_NEAR(a[2], z, tol);
}

// ---- Dispatch --------------------------------------------------------------------------------

TEST(ImportDispatch, ExtensionsAreCaseInsensitive) {
  EXPECT_TRUE(svo::bake::isSupportedExtension("a/b/model.OBJ"));
  EXPECT_TRUE(svo::bake::isSupportedExtension("x.GlB"));
  EXPECT_TRUE(svo::bake::isSupportedExtension("x.gltf"));
  EXPECT_TRUE(svo::bake::isSupportedExtension("x.Stl"));
  EXPECT_FALSE(svo::bake::isSupportedExtension("x.fbx"));
  EXPECT_FALSE(svo::bake::isSupportedExtension("noext"));
  EXPECT_EQ(svo::bake::supportedImportExtensions().size(), 6u);
}

TEST(ImportDispatch, UnknownExtensionIsUnsupportedAndNamesFileAndExtension) {
  TempDir dir;
  const std::string p = dir.write("model.fbx", std::string("whatever"));
  expectError(p, ErrorCode::Unsupported, "'.fbx'");
  expectError(dir.write("noextension", std::string("x")), ErrorCode::Unsupported);
}

TEST(ImportDispatch, MissingFileAndDirectoryAreIoErrors) {
  TempDir dir;
  expectError(dir.file("does_not_exist.obj"), ErrorCode::IoError);
  expectError(dir.file("does_not_exist.glb"), ErrorCode::IoError);
  fs::create_directories(dir.file("folder.gltf"));
  expectError(dir.file("folder.gltf"), ErrorCode::IoError, "directory");
}

TEST(ImportDispatch, EmptyFilesAreInvalidInput) {
  TempDir dir;
  for (const char* name : {"e.obj", "e.ply", "e.off", "e.stl", "e.gltf", "e.glb"}) {
    SCOPED_TRACE(name);
    expectError(dir.write(name, std::string()), ErrorCode::InvalidInput, "empty");
  }
}

TEST(ImportDispatch, PngRenamedToMeshExtensionsIsInvalidInput) {
  REQUIRE_MODELS();
  TempDir dir;
  const auto png = readBytes(model("glTF2/BoxTextured-glTF/CesiumLogoFlat.png"));
  ASSERT_GT(png.size(), 100u);
  for (const char* name : {"img.obj", "img.ply", "img.off", "img.stl", "img.gltf", "img.glb"}) {
    SCOPED_TRACE(name);
    expectError(dir.write(name, png), ErrorCode::InvalidInput);
  }
}

TEST(ImportDispatch, GarbageTextIsInvalidInputInEveryFormat) {
  TempDir dir;
  const std::string text = "hello world\nthis is not a mesh\n1 2 3\n";
  for (const char* name : {"t.obj", "t.ply", "t.off", "t.stl", "t.gltf", "t.glb"}) {
    SCOPED_TRACE(name);
    expectError(dir.write(name, text), ErrorCode::InvalidInput);
  }
}

// ---- OpenMesh formats -----------------------------------------------------------------------

TEST(ImportOpenMesh, ObjBox) {
  REQUIRE_MODELS();
  const Scene s = importOk(model("OBJ/box.obj"));
  ASSERT_EQ(s.parts.size(), 1u);
  EXPECT_EQ(s.stats.triangles, 12u);  // 6 quads, fan triangulated
  EXPECT_EQ(s.stats.meshes, 1u);
  EXPECT_EQ(s.stats.scene_nodes, 0u);
  EXPECT_EQ(s.parts[0].positions.size(), 8u);
  expectNear3(s.bounds_min, -0.5, -0.5, -0.5);
  expectNear3(s.bounds_max, 0.5, 0.5, 0.5);
}

TEST(ImportOpenMesh, ObjVertexColoursAreConvertedToLinear) {
  REQUIRE_MODELS();
  const Scene s = importOk(model("OBJ/cube_with_vertexcolors.obj"));
  ASSERT_EQ(s.parts.size(), 1u);
  const auto& part = s.parts[0];
  ASSERT_EQ(part.colors.size(), part.positions.size());
  EXPECT_EQ(s.stats.triangles, 12u);
  // Vertex 0 is "v 0 0 0 0.48627 0.43137 0.47059": sRGB values, converted to linear
  // ((c + 0.055) / 1.055)^2.4.
  ASSERT_FALSE(part.positions.empty());
  expectNear3(part.positions[0], 0, 0, 0);
  EXPECT_NEAR(part.colors[0][0], 0.20155, 1e-4);
  EXPECT_NEAR(part.colors[0][1], 0.15593, 1e-4);
  EXPECT_NEAR(part.colors[0][2], 0.18782, 1e-4);
  EXPECT_FLOAT_EQ(part.colors[0][3], 1.0f);
}

TEST(ImportOpenMesh, PlyAsciiAndBinaryAgree) {
  REQUIRE_MODELS();
  const Scene a = importOk(model("PLY/cube.ply"));
  const Scene b = importOk(model("PLY/cube_binary.ply"));
  EXPECT_EQ(a.stats.triangles, 12u);
  EXPECT_EQ(b.stats.triangles, a.stats.triangles);
  for (int k = 0; k < 3; ++k) {
    EXPECT_FLOAT_EQ(a.bounds_min[k], b.bounds_min[k]);
    EXPECT_FLOAT_EQ(a.bounds_max[k], b.bounds_max[k]);
  }
}

TEST(ImportOpenMesh, PlyFloatColours) {
  REQUIRE_MODELS();
  const Scene s = importOk(model("PLY/float-color.ply"));
  ASSERT_EQ(s.parts.size(), 1u);
  EXPECT_FALSE(s.parts[0].colors.empty());
  EXPECT_GT(s.stats.triangles, 0u);
}

TEST(ImportOpenMesh, OffAndStl) {
  REQUIRE_MODELS();
  const Scene off = importOk(model("OFF/Cube.off"));
  EXPECT_EQ(off.stats.triangles, 12u);
  const Scene tri = importOk(model("STL/triangle.stl"));
  EXPECT_EQ(tri.stats.triangles, 1u);
  const Scene a = importOk(model("STL/Spider_ascii.stl"));
  const Scene b = importOk(model("STL/Spider_binary.stl"));
  EXPECT_GT(a.stats.triangles, 1000u);
  EXPECT_EQ(a.stats.triangles + a.stats.degenerate_triangles,
            b.stats.triangles + b.stats.degenerate_triangles);
}

TEST(ImportOpenMesh, SameModelInFourFormatsAgrees) {
  REQUIRE_MODELS();
  // Wuson.ply's header has a Blender banner line without "comment", which OpenMesh skips.
  const Scene ply = importOk(model("PLY/Wuson.ply"));
  const Scene off = importOk(model("OFF/Wuson.off"));
  const Scene obj = importOk(model("OBJ/WusonOBJ.obj"));
  const Scene stl = importOk(model("STL/Wuson.stl"));
  for (const Scene* s : {&ply, &off, &obj, &stl}) {
    EXPECT_EQ(s->stats.triangles, 3732u);
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(s->bounds_min[k], ply.bounds_min[k], 1e-3);
      EXPECT_NEAR(s->bounds_max[k], ply.bounds_max[k], 1e-3);
    }
  }
}

TEST(ImportOpenMesh, MalformedOpenMeshFilesAreInvalidInput) {
  REQUIRE_MODELS();
  expectError(model("OFF/invalid.off"), ErrorCode::InvalidInput);
  expectError(model("OBJ/point_cloud.obj"), ErrorCode::InvalidInput, "no faces");
  expectError(model("PLY/points.ply"), ErrorCode::InvalidInput);
}

TEST(ImportOpenMesh, TruncatedBinaryStlIsInvalidInput) {
  REQUIRE_MODELS();
  TempDir dir;
  const auto bytes = readBytes(model("STL/Spider_binary.stl"));
  ASSERT_GT(bytes.size(), 200u);
  for (std::size_t len : {std::size_t{10}, std::size_t{83}, std::size_t{84 + 25}, bytes.size() - 1}) {
    SCOPED_TRACE(len);
    expectError(dir.write("cut.stl", std::vector<std::uint8_t>(bytes.begin(), bytes.begin() + static_cast<std::ptrdiff_t>(len))),
                ErrorCode::InvalidInput);
  }
}

TEST(ImportOpenMesh, EveryTruncationFailsCleanlyOrKeepsAValidPrefix) {
  REQUIRE_MODELS();
  TempDir dir;
  for (const char* f : {"PLY/cube_binary.ply", "PLY/cube.ply", "OFF/Cube.off", "OBJ/box.obj", "STL/triangle.stl"}) {
    SCOPED_TRACE(f);
    const auto bytes = readBytes(model(f));
    const std::string name = std::string("cut") + fs::path(f).extension().string();
    for (std::size_t len = 0; len < bytes.size(); ++len) {
      Scene s;
      const std::string p = dir.write(name, std::vector<std::uint8_t>(bytes.begin(), bytes.begin() + static_cast<std::ptrdiff_t>(len)));
      const auto err = importScene(p, &s);
      if (err) {
        EXPECT_EQ(err.code, ErrorCode::InvalidInput) << len << ": " << err.message;
        EXPECT_NE(err.message.find(p), std::string::npos);
      } else {
        // Text formats cut inside the face list leave a valid prefix of the faces.
        EXPECT_LE(s.stats.triangles, 12u);
        EXPECT_GT(s.stats.triangles, 0u);
      }
    }
  }
}

TEST(ImportOpenMesh, DegenerateTrianglesAreDroppedAndCounted) {
  TempDir dir;
  const std::string some = dir.write("some.obj",
                                     "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 2 0 0\n"
                                     "f 1 2 3\nf 1 2 4\n");  // second one is collinear
  const Scene s = importOk(some);
  EXPECT_EQ(s.stats.triangles, 1u);
  EXPECT_EQ(s.stats.degenerate_triangles, 1u);
  EXPECT_TRUE(hasWarning(s, "degenerate")) << allWarnings(s);
  EXPECT_EQ(s.parts[0].positions.size(), 3u);  // the unused vertex 4 is compacted away
  expectNear3(s.bounds_max, 1, 1, 0);

  const std::string all = dir.write("all.obj", "v 0 0 0\nv 1 1 1\nv 2 2 2\nv 3 3 3\nf 1 2 3\nf 2 3 4\n");
  expectError(all, ErrorCode::InvalidInput, "no non-degenerate triangles");
}

TEST(ImportOpenMesh, HugeAndNonFiniteCoordinatesAreRejected) {
  TempDir dir;
  expectError(dir.write("big.obj", "v 1e30 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\n"), ErrorCode::InvalidInput,
              "1e15");
  // 1e14 is inside the documented range.
  const Scene s = importOk(dir.write("ok.obj", "v 1e14 0 0\nv 0 1e14 0\nv 0 0 1e14\nf 1 2 3\n"));
  EXPECT_FLOAT_EQ(s.bounds_max[0], 1e14f);
  // An ASCII STL with a NaN coordinate ("nan" or an overflowing literal, depending on the parser).
  const std::string nan_stl = dir.write("nan.stl",
                                        "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\n"
                                        "vertex 1 0 0\nvertex 1e400 1 0\nendloop\nendfacet\nendsolid t\n");
  Scene n;
  const auto err = importScene(nan_stl, &n);
  EXPECT_EQ(err.code, ErrorCode::InvalidInput) << err.message;
}

// ---- glTF: sample models ----------------------------------------------------------------------

void checkBoxTextured(const Scene& s, int wrap_s, int wrap_t) {
  EXPECT_EQ(s.stats.triangles, 12u);
  EXPECT_EQ(s.stats.degenerate_triangles, 0u);
  EXPECT_EQ(s.stats.scene_nodes, 2u);
  EXPECT_EQ(s.stats.meshes, 1u);
  EXPECT_EQ(s.stats.textures, 1u);
  ASSERT_EQ(s.parts.size(), 1u);
  ASSERT_EQ(s.textures.size(), 1u);
  ASSERT_EQ(s.materials.size(), 1u);
  const auto& tex = s.textures[0];
  EXPECT_EQ(tex.width, 211);
  EXPECT_EQ(tex.height, 211);
  EXPECT_EQ(tex.rgba.size(), 211u * 211u * 4u);
  EXPECT_EQ(tex.wrap_s, wrap_s);
  EXPECT_EQ(tex.wrap_t, wrap_t);
  EXPECT_EQ(s.materials[0].texture, 0);
  EXPECT_EQ(s.materials[0].name, "Texture");
  const auto& part = s.parts[0];
  EXPECT_EQ(part.material, 0);
  EXPECT_EQ(part.uvs.size(), part.positions.size());
  EXPECT_EQ(part.normals.size(), part.positions.size());
  EXPECT_EQ(part.name, "mesh 'Mesh' primitive 0");
  expectNear3(s.bounds_min, -0.5, -0.5, -0.5);
  expectNear3(s.bounds_max, 0.5, 0.5, 0.5);
  // The root matrix maps y to -z: every normal stays axis aligned and unit length.
  for (const auto& n : part.normals) {
    EXPECT_NEAR(std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]), 1.0, 1e-5);
  }
  // The image is not blank (the Cesium logo has several colours).
  std::size_t differing = 0;
  for (std::size_t i = 4; i < tex.rgba.size(); i += 4)
    if (std::memcmp(&tex.rgba[i], &tex.rgba[0], 3) != 0) ++differing;
  EXPECT_GT(differing, 1000u);
}

TEST(ImportGltf, BoxTexturedExternalEmbeddedAndBinaryAgree) {
  REQUIRE_MODELS();
  const Scene ext = importOk(model("glTF2/BoxTextured-glTF/BoxTextured.gltf"));
  const Scene emb = importOk(model("glTF2/BoxTextured-glTF-Embedded/BoxTextured.gltf"));
  const Scene glb = importOk(model("glTF2/BoxTextured-glTF-Binary/BoxTextured.glb"));
  checkBoxTextured(ext, 33648, 33071);  // this copy's sampler: MIRRORED_REPEAT, CLAMP_TO_EDGE
  checkBoxTextured(emb, 10497, 10497);  // REPEAT
  checkBoxTextured(glb, 10497, 10497);
  if (HasFatalFailure()) return;
  EXPECT_EQ(ext.textures[0].rgba, glb.textures[0].rgba);
  EXPECT_EQ(ext.textures[0].rgba, emb.textures[0].rgba);
  EXPECT_EQ(ext.parts[0].positions, glb.parts[0].positions);
  EXPECT_EQ(ext.parts[0].triangles, glb.parts[0].triangles);
}

TEST(ImportGltf, NodeHierarchySample2CylinderEngine) {
  REQUIRE_MODELS();
  const Scene s = importOk(model("glTF2/2CylinderEngine-glTF-Binary/2CylinderEngine.glb"));
  // Reference values from an independent Python reader of the same file (nodes depth first,
  // matrix or TRS composed down the hierarchy, bounds of all indexed vertices).
  EXPECT_EQ(s.stats.scene_nodes, 82u);
  EXPECT_EQ(s.stats.meshes, 67u);
  EXPECT_EQ(s.stats.triangles + s.stats.degenerate_triangles, 121496u);
  EXPECT_EQ(s.parts.size(), 115u);
  EXPECT_NEAR(s.bounds_min[0], -371.69226, 1e-2);
  EXPECT_NEAR(s.bounds_min[1], -180.97156, 1e-2);
  EXPECT_NEAR(s.bounds_min[2], -139.99999, 1e-2);
  EXPECT_NEAR(s.bounds_max[0], 371.69217, 1e-2);
  EXPECT_NEAR(s.bounds_max[1], 92.04156, 1e-2);
  EXPECT_NEAR(s.bounds_max[2], 127.99999, 1e-2);
}

TEST(ImportGltf, PrimitiveModes) {
  REQUIRE_MODELS();
  const std::string dir = "glTF2/glTF-Asset-Generator/Mesh_PrimitiveMode/Mesh_PrimitiveMode_";
  // 00-03 and 07-10 are points and lines only: skipped with a warning, hence no triangles.
  for (const char* n : {"00", "01", "02", "03", "07", "08", "09", "10"}) {
    SCOPED_TRACE(n);
    expectError(model(dir + n + ".gltf"), ErrorCode::InvalidInput, "no non-degenerate triangles");
  }
  // 04/11 strips, 05/12 fans, 06/13/14/15 triangle lists: each draws one quad (2 triangles).
  for (const char* n : {"04", "05", "06", "11", "12", "13", "14", "15"}) {
    SCOPED_TRACE(n);
    const Scene s = importOk(model(dir + n + ".gltf"));
    EXPECT_EQ(s.stats.triangles, 2u);
    EXPECT_EQ(s.stats.degenerate_triangles, 0u);
    expectNear3(s.bounds_min, -0.5, -0.5, 0.0);
    expectNear3(s.bounds_max, 0.5, 0.5, 0.0);
  }
}

TEST(ImportGltf, PointsPrimitiveWarningNamesMeshAndPrimitive) {
  TempDir dir;
  Gltf g;
  const int pos = g.positions(kQuad);
  const int idx = g.indices(kQuadIdx);
  nlohmann::json prims = nlohmann::json::array(
      {{{"attributes", {{"POSITION", pos}}}, {"mode", 0}}, {{"attributes", {{"POSITION", pos}}}, {"indices", idx}}});
  g.j["meshes"].push_back({{"name", "mixed"}, {"primitives", prims}});
  g.scene({g.node({{"mesh", 0}})});
  const Scene s = importOk(g.writeGltf(dir, "modes"));
  EXPECT_EQ(s.stats.triangles, 2u);
  EXPECT_TRUE(hasWarning(s, "mesh 'mixed' primitive 0: mode POINTS")) << allWarnings(s);
  ASSERT_EQ(s.parts.size(), 1u);
  EXPECT_EQ(s.parts[0].name, "mesh 'mixed' primitive 1");
}

struct Malformed {
  const char* file;
  ErrorCode code;
  const char* needle;
};

TEST(ImportGltf, MalformedSampleModelsFailCleanly) {
  REQUIRE_MODELS();
  const Malformed cases[] = {
      {"glTF2/BoxWithInfinites-glTF-Binary/BoxWithInfinites.glb", ErrorCode::InvalidInput, "non-finite"},
      {"glTF2/IndexOutOfRange/IndexOutOfRange.gltf", ErrorCode::InvalidInput, "out of range"},
      {"glTF2/IndexOutOfRange/AllIndicesOutOfRange.gltf", ErrorCode::InvalidInput, "out of range"},
      {"glTF2/MissingBin/BoxTextured.gltf", ErrorCode::IoError, "BoxTextured0.bin"},
      {"glTF2/RecursiveNodes/RecursiveNodes.gltf", ErrorCode::InvalidInput, "node"},
      {"glTF2/SchemaFailures/sceneWrongType.gltf", ErrorCode::InvalidInput, "scene: must be a non-negative integer"},
      {"glTF2/TestNoRootNode/NoScene.gltf", ErrorCode::InvalidInput, "scene"},
      {"glTF2/TestNoRootNode/SceneWithoutNodes.gltf", ErrorCode::InvalidInput, "no non-degenerate triangles"},
      // tinygltf reads these as if the wrong-typed property were absent; the schema pre-pass
      // rejects them.
      {"glTF2/wrongTypes/badArray.gltf", ErrorCode::InvalidInput, "meshes[0].primitives"},
      {"glTF2/wrongTypes/badNumber.gltf", ErrorCode::InvalidInput, "materials[0].normalTexture"},
      {"glTF2/wrongTypes/badObject.gltf", ErrorCode::InvalidInput, "materials[0].pbrMetallicRoughness: must be an object"},
      {"glTF2/wrongTypes/badString.gltf", ErrorCode::InvalidInput, "scenes[0].name: must be a string"},
      {"glTF2/wrongTypes/badUint.gltf", ErrorCode::InvalidInput, "baseColorTexture.index"},
      {"glTF2/wrongTypes/badExtension.gltf", ErrorCode::InvalidInput, "KHR_texture_transform: must be an object"},
      {"glTF2/draco/2CylinderEngine.gltf", ErrorCode::Unsupported, "KHR_draco_mesh_compression"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.file);
    expectError(model(c.file), c.code, c.needle);
  }
}

TEST(ImportGltf, IncorrectVertexArraysIsInvalidInput) {
  REQUIRE_MODELS();
  // The first primitive is non-indexed with 35 vertices, which is not a whole number of triangles.
  expectError(model("glTF2/IncorrectVertexArrays/Cube.gltf"), ErrorCode::InvalidInput,
              "mesh 'TruncatedCube' primitive 0: vertex count (non-indexed) 35 is not a multiple of 3");
}

TEST(ImportGltf, BadNormalsAreDroppedWithAWarning) {
  REQUIRE_MODELS();
  const Scene s = importOk(model("glTF2/BoxBadNormals-glTF-Binary/BoxBadNormals.glb"));
  EXPECT_EQ(s.stats.triangles, 12u);
  // Four of its normals are zero: the part keeps no normals (the voxelizer uses face normals).
  EXPECT_TRUE(hasWarning(s, "mesh 'Mesh' primitive 0: 4 normals are zero or non-finite")) << allWarnings(s);
  ASSERT_EQ(s.parts.size(), 1u);
  EXPECT_TRUE(s.parts[0].normals.empty());
  for (const auto& p : s.parts) {
    for (const auto& n : p.normals) {
      EXPECT_NEAR(std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]), 1.0, 1e-5);
    }
  }
}

// ---- glTF: generated cases -----------------------------------------------------------------

TEST(ImportGltfGenerated, HierarchyWithTrsAndMatrixMatchesHandComputedWorldPositions) {
  TempDir dir;
  Gltf g;
  const int pos = g.positions({1, 0, 0, 0, 1, 0, 0, 0, 1});  // one triangle
  const int m = g.mesh({{"POSITION", pos}}, -1, 4, "tri");
  // child: translation (0,0,5), rotation 90 degrees about z (x->y, y->-x), scale 2.
  const double s = std::sqrt(0.5);
  const int child = g.node({{"mesh", m}, {"translation", {0, 0, 5}}, {"rotation", {0, 0, s, s}}, {"scale", {2, 2, 2}}});
  // root: matrix = translation (10, 0, 0), column-major.
  const int root = g.node({{"children", {child}}, {"matrix", {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 10, 0, 0, 1}}});
  // A second root instancing the same mesh untransformed.
  const int plain = g.node({{"mesh", m}});
  g.scene({root, plain});
  const Scene sc = importOk(g.writeGltf(dir, "tree"));
  EXPECT_EQ(sc.stats.scene_nodes, 3u);
  EXPECT_EQ(sc.stats.meshes, 2u);
  ASSERT_EQ(sc.parts.size(), 2u);
  // world = T(10,0,0) * T(0,0,5) * Rz(90) * S(2):
  //   (1,0,0) -> (0,2,0) -> (10,2,5); (0,1,0) -> (-2,0,0) -> (8,0,5); (0,0,1) -> (0,0,2) -> (10,0,7)
  const auto& p = sc.parts[0].positions;
  ASSERT_EQ(p.size(), 3u);
  expectNear3(p[0], 10, 2, 5);
  expectNear3(p[1], 8, 0, 5);
  expectNear3(p[2], 10, 0, 7);
  const auto& q = sc.parts[1].positions;
  expectNear3(q[0], 1, 0, 0);
  expectNear3(q[2], 0, 0, 1);
  expectNear3(sc.bounds_min, 0, 0, 0);
  expectNear3(sc.bounds_max, 10, 2, 7);
}

TEST(ImportGltfGenerated, NormalsUseInverseTransposeAndMirroringFlipsWinding) {
  TempDir dir;
  Gltf g;
  const int pos = g.positions(kQuad);
  const float r = std::sqrt(0.5f);
  const int nrm = g.accessor(g.view(std::vector<float>{r, r, 0, r, r, 0, r, r, 0, r, r, 0}), 5126, 4, "VEC3");
  const int idx = g.indices(kQuadIdx);
  const int m = g.mesh({{"POSITION", pos}, {"NORMAL", nrm}}, idx);
  g.scene({g.node({{"mesh", m}, {"scale", {2, 1, 1}}}), g.node({{"mesh", m}, {"scale", {-1, 1, 1}}})});
  const Scene s = importOk(g.writeGltf(dir, "normals"));
  ASSERT_EQ(s.parts.size(), 2u);
  // Non-uniform scale (2,1,1): inverse transpose scales the normal by (1/2, 1, 1).
  const double len = std::sqrt(0.25 + 1.0);
  expectNear3(s.parts[0].normals[0], 0.5 / len, 1.0 / len, 0.0);
  // Mirror in x: normal (r,r,0) -> (-r,r,0); triangles reversed so the front face stays front.
  expectNear3(s.parts[1].normals[0], -r, r, 0.0);
  EXPECT_EQ(s.parts[0].triangles[0][1], s.parts[1].triangles[0][2]);
  EXPECT_EQ(s.parts[0].triangles[0][2], s.parts[1].triangles[0][1]);
}

TEST(ImportGltfGenerated, VertexColoursFloatUbyteUshortAreLinearRgba) {
  TempDir dir;
  Gltf g;
  const int pos = g.positions(kQuad);
  const int idx = g.indices(kQuadIdx);
  const int cf = g.accessor(g.view(std::vector<float>{0.25f, 0.5f, 1, 0, 0, 0, 1, 1, 1, 0.5f, 0.5f, 0.5f}), 5126, 4, "VEC3");
  const int cb = g.accessor(g.view(std::vector<std::uint8_t>{255, 0, 0, 51, 0, 255, 0, 255, 0, 0, 255, 255, 0, 0, 0, 0}), 5121,
                            4, "VEC4", true);
  const int cs = g.accessor(g.view(std::vector<std::uint16_t>{65535, 0, 0, 65535, 32768, 0, 0, 65535, 0, 0, 0, 0, 0, 0, 0, 0}),
                            5123, 4, "VEC4", true);
  const int m0 = g.mesh({{"POSITION", pos}, {"COLOR_0", cf}}, idx);
  const int m1 = g.mesh({{"POSITION", pos}, {"COLOR_0", cb}}, idx);
  const int m2 = g.mesh({{"POSITION", pos}, {"COLOR_0", cs}}, idx);
  g.scene({g.node({{"mesh", m0}}), g.node({{"mesh", m1}}), g.node({{"mesh", m2}})});
  const Scene s = importOk(g.writeGltf(dir, "colours"));
  ASSERT_EQ(s.parts.size(), 3u);
  const auto& f = s.parts[0].colors;
  ASSERT_EQ(f.size(), 4u);
  EXPECT_FLOAT_EQ(f[0][0], 0.25f);  // glTF colours are already linear: no conversion
  EXPECT_FLOAT_EQ(f[0][1], 0.5f);
  EXPECT_FLOAT_EQ(f[0][3], 1.0f);   // VEC3 -> alpha 1
  const auto& b = s.parts[1].colors;
  EXPECT_FLOAT_EQ(b[0][0], 1.0f);
  EXPECT_NEAR(b[0][3], 0.2f, 1e-6);  // 51/255
  EXPECT_FLOAT_EQ(b[1][1], 1.0f);
  const auto& u = s.parts[2].colors;
  EXPECT_FLOAT_EQ(u[0][0], 1.0f);
  EXPECT_NEAR(u[1][0], 32768.0 / 65535.0, 1e-6);
}

TEST(ImportGltfGenerated, BaseColorFactorAndMissingTextureFallsBackWithWarning) {
  TempDir dir;
  Gltf g = quadGltf();
  g.j["meshes"][0]["primitives"][0]["material"] = 0;
  g.j["materials"] = {{{"name", "hull"},
                       {"pbrMetallicRoughness", {{"baseColorFactor", {0.5, 0.25, 1.0, 0.75}}, {"baseColorTexture", {{"index", 0}}}}}}};
  g.j["textures"] = {{{"source", 0}}};
  g.j["images"] = {{{"uri", "missing.png"}}};
  const Scene s = importOk(g.writeGltf(dir, "mat"));
  ASSERT_EQ(s.materials.size(), 1u);
  EXPECT_FLOAT_EQ(s.materials[0].base_color[0], 0.5f);
  EXPECT_FLOAT_EQ(s.materials[0].base_color[1], 0.25f);
  EXPECT_FLOAT_EQ(s.materials[0].base_color[3], 0.75f);
  EXPECT_EQ(s.materials[0].texture, -1);
  EXPECT_EQ(s.stats.textures, 0u);
  EXPECT_TRUE(hasWarning(s, "missing.png")) << allWarnings(s);
  EXPECT_TRUE(hasWarning(s, "using the base colour")) << allWarnings(s);
}

TEST(ImportGltfGenerated, TexCoordSetSelectsTheAttribute) {
  REQUIRE_MODELS();
  TempDir dir;
  fs::copy_file(model("glTF2/BoxTextured-glTF/CesiumLogoFlat.png"), dir.file("logo.png"));
  Gltf g;
  const int pos = g.positions(kQuad);
  const int idx = g.indices(kQuadIdx);
  const int uv0 = g.accessor(g.view(std::vector<float>{0, 0, 0, 0, 0, 0, 0, 0}), 5126, 4, "VEC2");
  const int uv1 = g.accessor(g.view(std::vector<float>{0, 0, 1, 0, 1, 1, 0, 1}), 5126, 4, "VEC2");
  const int m = g.mesh({{"POSITION", pos}, {"TEXCOORD_0", uv0}, {"TEXCOORD_1", uv1}}, idx);
  g.j["meshes"][m]["primitives"][0]["material"] = 0;
  g.j["materials"] = {{{"pbrMetallicRoughness", {{"baseColorTexture", {{"index", 0}, {"texCoord", 1}}}}}}};
  g.j["textures"] = {{{"source", 0}, {"sampler", 0}}};
  g.j["samplers"] = {{{"wrapS", 33071}, {"wrapT", 10497}}};
  g.j["images"] = {{{"uri", "logo.png"}}};
  g.scene({g.node({{"mesh", m}})});
  const Scene s = importOk(g.writeGltf(dir, "uv"));
  ASSERT_EQ(s.textures.size(), 1u);
  EXPECT_EQ(s.textures[0].width, 211);
  EXPECT_EQ(s.textures[0].wrap_s, 33071);
  EXPECT_EQ(s.textures[0].wrap_t, 10497);
  ASSERT_EQ(s.parts[0].uvs.size(), 4u);
  EXPECT_FLOAT_EQ(s.parts[0].uvs[2][0], 1.0f);
  EXPECT_FLOAT_EQ(s.parts[0].uvs[2][1], 1.0f);
}

TEST(ImportGltfGenerated, SparseAccessorOverridesBaseValues) {
  TempDir dir;
  Gltf g = quadGltf();
  // Move vertex 2 from (1,1,0) to (3,4,0) through sparse data.
  const int iv = g.view(std::vector<std::uint16_t>{2, 0});
  const int vv = g.view(std::vector<float>{3, 4, 0});
  g.j["accessors"][0]["sparse"] = {{"count", 1},
                                   {"indices", {{"bufferView", iv}, {"componentType", 5123}}},
                                   {"values", {{"bufferView", vv}}}};
  const Scene s = importOk(g.writeGltf(dir, "sparse"));
  expectNear3(s.bounds_max, 3, 4, 0);

  g.j["accessors"][0]["sparse"]["indices"]["bufferView"] = g.view(std::vector<std::uint16_t>{9, 0});
  expectError(g.writeGltf(dir, "sparse_bad"), ErrorCode::InvalidInput, "sparse");
}

TEST(ImportGltfGenerated, InterleavedStrideIsHonoured) {
  TempDir dir;
  Gltf g;
  // position + 4 bytes padding per vertex: stride 16.
  std::vector<float> inter;
  for (std::size_t v = 0; v < 4; ++v) {
    inter.insert(inter.end(), {kQuad[3 * v], kQuad[3 * v + 1], kQuad[3 * v + 2], -99.0f});
  }
  const int view = g.view(inter, 16);
  const int pos = g.accessor(view, 5126, 4, "VEC3");
  const int m = g.mesh({{"POSITION", pos}}, g.indices(kQuadIdx));
  g.scene({g.node({{"mesh", m}})});
  const Scene s = importOk(g.writeGltf(dir, "stride"));
  expectNear3(s.bounds_min, 0, 0, 0);
  expectNear3(s.bounds_max, 1, 1, 0);
}

// Each mutation of a valid file must give InvalidInput naming the file, the mesh/primitive
// or item, and the reason.
TEST(ImportGltfGenerated, EveryBrokenReferenceIsInvalidInput) {
  TempDir dir;
  struct Case {
    const char* name;
    void (*mutate)(Gltf&);
    const char* needle;
  };
  const Case cases[] = {
      {"accessor_past_view", [](Gltf& g) { g.j["accessors"][0]["count"] = 5; }, "mesh 'quad' primitive 0: POSITION"},
      {"view_past_buffer", [](Gltf& g) { g.j["bufferViews"][0]["byteLength"] = 4096; }, "exceeds buffer"},
      {"bad_stride", [](Gltf& g) { g.j["bufferViews"][0]["byteStride"] = 6; }, "byteStride"},
      {"stride_too_small", [](Gltf& g) { g.j["bufferViews"][0]["byteStride"] = 8; }, "smaller than the element size"},
      {"position_ubyte", [](Gltf& g) { g.j["accessors"][0]["componentType"] = 5121; }, "componentType"},
      {"position_vec2", [](Gltf& g) { g.j["accessors"][0]["type"] = "VEC2"; }, "type VEC2"},
      {"index_float", [](Gltf& g) { g.j["accessors"][1]["componentType"] = 5126; }, "indices"},
      {"index_count_not_3n", [](Gltf& g) { g.j["accessors"][1]["count"] = 5; }, "multiple of 3"},
      {"bad_accessor_index", [](Gltf& g) { g.j["meshes"][0]["primitives"][0]["attributes"]["POSITION"] = 17; },
       "does not exist"},
      {"bad_view_index", [](Gltf& g) { g.j["accessors"][0]["bufferView"] = 9; }, "bufferView 9"},
      {"bad_mode", [](Gltf& g) { g.j["meshes"][0]["primitives"][0]["mode"] = 9; }, "mode 9"},
      {"bad_material", [](Gltf& g) { g.j["meshes"][0]["primitives"][0]["material"] = 3; }, "material 3"},
      {"bad_mesh", [](Gltf& g) { g.j["nodes"][0]["mesh"] = 4; }, "mesh 4"},
      {"bad_child", [](Gltf& g) { g.j["nodes"][0]["children"] = {7}; }, "child 7"},
      {"cycle", [](Gltf& g) { g.j["nodes"][0]["children"] = {0}; }, "node"},
      {"two_parents",
       [](Gltf& g) {
         g.j["nodes"].push_back({{"children", {0}}});
         g.j["nodes"].push_back({{"children", {0}}});
       },
       "more than one parent"},
      {"bad_scene_node", [](Gltf& g) { g.j["scenes"][0]["nodes"] = {5}; }, "node 5"},
      {"bad_default_scene", [](Gltf& g) { g.j["scene"] = 3; }, "scene"},
      {"matrix_15", [](Gltf& g) { g.j["nodes"][0]["matrix"] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 1}; },
       "matrix: must be an array of 16 numbers"},
      {"matrix_and_trs",
       [](Gltf& g) {
         g.j["nodes"][0]["matrix"] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
         g.j["nodes"][0]["scale"] = {1, 1, 1};
       },
       "both a matrix"},
      {"zero_quaternion", [](Gltf& g) { g.j["nodes"][0]["rotation"] = {0, 0, 0, 0}; }, "zero length"},
      {"count_zero", [](Gltf& g) { g.j["accessors"][0]["count"] = 0; }, ""},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.name);
    Gltf g = quadGltf();
    c.mutate(g);
    const std::string p = g.writeGltf(dir, c.name);
    expectError(p, ErrorCode::InvalidInput, c.needle);
  }
}

TEST(ImportGltfGenerated, NonFiniteAndHugePositions) {
  TempDir dir;
  {
    Gltf g;
    const int pos = g.positions({0, 0, 0, 1, 0, 0, std::numeric_limits<float>::quiet_NaN(), 1, 0});
    g.scene({g.node({{"mesh", g.mesh({{"POSITION", pos}}, -1, 4, "nan")}})});
    expectError(g.writeGltf(dir, "nan"), ErrorCode::InvalidInput, "mesh 'nan' primitive 0: POSITION 2: non-finite coordinate (nan/inf)");
  }
  {
    Gltf g;
    const int pos = g.positions({0, 0, 0, 1e30f, 0, 0, 0, 1, 0});
    g.scene({g.node({{"mesh", g.mesh({{"POSITION", pos}}, -1, 4, "huge")}})});
    expectError(g.writeGltf(dir, "huge"), ErrorCode::InvalidInput, "mesh 'huge' primitive 0: vertex 1");
  }
  {
    // Finite in the file but overflowing after the node scale.
    Gltf g;
    const int pos = g.positions({0, 0, 0, 1e20f, 0, 0, 0, 1, 0});
    g.scene({g.node({{"mesh", g.mesh({{"POSITION", pos}}, -1, 4, "scaled")}, {"scale", {1e20, 1, 1}}})});
    expectError(g.writeGltf(dir, "scaled"), ErrorCode::InvalidInput, "vertex 1");
  }
}

TEST(ImportGltfGenerated, DegenerateTrianglesCountedAndAllDegenerateIsAnError) {
  TempDir dir;
  {
    Gltf g;
    const int pos = g.positions(kQuad);
    const int idx = g.indices({0, 1, 2, 0, 2, 3, 1, 1, 2, 0, 0, 0});
    g.scene({g.node({{"mesh", g.mesh({{"POSITION", pos}}, idx)}})});
    const Scene s = importOk(g.writeGltf(dir, "some"));
    EXPECT_EQ(s.stats.triangles, 2u);
    EXPECT_EQ(s.stats.degenerate_triangles, 2u);
    EXPECT_TRUE(hasWarning(s, "degenerate")) << allWarnings(s);
  }
  {
    Gltf g;
    const int pos = g.positions({0, 0, 0, 1, 1, 1, 2, 2, 2, 5, 5, 5});
    const int idx = g.indices({0, 1, 2, 1, 2, 3});
    g.scene({g.node({{"mesh", g.mesh({{"POSITION", pos}}, idx)}})});
    expectError(g.writeGltf(dir, "all"), ErrorCode::InvalidInput, "no non-degenerate triangles");
  }
}

TEST(ImportGltfGenerated, NoSceneImportsRootNodesWithWarning) {
  TempDir dir;
  Gltf g = quadGltf();
  g.j.erase("scenes");
  g.j.erase("scene");
  const Scene s = importOk(g.writeGltf(dir, "noscene"));
  EXPECT_EQ(s.stats.triangles, 2u);
  EXPECT_TRUE(hasWarning(s, "no scenes")) << allWarnings(s);
}

TEST(ImportGltfGenerated, GlbEveryTruncationFailsCleanly) {
  TempDir dir;
  const auto glb = quadGltf().glb();
  const Scene full = importOk(dir.write("full.glb", glb));
  EXPECT_EQ(full.stats.triangles, 2u);
  for (std::size_t len = 0; len < glb.size(); ++len) {
    Scene s;
    const std::string p = dir.write("cut.glb", std::vector<std::uint8_t>(glb.begin(), glb.begin() + static_cast<std::ptrdiff_t>(len)));
    const auto err = importScene(p, &s);
    ASSERT_TRUE(err) << "length " << len;
    EXPECT_EQ(err.code, ErrorCode::InvalidInput) << len << ": " << err.message;
    EXPECT_NE(err.message.find(p), std::string::npos);
  }
}

// Every single-bit change (bit 0 turns digits into other digits, bit 7 breaks the text) of a
// valid file either imports or fails with a clean error naming the file; none may crash or hang.
void expectCleanOnEveryFlip(const TempDir& dir, const std::string& name, const std::vector<std::uint8_t>& bytes) {
  std::size_t ok = 0, failed = 0;
  for (std::size_t i = 0; i < bytes.size(); ++i) {
    for (std::uint8_t bit : {std::uint8_t{0x01}, std::uint8_t{0x80}}) {
      std::vector<std::uint8_t> b = bytes;
      b[i] = static_cast<std::uint8_t>(b[i] ^ bit);
      const std::string p = dir.write(name, b);
      Scene s;
      const auto err = importScene(p, &s);
      if (!err) {
        ++ok;
        EXPECT_GT(s.stats.triangles, 0u);
        for (int k = 0; k < 3; ++k) {
          EXPECT_TRUE(std::isfinite(s.bounds_min[k]) && std::isfinite(s.bounds_max[k]));
        }
        continue;
      }
      ++failed;
      EXPECT_TRUE(err.code == ErrorCode::InvalidInput || err.code == ErrorCode::Unsupported ||
                  err.code == ErrorCode::IoError || err.code == ErrorCode::OverBudget)
          << "byte " << i << ": " << err.message;
      EXPECT_NE(err.message.find(p), std::string::npos) << err.message;
    }
  }
  EXPECT_GT(failed, 0u);
  EXPECT_GT(ok, 0u);
}

TEST(ImportGltfGenerated, GlbEveryBitFlipIsCleanlyHandled) {
  TempDir dir;
  expectCleanOnEveryFlip(dir, "flip.glb", quadGltf().glb());
}

TEST(ImportOpenMesh, BinaryPlyEveryBitFlipIsCleanlyHandled) {
  REQUIRE_MODELS();
  TempDir dir;
  expectCleanOnEveryFlip(dir, "flip.ply", readBytes(model("PLY/cube_binary.ply")));
}

TEST(ImportGltf, SampleGlbTruncationsFailCleanly) {
  REQUIRE_MODELS();
  TempDir dir;
  const auto glb = readBytes(model("glTF2/BoxTextured-glTF-Binary/BoxTextured.glb"));
  for (std::size_t len = 0; len < glb.size(); len += 7) {
    Scene s;
    const auto err = importScene(dir.write("cut.glb", std::vector<std::uint8_t>(glb.begin(), glb.begin() + static_cast<std::ptrdiff_t>(len))), &s);
    EXPECT_EQ(err.code, ErrorCode::InvalidInput) << len << ": " << err.message;
  }
}

TEST(ImportGltfGenerated, RequiredUnsupportedExtensionIsUnsupported) {
  TempDir dir;
  Gltf g = quadGltf();
  g.j["extensionsUsed"] = {"EXT_meshopt_compression"};
  g.j["extensionsRequired"] = {"EXT_meshopt_compression"};
  expectError(g.writeGltf(dir, "ext"), ErrorCode::Unsupported, "EXT_meshopt_compression");
}

// ---- Progress, cancellation, determinism ------------------------------------------------------

class RecordingProgress : public svo::bake::Progress {
 public:
  void start(const char* stage) override { stages.push_back(stage); }
  bool poll(float f) override {
    fractions.push_back(f);
    return polls_left < 0 || polls_left-- > 0;
  }
  void end() override { ++ends; }
  void warn(const std::string& m) override { warnings.push_back(m); }
  std::vector<std::string> stages;
  std::vector<float> fractions;
  std::vector<std::string> warnings;
  int ends = 0;
  int polls_left = -1;
};

TEST(ImportProgress, StartPollEndAndWarningsForwarded) {
  TempDir dir;
  Gltf g = quadGltf();
  g.j.erase("scenes");
  g.j.erase("scene");
  const std::string p = g.writeGltf(dir, "progress");
  RecordingProgress prog;
  Scene s;
  ASSERT_FALSE(importScene(p, &s, &prog));
  ASSERT_EQ(prog.stages.size(), 1u);
  EXPECT_EQ(prog.stages[0], "import");
  EXPECT_EQ(prog.ends, 1);
  ASSERT_FALSE(prog.fractions.empty());
  for (std::size_t i = 0; i < prog.fractions.size(); ++i) {
    EXPECT_GE(prog.fractions[i], 0.0f);
    EXPECT_LE(prog.fractions[i], 1.0f);
    if (i > 0) {
      EXPECT_GE(prog.fractions[i], prog.fractions[i - 1]);
    }
  }
  EXPECT_EQ(prog.warnings, s.warnings);
}

TEST(ImportProgress, CancelGivesCancelledAndNoOutput) {
  REQUIRE_MODELS();
  for (const char* f : {"glTF2/2CylinderEngine-glTF-Binary/2CylinderEngine.glb", "STL/Spider_binary.stl"}) {
    SCOPED_TRACE(f);
    RecordingProgress prog;
    prog.polls_left = 1;
    Scene s;
    const auto err = importScene(model(f), &s, &prog);
    EXPECT_EQ(err.code, ErrorCode::Cancelled) << err.message;
    EXPECT_TRUE(s.parts.empty());
    EXPECT_EQ(prog.ends, 1);
  }
}

TEST(ImportDeterminism, SameFileSameScene) {
  REQUIRE_MODELS();
  const std::string p = model("glTF2/2CylinderEngine-glTF-Binary/2CylinderEngine.glb");
  const Scene a = importOk(p);
  const Scene b = importOk(p);
  ASSERT_EQ(a.parts.size(), b.parts.size());
  for (std::size_t i = 0; i < a.parts.size(); ++i) {
    EXPECT_EQ(a.parts[i].name, b.parts[i].name);
    EXPECT_EQ(a.parts[i].positions, b.parts[i].positions);
    EXPECT_EQ(a.parts[i].normals, b.parts[i].normals);
    EXPECT_EQ(a.parts[i].triangles, b.parts[i].triangles);
  }
  EXPECT_EQ(a.warnings, b.warnings);
  EXPECT_EQ(totalVertices(a), totalVertices(b));
}

// Concurrent imports: tests/concurrency/test_concurrent_import.cpp (run under TSan too).

}  // namespace
