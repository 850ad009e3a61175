// Image comparisons and coverage topology (holes, fragments) for transition measurements.
#include "svo/runtime/image_metrics.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <limits>

namespace svo::runtime {

double meanAbsDiff(const Frame& a, const Frame& b) {
  const std::size_t n = std::min(a.color.size(), b.color.size());
  if (n == 0) return 0.0;
  std::uint64_t sum = 0;
  for (std::size_t i = 0; i < n; ++i) sum += static_cast<std::uint64_t>(std::abs(int(a.color[i]) - int(b.color[i])));
  return static_cast<double>(sum) / (255.0 * static_cast<double>(n));
}

double psnrSrgb(const Frame& a, const Frame& b) {
  const std::size_t n = std::min(a.color.size(), b.color.size());
  if (n == 0) return std::numeric_limits<double>::infinity();
  double se = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    const double d = (double(a.color[i]) - double(b.color[i])) / 255.0;
    se += d * d;
  }
  if (se == 0.0) return std::numeric_limits<double>::infinity();
  return 10.0 * std::log10(static_cast<double>(n) / se);
}

PixelDiff comparePixels(const Frame& a, const Frame& b, int tolerance) {
  PixelDiff d;
  const std::size_t n = std::min(a.coverage.size(), b.coverage.size());
  for (std::size_t p = 0; p < n; ++p) {
    int m = 0;
    for (std::size_t c = 0; c < 3; ++c)
      m = std::max(m, std::abs(int(a.color[3 * p + c]) - int(b.color[3 * p + c])));
    if (m > 0) ++d.pixels_differ;
    if (m > tolerance) ++d.pixels_over;
    d.max_channel_diff = std::max(d.max_channel_diff, m);
    const bool ca = a.coverage[p] != 0, cb = b.coverage[p] != 0;
    if (ca != cb) ++d.coverage_differ;
    if (ca || cb) ++d.covered_union;
  }
  return d;
}

namespace {
constexpr int kSsimWindow = 11;
constexpr double kSsimSigma = 1.5, kSsimK1 = 0.01, kSsimK2 = 0.03;

std::array<double, kSsimWindow> ssimWeights() {
  std::array<double, kSsimWindow> g{};
  double sum = 0.0;
  for (int i = 0; i < kSsimWindow; ++i) {
    const double x = static_cast<double>(i - kSsimWindow / 2);
    g[static_cast<std::size_t>(i)] = std::exp(-x * x / (2.0 * kSsimSigma * kSsimSigma));
    sum += g[static_cast<std::size_t>(i)];
  }
  for (double& v : g) v /= sum;  // the 2-D window is the outer product, which then sums to 1
  return g;
}
}  // namespace

double ssim(const Frame& a, const Frame& b) {
  const std::size_t W = a.width, H = a.height;
  if (a.width != b.width || a.height != b.height || W < kSsimWindow || H < kSsimWindow ||
      a.color.size() < 3 * W * H || b.color.size() < 3 * W * H)
    return std::numeric_limits<double>::quiet_NaN();
  const std::array<double, kSsimWindow> g = ssimWeights();
  const double C1 = (kSsimK1 * 1.0) * (kSsimK1 * 1.0), C2 = (kSsimK2 * 1.0) * (kSsimK2 * 1.0);
  const std::size_t OW = W - kSsimWindow + 1, OH = H - kSsimWindow + 1;
  // Horizontal pass: the windowed sums of x, y, x^2, y^2, xy per row at the valid columns,
  // then the vertical pass over them.
  std::vector<double> hx(OW * H), hy(OW * H), hxx(OW * H), hyy(OW * H), hxy(OW * H);
  double total = 0.0;
  for (std::size_t ch = 0; ch < 3; ++ch) {
    for (std::size_t y = 0; y < H; ++y) {
      for (std::size_t x = 0; x < OW; ++x) {
        double sx = 0, sy = 0, sxx = 0, syy = 0, sxy = 0;
        for (std::size_t k = 0; k < kSsimWindow; ++k) {
          const std::size_t p = 3 * (y * W + x + k) + ch;
          const double u = a.color[p] / 255.0, v = b.color[p] / 255.0, w = g[k];
          sx += w * u;
          sy += w * v;
          sxx += w * u * u;
          syy += w * v * v;
          sxy += w * u * v;
        }
        const std::size_t q = y * OW + x;
        hx[q] = sx;
        hy[q] = sy;
        hxx[q] = sxx;
        hyy[q] = syy;
        hxy[q] = sxy;
      }
    }
    double sum = 0.0;
    for (std::size_t y = 0; y < OH; ++y) {
      for (std::size_t x = 0; x < OW; ++x) {
        double mx = 0, my = 0, mxx = 0, myy = 0, mxy = 0;
        for (std::size_t k = 0; k < kSsimWindow; ++k) {
          const std::size_t q = (y + k) * OW + x;
          const double w = g[k];
          mx += w * hx[q];
          my += w * hy[q];
          mxx += w * hxx[q];
          myy += w * hyy[q];
          mxy += w * hxy[q];
        }
        const double vx = mxx - mx * mx, vy = myy - my * my, cxy = mxy - mx * my;
        sum += ((2.0 * mx * my + C1) * (2.0 * cxy + C2)) / ((mx * mx + my * my + C1) * (vx + vy + C2));
      }
    }
    total += sum / static_cast<double>(OW * OH);
  }
  return total / 3.0;
}

double coverageIoU(const Frame& a, const Frame& b) {
  if (a.width != b.width || a.height != b.height || a.coverage.size() != b.coverage.size())
    return std::numeric_limits<double>::quiet_NaN();
  std::uint64_t both = 0, either = 0;
  for (std::size_t p = 0; p < a.coverage.size(); ++p) {
    const bool ca = a.coverage[p] != 0, cb = b.coverage[p] != 0;
    both += (ca && cb) ? 1 : 0;
    either += (ca || cb) ? 1 : 0;
  }
  return either == 0 ? 1.0 : static_cast<double>(both) / static_cast<double>(either);
}

double temporalError(const Frame& prevI, const Frame& curI, const Frame& prevR, const Frame& curR) {
  const std::size_t n = curI.color.size();
  if (n == 0 || prevI.color.size() != n || prevR.color.size() != n || curR.color.size() != n)
    return std::numeric_limits<double>::quiet_NaN();
  std::uint64_t sum = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const int di = int(curI.color[i]) - int(prevI.color[i]);
    const int dr = int(curR.color[i]) - int(prevR.color[i]);
    sum += static_cast<std::uint64_t>(std::abs(di - dr));
  }
  return static_cast<double>(sum) / (255.0 * static_cast<double>(n));
}

std::vector<double> temporalErrors(const std::vector<Frame>& seq, const std::vector<Frame>& ref) {
  std::vector<double> te;
  if (seq.size() != ref.size()) return te;
  for (std::size_t t = 1; t < seq.size(); ++t) {
    const double e = temporalError(seq[t - 1], seq[t], ref[t - 1], ref[t]);
    if (std::isnan(e)) return {};
    te.push_back(e);
  }
  return te;
}

namespace {
double medianOf(std::vector<double>& v) {
  const std::size_t n = v.size(), mid = n / 2;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid), v.end());
  const double hi = v[mid];
  if (n % 2 == 1) return hi;
  const double lo = *std::max_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid));
  return 0.5 * (lo + hi);
}
}  // namespace

RobustSpread robustSpread(std::vector<double> values) {
  RobustSpread r;
  if (values.empty()) return r;
  r.median = medianOf(values);
  for (double& v : values) v = std::abs(v - r.median);
  r.mad = medianOf(values);
  return r;
}

std::vector<std::size_t> detectPops(const std::vector<double>& values, double k_mad) {
  const RobustSpread r = robustSpread(values);
  const double threshold = r.median + k_mad * r.mad;
  std::vector<std::size_t> pops;
  for (std::size_t k = 0; k < values.size(); ++k)
    if (values[k] > threshold) pops.push_back(k);
  return pops;
}

namespace {
// sum over pixels of the mean over channels of |a - b| in [0,1] units, and the pixels covered in
// a or b.
void changeOf(const Frame& a, const Frame& b, double* sum, std::uint64_t* area) {
  std::uint64_t s = 0, covered = 0;
  for (std::size_t p = 0; p < a.coverage.size(); ++p) {
    if (a.coverage[p] != 0 || b.coverage[p] != 0) ++covered;
    for (std::size_t c = 3 * p; c < 3 * p + 3; ++c) s += static_cast<std::uint64_t>(std::abs(int(a.color[c]) - int(b.color[c])));
  }
  *sum = static_cast<double>(s) / (3.0 * 255.0);
  *area = covered;
}
bool sameShape(const Frame& a, const Frame& b) {
  return a.color.size() == b.color.size() && a.coverage.size() == b.coverage.size() && a.color.size() == 3 * a.coverage.size();
}
}  // namespace

FrameChange frameChange(const Frame& prevI, const Frame& curI, const Frame& prevR, const Frame& curR) {
  FrameChange c;
  if (curI.coverage.empty() || !sameShape(prevI, curI) || !sameShape(curI, prevR) || !sameShape(curI, curR)) {
    c.seq = c.ref = c.excess = std::numeric_limits<double>::quiet_NaN();
    return c;
  }
  double dI = 0.0, dR = 0.0;
  changeOf(prevI, curI, &dI, &c.area_seq);
  changeOf(prevR, curR, &dR, &c.area_ref);
  c.seq = c.area_seq > 0 ? dI / static_cast<double>(c.area_seq) : 0.0;
  c.ref = c.area_ref > 0 ? dR / static_cast<double>(c.area_ref) : 0.0;
  c.excess = c.seq - c.ref;
  return c;
}

std::vector<double> changeExcesses(const std::vector<Frame>& seq, const std::vector<Frame>& ref) {
  std::vector<double> e;
  if (seq.size() != ref.size()) return e;
  for (std::size_t t = 1; t < seq.size(); ++t) {
    const FrameChange c = frameChange(seq[t - 1], seq[t], ref[t - 1], ref[t]);
    if (std::isnan(c.excess)) return {};
    e.push_back(c.excess);
  }
  return e;
}

std::vector<double> localTrend(const std::vector<double>& values, std::size_t window) {
  const std::size_t n = values.size(), h = window / 2;
  std::vector<double> m(n), slopes, levels;
  for (std::size_t t = 0; t < n; ++t) {
    const std::size_t lo = t >= h ? t - h : 0, hi = std::min(n - 1, t + h);
    slopes.clear();
    for (std::size_t i = lo; i <= hi; ++i)
      for (std::size_t j = i + 1; j <= hi; ++j) slopes.push_back((values[j] - values[i]) / static_cast<double>(j - i));
    const double b = slopes.empty() ? 0.0 : medianOf(slopes);
    levels.clear();
    for (std::size_t j = lo; j <= hi; ++j)
      levels.push_back(values[j] - b * (static_cast<double>(j) - static_cast<double>(t)));
    m[t] = medianOf(levels);
  }
  return m;
}

StabilityResult stabilityPops(const std::vector<double>& excess, const StabilityParams& params) {
  StabilityResult s;
  const std::size_t n = excess.size();
  s.excess = excess;
  s.trend = localTrend(excess, params.window);
  s.residual.resize(n);
  for (std::size_t t = 0; t < n; ++t) s.residual[t] = excess[t] - s.trend[t];
  const RobustSpread whole = robustSpread(s.residual);
  s.residual_median = whole.median;
  s.residual_mad = whole.mad;
  s.spread.resize(n);
  s.score.resize(n);
  const std::size_t h = params.spread_window / 2;
  std::vector<double> w;
  for (std::size_t t = 0; t < n; ++t) {
    const std::size_t lo = t >= h ? t - h : 0, hi = std::min(n - 1, t + h);
    w.assign(s.residual.begin() + static_cast<std::ptrdiff_t>(lo), s.residual.begin() + static_cast<std::ptrdiff_t>(hi + 1));
    const RobustSpread local = robustSpread(w);
    s.spread[t] = std::max(local.mad, params.mad_floor);
    s.score[t] = s.spread[t] > 0.0 ? (s.residual[t] - local.median) / s.spread[t] : 0.0;
    s.peak_score = t == 0 ? s.score[t] : std::max(s.peak_score, s.score[t]);
    if (s.spread[t] > 0.0 ? s.score[t] > params.k_mad : s.residual[t] > local.median) s.pops.push_back(t);
  }
  return s;
}

double continuityRatio(const std::vector<double>& steps) {
  if (steps.empty()) return 0.0;
  double sum = 0.0, mx = 0.0;
  for (double s : steps) {
    sum += s;
    mx = std::max(mx, s);
  }
  const double mean = sum / static_cast<double>(steps.size());
  return mean > 0.0 ? mx / mean : 0.0;
}

namespace {
// Labels connected components of pixels where inside(p) holds; returns sizes and whether each
// touches the image border.
template <class Inside>
void components(std::uint32_t W, std::uint32_t H, bool eight, Inside inside,
                std::vector<std::uint64_t>* sizes, std::vector<bool>* border,
                std::vector<std::uint32_t>* labels = nullptr) {
  const std::size_t n = static_cast<std::size_t>(W) * H;
  std::vector<std::uint32_t> localLabels;
  std::vector<std::uint32_t>& label = labels ? *labels : localLabels;
  label.assign(n, 0);
  std::vector<std::size_t> stack;
  for (std::size_t s = 0; s < n; ++s) {
    if (label[s] != 0 || !inside(s)) continue;
    const std::uint32_t id = static_cast<std::uint32_t>(sizes->size() + 1);
    sizes->push_back(0);
    border->push_back(false);
    label[s] = id;
    stack.push_back(s);
    while (!stack.empty()) {
      const std::size_t p = stack.back();
      stack.pop_back();
      ++sizes->back();
      const long x = static_cast<long>(p % W), y = static_cast<long>(p / W);
      if (x == 0 || y == 0 || x == long(W) - 1 || y == long(H) - 1) border->back() = true;
      for (long dy = -1; dy <= 1; ++dy) {
        for (long dx = -1; dx <= 1; ++dx) {
          if (dx == 0 && dy == 0) continue;
          if (!eight && dx != 0 && dy != 0) continue;
          const long nx = x + dx, ny = y + dy;
          if (nx < 0 || ny < 0 || nx >= long(W) || ny >= long(H)) continue;
          const std::size_t q = static_cast<std::size_t>(ny) * W + static_cast<std::size_t>(nx);
          if (label[q] != 0 || !inside(q)) continue;
          label[q] = id;
          stack.push_back(q);
        }
      }
    }
  }
}

// Per pixel: 1 if it is a hole pixel (background not reaching the border), 2 if it belongs to a
// fragment (covered, not in the largest component), else 0. Also the labels of both kinds.
struct TopologyMaps {
  std::vector<std::uint8_t> kind;
  std::vector<std::uint32_t> coveredLabel, backgroundLabel;
  std::vector<std::uint64_t> coveredSizes, backgroundSizes;
  std::vector<bool> backgroundBorder;
  std::uint32_t largest = 0;  // label of the largest covered component
};
TopologyMaps topologyMaps(const std::vector<std::uint8_t>& cov, std::uint32_t W, std::uint32_t H) {
  TopologyMaps m;
  std::vector<bool> coveredBorder;
  components(W, H, true, [&](std::size_t p) { return cov[p] != 0; }, &m.coveredSizes, &coveredBorder, &m.coveredLabel);
  components(W, H, true, [&](std::size_t p) { return cov[p] == 0; }, &m.backgroundSizes, &m.backgroundBorder,
             &m.backgroundLabel);
  std::uint64_t best = 0;
  for (std::size_t i = 0; i < m.coveredSizes.size(); ++i)
    if (m.coveredSizes[i] > best) {
      best = m.coveredSizes[i];
      m.largest = static_cast<std::uint32_t>(i + 1);
    }
  const std::size_t n = static_cast<std::size_t>(W) * H;
  m.kind.assign(n, 0);
  for (std::size_t p = 0; p < n; ++p) {
    if (cov[p] != 0) {
      if (m.coveredLabel[p] != m.largest) m.kind[p] = 2;
    } else if (!m.backgroundBorder[m.backgroundLabel[p] - 1]) {
      m.kind[p] = 1;
    }
  }
  return m;
}
}  // namespace

TopologyChange topologyChange(const std::vector<std::uint8_t>& frame, const std::vector<std::uint8_t>& endA,
                              const std::vector<std::uint8_t>& endB, std::uint32_t W, std::uint32_t H) {
  TopologyChange c;
  const std::size_t n = static_cast<std::size_t>(W) * H;
  if (frame.size() < n || endA.size() < n || endB.size() < n) return c;
  const TopologyMaps f = topologyMaps(frame, W, H), a = topologyMaps(endA, W, H), b = topologyMaps(endB, W, H);
  // explained[label]: the component overlaps a same-kind pixel of an end point.
  std::vector<bool> holeExplained(f.backgroundSizes.size() + 1, false), fragExplained(f.coveredSizes.size() + 1, false);
  for (std::size_t p = 0; p < n; ++p) {
    if (f.kind[p] == 1 && (a.kind[p] == 1 || b.kind[p] == 1)) holeExplained[f.backgroundLabel[p]] = true;
    if (f.kind[p] == 2 && (a.kind[p] == 2 || b.kind[p] == 2)) fragExplained[f.coveredLabel[p]] = true;
  }
  for (std::size_t i = 0; i < f.backgroundSizes.size(); ++i) {
    if (f.backgroundBorder[i] || holeExplained[i + 1]) continue;
    ++c.new_holes;
    c.new_hole_pixels += f.backgroundSizes[i];
  }
  for (std::size_t i = 0; i < f.coveredSizes.size(); ++i) {
    if (i + 1 == f.largest || fragExplained[i + 1]) continue;
    ++c.new_fragments;
    c.new_fragment_pixels += f.coveredSizes[i];
  }
  return c;
}

CoverageTopology coverageTopology(const std::vector<std::uint8_t>& cov, std::uint32_t W, std::uint32_t H) {
  CoverageTopology t;
  if (cov.size() < static_cast<std::size_t>(W) * H) return t;
  std::vector<std::uint64_t> sizes;
  std::vector<bool> border;
  components(W, H, true, [&](std::size_t p) { return cov[p] != 0; }, &sizes, &border);
  t.components = sizes.size();
  std::uint64_t total = 0;
  for (std::uint64_t s : sizes) {
    total += s;
    t.largest = std::max(t.largest, s);
  }
  if (!sizes.empty()) {
    t.fragments = sizes.size() - 1;
    t.fragment_pixels = total - t.largest;
  }
  sizes.clear();
  border.clear();
  components(W, H, true, [&](std::size_t p) { return cov[p] == 0; }, &sizes, &border);
  for (std::size_t i = 0; i < sizes.size(); ++i) {
    if (border[i]) continue;
    ++t.holes;
    t.hole_pixels += sizes[i];
  }
  return t;
}

}  // namespace svo::runtime
