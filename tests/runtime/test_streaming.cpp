// Coarse-first streaming (streaming.h, docs/RUNTIME.md "Streaming"): a streamed object draws
// exactly what the whole file draws at the same lambda; a dolly through a reader that delays
// every range read stays continuous while levels arrive (image continuity ratio C against the
// same dolly on the whole file, and a control without the slew limit that pops), never draws a
// level that is not resident and keeps the resident bytes under the budget; a file cut or
// corrupted inside a fine level opens, draws its coarse levels and names the file and the
// reason when the bad level is asked for; eviction is finest-first and never takes a drawn level.
#include "frame_checks.h"
#include "shapes.h"
#include "svo/format/format.h"
#include "svo/runtime/camera.h"
#include "svo/runtime/cpu_renderer.h"
#include "svo/runtime/image_metrics.h"
#include "svo/runtime/lod.h"
#include "svo/runtime/streaming.h"

#include <glm/geometric.hpp>
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <string>
#include <thread>
#include <vector>

using namespace svo;
using namespace svo::runtime;

namespace {

constexpr std::uint32_t kW = 128, kH = 96;

// The sphere shell at 128^3 (levels 0..7), serialized once.
const std::vector<std::uint8_t>& sphereBytes() {
  static const std::vector<std::uint8_t> b = [] {
    std::vector<std::uint8_t> out;
    EXPECT_FALSE(format::serialize(test::sphereShell(128), &out));
    return out;
  }();
  return b;
}

// A reader of an in-memory file that sleeps `delay_ms` before every read and may present only
// the first `size` bytes (a truncated file). Counts its reads.
class MemoryReader final : public RangeReader {
 public:
  MemoryReader(std::vector<std::uint8_t> bytes, std::string name, int delay_ms = 0)
      : bytes_(std::move(bytes)), name_(std::move(name)), delay_ms_(delay_ms) {}
  const std::string& name() const override { return name_; }
  std::uint64_t size() const override { return bytes_.size(); }
  format::Error read(std::uint64_t offset, std::uint64_t size, std::uint8_t* out) override {
    if (delay_ms_ > 0) std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms_));
    if (offset > bytes_.size() || size > bytes_.size() - offset)
      return format::Error{format::Status::Truncated, "short read"};
    std::memcpy(out, bytes_.data() + offset, static_cast<std::size_t>(size));
    return {};
  }

 private:
  std::vector<std::uint8_t> bytes_;
  std::string name_;
  int delay_ms_;
};

std::unique_ptr<StreamedObject> openStream(std::vector<std::uint8_t> bytes, const StreamingOptions& o, int delay_ms = 0,
                                           const std::string& name = "sphere128.svo") {
  std::unique_ptr<StreamedObject> s;
  const Error e = StreamedObject::open(std::make_unique<MemoryReader>(std::move(bytes), name, delay_ms), o, &s);
  EXPECT_FALSE(e) << e.message;
  return s;
}

// Loads every level (pump mode: update() reads the next level itself).
void loadAll(StreamedObject* s) {
  for (int i = 0; i < 32 && s->object().levelCount() < s->object().fileLevelCount(); ++i) {
    const double f = s->object().fileFinestLevel();
    s->update(f, f);
  }
}

Frame renderAt(const SvoObject& obj, const Camera& cam, double lambda) {
  CpuRenderer r;
  RenderOptions o;
  o.lambda = lambda;
  o.want_ids = true;
  Frame f;
  EXPECT_EQ(r.render(obj, cam, o, &f).message, "");
  return f;
}

Camera viewAt(const SvoObject& obj, double distance) {
  Camera c = defaultCamera(obj.bounds(), kW, kH, 40.0);
  c.eye = c.target + glm::normalize(glm::dvec3(0.3, 0.4, 1.0)) * distance;
  return c;
}

}  // namespace

// Once resident, a streamed level draws exactly what the whole file draws at the same lambda,
// and the head + levels checks accept a valid file whole.
TEST(Streaming, ResidentLevelsDrawLikeTheWholeFile) {
  const SvoObject whole = test::toObject(test::sphereShell(128), "sphere128");
  StreamingOptions o;
  o.background = false;
  o.initial_bytes = 0;  // level 0 only
  auto s = openStream(sphereBytes(), o);
  ASSERT_TRUE(s);
  EXPECT_EQ(s->object().levelCount(), 1u);
  EXPECT_EQ(s->object().fileLevelCount(), whole.levelCount());
  EXPECT_TRUE(s->object().streamed());
  EXPECT_FALSE(whole.streamed());
  loadAll(s.get());
  ASSERT_EQ(s->object().levelCount(), whole.levelCount());
  EXPECT_FALSE(s->error()) << s->error().message;
  EXPECT_EQ(s->residentBytes(), sphereBytes().size());  // every byte of the file, once
  const Camera cam = viewAt(whole, 3.0);
  for (double lambda : {0.0, 2.5, 4.0, 5.75, 7.0}) {
    const Frame a = renderAt(whole, cam, lambda), b = renderAt(s->object(), cam, lambda);
    EXPECT_EQ(a.color, b.color) << "lambda " << lambda;
    EXPECT_EQ(a.ids, b.ids) << "lambda " << lambda;
  }
  // A lambda above the resident levels is refused, not drawn.
  StreamingOptions o2 = o;
  auto coarse = openStream(sphereBytes(), o2);
  CpuRenderer r;
  RenderOptions ro;
  ro.lambda = 3.0;
  Frame f;
  EXPECT_FALSE(r.render(coarse->object(), cam, ro, &f).ok());
}

// The dolly: the camera comes from far (the LOD asks for level ~2.2) to near (level 7) while a
// reader delays every read by 40 ms; frames are paced at 10 ms; levels 0..2 are read at open and
// the budget admits levels 0..6 only. Every frame: lambda within the resident levels, every
// pixel's id of a resident level, resident bytes within the budget; lambda moves at most the
// slew limit a frame. The image continuity ratio C (largest frame-to-frame change per covered
// pixel / mean) stays within 1.5x that of the same dolly on the whole file, and the fly-through
// pop detector (image_metrics.h stabilityPops, on the excess change over the whole file's) finds
// no pop, where a control that takes each arriving level at once has pops.
TEST(Streaming, DollyStaysContinuousWhileLevelsStreamIn) {
  const SvoObject whole = test::toObject(test::sphereShell(128), "sphere128");
  constexpr int kFrames = 81;
  constexpr double kSlew = 0.1;  // levels per frame (LodParams::max_lambda_step; default 0.25)
  // Screen-error lambda ~ log2(S H / (2 d tan(20 deg) p)) with S = root cell: from ~2 to ~7.
  auto distanceAt = [](int k) { return 60.0 * std::pow(0.955, k); };

  StreamingOptions so;
  so.initial_bytes = 2048;  // levels 0..2 at open: the first frames are capped
  std::uint64_t upTo6 = 0;
  {
    auto probe = openStream(sphereBytes(), so);
    upTo6 = probe->stats().head_bytes;
    for (std::uint32_t l = 0; l <= 6; ++l) upTo6 += probe->levelBytes(l);
  }
  so.budget_bytes = upTo6;  // level 7 never fits

  struct Run {
    std::vector<Frame> frames;
    std::vector<double> lambdas;
    std::uint32_t cappedFrames = 0, maxResident = 0, loads = 0;
    std::uint64_t maxBytes = 0;
  };
  auto run = [&](bool streamed, double slew) {
    Run out;
    std::unique_ptr<StreamedObject> s;
    if (streamed) s = openStream(sphereBytes(), so, 40);
    const SvoObject& obj = streamed ? s->object() : whole;
    LodParams p;
    p.max_lambda_step = slew;
    LodController lod(obj, p);
    EXPECT_EQ(lod.error(), "");
    CpuRenderer r;
    Frame prev;
    for (int k = 0; k < kFrames; ++k) {
      const auto t0 = std::chrono::steady_clock::now();
      const Camera cam = viewAt(obj, distanceAt(k));
      double lambda = 0.0;
      LodStats st;
      EXPECT_EQ(lod.evaluate(cam, k > 0 ? &prev : nullptr, &lambda, &st).message, "");
      EXPECT_LE(lambda, static_cast<double>(obj.finestLevel())) << "frame " << k;
      if (st.flags & kLodResidentCap) ++out.cappedFrames;
      RenderOptions o;
      o.lambda = lambda;
      o.want_ids = true;
      Frame f;
      EXPECT_EQ(r.render(obj, cam, o, &f).message, "") << "frame " << k;
      EXPECT_EQ(test::checkFrame(obj, cam, o, f), "") << "frame " << k;
      std::uint32_t finestId = 0;
      for (std::uint32_t id : f.ids)
        if (id != 0) finestId = std::max(finestId, obj.nodeIds().level(id));
      EXPECT_LE(finestId, obj.finestLevel()) << "frame " << k << " drew a non-resident level";
      out.lambdas.push_back(lambda);
      prev = f;
      out.frames.push_back(std::move(f));
      if (streamed) {
        s->update(st.wanted, lambda);
        out.maxBytes = std::max(out.maxBytes, s->residentBytes());
        EXPECT_LE(s->residentBytes(), so.budget_bytes) << "frame " << k;
        out.maxResident = std::max(out.maxResident, obj.finestLevel());
      }
      std::this_thread::sleep_until(t0 + std::chrono::milliseconds(10));
    }
    if (streamed) {
      out.loads = s->stats().loads;
      EXPECT_FALSE(s->error()) << s->error().message;
    }
    return out;
  };
  const Run ref = run(false, kSlew);
  const Run st = run(true, kSlew);
  const Run pop = run(true, 0.0);
  double maxLambdaStep = 0.0;
  for (std::size_t k = 1; k < st.lambdas.size(); ++k)
    maxLambdaStep = std::max(maxLambdaStep, std::fabs(st.lambdas[k] - st.lambdas[k - 1]));
  // C over the change per covered pixel (image_metrics.h frameChange: the dolly grows the
  // sphere on screen, so the plain mean difference grows with it), and the pop detector of the
  // fly-through stability tests on the excess over the whole file's change on the same path.
  auto cOf = [&](const Run& r) {
    std::vector<double> c;
    for (std::size_t k = 1; k < r.frames.size(); ++k)
      c.push_back(frameChange(r.frames[k - 1], r.frames[k], ref.frames[k - 1], ref.frames[k]).seq);
    return continuityRatio(c);
  };
  const double cRef = cOf(ref), cSt = cOf(st), cPop = cOf(pop);
  const StabilityResult popsSt = stabilityPops(changeExcesses(st.frames, ref.frames));
  const StabilityResult popsPop = stabilityPops(changeExcesses(pop.frames, ref.frames));
  std::printf("dolly C (change per covered pixel): whole file %.2f, streamed %.2f (capped %u frames, %u loads, finest "
              "resident %u, max %llu of %llu budget bytes, %zu pops, peak score %.1f), streamed without slew %.2f "
              "(capped %u frames, %zu pops, peak score %.1f); max lambda step %.3f\n",
              cRef, cSt, st.cappedFrames, st.loads, st.maxResident, static_cast<unsigned long long>(st.maxBytes),
              static_cast<unsigned long long>(so.budget_bytes), popsSt.pops.size(), popsSt.peak_score, cPop,
              pop.cappedFrames, popsPop.pops.size(), popsPop.peak_score, maxLambdaStep);
  if (std::getenv("SVO_STREAMING_TRACE")) {
    for (std::size_t k = 0; k < st.lambdas.size(); ++k)
      std::printf("  frame %zu: whole %.3f streamed %.3f no-slew %.3f score %.1f\n", k, ref.lambdas[k], st.lambdas[k],
                  pop.lambdas[k], k > 0 ? popsSt.score[k - 1] : 0.0);
  }
  EXPECT_GT(st.cappedFrames, 0u);   // the resident cap acted ...
  EXPECT_EQ(st.loads, 4u);          // ... and levels 3..6 came in while drawing
  EXPECT_EQ(st.maxResident, 6u);    // level 7 never fit the budget
  EXPECT_LE(maxLambdaStep, kSlew + 1e-9);
  EXPECT_LE(cSt, 1.5 * cRef);
  // Measured: no pop (peak score 3.7 of the threshold 5) with the slew; 7 pops (peak 58) when
  // each arriving level is taken at once.
  EXPECT_TRUE(popsSt.pops.empty()) << "peak score " << popsSt.peak_score;
  EXPECT_FALSE(popsPop.pops.empty());
}

// Cut inside level 6 or with a flipped byte in level 5: the file opens, the coarse levels draw,
// the bad level fails with the file name and the reason, is not installed and not asked for
// again; every shorter length of the file either fails to open with a message naming it or
// opens and stops streaming at the cut with one.
TEST(Streaming, BadFineLevelIsReportedAndTheCoarseLevelsStillDraw) {
  const std::vector<std::uint8_t>& full = sphereBytes();
  StreamingOptions o;
  o.background = false;
  o.initial_bytes = 0;
  std::uint64_t off6 = 0, size6 = 0, off5 = 0, size5 = 0;
  {
    auto probe = openStream(full, o);
    probe->object().view().levelRange(6, &off6, &size6);
    probe->object().view().levelRange(5, &off5, &size5);
  }
  {
    std::vector<std::uint8_t> cut(full.begin(), full.begin() + static_cast<std::ptrdiff_t>(off6 + size6 / 2));
    auto s = openStream(cut, o, 0, "cut.svo");
    ASSERT_TRUE(s);
    loadAll(s.get());
    EXPECT_EQ(s->object().levelCount(), 6u);
    ASSERT_TRUE(s->error());
    EXPECT_EQ(s->error().code, ErrorCode::InvalidFile);
    EXPECT_NE(s->error().message.find("cut.svo: level 6: file is truncated"), std::string::npos) << s->error().message;
    const std::uint64_t read = s->stats().bytes_read;
    s->update(7.0, 5.0);
    EXPECT_EQ(s->stats().bytes_read, read);  // not asked for again
    const Frame f = renderAt(s->object(), viewAt(s->object(), 3.0), 5.0);
    EXPECT_GT(f.stats.pixels_covered, 0u);
  }
  {
    std::vector<std::uint8_t> bad = full;
    bad[static_cast<std::size_t>(off5 + size5 / 3)] ^= 0x40;
    auto s = openStream(bad, o, 0, "flipped.svo");
    ASSERT_TRUE(s);
    loadAll(s.get());
    EXPECT_EQ(s->object().levelCount(), 5u);
    ASSERT_TRUE(s->error());
    EXPECT_EQ(s->error().message.rfind("flipped.svo: level 5: ", 0), 0u) << s->error().message;
  }
  // Cut lengths in steps of 997 bytes, plus the ones around the level boundaries.
  std::vector<std::uint64_t> lengths;
  for (std::uint64_t n = 0; n < full.size(); n += 997) lengths.push_back(n);
  for (std::uint64_t d : {off5, off6, off6 + size6}) {
    for (std::uint64_t n = d > 2 ? d - 2 : 0; n <= d + 2 && n < full.size(); ++n) lengths.push_back(n);
  }
  for (std::uint64_t n : lengths) {
    std::vector<std::uint8_t> cut(full.begin(), full.begin() + static_cast<std::ptrdiff_t>(n));
    std::unique_ptr<StreamedObject> s;
    const Error e = StreamedObject::open(std::make_unique<MemoryReader>(cut, "c.svo"), o, &s);
    if (e) {
      EXPECT_EQ(e.message.rfind("c.svo: ", 0), 0u) << n << ": " << e.message;
      EXPECT_FALSE(s);
      continue;
    }
    loadAll(s.get());
    ASSERT_TRUE(s->error()) << n;
    if (s->object().levelCount() == s->object().fileLevelCount())  // cut in the metadata only
      EXPECT_EQ(s->error().message.rfind("c.svo: file is truncated", 0), 0u) << n << ": " << s->error().message;
    else
      EXPECT_EQ(s->error().message.rfind("c.svo: level ", 0), 0u) << n << ": " << s->error().message;
    const double top = s->object().finestLevel();
    const Frame f = renderAt(s->object(), viewAt(s->object(), 3.0), top);
    EXPECT_EQ(f.stats.drawn_level, s->object().finestLevel());
  }
  // Trailing bytes are refused at open, as SvoObject::open refuses them.
  std::vector<std::uint8_t> longer = full;
  longer.resize(longer.size() + 32, 0);
  std::unique_ptr<StreamedObject> s;
  const Error e = StreamedObject::open(std::make_unique<MemoryReader>(longer, "long.svo"), o, &s);
  EXPECT_EQ(e.code, ErrorCode::InvalidFile) << e.message;
}

// Eviction: finest-first while over the budget, never a level the drawn lambda uses, and a
// level that no longer fits is not requested.
TEST(Streaming, EvictsFinestFirstButNeverADrawnLevel) {
  StreamingOptions o;
  o.background = false;
  auto s = openStream(sphereBytes(), o);
  loadAll(s.get());
  ASSERT_EQ(s->object().levelCount(), 8u);
  // Drawn at 2.5: levels 0..3 are in use; a budget of the head alone evicts 7, 6, 5, 4.
  s->setBudget(s->stats().head_bytes);
  EXPECT_TRUE(s->update(2.5, 2.5));
  EXPECT_EQ(s->object().levelCount(), 4u);
  EXPECT_EQ(s->stats().evictions, 4u);
  EXPECT_GT(s->residentBytes(), s->budget());  // over budget, but what is drawn stays
  // Drawn at the finest resident level: nothing more goes, nothing is requested.
  EXPECT_FALSE(s->update(7.0, 3.0));
  EXPECT_EQ(s->object().levelCount(), 4u);
  // A budget that admits level 4 again brings it back when wanted.
  s->setBudget(s->residentBytes() + s->levelBytes(4));
  EXPECT_TRUE(s->update(4.0, 3.0));
  EXPECT_EQ(s->object().levelCount(), 5u);
  EXPECT_FALSE(s->update(7.0, 4.0));  // level 5 does not fit
  EXPECT_LE(s->residentBytes(), s->budget());
  // open() refuses a budget without room for the head and level 0.
  StreamingOptions tiny = o;
  tiny.budget_bytes = 64;
  std::unique_ptr<StreamedObject> t;
  const Error e = StreamedObject::open(std::make_unique<MemoryReader>(sphereBytes(), "t.svo"), tiny, &t);
  EXPECT_EQ(e.code, ErrorCode::InvalidArgument);
  EXPECT_NE(e.message.find("t.svo: resident budget"), std::string::npos) << e.message;
}

// The filter's ceiling: a target above it is held at it (reached, no backlash short of it),
// and a rising ceiling is followed within the slew limit.
TEST(Streaming, FilterCeilingIsReachedAndFollowedWithinTheSlew) {
  LodFilterParams p;
  p.min_frames_per_level = 0;
  LodFilter f(7, p);
  LodFilterInput in;
  in.ceiling = 2.0;
  EXPECT_DOUBLE_EQ(f.step(5.0, in), 2.0);
  EXPECT_DOUBLE_EQ(f.step(5.0, in), 2.0);
  in.ceiling = 5.0;
  double prev = 2.0;
  for (int k = 0; k < 20; ++k) {
    const double l = f.step(5.0, in);
    EXPECT_LE(l - prev, p.max_lambda_step + 1e-12);
    EXPECT_LE(l, 5.0);
    prev = l;
  }
  EXPECT_DOUBLE_EQ(prev, 5.0);
}

// The pread reader: a file on disk streams like the memory reader; a missing file is an
// IoError naming it.
TEST(Streaming, FileReader) {
  const std::string path = ::testing::TempDir() + "/streaming_sphere.svo";
  ASSERT_FALSE(format::writeFileAtomic(path, sphereBytes().data(), sphereBytes().size()));
  StreamingOptions o;
  o.background = false;
  std::unique_ptr<StreamedObject> s;
  ASSERT_FALSE(StreamedObject::openFile(path, o, &s));
  loadAll(s.get());
  EXPECT_EQ(s->object().levelCount(), 8u);
  EXPECT_FALSE(s->error());
  EXPECT_EQ(s->object().name(), path);
  std::remove(path.c_str());
  std::unique_ptr<StreamedObject> m;
  const Error e = StreamedObject::openFile(path, o, &m);
  EXPECT_EQ(e.code, ErrorCode::IoError);
  EXPECT_EQ(e.message.rfind(path + ": cannot open", 0), 0u) << e.message;
}
