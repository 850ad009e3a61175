// svo-bake against everything that can go wrong (docs/BAKE.md, "Reliability"): every
// deliberately malformed model of Debian's assimp-testmodels and generated malformed inputs,
// each with its documented exit code, a message naming the file and the reason, and no output or
// temporary file left; SIGKILL at several moments while an existing output is overwritten
// (the previous file survives byte-identical, or the new one is complete); SIGINT and SIGTERM
// during voxelization; byte-identical output for -j 1, 2 and 8 on real meshes.
#include <gtest/gtest.h>

#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstring>
#include <dirent.h>
#include <fstream>
#include <limits>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "bake_cli_util.h"
#include "svo/format/format.h"

using namespace svo::bake::clitest;

namespace {

void writeText(const std::string& path, const std::string& text) {
  std::ofstream f(path, std::ios::binary);
  f.write(text.data(), static_cast<std::streamsize>(text.size()));
}

void writeBytes(const std::string& path, const std::vector<std::uint8_t>& b) {
  std::ofstream f(path, std::ios::binary);
  f.write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(b.size()));
}

void put32(std::vector<std::uint8_t>* b, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) b->push_back(static_cast<std::uint8_t>(v >> (8 * i)));
}
void putFloat(std::vector<std::uint8_t>* b, float f) {
  std::uint32_t v = 0;
  std::memcpy(&v, &f, 4);
  put32(b, v);
}

// A binary STL: `count` in the header, the given triangles (9 floats each) after it.
std::vector<std::uint8_t> binaryStl(std::uint32_t count, const std::vector<std::array<float, 9>>& tris) {
  std::vector<std::uint8_t> b(80, 0);
  put32(&b, count);
  for (const auto& t : tris) {
    for (float n : {0.0f, 0.0f, 1.0f}) putFloat(&b, n);
    for (float v : t) putFloat(&b, v);
    b.push_back(0);
    b.push_back(0);
  }
  return b;
}

// A one-triangle glTF with its buffer embedded; `count` is the POSITION accessor's count and
// `image` (if not empty) the URI of a base colour texture.
std::string gltfTriangle(std::uint64_t count, const std::string& image) {
  // 9 floats (0,0,0 1,0,0 0,1,0) and 6 UV floats, base64 of their little-endian bytes.
  const std::string pos = "AAAAAAAAAAAAAAAAAACAPwAAAAAAAAAAAAAAAAAAgD8AAAAA";
  const std::string uv = "AAAAAAAAAAAAAIA/AAAAAAAAAAAAAIA/";
  std::string g = R"({"asset":{"version":"2.0"},"scene":0,"scenes":[{"nodes":[0]}],"nodes":[{"mesh":0}],)";
  g += R"("meshes":[{"primitives":[{"attributes":{"POSITION":0)";
  if (!image.empty()) g += R"(,"TEXCOORD_0":1},"material":0}]}],)";
  else g += R"(}}]}],)";
  g += R"("buffers":[{"byteLength":36,"uri":"data:application/octet-stream;base64,)" + pos + R"("})";
  if (!image.empty()) g += R"(,{"byteLength":24,"uri":"data:application/octet-stream;base64,)" + uv + R"("})";
  g += R"(],"bufferViews":[{"buffer":0,"byteLength":36})";
  if (!image.empty()) g += R"(,{"buffer":1,"byteLength":24})";
  g += R"(],"accessors":[{"bufferView":0,"componentType":5126,"count":)" + std::to_string(count) +
       R"(,"type":"VEC3","min":[0,0,0],"max":[1,1,0]})";
  if (!image.empty()) g += R"(,{"bufferView":1,"componentType":5126,"count":3,"type":"VEC2"})";
  g += "]";
  if (!image.empty()) {
    g += R"(,"materials":[{"pbrMetallicRoughness":{"baseColorTexture":{"index":0}}}],)";
    g += R"("textures":[{"source":0}],"images":[{"uri":")" + image + R"("}])";
  }
  return g + "}";
}

struct Case {
  std::string what;    // why the input is malformed (for failure messages)
  std::string input;
  int code;            // documented exit code
  std::string reason;  // a substring of the message that gives the reason
  std::vector<std::string> args{"--resolution", "16"};
  std::string output{};  // default: <tmp>/corpus.svo
};

// Checks one finished case: exit code, a message naming the input (or, for output errors, the
// output) and the reason, and nothing left where the output would go.
void checkCase(const Case& c, const std::string& out, const Result& r) {
  SCOPED_TRACE(c.what + ": " + c.input);
  EXPECT_EQ(r.code, c.code) << r.err;
  const std::string named = c.code == 2 && !c.output.empty() ? out : c.input;
  if (c.code != 1) {
    EXPECT_NE(r.err.find("svo-bake error: " + named), std::string::npos) << "message does not name " << named
                                                                        << ":\n" << r.err;
  }
  EXPECT_NE(r.err.find(c.reason), std::string::npos) << "reason '" << c.reason << "' missing:\n" << r.err;
  struct stat st {};
  if (::stat(out.c_str(), &st) == 0 && S_ISDIR(st.st_mode)) return;  // the output named a directory
  if (out.rfind(tmpDir(), 0) == 0) expectNoOutput(out);
  else EXPECT_FALSE(exists(out)) << out;
}

// Runs the cases four at a time (svo-bake's start-up, about 0.5-1 s of dynamic linking, dominates
// each case), each with its own output name, then checks them in order.
void runCases(const std::vector<Case>& cases) {
  std::vector<Result> results(cases.size());
  std::vector<std::string> outs(cases.size());
  for (std::size_t i = 0; i < cases.size(); ++i) {
    outs[i] = cases[i].output.empty() ? tmpDir() + "/corpus" + std::to_string(i) + ".svo" : cases[i].output;
  }
  std::atomic<std::size_t> next{0};
  std::vector<std::thread> workers;
  for (int w = 0; w < 4; ++w) {
    workers.emplace_back([&] {
      for (std::size_t i; (i = next.fetch_add(1)) < cases.size();) {
        std::vector<std::string> args{cases[i].input, "-o", outs[i]};
        args.insert(args.end(), cases[i].args.begin(), cases[i].args.end());
        results[i] = runBake(args);
      }
    });
  }
  for (auto& t : workers) t.join();
  for (std::size_t i = 0; i < cases.size(); ++i) checkCase(cases[i], outs[i], results[i]);
}

class BakeCorpus : public BakeCli {
 protected:
  void SetUp() override {
    BakeCli::SetUp();
    if (!IsSkipped() && !exists(kModels + "/invalid")) GTEST_SKIP() << kModels << " is absent";
  }
};

}  // namespace

// Every deliberately malformed model of assimp-testmodels (docs/BAKE.md lists them and why
// the other names that sound malformed are not), in the formats svo-bake reads and in the
// others (which it refuses by extension, exit 5).
TEST_F(BakeCorpus, AssimpMalformedModelsFailCleanly) {
  const std::string m = kModels + "/";
  std::vector<Case> cases = {
      {"vertex count 353535235358 in a 309-byte file", m + "invalid/OutOfMemory.off", 3, "OFF truncated"},
      {"empty", m + "invalid/empty.obj", 3, "file is empty"},
      {"empty", m + "invalid/empty.off", 3, "file is empty"},
      {"empty", m + "invalid/empty.ply", 3, "file is empty"},
      {"non-numeric vertex count", m + "OFF/invalid.off", 3, "'0.1' is not a count"},
      {"index 255 of 24 vertices", m + "glTF2/IndexOutOfRange/IndexOutOfRange.gltf", 3, "out of range for 24 vertices"},
      {"every index out of range", m + "glTF2/IndexOutOfRange/AllIndicesOutOfRange.gltf", 3, "out of range for 24 vertices"},
      {"infinite positions", m + "glTF2/BoxWithInfinites-glTF-Binary/BoxWithInfinites.glb", 3, "non-finite coordinate"},
      {"external buffer missing", m + "glTF2/MissingBin/BoxTextured.gltf", 2, "BoxTextured0.bin"},
      {"node cycle", m + "glTF2/RecursiveNodes/RecursiveNodes.gltf", 3, "cycle"},
      {"scene is a string", m + "glTF2/SchemaFailures/sceneWrongType.gltf", 3, "scene: must be a non-negative integer"},
      {"default scene missing", m + "glTF2/TestNoRootNode/NoScene.gltf", 3, "does not exist"},
      {"scene without nodes", m + "glTF2/TestNoRootNode/SceneWithoutNodes.gltf", 3, "no non-degenerate triangles"},
      {"primitives not an array", m + "glTF2/wrongTypes/badArray.gltf", 3, "meshes[0].primitives"},
      {"extension not an object", m + "glTF2/wrongTypes/badExtension.gltf", 3, "KHR_texture_transform: must be an object"},
      {"texture index not a number", m + "glTF2/wrongTypes/badNumber.gltf", 3, "materials[0].normalTexture.index"},
      {"material member not an object", m + "glTF2/wrongTypes/badObject.gltf", 3, "pbrMetallicRoughness: must be an object"},
      {"name not a string", m + "glTF2/wrongTypes/badString.gltf", 3, "scenes[0].name: must be a string"},
      {"negative texture index", m + "glTF2/wrongTypes/badUint.gltf", 3, "baseColorTexture.index: must be a non-negative integer"},
      {"35 vertices, not a multiple of 3", m + "glTF2/IncorrectVertexArrays/Cube.gltf", 3, "not a multiple of 3"},
      {"glTF 1.0 (the glTF/ copy of IncorrectVertexArrays)", m + "glTF/IncorrectVertexArrays/Cube_v1.gltf", 5, "glTF 1.0 is not supported"},
      {"UTF-16 text", m + "OBJ/box_UTF16BE.obj", 3, "no faces"},
      {"face index 12 of 8 vertices", m + "invalid/malformed.obj", 3,
       "line 23: face vertex '12': position index 12 names no vertex (the file has 8 vertices"},
      {"empty face line", m + "invalid/malformed2.obj", 3, "line 23: face with 0 vertices"},
  };
  // Malformed files in formats svo-bake does not read: refused by extension before reading.
  for (const char* f : {"invalid/empty.3ds", "invalid/empty.ase", "invalid/empty.lwo", "invalid/empty.md5mesh",
                        "invalid/empty.raw", "invalid/empty.smd", "invalid/empty.x", "invalid/emptyIrrMesh.xml",
                        "Collada/cube_emptyTags.dae", "FBX/cubes_with_outofrange_float.fbx"}) {
    cases.push_back({"unsupported format", m + f, 5, "unsupported file extension"});
  }
  runCases(cases);
}

// Malformed models svo-bake accepts on purpose (docs/IMPORT.md): what is wrong is dropped and
// named in a warning; the rest is baked and the output is valid.
TEST_F(BakeCorpus, RepairableModelsBakeWithAWarning) {
  const std::string m = kModels + "/";
  const std::string missingTexture = tmpDir() + "/texture-missing.gltf";
  writeText(missingTexture, gltfTriangle(3, "no-such-image.png"));
  const std::vector<std::pair<std::string, std::string>> cases = {
      {missingTexture, "no-such-image.png' not found; using the base colour"},
      {m + "glTF2/BoxBadNormals-glTF-Binary/BoxBadNormals.glb", "normals are zero or non-finite"},
      {m + "glTF2/issue_3269/texcoord_crash.gltf", "which the primitive lacks; texture ignored"},
  };
  const std::string out = tmpDir() + "/repaired.svo";
  for (const auto& [in, warning] : cases) {
    SCOPED_TRACE(in);
    std::remove(out.c_str());
    const Result r = runBake({in, "-o", out, "--resolution", "16"});
    EXPECT_EQ(r.code, 0) << r.err;
    EXPECT_NE(r.err.find("svo-bake warning: " + in + ": "), std::string::npos) << r.err;
    EXPECT_NE(r.err.find(warning), std::string::npos) << r.err;
    svo::format::MappedFile mf;
    ASSERT_FALSE(svo::format::MappedFile::open(out, &mf));
    EXPECT_FALSE(mf.view().validateFull());
  }
}

// Generated malformed inputs, bad parameters and unwritable outputs.
TEST_F(BakeCli, GeneratedMalformedInputsFailCleanly) {
  const std::string d = tmpDir() + "/";
  std::vector<Case> cases;
  for (const char* ext : {"obj", "ply", "off", "stl", "gltf", "glb"}) {
    writeText(d + "empty." + ext, "");
    cases.push_back({"empty file", d + "empty." + ext, 3, "file is empty"});
  }
  if (exists(kModels + "/glTF2/BoxTextured-glTF-Binary/BoxTextured.glb")) {
    auto glb = readAll(kModels + "/glTF2/BoxTextured-glTF-Binary/BoxTextured.glb");
    for (std::size_t len : {std::size_t{11}, std::size_t{100}, glb.size() / 2, glb.size() - 1}) {
      writeBytes(d + "truncated" + std::to_string(len) + ".glb",
                 std::vector<std::uint8_t>(glb.begin(), glb.begin() + static_cast<std::ptrdiff_t>(len)));
      cases.push_back({"truncated GLB", d + "truncated" + std::to_string(len) + ".glb", 3, "truncated"});
    }
  }
  // Counts beyond 32 bits (2^32 + 1) in headers of small files.
  const std::string plyProps = "property float x\nproperty float y\nproperty float z\n";
  writeText(d + "v32.ply", "ply\nformat ascii 1.0\nelement vertex 4294967297\n" + plyProps +
                               "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
                               "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n");
  cases.push_back({"PLY vertex count 2^32+1", d + "v32.ply", 3, "element vertex 4294967297"});
  writeText(d + "f32.ply", "ply\nformat binary_little_endian 1.0\nelement vertex 3\n" + plyProps +
                               "element face 4294967297\nproperty list uchar int vertex_indices\nend_header\n" +
                               std::string(36, '\0'));
  cases.push_back({"PLY face count 2^32+1", d + "f32.ply", 3, "element face 4294967297"});
  writeText(d + "v32.off", "OFF\n4294967297 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n");
  cases.push_back({"OFF vertex count 2^32+1", d + "v32.off", 3, "OFF truncated: the header promises 4294967297"});
  writeText(d + "f32.off", "OFF\n3 4294967297 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n");
  cases.push_back({"OFF face count 2^32+1", d + "f32.off", 3, "4294967297 faces"});
  writeBytes(d + "n32.stl", binaryStl(0xFFFFFFFFu, {{0, 0, 0, 1, 0, 0, 0, 1, 0}}));
  cases.push_back({"binary STL count 2^32-1", d + "n32.stl", 3, "header promises 4294967295 triangles"});
  writeText(d + "acc32.gltf", gltfTriangle(4294967297ull, ""));
  cases.push_back({"glTF accessor count 2^32+1", d + "acc32.gltf", 3, "count 4294967297 exceeds the limit"});
  // OBJ faces OpenMesh would skip silently: index 0, a relative index before its vertex, a line.
  writeText(d + "zero.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 0 1 2\n");
  cases.push_back({"OBJ index 0", d + "zero.obj", 3, "line 5: face vertex '0': position index 0 names no vertex"});
  writeText(d + "relative.obj", "v 0 0 0\nv 1 0 0\nf -3 -2 -1\nv 0 1 0\n");
  cases.push_back({"OBJ relative index before its vertex", d + "relative.obj", 3,
                   "line 3: face vertex '-3': position index -3 names no vertex (the file has 3 vertices, 2 before"});
  writeText(d + "line.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/1 2/2\n");
  cases.push_back({"OBJ face of 2 vertices", d + "line.obj", 3, "line 4: face with 2 vertices (at least 3 needed)"});
  // A texture that is not an image (InvalidInput; a missing image file is a warning instead).
  writeText(d + "not-an-image.png", "this is not a PNG\n");
  writeText(d + "texture-not-image.gltf", gltfTriangle(3, "not-an-image.png"));
  cases.push_back({"texture not an image", d + "texture-not-image.gltf", 3,
                   "texture 0 ('not-an-image.png'): cannot decode"});
  // External files that are not regular files (a FIFO would block the read forever).
  ::unlink((d + "fifo.png").c_str());
  ::unlink((d + "fifo.bin").c_str());
  ASSERT_EQ(::mkfifo((d + "fifo.png").c_str(), 0600), 0);
  ASSERT_EQ(::mkfifo((d + "fifo.bin").c_str(), 0600), 0);
  writeText(d + "texture-fifo.gltf", gltfTriangle(3, "fifo.png"));
  cases.push_back({"texture is a FIFO", d + "texture-fifo.gltf", 3, "fifo.png' is not a regular file"});
  {
    std::string g = gltfTriangle(3, "");
    const std::string embedded = "data:application/octet-stream;base64,";
    const std::size_t at = g.find(embedded);
    ASSERT_NE(at, std::string::npos);
    g.replace(at, g.find('"', at) - at, "fifo.bin");
    writeText(d + "buffer-fifo.gltf", g);
  }
  cases.push_back({"buffer is a FIFO", d + "buffer-fifo.gltf", 2, "missing or not a regular file (tinygltf: File not found : fifo.bin)"});
  // Non-finite and huge coordinates.
  writeText(d + "nan.obj", "v nan 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\n");
  cases.push_back({"OBJ NaN vertex", d + "nan.obj", 3, "line 1: vertex 1: non-finite coordinate (nan/inf) 'nan'"});
  const float nan = std::numeric_limits<float>::quiet_NaN();
  writeBytes(d + "nan.stl", binaryStl(1, {{nan, 0, 0, 1, 0, 0, 0, 1, 0}}));
  cases.push_back({"binary STL NaN vertex", d + "nan.stl", 3, "non-finite coordinate"});
  writeText(d + "big.obj", "v 1e30 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\n");
  cases.push_back({"1e30 coordinate", d + "big.obj", 3, "beyond +-1e15"});
  writeBytes(d + "big.stl", binaryStl(1, {{1e30f, 0, 0, 1, 0, 0, 0, 1, 0}}));
  cases.push_back({"1e30 coordinate (STL)", d + "big.stl", 3, "beyond +-1e15"});
  writeText(d + "degenerate.obj", "v 0 0 0\nv 1 1 1\nv 2 2 2\nf 1 2 3\nf 1 1 2\nf 3 2 1\n");
  cases.push_back({"only degenerate triangles", d + "degenerate.obj", 3, "no non-degenerate triangles"});
  // Parameters: a resolution that is not a power of two is refused (exit 1), never rounded.
  const std::string good = octahedron();
  cases.push_back({"resolution 100", good, 1, "'100' is not a power of two", {"--resolution", "100"}});
  cases.push_back({"resolution 3", good, 1, "'3' is not a power of two", {"--resolution", "3"}});
  // An estimate over the memory budget: refused before any work, estimate in the message (the
  // scene and the fixed costs alone pass 100M, so no brick level can fit).
  cases.push_back({"estimate over --max-memory", good, 4, "estimated peak memory",
                   {"--resolution", "4096", "--max-voxels", "1000000000000", "--max-memory", "100M"}});
  // An estimate over the format's nodes per level (2^32 - 1): refused whatever --max-voxels.
  cases.push_back({"estimate over the format's limit", good, 4, "exceed the format's 4294967295 nodes per level",
                   {"--resolution", "65536", "--max-voxels", "1000000000000", "--max-memory", "1G"}});
  runCases(cases);

  // Unwritable outputs (exit 2, the message names the output). Tests run as root, and root
  // writes into a chmod 0555 directory, so "read-only" is a directory in which no process
  // can create files whatever its rights (sysfs), plus a regular file used as a directory;
  // the chmod case runs only for other users.
  std::vector<Case> outs = {
      {"missing directory", good, 2, "No such file or directory", {"--resolution", "8"}, d + "no-such-dir/out.svo"},
      {"regular file as directory", good, 2, "Not a directory", {"--resolution", "8"}, good + "/out.svo"},
      {"output is a directory", good, 2, "is a directory", {"--resolution", "8"}, tmpDir()},
  };
  if (exists("/sys/kernel")) {
    outs.push_back({"sysfs (no file creation)", good, 2, "cannot create a file in '/sys/kernel'", {"--resolution", "8"},
                    "/sys/kernel/svo-bake-test.svo"});
  }
  if (geteuid() != 0) {
    const std::string ro = d + "readonly";
    mkdir(ro.c_str(), 0555);
    chmod(ro.c_str(), 0555);
    outs.push_back({"read-only directory", good, 2, "Permission denied", {"--resolution", "8"}, ro + "/out.svo"});
  }
  runCases(outs);
}

// The peak-memory estimate is printed before voxelization starts and is in the report.
TEST_F(BakeCli, MemoryEstimatePrintedBeforeVoxelizingAndReported) {
  const std::string out = tmpDir() + "/estimate.svo", report = tmpDir() + "/estimate.json";
  const Result r = runBake({octahedron(), "-o", out, "--resolution", "64", "--report", report});
  ASSERT_EQ(r.code, 0) << r.err;
  const std::size_t line = r.err.find("leaf voxels, peak memory about ");
  ASSERT_NE(line, std::string::npos) << r.err;
  EXPECT_LT(line, r.err.find("svo-bake: voxelize:")) << r.err;
  const auto j = nlohmann::json::parse(readAll(report));
  const auto est = j.at("estimates").at("peak_memory_bytes").get<std::uint64_t>();
  EXPECT_NE(r.err.find("peak memory about " + std::to_string(est >> 20) + " MiB"), std::string::npos) << r.err;
  EXPECT_GT(j.at("peak_memory_bytes").get<std::uint64_t>(), 0u);
}

namespace {

// Starts svo-bake with stderr on a pipe; returns its pid and the read end.
pid_t spawnBake(const std::vector<std::string>& args, int* errFd) {
  int fds[2];
  if (pipe(fds) != 0) return -1;
  const pid_t pid = fork();
  if (pid == 0) {
    close(fds[0]);
    dup2(fds[1], 2);
    dup2(fds[1], 1);
    std::vector<char*> argv{const_cast<char*>(kBake.c_str())};
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    execv(kBake.c_str(), argv.data());
    _exit(127);
  }
  close(fds[1]);
  *errFd = fds[0];
  return pid;
}

// Reads stderr until `marker` appears (or EOF); returns what was read.
std::string readUntil(int fd, const std::string& marker) {
  std::string s;
  char buf[512];
  while (s.find(marker) == std::string::npos) {
    const ssize_t n = read(fd, buf, sizeof buf);
    if (n <= 0) break;
    s.append(buf, static_cast<std::size_t>(n));
  }
  return s;
}

std::vector<std::string> temporariesOf(const std::string& dir, const std::string& name) {
  std::vector<std::string> out;
  DIR* d = opendir(dir.c_str());
  if (!d) return out;
  while (const dirent* e = readdir(d)) {
    const std::string n = e->d_name;
    if (n.rfind("." + name + ".tmp.", 0) == 0) out.push_back(n);
  }
  closedir(d);
  return out;
}

}  // namespace

// SIGKILL while an existing good output is overwritten, at every stage boundary (the stage lines
// on stderr) and after fixed delays: afterwards the output is the previous file byte for byte
// or the complete new one, never anything else. A kill leaves the writer's temporary file
// behind (nothing can remove it); the next bake of the same output removes it.
TEST_F(BakeCli, SigkillNeverLeavesAPartialOutput) {
  const std::string in = kModels + "/PLY/Wuson.ply";
  if (!exists(in)) GTEST_SKIP() << in << " is absent";
  const std::string dir = tmpDir() + "/kill", out = dir + "/out.svo";
  mkdir(dir.c_str(), 0755);
  const std::vector<std::string> args{in, "-o", out, "--resolution", "128", "-j", "2"};
  // The new file a complete bake writes, and a different previous file (another resolution).
  ASSERT_EQ(runBake(args).code, 0);
  const auto fresh = readAll(out);
  ASSERT_EQ(runBake({in, "-o", out, "--resolution", "32", "--quiet"}).code, 0);
  const auto previous = readAll(out);
  ASSERT_NE(previous, fresh);

  struct KillPoint {
    std::string afterLine;  // kill once this appears on stderr ("" : after `delayMs` only;
    int delayMs;            // "tmp": as soon as the temporary output file exists, mid-write)
  };
  const std::vector<KillPoint> points = {
      {"", 0},          {"", 30},        {"", 150},   {"import:", 0},          {"voxelize:", 0},
      {"levels:", 0},   {"shape:", 0},      {"tmp", 0},             {"write:", 0}};
  int keptPrevious = 0, gotNew = 0;
  for (const KillPoint& k : points) {
    SCOPED_TRACE("kill after '" + k.afterLine + "' + " + std::to_string(k.delayMs) + " ms");
    const auto before = readAll(out);
    int fd = -1;
    const pid_t pid = spawnBake(args, &fd);
    ASSERT_GT(pid, 0);
    if (k.afterLine == "tmp") {
      const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
      while (temporariesOf(dir, "out.svo").empty() && waitpid(pid, nullptr, WNOHANG) == 0 &&
             std::chrono::steady_clock::now() < deadline) {
        std::this_thread::sleep_for(std::chrono::microseconds(200));
      }
    } else if (!k.afterLine.empty()) {
      readUntil(fd, k.afterLine);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(k.delayMs));
    kill(pid, SIGKILL);
    int st = 0;
    waitpid(pid, &st, 0);
    close(fd);
    const auto now = readAll(out);
    EXPECT_TRUE(now == before || now == fresh) << "partial or foreign output: " << now.size() << " bytes";
    keptPrevious += now == before && before != fresh;
    gotNew += now == fresh;
    if (now == fresh) {  // restore the previous file for the next kill
      writeBytes(dir + "/restore", previous);
      ASSERT_EQ(std::rename((dir + "/restore").c_str(), out.c_str()), 0);
    }
  }
  EXPECT_GT(keptPrevious, 0) << "no kill point landed before the rename";
  // The next bake removes what the killed ones left.
  ASSERT_EQ(runBake(args).code, 0);
  EXPECT_EQ(readAll(out), fresh);
  EXPECT_TRUE(temporariesOf(dir, "out.svo").empty()) << temporariesOf(dir, "out.svo").front();

  // Without a previous file: absent or complete.
  std::remove(out.c_str());
  int fd = -1;
  const pid_t pid = spawnBake(args, &fd);
  readUntil(fd, "voxelize:");
  kill(pid, SIGKILL);
  waitpid(pid, nullptr, 0);
  close(fd);
  EXPECT_TRUE(!exists(out) || readAll(out) == fresh);
  std::printf("SIGKILL at %zu points: previous file kept %d times, new file complete %d times\n",
              points.size(), keptPrevious, gotNew);
}

// A temporary of a live writer (this test process) is left alone; one of a dead process is removed.
TEST_F(BakeCli, StaleTemporariesOfDeadWritersAreRemoved) {
  const std::string dir = tmpDir() + "/stale", out = dir + "/o.svo";
  mkdir(dir.c_str(), 0755);
  const pid_t child = fork();
  if (child == 0) _exit(0);
  waitpid(child, nullptr, 0);  // `child` is now a pid with no process
  const std::string dead = dir + "/.o.svo.tmp." + std::to_string(child) + ".AbCdEf";
  const std::string live = dir + "/.o.svo.tmp." + std::to_string(getpid()) + ".AbCdEf";
  const std::string other = dir + "/.other.svo.tmp." + std::to_string(child) + ".AbCdEf";
  for (const auto& p : {dead, live, other}) writeText(p, "partial");
  ASSERT_EQ(runBake({octahedron(), "-o", out, "--resolution", "8", "--quiet"}).code, 0);
  EXPECT_FALSE(exists(dead));
  EXPECT_TRUE(exists(live));
  EXPECT_TRUE(exists(other)) << "a temporary of another output was removed";
  std::remove(live.c_str());
  std::remove(other.c_str());
}

// The one-process bricked bake (--max-memory below the in-core estimate) keeps its brick files in
// ".<output>.bricks.<pid>.XXXXXX" beside the output: removed on success, on SIGTERM (exit 6, no
// output); a SIGKILL leaves it, and the next bake of the same output removes it.
TEST_F(BakeCli, BrickedBakeLeavesNoBrickFiles) {
  const std::string in = kModels + "/PLY/Wuson.ply", dir = tmpDir() + "/bricktmp", out = dir + "/b.svo";
  if (!exists(in)) GTEST_SKIP() << in << " is absent";
  mkdir(dir.c_str(), 0755);
  auto brickDirs = [&] {
    std::size_t n = 0;
    DIR* d = opendir(dir.c_str());
    while (const dirent* e = d ? readdir(d) : nullptr) n += std::string(e->d_name).rfind(".b.svo.bricks.", 0) == 0;
    if (d) closedir(d);
    return n;
  };
  const std::vector<std::string> args = {in, "-o", out, "--resolution", "256", "--max-memory", "164M"};
  for (const int sig : {SIGTERM, SIGKILL}) {
    int fd = -1;
    const pid_t pid = spawnBake(args, &fd);
    ASSERT_GT(pid, 0);
    std::string err = readUntil(fd, "brick 3/");
    ASSERT_NE(err.find("brick 3/"), std::string::npos) << err;
    EXPECT_EQ(brickDirs(), 1u);
    kill(pid, sig);
    err += readUntil(fd, "\x01");  // to EOF
    close(fd);
    int st = 0;
    waitpid(pid, &st, 0);
    if (sig == SIGTERM) {
      ASSERT_TRUE(WIFEXITED(st)) << err;
      EXPECT_EQ(WEXITSTATUS(st), 6) << err;
      expectNoOutput(out);
      EXPECT_EQ(brickDirs(), 0u) << err;
    } else {
      EXPECT_FALSE(exists(out));
      EXPECT_EQ(brickDirs(), 1u) << "SIGKILL leaves the brick directory behind";
    }
  }
  Result r = runBake({in, "-o", out, "--resolution", "256", "--max-memory", "164M", "--quiet"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(brickDirs(), 0u) << "the dead bake's brick directory or this one's remains";
  const std::string ref = dir + "/ref.svo";
  ASSERT_EQ(runBake({in, "-o", ref, "--resolution", "256", "--quiet"}).code, 0);
  EXPECT_EQ(readAll(out), readAll(ref));
}

// SIGTERM during voxelization: like SIGINT (test_bake_cli.cpp), exit 6 within a second, no file.
TEST_F(BakeCli, SigtermStopsWithinASecondWithoutOutput) {
  const std::string in = kModels + "/PLY/Wuson.ply", out = tmpDir() + "/sigterm.svo";
  if (!exists(in)) GTEST_SKIP() << in << " is absent";
  int fd = -1;
  const pid_t pid = spawnBake({in, "-o", out, "--resolution", "4096", "--max-voxels", "1000000000",
                               "--max-memory", "64G"},
                              &fd);
  ASSERT_GT(pid, 0);
  std::string err = readUntil(fd, "import:");
  ASSERT_NE(err.find("import:"), std::string::npos) << err;
  const auto t0 = std::chrono::steady_clock::now();
  kill(pid, SIGTERM);
  err += readUntil(fd, "\x01");  // to EOF
  close(fd);
  int st = 0;
  waitpid(pid, &st, 0);
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_TRUE(WIFEXITED(st)) << err;
  EXPECT_EQ(WEXITSTATUS(st), 6) << err;
  EXPECT_NE(err.find("interrupted; no output written"), std::string::npos) << err;
  EXPECT_LT(secs, 1.0) << "SIGTERM took " << secs << " s to act on";
  expectNoOutput(out);
}

// Byte-identical output for -j 1, 2 and 8 and a repeated run, for real meshes in four formats
// (textured glTF, PLY with a Blender banner, OBJ with materials and textures, binary STL).
TEST_F(BakeCorpus, ByteIdenticalAcrossThreadCountsOnRealMeshes) {
  const std::vector<std::pair<std::string, std::string>> meshes = {
      {"glTF2/2CylinderEngine-glTF-Binary/2CylinderEngine.glb", "128"},
      {"PLY/Wuson.ply", "128"},
      {"OBJ/spider.obj", "128"},
      {"STL/Spider_binary.stl", "64"},
  };
  for (const auto& [rel, res] : meshes) {
    SCOPED_TRACE(rel);
    const std::string in = kModels + "/" + rel, base = tmpDir() + "/det";
    std::vector<std::vector<std::uint8_t>> outs;
    for (const char* j : {"1", "2", "8", "8"}) {
      const std::string out = base + j + ".svo";
      std::remove(out.c_str());
      const Result r = runBake({in, "-o", out, "--resolution", res, "-j", j, "--quiet"});
      ASSERT_EQ(r.code, 0) << r.err;
      // --quiet: nothing on stderr, also not TBB's warning about more threads than cores.
      EXPECT_EQ(r.err, "") << "-j " << j;
      outs.push_back(readAll(out));
    }
    ASSERT_GT(outs[0].size(), 1000u);
    for (std::size_t i = 1; i < outs.size(); ++i) EXPECT_TRUE(outs[i] == outs[0]) << "run " << i << " differs";
  }
}
