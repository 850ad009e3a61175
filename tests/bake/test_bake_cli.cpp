// svo-bake as a user runs it: exit codes, messages, no output on failure, the report, and
// byte-identical output across thread counts and runs.
#include <gtest/gtest.h>

#include <cstring>

#include <fcntl.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "../common/interrupt_child.h"
#include "bake_cli_util.h"
#include "svo/format/format.h"

using namespace svo::bake::clitest;

TEST_F(BakeCli, BadFlagsExitOne) {
  const std::string in = octahedron(), out = tmpDir() + "/bad.svo";
  const std::vector<std::vector<std::string>> cases = {
      {in, "-o", out, "--resolution", "100"},
      {in, "-o", out, "--resolution", "0"},
      {in, "-o", out, "--resolution", "128x"},
      {in, "-o", out, "--voxel-size", "0"},
      {in, "-o", out, "--resolution", "64", "--voxel-size", "0.1"},
      {in, "-o", out, "-j", "0"},
      {in, "-o", out, "--frobnicate"},
      {in, "-o", out, "--shape", "sphere"},
      {in, "-o", out, "--shape"},
      {in},
      {"-o", out},
  };
  for (const auto& c : cases) {
    const Result r = runBake(c);
    std::string joined;
    for (const auto& a : c) joined += a + " ";
    EXPECT_EQ(r.code, 1) << joined << "\n" << r.err;
    EXPECT_NE(r.err.find("svo-bake --help"), std::string::npos) << r.err;
    expectNoOutput(out);
  }
  const Result r = runBake({in, "-o", out, "--resolution", "100"});
  EXPECT_NE(r.err.find("power of two"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("'100'"), std::string::npos) << r.err;
}

TEST_F(BakeCli, HelpAndVersion) {
  EXPECT_EQ(runBake({"--help"}).code, 0);
  const Result v = runBake({"--version"});
  EXPECT_EQ(v.code, 0);
  EXPECT_NE(v.err.find("svo-bake "), std::string::npos);
}

TEST_F(BakeCli, MissingInputExitTwo) {
  const std::string out = tmpDir() + "/missing.svo";
  const std::string in = tmpDir() + "/does-not-exist.obj";
  const Result r = runBake({in, "-o", out});
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find(in), std::string::npos) << r.err;
  expectNoOutput(out);
}

TEST_F(BakeCli, UnwritableOutputExitTwo) {
  const std::string out = tmpDir() + "/no-such-dir/out.svo";
  const Result r = runBake({octahedron(), "-o", out, "--resolution", "8"});
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find(out), std::string::npos) << r.err;
  EXPECT_FALSE(exists(out));
}

TEST_F(BakeCli, OverBudgetExitFourWithEstimate) {
  const std::string in = octahedron(), out = tmpDir() + "/budget.svo";
  const std::string report = tmpDir() + "/budget.json";
  Result r = runBake({in, "-o", out, "--resolution", "4096", "--max-voxels", "100000", "--report", report});
  EXPECT_EQ(r.code, 4) << r.err;
  EXPECT_NE(r.err.find("estimated "), std::string::npos) << r.err;
  expectNoOutput(out);
  // The message gives the same estimate as the report.
  const auto j = nlohmann::json::parse(readAll(report));
  const auto est = j.at("estimates").at("leaf_voxels").get<std::uint64_t>();
  EXPECT_GT(est, 100000u);
  EXPECT_NE(r.err.find(std::to_string(est)), std::string::npos) << r.err;
  EXPECT_EQ(j.at("status"), "error");
  EXPECT_EQ(j.at("error").at("exit_code"), 4);
  // Memory budget.
  r = runBake({in, "-o", out, "--resolution", "64", "--max-memory", "1M"});
  EXPECT_EQ(r.code, 4) << r.err;
  EXPECT_NE(r.err.find("estimated peak memory"), std::string::npos) << r.err;
  expectNoOutput(out);
}

TEST_F(BakeCli, MalformedInputsExitThreeWithoutOutput) {
  const std::string out = tmpDir() + "/malformed.svo";
  const std::string empty = tmpDir() + "/empty.obj";
  { std::ofstream f(empty); }
  const std::string truncated = tmpDir() + "/truncated.glb";
  {
    auto bytes = readAll(kModels + "/glTF2/BoxTextured-glTF-Binary/BoxTextured.glb");
    bytes.resize(bytes.size() / 2);
    std::ofstream f(truncated, std::ios::binary);
    f.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  }
  const std::vector<std::string> inputs = {
      kModels + "/glTF2/IndexOutOfRange/IndexOutOfRange.gltf",
      kModels + "/glTF2/IndexOutOfRange/AllIndicesOutOfRange.gltf",
      kModels + "/glTF2/BoxWithInfinites-glTF-Binary/BoxWithInfinites.glb",
      kModels + "/glTF2/TestNoRootNode/NoScene.gltf",
      kModels + "/glTF2/IncorrectVertexArrays/Cube.gltf",
      kModels + "/glTF2/RecursiveNodes/RecursiveNodes.gltf",
      kModels + "/glTF2/wrongTypes/badArray.gltf",
      empty,
      truncated,
  };
  for (const auto& in : inputs) {
    const Result r = runBake({in, "-o", out, "--resolution", "16"});
    EXPECT_EQ(r.code, 3) << in << "\n" << r.err;
    EXPECT_NE(r.err.find(in), std::string::npos) << "message does not name the file: " << r.err;
    expectNoOutput(out);
  }
  // A missing external buffer is an I/O error (exit 2), still without output.
  const Result r = runBake({kModels + "/glTF2/MissingBin/BoxTextured.gltf", "-o", out});
  EXPECT_EQ(r.code, 2) << r.err;
  expectNoOutput(out);
}

TEST_F(BakeCli, ByteIdenticalAcrossThreadsAndRuns) {
  const std::string in = kModels + "/glTF2/BoxTextured-glTF/BoxTextured.gltf";
  const std::string a = tmpDir() + "/j1.svo", b = tmpDir() + "/j2.svo", c = tmpDir() + "/j2b.svo";
  ASSERT_EQ(runBake({in, "-o", a, "--resolution", "64", "-j", "1", "--quiet"}).code, 0);
  ASSERT_EQ(runBake({in, "-o", b, "--resolution", "64", "-j", "2", "--quiet"}).code, 0);
  ASSERT_EQ(runBake({in, "-o", c, "--resolution", "64", "-j", "2", "--quiet"}).code, 0);
  const auto ba = readAll(a);
  ASSERT_GT(ba.size(), 128u);
  EXPECT_EQ(ba, readAll(b));
  EXPECT_EQ(ba, readAll(c));
}

TEST_F(BakeCli, NormalCountersInReportAndSameForAnyThreads) {
  // 2CylinderEngine: thin walls and tubes whose two faces meet in coarse cells (docs/BAKE.md,
  // "Parent normals at creases and thin parts").
  const std::string in = kModels + "/glTF2/2CylinderEngine-glTF-Binary/2CylinderEngine.glb";
  const std::string a = tmpDir() + "/eng1.svo", b = tmpDir() + "/eng2.svo";
  const Result ra = runBake({in, "-o", a, "--resolution", "64", "-j", "1", "--report", a + ".json"});
  ASSERT_EQ(ra.code, 0) << ra.err;
  ASSERT_EQ(runBake({in, "-o", b, "--resolution", "64", "-j", "2", "--quiet", "--report", b + ".json"}).code, 0);
  EXPECT_EQ(readAll(a), readAll(b));
  const auto ja = nlohmann::json::parse(readAll(a + ".json")), jb = nlohmann::json::parse(readAll(b + ".json"));
  const auto& la = ja.at("levels");
  ASSERT_EQ(la.size(), 7u);
  std::uint64_t disagreements = 0, clustered = 0;
  for (std::size_t l = 0; l < la.size(); ++l) {
    const auto d = la[l].at("normal_disagreements").get<std::uint64_t>();
    const auto c = la[l].at("normal_clustered").get<std::uint64_t>();
    EXPECT_LE(c, d);
    EXPECT_LE(d, la[l].at("nodes").get<std::uint64_t>());
    EXPECT_EQ(d, jb.at("levels")[l].at("normal_disagreements").get<std::uint64_t>());
    EXPECT_EQ(c, jb.at("levels")[l].at("normal_clustered").get<std::uint64_t>());
    disagreements += d;
    clustered += c;
  }
  EXPECT_EQ(la.back().at("normal_disagreements"), 0);  // leaves have no children
  EXPECT_GT(clustered, 0u);
  EXPECT_NE(ra.err.find(" " + std::to_string(disagreements) + " nodes with opposite child normals, " +
                        std::to_string(clustered) + " took one side's normal"),
            std::string::npos)
      << ra.err;
}

TEST_F(BakeCli, ReportAndMetadata) {
  const std::string in = kModels + "/glTF2/BoxTextured-glTF/BoxTextured.gltf";
  const std::string out = tmpDir() + "/report.svo", report = tmpDir() + "/report.json";
  const Result r = runBake({in, "-o", out, "--resolution", "32", "--report", report, "--quiet"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(r.err, "") << "--quiet printed something";
  const auto j = nlohmann::json::parse(readAll(report));
  EXPECT_EQ(j.at("status"), "ok");
  EXPECT_EQ(j.at("input_stats").at("triangles"), 12);
  EXPECT_EQ(j.at("input_stats").at("textures"), 1);
  EXPECT_GE(j.at("input_stats").at("scene_nodes").get<int>(), 1);
  const auto& levels = j.at("levels");
  ASSERT_EQ(levels.size(), 6u);
  EXPECT_EQ(levels[0].at("nodes"), 1);
  // A closed box whose faces lie on the grid's outer planes: the shell of the cube.
  EXPECT_EQ(levels[5].at("nodes"), 32 * 32 * 32 - 30 * 30 * 30);
  for (std::size_t l = 0; l + 1 < levels.size(); ++l) {
    EXPECT_EQ(levels[l].at("redundant_nodes").get<std::uint64_t>(),
              8 * levels[l].at("nodes").get<std::uint64_t>() - levels[l + 1].at("nodes").get<std::uint64_t>());
  }
  EXPECT_GT(j.at("peak_memory_bytes").get<std::uint64_t>(), 0u);
  EXPECT_GT(j.at("file").at("bytes_per_leaf_voxel").get<double>(), 0.0);
  for (const char* k : {"import", "voxelize", "levels", "redundant_nodes", "write", "total"}) {
    EXPECT_TRUE(j.at("timings_seconds").contains(k)) << k;
  }
  EXPECT_TRUE(j.at("warnings").is_array());
  // The file is valid and its metadata names the source by basename only.
  svo::format::MappedFile mf;
  ASSERT_FALSE(svo::format::MappedFile::open(out, &mf));
  ASSERT_FALSE(mf.view().validateFull());
  const auto meta = nlohmann::json::parse(std::string(mf.view().metadata()));
  EXPECT_EQ(meta.at("source").at("file"), "BoxTextured.gltf");
  EXPECT_EQ(std::string(mf.view().metadata()).find(kModels), std::string::npos);
  EXPECT_EQ(meta.at("bake").at("resolution"), 32);
}

// --shape slab (the default) writes format 1.1 with a Shape section per level; --shape cube a
// 1.0 file whose every section equals the slab file's section of the same type and level.
TEST_F(BakeCli, ShapeFlag) {
  const std::string in = kModels + "/glTF2/BoxTextured-glTF/BoxTextured.gltf";
  const std::string slab = tmpDir() + "/shape_slab.svo", cube = tmpDir() + "/shape_cube.svo";
  const std::string rs = tmpDir() + "/shape_slab.json", rc = tmpDir() + "/shape_cube.json";
  ASSERT_EQ(runBake({in, "-o", slab, "--resolution", "32", "--report", rs, "--quiet"}).code, 0);
  ASSERT_EQ(runBake({in, "-o", cube, "--resolution", "32", "--shape", "cube", "--report", rc, "--quiet"}).code, 0);
  const auto bs = readAll(slab), bc = readAll(cube);
  svo::format::View vs, vc;
  ASSERT_FALSE(svo::format::View::parse(bs.data(), bs.size(), &vs));
  ASSERT_FALSE(svo::format::View::parse(bc.data(), bc.size(), &vc));
  ASSERT_FALSE(vs.validateFull());
  ASSERT_FALSE(vc.validateFull());
  EXPECT_EQ(vs.header().version_minor, 2);
  EXPECT_EQ(vc.header().version_minor, 2);
  std::size_t shapeSections = 0;
  for (const auto& e : vs.sections()) {
    if (e.type == static_cast<std::uint32_t>(svo::format::SectionType::Shape)) {
      ++shapeSections;
      continue;
    }
    bool found = false;
    for (const auto& f : vc.sections()) {
      if (f.type != e.type || f.level != e.level) continue;
      found = true;
      ASSERT_EQ(e.size, f.size);
      EXPECT_EQ(0, std::memcmp(bs.data() + e.offset, bc.data() + f.offset, e.size)) << "section type " << e.type;
    }
    EXPECT_TRUE(found) << "section type " << e.type << " level " << e.level;
  }
  EXPECT_EQ(shapeSections, vs.levelCount());
  EXPECT_EQ(vc.sections().size() + vs.levelCount(), vs.sections().size());
  const auto js = nlohmann::json::parse(readAll(rs)), jc = nlohmann::json::parse(readAll(rc));
  EXPECT_EQ(js.at("parameters").at("shape"), "slab");
  EXPECT_EQ(jc.at("parameters").at("shape"), "cube");
  EXPECT_EQ(js.at("shape").at("format_version"), "1.2");
  EXPECT_EQ(jc.at("shape").at("format_version"), "1.2");
  EXPECT_EQ(js.at("file").at("breakdown").at("shape"), vs.header().node_count);
  EXPECT_EQ(jc.at("file").at("breakdown").at("shape"), 0);
  std::uint64_t full = 0;
  for (const auto& l : js.at("levels")) {
    full += l.at("shape_full_nodes").get<std::uint64_t>();
    std::uint64_t sum = 0;
    for (const auto& c : l.at("shape_half_codes")) sum += c.get<std::uint64_t>();
    EXPECT_EQ(sum, l.at("nodes").get<std::uint64_t>());
    EXPECT_FALSE(jc.at("levels")[l.at("level").get<std::size_t>()].contains("shape_full_nodes"));
  }
  EXPECT_EQ(js.at("shape").at("full_nodes").get<std::uint64_t>(), full);
  // The box's faces lie on the grid's outer planes: most leaves are plane slabs, and at
  // least the 12 edges' leaves hold two faces.
  const auto& leaf = js.at("levels").back();
  EXPECT_GT(leaf.at("shape_half_codes")[0].get<std::uint64_t>() + leaf.at("shape_half_codes")[1].get<std::uint64_t>() +
                leaf.at("shape_half_codes")[2].get<std::uint64_t>(),
            leaf.at("nodes").get<std::uint64_t>() * 8 / 10);
}

TEST_F(BakeCli, VoxelSizeChoosesResolution) {
  const std::string in = octahedron(), out = tmpDir() + "/vs.svo";
  ASSERT_EQ(runBake({in, "-o", out, "--voxel-size", "0.05", "--quiet"}).code, 0);  // 2 / 0.05 = 40 -> 64
  svo::format::MappedFile mf;
  ASSERT_FALSE(svo::format::MappedFile::open(out, &mf));
  EXPECT_EQ(mf.view().header().resolution, 64u);
  EXPECT_NEAR(mf.view().header().voxel_size, 0.05f, 1e-7);
}

TEST_F(BakeCli, SigintStopsWithoutOutput) {
  // A bake that takes many seconds; SIGINT once the import stage has finished (the line
  // "svo-bake: import: ..." on stderr), i.e. during voxelization. It must exit within 1 s.
  const std::string in = kModels + "/PLY/Wuson.ply", out = tmpDir() + "/sigint.svo";
  const svo::testutil::InterruptedRun r =
      svo::testutil::interruptWhenSeen({kBake, in, "-o", out, "--resolution", "4096", "--max-voxels", "1000000000",
                                   "--max-memory", "64G"},
                                  "import:", SIGINT);
  ASSERT_TRUE(r.marker_seen) << r.err;
  ASSERT_TRUE(WIFEXITED(r.wait_status)) << r.err;
  EXPECT_EQ(WEXITSTATUS(r.wait_status), 6) << r.err;
  EXPECT_NE(r.err.find("interrupted"), std::string::npos) << r.err;
  EXPECT_LT(r.seconds_to_exit, 1.0) << "SIGINT took " << r.seconds_to_exit << " s to act on";
  expectNoOutput(out);
}

// The up axis of the renderers' default view is recorded in the metadata: the source format's
// (glTF +y by its specification, STL +z, OBJ +y), or --up-axis; a bad value is an argument error.
TEST_F(BakeCli, RecordsTheUpAxis) {
  auto upAxisOf = [](const std::string& svo) {
    svo::format::MappedFile mf;
    if (svo::format::MappedFile::open(svo, &mf)) return std::string("<no file>");
    const auto meta = nlohmann::json::parse(std::string(mf.view().metadata()));
    return meta.contains("up_axis") ? meta.at("up_axis").get<std::string>() : std::string("<none>");
  };
  const std::string gltf = kModels + "/glTF2/BoxTextured-glTF/BoxTextured.gltf";
  const std::string stl = tmpDir() + "/octa.STL";  // upper-case extension: still STL
  {
    std::ofstream f(stl);
    f << "solid octa\n";
    const int v[8][3][3] = {{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}},   {{0, 1, 0}, {-1, 0, 0}, {0, 0, 1}},
                            {{-1, 0, 0}, {0, -1, 0}, {0, 0, 1}}, {{0, -1, 0}, {1, 0, 0}, {0, 0, 1}},
                            {{0, 1, 0}, {1, 0, 0}, {0, 0, -1}},  {{-1, 0, 0}, {0, 1, 0}, {0, 0, -1}},
                            {{0, -1, 0}, {-1, 0, 0}, {0, 0, -1}}, {{1, 0, 0}, {0, -1, 0}, {0, 0, -1}}};
    for (const auto& t : v) {
      f << "facet normal 0 0 0\nouter loop\n";
      for (const auto& p : t) f << "vertex " << p[0] << " " << p[1] << " " << p[2] << "\n";
      f << "endloop\nendfacet\n";
    }
    f << "endsolid octa\n";
  }
  const std::string out = tmpDir() + "/up.svo";
  struct Case {
    std::string in;
    std::vector<std::string> extra;
    const char* expect;
  };
  const Case cases[] = {
      {gltf, {}, "+y"},           {stl, {}, "+z"},           {octahedron(), {}, "+y"},
      {stl, {"--up-axis", "+y"}, "+y"}, {octahedron(), {"--up-axis", "-x"}, "-x"},
      {gltf, {"--up-axis=+z"}, "+z"},
  };
  for (const Case& c : cases) {
    std::vector<std::string> args = {c.in, "-o", out, "--resolution", "8", "--quiet"};
    args.insert(args.end(), c.extra.begin(), c.extra.end());
    const Result r = runBake(args);
    ASSERT_EQ(r.code, 0) << c.in << "\n" << r.err;
    EXPECT_EQ(upAxisOf(out), c.expect) << c.in;
  }
  std::remove(out.c_str());
  const std::string bad = tmpDir() + "/up_bad.svo";
  for (const std::vector<std::string>& extra : std::vector<std::vector<std::string>>{
           {"--up-axis", "z"}, {"--up-axis", "+Z"}, {"--up-axis", "up"}, {"--up-axis"}}) {
    std::vector<std::string> args = {octahedron(), "-o", bad, "--resolution", "8"};
    args.insert(args.end(), extra.begin(), extra.end());
    const Result r = runBake(args);
    EXPECT_EQ(r.code, 1) << r.err;
    EXPECT_NE(r.err.find("svo-bake error: --up-axis must be one of +x, -x, +y, -y, +z or -z"), std::string::npos)
        << r.err;
    EXPECT_NE(r.err.find("svo-bake --help"), std::string::npos) << r.err;
    expectNoOutput(bad);
  }
}
