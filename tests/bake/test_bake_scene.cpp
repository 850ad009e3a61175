// glTF kept as instances: bake::importInstancedScene (distinct meshes in mesh space, node world
// transforms), meshFileStems, and svo-bake --scene-out as a user runs it (the scene file loads
// with the runtime, one .svo per distinct mesh, no output on failure).
#include <gtest/gtest.h>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "../common/interrupt_child.h"
#include "bake_cli_util.h"
#include "svo/bake/import.h"
#include "svo/format/format.h"
#include "svo/runtime/scene_file.h"

using namespace svo;
using namespace svo::bake;
namespace fs = std::filesystem;

namespace {

const std::string kEngine = std::string(SVO_ASSIMP_MODELS_DIR) + "/glTF2/2CylinderEngine-glTF-Binary/2CylinderEngine.glb";

class Dir {
 public:
  Dir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = fs::temp_directory_path() / ("svo_bake_scene_" + std::string(info->name()) + "_" + std::to_string(::getpid()));
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~Dir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  std::string file(const std::string& n) const { return (path_ / n).string(); }
  std::vector<std::string> list() const {
    std::vector<std::string> r;
    for (const auto& e : fs::directory_iterator(path_)) r.push_back(e.path().filename().string());
    std::sort(r.begin(), r.end());
    return r;
  }

 private:
  fs::path path_;
};

// A glTF with a tetrahedron mesh used by three nodes (a TRS child under a matrix parent, a
// plain root, a root with a zero scale), a triangle mesh named "Tri.angle" used once, and a
// POINTS-only mesh used once.
std::string writeSample(const Dir& dir) {
  const std::vector<float> tet = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1};
  const std::vector<std::uint32_t> tetIdx = {0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3};
  const std::vector<float> tri = {0, 0, 0, 2, 0, 0, 0, 2, 0};
  std::vector<std::uint8_t> bin;
  auto put = [&](const void* p, std::size_t n) {
    const auto* b = static_cast<const std::uint8_t*>(p);
    bin.insert(bin.end(), b, b + n);
  };
  put(tet.data(), tet.size() * 4);       // view 0: 48 bytes
  put(tetIdx.data(), tetIdx.size() * 4);  // view 1: 48 bytes
  put(tri.data(), tri.size() * 4);        // view 2: 36 bytes
  std::ofstream(dir.file("s.bin"), std::ios::binary).write(reinterpret_cast<const char*>(bin.data()),
                                                            static_cast<std::streamsize>(bin.size()));
  const double s = std::sqrt(0.5);
  nlohmann::json j = {
      {"asset", {{"version", "2.0"}}},
      {"buffers", {{{"byteLength", bin.size()}, {"uri", "s.bin"}}}},
      {"bufferViews",
       {{{"buffer", 0}, {"byteOffset", 0}, {"byteLength", 48}},
        {{"buffer", 0}, {"byteOffset", 48}, {"byteLength", 48}},
        {{"buffer", 0}, {"byteOffset", 96}, {"byteLength", 36}}}},
      {"accessors",
       {{{"bufferView", 0}, {"componentType", 5126}, {"count", 4}, {"type", "VEC3"}},
        {{"bufferView", 1}, {"componentType", 5125}, {"count", 12}, {"type", "SCALAR"}},
        {{"bufferView", 2}, {"componentType", 5126}, {"count", 3}, {"type", "VEC3"}}}},
      {"meshes",
       {{{"name", "tet"}, {"primitives", {{{"attributes", {{"POSITION", 0}}}, {"indices", 1}}}}},
        {{"name", "Tri.angle"}, {"primitives", {{{"attributes", {{"POSITION", 2}}}}}}},
        {{"name", "dots"}, {"primitives", {{{"attributes", {{"POSITION", 2}}}, {"mode", 0}}}}}}},
      {"nodes",
       {// 0: parent, matrix = translation (10, 0, 0)
        {{"children", {1}}, {"matrix", {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 10, 0, 0, 1}}},
        // 1: tet, T(0,0,5) R(90 about z) S(2)
        {{"mesh", 0}, {"translation", {0, 0, 5}}, {"rotation", {0, 0, s, s}}, {"scale", {2, 2, 2}}},
        // 2: tet untransformed
        {{"mesh", 0}, {"name", "plain"}},
        // 3: tet with a zero scale: left out
        {{"mesh", 0}, {"scale", {1, 0, 1}}},
        // 4: triangle, translated
        {{"mesh", 1}, {"translation", {0, -3, 0}}},
        // 5: points only: left out
        {{"mesh", 2}}}},
      {"scenes", {{{"nodes", {0, 2, 3, 4, 5}}}}},
      {"scene", 0}};
  std::ofstream(dir.file("s.gltf")) << j.dump();
  return dir.file("s.gltf");
}

bool hasWarning(const InstancedScene& s, const std::string& needle) {
  for (const auto& w : s.warnings)
    if (w.find(needle) != std::string::npos) return true;
  return false;
}

}  // namespace

TEST(ImportInstanced, DistinctMeshesInMeshSpaceAndNodeTransforms) {
  Dir dir;
  const std::string path = writeSample(dir);
  InstancedScene sc;
  const Error e = importInstancedScene(path, {}, &sc);
  ASSERT_FALSE(e) << e.message;
  ASSERT_EQ(sc.meshes.size(), 2u) << "the tetrahedron once, the triangle once, the points mesh left out";
  EXPECT_EQ(sc.meshes[0].name, "tet");
  EXPECT_EQ(sc.meshes[0].gltf_mesh, 0);
  EXPECT_EQ(sc.meshes[1].name, "Tri.angle");
  EXPECT_EQ(sc.meshes[0].scene.stats.triangles, 4u);
  // Mesh space: the file's positions, untransformed.
  EXPECT_EQ(sc.meshes[0].scene.bounds_min, (std::array<float, 3>{0, 0, 0}));
  EXPECT_EQ(sc.meshes[0].scene.bounds_max, (std::array<float, 3>{1, 1, 1}));
  EXPECT_EQ(sc.meshes[1].scene.bounds_max, (std::array<float, 3>{2, 2, 0}));
  EXPECT_EQ(sc.stats.meshes, 2u);
  EXPECT_EQ(sc.stats.triangles, 5u);
  EXPECT_EQ(sc.stats.scene_nodes, 6u);

  ASSERT_EQ(sc.instances.size(), 3u);
  EXPECT_EQ(sc.instances[0].gltf_node, 1);
  EXPECT_EQ(sc.instances[0].mesh, 0u);
  // T(10,0,0) * T(0,0,5) * Rz(90) * S(2), column-major.
  const std::array<double, 16> expect = {0, 2, 0, 0, -2, 0, 0, 0, 0, 0, 2, 0, 10, 0, 5, 1};
  for (int k = 0; k < 16; ++k) EXPECT_NEAR(sc.instances[0].to_world[k], expect[k], 1e-12) << k;
  EXPECT_EQ(sc.instances[1].gltf_node, 2);
  EXPECT_EQ(sc.instances[1].node_name, "plain");
  EXPECT_EQ(sc.instances[1].to_world, (std::array<double, 16>{1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1}));
  EXPECT_EQ(sc.instances[2].gltf_node, 4);
  EXPECT_EQ(sc.instances[2].mesh, 1u);
  EXPECT_EQ(sc.instances[2].to_world[13], -3.0);

  EXPECT_TRUE(hasWarning(sc, "node #3: its world transform is singular")) << sc.warnings.size();
  EXPECT_TRUE(hasWarning(sc, "mesh 'dots': no non-degenerate triangles; left out with its 1 instance"));
  for (const auto& w : sc.warnings) EXPECT_NE(w.find(path), std::string::npos) << w;
}

TEST(ImportInstanced, OtherFormatsAreUnsupported) {
  InstancedScene sc;
  const std::string obj = clitest::octahedron();
  Error e = importInstancedScene(obj, {}, &sc);
  EXPECT_EQ(e.code, ErrorCode::Unsupported) << e.message;
  EXPECT_NE(e.message.find(obj + ": only glTF 2.0 files (.gltf, .glb) can be imported as instances"), std::string::npos)
      << e.message;
  Dir dir;
  e = importInstancedScene(dir.file("missing.glb"), {}, &sc);
  EXPECT_EQ(e.code, ErrorCode::IoError) << e.message;
  EXPECT_TRUE(sc.meshes.empty());
}

TEST(ImportInstanced, EngineMatchesTheFlattenedImport) {
  if (!fs::exists(kEngine)) GTEST_SKIP() << kEngine << " is absent";
  InstancedScene sc;
  const Error e = importInstancedScene(kEngine, {}, &sc);
  ASSERT_FALSE(e) << e.message;
  Scene flat;
  ASSERT_FALSE(importScene(kEngine, &flat));
  // 67 mesh nodes use 29 distinct meshes.
  EXPECT_EQ(sc.instances.size(), 67u);
  EXPECT_EQ(sc.meshes.size(), 29u);
  // Every instance's mesh, moved by its transform, gives the flattened import back: the same
  // triangle count (degenerate ones included: rounding differs between the spaces) and bounds.
  std::uint64_t tris = 0;
  std::array<double, 3> lo{1e300, 1e300, 1e300}, hi{-1e300, -1e300, -1e300};
  for (const auto& inst : sc.instances) {
    const Scene& m = sc.meshes[inst.mesh].scene;
    tris += m.stats.triangles + m.stats.degenerate_triangles;
    const auto& w = inst.to_world;
    for (const auto& part : m.parts)
      for (const auto& p : part.positions)
        for (int r = 0; r < 3; ++r) {
          const double v = w[r] * p[0] + w[4 + r] * p[1] + w[8 + r] * p[2] + w[12 + r];
          lo[r] = std::min(lo[r], v);
          hi[r] = std::max(hi[r], v);
        }
  }
  EXPECT_EQ(tris, flat.stats.triangles + flat.stats.degenerate_triangles);
  for (int r = 0; r < 3; ++r) {
    EXPECT_NEAR(lo[r], flat.bounds_min[r], 1e-2) << r;
    EXPECT_NEAR(hi[r], flat.bounds_max[r], 1e-2) << r;
  }
}

TEST(ImportInstanced, MeshFileStemsAreSanitisedAndUnique) {
  InstancedScene sc;
  for (const char* n : {"body", "Body", "body", "a/b\\..c", "", "...", "mesh4", "x y:z*?", "body_2"}) {
    InstancedMesh m;
    m.name = n;
    m.gltf_mesh = static_cast<int>(sc.meshes.size());
    sc.meshes.push_back(std::move(m));
  }
  sc.meshes.push_back({});
  sc.meshes.back().name = std::string(100, 'q');
  const std::vector<std::string> stems = meshFileStems(sc);
  const std::vector<std::string> expect = {"body", "Body_2", "body_3", "a_b___c", "mesh4",
                                           "mesh5", "mesh4_2", "x_y_z", "body_2_2", std::string(48, 'q')};
  EXPECT_EQ(stems, expect);
}

// ---- svo-bake --scene-out ------------------------------------------------------------------

using clitest::BakeCli;
using clitest::runBake;

TEST_F(BakeCli, SceneOutWritesOneSvoPerMeshAndALoadableScene) {
  Dir dir;
  const std::string in = writeSample(dir);
  fs::create_directories(dir.file("out"));
  const std::string scene = dir.file("out/scene.json");
  const auto r = runBake({in, "--scene-out", scene, "--resolution", "16", "-j", "2"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.err.find("2 distinct meshes, 3 instances"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("node #3: its world transform is singular"), std::string::npos) << r.err;
  std::vector<std::string> files;
  for (const auto& e : fs::directory_iterator(dir.file("out"))) files.push_back(e.path().filename().string());
  std::sort(files.begin(), files.end());
  EXPECT_EQ(files, (std::vector<std::string>{"Tri_angle.svo", "scene.json", "tet.svo"}));

  runtime::Scene loaded;
  runtime::SceneFileInfo info;
  const runtime::Error le = runtime::loadSceneFile(scene, &loaded, &info);
  ASSERT_TRUE(le.ok()) << le.message;
  EXPECT_EQ(info.distinct_files, 2u);
  ASSERT_EQ(info.description.instances.size(), 3u);
  // ids: glTF node index + 1.
  EXPECT_EQ(info.description.instances[0].id, 2u);
  EXPECT_EQ(info.description.instances[1].id, 3u);
  EXPECT_EQ(info.description.instances[2].id, 5u);
  const runtime::Transform& t = info.description.instances[0].transform;
  const float expect[16] = {0, 2, 0, 0, -2, 0, 0, 0, 0, 0, 2, 0, 10, 0, 5, 1};
  for (int k = 0; k < 16; ++k) EXPECT_NEAR(t.m[k], expect[k], 1e-6) << k;
  EXPECT_TRUE(info.description.instances[1].transform.isIdentity());
  // Each object in mesh space: the tetrahedron's header bounds are the unit corner.
  const runtime::SvoObject& tet = loaded.object(info.object_handles[0]);
  EXPECT_EQ(tet.bounds().max.x, 1.0f);
  EXPECT_EQ(tet.header().resolution, 16u);

  // Deterministic: a second run gives the same bytes.
  const std::string scene2 = dir.file("again.json");
  ASSERT_EQ(runBake({in, "--scene-out", scene2, "--resolution", "16", "-j", "1", "--quiet"}).code, 0);
  EXPECT_EQ(clitest::readAll(scene), clitest::readAll(scene2));
  EXPECT_EQ(clitest::readAll(dir.file("out/tet.svo")), clitest::readAll(dir.file("tet.svo")));
}

TEST_F(BakeCli, SceneOutEngine) {
  if (!fs::exists(kEngine)) GTEST_SKIP() << kEngine << " is absent";
  Dir dir;
  const std::string scene = dir.file("engine.json");
  const auto r = runBake({kEngine, "--scene-out", scene, "--resolution", "16", "--quiet"});
  ASSERT_EQ(r.code, 0) << r.err;
  runtime::Scene loaded;
  runtime::SceneFileInfo info;
  const runtime::Error le = runtime::loadSceneFile(scene, &loaded, &info);
  ASSERT_TRUE(le.ok()) << le.message;
  EXPECT_EQ(loaded.objectCount(), 29u);
  EXPECT_EQ(loaded.instanceCount(), 67u);
  EXPECT_EQ(dir.list().size(), 30u) << "29 .svo files and the scene file, no temporaries";
  // The world box of the scene holds the flattened mesh's bounds (object boxes transformed are
  // at least as large as the transformed meshes).
  Scene flat;
  ASSERT_FALSE(importScene(kEngine, &flat));
  const runtime::Bounds wb = loaded.worldBounds();
  for (int r3 = 0; r3 < 3; ++r3) {
    EXPECT_LE(wb.min[r3], flat.bounds_min[r3] + 1e-2f) << r3;
    EXPECT_GE(wb.max[r3], flat.bounds_max[r3] - 1e-2f) << r3;
  }
}

TEST_F(BakeCli, SceneOutFailuresLeaveNothing) {
  Dir dir;
  const std::string in = writeSample(dir);
  fs::create_directories(dir.file("out"));
  const std::string scene = dir.file("out/scene.json");
  struct Case {
    std::vector<std::string> args;
    int code;
    const char* says;
  };
  const std::vector<Case> cases = {
      {{clitest::octahedron(), "--scene-out", scene}, 5, "only glTF 2.0 files (.gltf, .glb) can be imported as instances"},
      {{in, "--scene-out", scene, "-o", dir.file("out/x.svo")}, 1, "-o and --scene-out are mutually exclusive"},
      {{in, "--scene-out", scene, "--report", scene}, 1, "the report file must differ"},
      {{in, "--scene-out", scene, "--max-voxels", "10"}, 4, "mesh 'tet'"},
      {{in, "--scene-out", dir.file("missing/scene.json")}, 2, "missing/scene.json"},
      {{dir.file("nope.gltf"), "--scene-out", scene}, 2, "nope.gltf"},
  };
  for (const Case& c : cases) {
    const auto r = runBake(c.args);
    EXPECT_EQ(r.code, c.code) << c.args[0] << "\n" << r.err;
    EXPECT_NE(r.err.find(c.says), std::string::npos) << r.err;
    EXPECT_TRUE(fs::is_empty(dir.file("out"))) << "no output and no temporary: " << r.err;
  }
}

// --report with --scene-out: the run's keys at the top, one entry per mesh under "scene" with the
// sections a -o report has (they agree with the files written); a failed run writes the report
// with the error and nothing else.
TEST_F(BakeCli, SceneOutReport) {
  Dir dir;
  const std::string in = writeSample(dir);
  fs::create_directories(dir.file("out"));
  const std::string scene = dir.file("out/scene.json"), report = dir.file("report.json");
  const auto r = runBake({in, "--scene-out", scene, "--resolution", "16", "--report", report, "--quiet"});
  ASSERT_EQ(r.code, 0) << r.err;
  const auto j = nlohmann::json::parse(clitest::readAll(report));
  EXPECT_EQ(j.at("status"), "ok");
  EXPECT_EQ(j.at("output"), scene);
  EXPECT_EQ(j.at("parameters").at("resolution"), 16);
  for (const char* k : {"import", "voxelize", "levels", "redundant_nodes", "write", "total"})
    EXPECT_TRUE(j.at("timings_seconds").contains(k)) << k;
  EXPECT_GT(j.at("peak_memory_bytes").get<std::uint64_t>(), 0u);
  // The singular node's warning of the import.
  bool singular = false;
  for (const auto& w : j.at("warnings")) singular = singular || w.get<std::string>().find("singular") != std::string::npos;
  EXPECT_TRUE(singular) << j.at("warnings").dump();
  const auto& sc = j.at("scene");
  EXPECT_EQ(sc.at("objects"), 2);
  EXPECT_EQ(sc.at("instances"), 3);
  const auto& meshes = sc.at("meshes");
  ASSERT_EQ(meshes.size(), 2u);
  std::uint64_t triangles = 0;
  for (const auto& m : meshes) {
    const std::string path = m.at("path");
    ASSERT_TRUE(fs::exists(path)) << path;
    EXPECT_EQ(m.at("file").at("bytes").get<std::uint64_t>(), fs::file_size(path)) << path;
    svo::format::MappedFile mf;
    ASSERT_FALSE(svo::format::MappedFile::open(path, &mf)) << path;
    ASSERT_EQ(m.at("levels").size(), mf.view().levelCount()) << path;
    for (std::uint32_t l = 0; l < mf.view().levelCount(); ++l)
      EXPECT_EQ(m.at("levels")[l].at("nodes").get<std::uint64_t>(), mf.view().level(l).node_count) << path << " " << l;
    EXPECT_EQ(m.at("totals").at("leaf_voxels").get<std::uint64_t>(),
              mf.view().level(mf.view().levelCount() - 1).node_count);
    EXPECT_EQ(m.at("grid").at("resolution"), 16);
    EXPECT_EQ(m.at("shape").at("mode"), "slab");
    triangles += m.at("triangles").get<std::uint64_t>();
  }
  EXPECT_EQ(meshes[0].at("name"), "tet");
  EXPECT_EQ(sc.at("triangles").get<std::uint64_t>(), triangles);

  // A failure (a budget one mesh exceeds): the report says why; no scene file and no .svo.
  fs::remove_all(dir.file("out"));
  fs::create_directories(dir.file("out"));
  const auto f = runBake({in, "--scene-out", scene, "--max-voxels", "10", "--report", report, "--quiet"});
  EXPECT_EQ(f.code, 4) << f.err;
  EXPECT_TRUE(fs::is_empty(dir.file("out")));
  const auto e = nlohmann::json::parse(clitest::readAll(report));
  EXPECT_EQ(e.at("status"), "error");
  EXPECT_EQ(e.at("error").at("exit_code"), 4);
  EXPECT_NE(e.at("error").at("message").get<std::string>().find("mesh 'tet'"), std::string::npos) << e.dump();
  // An unwritable report is refused before any work, and nothing is written.
  const auto u = runBake({in, "--scene-out", scene, "--report", dir.file("missing/r.json"), "--quiet"});
  EXPECT_EQ(u.code, 2) << u.err;
  EXPECT_NE(u.err.find("(the report)"), std::string::npos) << u.err;
  EXPECT_TRUE(fs::is_empty(dir.file("out")));
}

TEST_F(BakeCli, SceneOutInterruptedLeavesNothing) {
  if (!fs::exists(kEngine)) GTEST_SKIP() << kEngine << " is absent";
  Dir dir;
  const std::string scene = dir.file("engine.json");
  // SIGINT once the second mesh starts: the first one's .svo is staged by then.
  const svo::testutil::InterruptedRun r = svo::testutil::interruptWhenSeen(
      {clitest::kBake, kEngine, "--scene-out", scene, "--resolution", "512"}, "mesh 2/", SIGINT);
  ASSERT_TRUE(r.marker_seen) << r.err;
  ASSERT_TRUE(WIFEXITED(r.wait_status)) << r.err;
  EXPECT_EQ(WEXITSTATUS(r.wait_status), 6) << r.err;
  EXPECT_NE(r.err.find("interrupted; no output written"), std::string::npos) << r.err;
  EXPECT_TRUE(dir.list().empty()) << "left: " << (dir.list().empty() ? "" : dir.list()[0]);
}
