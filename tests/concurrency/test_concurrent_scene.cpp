// One Scene rendered from many threads at once (scene.h: rendering only reads the scene; one
// CpuSceneRenderer per thread): every thread gets the image a single thread gets. Run under
// ThreadSanitizer by scripts/tsan (ctest label "concurrency"); small: 16 instances, 80x60.
#include "shapes.h"
#include "svo/runtime/scene.h"

#include <gtest/gtest.h>

#include <memory>
#include <thread>
#include <vector>

using namespace svo;
using namespace svo::runtime;

namespace {
#if defined(__SANITIZE_THREAD__)
constexpr unsigned kTbbThreads = 1;  // TBB's hand-offs are invisible to TSan (test_concurrent_render.cpp)
#else
constexpr unsigned kTbbThreads = 0;
#endif
}  // namespace

TEST(ConcurrentScene, ManyThreadsRenderOneSceneLikeOne) {
  auto obj = std::make_shared<const SvoObject>(test::toObject(test::sphereShell(32), "sphere"));
  Scene scene;
  ObjectHandle o;
  ASSERT_FALSE(scene.addObject(obj, &o));
  for (int i = 0; i < 16; ++i)
    ASSERT_FALSE(scene.addInstance(o,
                                   Transform::translation(float(i % 4) * 2.2f - 3.3f, 0, -float(i / 4) * 2.2f) *
                                       Transform::rotation(float(i) * 23.0f, 0, 1, 0),
                                   std::uint32_t(i + 1), nullptr));
  Camera cam;
  cam.eye = {0, 3, 5};
  cam.target = {0, 0, -3};
  cam.width = 80;
  cam.height = 60;
  const CameraBasis basis = cameraBasis(cam);
  SceneRenderOptions so;
  so.base.lambda = 3.5;
  so.base.max_threads = kTbbThreads;
  auto single = makeCpuSceneRenderer();
  Frame ref;
  ASSERT_FALSE(renderSceneToFrame(*single, scene, basis, so, &ref, nullptr));
  ASSERT_GT(ref.stats.pixels_covered, 500u);
  constexpr int kThreads = 6;
  std::vector<Frame> frames(kThreads);
  std::vector<int> failed(kThreads, 0);
  std::vector<std::thread> pool;
  for (int t = 0; t < kThreads; ++t)
    pool.emplace_back([&, t] {
      auto r = makeCpuSceneRenderer();
      for (int rep = 0; rep < 2; ++rep)
        if (renderSceneToFrame(*r, scene, basis, so, &frames[t], nullptr)) failed[t] = 1;
    });
  for (std::thread& th : pool) th.join();
  for (int t = 0; t < kThreads; ++t) {
    EXPECT_EQ(failed[t], 0);
    EXPECT_EQ(frames[t].color, ref.color) << t;
    EXPECT_EQ(frames[t].instance_ids, ref.instance_ids) << t;
  }
}
