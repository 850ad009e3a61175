// tests/runtime/baked_models.h
// Brief: meshes from assimp-testmodels baked by the svo-bake built beside the tests, once per
// test process (nullptr, so the caller can skip, when svo-bake or the model is missing).
#pragma once

#include "svo/runtime/object.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <sys/stat.h>
#include <unistd.h>
#include <utility>
#include <vector>

namespace svo::test {

// Bakes `model` (relative to the assimp models folder) at `res` once per process.
inline const runtime::SvoObject* baked(const std::string& model, unsigned res) {
  static std::vector<std::pair<std::string, std::unique_ptr<runtime::SvoObject>>> cache;
  const std::string key = model + "@" + std::to_string(res);
  for (auto& c : cache)
    if (c.first == key) return c.second.get();
  const std::string bake = SVO_BINARY_DIR "/cli/svo-bake";
  const std::string src = std::string(SVO_ASSIMP_MODELS_DIR) + "/" + model;
  struct stat st {};
  if (::stat(bake.c_str(), &st) != 0 || ::stat(src.c_str(), &st) != 0) return nullptr;
  std::string name = model;
  std::replace(name.begin(), name.end(), '/', '_');
  const std::string out = ::testing::TempDir() + "svo_baked_" + std::to_string(::getpid()) + "_" + name + "_" +
                          std::to_string(res) + ".svo";
  const std::string cmd = bake + " " + src + " -o " + out + " --resolution " + std::to_string(res) + " --quiet >/dev/null 2>&1";
  if (std::system(cmd.c_str()) != 0) {
    ADD_FAILURE() << "svo-bake failed: " << cmd;
    return nullptr;
  }
  auto obj = std::make_unique<runtime::SvoObject>();
  const svo::runtime::Error e = runtime::SvoObject::open(out, obj.get(), true);
  EXPECT_FALSE(e) << e.message;
  std::remove(out.c_str());
  if (e) return nullptr;
  cache.emplace_back(key, std::move(obj));
  return cache.back().second.get();
}

}  // namespace svo::test
