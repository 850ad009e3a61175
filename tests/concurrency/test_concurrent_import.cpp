// Concurrent imports (moved here from tests/bake so that scripts/tsan runs them under
// ThreadSanitizer): four files in four formats imported at once give the scenes that sequential
// imports give. OpenMesh's reader singletons are serialized by libsvo's mutex; tinygltf is
// compiled into libsvo (instrumented); OpenImageIO decodes the glTF's PNG texture.
#ifdef SVO_HAVE_BAKE

#include <gtest/gtest.h>

#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include "svo/bake/import.h"

using svo::bake::importScene;
using svo::bake::Scene;

TEST(ConcurrentImport, MatchesSequentialImports) {
  const std::filesystem::path models = SVO_ASSIMP_MODELS_DIR;
  if (!std::filesystem::is_directory(models)) GTEST_SKIP() << models << " is absent";
  const std::vector<std::string> files = {
      (models / "STL/Spider_ascii.stl").string(), (models / "PLY/cube.ply").string(),
      (models / "glTF2/BoxTextured-glTF/BoxTextured.gltf").string(), (models / "OBJ/spider.obj").string()};
  std::vector<Scene> sequential(files.size());
  for (std::size_t i = 0; i < files.size(); ++i) {
    const auto e = importScene(files[i], &sequential[i]);
    ASSERT_FALSE(e) << e.message;
  }
  std::vector<Scene> parallel(files.size());
  std::vector<svo::bake::Error> errors(files.size());
  std::vector<std::thread> threads;
  for (std::size_t i = 0; i < files.size(); ++i)
    threads.emplace_back([&, i] { errors[i] = importScene(files[i], &parallel[i]); });
  for (auto& t : threads) t.join();
  for (std::size_t i = 0; i < files.size(); ++i) {
    SCOPED_TRACE(files[i]);
    ASSERT_FALSE(errors[i]) << errors[i].message;
    ASSERT_EQ(parallel[i].parts.size(), sequential[i].parts.size());
    for (std::size_t p = 0; p < parallel[i].parts.size(); ++p) {
      EXPECT_EQ(parallel[i].parts[p].positions, sequential[i].parts[p].positions);
      EXPECT_EQ(parallel[i].parts[p].triangles, sequential[i].parts[p].triangles);
    }
    EXPECT_EQ(parallel[i].warnings, sequential[i].warnings);
  }
}

#endif  // SVO_HAVE_BAKE
