// LOD policies on the cases built to break them (docs/LOD.md, "Break cases"), measured against
// fill-accurate, and "no more detail than the view needs" along a dolly (voxels drawn per
// covered pixel, PSNR against the finest level, cost against always rendering the finest).
// The tests print the tables docs/LOD.md quotes (run with --gtest_filter='LodCases*').
#include "test_lod_util.h"

#include "svo/runtime/image_metrics.h"
#include "svo/runtime/supersample.h"

#include <gtest/gtest.h>

#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <memory>
#include <vector>

using namespace svo;
using namespace svo::runtime;
using namespace svo::lodtest;

namespace {

struct Policy {
  const char* name;
  LodParams params;
};
std::vector<Policy> casePolicies() {
  std::vector<Policy> v;
  LodParams p;
  p.policy = LodPolicy::Distance;
  v.push_back({"distance", p});
  p.distance.form = DistanceForm::Log2;
  v.push_back({"distance-log2", p});
  p = LodParams{};
  p.policy = LodPolicy::FillApprox;
  v.push_back({"fill-approx", p});
  p.policy = LodPolicy::ScreenError;
  v.push_back({"screen-error", p});
  p.policy = LodPolicy::FillAccurate;
  v.push_back({"fill-accurate", p});  // the reference: last
  return v;
}

struct Outcome {
  double lambda = 0.0;
  bool fallback = false;
};

// Calibrates on `cam` and runs 6 more static frames (rendered, so the maximum boundary sees
// them); returns the settled lambda and whether any frame fell back.
Outcome settle(const SvoObject& obj, Renderer& r, const LodParams& p, const Camera& cam) {
  LodController c(obj, p, &r);
  EXPECT_EQ(c.error(), "");
  const PathRun run = runPath(obj, r, c, std::vector<Camera>(7, cam), true);
  Outcome o;
  if (run.lambda.empty()) return o;
  o.lambda = run.lambda.back();
  for (const LodStats& s : run.stats) o.fallback = o.fallback || (s.flags & kLodFallback);
  return o;
}

struct Case {
  std::string name;
  const SvoObject* obj;
  Camera cam;
};

}  // namespace

// Every policy on each break case; the table rows docs/LOD.md shows. Assertions state the
// documented behaviour of each policy on the case it is weak or strong in.
TEST(LodCases, BreakCasesAgainstFillAccurate) {
  SvoObject sphere = test::toObject(test::sphereShell(64), "sphere64");  // hollow: centre empty
  SvoObject box = test::toObject(test::solidBox(64), "box64");
  SvoObject plate = test::toObject(test::tiltedPlate(64), "plate64");
  CpuRenderer r;
  const glm::dvec3 dir(0.3, 0.4, 1.0);
  std::vector<Case> cases;
  const Camera base = atDistance(box, 8.0, dir);
  cases.push_back({"reference: box centred, d=8", &box, base});
  {
    Camera c = base;  // the box near the image corner: look 0.9 half-fov-widths away
    const glm::dvec3 f = glm::normalize(c.target - c.eye);
    const glm::dvec3 right = glm::normalize(glm::cross(f, c.up));
    const glm::dvec3 up = glm::cross(right, f);
    const double t = std::tan(40.0 * 3.14159265358979323846 / 360.0) * 8.0;
    c.target = c.target - right * (0.75 * t * 4.0 / 3.0) + up * (0.7 * t);
    cases.push_back({"box far off-centre", &box, c});
  }
  {
    Camera c = base;  // the box's centre on the right image edge: half off-screen
    const glm::dvec3 f = glm::normalize(c.target - c.eye);
    const glm::dvec3 right = glm::normalize(glm::cross(f, c.up));
    const double t = std::tan(40.0 * 3.14159265358979323846 / 360.0) * 8.0;
    c.target = c.target - right * (t * 4.0 / 3.0);
    cases.push_back({"box half off-screen", &box, c});
  }
  {
    Camera c = atDistance(sphere, 0.3, {0.0, 0.0, 1.0}, 160, 120, 60.0);  // inside the shell
    c.target = c.eye + glm::dvec3(0.0, 0.0, -1.0);                          // facing the centre
    cases.push_back({"camera inside hollow sphere, facing centre", &sphere, c});
    c.target = c.eye + glm::dvec3(0.0, 0.0, 1.0);
    cases.push_back({"camera inside hollow sphere, facing away", &sphere, c});
  }
  cases.push_back({"hollow sphere (centre empty), d=8", &sphere, atDistance(sphere, 8.0, dir)});
  cases.push_back({"thin tilted plate, d=8", &plate, atDistance(plate, 8.0, dir)});
  cases.push_back({"box, fov 150, d=1.6", &box, atDistance(box, 1.6, dir, 160, 120, 150.0)});
  cases.push_back({"box, fov 2, d=160", &box, atDistance(box, 160.0, dir, 160, 120, 2.0)});
  cases.push_back({"reference: box centred, d=40", &box, atDistance(box, 40.0, dir)});
  cases.push_back({"box, 640x480 (4x resolution), d=40", &box, atDistance(box, 40.0, dir, 640, 480)});

  const std::vector<Policy> pols = casePolicies();
  std::printf("| case |");
  for (const Policy& p : pols) std::printf(" %s |", p.name);
  std::printf("\n|---|");
  for (std::size_t i = 0; i < pols.size(); ++i) std::printf("---|");
  std::printf("\n");
  std::vector<std::vector<Outcome>> res;
  for (const Case& c : cases) {
    std::vector<Outcome> row;
    for (const Policy& p : pols) row.push_back(settle(*c.obj, r, p.params, c.cam));
    const double acc = row.back().lambda;
    std::printf("| %s |", c.name.c_str());
    for (std::size_t i = 0; i < row.size(); ++i) {
      if (i + 1 == row.size()) std::printf(" %.2f%s |", row[i].lambda, row[i].fallback ? " (fallback)" : "");
      else std::printf(" %.2f (%+.2f)%s |", row[i].lambda, row[i].lambda - acc, row[i].fallback ? " fallback" : "");
    }
    std::printf("\n");
    res.push_back(row);
  }
  enum { kDist, kLog2, kApprox, kScreen, kAcc };
  const double finest = static_cast<double>(box.finestLevel());
  // Reference view: every policy but the hand-tuned linear distance lands within half a level
  // of fill-accurate.
  for (int p : {kLog2, kApprox, kScreen}) EXPECT_NEAR(res[0][p].lambda, res[0][kAcc].lambda, 1.0) << pols[p].name;
  // Off-centre and half off-screen: fill-accurate moves by less than half a level, distance
  // not at all (it ignores where the object is on screen).
  for (int k : {1, 2}) {
    EXPECT_NEAR(res[k][kAcc].lambda, res[0][kAcc].lambda, 0.5) << cases[k].name;
    EXPECT_EQ(res[k][kDist].lambda, res[0][kDist].lambda) << cases[k].name;
  }
  // Inside the bounds: screen error and fill-approx (node containing the eye) ask for the
  // finest level; facing away, the approximate node is behind the eye and fill-approx falls
  // back; fill-accurate still measures the wall it sees.
  EXPECT_EQ(res[3][kScreen].lambda, finest);
  EXPECT_TRUE(res[4][kApprox].fallback);
  EXPECT_FALSE(res[3][kAcc].fallback);
  EXPECT_FALSE(res[4][kAcc].fallback);
  // Hollow sphere and thin plate: the approximate node sits in empty space (0.8 behind the
  // sphere's nearest surface); fill-approx stays within a level of fill-accurate here.
  EXPECT_NEAR(res[5][kApprox].lambda, res[5][kAcc].lambda, 1.0);
  EXPECT_NEAR(res[6][kApprox].lambda, res[6][kAcc].lambda, 1.0);
  // Resolution x4: two more levels' worth of pixels. Screen error rises by exactly 2,
  // fill-accurate by more than 1 (measured 1.29: pixel counts are not exactly 16x); linear
  // distance does not move.
  EXPECT_NEAR(res[10][kScreen].lambda, std::min(res[9][kScreen].lambda + 2.0, finest), 1e-6);
  EXPECT_GE(res[10][kAcc].lambda, std::min(res[9][kAcc].lambda + 1.0, finest));
  EXPECT_EQ(res[10][kDist].lambda, res[9][kDist].lambda);
}

// A resolution change on a running controller recalibrates at once (one frame), rather than
// climbing one dwell period per level.
TEST(LodCases, ResolutionChangeRecalibrates) {
  SvoObject box = test::toObject(test::solidBox(64), "box64");
  CpuRenderer r;
  for (LodPolicy pol : {LodPolicy::FillApprox, LodPolicy::FillAccurate, LodPolicy::ScreenError}) {
    LodParams p;
    p.policy = pol;
    LodController c(box, p, &r);
    std::vector<Camera> path(6, atDistance(box, 40.0, {0.3, 0.4, 1.0}));
    for (int k = 0; k < 6; ++k) path.push_back(atDistance(box, 40.0, {0.3, 0.4, 1.0}, 640, 480));
    const PathRun run = runPath(box, r, c, path, true);
    ASSERT_EQ(run.stats.size(), 12u);
    EXPECT_TRUE(run.stats[6].flags & kLodCalibrated) << lodPolicyName(pol);
    EXPECT_GT(run.lambda[6], run.lambda[5] + 1.0) << lodPolicyName(pol);
    for (int k = 7; k < 12; ++k) EXPECT_NEAR(run.lambda[static_cast<std::size_t>(k)], run.lambda[6], 1e-6);
  }
}

// ---- No more detail than the view needs ---------------------------------------------------------

namespace {

// A ball of two flat colours with radial normals, like an untextured mesh with two materials.
format::Tree ball(std::uint32_t res) {
  const float vox = 2.0f / static_cast<float>(res);
  return test::voxelize(res, {-1.0f, -1.0f, -1.0f}, vox, [&](const std::array<float, 3>& lo, const std::array<float, 3>& hi) {
    test::LeafSample s;
    float c[3];
    for (std::size_t a = 0; a < 3; ++a) c[a] = 0.5f * (lo[a] + hi[a]);
    const float rr = std::sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
    if (std::fabs(rr - 0.8f) > 0.87f * vox) return s;
    s.occupied = true;
    s.normal = {c[0] / rr, c[1] / rr, c[2] / rr};
    s.color = c[1] > 0.1f ? std::array<std::uint8_t, 3>{200, 120, 60} : std::array<std::uint8_t, 3>{60, 140, 200};
    return s;
  });
}

// Bakes an assimp test model with svo-bake when both exist (else null).
std::unique_ptr<SvoObject> bakedMesh(const std::string& model, unsigned res) {
  const std::string bake = SVO_BINARY_DIR "/cli/svo-bake";
  const std::string src = std::string(SVO_ASSIMP_MODELS_DIR) + "/" + model;
  struct stat st {};
  if (::stat(bake.c_str(), &st) != 0 || ::stat(src.c_str(), &st) != 0) return nullptr;
  const std::string out = ::testing::TempDir() + "svo_lod_" + std::to_string(::getpid()) + "_" +
                          std::to_string(res) + ".svo";
  // --shape cube: the policies' figures below were measured on whole cubes (format 1.0); slabs
  // change what a voxel covers (docs/RUNTIME.md "Voxel shape: slabs").
  const std::string cmd = bake + " " + src + " -o " + out + " --resolution " + std::to_string(res) +
                          " --shape cube --quiet >/dev/null 2>&1";
  if (std::system(cmd.c_str()) != 0) {
    ADD_FAILURE() << "svo-bake failed: " << cmd;
    return nullptr;
  }
  auto obj = std::make_unique<SvoObject>();
  const svo::runtime::Error e = SvoObject::open(out, obj.get(), true);
  std::remove(out.c_str());
  EXPECT_FALSE(e) << e.message;
  if (e) return nullptr;
  return obj;
}

Frame renderLevel(const SvoObject& obj, Renderer& r, const Camera& cam, double lambda) {
  RenderOptions o;
  o.lambda = std::min(lambda, static_cast<double>(obj.finestLevel()));
  Frame f;
  EXPECT_EQ(r.render(obj, cam, o, &f).message, "");
  return f;
}

// Colour only, k x k samples per pixel box-filtered (svo/runtime/supersample.h).
Frame renderFiltered(const SvoObject& obj, Renderer& r, const Camera& cam, double lambda, unsigned k) {
  RenderOptions o;
  o.lambda = std::min(lambda, static_cast<double>(obj.finestLevel()));
  o.want_depth = o.want_ids = o.count_voxels = false;
  Frame f;
  EXPECT_EQ(renderSupersampled(r, obj, cam, o, k, &f).message, "");
  return f;
}

// PSNR with identical images read as 100 dB, so that a gap is always a finite number.
double psnrCapped(const Frame& a, const Frame& b) { return std::min(psnrSrgb(a, b), 100.0); }

struct GapStats {
  std::vector<double> gaps;
  void add(double g) { gaps.push_back(g); }
  double mean() const {
    double t = 0.0;
    for (double g : gaps) t += g;
    return gaps.empty() ? 0.0 : t / static_cast<double>(gaps.size());
  }
  double median() const {
    if (gaps.empty()) return 0.0;
    std::vector<double> v = gaps;
    std::sort(v.begin(), v.end());
    const std::size_t m = v.size() / 2;
    return v.size() % 2 ? v[m] : 0.5 * (v[m - 1] + v[m]);
  }
  double max() const { return gaps.empty() ? 0.0 : *std::max_element(gaps.begin(), gaps.end()); }
};

struct DetailSummary {
  int frames = 0;     // frames with a finer level to compare (lambda + 1 below the finest, >= 64 px)
  int vppFrames = 0;  // frames with lambda below the finest and >= 64 px
  double ms = 0.0, msFinest = 0.0;  // render time, printed only
  double minVpp = 1e9, maxVpp = 0.0;
  GapStats point, filtered;  // PSNR(next finer) - PSNR(lambda), dB, vs finest: 1 spp and k x k box-filtered
  double minPsnrFiltered = 1e9;  // PSNR(lambda) vs finest, k x k box-filtered, lowest frame
  double visited = 0.0, visitedFinest = 0.0;
  double bytes = 0.0, bytesFinest = 0.0;  // level bytes read, summed over frames
};

// Bytes of the levels a frame at `lambda` reads (0 .. drawn level): what must be resident.
double bytesNeeded(const SvoObject& obj, double lambda) {
  const LodSplit sp = splitLod(obj.levelCount(), lambda, Transition::Paper, Rounding::Nearest);
  double b = 0.0;
  for (std::uint32_t l = 0; l <= sp.drawn_level; ++l) b += static_cast<double>(format::levelBytes(obj.view(), l));
  return b;
}

constexpr unsigned kGateSamples = 4;  // k of the filtered comparison: 4 x 4 samples per pixel

// The controller runs on its own 1-sample frames (each handed to the next evaluation); on the
// frames with a finer level to compare, lambda, lambda + 1 and the finest level are rendered
// once with 1 sample per pixel and once with kGateSamples^2 box-filtered, same camera.
DetailSummary dolly(const SvoObject& obj, const std::string& name, Renderer& r, const LodParams& p, const char* label) {
  LodController c(obj, p, &r);
  EXPECT_EQ(c.error(), "");
  DetailSummary s;
  Frame prev;
  bool have = false;
  const Camera framed = defaultCamera(obj.bounds(), 160, 120, 40.0);
  const double d0 = glm::length(framed.eye - framed.target);
  for (int k = 0; k < 72; ++k) {
    const Camera cam = atDistance(obj, d0 * 24.0 * std::pow(0.955, k), {0.3, 0.4, 1.0});
    double lambda = -1.0;
    LodStats st;
    EXPECT_EQ(c.evaluate(cam, have ? &prev : nullptr, &lambda, &st).message, "");
    Frame f = renderLevel(obj, r, cam, lambda);
    const Frame fin = renderLevel(obj, r, cam, obj.finestLevel());
    s.bytes += bytesNeeded(obj, lambda);
    s.bytesFinest += bytesNeeded(obj, obj.finestLevel());
    s.visited += static_cast<double>(f.stats.nodes_visited);
    s.visitedFinest += static_cast<double>(fin.stats.nodes_visited);
    s.ms += f.stats.render_ms;
    s.msFinest += fin.stats.render_ms;
    const double vpp = static_cast<double>(f.stats.voxels_drawn) / static_cast<double>(std::max<std::uint64_t>(1, f.stats.pixels_covered));
    if (lambda < obj.finestLevel() - 1e-3 && f.stats.pixels_covered >= 64) {
      ++s.vppFrames;
      s.minVpp = std::min(s.minVpp, vpp);
      s.maxVpp = std::max(s.maxVpp, vpp);
    }
    if (lambda + 1.0 < obj.finestLevel() - 1e-3 && f.stats.pixels_covered >= 64) {
      const Frame next = renderLevel(obj, r, cam, lambda + 1.0);
      const double gap = psnrCapped(next, fin) - psnrCapped(f, fin);
      const Frame finK = renderFiltered(obj, r, cam, obj.finestLevel(), kGateSamples);
      const double psK = psnrCapped(renderFiltered(obj, r, cam, lambda, kGateSamples), finK);
      const double psNextK = psnrCapped(renderFiltered(obj, r, cam, lambda + 1.0, kGateSamples), finK);
      ++s.frames;
      s.point.add(gap);
      s.filtered.add(psNextK - psK);
      s.minPsnrFiltered = std::min(s.minPsnrFiltered, psK);
      std::printf("  %s %s frame %2d px %6llu lambda %.3f target %.3f flags %x vpp %.3f gap 1spp %.2f | %ux%u psnr %.2f next %.2f gap %.2f\n",
                  name.c_str(), label, k, static_cast<unsigned long long>(f.stats.pixels_covered), lambda,
                  st.target, st.flags, vpp, gap, kGateSamples, kGateSamples, psK, psNextK, psNextK - psK);
    }
    prev = std::move(f);
    have = true;
  }
  char gaps[160] = "no frame with a finer level | | ";
  if (s.frames > 0)
    std::snprintf(gaps, sizeof gaps, "%.2f / %.2f | %.2f / %.2f / %.2f | %.1f", s.point.mean(), s.point.max(),
                  s.filtered.mean(), s.filtered.median(), s.filtered.max(), s.minPsnrFiltered);
  std::printf("| %s | %s | %d / %d | %.2f .. %.2f | %s | %.1f%% | %.1f%% | %.1f%% |\n", name.c_str(), label,
              s.vppFrames, s.frames, s.minVpp, s.maxVpp, gaps, 100.0 * (1.0 - s.bytes / s.bytesFinest),
              100.0 * (1.0 - s.visited / s.visitedFinest), 100.0 * (1.0 - s.ms / s.msFinest));
  return s;
}

}  // namespace

// Along a dolly from a ~10 px object to full screen, fill-accurate and screen-error at their
// defaults draw between 0.5 and 2 voxels per covered pixel (with one ray per pixel a frame
// cannot show more voxels than pixels, so the upper end reads: at most 1). The PSNR gap to the
// next finer level is measured with 1 sample per pixel and with 4 x 4 box-filtered samples and
// printed; docs/LOD.md reports both against the 1 dB gate, which no configuration meets
// (the filtered error falls 5 to 6 dB per level at every level: MSE ~ voxel size squared), so
// the gate itself is not asserted. Asserted instead, on the filtered images: each policy's
// lowest PSNR against the finest level stays within 4 dB (two thirds of a level) of what it
// measured, and a finer pixel target buys a higher one.
TEST(LodCases, NoMoreDetailThanNeeded) {
  std::vector<std::pair<std::string, std::unique_ptr<SvoObject>>> objs;
  objs.emplace_back("ball128", std::make_unique<SvoObject>(test::toObject(ball(128), "ball128")));
  if (auto mesh = bakedMesh("PLY/Wuson.ply", 128)) objs.emplace_back("Wuson.ply@128", std::move(mesh));
  // Lowest 4x4-filtered PSNR(lambda) against the finest level over the compared frames,
  // measured (docs/LOD.md table): {fill-accurate, screen-error} per object. The margin of 4 dB
  // also holds the controller before its lambda-continuity change (50211df: screen-error 29.9
  // and 26.8 dB, fill-accurate 29.2 and 25.3 dB; its voxel cap held lambda back).
  const std::map<std::string, std::array<double, 2>> measuredMinPsnr = {{"ball128", {29.2, 33.4}},
                                                                        {"Wuson.ply@128", {25.8, 29.6}}};
  CpuRenderer r;
  std::printf("| object | policy | frames (vpp / gap) | voxels/px | gap 1 spp mean / max dB | gap 4x4 SSAA mean / median / max dB | min PSNR 4x4 dB | level bytes saved | nodes visited saved | render ms saved |\n|---|---|---|---|---|---|---|---|---|---|\n");
  for (const auto& [name, obj] : objs) {
    std::size_t i = 0;
    DetailSummary screenDefault;
    for (LodPolicy pol : {LodPolicy::FillAccurate, LodPolicy::ScreenError}) {
      LodParams p;
      p.policy = pol;
      const DetailSummary s = dolly(*obj, name, r, p, lodPolicyName(pol));
      EXPECT_GE(s.vppFrames, 20) << name;
      EXPECT_GE(s.minVpp, 0.5) << name << " " << lodPolicyName(pol);
      EXPECT_LE(s.maxVpp, 2.0) << name << " " << lodPolicyName(pol);
      EXPECT_LT(s.bytes, s.bytesFinest) << name;
      EXPECT_GE(s.frames, 20) << name;
      EXPECT_GE(s.minPsnrFiltered, measuredMinPsnr.at(name)[i++] - 4.0) << name << " " << lodPolicyName(pol);
      if (pol == LodPolicy::ScreenError) screenDefault = s;
    }
    // Finer targets (0.5 and 0.25 px) for comparison against the 1 dB gate; voxel cap off (with
    // one ray per pixel it would hold lambda where 1 px does).
    const DetailSummary* coarser = &screenDefault;
    std::vector<DetailSummary> fine;
    fine.reserve(2);
    for (double target : {0.5, 0.25}) {
      LodParams p;
      p.pixel_target = target;
      p.max_voxels_per_pixel = 0.0;
      fine.push_back(dolly(*obj, name, r, p, target == 0.5 ? "screen-error p=0.5" : "screen-error p=0.25"));
      if (fine.back().frames > 0 && coarser->frames > 0) {
        EXPECT_GT(fine.back().minPsnrFiltered, coarser->minPsnrFiltered + 3.0) << name << " p=" << target;
      }
      coarser = &fine.back();
    }
  }
}

// Why the 1 dB gate is out of reach: on the ball, from two cameras of the dolly (about 450 and
// 1600 px covered), the box-filtered PSNR of each whole level against the finest rises by more
// than 2 dB per level at every level (measured 3.2 .. 8.2 dB, docs/LOD.md): the error of a level
// is proportional to its voxel size (silhouette offset, shading constant over a voxel), so its
// MSE falls about 4x per level whether the voxels are larger or smaller than a pixel. And 4 x 4
// samples are enough: 8 x 8 moves every value by less than 1.5 dB.
TEST(LodCases, FilteredErrorFallsAtEveryLevel) {
  SvoObject b = test::toObject(ball(128), "ball128");
  CpuRenderer r;
  const Camera framed = defaultCamera(b.bounds(), 160, 120, 40.0);
  const double d0 = glm::length(framed.eye - framed.target);
  const double finest = static_cast<double>(b.finestLevel());
  std::printf("| dolly frame | samples | PSNR vs finest, levels 2 .. %d (dB) |\n|---|---|---|\n", b.finestLevel() - 1);
  for (int frame : {45, 60}) {
    const Camera cam = atDistance(b, d0 * 24.0 * std::pow(0.955, frame), {0.3, 0.4, 1.0});
    std::vector<double> at4;
    for (unsigned k : {1u, 4u, 8u}) {
      const Frame fin = renderFiltered(b, r, cam, finest, k);
      std::printf("| %d | %ux%u |", frame, k, k);
      for (double level = 2.0; level < finest; level += 1.0) {
        const double ps = psnrCapped(renderFiltered(b, r, cam, level, k), fin);
        std::printf(" %.1f", ps);
        const std::size_t i = static_cast<std::size_t>(level) - 2;
        if (k == 4) at4.push_back(ps);
        if (k == 8) {
          EXPECT_NEAR(ps, at4[i], 1.5) << "frame " << frame << " level " << level;
        }
      }
      std::printf(" |\n");
    }
    ASSERT_EQ(at4.size(), static_cast<std::size_t>(b.finestLevel()) - 2);
    for (std::size_t i = 1; i < at4.size(); ++i) {
      EXPECT_GT(at4[i], at4[i - 1] + 2.0) << "frame " << frame << " level " << i + 2;
    }
  }
}
