// The streaming loader thread under ThreadSanitizer (issue 19): a StreamedObject reads levels on
// its own thread (streaming.h) while the application's thread renders, installs finished
// levels, evicts over a shrinking budget and asks for more; the loader meanwhile calls
// format::View::levelRange / checkLevel on the same view. These are the interleavings the
// streaming tests of tests/runtime exercise with parallel renders, which TSan cannot follow
// through uninstrumented TBB; here the renders are single-threaded (max_threads = 1, see
// test_concurrent_render.cpp) so that every access of the two threads is visible to it. Small:
// a 64^3 shell, 64x48 images, reads delayed by 2 ms.
#include "shapes.h"
#include "svo/format/format.h"
#include "svo/runtime/camera.h"
#include "svo/runtime/cpu_renderer.h"
#include "svo/runtime/streaming.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <memory>
#include <string>
#include <thread>
#include <vector>

using namespace svo;
using namespace svo::runtime;

namespace {

class DelayedReader final : public RangeReader {
 public:
  explicit DelayedReader(std::vector<std::uint8_t> bytes) : bytes_(std::move(bytes)) {}
  const std::string& name() const override { return name_; }
  std::uint64_t size() const override { return bytes_.size(); }
  format::Error read(std::uint64_t offset, std::uint64_t size, std::uint8_t* out) override {
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
    if (offset > bytes_.size() || size > bytes_.size() - offset)
      return format::Error{format::Status::Truncated, "short read"};
    std::memcpy(out, bytes_.data() + offset, static_cast<std::size_t>(size));
    return {};
  }

 private:
  std::vector<std::uint8_t> bytes_;
  std::string name_ = "shell64.svo";
};

Frame render(const SvoObject& obj, const Camera& cam, double lambda) {
  CpuRenderer r;
  RenderOptions o;
  o.lambda = lambda;
  o.max_threads = 1;
  o.want_ids = true;
  Frame f;
  EXPECT_EQ(r.render(obj, cam, o, &f).message, "");
  return f;
}

}  // namespace

// Render, update and evict on this thread while the loader reads: every frame draws resident
// levels only, the budget holds after each update, and once everything is back the picture is
// the whole file's.
TEST(ConcurrentStreaming, LoaderThreadAgainstRenderInstallAndEvict) {
  const format::Tree tree = test::sphereShell(64);
  std::vector<std::uint8_t> bytes;
  ASSERT_FALSE(format::serialize(tree, &bytes));
  const SvoObject whole = test::toObject(tree, "shell64");
  StreamingOptions so;
  so.initial_bytes = 1;  // level 0 only at open: every other level comes from the loader thread
  std::unique_ptr<StreamedObject> s;
  ASSERT_FALSE(StreamedObject::open(std::make_unique<DelayedReader>(bytes), so, &s));
  const double finest = s->object().fileFinestLevel();
  const Camera cam = defaultCamera(whole.bounds(), 64, 48, 40.0);
  std::uint64_t smallBudget = s->stats().head_bytes;
  for (std::uint32_t l = 0; l < s->object().fileFinestLevel(); ++l) smallBudget += s->levelBytes(l);

  std::uint32_t frames = 0, evicted = 0;
  for (int round = 0; round < 3; ++round) {
    // Rounds 0 and 2 load up to the finest level; round 1 shrinks the budget to the levels below
    // the finest, so that the finest is evicted, and draws at finest - 2 (which uses levels up
    // to finest - 1; a drawn level is never evicted).
    s->setBudget(round == 1 ? smallBudget : so.budget_bytes);
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
    while (std::chrono::steady_clock::now() < deadline) {
      const double want = round == 1 ? finest - 2.0 : finest;
      const double drawn = std::min(want, static_cast<double>(s->object().finestLevel()));
      const Frame f = render(s->object(), cam, drawn);
      std::uint32_t drawnFinest = 0;
      for (std::uint32_t id : f.ids) {
        if (id != 0) drawnFinest = std::max(drawnFinest, s->object().nodeIds().level(id));
      }
      ASSERT_LE(drawnFinest, s->object().finestLevel()) << "frame " << frames << " drew a level not resident";
      s->update(want, drawn);
      ASSERT_LE(s->residentBytes(), s->budget()) << "frame " << frames;
      ++frames;
      const bool done = round == 1 ? s->object().levelCount() + 1 == s->object().fileLevelCount()
                                   : s->object().levelCount() == s->object().fileLevelCount();
      if (done && !s->loading()) break;
    }
    if (round == 1) evicted = s->stats().evictions;
  }
  s->waitLoader();
  std::printf("%u frames, %u loads, %u evictions\n", frames, s->stats().loads, s->stats().evictions);
  EXPECT_FALSE(s->error()) << s->error().message;
  EXPECT_GT(evicted, 0u);
  ASSERT_EQ(s->object().levelCount(), s->object().fileLevelCount());
  const Frame a = render(s->object(), cam, finest), b = render(whole, cam, finest);
  EXPECT_EQ(a.color, b.color);
  EXPECT_EQ(a.ids, b.ids);
  EXPECT_GT(frames, 3u);
}
