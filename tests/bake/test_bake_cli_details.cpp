// svo-bake's command-line details (issue 18): outputs checked before the work starts, the .svo
// and the --report written together (both or neither), "non-finite coordinate (nan/inf)" from
// every importer, a hint when the content does not match the extension, --format, and messages
// that never carry raw bytes of the input.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "bake_cli_util.h"
#include "svo/bake/error.h"
#include "svo/bake/import.h"

using namespace svo::bake::clitest;

namespace {

void writeText(const std::string& path, const std::string& text) {
  std::ofstream f(path, std::ios::binary);
  f << text;
}

std::string dirOf(const std::string& name) {
  const std::string d = tmpDir() + "/" + name;
  mkdir(d.c_str(), 0755);
  return d;
}

// Files in `dir` (dot files included), for "nothing left behind".
std::vector<std::string> listDir(const std::string& dir) {
  std::vector<std::string> out;
  FILE* p = popen(("ls -A " + quote(dir) + " 2>/dev/null").c_str(), "r");
  if (!p) return out;
  char buf[1024];
  while (fgets(buf, sizeof buf, p)) {
    std::string s(buf);
    if (!s.empty() && s.back() == '\n') s.pop_back();
    out.push_back(s);
  }
  pclose(p);
  return out;
}

std::string le32(float f) {
  std::uint32_t u = 0;
  std::memcpy(&u, &f, 4);
  std::string s;
  for (int i = 0; i < 4; ++i) s += static_cast<char>((u >> (8 * i)) & 0xFF);
  return s;
}

std::string base64(const std::string& in) {
  static const char* k = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  std::size_t i = 0;
  for (; i + 2 < in.size(); i += 3) {
    const std::uint32_t v = (static_cast<std::uint8_t>(in[i]) << 16) | (static_cast<std::uint8_t>(in[i + 1]) << 8) |
                            static_cast<std::uint8_t>(in[i + 2]);
    for (int s = 18; s >= 0; s -= 6) out += k[(v >> s) & 63];
  }
  if (i < in.size()) {
    std::uint32_t v = static_cast<std::uint8_t>(in[i]) << 16;
    if (i + 1 < in.size()) v |= static_cast<std::uint8_t>(in[i + 1]) << 8;
    out += k[(v >> 18) & 63];
    out += k[(v >> 12) & 63];
    out += i + 1 < in.size() ? k[(v >> 6) & 63] : '=';
    out += '=';
  }
  return out;
}

// A one-triangle glTF (embedded buffer) whose vertices are `p`.
std::string gltfTriangle(const std::array<float, 9>& p) {
  std::string bytes;
  for (float f : p) bytes += le32(f);
  return R"({"asset":{"version":"2.0"},"scene":0,"scenes":[{"nodes":[0]}],"nodes":[{"mesh":0}],)"
         R"("meshes":[{"primitives":[{"attributes":{"POSITION":0}}]}],)"
         R"("buffers":[{"byteLength":36,"uri":"data:application/octet-stream;base64,)" +
         base64(bytes) +
         R"("}],"bufferViews":[{"buffer":0,"byteLength":36}],)"
         R"("accessors":[{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,0]}]})";
}

std::string binaryStl(const std::array<float, 9>& p) {
  std::string b(80, '\0');
  b += std::string("\x01\x00\x00\x00", 4);
  for (float n : {0.0f, 0.0f, 1.0f}) b += le32(n);
  for (float v : p) b += le32(v);
  return b + std::string(2, '\0');
}

const std::string kPlyHead = "element vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                             "element face 1\nproperty list uchar int vertex_indices\nend_header\n";

// The bytes of a message that a terminal would not show as text: control bytes but newline and
// any byte >= 0x80 (the messages here quote only ASCII files' names).
std::string rawBytesIn(const std::string& s) {
  std::string bad;
  for (unsigned char c : s) {
    if ((c < 0x20 && c != '\n') || c >= 0x7F) {
      char hex[8];
      std::snprintf(hex, sizeof hex, "\\x%02x", c);
      bad += hex;
    }
  }
  return bad;
}

struct Spawned {
  pid_t pid = -1;
  int fd = -1;
};

Spawned spawnBake(const std::vector<std::string>& args) {
  Spawned s;
  int fds[2];
  if (pipe(fds) != 0) return s;
  s.pid = fork();
  if (s.pid == 0) {
    close(fds[0]);
    dup2(fds[1], 2);
    std::vector<char*> argv{const_cast<char*>(kBake.c_str())};
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    execv(argv[0], argv.data());
    _exit(127);
  }
  close(fds[1]);
  s.fd = fds[0];
  return s;
}

// Reads the child's stderr until `marker` (or EOF when marker is empty).
std::string readUntil(int fd, const std::string& marker) {
  std::string s;
  char buf[512];
  while (marker.empty() || s.find(marker) == std::string::npos) {
    const ssize_t n = read(fd, buf, sizeof buf);
    if (n <= 0) break;
    s.append(buf, static_cast<std::size_t>(n));
  }
  return s;
}

// svo-bake with `args`, with `dir` made a directory as soon as the child prints "import:" (so
// while it voxelizes): what it wrote to stderr, whether the mkdir succeeded (false also when
// the child could not be started) and its exit status (-1 when it did not exit normally).
struct DirDuringBake {
  std::string err;
  bool made = false;
  int status = -1;
};
DirDuringBake bakeMakingDirAfterImport(const std::vector<std::string>& args, const std::string& dir) {
  DirDuringBake r;
  const Spawned s = spawnBake(args);
  if (s.pid <= 0) return r;
  r.err = readUntil(s.fd, "import:");
  r.made = mkdir(dir.c_str(), 0755) == 0;
  r.err += readUntil(s.fd, "");
  close(s.fd);
  int st = 0;
  waitpid(s.pid, &st, 0);
  if (WIFEXITED(st)) r.status = WEXITSTATUS(st);
  return r;
}

}  // namespace

// ---- the outputs are checked before the work starts ------------------------------------------

// Each run would take the import and voxelize stages (whose "import:" / "voxelize:" lines and
// the "grid ..." plan line go to stderr on every non-quiet run); an output that cannot be
// created stops it before the import, with exit 2, the path named and no file anywhere.
TEST_F(BakeCli, UnwritableOutputsFailBeforeAnyWork) {
  const std::string in = octahedron();
  const std::string d = dirOf("precheck");
  const std::string missing = d + "/no-such-dir";
  const std::string existing = d + "/existing.svo";
  writeText(existing, "previous output");
  const std::string existingReport = d + "/existing.json";
  writeText(existingReport, "previous report");
  struct Case {
    std::string what, output, report, named, reason;
  };
  const std::vector<Case> cases = {
      {"output directory missing", missing + "/out.svo", "", missing + "/out.svo", "No such file or directory"},
      {"output is a directory", d, "", d, "is a directory"},
      {"output under a regular file", in + "/out.svo", "", in + "/out.svo", "Not a directory"},
      {"report directory missing", existing, missing + "/r.json", missing + "/r.json", "No such file or directory"},
      {"report is a directory", existing, d, d, "is a directory"},
      {"both missing", missing + "/out.svo", missing + "/r.json", missing + "/r.json", "(the report)"},
  };
  const auto before = listDir(d);
  for (const Case& c : cases) {
    SCOPED_TRACE(c.what);
    std::vector<std::string> args{in, "-o", c.output, "--resolution", "4096", "-v"};
    if (!c.report.empty()) {
      args.push_back("--report");
      args.push_back(c.report);
    }
    const Result r = runBake(args);
    EXPECT_EQ(r.code, 2) << r.err;
    EXPECT_NE(r.err.find("svo-bake error: " + c.named + ": "), std::string::npos) << r.err;
    EXPECT_NE(r.err.find(c.reason), std::string::npos) << r.err;
    // Nothing of the bake ran: no import, no plan, no voxelization.
    EXPECT_EQ(r.err.find("import:"), std::string::npos) << r.err;
    EXPECT_EQ(r.err.find("grid "), std::string::npos) << r.err;
    EXPECT_EQ(r.err.find("voxelize"), std::string::npos) << r.err;
    EXPECT_FALSE(exists(missing));
  }
  // The files already at the destinations are untouched, and no temporary remains.
  EXPECT_EQ(listDir(d), before);
  const auto old = readAll(existing);
  EXPECT_EQ(std::string(old.begin(), old.end()), "previous output");
  const auto oldReport = readAll(existingReport);
  EXPECT_EQ(std::string(oldReport.begin(), oldReport.end()), "previous report");
}

// An output that cannot be created is a failed bake, so a writable --report records it (a
// failure report is written, as README says); the report is checked first, so it is one that can
// be written.
TEST_F(BakeCli, UnwritableOutputIsRecordedInTheReport) {
  const std::string d = dirOf("precheck-report");
  const std::string out = d + "/no-such-dir/out.svo", report = d + "/r.json";
  const Result r = runBake({octahedron(), "-o", out, "--report", report, "-v"});
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_EQ(r.err.find("import:"), std::string::npos) << r.err;
  ASSERT_TRUE(exists(report));
  const auto j = nlohmann::json::parse(readAll(report));
  EXPECT_EQ(j.at("status"), "error");
  EXPECT_EQ(j.at("error").at("exit_code"), 2);
  EXPECT_NE(j.at("error").at("message").get<std::string>().find(out), std::string::npos);
}

// ---- on success the output and the report land together or not at all -----------------------

// The report destination becomes a directory while the bake runs (after the check at the start):
// the write at the end fails with exit 2, and neither the new output nor a report lands; the
// previous output stays byte for byte.
TEST_F(BakeCli, ReportUnwritableAtTheEndLeavesNoOutput) {
  const std::string in = kModels + "/PLY/Wuson.ply";
  if (!exists(in)) GTEST_SKIP() << in << " is absent";
  const std::string d = dirOf("together");
  const std::string out = d + "/out.svo", report = d + "/report.json";
  writeText(out, "previous output");
  std::remove(report.c_str());
  rmdir(report.c_str());
  // Resolution 512: the voxelization after the "import:" line takes far longer than the mkdir.
  const DirDuringBake r =
      bakeMakingDirAfterImport({in, "-o", out, "--report", report, "--resolution", "512", "-j", "2"}, report);
  const std::string& err = r.err;
  ASSERT_TRUE(r.made) << err;
  ASSERT_NE(r.status, -1) << err;
  EXPECT_EQ(r.status, 2) << err;
  EXPECT_NE(err.find("voxelize:"), std::string::npos) << "the report became a directory too late:\n" << err;
  EXPECT_NE(err.find("svo-bake error: " + report + ": output path is a directory"), std::string::npos) << err;
  const auto now = readAll(out);
  EXPECT_EQ(std::string(now.begin(), now.end()), "previous output");
  EXPECT_EQ(listDir(d), (std::vector<std::string>{"out.svo", "report.json"})) << "a temporary was left";
  EXPECT_TRUE(listDir(report).empty());
  rmdir(report.c_str());
}

// The output destination becomes a directory during the bake: exit 2, no report saying "ok" (the
// report records the error instead), nothing else left.
TEST_F(BakeCli, OutputUnwritableAtTheEndIsRecordedInTheReport) {
  const std::string in = kModels + "/PLY/Wuson.ply";
  if (!exists(in)) GTEST_SKIP() << in << " is absent";
  const std::string d = dirOf("together-out");
  const std::string out = d + "/out.svo", report = d + "/report.json";
  rmdir(out.c_str());
  std::remove(report.c_str());
  const DirDuringBake r =
      bakeMakingDirAfterImport({in, "-o", out, "--report", report, "--resolution", "512", "-j", "2"}, out);
  const std::string& err = r.err;
  ASSERT_TRUE(r.made) << err;
  ASSERT_NE(r.status, -1) << err;
  EXPECT_EQ(r.status, 2) << err;
  EXPECT_NE(err.find("voxelize:"), std::string::npos) << err;
  const auto j = nlohmann::json::parse(readAll(report));
  EXPECT_EQ(j.at("status"), "error");
  EXPECT_NE(j.at("error").at("message").get<std::string>().find(out + ": output path is a directory"),
            std::string::npos);
  EXPECT_EQ(listDir(d), (std::vector<std::string>{"out.svo", "report.json"}));
  EXPECT_TRUE(listDir(out).empty());
  rmdir(out.c_str());
}

// And a successful bake writes both (the report describes the file that landed).
TEST_F(BakeCli, SuccessWritesOutputAndReport) {
  const std::string d = dirOf("together-ok");
  const std::string out = d + "/out.svo", report = d + "/report.json";
  const Result r = runBake({octahedron(), "-o", out, "--report", report, "--resolution", "16"});
  ASSERT_EQ(r.code, 0) << r.err;
  const auto j = nlohmann::json::parse(readAll(report));
  EXPECT_EQ(j.at("status"), "ok");
  EXPECT_EQ(j.at("file").at("bytes").get<std::uint64_t>(), readAll(out).size());
  EXPECT_GT(j.at("file").at("breakdown").at("structure").get<std::uint64_t>(), 0u);
  EXPECT_EQ(listDir(d), (std::vector<std::string>{"out.svo", "report.json"}));
}

// ---- non-finite coordinates --------------------------------------------------------------------

TEST_F(BakeCli, NonFiniteCoordinatesAreNamedInEveryFormat) {
  const std::string d = dirOf("nonfinite") + "/";
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  struct Case {
    std::string file, content, where;  // `where`: the item the message names
  };
  const std::vector<Case> cases = {
      {"nan.obj", "v 0 0 0\nv nan 1 0\nv 0 0 1\nf 1 2 3\n", "line 2: vertex 2: non-finite coordinate (nan/inf) 'nan'"},
      {"inf.obj", "v 0 0 0\nv 1 0 0\nv 0 -inf 1\nf 1 2 3\n", "line 3: vertex 3: non-finite coordinate (nan/inf) '-inf'"},
      {"overflow.obj", "v 0 0 0\nv 1e400 0 0\nv 0 0 1\nf 1 2 3\n", "vertex 2: non-finite coordinate (nan/inf) '1e400'"},
      {"nan.off", "OFF\n3 1 0\n0 0 0\n1 NaN 0\n0 1 0\n3 0 1 2\n", "OFF vertex 1: non-finite coordinate (nan/inf) 'NaN'"},
      {"inf.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 infinity\n3 0 1 2\n",
       "OFF vertex 2: non-finite coordinate (nan/inf) 'infinity'"},
      {"nan.ply", "ply\nformat ascii 1.0\n" + kPlyHead + "0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n",
       "PLY vertex 1: non-finite coordinate (nan/inf) in property 'y'"},
      {"inf.ply", "ply\nformat ascii 1.0\n" + kPlyHead + "0 0 0\n1 0 0\n0 1 inf\n3 0 1 2\n",
       "PLY vertex 2: non-finite coordinate (nan/inf) in property 'z'"},
      {"nan-binary.ply",
       "ply\nformat binary_little_endian 1.0\n" + kPlyHead + le32(0) + le32(0) + le32(0) + le32(1) + le32(0) +
           le32(nan) + le32(0) + le32(1) + le32(0) + std::string("\x03\0\0\0\0\x01\0\0\0\x02\0\0\0", 13),
       "vertex 1: non-finite coordinate (nan/inf)"},
      {"nan-ascii.stl",
       "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 nan 0\nendloop\nendfacet\n"
       "endsolid t\n",
       "non-finite coordinate (nan/inf)"},
      {"nan-binary.stl", binaryStl({0, 0, 0, 1, 0, 0, 0, 1, nan}), "vertex 2: non-finite coordinate (nan/inf)"},
      {"nan.gltf", gltfTriangle({0, 0, 0, 1, 0, 0, 0, 1, nan}), "POSITION 2: non-finite coordinate (nan/inf)"},
      {"inf.gltf", gltfTriangle({inf, 0, 0, 1, 0, 0, 0, 1, 0}), "POSITION 0: non-finite coordinate (nan/inf)"},
  };
  const std::string out = d + "out.svo";
  for (const Case& c : cases) {
    SCOPED_TRACE(c.file);
    writeText(d + c.file, c.content);
    const Result r = runBake({d + c.file, "-o", out, "--resolution", "8"});
    EXPECT_EQ(r.code, 3) << r.err;
    EXPECT_NE(r.err.find("svo-bake error: " + d + c.file + ": "), std::string::npos) << r.err;
    EXPECT_NE(r.err.find(c.where), std::string::npos) << r.err;
    EXPECT_EQ(r.err.find("do not parse"), std::string::npos) << r.err;
    expectNoOutput(out);
  }
  // Text that is really not a number keeps saying so.
  writeText(d + "word.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1x 0\n3 0 1 2\n");
  Result r = runBake({d + "word.off", "-o", out});
  EXPECT_EQ(r.code, 3) << r.err;
  EXPECT_NE(r.err.find("OFF vertex 2: coordinate '1x' does not parse as a number"), std::string::npos) << r.err;
  writeText(d + "word.obj", "v 0 0 0\nv 1 zero 0\nv 0 1 0\nf 1 2 3\n");
  r = runBake({d + "word.obj", "-o", out});
  EXPECT_EQ(r.code, 3) << r.err;
  EXPECT_NE(r.err.find("line 2: vertex 2: coordinate 'zero' does not parse as a number"), std::string::npos) << r.err;
}

// ---- content that does not match the extension; --format --------------------------------------

TEST_F(BakeCli, MismatchedContentGetsAHintAndFormatOverridesTheExtension) {
  const std::string d = dirOf("mismatch") + "/";
  auto copy = [&](const std::string& from, const std::string& to) {
    const auto bytes = readAll(from);
    writeText(d + to, std::string(bytes.begin(), bytes.end()));
    return d + to;
  };
  struct Case {
    std::string source, renamed, format, label;
  };
  const std::vector<Case> cases = {
      {kModels + "/OFF/Cube.off", "cube-off.obj", "off", "OFF"},
      {kModels + "/PLY/cube.ply", "cube-ply.stl", "ply", "PLY"},
      {kModels + "/PLY/cube_binary.ply", "cube-ply-binary.obj", "ply", "PLY"},
      {kModels + "/glTF2/BoxTextured-glTF-Embedded/BoxTextured.gltf", "box-gltf.ply", "gltf", "glTF (JSON)"},
      {kModels + "/glTF2/BoxTextured-glTF-Embedded/BoxTextured.gltf", "box-gltf.glb", "gltf", "glTF (JSON)"},
      {kModels + "/glTF2/BoxTextured-glTF-Binary/BoxTextured.glb", "box-glb.obj", "glb", "GLB"},
      {kModels + "/STL/Spider_binary.stl", "spider-stl.off", "stl", "STL"},
      {kModels + "/STL/Spider_ascii.stl", "spider-ascii-stl.obj", "stl", "STL"},
      {kModels + "/OFF/formatDetection", "detect-off.ply", "off", "OFF"},
      {octahedron(), "octa-obj.off", "obj", "OBJ"},
      {octahedron(), "octa-obj.stl", "obj", "OBJ"},
  };
  const std::string out = d + "out.svo";
  for (const Case& c : cases) {
    SCOPED_TRACE(c.renamed);
    if (!exists(c.source)) continue;
    const std::string in = copy(c.source, c.renamed);
    Result r = runBake({in, "-o", out, "--resolution", "8"});
    EXPECT_EQ(r.code, 3) << r.err;
    EXPECT_NE(r.err.find("svo-bake error: " + in + ": "), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("(content looks like " + c.label + "; rename it to ." + c.format + " or pass --format " +
                         c.format + ")"),
              std::string::npos)
        << r.err;
    expectNoOutput(out);
    // Baked as what it is, the result is the same as from the correctly named file (compared
    // through the reports: the files differ in the source name their metadata records).
    const std::string report = d + "format.json", properReport = d + "proper.json";
    r = runBake({in, "-o", out, "--resolution", "8", "--format", c.format, "--quiet", "--report", report});
    ASSERT_EQ(r.code, 0) << r.err;
    if (c.source.size() > c.format.size() &&
        c.source.compare(c.source.size() - c.format.size(), c.format.size(), c.format) == 0) {
      r = runBake({c.source, "-o", d + "proper.svo", "--resolution", "8", "--quiet", "--report", properReport});
      ASSERT_EQ(r.code, 0) << r.err;
      const auto a = nlohmann::json::parse(readAll(report)), b = nlohmann::json::parse(readAll(properReport));
      for (const char* key : {"grid", "levels", "totals"}) EXPECT_EQ(a.at(key), b.at(key)) << key;
      EXPECT_EQ(a.at("input_stats").at("triangles"), b.at("input_stats").at("triangles"));
      EXPECT_EQ(a.at("file").at("breakdown").at("structure"), b.at("file").at("breakdown").at("structure"));
      EXPECT_EQ(a.at("file").at("breakdown").at("attributes"), b.at("file").at("breakdown").at("attributes"));
      std::remove((d + "proper.svo").c_str());
    }
    std::remove(out.c_str());
  }
  // A file without an extension: the unsupported-extension error says what it looks like.
  const std::string detect = kModels + "/STL/formatDetection";
  if (exists(detect)) {
    Result r = runBake({detect, "-o", out});
    EXPECT_EQ(r.code, 5) << r.err;
    EXPECT_NE(r.err.find("the content looks like STL: pass --format stl"), std::string::npos) << r.err;
    r = runBake({detect, "-o", out, "--format", "stl", "--resolution", "8", "--quiet"});
    EXPECT_EQ(r.code, 0) << r.err;
    std::remove(out.c_str());
  }
  // A correctly named file that is malformed gets no hint.
  writeText(d + "bad.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n");
  const Result r = runBake({d + "bad.off", "-o", out});
  EXPECT_EQ(r.code, 3) << r.err;
  EXPECT_EQ(r.err.find("content looks like"), std::string::npos) << r.err;
}

TEST_F(BakeCli, BadFormatValueExitsOne) {
  const std::string out = tmpDir() + "/format.svo";
  for (const std::string v : {"OFF", "fbx", "", ".obj"}) {
    const Result r = runBake({octahedron(), "-o", out, "--format", v});
    EXPECT_EQ(r.code, 1) << v << ": " << r.err;
    EXPECT_NE(r.err.find("svo-bake --help"), std::string::npos) << r.err;
    expectNoOutput(out);
  }
  const Result r = runBake({octahedron(), "-o", out, "--format"});
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_NE(runBake({"--help"}).err.find("--format"), std::string::npos);
}

// ---- messages never carry raw bytes of the input -----------------------------------------------

TEST_F(BakeCli, BinaryGarbageNeverReachesTheTerminal) {
  const std::string d = dirOf("garbage") + "/";
  std::mt19937 rng(18);
  std::string noise;
  for (int i = 0; i < 4096; ++i) noise += static_cast<char>(rng() & 0xFF);
  const std::string high = "\x9c\xff\x01\x1b[31m\xc3\x28\xe2\x82";  // invalid UTF-8, ESC, control bytes
  struct Case {
    std::string file, content;
  };
  const std::vector<Case> cases = {
      {"noise.obj", noise},
      {"noise.ply", noise},
      {"noise.off", noise},
      {"noise.stl", noise},
      {"noise.gltf", noise},
      {"noise.glb", noise},
      {"noise-ply.ply", "ply\n" + noise},
      {"token.obj", "v 0 0 0\nv " + high + " 0 0\nv 0 1 0\nf 1 2 3\n"},
      {"face.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 " + high + "\n"},
      {"magic.off", high + "OFF\n3 1 0\n"},
      {"count.off", "OFF\n3 " + high + " 0\n"},
      {"coord.off", "OFF\n3 1 0\n0 0 0\n1 0 " + high + "\n0 1 0\n3 0 1 2\n"},
      {"format.ply", "ply\nformat " + high + " 1.0\nend_header\n"},
      {"element.ply", "ply\nformat ascii 1.0\nelement " + high + " 1\nproperty float x\nend_header\n0\n"},
      {"property.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float " + high + "\nend_header\n" + high + "\n"},
      {"json.gltf", "{\"asset\":{\"version\":\"2.0\"}, " + high + "}"},
      {"name.gltf", "{\"asset\":{\"version\":\"2.0\"},\"scene\":0,\"scenes\":[{\"nodes\":[0]}],\"nodes\":[{\"mesh\":0}],"
                    "\"meshes\":[{\"name\":\"\\u001b[31m\\u0007\",\"primitives\":[{\"attributes\":{\"POSITION\":5}}]}]}"},
  };
  const std::string out = d + "out.svo";
  for (const Case& c : cases) {
    SCOPED_TRACE(c.file);
    writeText(d + c.file, c.content);
    const Result r = runBake({d + c.file, "-o", out, "--resolution", "8"});
    EXPECT_EQ(r.code, 3) << r.err;
    EXPECT_NE(r.err.find("svo-bake error: " + d + c.file + ": "), std::string::npos) << r.err;
    EXPECT_EQ(rawBytesIn(r.err), "") << "raw bytes in the message: " << svo::bake::printable(r.err);
    expectNoOutput(out);
  }
}

// ---- the library pieces ----------------------------------------------------------------------

TEST(Printable, EscapesWhatIsNotTextAndCaps) {
  using svo::bake::printable;
  EXPECT_EQ(printable("plain text"), "plain text");
  EXPECT_EQ(printable("tab\there"), "tab\there");
  EXPECT_EQ(printable("a\nb\rc\x1b[0m\x7f"), "a\\x0ab\\x0dc\\x1b[0m\\x7f");
  EXPECT_EQ(printable("caf\xc3\xa9 \xe2\x82\xac \xf0\x9f\x99\x82"), "caf\xc3\xa9 \xe2\x82\xac \xf0\x9f\x99\x82");  // UTF-8 kept
  EXPECT_EQ(printable("\x9c\xff\xc3\x28"), "\\x9c\\xff\\xc3(");             // invalid UTF-8
  // Binary data: a valid sequence among invalid bytes is escaped too.
  EXPECT_EQ(printable("\xe2\x91\x85 \xbe"), "\\xe2\\x91\\x85 \\xbe");
  EXPECT_EQ(printable("a\xe2\x80\xae" "b"), "a\\xe2\\x80\\xaeb");  // U+202E right-to-left override
  EXPECT_EQ(printable("\xc0\xaf"), "\\xc0\\xaf");          // overlong
  EXPECT_EQ(printable("\xed\xa0\x80"), "\\xed\\xa0\\x80");  // surrogate
  EXPECT_EQ(printable("\xc2\x85"), "\\xc2\\x85");          // C1 control U+0085
  EXPECT_EQ(printable(std::string("nul\0byte", 8)), "nul\\x00byte");
  EXPECT_EQ(printable("abcdefgh", 5), "abcde...");
  EXPECT_EQ(printable("ab\xc3\xa9", 3), "ab...");  // a UTF-8 sequence is never cut
  EXPECT_EQ(printable("abc", 3), "abc");
}

TEST(SniffMeshFormat, RecognisesEveryFormat) {
  auto sniff = [](const std::string& s, std::uint64_t size = 0) {
    return svo::bake::sniffMeshFormat(reinterpret_cast<const std::uint8_t*>(s.data()), s.size(),
                                      size ? size : s.size());
  };
  EXPECT_EQ(sniff("glTF\x02\0\0\0"), "glb");
  EXPECT_EQ(sniff("\xef\xbb\xbf  {\"asset\":{}}"), "gltf");
  EXPECT_EQ(sniff("ply\nformat ascii 1.0\n"), "ply");
  EXPECT_EQ(sniff("ply\r\nformat ascii 1.0\r\n"), "ply");
  EXPECT_EQ(sniff("# comment\nOFF\n3 1 0\n"), "off");
  EXPECT_EQ(sniff("COFF\n"), "off");
  EXPECT_EQ(sniff("NOFF 3 1 0\n"), "off");
  EXPECT_EQ(sniff("solid cube\n facet"), "stl");
  EXPECT_EQ(sniff(binaryStl({0, 0, 0, 1, 0, 0, 0, 1, 0})), "stl");
  EXPECT_EQ(sniff("# Blender\nmtllib a.mtl\no Cube\nv 1 0 0\n"), "obj");
  EXPECT_EQ(sniff("v 1 0 0\n"), "obj");
  EXPECT_EQ(sniff("f 1 2 3\n"), "obj");
  EXPECT_EQ(sniff("vertex 1 0 0\n"), "");
  EXPECT_EQ(sniff("OFFICE\n"), "");
  EXPECT_EQ(sniff(std::string(84, '\0'), 1000), "");  // binary, but the count does not match the size
  EXPECT_EQ(sniff(""), "");
  EXPECT_EQ(sniff("# only a comment"), "");
}

TEST(ImportFormat, UnknownFormatIsAnInvalidArgument) {
  svo::bake::Scene s;
  svo::bake::ImportOptions o;
  o.format = "fbx";
  const auto e = svo::bake::importScene(octahedron(), o, &s);
  EXPECT_EQ(e.code, svo::bake::ErrorCode::InvalidArgument) << e.message;
  o.format = "obj";
  EXPECT_FALSE(svo::bake::importScene(octahedron(), o, &s)) << "obj read as obj";
  EXPECT_EQ(s.stats.triangles, 8u);
}
