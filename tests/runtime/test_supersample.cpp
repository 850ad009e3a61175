// Supersampling (svo/runtime/supersample.h): the box filter on hand-made frames with
// hand-computed answers, the size checks, and renderSupersampled through the CPU renderer
// (k = 1 is the plain render byte for byte; k = 2 is the filtered 2W x 2H render; any thread
// count gives the same bytes).
#include "shapes.h"
#include "svo/runtime/cpu_renderer.h"
#include "svo/runtime/supersample.h"

#include <glm/geometric.hpp>
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

using namespace svo;
using namespace svo::runtime;

namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

// A w x h frame: every sample background `bg`, not covered, depth +inf, id 0.
Frame blank(std::uint32_t w, std::uint32_t h, std::uint8_t bg = 0) {
  Frame f;
  f.width = w;
  f.height = h;
  f.color.assign(3u * w * h, bg);
  f.coverage.assign(std::size_t{w} * h, 0);
  f.depth.assign(std::size_t{w} * h, kInf);
  f.ids.assign(std::size_t{w} * h, 0);
  return f;
}

void hit(Frame* f, std::uint32_t x, std::uint32_t y, std::uint8_t r, std::uint8_t g, std::uint8_t b, float d,
         std::uint32_t id) {
  const std::size_t s = std::size_t{y} * f->width + x;
  f->color[3 * s] = r;
  f->color[3 * s + 1] = g;
  f->color[3 * s + 2] = b;
  f->coverage[s] = 1;
  f->depth[s] = d;
  f->ids[s] = id;
}

const SvoObject& sphere() {
  static const SvoObject o = test::toObject(test::sphereShell(64), "sphere");
  return o;
}

Camera view(std::uint32_t w, std::uint32_t h) {
  Camera c = defaultCamera(sphere().bounds(), w, h, 40.0);
  c.eye = c.target + glm::normalize(glm::dvec3(0.3, 0.4, 1.0)) * 3.0;  // the shell spans about 3/4 of the height
  return c;
}

void expectSameImages(const Frame& a, const Frame& b) {
  EXPECT_EQ(a.width, b.width);
  EXPECT_EQ(a.height, b.height);
  EXPECT_EQ(a.color, b.color);
  EXPECT_EQ(a.coverage, b.coverage);
  EXPECT_EQ(a.ids, b.ids);
  ASSERT_EQ(a.depth.size(), b.depth.size());
  for (std::size_t i = 0; i < a.depth.size(); ++i)
    ASSERT_TRUE(a.depth[i] == b.depth[i] || (std::isinf(a.depth[i]) && std::isinf(b.depth[i]))) << i;
}

}  // namespace

// One 2x2 block, half covered: a white sample at depth 2 (id 11) and a red one at depth 1.5
// (id 22) on a black background. Linear means R = (1 + 1) / 4 = 0.5, G = B = 1 / 4 = 0.25;
// sRGB-encoded 0.73536 and 0.53710, i.e. 187.52 -> 188 and 136.96 -> 137. Coverage 1, depth
// the nearer 1.5, id that sample's 22. The second block is background only: its colour comes
// back unchanged, coverage 0, depth +inf, id 0.
TEST(Supersample, HalfCoveredBlockHandComputed) {
  Frame big = blank(4, 2, 0);
  for (std::uint32_t y = 0; y < 2; ++y)
    for (std::uint32_t x = 2; x < 4; ++x)
      for (std::size_t c = 0; c < 3; ++c) big.color[3 * (y * 4 + x) + c] = static_cast<std::uint8_t>(10 * (c + 1));
  hit(&big, 0, 0, 255, 255, 255, 2.0f, 11);
  hit(&big, 1, 1, 255, 0, 0, 1.5f, 22);
  big.stats.rays = 8;
  big.stats.voxels_drawn = 2;
  big.stats.nodes_visited = 40;
  big.stats.pixels_covered = 2;
  Frame out;
  ASSERT_EQ(boxFilterFrame(big, 2, 0, &out).message, "");
  ASSERT_EQ(out.width, 2u);
  ASSERT_EQ(out.height, 1u);
  EXPECT_EQ(out.color[0], 188);
  EXPECT_EQ(out.color[1], 137);
  EXPECT_EQ(out.color[2], 137);
  EXPECT_EQ(out.coverage[0], 1);
  EXPECT_EQ(out.depth[0], 1.5f);
  EXPECT_EQ(out.ids[0], 22u);
  EXPECT_EQ(out.color[3], 10);
  EXPECT_EQ(out.color[4], 20);
  EXPECT_EQ(out.color[5], 30);
  EXPECT_EQ(out.coverage[1], 0);
  EXPECT_TRUE(std::isinf(out.depth[1]));
  EXPECT_EQ(out.ids[1], 0u);
  // Stats: the big render's, pixels_covered recounted at the output size.
  EXPECT_EQ(out.stats.rays, 8u);
  EXPECT_EQ(out.stats.voxels_drawn, 2u);
  EXPECT_EQ(out.stats.nodes_visited, 40u);
  EXPECT_EQ(out.stats.pixels_covered, 1u);
}

// One covered sample of 16 (k = 4): linear 1/16 = 0.0625 -> sRGB 0.27730 -> 70.71 -> 71. Equal
// depths: the id of the first covered sample in row-major order.
TEST(Supersample, OneSampleOfSixteenAndDepthTies) {
  Frame big = blank(4, 4, 0);
  hit(&big, 3, 2, 255, 255, 255, 5.0f, 9);
  Frame out;
  ASSERT_EQ(boxFilterFrame(big, 4, 1, &out).message, "");
  EXPECT_EQ(out.color[0], 71);
  EXPECT_EQ(out.coverage[0], 1);
  EXPECT_EQ(out.ids[0], 9u);
  hit(&big, 2, 3, 255, 255, 255, 5.0f, 7);  // same depth, later in row-major order
  hit(&big, 1, 2, 255, 255, 255, 5.0f, 8);  // same depth, earlier
  ASSERT_EQ(boxFilterFrame(big, 4, 1, &out).message, "");
  EXPECT_EQ(out.ids[0], 8u);
  // Without depth the first covered sample gives the id; no depth comes out.
  big.depth.clear();
  ASSERT_EQ(boxFilterFrame(big, 4, 1, &out).message, "");
  EXPECT_EQ(out.ids[0], 8u);
  EXPECT_TRUE(out.depth.empty());
}

// A block of one colour filters to that colour for every 8-bit value (decode, mean of 9 equal
// values, encode and round are the identity), so flat regions keep their bytes.
TEST(Supersample, UniformBlocksKeepTheirValue) {
  Frame big = blank(3 * 256, 3, 0);
  for (std::uint32_t y = 0; y < 3; ++y)
    for (std::uint32_t x = 0; x < 3 * 256; ++x)
      for (std::size_t c = 0; c < 3; ++c)
        big.color[3 * (std::size_t{y} * big.width + x) + c] = static_cast<std::uint8_t>(c == 1 ? 255 - x / 3 : x / 3);
  Frame out;
  ASSERT_EQ(boxFilterFrame(big, 3, 0, &out).message, "");
  for (std::uint32_t v = 0; v < 256; ++v) {
    ASSERT_EQ(out.color[3 * v], v);
    ASSERT_EQ(out.color[3 * v + 1], 255 - v);
  }
}

TEST(Supersample, RejectsBadFactorsAndSizes) {
  Frame big = blank(4, 4), out;
  EXPECT_EQ(boxFilterFrame(big, 0, 0, &out).message, "supersampling factor 0 is outside 1..8");
  EXPECT_EQ(boxFilterFrame(big, 9, 0, &out).message, "supersampling factor 9 is outside 1..8");
  EXPECT_EQ(boxFilterFrame(big, 3, 0, &out).message, "a 4x4 frame does not divide into 3x3 blocks");
  big.ids.resize(3);
  EXPECT_EQ(boxFilterFrame(big, 2, 0, &out).message, "the frame's buffers do not match its 4x4 size");

  Camera c = view(64, 48);
  EXPECT_EQ(validateSupersample(c, 1).message, "");
  EXPECT_EQ(validateSupersample(c, 8).message, "");
  EXPECT_EQ(validateSupersample(c, 0).message, "supersampling factor 0 is outside 1..8");
  EXPECT_EQ(validateSupersample(c, 9).message, "supersampling factor 9 is outside 1..8");
  c.width = c.height = 1024;  // 8192 x 8192 = 2^26 samples: the largest allowed
  EXPECT_EQ(validateSupersample(c, 8).message, "");
  c.width = 1025;
  EXPECT_EQ(validateSupersample(c, 8).message,
            "supersampling 8x8 of a 1025x1024 image renders 8200x8192 samples, beyond the renderers' limit of "
            "16384 per side and 2^26 in all");
  c.width = 2049;
  c.height = 1;  // one side over 16384
  EXPECT_NE(validateSupersample(c, 8).message.find("16392x8 samples"), std::string::npos);
  c.width = 16384;  // valid alone, 4x too wide
  EXPECT_NE(validateSupersample(c, 4).message.find("65536x4 samples"), std::string::npos);
  c.width = 0;  // the camera itself is checked first
  EXPECT_EQ(validateSupersample(c, 2).message, validateCamera(c).message);

  CpuRenderer r;
  Frame f;
  RenderOptions o;
  o.lambda = 6.0;
  EXPECT_EQ(renderSupersampled(r, sphere(), view(64, 48), o, 0, &f).message, "supersampling factor 0 is outside 1..8");
  EXPECT_EQ(renderSupersampled(r, sphere(), view(64, 48), o, 9, &f).message, "supersampling factor 9 is outside 1..8");
  o.lambda = 7.0;  // the backend's own message passes through
  EXPECT_EQ(renderSupersampled(r, sphere(), view(64, 48), o, 2, &f).message, validateOptions(sphere(), o).message);
}

// k = 1 is the plain render: same colour, coverage, depth, ids and counts.
TEST(Supersample, FactorOneIsThePlainRender) {
  CpuRenderer r;
  RenderOptions o;
  o.lambda = 4.6;
  Frame plain, ss;
  ASSERT_EQ(r.render(sphere(), view(80, 60), o, &plain).message, "");
  ASSERT_EQ(renderSupersampled(r, sphere(), view(80, 60), o, 1, &ss).message, "");
  expectSameImages(plain, ss);
  EXPECT_EQ(plain.stats.rays, ss.stats.rays);
  EXPECT_EQ(plain.stats.nodes_visited, ss.stats.nodes_visited);
  EXPECT_EQ(plain.stats.voxels_drawn, ss.stats.voxels_drawn);
  EXPECT_EQ(plain.stats.pixels_covered, ss.stats.pixels_covered);
}

// k = 2 is the 2W x 2H render (same eye, target, up and fov) box-filtered; every thread count
// gives the same bytes; rays count all samples; the edge is antialiased (pixels strictly
// between background and the 1-sample colour exist where coverage is partial).
TEST(Supersample, RendersTheBigImageAndFilters) {
  CpuRenderer r;
  RenderOptions o;
  o.lambda = 5.3;
  const Camera cam = view(80, 60);
  Camera bigCam = cam;
  bigCam.width = 160;
  bigCam.height = 120;
  Frame big, filtered, ss, ss1;
  ASSERT_EQ(r.render(sphere(), bigCam, o, &big).message, "");
  ASSERT_EQ(boxFilterFrame(big, 2, 0, &filtered).message, "");
  ASSERT_EQ(renderSupersampled(r, sphere(), cam, o, 2, &ss).message, "");
  expectSameImages(filtered, ss);
  o.max_threads = 1;
  ASSERT_EQ(renderSupersampled(r, sphere(), cam, o, 2, &ss1).message, "");
  expectSameImages(ss, ss1);
  EXPECT_EQ(ss.stats.rays, 4u * 80 * 60);
  EXPECT_EQ(ss.stats.voxels_drawn, big.stats.voxels_drawn);
  EXPECT_EQ(ss.stats.nodes_visited, big.stats.nodes_visited);
  // Output pixels covered: those with at least one covered sample of their 2x2 block.
  std::uint64_t partial = 0, covered = 0;
  for (std::uint32_t y = 0; y < 60; ++y)
    for (std::uint32_t x = 0; x < 80; ++x) {
      int n = 0;
      for (std::uint32_t j = 0; j < 2; ++j)
        for (std::uint32_t i = 0; i < 2; ++i) n += big.coverage[(2 * y + j) * 160u + 2 * x + i];
      covered += n > 0 ? 1 : 0;
      partial += (n == 1 || n == 2 || n == 3) ? 1 : 0;
    }
  EXPECT_EQ(ss.stats.pixels_covered, covered);
  EXPECT_GT(partial, 50u);
  EXPECT_GT(covered, big.stats.pixels_covered / 4);
  // Depth requested only for the ids' sake is not returned.
  o.want_depth = false;
  Frame noDepth;
  ASSERT_EQ(renderSupersampled(r, sphere(), cam, o, 2, &noDepth).message, "");
  EXPECT_TRUE(noDepth.depth.empty());
  EXPECT_EQ(noDepth.ids, ss.ids);
  EXPECT_EQ(noDepth.color, ss.color);
}
