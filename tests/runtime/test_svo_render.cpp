// svo-render end to end: outputs, sequences, stats, exit codes. Skipped when the binary was
// not built (SVO_BUILD_TOOLS off).
#include "../common/interrupt_child.h"
#include "shapes.h"

#include <glm/geometric.hpp>
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <dirent.h>
#include <fstream>
#include <iterator>
#include <sstream>
#include <string>
#include <utility>
#include <vector>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

namespace {

const std::string kRender = SVO_BINARY_DIR "/cli/svo-render";

bool exists(const std::string& p) {
  struct stat st {};
  return ::stat(p.c_str(), &st) == 0;
}

// Hidden temporary files (".<name>.tmp...") in `dir`: svo-render and the format writer name
// theirs so; none may remain after a run.
std::vector<std::string> temporaries(const std::string& dir) {
  std::vector<std::string> out;
  if (DIR* d = opendir(dir.c_str())) {
    while (const dirent* e = readdir(d)) {
      const std::string n = e->d_name;
      if (n.size() > 1 && n[0] == '.' && n.find(".tmp") != std::string::npos) out.push_back(n);
    }
    closedir(d);
  }
  return out;
}

std::string readAll(const std::string& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

class SvoRender : public ::testing::Test {
 protected:
  static std::string dir() {
    static const std::string d = [] {
      std::string t = ::testing::TempDir() + "svo_render_" + std::to_string(::getpid());
      ::mkdir(t.c_str(), 0755);
      return t + "/";
    }();
    return d;
  }
  static std::string sphere() {
    static const std::string p = [] {
      const std::string path = dir() + "sphere.svo";
      EXPECT_FALSE(svo::format::writeFile(svo::test::sphereShell(64), path));
      return path;
    }();
    return p;
  }
  void SetUp() override {
    if (!exists(kRender)) GTEST_SKIP() << kRender << " not built";
  }
  // Runs svo-render with `args`; returns the exit status.
  static int run(const std::string& args, std::string* err = nullptr) {
    const std::string errFile = dir() + "stderr.txt";
    const std::string cmd = kRender + " " + args + " 2>" + errFile + " >/dev/null";
    const int st = std::system(cmd.c_str());
    if (err) *err = readAll(errFile);
    return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  }
};

// PNG: signature, then IHDR with big-endian width and height.
void pngSize(const std::string& path, unsigned* w, unsigned* h) {
  const std::string b = readAll(path);
  ASSERT_GE(b.size(), 24u) << path;
  ASSERT_EQ(b.substr(1, 3), "PNG") << path;
  auto be = [&](std::size_t o) {
    return (unsigned(static_cast<unsigned char>(b[o])) << 24) | (unsigned(static_cast<unsigned char>(b[o + 1])) << 16) |
           (unsigned(static_cast<unsigned char>(b[o + 2])) << 8) | unsigned(static_cast<unsigned char>(b[o + 3]));
  };
  *w = be(16);
  *h = be(20);
}

double jsonNumber(const std::string& line, const std::string& key) {
  const std::size_t p = line.find("\"" + key + "\":");
  if (p == std::string::npos) return -1.0;
  return std::strtod(line.c_str() + p + key.size() + 3, nullptr);
}

std::vector<std::string> lines(const std::string& s) {
  std::vector<std::string> out;
  std::istringstream in(s);
  for (std::string l; std::getline(in, l);)
    if (!l.empty()) out.push_back(l);
  return out;
}

}  // namespace

TEST_F(SvoRender, SingleImageWithAllOutputs) {
  const std::string d = dir();
  ASSERT_EQ(run(sphere() + " -o " + d + "a.png --width 80 --height 60 --lod 3.5 --stats " + d + "a.json --depth " + d +
                "a.exr --ids " + d + "a.raw"),
            0);
  unsigned w = 0, h = 0;
  pngSize(d + "a.png", &w, &h);
  EXPECT_EQ(w, 80u);
  EXPECT_EQ(h, 60u);
  const std::string exr = readAll(d + "a.exr");
  ASSERT_GE(exr.size(), 4u);
  EXPECT_EQ(static_cast<unsigned char>(exr[0]), 0x76);  // OpenEXR magic 76 2f 31 01
  EXPECT_EQ(static_cast<unsigned char>(exr[1]), 0x2f);
  const std::string raw = readAll(d + "a.raw");
  ASSERT_EQ(raw.size(), 80u * 60u * 4u);
  const std::vector<std::string> js = lines(readAll(d + "a.json"));
  ASSERT_EQ(js.size(), 1u);
  for (const char* key : {"lambda", "level", "weight", "rays", "nodes_visited", "voxels_drawn", "pixels_covered", "render_ms"})
    EXPECT_GE(jsonNumber(js[0], key), 0.0) << key << " missing in " << js[0];
  EXPECT_DOUBLE_EQ(jsonNumber(js[0], "lambda"), 3.5);
  EXPECT_DOUBLE_EQ(jsonNumber(js[0], "level"), 3.0);
  EXPECT_DOUBLE_EQ(jsonNumber(js[0], "weight"), 0.5);
  EXPECT_DOUBLE_EQ(jsonNumber(js[0], "rays"), 4800.0);
  // Ids in the raw file: covered pixels = non-zero ids, levels 3 (redundant) or 4 (real).
  svo::runtime::SvoObject obj;
  ASSERT_TRUE(svo::runtime::SvoObject::open(sphere(), &obj).ok());
  std::size_t covered = 0;
  for (std::size_t i = 0; i < 4800; ++i) {
    std::uint32_t id = 0;
    for (unsigned b = 0; b < 4; ++b) id |= std::uint32_t(static_cast<unsigned char>(raw[4 * i + b])) << (8 * b);
    if (id == 0) continue;
    ++covered;
    const std::uint32_t lv = obj.nodeIds().level(id);
    ASSERT_TRUE(lv == 3u || lv == 4u) << lv;
  }
  EXPECT_DOUBLE_EQ(jsonNumber(js[0], "pixels_covered"), static_cast<double>(covered));
  EXPECT_GT(covered, 500u);
  // No temporary files left behind.
  EXPECT_TRUE(temporaries(d).empty()) << temporaries(d).front();
}

// A failed write leaves neither the output nor a temporary: the colour image into a directory
// that does not exist, into a regular file used as a directory, and over a directory; the
// stats JSON likewise. An existing output is untouched by a run that fails.
TEST_F(SvoRender, FailedWritesLeaveNoPartialOutput) {
  const std::string d = dir();
  std::string err;
  ASSERT_EQ(run(sphere() + " -o " + d + "keep.png --width 16 --height 12"), 0);
  const std::string kept = readAll(d + "keep.png");
  ::mkdir((d + "adir.png").c_str(), 0755);
  for (const std::string& out : {d + "none/x.png", sphere() + "/x.png", d + "adir.png"}) {
    EXPECT_EQ(run(sphere() + " -o " + out + " --width 16 --height 12", &err), 2) << out;
    EXPECT_NE(err.find(out), std::string::npos) << err;
  }
  EXPECT_EQ(run(sphere() + " -o " + d + "keep.png --width 16 --height 12 --stats " + d + "none/s.json", &err), 2);
  EXPECT_NE(err.find("none/s.json"), std::string::npos) << err;
  EXPECT_FALSE(exists(d + "none"));
  EXPECT_FALSE(exists(d + "x.png"));
  EXPECT_EQ(readAll(d + "keep.png"), kept);
  // A render that fails on its input never touches the existing output.
  EXPECT_EQ(run(d + "missing.svo -o " + d + "keep.png", &err), 2);
  EXPECT_EQ(readAll(d + "keep.png"), kept);
  EXPECT_TRUE(temporaries(d).empty()) << temporaries(d).front();
}

// Outputs are all or nothing (cli::StagedOutputs): when a later output of the run cannot be
// written (stats, depth, ids; a later frame of a sequence), none of them appears, and no
// temporary is left.
TEST_F(SvoRender, OutputsAreAllOrNothing) {
  const std::string d = dir();
  const std::string bad = d + "none/";
  struct Case { std::string args, first; };
  const Case cases[] = {
      {"-o " + d + "f1.png --stats " + bad + "s.json", d + "f1.png"},
      {"-o " + d + "f2.png --depth " + bad + "d.exr --stats " + d + "f2.json", d + "f2.png"},
      {"-o " + d + "f3.png --ids " + bad + "i.raw", d + "f3.png"},
      {"-o " + d + "f4.png --frames 3 --lod-from 2 --lod-to 3 --stats " + bad + "s.json", d + "f4_0000.png"},
      {"-o " + d + "f5.png --frames 3 --depth " + bad + "d.exr", d + "f5_0000.png"},
  };
  for (const Case& c : cases) {
    std::string err;
    EXPECT_EQ(run(sphere() + " --width 16 --height 12 " + c.args, &err), 2) << c.args;
    EXPECT_NE(err.find(bad), std::string::npos) << err;
    EXPECT_FALSE(exists(c.first)) << c.args;
  }
  EXPECT_FALSE(exists(d + "f2.json"));
  EXPECT_TRUE(temporaries(d).empty()) << temporaries(d).front();
}

// SIGINT during a sequence: exit 6 and nothing written, not even the frames already rendered.
TEST_F(SvoRender, InterruptedSequenceWritesNothing) {
  const std::string d = dir();
  const std::string out = d + "int.png";
  // Wait until two frames have been rendered (their progress lines name the frame files).
  const svo::testutil::InterruptedRun r = svo::testutil::interruptWhenSeen(
      {kRender, sphere(), "-o", out, "--width", "96", "--height", "72", "--frames", "100000", "--path", "orbit"},
      "int_0001.png", SIGINT);
  ASSERT_TRUE(r.marker_seen) << r.err;
  ASSERT_TRUE(WIFEXITED(r.wait_status)) << r.err;
  EXPECT_EQ(WEXITSTATUS(r.wait_status), 6) << r.err;
  EXPECT_NE(r.err.find("interrupted"), std::string::npos) << r.err;
  EXPECT_FALSE(exists(d + "int_0000.png"));
  EXPECT_FALSE(exists(d + "int_0001.png"));
  EXPECT_TRUE(temporaries(d).empty()) << temporaries(d).front();
}

TEST_F(SvoRender, DefaultsToFinestLevelAndIsDeterministic) {
  const std::string d = dir();
  ASSERT_EQ(run(sphere() + " -o " + d + "b1.png --width 64 --height 48 --threads 1 --stats " + d + "b.json"), 0);
  ASSERT_EQ(run(sphere() + " -o " + d + "b2.png --width 64 --height 48"), 0);
  EXPECT_EQ(readAll(d + "b1.png"), readAll(d + "b2.png"));
  const std::string js = readAll(d + "b.json");
  EXPECT_DOUBLE_EQ(jsonNumber(js, "lambda"), 6.0);
  EXPECT_DOUBLE_EQ(jsonNumber(js, "level"), 6.0);
  EXPECT_DOUBLE_EQ(jsonNumber(js, "drawn_level"), 6.0);
  // The default camera frames the bounds' enclosing sphere: the sphere of radius 0.8 inside its
  // 1.6-wide bounds covers about 18% of a 4:3 image.
  EXPECT_GT(jsonNumber(js, "pixels_covered"), 0.12 * 64 * 48);
  EXPECT_LT(jsonNumber(js, "pixels_covered"), 0.3 * 64 * 48);
}

TEST_F(SvoRender, LambdaSweepAndCameraPaths) {
  const std::string d = dir();
  ASSERT_EQ(run(sphere() + " -o " + d + "s.png --width 40 --height 30 --frames 3 --lod-from 3 --lod-to 4 --stats " + d +
                "s.json"),
            0);
  for (int k = 0; k < 3; ++k) EXPECT_TRUE(exists(d + "s_000" + std::to_string(k) + ".png")) << k;
  EXPECT_FALSE(exists(d + "s.png"));
  std::vector<std::string> js = lines(readAll(d + "s.json"));
  ASSERT_EQ(js.size(), 3u);
  EXPECT_DOUBLE_EQ(jsonNumber(js[0], "lambda"), 3.0);
  EXPECT_DOUBLE_EQ(jsonNumber(js[1], "lambda"), 3.5);
  EXPECT_DOUBLE_EQ(jsonNumber(js[2], "lambda"), 4.0);

  ASSERT_EQ(run(sphere() + " -o " + d + "dolly.png --width 64 --height 48 --frames 4 --path dolly --stats " + d + "d.json"), 0);
  js = lines(readAll(d + "d.json"));
  ASSERT_EQ(js.size(), 4u);
  for (std::size_t k = 1; k < 4; ++k)
    EXPECT_GT(jsonNumber(js[k], "pixels_covered"), jsonNumber(js[k - 1], "pixels_covered")) << k;
  EXPECT_LT(jsonNumber(js[0], "pixels_covered"), 40.0);  // far: a few pixels

  ASSERT_EQ(run(sphere() + " -o " + d + "orbit.png --width 32 --height 32 --frames 4 --path orbit --lod 4 --stats " + d +
                "o.json"),
            0);
  js = lines(readAll(d + "o.json"));
  ASSERT_EQ(js.size(), 4u);
  EXPECT_TRUE(exists(d + "orbit_0003.png"));
}

TEST_F(SvoRender, RejectsBadArgumentsAndFiles) {
  const std::string d = dir();
  const std::string s = sphere();
  std::string err;
  for (const std::string& args :
       {s + " -o " + d + "x.png --width 0", s + " -o " + d + "x.png --width 1000000", s + " -o " + d + "x.png --fov 0",
        s + " -o " + d + "x.png --lod 6.5",
        s + " -o " + d + "x.png --transition blend", s + " -o " + d + "x.png --bogus", s,
        s + " -o " + d + "x.png --backend vulkan", s + " -o " + d + "x.png --lod-from 1 --lod-to 2",
        s + " -o " + d + "x.png --eye 0,0,0 --target 0,0,0", s + " -o " + d + "x.png --ids " + d + "x.txt",
        s + " -o " + d + "x.png --width 16384 --height 16384"}) {
    EXPECT_EQ(run(args, &err), 1) << args;
    EXPECT_NE(err.find("svo-render error:"), std::string::npos) << err;
  }
  EXPECT_FALSE(exists(d + "x.png"));
  EXPECT_EQ(run(d + "missing.svo -o " + d + "x.png", &err), 2);
  EXPECT_NE(err.find("missing.svo"), std::string::npos) << err;
  {
    std::ofstream bad(d + "garbage.svo", std::ios::binary);
    bad << "this is not an svo file, just some text that is long enough to hold a header.......";
    bad << std::string(200, 'x');
  }
  EXPECT_EQ(run(d + "garbage.svo -o " + d + "x.png", &err), 3);
  EXPECT_NE(err.find("garbage.svo"), std::string::npos) << err;
  // Unwritable output: exit 2, nothing left behind.
  EXPECT_EQ(run(s + " -o " + d + "no_such_dir/x.png --width 8 --height 8", &err), 2);
  EXPECT_FALSE(exists(d + "no_such_dir"));
  EXPECT_EQ(run("--help"), 0);
}

// --ssaa K: the image keeps its size, rays count every sample, a pixel touched by any sample is
// covered (so at least as many as with one sample), K = 1 is the plain render; sequences too;
// bad factors and oversized sample grids are usage errors that write nothing.
TEST_F(SvoRender, SupersamplingFlag) {
  const std::string d = dir();
  const std::string s = sphere();
  ASSERT_EQ(run(s + " -o " + d + "ss1.png --width 40 --height 30 --stats " + d + "ss1.json"), 0);
  ASSERT_EQ(run(s + " -o " + d + "ss1b.png --width 40 --height 30 --ssaa 1"), 0);
  EXPECT_EQ(readAll(d + "ss1.png"), readAll(d + "ss1b.png"));
  ASSERT_EQ(run(s + " -o " + d + "ss3.png --width 40 --height 30 --ssaa 3 --stats " + d + "ss3.json"), 0);
  unsigned w = 0, h = 0;
  pngSize(d + "ss3.png", &w, &h);
  EXPECT_EQ(w, 40u);
  EXPECT_EQ(h, 30u);
  EXPECT_NE(readAll(d + "ss3.png"), readAll(d + "ss1.png"));
  const std::string one = readAll(d + "ss1.json"), three = readAll(d + "ss3.json");
  EXPECT_DOUBLE_EQ(jsonNumber(one, "ssaa"), 1.0);
  EXPECT_DOUBLE_EQ(jsonNumber(three, "ssaa"), 3.0);
  EXPECT_DOUBLE_EQ(jsonNumber(one, "rays"), 1200.0);
  EXPECT_DOUBLE_EQ(jsonNumber(three, "rays"), 9.0 * 1200.0);
  EXPECT_GE(jsonNumber(three, "pixels_covered"), jsonNumber(one, "pixels_covered"));
  EXPECT_LE(jsonNumber(three, "pixels_covered"), 1200.0);

  ASSERT_EQ(run(s + " -o " + d + "ssd.png --width 32 --height 24 --frames 2 --path dolly --ssaa 2 --lod auto --stats " + d +
                "ssd.json"),
            0);
  const std::vector<std::string> js = lines(readAll(d + "ssd.json"));
  ASSERT_EQ(js.size(), 2u);
  for (const std::string& l : js) EXPECT_DOUBLE_EQ(jsonNumber(l, "rays"), 4.0 * 32 * 24) << l;
  EXPECT_TRUE(exists(d + "ssd_0001.png"));

  std::string err;
  for (const std::string& bad : {std::string("0"), std::string("9"), std::string("2x")}) {
    EXPECT_EQ(run(s + " -o " + d + "ssx.png --ssaa " + bad, &err), 1) << bad;
    EXPECT_NE(err.find("--ssaa needs an integer between 1 and 8"), std::string::npos) << err;
  }
  EXPECT_EQ(run(s + " -o " + d + "ssx.png --width 4096 --height 2048 --ssaa 8", &err), 1);
  EXPECT_NE(err.find("renders 32768x16384 samples"), std::string::npos) << err;
  EXPECT_FALSE(exists(d + "ssx.png"));
}

// The lighting flags: --light x,y,z (a fixed world light, any length), --one-sided, --ambient,
// --diffuse change the image; bad values are usage errors (exit 1) that write nothing. That the
// image equals the library's World-light render is checked in tests/reference/test_reference_cli.cpp
// (which can read the PNGs back).
TEST_F(SvoRender, LightFlags) {
  const std::string d = dir();
  const std::string s = sphere() + " --width 40 --height 30 -o " + d;
  ASSERT_EQ(run(s + "l_head.png"), 0);
  ASSERT_EQ(run(s + "l_a.png --light 1,2,3"), 0);
  ASSERT_EQ(run(s + "l_b.png --light 2,4,6"), 0);
  ASSERT_EQ(run(s + "l_c.png --light 1,2,3 --one-sided"), 0);
  ASSERT_EQ(run(s + "l_d.png --ambient 0.3 --diffuse 0.7"), 0);
  EXPECT_NE(readAll(d + "l_a.png"), readAll(d + "l_head.png"));
  EXPECT_EQ(readAll(d + "l_a.png"), readAll(d + "l_b.png")) << "the light vector is normalised";
  EXPECT_NE(readAll(d + "l_d.png"), readAll(d + "l_head.png"));
  std::string err;
  const std::pair<std::string, std::string> bad[] = {
      {"--light 0,0,0", "--light needs a finite, non-zero direction x,y,z"},
      {"--light 1,2", "--light needs a finite, non-zero direction x,y,z"},
      {"--light 1,nan,2", "--light needs a finite, non-zero direction x,y,z"},
      {"--light", "--light needs a finite, non-zero direction x,y,z"},
      {"--light 1e39,0,0", "--light needs a finite, non-zero direction x,y,z"},
      {"--light 1e20,0,0", "shading: light direction must be finite and non-zero"},  // longer than 1e15
      {"--ambient -0.1", "--ambient needs a number between 0 and 1e6"},
      {"--diffuse x", "--diffuse needs a number between 0 and 1e6"}};
  for (const auto& [args, message] : bad) {
    EXPECT_EQ(run(s + "l_bad.png " + args, &err), 1) << args;
    EXPECT_NE(err.find("svo-render error: " + message), std::string::npos) << args << ": " << err;
  }
  EXPECT_FALSE(exists(d + "l_bad.png"));
}

// The default view takes the up axis the bake recorded: a box long in z recorded as z-up stands
// upright (taller than wide in the image), the same file without the key (a file baked before
// it existed) is +y and lies across the image; --up-axis overrides the file, --up the vector;
// the stats report the camera.
TEST_F(SvoRender, DefaultViewUsesTheRecordedUpAxis) {
  const std::string d = dir();
  svo::format::Tree tree = svo::test::solidBox(32, {0.15f, 0.15f, 0.8f});
  const std::string old = d + "rod_old.svo", zup = d + "rod_zup.svo";
  ASSERT_FALSE(svo::format::writeFile(tree, old));  // metadata without "up_axis"
  tree.metadata = "{\"generator\":{\"tool\":\"svo-bake\"},\"up_axis\":\"+z\"}";
  ASSERT_FALSE(svo::format::writeFile(tree, zup));
  const unsigned W = 120, H = 120;
  // Height / width of the covered pixels' bounding box (ids: one little-endian uint32 per pixel).
  auto aspect = [&](const std::string& args, std::string* stats) {
    const std::string ids = d + "rod_ids.raw", js = d + "rod.json";
    EXPECT_EQ(run(args + " -o " + d + "rod.png --width 120 --height 120 --ids " + ids + " --stats " + js), 0) << args;
    *stats = readAll(js);
    const std::string b = readAll(ids);
    EXPECT_EQ(b.size(), 4u * W * H);
    unsigned x0 = W, x1 = 0, y0 = H, y1 = 0;
    for (unsigned y = 0; y < H; ++y)
      for (unsigned x = 0; x < W && 4u * (y * W + x) + 3 < b.size(); ++x)
        if (b.compare(4u * (y * W + x), 4, std::string(4, '\0')) != 0) {
          x0 = std::min(x0, x);
          x1 = std::max(x1, x);
          y0 = std::min(y0, y);
          y1 = std::max(y1, y);
        }
    return x1 >= x0 ? double(y1 - y0 + 1) / double(x1 - x0 + 1) : 0.0;
  };
  std::string stats;
  EXPECT_GT(aspect(zup, &stats), 1.8);
  EXPECT_NE(stats.find("\"up\":[0,0,1],\"fov\":45,\"up_axis\":\"+z\"}"), std::string::npos) << stats;
  EXPECT_LT(aspect(old, &stats), 1.0);
  EXPECT_NE(stats.find("\"up\":[0,1,0],\"fov\":45,\"up_axis\":\"+y\"}"), std::string::npos) << stats;
  EXPECT_GT(aspect(old + " --up-axis +z", &stats), 1.8);
  EXPECT_NE(stats.find("\"up_axis\":\"+z\"}"), std::string::npos) << stats;
  EXPECT_LT(aspect(zup + " --up-axis +y", &stats), 1.0);
  EXPECT_NE(stats.find("\"up_axis\":\"+y\"}"), std::string::npos) << stats;
  aspect(zup + " --up 1,0,0", &stats);  // --up replaces the vector, the view stays z-up's
  EXPECT_NE(stats.find("\"up\":[1,0,0],\"fov\":45,\"up_axis\":\"+z\"}"), std::string::npos) << stats;
  std::string err;
  EXPECT_EQ(run(zup + " -o " + d + "bad_up.png --up-axis y", &err), 1);
  EXPECT_NE(err.find("--up-axis must be one of +x, -x, +y, -y, +z or -z"), std::string::npos) << err;
  EXPECT_FALSE(exists(d + "bad_up.png"));
}

// ---- --scene ------------------------------------------------------------------------------

namespace {
// A scene of a sphere and a box (three instances, ids 7, 8, 9) in `SvoRender::dir()`.
std::string writeTestScene(const std::string& dir) {
  const std::string path = dir + "scene.json";
  static bool written = false;
  if (written) return path;
  EXPECT_FALSE(svo::format::writeFile(svo::test::sphereShell(64), dir + "scene_sphere.svo"));
  EXPECT_FALSE(svo::format::writeFile(svo::test::solidBox(32), dir + "scene_box.svo"));
  std::ofstream f(path);
  f << "{\"format\":\"svo-scene\",\"version\":1,\n"
       " \"objects\":[{\"name\":\"sphere\",\"file\":\"scene_sphere.svo\"},{\"name\":\"box\",\"file\":\"scene_box.svo\"}],\n"
       " \"instances\":[\n"
       "  {\"object\":\"sphere\",\"id\":7},\n"
       "  {\"object\":\"sphere\",\"transform\":[0.5,0,0,0, 0,0.5,0,0, 0,0,0.5,0, 2.5,0,0,1],\"id\":8},\n"
       "  {\"object\":\"box\",\"transform\":[0,0,-1,0, 0,1,0,0, 1,0,0,0, -2.5,0,0,1],\"id\":9}]}\n";
  written = true;
  return path;
}
}  // namespace

TEST_F(SvoRender, SceneRendersEveryInstanceWithStatsAndIds) {
  const std::string scene = writeTestScene(dir());
  const std::string out = dir() + "scene.png", ids = dir() + "scene_ids.raw", st = dir() + "scene_stats.json";
  std::string err;
  ASSERT_EQ(run("--scene " + scene + " -o " + out + " --instance-ids " + ids + " --stats " + st +
                    " --width 120 --height 60 --lod 4.5",
                &err),
            0)
      << err;
  ASSERT_TRUE(exists(out));
  const std::string raw = readAll(ids);
  ASSERT_EQ(raw.size(), 4u * 120 * 60);
  std::vector<std::uint32_t> seen(10, 0);
  for (std::size_t i = 0; i < raw.size(); i += 4) {
    std::uint32_t v = 0;
    for (int b = 0; b < 4; ++b) v |= static_cast<std::uint32_t>(static_cast<unsigned char>(raw[i + b])) << (8 * b);
    ASSERT_TRUE(v == 0 || (v >= 7 && v <= 9)) << v;
    ++seen[v];
  }
  // The default camera frames the whole scene: all three instances are in the picture.
  EXPECT_GT(seen[7], 100u);
  EXPECT_GT(seen[8], 20u);
  EXPECT_GT(seen[9], 20u);
  const std::string js = readAll(st);
  EXPECT_NE(js.find("\"instances_total\":3"), std::string::npos) << js;
  EXPECT_NE(js.find("\"id\":8,\"handle\":1,\"lambda\":4.5"), std::string::npos) << js;
  EXPECT_NE(js.find("\"voxels_drawn\":"), std::string::npos);
  EXPECT_TRUE(temporaries(dir()).empty());
}

TEST_F(SvoRender, SceneBudgetCutsVoxelsAndAutoLodRunsPerInstance) {
  const std::string scene = writeTestScene(dir());
  const std::string free = dir() + "free.json", cut = dir() + "cut.json";
  std::string err;
  ASSERT_EQ(run("--scene " + scene + " -o " + dir() + "free.png --stats " + free +
                    " --width 160 --height 80 --lod auto --frames 3",
                &err),
            0)
      << err;
  ASSERT_EQ(run("--scene " + scene + " -o " + dir() + "cut.png --stats " + cut +
                    " --width 160 --height 80 --budget-voxels 300 --frames 12",
                &err),
            0)
      << err;
  auto lastVoxels = [](const std::string& js) {
    const std::size_t line = js.rfind("{\"frame\"");
    const std::size_t k = js.find("\"voxels_drawn\":", line);
    return std::stoull(js.substr(k + 15));
  };
  const std::string a = readAll(free), b = readAll(cut);
  EXPECT_NE(b.find("\"budget_cut\":true"), std::string::npos) << b;
  EXPECT_LT(lastVoxels(b), lastVoxels(a));
  EXPECT_LT(lastVoxels(b), 2 * 300ull);  // the estimate holds the budget to within its error
  EXPECT_TRUE(exists(dir() + "cut_0011.png"));
}

// --transition cross-fade with --scene (renderSceneCrossFade): an image and per-instance
// weights; at an integer lambda the discrete floor render's bytes; with --lod auto, a budget
// and a sequence.
TEST_F(SvoRender, SceneCrossFade) {
  const std::string scene = writeTestScene(dir());
  const std::string out = dir() + "xfade.png", st = dir() + "xfade.json";
  std::string err;
  const std::string common = "--scene " + scene + " --width 120 --height 60 ";
  ASSERT_EQ(run(common + "--transition cross-fade --lod 3.25 -o " + out + " --stats " + st, &err), 0) << err;
  ASSERT_TRUE(exists(out));
  const std::string js = readAll(st);
  EXPECT_NE(js.find("\"transition\":\"cross-fade\""), std::string::npos) << js;
  EXPECT_NE(js.find("\"id\":8,\"handle\":1,\"lambda\":3.25,\"weight\":0.25,\"drawn_level\":4"), std::string::npos) << js;
  // Different from both discrete levels, and at w = 0 the discrete render itself.
  ASSERT_EQ(run(common + "--transition discrete --rounding floor --lod 3 -o " + dir() + "xd3.png", &err), 0) << err;
  ASSERT_EQ(run(common + "--transition cross-fade --lod 3 -o " + dir() + "xf3.png", &err), 0) << err;
  EXPECT_EQ(readAll(dir() + "xd3.png"), readAll(dir() + "xf3.png"));
  EXPECT_NE(readAll(out), readAll(dir() + "xd3.png"));
  ASSERT_EQ(run(common + "--transition cross-fade --budget-voxels 400 --frames 3 -o " + dir() + "xb.png --stats " +
                    dir() + "xb.json",
                &err),
            0)
      << err;
  EXPECT_TRUE(exists(dir() + "xb_0002.png"));
  EXPECT_NE(readAll(dir() + "xb.json").find("\"budget_voxels\":400"), std::string::npos);
  EXPECT_TRUE(temporaries(dir()).empty());
}

TEST_F(SvoRender, SceneRejectsBadInputWithoutOutput) {
  const std::string scene = writeTestScene(dir());
  const std::string out = dir() + "bad_scene.png";
  std::string err;
  EXPECT_EQ(run("--scene " + dir() + "missing.json -o " + out, &err), 2) << err;
  EXPECT_NE(err.find("missing.json"), std::string::npos) << err;
  {
    std::ofstream f(dir() + "broken.json");
    f << "{\"format\":\"svo-scene\",\"version\":1,\"objects\":[],\"instances\":[{\"object\":\"nope\"}]}";
  }
  EXPECT_EQ(run("--scene " + dir() + "broken.json -o " + out, &err), 3) << err;
  EXPECT_NE(err.find("broken.json"), std::string::npos) << err;
  EXPECT_EQ(run("--scene " + scene + " " + sphere() + " -o " + out, &err), 1);
  EXPECT_EQ(run(sphere() + " --budget-voxels 100 -o " + out, &err), 1);
  EXPECT_NE(err.find("--scene"), std::string::npos) << err;
  EXPECT_EQ(run("--scene " + scene + " --ssaa 2 --instance-ids " + dir() + "i.raw -o " + out, &err), 1);
  EXPECT_EQ(run("--scene " + scene + " --budget-voxels 100 --lod 2 -o " + out, &err), 1);
  EXPECT_EQ(run("--scene " + scene + " --budget-voxels 0 -o " + out, &err), 1);
  EXPECT_EQ(run("--scene " + scene + " --lod 40 -o " + out, &err), 1);
  EXPECT_FALSE(exists(out));
  EXPECT_TRUE(temporaries(dir()).empty());
}

// ---- --path FILE.json (keyframe paths) -----------------------------------------------------

namespace {
// The "camera" object of a --stats line.
std::string cameraOf(const std::string& line) {
  const std::size_t p = line.find("\"camera\":{");
  if (p == std::string::npos) return "<no camera>";
  return line.substr(p, line.find('}', p) - p + 1);
}

// Three keyframes with eyes 4 apart around the unit sphere: over 5 frames they sit on frames
// 0, 2 and 4. The first has no up and no fov (the command line's), the second a fov, the third
// an up.
std::string writeKeyframes(const std::string& dir) {
  const std::string path = dir + "keys.json";
  std::ofstream(path) << R"({"keyframes":[{"eye":[0,0,4],"target":[0,0,0]},
    {"eye":[4,0,4],"target":[0,0.25,0],"fov":60},
    {"eye":[4,0,0],"target":[0,0,0],"up":[0,1,0.5]}]})";
  return path;
}
}  // namespace

// Every frame of the sequence follows the file; a frame on a keyframe is that keyframe's camera
// (the same bytes as a still image from it); keyframes without up or fov take --up/--fov; the
// scene mode reads the same file.
TEST_F(SvoRender, KeyframePathFile) {
  const std::string d = dir(), keys = writeKeyframes(d);
  ASSERT_EQ(run(sphere() + " -o " + d + "kf.png --width 48 --height 36 --fov 50 --frames 5 --path " + keys +
                " --stats " + d + "kf.json"),
            0);
  const std::vector<std::string> js = lines(readAll(d + "kf.json"));
  ASSERT_EQ(js.size(), 5u);
  EXPECT_EQ(cameraOf(js[0]), "\"camera\":{\"eye\":[0,0,4],\"target\":[0,0,0],\"up\":[0,1,0],\"fov\":50,\"up_axis\":\"+y\"}");
  EXPECT_EQ(cameraOf(js[2]), "\"camera\":{\"eye\":[4,0,4],\"target\":[0,0.25,0],\"up\":[0,1,0],\"fov\":60,\"up_axis\":\"+y\"}");
  EXPECT_EQ(cameraOf(js[4]),
            "\"camera\":{\"eye\":[4,0,0],\"target\":[0,0,0],\"up\":[0,0.894427191,0.447213595],\"fov\":50,\"up_axis\":\"+y\"}");
  EXPECT_NE(cameraOf(js[1]), cameraOf(js[0]));
  for (const std::string& l : js) EXPECT_GT(jsonNumber(l, "pixels_covered"), 50.0) << l;  // the sphere is in view
  ASSERT_EQ(run(sphere() + " -o " + d + "kf_still.png --width 48 --height 36 --eye 4,0,4 --target 0,0.25,0 --fov 60"), 0);
  EXPECT_EQ(readAll(d + "kf_0002.png"), readAll(d + "kf_still.png"));

  const std::string scene = writeTestScene(d);
  ASSERT_EQ(run("--scene " + scene + " -o " + d + "kfs.png --width 48 --height 36 --fov 50 --frames 5 --path " + keys +
                " --stats " + d + "kfs.json"),
            0);
  const std::vector<std::string> sj = lines(readAll(d + "kfs.json"));
  ASSERT_EQ(sj.size(), 5u);
  for (std::size_t k = 0; k < 5; ++k) EXPECT_EQ(cameraOf(sj[k]), cameraOf(js[k])) << k;
  EXPECT_TRUE(exists(d + "kfs_0004.png"));
}

// A missing keyframe file exits 2, an invalid one 3, with the file and the reason; --eye or
// --target with a file, and a file without --frames, exit 1; none writes anything.
TEST_F(SvoRender, KeyframePathFileErrors) {
  const std::string d = dir(), keys = writeKeyframes(d), out = d + "kfbad.png";
  const std::string seq = " -o " + out + " --width 16 --height 12 --frames 3 --path ";
  std::string err;
  EXPECT_EQ(run(sphere() + seq + d + "nokeys.json", &err), 2);
  EXPECT_NE(err.find("nokeys.json: cannot open for reading"), std::string::npos) << err;
  std::ofstream(d + "kf_unknown.json") << R"({"keyframes":[{"eye":[0,0,4],"target":[0,0,0],"fvo":30}]})";
  EXPECT_EQ(run(sphere() + seq + d + "kf_unknown.json", &err), 3);
  EXPECT_NE(err.find("kf_unknown.json: keyframes[0]: unknown key 'fvo'"), std::string::npos) << err;
  std::ofstream(d + "kf_text.json") << "eye 0 0 4";
  EXPECT_EQ(run(sphere() + seq + d + "kf_text.json", &err), 3);
  EXPECT_NE(err.find("kf_text.json: not valid JSON"), std::string::npos) << err;
  // Looking straight down with the default up +y: the file's keyframe cannot use the default.
  std::ofstream(d + "kf_down.json") << R"({"keyframes":[{"eye":[0,4,0],"target":[0,0,0]}]})";
  EXPECT_EQ(run(sphere() + seq + d + "kf_down.json", &err), 3);
  EXPECT_NE(err.find("kf_down.json: keyframes[0]: up vector is parallel to the view direction"), std::string::npos) << err;
  EXPECT_EQ(run(sphere() + seq + d + "kf_down.json --up 0,0,1", &err), 0) << err;  // with another up it works
  std::remove((d + "kfbad_0000.png").c_str());
  std::remove((d + "kfbad_0001.png").c_str());
  std::remove((d + "kfbad_0002.png").c_str());
  EXPECT_EQ(run("--scene " + writeTestScene(d) + seq + d + "kf_unknown.json", &err), 3);
  EXPECT_EQ(run(sphere() + seq + keys + " --eye 1,2,3", &err), 1);
  EXPECT_NE(err.find("--eye and --target do not apply"), std::string::npos) << err;
  EXPECT_EQ(run(sphere() + " -o " + out + " --path " + keys, &err), 1);
  EXPECT_EQ(run(sphere() + " -o " + out + " --frames 3 --path ''", &err), 1);
  EXPECT_FALSE(exists(out));
  EXPECT_FALSE(exists(d + "kfbad_0000.png"));
  EXPECT_TRUE(temporaries(dir()).empty());
}

// --voxel-shape: auto (default) draws a format 1.1 file's slabs, cube the whole cubes, which is
// the picture of the same tree without slabs byte for byte; a file without slabs looks the
// same either way; a bad value is a usage error that writes nothing.
TEST_F(SvoRender, VoxelShapeFlag) {
  const std::string d = dir();
  svo::format::Tree t = svo::test::sphereShell(64);
  svo::test::addSlabs(&t, {[](const glm::dvec3& x) { return x * (0.8 / glm::length(x)); },
                           [](const glm::dvec3& x) { return glm::length(x) - 0.8; }});
  ASSERT_FALSE(svo::format::writeFile(t, d + "slab_sphere.svo"));
  const std::string size = " --width 48 --height 36";
  ASSERT_EQ(run(d + "slab_sphere.svo -o " + d + "vs_auto.png" + size), 0);
  ASSERT_EQ(run(d + "slab_sphere.svo -o " + d + "vs_auto2.png --voxel-shape auto" + size), 0);
  ASSERT_EQ(run(d + "slab_sphere.svo -o " + d + "vs_cube.png --voxel-shape cube" + size), 0);
  ASSERT_EQ(run(sphere() + " -o " + d + "vs_plain.png" + size), 0);
  ASSERT_EQ(run(sphere() + " -o " + d + "vs_plain_cube.png --voxel-shape cube" + size), 0);
  EXPECT_EQ(readAll(d + "vs_auto.png"), readAll(d + "vs_auto2.png"));
  EXPECT_EQ(readAll(d + "vs_cube.png"), readAll(d + "vs_plain.png"));
  EXPECT_EQ(readAll(d + "vs_plain.png"), readAll(d + "vs_plain_cube.png"));
  EXPECT_NE(readAll(d + "vs_auto.png"), readAll(d + "vs_cube.png"));
  std::string err;
  EXPECT_EQ(run(sphere() + " -o " + d + "vs_bad.png --voxel-shape slab", &err), 1);
  EXPECT_NE(err.find("--voxel-shape must be auto or cube"), std::string::npos) << err;
  EXPECT_FALSE(exists(d + "vs_bad.png"));
}

#ifdef SVO_IMAGE_MODULE_PATH
// OpenImageIO is a module loaded on first use (svo/image/image_io.h). A copy of svo-render
// outside the build tree, with no module beside it, must not find the build tree's: writing an
// image then fails with the paths tried and the way out (exit 2, nothing written), and works
// when SVO_IMAGE_MODULE names the module.
TEST_F(SvoRender, ImageModuleIsFoundOrNamed) {
  const std::string base = "/tmp/svo_image_module_" + std::to_string(::getpid());
  const std::string bin = base + "/bin";
  ASSERT_EQ(std::system(("rm -rf " + base + " && mkdir -p " + bin + " && cp " + kRender + " " + bin + "/").c_str()), 0);
  const std::string copy = bin + "/svo-render", out = base + "/out.png", errFile = base + "/err.txt";
  auto runCopy = [&](const std::string& env, const std::string& args) {
    const int st = std::system((env + " " + copy + " " + args + " 2>" + errFile + " >/dev/null").c_str());
    return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  };
  const std::string args = sphere() + " --width 32 --height 24 -o " + out;
  EXPECT_EQ(runCopy("env -u SVO_IMAGE_MODULE", args), 2);
  const std::string err = readAll(errFile);
  EXPECT_NE(err.find(out + ": image support (OpenImageIO) is not available: libsvo_image_oiio.so not loaded (set "
                           "SVO_IMAGE_MODULE to its path); tried " + base + "/bin/../"),
            std::string::npos)
      << err;
  EXPECT_EQ(err.find(SVO_BINARY_DIR), std::string::npos) << "the build tree's module is not a candidate: " << err;
  EXPECT_FALSE(exists(out)) << "no output";
  EXPECT_EQ(runCopy(std::string("env SVO_IMAGE_MODULE=") + SVO_IMAGE_MODULE_PATH, args), 0) << readAll(errFile);
  unsigned w = 0, h = 0;
  pngSize(out, &w, &h);
  EXPECT_EQ(w, 32u);
  EXPECT_EQ(h, 24u);
  EXPECT_EQ(std::system(("rm -rf " + base).c_str()), 0);
}
#endif
