// Opening and rendering one .svo file from many threads at once: every thread maps and fully
// validates the same file, renders it, and gets the image a single thread gets; and many threads
// render one shared SvoObject (each with its own renderer, and through one shared renderer) with
// different cameras and LODs. These are the tests scripts/tsan runs under ThreadSanitizer
// (ctest label "concurrency"), so they stay small: a 64^3 shell and 96x72 images.
#include "shapes.h"
#include "svo/runtime/cpu_renderer.h"

#include <glm/vec3.hpp>
#include <gtest/gtest.h>

#include <string>
#include <thread>
#include <vector>
#include <unistd.h>

using namespace svo;
using namespace svo::runtime;

namespace {

constexpr std::size_t kThreads = 8;

// Debian's libtbb is not built with ThreadSanitizer, so TSan cannot see its task hand-offs: with
// the scheduler in play it reports the parallel_for body's pixel writes against the caller's reads
// after parallel_for has returned (TBB's join is invisible), and TBB's own recycled task objects.
// Under TSan these tests therefore render with max_threads = 1 (CpuRenderer then calls no TBB),
// which keeps what they test -- many user threads sharing one mapping, object and renderer --
// fully visible to TSan. The TBB-parallel path is checked by the determinism tests (1, 2 and all
// threads give identical images) in the normal and ASan builds.
#if defined(__SANITIZE_THREAD__)
constexpr bool kUnderTsan = true;
#else
constexpr bool kUnderTsan = false;
#endif
unsigned schedulerThreads(unsigned n) { return kUnderTsan ? 1u : n; }

std::string tempPath(const std::string& name) {
  return ::testing::TempDir() + "svo_conc_" + std::to_string(::getpid()) + "_" + name;
}

// One camera and LOD per thread index: a different view and lambda for each.
void viewFor(const SvoObject& obj, std::size_t i, Camera* cam, RenderOptions* o) {
  *cam = defaultCamera(obj.bounds(), 96, 72);
  cam->eye += glm::dvec3(0.3 * static_cast<double>(i % 4), 0.2 * static_cast<double>(i / 4), 0.0);
  o->lambda = 2.0 + 0.55 * static_cast<double>(i);
  o->max_threads = schedulerThreads(0);
}

Frame renderOne(const SvoObject& obj, std::size_t i, unsigned threads) {
  Camera cam;
  RenderOptions o;
  viewFor(obj, i, &cam, &o);
  o.max_threads = schedulerThreads(threads);
  CpuRenderer r;
  Frame f;
  EXPECT_EQ(r.render(obj, cam, o, &f).message, "");
  return f;
}

void expectSame(const Frame& a, const Frame& b, std::size_t i) {
  EXPECT_EQ(a.color, b.color) << "thread " << i;
  EXPECT_EQ(a.ids, b.ids) << "thread " << i;
  EXPECT_EQ(a.depth, b.depth) << "thread " << i;
  EXPECT_EQ(a.stats.voxels_drawn, b.stats.voxels_drawn) << "thread " << i;
}

}  // namespace

TEST(ConcurrentRender, OpenValidateAndRenderOneFileFromManyThreads) {
  const std::string path = tempPath("shell.svo");
  ASSERT_FALSE(format::writeFile(test::sphereShell(64), path));
  std::vector<Frame> ref(kThreads);
  {
    SvoObject obj;
    ASSERT_FALSE(SvoObject::open(path, &obj));
    for (std::size_t i = 0; i < kThreads; ++i) ref[i] = renderOne(obj, i, 1);
  }
  ASSERT_GT(ref[0].stats.voxels_drawn, 0u);
  std::vector<Frame> got(kThreads);
  std::vector<std::string> errors(kThreads);
  std::vector<std::thread> threads;
  for (std::size_t i = 0; i < kThreads; ++i) {
    threads.emplace_back([&, i] {
      SvoObject obj;  // each thread maps and fully validates the same file
      if (svo::runtime::Error e = SvoObject::open(path, &obj)) {
        errors[i] = e.message;
        return;
      }
      got[i] = renderOne(obj, i, 2);  // and renders (with the task scheduler, outside TSan)
    });
  }
  for (auto& t : threads) t.join();
  for (std::size_t i = 0; i < kThreads; ++i) {
    EXPECT_EQ(errors[i], "") << i;
    expectSame(got[i], ref[i], i);
  }
  std::remove(path.c_str());
}

TEST(ConcurrentRender, ManyThreadsRenderOneSharedObject) {
  const std::string path = tempPath("plate.svo");
  ASSERT_FALSE(format::writeFile(test::tiltedPlate(64), path));
  SvoObject obj;
  ASSERT_FALSE(SvoObject::open(path, &obj));
  std::vector<Frame> ref(kThreads);
  for (std::size_t i = 0; i < kThreads; ++i) ref[i] = renderOne(obj, i, 1);
  // Own renderers, the shared object validated again concurrently.
  std::vector<Frame> got(kThreads);
  std::vector<std::string> valid(kThreads);
  std::vector<std::thread> threads;
  for (std::size_t i = 0; i < kThreads; ++i) {
    threads.emplace_back([&, i] {
      valid[i] = obj.validateFull().message;
      got[i] = renderOne(obj, i, i % 2 ? 0u : 1u);
    });
  }
  for (auto& t : threads) t.join();
  for (std::size_t i = 0; i < kThreads; ++i) {
    EXPECT_EQ(valid[i], "") << i;
    expectSame(got[i], ref[i], i);
  }
  // One renderer shared by all threads.
  CpuRenderer shared;
  std::vector<Frame> sharedFrames(kThreads);
  std::vector<std::string> errors(kThreads);
  threads.clear();
  for (std::size_t i = 0; i < kThreads; ++i) {
    threads.emplace_back([&, i] {
      Camera cam;
      RenderOptions o;
      viewFor(obj, i, &cam, &o);
      errors[i] = shared.render(obj, cam, o, &sharedFrames[i]).message;
    });
  }
  for (auto& t : threads) t.join();
  for (std::size_t i = 0; i < kThreads; ++i) {
    EXPECT_EQ(errors[i], "") << i;
    expectSame(sharedFrames[i], ref[i], i);
  }
  std::remove(path.c_str());
}
