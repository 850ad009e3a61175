// Image comparisons and coverage topology (holes, fragments) for transition measurements.
#include "svo/runtime/image_metrics.h"

#include <algorithm>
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
