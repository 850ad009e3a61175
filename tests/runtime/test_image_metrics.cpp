// Image metrics on constructed images with known answers: SSIM, coverage IoU, pixel
// differences, temporal error and the pop detector (../shared/MEASURE.md).
#include "svo/runtime/image_metrics.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>

using namespace svo::runtime;

namespace {

Frame constantFrame(std::uint32_t w, std::uint32_t h, std::uint8_t v) {
  Frame f;
  f.width = w;
  f.height = h;
  f.color.assign(3 * std::size_t{w} * h, v);
  f.coverage.assign(std::size_t{w} * h, 0);
  return f;
}

Frame noiseFrame(std::uint32_t w, std::uint32_t h, unsigned seed, int lo, int hi) {
  Frame f = constantFrame(w, h, 0);
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> d(lo, hi);
  for (std::uint8_t& c : f.color) c = static_cast<std::uint8_t>(d(rng));
  return f;
}

// Covered (coverage 1, colour v) on the rectangle [x0,x1) x [y0,y1).
void fillRect(Frame* f, std::uint32_t x0, std::uint32_t y0, std::uint32_t x1, std::uint32_t y1, std::uint8_t v) {
  for (std::uint32_t y = y0; y < y1; ++y)
    for (std::uint32_t x = x0; x < x1; ++x) {
      const std::size_t p = std::size_t{y} * f->width + x;
      f->coverage[p] = 1;
      for (std::size_t c = 0; c < 3; ++c) f->color[3 * p + c] = v;
    }
}

// SSIM straight from the definition: the 11x11 window evaluated in 2-D at each valid position
// (no separable filtering), as an independent check of the library's separable version.
double ssimDirect(const Frame& a, const Frame& b) {
  double g[11], gs = 0;
  for (int i = 0; i < 11; ++i) gs += g[i] = std::exp(-(i - 5) * (i - 5) / (2 * 1.5 * 1.5));
  const double C1 = 0.01 * 0.01, C2 = 0.03 * 0.03;
  double total = 0;
  for (std::size_t ch = 0; ch < 3; ++ch) {
    double sum = 0;
    for (std::uint32_t y = 0; y + 11 <= a.height; ++y)
      for (std::uint32_t x = 0; x + 11 <= a.width; ++x) {
        double mx = 0, my = 0, sxx = 0, syy = 0, sxy = 0;
        for (int j = 0; j < 11; ++j)
          for (int i = 0; i < 11; ++i) {
            const double w = g[i] * g[j] / (gs * gs);
            const std::size_t p = 3 * ((y + j) * std::size_t{a.width} + x + i) + ch;
            const double u = a.color[p] / 255.0, v = b.color[p] / 255.0;
            mx += w * u;
            my += w * v;
            sxx += w * u * u;
            syy += w * v * v;
            sxy += w * u * v;
          }
        const double vx = sxx - mx * mx, vy = syy - my * my, c = sxy - mx * my;
        sum += (2 * mx * my + C1) * (2 * c + C2) / ((mx * mx + my * my + C1) * (vx + vy + C2));
      }
    total += sum / ((a.width - 10.0) * (a.height - 10.0));
  }
  return total / 3;
}

}  // namespace

TEST(ImageMetrics, SsimOfIdenticalImagesIsOne) {
  const Frame a = noiseFrame(40, 30, 1, 0, 255);
  EXPECT_NEAR(ssim(a, a), 1.0, 1e-12);
  const Frame c = constantFrame(11, 11, 77);  // the smallest image: one window position
  EXPECT_NEAR(ssim(c, c), 1.0, 1e-12);
}

// Constant images: every window has zero variance, so the contrast-structure term is C2/C2 = 1
// and SSIM is the luminance term (2 m1 m2 + C1) / (m1^2 + m2^2 + C1), C1 = 1e-4.
TEST(ImageMetrics, SsimOfConstantOffsetIsTheLuminanceTerm) {
  const double m1 = 100.0 / 255.0, m2 = 150.0 / 255.0, C1 = 1e-4;
  const double expected = (2 * m1 * m2 + C1) / (m1 * m1 + m2 * m2 + C1);  // 0.9230...
  EXPECT_NEAR(ssim(constantFrame(32, 24, 100), constantFrame(32, 24, 150)), expected, 1e-12);
  EXPECT_NEAR(expected, 0.92307, 1e-4);
  // Black against white: (0 + C1) / (1 + C1).
  EXPECT_NEAR(ssim(constantFrame(16, 16, 0), constantFrame(16, 16, 255)), C1 / (1 + C1), 1e-12);
}

TEST(ImageMetrics, SsimMatchesTheDirectDefinitionAndFallsWithNoise) {
  const Frame a = noiseFrame(37, 23, 2, 40, 200);
  Frame b = a;
  std::mt19937 rng(3);
  std::uniform_int_distribution<int> d(-30, 30);
  for (std::uint8_t& c : b.color) c = static_cast<std::uint8_t>(std::clamp(int(c) + d(rng), 0, 255));
  const double s = ssim(a, b);
  EXPECT_NEAR(s, ssimDirect(a, b), 1e-9);
  EXPECT_NEAR(s, ssim(b, a), 1e-12);  // symmetric
  EXPECT_LT(s, 0.95);
  EXPECT_GT(s, 0.0);
  Frame c = a;  // less noise, higher SSIM
  for (std::size_t i = 0; i < c.color.size(); i += 7) c.color[i] = static_cast<std::uint8_t>(c.color[i] ^ 8);
  EXPECT_GT(ssim(a, c), s);
  EXPECT_LT(ssim(a, c), 1.0);
}

TEST(ImageMetrics, SsimRejectsMismatchedOrTinyImages) {
  EXPECT_TRUE(std::isnan(ssim(constantFrame(20, 20, 0), constantFrame(20, 21, 0))));
  EXPECT_TRUE(std::isnan(ssim(constantFrame(10, 20, 0), constantFrame(10, 20, 0))));
}

// Two 10x10 squares overlapping in a 5x10 strip: IoU = 50 / 150.
TEST(ImageMetrics, CoverageIoUOfOverlappingSquares) {
  Frame a = constantFrame(32, 32, 0), b = constantFrame(32, 32, 0);
  fillRect(&a, 5, 5, 15, 15, 200);
  fillRect(&b, 10, 5, 20, 15, 200);
  EXPECT_DOUBLE_EQ(coverageIoU(a, b), 50.0 / 150.0);
  EXPECT_DOUBLE_EQ(coverageIoU(a, a), 1.0);
  EXPECT_DOUBLE_EQ(coverageIoU(constantFrame(8, 8, 0), constantFrame(8, 8, 0)), 1.0);  // both empty
  Frame c = constantFrame(32, 32, 0);
  fillRect(&c, 20, 20, 30, 30, 200);
  EXPECT_DOUBLE_EQ(coverageIoU(a, c), 0.0);
  const PixelDiff d = comparePixels(a, b, 0);
  EXPECT_EQ(d.pixels_differ, 100u);   // the two 5x10 strips covered by one square only
  EXPECT_EQ(d.coverage_differ, 100u);
  EXPECT_EQ(d.covered_union, 150u);
  EXPECT_EQ(d.max_channel_diff, 200);
}

// I follows R except that a static 4x4 patch brightens by 30 from frame 5 on: TE is 0 except
// at frame 5, where it is 30/255 on 16 of the 256 pixels (all channels).
TEST(ImageMetrics, TemporalErrorIsZeroWhenTheSequenceMovesLikeTheReference) {
  std::vector<Frame> R, I;
  for (std::uint32_t t = 0; t < 10; ++t) {
    Frame r = constantFrame(16, 16, 10);
    fillRect(&r, t, 2, t + 4, 6, 100);  // a square moving right one pixel per frame
    R.push_back(r);
    Frame i = r;
    if (t >= 5) fillRect(&i, 2, 10, 6, 14, 40);
    I.push_back(i);
  }
  const std::vector<double> te = temporalErrors(I, R);
  ASSERT_EQ(te.size(), 9u);
  for (std::size_t k = 0; k < te.size(); ++k) {
    const double expected = k + 1 == 5 ? 30.0 / 255.0 * 16.0 / 256.0 : 0.0;
    EXPECT_NEAR(te[k], expected, 1e-15) << "frame " << k + 1;
  }
  EXPECT_EQ(temporalErrors(R, R), std::vector<double>(9, 0.0));
  EXPECT_TRUE(temporalErrors(I, std::vector<Frame>(R.begin(), R.end() - 1)).empty());
  EXPECT_TRUE(std::isnan(temporalError(R[0], R[1], R[0], constantFrame(8, 8, 0))));
}

TEST(ImageMetrics, RobustSpreadOfKnownValues) {
  const RobustSpread odd = robustSpread({1, 2, 3, 4, 100});
  EXPECT_DOUBLE_EQ(odd.median, 3.0);
  EXPECT_DOUBLE_EQ(odd.mad, 1.0);  // |dev| = 2 1 0 1 97
  const RobustSpread even = robustSpread({4, 1, 3, 2});
  EXPECT_DOUBLE_EQ(even.median, 2.5);
  EXPECT_DOUBLE_EQ(even.mad, 1.0);  // |dev| = 1.5 1.5 0.5 0.5
}

// One pop injected in a fly-through-like sequence is detected, and only it; smooth
// sequences (constant, slowly drifting, or noisy around a level) have none.
TEST(ImageMetrics, PopDetectorFindsTheInjectedPopOnly) {
  std::vector<double> smooth;
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> jitter(0.9, 1.1);
  for (int k = 0; k < 60; ++k) smooth.push_back(0.002 * (1.0 + 0.01 * k) * jitter(rng));
  EXPECT_TRUE(detectPops(smooth).empty());
  EXPECT_TRUE(detectPops(std::vector<double>(30, 0.004)).empty());
  EXPECT_TRUE(detectPops({}).empty());
  std::vector<double> popped = smooth;
  popped[37] = 0.02;  // a discrete level switch
  EXPECT_EQ(detectPops(popped), std::vector<std::size_t>{37});

  // On images: the reference moves smoothly; the sequence drifts by one 8-bit step per
  // frame (smooth, TE constant) and jumps by 40 once at frame 12 (a pop).
  std::vector<Frame> R, I;
  for (std::uint32_t t = 0; t < 24; ++t) {
    Frame r = constantFrame(24, 16, 20);
    fillRect(&r, t % 16, 4, t % 16 + 6, 10, 120);
    Frame i = r;
    for (std::uint8_t& c : i.color) c = static_cast<std::uint8_t>(c + t + (t >= 12 ? 40 : 0));
    R.push_back(r);
    I.push_back(i);
  }
  const std::vector<double> te = temporalErrors(I, R);
  EXPECT_EQ(detectPops(te), std::vector<std::size_t>{11});  // te[11] is frame 12
  I.assign(R.begin(), R.end());
  for (std::uint32_t t = 0; t < 24; ++t)
    for (std::uint8_t& c : I[t].color) c = static_cast<std::uint8_t>(c + t);
  EXPECT_TRUE(detectPops(temporalErrors(I, R)).empty());
}
