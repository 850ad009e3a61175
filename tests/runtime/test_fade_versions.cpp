// Format 1.2 (no Fade sections: every fade index from the mask rule) against the layout of 1.0
// and 1.1 (a stored index per redundant slot): the same tree written both ways, a 1.1 file and its
// 1.2 re-write, renders bit-identical frames in the CPU tracers (transitions, shrink shapes,
// slabs and cubes); a file whose stored indices differ from the rule is drawn with them.
#include "baked_models.h"
#include "shapes.h"
#include "svo/runtime/cpu_renderer.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <string>
#include <utility>
#include <vector>

using namespace svo;
using namespace svo::runtime;

namespace {

bool sameFrames(const Frame& a, const Frame& b) {
  return a.color == b.color && a.coverage == b.coverage && a.ids == b.ids && a.depth.size() == b.depth.size() &&
         std::memcmp(a.depth.data(), b.depth.data(), a.depth.size() * sizeof(float)) == 0;
}

Frame renderWith(const SvoObject& obj, const Camera& cam, const RenderOptions& o) {
  CpuRenderer r;
  Frame f;
  EXPECT_EQ(r.render(obj, cam, o, &f).message, "");
  return f;
}

std::size_t fadeSections(const SvoObject& obj) {
  std::size_t n = 0;
  for (const format::SectionEntry& e : obj.view().sections())
    n += e.type == static_cast<std::uint32_t>(format::SectionType::Fade);
  return n;
}

// Renders `a` and `b` (the same tree in two layouts) at lambdas across the levels with every
// transition and shrink shape, both voxel shapes; every frame must be the same bit for bit. Returns the frames compared.
int expectSameImages(const SvoObject& a, const SvoObject& b) {
  const std::uint32_t finest = a.finestLevel();
  const Camera cam = frontCamera(a.bounds(), 120, 90, 40.0);
  int frames = 0;
  for (double lambda : {double(finest), finest - 0.5, finest - 1.25, finest - 2.7}) {
    for (Transition t : {Transition::Paper, Transition::Center, Transition::Discrete}) {
      for (ShrinkShape shape : {ShrinkShape::Clustered, ShrinkShape::Uniform, ShrinkShape::AlongFade}) {
        for (VoxelShape vs : {VoxelShape::Auto, VoxelShape::Cube}) {
          if (t != Transition::Paper && shape != ShrinkShape::Clustered) continue;
          RenderOptions o;
          o.lambda = std::max(0.0, lambda);
          o.transition = t;
          o.shape = shape;
          o.voxel_shape = vs;
          const Frame fa = renderWith(a, cam, o), fb = renderWith(b, cam, o);
          EXPECT_TRUE(sameFrames(fa, fb)) << "lambda " << lambda << " transition " << int(t) << " shape " << int(shape)
                                          << " voxel shape " << int(vs);
          ++frames;
        }
      }
    }
  }
  return frames;
}

}  // namespace

// A baked 1.2 file written again in the 1.1 layout (stored fade indices, computed from the same
// masks by the old writer's path) draws the same frames, and its fade values are the rule's.
TEST(FadeVersions, Baked1_1And1_2RenderTheSameImages) {
  const SvoObject* baked = test::baked("PLY/Wuson.ply", 64);
  if (!baked) GTEST_SKIP() << "svo-bake or the Wuson model is missing";
  ASSERT_EQ(baked->header().version_minor, format::kVersionMinor);
  ASSERT_EQ(fadeSections(*baked), 0u);
  ASSERT_TRUE(baked->hasSlabs());
  const format::Tree tree = test::treeOf(baked->view());
  SvoObject v12 = test::toObject(tree, "wuson 1.2");
  SvoObject v11 = test::toObject(tree, "wuson 1.1", format::FadeLayout::Stored);
  EXPECT_EQ(v12.view().size(), baked->view().size());
  EXPECT_EQ(0, std::memcmp(v12.view().data(), baked->view().data(), baked->view().size()));
  EXPECT_EQ(v11.header().version_minor, format::kVersionMinorShape);
  EXPECT_EQ(fadeSections(v11), v11.levelCount() - 1);
  EXPECT_GT(v11.view().size(), v12.view().size());
  // The stored values are the rule's, and what the 1.2 view reports.
  for (std::uint32_t l = 0; l < v11.finestLevel(); ++l) {
    const format::LevelView &s = v11.level(l), &d = v12.level(l);
    ASSERT_NE(s.fade, nullptr);
    ASSERT_EQ(d.fade, nullptr);
    for (std::uint64_t i = 0; i < s.node_count; ++i)
      for (unsigned k = 0; k < 8; ++k)
        if (!(s.mask(i) & (1u << k))) {
          ASSERT_EQ(s.fadeIndex(i, k), format::maskFadeIndex(s.mask(i), k));
          ASSERT_EQ(d.fadeIndex(i, k), s.fadeIndex(i, k));
        }
  }
  EXPECT_GT(expectSameImages(v11, v12), 30);
}

// The runtime tests' analytic shapes (their fade values chosen by their own neighbour search),
// without slabs: the 1.0 layout against 1.2.
TEST(FadeVersions, Shapes1_0And1_2RenderTheSameImages) {
  for (const auto& [name, tree] : {std::pair<const char*, format::Tree>{"sphere", test::sphereShell(32)},
                                   std::pair<const char*, format::Tree>{"box", test::solidBox(32)}}) {
    SCOPED_TRACE(name);
    ASSERT_FALSE(format::hasOwnFadeValues(tree));
    SvoObject v12 = test::toObject(tree, name);
    SvoObject v10 = test::toObject(tree, name, format::FadeLayout::Stored);
    EXPECT_EQ(v12.header().version_minor, format::kVersionMinor);
    EXPECT_EQ(v10.header().version_minor, format::kVersionMinorNoShape);
    expectSameImages(v10, v12);
  }
}

// A 1.0 file whose stored indices are not the rule's (another writer's choice: 7..14 included)
// is drawn with them: its frames differ from the same masks under the rule, mid-transition.
TEST(FadeVersions, StoredValuesOfOldFilesAreUsed) {
  format::Tree tree = test::sphereShell(32);
  format::Tree own = tree;
  for (auto& d : own.levels)
    for (auto& f : d.fade) f = format::kFadeInPlace;
  ASSERT_TRUE(format::hasOwnFadeValues(own));
  SvoObject rule = test::toObject(tree, "rule");
  SvoObject stored = test::toObject(own, "stored");
  EXPECT_EQ(stored.header().version_minor, format::kVersionMinorNoShape);
  const format::LevelView& lv = stored.level(stored.finestLevel() - 1);
  for (std::uint64_t i = 0; i < lv.node_count; ++i)
    for (unsigned k = 0; k < 8; ++k)
      if (!(lv.mask(i) & (1u << k))) {
        ASSERT_EQ(lv.fadeIndex(i, k), format::kFadeInPlace);
      }
  const Camera cam = frontCamera(rule.bounds(), 120, 90, 40.0);
  RenderOptions o;
  o.lambda = rule.finestLevel() - 0.5;
  EXPECT_FALSE(sameFrames(renderWith(rule, cam, o), renderWith(stored, cam, o)));
  o.transition = Transition::Center;  // every box in place: the indices do not matter
  EXPECT_TRUE(sameFrames(renderWith(rule, cam, o), renderWith(stored, cam, o)));
}
