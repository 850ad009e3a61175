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

// ---- Moving-camera stability: normalised temporal error, detrending, pops (image_metrics.h)

TEST(ImageMetrics, LocalTrendOfKnownValues) {
  // A line is its own trend, also where the window is cut at the ends.
  std::vector<double> line;
  for (int k = 0; k < 12; ++k) line.push_back(0.5 + 0.25 * k);
  const std::vector<double> m = localTrend(line, 9);
  ASSERT_EQ(m.size(), line.size());
  for (std::size_t k = 0; k < line.size(); ++k) EXPECT_NEAR(m[k], line[k], 1e-12) << k;
  // Window 3 on 1, 5, 2 (frame 0 sees 1, 5: slope 4, levels 1 - 0 and 5 - 4 = 1: m = 1;
  // frame 1 sees all three: slopes 4, 0.5, -3, median 0.5; levels 1.5, 5, 1.5: m = 1.5).
  const std::vector<double> w3 = localTrend({1, 5, 2}, 3);
  EXPECT_DOUBLE_EQ(w3[0], 1.0);
  EXPECT_DOUBLE_EQ(w3[1], 1.5);
  // A one-frame spike on a line does not move the trend: its residual keeps its height.
  line[6] += 3.0;
  EXPECT_NEAR(localTrend(line, 9)[6], 0.5 + 0.25 * 6, 1e-12);
  EXPECT_TRUE(localTrend({}, 9).empty());
}

// Each sequence's change is divided by its own covered area: a 4x4 square that brightens by 30
// on a 16x16 black image changes its 16 covered pixels by 30/255 (TE: 30/255 * 16/256); a
// reference rectangle of 8x4 pixels that loses its two left columns changes 8 of the 32 pixels
// covered in either frame by 50/255: c_R = 8 * 50 / (255 * 32); e = c_I - c_R.
TEST(ImageMetrics, FrameChangeDividesEachSequenceByItsCoveredArea) {
  Frame r = constantFrame(16, 16, 0), a = r, b = r;
  fillRect(&a, 2, 2, 6, 6, 100);
  fillRect(&b, 2, 2, 6, 6, 130);
  FrameChange c = frameChange(a, b, r, r);
  EXPECT_NEAR(c.seq, 30.0 / 255.0, 1e-15);
  EXPECT_EQ(c.area_seq, 16u);
  EXPECT_EQ(c.ref, 0.0);  // nothing covered: no change
  EXPECT_EQ(c.area_ref, 0u);
  EXPECT_NEAR(c.excess, 30.0 / 255.0, 1e-15);
  EXPECT_NEAR(temporalError(a, b, r, r), 30.0 / 255.0 * 16.0 / 256.0, 1e-15);
  Frame r0 = r, r1 = r;
  fillRect(&r0, 8, 8, 16, 12, 50);   // 8 x 4
  fillRect(&r1, 10, 8, 16, 12, 50);  // 6 x 4: columns 8, 9 uncovered
  c = frameChange(a, b, r0, r1);
  EXPECT_EQ(c.area_ref, 32u);
  EXPECT_NEAR(c.ref, 8.0 * 50.0 / (255.0 * 32.0), 1e-15);
  EXPECT_NEAR(c.excess, 30.0 / 255.0 - 8.0 * 50.0 / (255.0 * 32.0), 1e-15);
  EXPECT_TRUE(std::isnan(frameChange(a, b, r, constantFrame(8, 8, 0)).excess));
  EXPECT_TRUE(changeExcesses({a, b}, {r}).empty());
}

namespace {
// A steady approach: a square centred on a 64x64 black image grows by 2 px a frame (side
// 4 + 2t); the reference draws it grey 120, the tested sequence grey 130 + t (its shading
// drifts one step a frame, as a coarser level's would). Per frame the reference changes its
// ring of new pixels by 120, c_R = 120 (s_t^2 - s_{t-1}^2) / (255 s_t^2); the tested sequence
// its old square by 1 and the ring by 130 + t, so
//   e_t = c_I - c_R = (s_{t-1}^2 * 1 + (s_t^2 - s_{t-1}^2) * (10 + t)) / (255 s_t^2),
// e_1 = (16 + 20 * 11) / (255 * 36) = 0.0257, e_29 = (3600 + 244 * 39) / (255 * 3844) = 0.0134:
// falling slowly while TE (the same sums over 4096 pixels) rises from 0.00090 to 0.0126.
// From frame `jump` on (when >= 0) the tested square is `by` brighter (a level switch). The
// image is `size` pixels square and the side starts at `side0`.
void approach(int frames, int jump, std::vector<Frame>* I, std::vector<Frame>* R, std::uint32_t size = 64,
              std::uint32_t side0 = 4, int by = 40) {
  for (int t = 0; t < frames; ++t) {
    const std::uint32_t s = side0 + 2 * static_cast<std::uint32_t>(t), x0 = size / 2 - s / 2;
    Frame r = constantFrame(size, size, 0), i = r;
    fillRect(&r, x0, x0, x0 + s, x0 + s, 120);
    fillRect(&i, x0, x0, x0 + s, x0 + s, static_cast<std::uint8_t>(130 + t + (jump >= 0 && t >= jump ? by : 0)));
    R->push_back(r);
    I->push_back(i);
  }
}
}  // namespace

TEST(ImageMetrics, SteadyApproachScoresFlat) {
  std::vector<Frame> I, R;
  approach(30, -1, &I, &R);
  const std::vector<double> e = changeExcesses(I, R);
  ASSERT_EQ(e.size(), 29u);
  EXPECT_NEAR(e[0], 236.0 / (255.0 * 36.0), 1e-15);
  EXPECT_NEAR(e[28], (3600.0 + 244.0 * 39.0) / (255.0 * 3844.0), 1e-15);
  const StabilityResult s = stabilityPops(e);
  EXPECT_TRUE(s.pops.empty()) << "peak score " << s.peak_score;
  EXPECT_LT(s.peak_score, 5.0);
  // The same approach seen by the undetrended, unnormalised TE rises fourteenfold.
  const std::vector<double> te = temporalErrors(I, R);
  EXPECT_GT(te.back(), 10.0 * te.front());
}

// A jump of the tested colour by `by` at frame 17 raises e there by exactly by/255 (every covered
// pixel of the tested square changes by `by` more than without it: the old square by 1 + by
// instead of 1, the new ring by 130 + t + by). It also raises e of the later frames by
// by/255 * ring / area (the new ring pixels now show the brighter colour): a step of e, which
// the frame after the jump can flag too when it clears the spread. On a 160x160 image with the
// side growing from 100 by 2 px a frame and by = 20 that step is 20/255 * 4/136 = 0.0023, under
// the floor's 1/255: one pop. With by = 40 on the 64x64 approach (step 40/255 * 4/38 = 0.017)
// the next frame pops as well.
TEST(ImageMetrics, SingleStepOnAnApproachIsOnePop) {
  std::vector<Frame> I, R, I0, R0;
  approach(30, 17, &I, &R, 160, 100, 20);
  approach(30, -1, &I0, &R0, 160, 100, 20);
  const std::vector<double> e = changeExcesses(I, R);
  EXPECT_NEAR(e[16] - changeExcesses(I0, R0)[16], 20.0 / 255.0, 1e-12);
  const StabilityResult s = stabilityPops(e);
  EXPECT_EQ(s.pops, std::vector<std::size_t>{16});  // e[16] is frame 17
  EXPECT_TRUE(stabilityPops(changeExcesses(I0, R0)).pops.empty());
  EXPECT_GT(s.residual[16], 0.07);
  EXPECT_EQ(s.peak_score, s.score[16]);
  EXPECT_GT(s.peak_score, 50.0);
  I.clear();
  R.clear();
  approach(30, 17, &I, &R);
  EXPECT_EQ(stabilityPops(changeExcesses(I, R)).pops, (std::vector<std::size_t>{16, 17}));
}

// A flat sequence with 8-bit-sized jitter: the MAD of the residuals is 0 (most residuals are 0),
// so without the floor every positive residual would be a pop; with the default floor (spread
// at least 0.2/255) none is. A step of 1.5/255 per covered pixel clears the floor.
TEST(ImageMetrics, SpreadFloorKeepsAFlatSequenceQuiet) {
  std::vector<double> e(40, 0.01);
  e[7] += 0.3 / 255.0;
  e[23] += 0.5 / 255.0;
  StabilityParams noFloor;
  noFloor.mad_floor = 0.0;
  EXPECT_EQ(stabilityPops(e, noFloor).pops, (std::vector<std::size_t>{7, 23}));
  const StabilityResult s = stabilityPops(e);
  EXPECT_TRUE(s.pops.empty());
  EXPECT_EQ(s.residual_mad, 0.0);
  for (double sp : s.spread) EXPECT_DOUBLE_EQ(sp, 0.2 / 255.0);
  EXPECT_NEAR(s.score[23], 2.5, 1e-9);  // (0.5/255) / (0.2/255)
  e[30] += 1.5 / 255.0;
  EXPECT_EQ(stabilityPops(e).pops, std::vector<std::size_t>{30});
  EXPECT_TRUE(stabilityPops({}).pops.empty());
}

// Detrending: a sequence whose excess doubles every 8 frames (the dolly's growth that the old
// median + 5 MAD rule flagged at the end) has no pop; one extra jump on it is found.
TEST(ImageMetrics, DetrendingRemovesGeometricGrowth) {
  std::vector<double> e;
  for (int k = 0; k < 48; ++k) e.push_back(0.002 * std::pow(2.0, k / 8.0));
  EXPECT_FALSE(detectPops(e).empty());  // the old rule: the last frames
  EXPECT_TRUE(stabilityPops(e).pops.empty());
  e[20] *= 2.0;
  EXPECT_EQ(stabilityPops(e).pops, std::vector<std::size_t>{20});
}
