// Replays every committed input of the import fuzz targets (tests/data/fuzz/fuzz_import_gltf/,
// tests/data/fuzz/fuzz_import_mesh/: what the fuzzers once crashed, leaked or aborted on)
// through the targets' own cases (tests/fuzz/import_case.h), so the normal suite and its
// ASan/UBSan run keep covering them; plus the fixed behaviour each finding led to, stated
// directly. docs/FUZZING.md lists the findings.
#include "../fuzz/import_case.h"
#include "svo/bake/brick.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <utility>
#include <vector>

namespace fs = std::filesystem;
using namespace svo;

namespace {

std::vector<std::pair<std::string, std::vector<std::uint8_t>>> committedInputs(const std::string& target) {
  std::vector<std::pair<std::string, std::vector<std::uint8_t>>> out;
  const fs::path dir = fs::path(SVO_TEST_DATA_DIR) / "fuzz" / target;
  if (!fs::is_directory(dir)) return out;
  for (const auto& e : fs::directory_iterator(dir)) {
    std::ifstream in(e.path(), std::ios::binary);
    out.emplace_back(e.path().filename().string(),
                     std::vector<std::uint8_t>(std::istreambuf_iterator<char>(in), {}));
  }
  std::sort(out.begin(), out.end());
  return out;
}

template <typename Case>
void replay(const std::string& target, Case run) {
  const auto inputs = committedInputs(target);
  ASSERT_FALSE(inputs.empty()) << "no committed inputs for " << target;
  for (const auto& [name, bytes] : inputs) {
    const fuzz::Outcome o = run(bytes.data(), bytes.size());
    EXPECT_TRUE(o.imported) << name;
    EXPECT_EQ(o.failure, "") << name;
  }
}

// Writes `text` as `name` in `dir` and imports it; *path gets the file's path.
bake::Error importText(fuzz::ScratchDir& dir, const std::string& name, const std::string& text, std::string* path,
                       bake::Scene* scene) {
  *path = dir.write(name, reinterpret_cast<const std::uint8_t*>(text.data()), text.size());
  return bake::importScene(*path, scene);
}

// A well-formed file: imports as one triangle.
void expectOneTriangle(fuzz::ScratchDir& dir, const std::string& name, const std::string& text) {
  std::string path;
  bake::Scene scene;
  const bake::Error e = importText(dir, name, text, &path, &scene);
  EXPECT_FALSE(e) << text << ": " << e.message;
  EXPECT_EQ(scene.stats.triangles, 1u) << text;
}

}  // namespace

TEST(FuzzRegressions, MeshImportInputs) { replay("fuzz_import_mesh", fuzz::importMeshCase); }

// fuzz_brick's seeds and findings (tests/fuzz/fuzz_brick.cpp's check): parseBrick refuses a file or
// accepts exactly what serializeBrick writes. The seeds must parse; the regression inputs must not.
TEST(FuzzRegressions, BrickFileInputs) {
  const auto inputs = committedInputs("fuzz_brick");
  ASSERT_FALSE(inputs.empty()) << "no committed inputs for fuzz_brick";
  for (const auto& [name, bytes] : inputs) {
    bake::BrickResult brick;
    std::uint64_t key = 0;
    std::uint32_t index = 0;
    const bake::Error e = bake::parseBrick(bytes.data(), bytes.size(), &brick, &key, &index);
    if (name.rfind("regression-", 0) == 0) {
      EXPECT_EQ(e.code, bake::ErrorCode::InvalidInput) << name;
      continue;
    }
    ASSERT_FALSE(e) << name << ": " << e.message;
    std::vector<std::uint8_t> again;
    ASSERT_FALSE(bake::serializeBrick(brick, key, index, &again)) << name;
    EXPECT_EQ(again, bytes) << name;
  }
}

TEST(FuzzRegressions, GltfImportInputs) { replay("fuzz_import_gltf", fuzz::importGltfCase); }

// fuzz_import_mesh found "f /3": OpenMesh's OBJ reader asserts (aborting the process) on a
// face vertex that gives a texture or normal index before any position index.
TEST(FuzzRegressions, ObjFaceVertexWithoutPositionIsInvalidInput) {
  fuzz::ScratchDir dir("test-obj");
  const std::string head = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\n";
  for (const std::string face : {"f /3", "f //1 1 2 3", "  f   /1/1 2/1 3/1\r"}) {
    const std::string text = head + face + "\n";
    std::string path;
    bake::Scene scene;
    const bake::Error e = importText(dir, "a.obj", text, &path, &scene);
    EXPECT_EQ(e.code, bake::ErrorCode::InvalidInput) << face;
    EXPECT_NE(e.message.find(path + ": line 6: face vertex '/"), std::string::npos) << e.message;
    EXPECT_NE(e.message.find("has no position index"), std::string::npos) << e.message;
  }
  // Every well-formed vertex reference still imports.
  for (const std::string face : {"f 1 2 3", "f 1/1 2/1 3/1", "f 1//1 2//1 3//1", "f 1/1/1 2/1/1 3/1/1", "f -3 -2 -1"}) {
    expectOneTriangle(dir, "a.obj", head + face + "\n");
  }
}

// fuzz_import_mesh found OFF files on which OpenMesh's reader, after a read fails, reuses stale
// vertex counts for every remaining face (a 45-byte file with a face count of -1 asked for
// 16 GiB; a vertex line "0 1r 0" made 3732 faces of 3205 stale indices each).
TEST(FuzzRegressions, OffBodyThatOpenMeshWouldMisreadIsInvalidInput) {
  fuzz::ScratchDir dir("test-off");
  const std::string verts = "0 0 0\n1 0 0\n0 1 0\n";
  const struct {
    std::string text, reason;
  } cases[] = {
      {"OFF\n3 1 0\n" + verts + "-1 0 1 2\n", "face 0 lists 4294967295 vertices, more than the file's 3"},
      {"OFF\n3 1 0\n" + verts + "4 0 1 2 0\n", "face 0 lists 4 vertices, more than the file's 3"},
      {"OFF\n3 2 0\n0 0 0\n1 0 0\n0 1r 0\n3 0 1 2\n3 0 1 2\n", "vertex 2: coordinate '1r' does not parse as a number"},
      {"OFF\n3 2 0\n" + verts + "3 0 1 2\nx 0 1 2\n", "face 1: no vertex count"},
      {"OFF\n3 2 0\n" + verts + "3 0 1 2\n3 0 y 2\n", "face 1: a vertex index does not parse"},
  };
  for (const auto& c : cases) {
    std::string path;
    bake::Scene scene;
    const bake::Error e = importText(dir, "a.off", c.text, &path, &scene);
    EXPECT_EQ(e.code, bake::ErrorCode::InvalidInput) << c.text;
    EXPECT_NE(e.message.find(path + ": OFF " + c.reason), std::string::npos) << e.message;
  }
  // Well-formed OFF variants still import: face colours (COFF), normals (NOFF), no trailing newline.
  const std::string wellFormed[] = {
      "OFF\n3 1 0\n" + verts + "3 0 1 2",
      "COFF\n3 1 0\n0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n0 1 0 0 0 255 255\n3 0 1 2 9 9 9 255\n",
      "NOFF\n3 1 0\n0 0 0 0 0 1\n1 0 0 0 0 1\n0 1 0 0 0 1\n3 0 1 2\n"};
  for (const std::string& text : wellFormed) expectOneTriangle(dir, "a.off", text);
}

// fuzz_import_mesh found an ASCII PLY whose vertex lines ran one line long, so OpenMesh read
// "-1.000000" as a face's vertex count (4294967295) and pushed that many stale indices; a binary
// uint count of 0xFFFFFFFF does the same. PLY is now read by our own reader (import_ply.cpp),
// which refuses such faces with the face's number.
TEST(FuzzRegressions, PlyMalformedFaceListsAreInvalidInput) {
  fuzz::ScratchDir dir("test-ply");
  const std::string head = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                           "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
                           "0 0 0\n1 0 0\n0 1 0\n";
  const struct {
    std::string face, reason;
  } cases[] = {
      {"-1 0 1 2\n", "face 0: no vertex count"},
      {"4 0 1 2 0\n", "face 0: lists 4 vertices, more than the file's 3"},
      {"3 0 1\n", "face 0: vertex index 2 is missing"},
      {"3 0 1 2.5\n", "face 0: vertex index 2 is missing or not a int"},
      {"256 0 1 2\n", "face 0: no vertex count (truncated, negative or not a uchar)"},
  };
  for (const auto& c : cases) {
    const std::string text = head + c.face;
    std::string path;
    bake::Scene scene;
    const bake::Error e = importText(dir, "a.ply", text, &path, &scene);
    EXPECT_EQ(e.code, bake::ErrorCode::InvalidInput) << c.face;
    EXPECT_NE(e.message.find(path + ": PLY " + c.reason), std::string::npos) << e.message;
  }
  const std::string bad_vertex = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                                 "property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
                                 "end_header\n0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n";
  std::string path;
  bake::Scene scene;
  const bake::Error e = importText(dir, "b.ply", bad_vertex, &path, &scene);
  EXPECT_NE(e.message.find("PLY vertex 1: non-finite coordinate (nan/inf) in property 'y'"), std::string::npos) << e.message;
  // The well-formed face still imports.
  expectOneTriangle(dir, "c.ply", head + "3 0 1 2\n");
}

namespace {
std::string le32(float f) {
  std::uint32_t u = 0;
  std::memcpy(&u, &f, 4);
  return std::string{static_cast<char>(u & 0xFF), static_cast<char>((u >> 8) & 0xFF), static_cast<char>((u >> 16) & 0xFF),
                     static_cast<char>(u >> 24)};
}
std::string le64(double d) {
  std::uint64_t u = 0;
  std::memcpy(&u, &d, 8);
  std::string s;
  for (int i = 0; i < 8; ++i) s += static_cast<char>((u >> (8 * i)) & 0xFF);
  return s;
}
}  // namespace

// CI's fuzz_import_mesh crashed inside OpenMesh's PLY header parser (a SEGV in
// _PLYReader_::can_u_read): it reads the header as a token stream, so the word 'property' on a
// line our pre-check skipped (a banner line) reached elements_.back() of an empty vector. Other
// layouts it read with the wrong offsets (face scalars before the index list, a comment just
// before end_header in a binary file, double coordinates, list properties in the vertex element,
// uint16 list counts). Our reader reads them all as the PLY format defines them.
TEST(FuzzRegressions, PlyLayoutsOpenMeshMisreadImportCorrectly) {
  fuzz::ScratchDir dir("test-ply-layouts");
  const std::string xyz = "property float x\nproperty float y\nproperty float z\n";
  // The committed crash input's shape: a banner line that names 'property' before any element.
  expectOneTriangle(dir, "banner.ply",
                    "ply\nformat ascii 1.0\nfoo property float x\nelement vertex 3\n" + xyz +
                        "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n");
  // Face scalars before the index list (the earlier out-of-memory input's layout).
  {
    std::string path;
    bake::Scene scene;
    const std::string text = "ply\nformat ascii 1.0\nelement vertex 3\n" + xyz +
                             "element face 1\nproperty float quality\nproperty list uchar int vertex_indices\n"
                             "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
                             "0 0 0\n2 0 0\n0 4 0\n-1.5 3 0 1 2 255 0 0\n";
    const bake::Error e = importText(dir, "scalars.ply", text, &path, &scene);
    ASSERT_FALSE(e) << e.message;
    ASSERT_EQ(scene.stats.triangles, 1u);
    EXPECT_FLOAT_EQ(scene.bounds_max[0], 2.0f);
    EXPECT_FLOAT_EQ(scene.bounds_max[1], 4.0f);
    ASSERT_EQ(scene.parts.size(), 1u);
    ASSERT_FALSE(scene.parts[0].colors.empty());
    EXPECT_FLOAT_EQ(scene.parts[0].colors[0][0], 1.0f);  // the face's red, sRGB 1 is linear 1
    EXPECT_FLOAT_EQ(scene.parts[0].colors[0][1], 0.0f);
  }
  // A list property in the vertex element, skipped item by item.
  expectOneTriangle(dir, "vlist.ply",
                    "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty list uchar float w\n"
                    "property float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\n"
                    "end_header\n0 2 7 7 0 0\n1 0 0 0\n0 1 9 1 0\n3 0 1 2\n");
  // Binary: double coordinates, uint16 list count, a comment right before end_header.
  {
    std::string body;
    for (double v : {0.0, 0.0, 0.0, 3.0, 0.0, 0.0, 0.0, 5.0, 0.0}) body += le64(v);
    body += std::string{3, 0} + std::string{0, 0, 0, 0} + std::string{1, 0, 0, 0} + std::string{2, 0, 0, 0};
    const std::string text = "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty double x\n"
                             "property double y\nproperty double z\nelement face 1\n"
                             "property list uint16 int vertex_indices\ncomment last line\nend_header\n" + body;
    std::string path;
    bake::Scene scene;
    const bake::Error e = importText(dir, "binary.ply", text, &path, &scene);
    ASSERT_FALSE(e) << e.message;
    EXPECT_EQ(scene.stats.triangles, 1u);
    EXPECT_FLOAT_EQ(scene.bounds_max[0], 3.0f);
    EXPECT_FLOAT_EQ(scene.bounds_max[1], 5.0f);
  }
  // Big-endian floats.
  {
    std::string body;
    for (float v : {0.0f, 0.0f, 0.0f, 6.0f, 0.0f, 0.0f, 0.0f, 1.0f, 0.0f}) {
      std::string b = le32(v);
      body += std::string(b.rbegin(), b.rend());
    }
    body += std::string{3, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 2};
    const std::string text = "ply\nformat binary_big_endian 1.0\nelement vertex 3\n" + xyz +
                             "element face 1\nproperty list uchar int vertex_indices\nend_header\n" + body;
    std::string path;
    bake::Scene scene;
    const bake::Error e = importText(dir, "be.ply", text, &path, &scene);
    ASSERT_FALSE(e) << e.message;
    EXPECT_FLOAT_EQ(scene.bounds_max[0], 6.0f);
  }
  // Elements without properties hold no data: a header of 200 of them with counts of 2^28 each
  // reads at once (a loop over their items would take minutes).
  {
    std::string empty;
    for (int i = 0; i < 200; ++i) empty += "element e" + std::to_string(i) + " 268435456\n";
    expectOneTriangle(dir, "empty-elements.ply",
                      "ply\nformat ascii 1.0\n" + empty + "element vertex 3\n" + xyz +
                          "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n");
  }
  // Headers the reader refuses, with the reason.
  const struct {
    std::string text, reason;
  } refused[] = {
      {"ply\nformat ascii 1.0\nproperty float x\nend_header\n", "PLY header: property before any element"},
      {"ply\nformat ascii 1.0\nformat ascii 1.0\nelement vertex 0\nend_header\n", "PLY header: a second format line"},
      {"ply\nformat ascii 1.0\nelement vertex 0\nelement vertex 0\nend_header\n", "a second 'vertex' element"},
      {"ply\nformat ascii 1.0\nelement vertex 1\nproperty list float int v\nend_header\n0\n", "bad list property"},
      {"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n0\n", "needs the properties x, y and z"},
      {"ply\nformat ascii 1.0\nelement face 0\nend_header\n", "has no 'vertex' element"},
      {"ply\nformat ascii 1.0\nelement vertex 1\n" + xyz + "element face 1\nproperty int n\nend_header\n0 0 0\n1\n",
       "face element has no 'vertex_indices' list property"},
  };
  for (const auto& c : refused) {
    std::string path;
    bake::Scene scene;
    const bake::Error e = importText(dir, "r.ply", c.text, &path, &scene);
    EXPECT_EQ(e.code, bake::ErrorCode::InvalidInput) << c.text;
    EXPECT_NE(e.message.find(c.reason), std::string::npos) << e.message;
    EXPECT_NE(e.message.find(path), std::string::npos) << e.message;
  }
}

// fuzz_import_gltf found a texture that is a truncated PNG: OpenImageIO leaked on libpng's
// longjmp. The importer now refuses the PNG before decoding; an image that is there but does not
// decode is InvalidInput naming the texture (docs/IMPORT.md).
TEST(FuzzRegressions, TruncatedPngTextureIsInvalidInput) {
  const auto inputs = committedInputs("fuzz_import_gltf");
  const auto it = std::find_if(inputs.begin(), inputs.end(), [](const auto& i) { return i.first == "texture-truncated-png"; });
  ASSERT_NE(it, inputs.end());
  fuzz::ScratchDir dir("test-png");
  const std::string path = dir.writeParts(fuzz::splitParts(it->second.data(), it->second.size()), "input.gltf");
  bake::Scene scene;
  const bake::Error e = bake::importScene(path, &scene);
  EXPECT_EQ(e.code, bake::ErrorCode::InvalidInput) << e.message;
  EXPECT_NE(e.message.find(path + ": "), std::string::npos) << e.message;
  EXPECT_NE(e.message.find("texture 0"), std::string::npos) << e.message;
  EXPECT_NE(e.message.find("PNG data truncated"), std::string::npos) << e.message;
}
