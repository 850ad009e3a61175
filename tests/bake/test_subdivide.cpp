// Loop subdivision (svo/bake/subdivide.h), svo-subdivide and scripts/make-subdivided: exactly
// 4x the triangles per step, closed meshes keep V - E + F, the fix-ups that make non-manifold
// input subdividable, budgets refused before any work, byte-identical PLYs that the project's
// own importer reads back and svo-bake bakes, and the documented exit codes with no output left
// behind on failure.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "bake_cli_util.h"
#include "svo/bake/import.h"
#include "svo/bake/subdivide.h"

namespace fs = std::filesystem;
using namespace svo::bake;
using svo::bake::clitest::exists;
using svo::bake::clitest::expectNoOutput;
using svo::bake::clitest::kModels;
using svo::bake::clitest::quote;
using svo::bake::clitest::readAll;
using svo::bake::clitest::tmpDir;

namespace {

const std::string kSubdivide = SVO_BINARY_DIR "/cli/svo-subdivide";
const std::string kScript = std::string(SVO_TEST_DATA_DIR) + "/../../scripts/make-subdivided";

#define REQUIRE_MODELS()                                                        \
  do {                                                                          \
    if (!fs::is_directory(kModels)) GTEST_SKIP() << kModels << " is absent";    \
  } while (0)

TriangleMesh load(const std::string& path) {
  Scene scene;
  const Error e = importScene(path, &scene);
  EXPECT_FALSE(e) << e.message;
  return flattenScene(scene, nullptr);
}

// Edges of a triangle list with the number of faces on each, and V - E + F.
struct Topology {
  std::map<std::pair<std::uint32_t, std::uint32_t>, int> edges;
  std::int64_t euler = 0;
  bool closed = true;      // every edge has exactly two faces
  bool oriented = true;    // no directed edge appears twice
};
Topology topology(const TriangleMesh& m) {
  Topology t;
  std::map<std::pair<std::uint32_t, std::uint32_t>, int> directed;
  for (const auto& f : m.triangles) {
    for (int k = 0; k < 3; ++k) {
      const std::uint32_t a = f[k], b = f[(k + 1) % 3];
      ++t.edges[{std::min(a, b), std::max(a, b)}];
      if (++directed[{a, b}] > 1) t.oriented = false;
    }
  }
  for (const auto& [e, n] : t.edges) t.closed = t.closed && n == 2;
  t.euler = static_cast<std::int64_t>(m.positions.size()) - static_cast<std::int64_t>(t.edges.size()) +
            static_cast<std::int64_t>(m.triangles.size());
  return t;
}

Error subdivide(const TriangleMesh& in, int steps, TriangleMesh* out, SubdivideStats* stats) {
  SubdivideOptions o;
  o.steps = steps;
  return subdivideLoop("test mesh", in, o, out, stats);
}

// A closed octahedron, consistently oriented (outward).
TriangleMesh octahedron() {
  TriangleMesh m;
  m.positions = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
  m.triangles = {{0, 2, 4}, {2, 1, 4}, {1, 3, 4}, {3, 0, 4}, {2, 0, 5}, {1, 2, 5}, {3, 1, 5}, {0, 3, 5}};
  return m;
}

}  // namespace

TEST(Subdivide, ClosedRealModelQuadruplesPerStepAndKeepsEuler) {
  REQUIRE_MODELS();
  // assimp-testmodels' cube: 6 quads, 12 triangles once fan triangulated, closed, genus 0.
  const TriangleMesh cube = load(kModels + "/OFF/Cube.off");
  ASSERT_EQ(cube.triangles.size(), 12u);
  for (int steps = 0; steps <= 4; ++steps) {
    TriangleMesh out;
    SubdivideStats stats;
    ASSERT_FALSE(subdivide(cube, steps, &out, &stats)) << steps;
    EXPECT_EQ(stats.steps, steps);
    EXPECT_EQ(out.triangles.size(), 12u << (2 * steps)) << "exactly 4x per step";
    const Topology t = topology(out);
    EXPECT_TRUE(t.closed) << steps;
    EXPECT_TRUE(t.oriented) << steps;
    // Euler's formula for a closed genus-0 surface: V - E + F = 2, so V = 2 + F / 2.
    EXPECT_EQ(t.euler, 2) << steps;
    EXPECT_EQ(out.positions.size(), 2 + out.triangles.size() / 2) << steps;
    EXPECT_EQ(stats.boundary_edges, 0u);
    EXPECT_EQ(stats.euler_characteristic, 2);
    EXPECT_EQ(stats.dropped_faces, 0u);
    EXPECT_TRUE(out.colors.empty());
    // Loop's masks are convex combinations: the result stays inside the cube.
    for (const auto& p : out.positions)
      for (float c : p) EXPECT_LE(std::fabs(c), 0.5f);
  }
}

TEST(Subdivide, WusonSplitsItsNonManifoldVerticesAndKeepsEveryFace) {
  REQUIRE_MODELS();
  const TriangleMesh wuson = load(kModels + "/OBJ/WusonOBJ.obj");
  ASSERT_EQ(wuson.triangles.size(), 3732u);
  TriangleMesh out;
  SubdivideStats stats;
  ASSERT_FALSE(subdivide(wuson, 2, &out, &stats));
  EXPECT_EQ(out.triangles.size(), 3732u * 16u);
  // Measured on the model (docs/BENCHMARKS.md, "Large inputs"): 6 vertices where fans meet
  // without a shared edge, nothing else to fix; open (the boundary around its pieces).
  EXPECT_EQ(stats.split_vertices, 6u);
  EXPECT_EQ(stats.dropped_faces, 0u);
  EXPECT_EQ(stats.flipped_faces, 0u);
  EXPECT_EQ(stats.welded_vertices, 0u);
  EXPECT_GT(stats.boundary_edges, 0u);
  // Loop keeps V - E + F with boundaries too (each boundary edge splits in two, with a vertex).
  EXPECT_EQ(topology(out).euler, stats.euler_characteristic);
  EXPECT_TRUE(topology(out).oriented);
  ASSERT_EQ(stats.warnings.size(), 1u);
  EXPECT_NE(stats.warnings[0].find("6 vertices join fans"), std::string::npos) << stats.warnings[0];
}

TEST(Subdivide, MinTrianglesTakesTheFewestSteps) {
  const TriangleMesh octa = octahedron();
  for (const auto& [min, steps] : std::vector<std::pair<std::uint64_t, int>>{{1, 0}, {8, 0}, {9, 1}, {32, 1}, {33, 2}, {2048, 4}}) {
    SubdivideOptions o;
    o.min_triangles = min;
    TriangleMesh out;
    SubdivideStats stats;
    ASSERT_FALSE(subdivideLoop("octa", octa, o, &out, &stats)) << min;
    EXPECT_EQ(stats.steps, steps) << min;
    EXPECT_EQ(out.triangles.size(), 8u << (2 * steps)) << min;
  }
}

TEST(Subdivide, ColoursFollowEdgesLinearly) {
  REQUIRE_MODELS();
  const TriangleMesh cube = load(kModels + "/OBJ/cube_with_vertexcolors.obj");
  ASSERT_EQ(cube.colors.size(), 8u);
  TriangleMesh out;
  SubdivideStats stats;
  ASSERT_FALSE(subdivide(cube, 1, &out, &stats));
  ASSERT_EQ(out.colors.size(), out.positions.size());
  // The old vertices keep their colours; a new vertex has the mean of its edge's two ends, so
  // every new colour is the mean of two of the old ones.
  for (std::size_t i = 0; i < 8; ++i) EXPECT_EQ(out.colors[i], cube.colors[i]) << i;
  for (std::size_t i = 8; i < out.colors.size(); ++i) {
    bool found = false;
    for (std::size_t a = 0; a < 8 && !found; ++a)
      for (std::size_t b = a + 1; b < 8 && !found; ++b) {
        bool same = true;
        for (int k = 0; k < 4; ++k) same = same && out.colors[i][k] == 0.5f * (cube.colors[a][k] + cube.colors[b][k]);
        found = same;
      }
    EXPECT_TRUE(found) << "vertex " << i;
  }
}

TEST(Subdivide, HighValenceVerticesAreSafe) {
  // A closed double cone of 120 sides: both apexes have valence 120, past LoopT's built-in
  // weight table of 50 (which it indexes unchecked).
  TriangleMesh m;
  const int n = 120;
  for (int i = 0; i < n; ++i) {
    const double a = 2.0 * M_PI * i / n;
    m.positions.push_back({static_cast<float>(std::cos(a)), static_cast<float>(std::sin(a)), 0.0f});
  }
  m.positions.push_back({0, 0, 1});
  m.positions.push_back({0, 0, -1});
  for (std::uint32_t i = 0; i < static_cast<std::uint32_t>(n); ++i) {
    const std::uint32_t j = (i + 1) % n;
    m.triangles.push_back({i, j, static_cast<std::uint32_t>(n)});
    m.triangles.push_back({j, i, static_cast<std::uint32_t>(n + 1)});
  }
  TriangleMesh out;
  SubdivideStats stats;
  ASSERT_FALSE(subdivide(m, 1, &out, &stats));
  EXPECT_EQ(stats.max_valence, n);
  // The apex moves towards its ring (z = 0) by Loop's weight for valence n:
  // alpha(n) = (40 - (3 + 2 cos(2 pi / n))^2) / 64, new z = 1 - alpha.
  const double t = 3.0 + 2.0 * std::cos(2.0 * M_PI / n);
  EXPECT_NEAR(out.positions[n][2], 1.0 - (40.0 - t * t) / 64.0, 1e-6);
  EXPECT_NEAR(out.positions[n + 1][2], -(1.0 - (40.0 - t * t) / 64.0), 1e-6);
  ASSERT_FALSE(subdivide(m, 3, &out, &stats));
  EXPECT_EQ(topology(out).euler, 2);
  EXPECT_TRUE(topology(out).closed);
  for (const auto& p : out.positions)
    for (float c : p) EXPECT_TRUE(std::isfinite(c) && std::fabs(c) <= 1.0f);
}

TEST(Subdivide, NonManifoldInputIsFixedUpAndCounted) {
  {  // Two octahedra touching at one vertex: split into one vertex per fan.
    TriangleMesh m = octahedron();
    const TriangleMesh b = octahedron();
    const auto base = static_cast<std::uint32_t>(m.positions.size());
    for (auto p : b.positions) m.positions.push_back({p[0] + 2.0f, p[1], p[2]});  // b's vertex 1 at (1,0,0)
    for (auto t : b.triangles) {
      std::array<std::uint32_t, 3> w{};
      for (int k = 0; k < 3; ++k) w[k] = t[k] + base;
      m.triangles.push_back(w);
    }
    TriangleMesh out;
    SubdivideStats stats;
    ASSERT_FALSE(subdivide(m, 1, &out, &stats));
    EXPECT_EQ(stats.welded_vertices, 1u);
    EXPECT_EQ(stats.split_vertices, 1u);
    EXPECT_EQ(stats.dropped_faces, 0u);
    EXPECT_EQ(stats.components, 2u);
    EXPECT_EQ(out.triangles.size(), 64u);
    EXPECT_EQ(topology(out).euler, 4) << "two closed genus-0 surfaces";
    EXPECT_TRUE(topology(out).closed);
  }
  {  // One face turned over: turned back.
    TriangleMesh m = octahedron();
    std::swap(m.triangles[3][1], m.triangles[3][2]);
    TriangleMesh out;
    SubdivideStats stats;
    ASSERT_FALSE(subdivide(m, 1, &out, &stats));
    EXPECT_EQ(stats.flipped_faces, 1u);
    EXPECT_TRUE(topology(out).closed);
    EXPECT_TRUE(topology(out).oriented);
  }
  {  // A third face on an edge and a repeated face: dropped.
    TriangleMesh m = octahedron();
    m.positions.push_back({0, 0, 3});
    m.triangles.push_back({0, 2, 6});  // on edge 0-2 with two faces already
    m.triangles.push_back({4, 2, 0});  // the first face again, turned over
    TriangleMesh out;
    SubdivideStats stats;
    ASSERT_FALSE(subdivide(m, 1, &out, &stats));
    EXPECT_EQ(stats.dropped_faces, 2u);
    EXPECT_EQ(stats.dropped_vertices, 1u);
    EXPECT_EQ(out.triangles.size(), 32u);
    EXPECT_TRUE(topology(out).closed);
    EXPECT_EQ(stats.warnings.size(), 2u);
  }
  {  // A Moebius strip cannot be oriented: whatever the orientation pass does, OpenMesh refuses
     // one face where the strip closes, and that face goes.
    TriangleMesh m;
    const int k = 12;
    for (int i = 0; i < k; ++i) {
      const double a = 2.0 * M_PI * i / k, w = 0.3 * std::cos(a / 2);
      m.positions.push_back({static_cast<float>((1 + w) * std::cos(a)), static_cast<float>((1 + w) * std::sin(a)),
                             static_cast<float>(0.3 * std::sin(a / 2))});
      m.positions.push_back({static_cast<float>((1 - w) * std::cos(a)), static_cast<float>((1 - w) * std::sin(a)),
                             static_cast<float>(-0.3 * std::sin(a / 2))});
    }
    for (std::uint32_t i = 0; i < static_cast<std::uint32_t>(k); ++i) {
      std::uint32_t b0 = 2 * ((i + 1) % k), b1 = b0 + 1;
      if (i + 1 == static_cast<std::uint32_t>(k)) std::swap(b0, b1);  // the half twist
      m.triangles.push_back({2 * i, b0, 2 * i + 1});
      m.triangles.push_back({2 * i + 1, b0, b1});
    }
    TriangleMesh out;
    SubdivideStats stats;
    ASSERT_FALSE(subdivide(m, 2, &out, &stats));
    EXPECT_EQ(stats.dropped_faces, 1u);
    EXPECT_EQ(out.triangles.size(), 23u * 16u);
    EXPECT_TRUE(topology(out).oriented);
    bool warned = false;
    for (const auto& w : stats.warnings) warned = warned || w.find("non-orientable") != std::string::npos;
    EXPECT_TRUE(warned);
  }
  {  // Nothing left: every triangle collapses.
    TriangleMesh m;
    m.positions = {{0, 0, 0}, {0, 0, 0}, {1, 0, 0}};
    m.triangles = {{0, 1, 2}};
    TriangleMesh out;
    SubdivideStats stats;
    const Error e = subdivide(m, 1, &out, &stats);
    EXPECT_EQ(e.code, ErrorCode::InvalidInput);
    EXPECT_NE(e.message.find("test mesh: no face is left"), std::string::npos) << e.message;
  }
}

TEST(Subdivide, BadArgumentsAndBudgetsFailBeforeAnyWork) {
  const TriangleMesh octa = octahedron();
  TriangleMesh out;
  SubdivideStats stats;
  EXPECT_EQ(subdivide(octa, 17, &out, &stats).code, ErrorCode::InvalidArgument);
  EXPECT_EQ(subdivide(octa, -2, &out, &stats).code, ErrorCode::InvalidArgument);
  EXPECT_EQ(subdivide(octa, -1, &out, &stats).code, ErrorCode::InvalidArgument) << "neither steps nor a minimum";
  EXPECT_EQ(subdivide(TriangleMesh{}, 1, &out, &stats).code, ErrorCode::InvalidInput);
  TriangleMesh bad = octa;
  bad.triangles[2][1] = 99;
  EXPECT_EQ(subdivide(bad, 1, &out, &stats).code, ErrorCode::InvalidInput);
  bad = octa;
  bad.positions[1][0] = NAN;
  EXPECT_EQ(subdivide(bad, 1, &out, &stats).code, ErrorCode::InvalidInput);
  bad = octa;
  bad.colors.resize(2);
  EXPECT_EQ(subdivide(bad, 1, &out, &stats).code, ErrorCode::InvalidInput);

  SubdivideOptions o;
  o.min_triangles = std::uint64_t{1} << 40;  // absurd: far past the default limit
  Error e = subdivideLoop("octa", octa, o, &out, &stats);
  EXPECT_EQ(e.code, ErrorCode::OverBudget);
  EXPECT_NE(e.message.find("--max-triangles"), std::string::npos) << e.message;
  EXPECT_EQ(stats.steps, 0) << "refused before the first step";
  o.min_triangles = 100;
  o.max_triangles = 127;  // 8 * 4^2 = 128
  EXPECT_EQ(subdivideLoop("octa", octa, o, &out, &stats).code, ErrorCode::OverBudget);
  o.max_triangles = 128;
  EXPECT_FALSE(subdivideLoop("octa", octa, o, &out, &stats));
  o.min_triangles = 8u << 16;
  o.max_triangles = kSubdivideDefaultMaxTriangles;
  o.max_memory = 1 << 20;
  e = subdivideLoop("octa", octa, o, &out, &stats);
  EXPECT_EQ(e.code, ErrorCode::OverBudget);
  EXPECT_NE(e.message.find("--max-memory"), std::string::npos) << e.message;
  EXPECT_EQ(stats.steps, 0);
  EXPECT_TRUE(out.triangles.empty());
  // The estimate for that request is the model's largest step: 8 steps to 524,288 faces.
  EXPECT_EQ(stats.estimated_peak_bytes,
            estimateSubdivideBytes(262146, 786432, 524288, 196608, /*colors=*/false));
}

TEST(Subdivide, CancelledBeforeAStep) {
  struct Stop : Progress {
    bool poll(float) override { return false; }
  } stop;
  TriangleMesh out;
  SubdivideStats stats;
  SubdivideOptions o;
  o.steps = 2;
  const Error e = subdivideLoop("octa", octahedron(), o, &out, &stats, &stop);
  EXPECT_EQ(e.code, ErrorCode::Cancelled);
  EXPECT_TRUE(out.triangles.empty());
}

TEST(Subdivide, PlyIsDeterministicAndReadsBack) {
  REQUIRE_MODELS();
  const TriangleMesh cube = load(kModels + "/OBJ/cube_with_vertexcolors.obj");
  TriangleMesh out;
  SubdivideStats stats;
  ASSERT_FALSE(subdivide(cube, 2, &out, &stats));
  const std::string a = tmpDir() + "/subdiv_a.ply", b = tmpDir() + "/subdiv_b.ply";
  ASSERT_FALSE(writeMeshPly(out, a, "test"));
  TriangleMesh again;
  ASSERT_FALSE(subdivide(cube, 2, &again, &stats));
  ASSERT_FALSE(writeMeshPly(again, b, "test"));
  EXPECT_EQ(readAll(a), readAll(b));
  const std::vector<std::uint8_t> bytes = readAll(a);
  const std::string text(bytes.begin(), bytes.end());
  const std::size_t data = text.find("end_header\n") + 11;
  EXPECT_EQ(text.rfind("ply\nformat binary_little_endian 1.0\ncomment test\nelement vertex ", 0), 0u);
  EXPECT_EQ(bytes.size(), data + 15 * out.positions.size() + 13 * out.triangles.size());

  Scene back;
  ASSERT_FALSE(importScene(a, &back));
  ASSERT_EQ(back.parts.size(), 1u);
  const MeshPart& p = back.parts[0];
  EXPECT_EQ(p.triangles, out.triangles);
  EXPECT_EQ(p.positions, out.positions);
  ASSERT_EQ(p.colors.size(), out.colors.size());
  // sRGB bytes: the input's colours (written to 5 decimals, about 8 bits) come back at its own
  // vertices.
  for (std::size_t i = 0; i < 8; ++i)
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(p.colors[i][k], cube.colors[i][k], 1e-4f) << i;

  EXPECT_EQ(writeMeshPly(out, tmpDir() + "/no/such/dir/x.ply", "").code, ErrorCode::IoError);
  EXPECT_EQ(writeMeshPly(out, tmpDir() + "/c.ply", "two\nlines").code, ErrorCode::InvalidArgument);
  EXPECT_FALSE(exists(tmpDir() + "/c.ply"));
}

namespace {

struct ToolRun {
  int code = -1;
  std::string out;
};
ToolRun runTool(const std::string& args) {
  const auto r = svo::test::runCommand(quote(kSubdivide) + " " + args);
  return {r.code, r.out};
}

class SubdivideCli : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!exists(kSubdivide)) GTEST_SKIP() << kSubdivide << " not built";
    if (!fs::is_directory(kModels)) GTEST_SKIP() << kModels << " is absent";
    dir_ = tmpDir() + "/subdiv_cli_" + ::testing::UnitTest::GetInstance()->current_test_info()->name();
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  std::string dir_;
};

}  // namespace

TEST_F(SubdivideCli, SameBytesEveryRunAndSvoBakeBakesIt) {
  const std::string in = kModels + "/OFF/Cube.off";
  const std::string a = dir_ + "/a.ply", b = dir_ + "/b.ply";
  ToolRun r = runTool(quote(in) + " -o " + quote(a) + " --min-triangles 700");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("768 triangles, 386 vertices (3 Loop steps)"), std::string::npos) << r.out;
  ASSERT_EQ(runTool(quote(in) + " -o " + quote(b) + " --steps 3 --quiet").code, 0);
  EXPECT_EQ(readAll(a), readAll(b));

  Scene back;
  ASSERT_FALSE(importScene(a, &back));
  EXPECT_EQ(back.stats.triangles, 768u);
  EXPECT_TRUE(back.parts[0].colors.empty());
  const std::string svo = dir_ + "/a.svo";
  const auto bake = svo::test::runCommand(quote(svo::bake::clitest::kBake) + " " + quote(a) + " -o " + quote(svo) +
                                          " --resolution 32 --quiet");
  ASSERT_EQ(bake.code, 0) << bake.out;
  EXPECT_GT(readAll(svo).size(), 0u);
}

TEST_F(SubdivideCli, BadInputsGiveDocumentedExitCodesAndNoOutput) {
  const std::string out = dir_ + "/out.ply";
  const std::string cube = quote(kModels + "/OFF/Cube.off");
  {
    std::ofstream(dir_ + "/bad.ply") << "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\n1\n";
  }
  struct Case {
    std::string args;
    int code;
    std::string message;
  };
  const std::vector<Case> cases = {
      {quote(dir_ + "/missing.obj") + " -o " + quote(out) + " --steps 1", 2, "missing.obj: cannot open"},
      {quote(dir_ + "/bad.ply") + " -o " + quote(out) + " --steps 1", 3, "bad.ply"},
      {quote(kModels + "/invalid/OutOfMemory.off") + " -o " + quote(out) + " --steps 1", 3, "OutOfMemory.off"},
      {cube + " -o " + quote(out) + " --min-triangles 1000000000000000", 1, "exceeds --max-triangles"},
      {cube + " -o " + quote(out) + " --min-triangles 900 --max-triangles 1000", 4, "would give 3072 triangles, over the limit of 1000"},
      {cube + " -o " + quote(out) + " --steps 8 --max-memory 1M", 4, "--max-memory"},
      {cube + " -o " + quote(out) + " --steps 17", 1, "--steps '17'"},
      {cube + " -o " + quote(out) + " --steps 1 --min-triangles 10", 1, "exactly one of"},
      {cube + " -o " + quote(out), 1, "exactly one of"},
      {cube + " --steps 1", 1, "no output file"},
      {cube + " -o " + quote(out) + " --steps 1 --frobnicate", 1, "unknown option"},
      {cube + " -o " + quote(dir_ + "/no/such/dir/x.ply") + " --steps 1", 2, "x.ply"},
  };
  for (const Case& c : cases) {
    const ToolRun r = runTool(c.args);
    EXPECT_EQ(r.code, c.code) << c.args << "\n" << r.out;
    EXPECT_NE(r.out.find("svo-subdivide error: "), std::string::npos) << c.args << "\n" << r.out;
    EXPECT_NE(r.out.find(c.message), std::string::npos) << c.args << "\n" << r.out;
    if (c.code == 1) {
      EXPECT_NE(r.out.find("svo-subdivide --help"), std::string::npos) << r.out;
    }
    expectNoOutput(out);
  }
  EXPECT_EQ(runTool("--help").code, 0);
}

TEST_F(SubdivideCli, MakeSubdividedWritesTheQuickModel) {
  if (!exists("/usr/share/assimp/models/OBJ/WusonOBJ.obj")) GTEST_SKIP() << "WusonOBJ.obj absent";
  const std::string out = dir_ + "/w.ply";
  const std::string build = quote(SVO_BINARY_DIR);
  auto r = svo::test::runCommand("bash " + quote(kScript) + " --quick --build " + build + " -o " + quote(out));
  ASSERT_EQ(r.code, 0) << r.out;
  Scene back;
  ASSERT_FALSE(importScene(out, &back));
  EXPECT_EQ(back.stats.triangles, 3732u * 64u) << "3 Loop steps on Wuson";
  const std::string second = dir_ + "/w2.ply";
  ASSERT_EQ(svo::test::runCommand("bash " + quote(kScript) + " --quick --build " + build + " -o " + quote(second)).code, 0);
  EXPECT_EQ(readAll(out), readAll(second));

  r = svo::test::runCommand("bash " + quote(kScript) + " --quick --build " + quote(dir_ + "/nowhere") + " -o " +
                            quote(dir_ + "/x.ply"));
  EXPECT_EQ(r.code, 5) << r.out;
  EXPECT_NE(r.out.find("not built"), std::string::npos) << r.out;
  r = svo::test::runCommand("bash " + quote(kScript) + " --quick");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_FALSE(exists(dir_ + "/x.ply"));
}
