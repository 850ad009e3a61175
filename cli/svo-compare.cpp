// svo-compare: image metrics between two images, or the stability metrics of a frame sequence
// (against a reference sequence on the same path). Thin: the metrics are svo::runtime's
// (image_metrics.h; definitions in ../shared/MEASURE.md and docs/BENCHMARKS.md).
#include "cli_common.h"
#include "cli_image.h"
#include "svo/runtime/image_metrics.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <utility>
#include <vector>

namespace {

using namespace svo;
using json = nlohmann::ordered_json;
using runtime::Frame;

void printHelp() {
  std::printf(
      "Usage: svo-compare A B [options]                  compare two images\n"
      "       svo-compare --seq PATTERN [--reference-seq PATTERN] [options]\n"
      "                                                  stability of a frame sequence\n"
      "Images: PNG or anything OpenImageIO reads; 8-bit sRGB values compared as [0,1].\n"
      "Coverage (for IoU, holes, fragments): alpha > 0 where the image has alpha, else every\n"
      "pixel whose colour differs from the background colour (svo-render's --background).\n\n"
      "Two images: PSNR (sRGB, dB), SSIM (11x11 Gaussian sigma 1.5, per channel), mean absolute\n"
      "difference, pixels differing (any channel, and beyond --tolerance), coverage IoU, pixels\n"
      "covered in one only, holes and detached fragments of each.\n"
      "Sequence: frames PATTERN with k = 0, 1, ... (e.g. out/I_%%04d.png, svo-render's numbering)\n"
      "until a file is missing, or --frames N; step differences S_k = mean |I_k+1 - I_k|, the\n"
      "continuity ratio C = max S / mean S, holes and fragments per frame; with --reference-seq\n"
      "(the same path rendered as reference, e.g. the finest level or the mesh) per frame t >= 1\n"
      "the temporal error TE_t = mean |(I_t - I_t-1) - (R_t - R_t-1)|, each sequence's change\n"
      "per covered pixel c = sum |X_t - X_t-1| / pixels covered in X_t-1 or X_t, the excess\n"
      "e_t = c_I - c_R, its residual r_t from a robust local line over W frames (detrended: a\n"
      "steady approach scores about 0), the spread s_t = max(MAD of r over the 15 frames around\n"
      "t, F), the score z_t = (r_t - their median) / s_t and the pops: frames with z_t > K\n"
      "(docs/BENCHMARKS.md, \"Metrics\").\n\n"
      "Options:\n"
      "  --json                  one JSON object on stdout (default: 'name: value' lines)\n"
      "  --background r,g,b      background colour for coverage, 0..255 each (default 0,0,0)\n"
      "  --ignore-alpha          derive coverage from the background colour even with alpha\n"
      "  --tolerance T           8-bit steps for pixels_over_tolerance (default 1)\n"
      "  --frames N              sequence length (default: until a frame file is missing)\n"
      "  --pop-k K               pop threshold K in spreads (default 5)\n"
      "  --pop-floor F           lower bound F of the spread, [0,1] per covered pixel\n"
      "                          (default 0.000784 = 0.2/255)\n"
      "  --detrend W             detrending window in frames (robust local line), odd, 3..999\n"
      "                          (default 9)\n"
      "  -h, --help              this help\n"
      "Exit codes: 0 ok, 1 bad arguments, 2 a file cannot be read, 3 not an image or sizes differ.\n");
}

json number(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }  // inf/NaN -> null

std::string text(double v) {
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

json topologyJson(const runtime::CoverageTopology& t) {
  json j;
  j["holes"] = t.holes;
  j["hole_pixels"] = t.hole_pixels;
  j["fragments"] = t.fragments;
  j["fragment_pixels"] = t.fragment_pixels;
  return j;
}

runtime::CoverageTopology topologyOf(const Frame& f) {
  return runtime::coverageTopology(f.coverage, f.width, f.height);
}

void printLines(const json& j, const std::string& prefix) {
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string key = prefix + it.key();
    if (it->is_object()) {
      printLines(*it, key + ".");
    } else if (it->is_array()) {
      std::string line;
      for (const json& v : *it)
        line += (line.empty() ? "" : " ") + (v.is_number_float() ? text(v.get<double>()) : v.dump());
      std::printf("%s: %s\n", key.c_str(), line.c_str());
    } else if (it->is_string()) {
      std::printf("%s: %s\n", key.c_str(), it->get<std::string>().c_str());
    } else if (it->is_number_float()) {
      std::printf("%s: %s\n", key.c_str(), text(it->get<double>()).c_str());
    } else if (it->is_null()) {
      std::printf("%s: inf\n", key.c_str());  // only PSNR of identical images is null
    } else {
      std::printf("%s: %s\n", key.c_str(), it->dump().c_str());
    }
  }
}

int load(const std::string& path, const cli::ImageRead& how, Frame* f) {
  bool io = false;
  if (std::string e = cli::readImage(path, how, f, &io); !e.empty()) {
    cli::error(e);
    return io ? cli::kExitIoError : cli::kExitInvalidInput;
  }
  return cli::kExitOk;
}

bool sameSize(const Frame& a, const Frame& b, const std::string& na, const std::string& nb) {
  if (a.width == b.width && a.height == b.height) return true;
  cli::error(nb + ": size " + std::to_string(b.width) + "x" + std::to_string(b.height) + " differs from " + na + " (" +
             std::to_string(a.width) + "x" + std::to_string(a.height) + ")");
  return false;
}

// Frame k of a sequence: its file name, or "" past the end.
std::string seqFrame(const std::string& pattern, int k, long long frames) {
  const std::string name = cli::frameName(pattern, k);
  if (frames > 0) return k < frames ? name : "";
  if (std::FILE* f = std::fopen(name.c_str(), "rb")) {
    std::fclose(f);
    return name;
  }
  return "";
}

int compareImages(const std::string& pa, const std::string& pb, const cli::ImageRead& how, long long tolerance,
                  bool asJson) {
  Frame a, b;
  if (int rc = load(pa, how, &a)) return rc;
  if (int rc = load(pb, how, &b)) return rc;
  if (!sameSize(a, b, pa, pb)) return cli::kExitInvalidInput;
  const runtime::PixelDiff d = runtime::comparePixels(a, b, static_cast<int>(tolerance));
  json j;
  j["a"] = pa;
  j["b"] = pb;
  j["width"] = a.width;
  j["height"] = a.height;
  j["psnr_db"] = number(runtime::psnrSrgb(a, b));
  j["ssim"] = number(runtime::ssim(a, b));
  j["mean_abs_diff"] = runtime::meanAbsDiff(a, b);
  j["pixels_differing"] = d.pixels_differ;
  j["pixels_over_tolerance"] = d.pixels_over;
  j["max_channel_diff"] = d.max_channel_diff;
  j["coverage_iou"] = number(runtime::coverageIoU(a, b));
  j["coverage_differing"] = d.coverage_differ;
  std::uint64_t ca = 0, cb = 0;
  for (std::size_t p = 0; p < a.coverage.size(); ++p) {
    ca += a.coverage[p];
    cb += b.coverage[p];
  }
  j["covered_a"] = ca;
  j["covered_b"] = cb;
  j["topology_a"] = topologyJson(topologyOf(a));
  j["topology_b"] = topologyJson(topologyOf(b));
  if (asJson) std::printf("%s\n", j.dump(2).c_str());
  else printLines(j, "");
  return cli::kExitOk;
}

int compareSequence(const std::string& pattern, const std::string& refPattern, long long frames,
                    const runtime::StabilityParams& stab, const cli::ImageRead& how, bool asJson) {
  json j;
  j["sequence"] = pattern;
  if (!refPattern.empty()) j["reference"] = refPattern;
  std::vector<double> steps, te, changeSeq, changeRef, excess;
  json holes = json::array(), fragments = json::array();
  Frame prev, cur, prevR, curR;
  std::string first;
  int n = 0;
  for (int k = 0;; ++k) {
    const std::string name = seqFrame(pattern, k, frames);
    if (name.empty()) break;
    if (int rc = load(name, how, &cur)) return rc;
    if (k == 0) first = name;
    else if (!sameSize(prev, cur, first, name)) return cli::kExitInvalidInput;
    const runtime::CoverageTopology t = topologyOf(cur);
    holes.push_back(t.holes);
    fragments.push_back(t.fragments);
    if (k > 0) steps.push_back(runtime::meanAbsDiff(prev, cur));
    if (!refPattern.empty()) {
      const std::string rname = cli::frameName(refPattern, k);
      if (int rc = load(rname, how, &curR)) return rc;
      if (!sameSize(cur, curR, name, rname)) return cli::kExitInvalidInput;
      if (k > 0) {
        te.push_back(runtime::temporalError(prev, cur, prevR, curR));
        const runtime::FrameChange c = runtime::frameChange(prev, cur, prevR, curR);
        changeSeq.push_back(c.seq);
        changeRef.push_back(c.ref);
        excess.push_back(c.excess);
      }
      prevR = std::move(curR);
    }
    prev = std::move(cur);
    n = k + 1;
  }
  if (n == 0) {
    cli::error(cli::frameName(pattern, 0) + ": cannot open (no frame 0 of the sequence)");
    return cli::kExitIoError;
  }
  if (n < 2) {
    cli::error(pattern + ": a sequence needs at least 2 frames");
    return cli::kExitInvalidInput;
  }
  j["frames"] = n;
  j["width"] = prev.width;
  j["height"] = prev.height;
  j["continuity_ratio"] = runtime::continuityRatio(steps);
  // Mean and maximum of a non-empty series (values are >= 0).
  auto meanMax = [](const std::vector<double>& xs) {
    double mx = 0, sum = 0;
    for (double x : xs) {
      mx = std::max(mx, x);
      sum += x;
    }
    return std::pair<double, double>{sum / static_cast<double>(xs.size()), mx};
  };
  const auto [stepMean, stepMax] = meanMax(steps);
  j["step_mean"] = stepMean;
  j["step_max"] = stepMax;
  j["steps"] = steps;
  j["holes"] = holes;
  j["fragments"] = fragments;
  if (!refPattern.empty()) {
    const runtime::RobustSpread r = runtime::robustSpread(te);
    const auto [teMean, teMax] = meanMax(te);
    j["te_mean"] = teMean;
    j["te_max"] = teMax;
    j["te_median"] = r.median;
    j["te_mad"] = r.mad;
    const runtime::StabilityResult st = runtime::stabilityPops(excess, stab);
    std::vector<std::size_t> pops = st.pops;
    for (std::size_t& p : pops) ++p;  // entry k is frame k + 1
    j["detrend_window"] = stab.window;
    j["spread_window"] = stab.spread_window;
    j["residual_median"] = st.residual_median;
    j["residual_mad"] = st.residual_mad;
    j["peak_score"] = st.peak_score;
    j["pop_count"] = pops.size();
    j["pops"] = pops;
    j["temporal_error"] = te;  // frames 1 .. n-1, as all the per-frame series below
    j["change"] = changeSeq;
    j["reference_change"] = changeRef;
    j["excess"] = excess;
    j["residual"] = st.residual;
    j["spread"] = st.spread;
    j["pop_score"] = st.score;
  }
  if (asJson) std::printf("%s\n", j.dump(2).c_str());
  else printLines(j, "");
  return cli::kExitOk;
}

}  // namespace

int main(int argc, char** argv) {
  cli::init("svo-compare");
  std::vector<std::string> files;
  std::string seq, refSeq;
  bool asJson = false;
  long long tolerance = 1, frames = 0;
  runtime::StabilityParams stab;
  cli::ImageRead how;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    std::string v;
    auto value = [&](std::string* out) {
      if (i + 1 >= argc) return false;
      *out = argv[++i];
      return true;
    };
    if (a == "-h" || a == "--help") {
      printHelp();
      return cli::kExitOk;
    } else if (a == "--json") {
      asJson = true;
    } else if (a == "--ignore-alpha") {
      how.use_alpha = false;
    } else if (a == "--seq" || a == "--reference-seq") {
      std::string* dst = a == "--seq" ? &seq : &refSeq;
      if (!value(dst) || !cli::isFramePattern(*dst))
        return cli::usageError(a + " needs a file pattern with one %d (e.g. out/I_%04d.png)");
    } else if (a == "--background") {
      double bg[3];
      if (!value(&v) || !cli::parseVec3(v, bg)) return cli::usageError("--background needs r,g,b");
      for (int c = 0; c < 3; ++c) {
        if (bg[c] < 0 || bg[c] > 255 || bg[c] != std::floor(bg[c]))
          return cli::usageError("--background components must be integers 0..255");
        how.background[c] = static_cast<std::uint8_t>(bg[c]);
      }
    } else if (a == "--tolerance") {
      if (!value(&v) || !cli::parseInt(v, 0, 255, &tolerance)) return cli::usageError("--tolerance needs an integer 0..255");
    } else if (a == "--frames") {
      if (!value(&v) || !cli::parseInt(v, 2, 1000000, &frames)) return cli::usageError("--frames needs an integer >= 2");
    } else if (a == "--pop-k") {
      if (!value(&v) || !cli::parseFloat(v, &stab.k_mad) || stab.k_mad < 0)
        return cli::usageError("--pop-k needs a number >= 0");
    } else if (a == "--pop-floor") {
      if (!value(&v) || !cli::parseFloat(v, &stab.mad_floor) || stab.mad_floor < 0)
        return cli::usageError("--pop-floor needs a number >= 0");
    } else if (a == "--detrend") {
      long long w = 0;
      if (!value(&v) || !cli::parseInt(v, 3, 999, &w) || w % 2 == 0)
        return cli::usageError("--detrend needs an odd integer 3..999");
      stab.window = static_cast<std::size_t>(w);
    } else if (!a.empty() && a[0] == '-') {
      return cli::usageError("unknown option '" + a + "'");
    } else {
      files.push_back(a);
    }
  }
  if (!seq.empty()) {
    if (!files.empty()) return cli::usageError("--seq takes no image files ('" + files[0] + "')");
    return compareSequence(seq, refSeq, frames, stab, how, asJson);
  }
  if (!refSeq.empty()) return cli::usageError("--reference-seq needs --seq");
  if (frames > 0) return cli::usageError("--frames needs --seq");
  if (files.size() != 2) return cli::usageError("expected two images A B (got " + std::to_string(files.size()) + ")");
  return compareImages(files[0], files[1], how, tolerance, asJson);
}
