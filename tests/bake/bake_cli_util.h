// tests/bake/bake_cli_util.h
// Brief: helpers of the tests that run the built svo-bake as a user does (test_bake_cli.cpp,
// test_bake_reliability.cpp): running it, reading files, and checking that a failed run left
// neither the output file nor a temporary file named after it.
#pragma once

#include "../common/run_command.h"

#include <gtest/gtest.h>

#include <sys/stat.h>
#include <sys/wait.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

namespace svo::bake::clitest {

inline const std::string kBake = SVO_BINARY_DIR "/cli/svo-bake";
inline const std::string kModels = SVO_ASSIMP_MODELS_DIR;

struct Result {
  int code = -1;
  std::string err;  // stdout + stderr
};

inline std::string tmpDir() {
  static std::string dir = [] {
    char tmpl[] = "/tmp/svo-bake-cli-XXXXXX";
    const char* d = mkdtemp(tmpl);
    return std::string(d ? d : "/tmp");
  }();
  return dir;
}

inline std::string quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

inline Result runBake(const std::vector<std::string>& args) {
  std::string cmd = quote(kBake);
  for (const auto& a : args) cmd += " " + quote(a);
  const test::CommandResult c = test::runCommand(cmd);
  Result r;
  r.code = c.code;
  r.err = c.out;
  return r;
}

inline bool exists(const std::string& p) {
  struct stat st {};
  return ::stat(p.c_str(), &st) == 0;
}

inline std::vector<std::uint8_t> readAll(const std::string& p) {
  std::ifstream f(p, std::ios::binary);
  return std::vector<std::uint8_t>((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
}

// A small closed mesh in OBJ (an octahedron) written once per test run.
inline std::string octahedron() {
  const std::string path = tmpDir() + "/octa.obj";
  if (!exists(path)) {
    std::ofstream f(path);
    f << "v 1 0 0\nv -1 0 0\nv 0 1 0\nv 0 -1 0\nv 0 0 1\nv 0 0 -1\n"
         "f 1 3 5\nf 3 2 5\nf 2 4 5\nf 4 1 5\nf 3 1 6\nf 2 3 6\nf 4 2 6\nf 1 4 6\n";
  }
  return path;
}

// The CLI tests need the svo-bake binary (not built with SVO_BUILD_TOOLS=OFF).
class BakeCli : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!exists(kBake)) GTEST_SKIP() << kBake << " not built (SVO_BUILD_TOOLS=OFF?)";
  }
};

inline void expectNoOutput(const std::string& out) {
  EXPECT_FALSE(exists(out)) << out << " was left behind";
  // No temporary file either.
  const std::string dir = out.substr(0, out.find_last_of('/'));
  std::string cmd = "ls -A " + quote(dir) + " 2>/dev/null | grep -c -- " + quote(out.substr(out.find_last_of('/') + 1)) + " ";
  FILE* p = popen(cmd.c_str(), "r");
  char buf[32] = {0};
  if (p) {
    if (!fgets(buf, sizeof buf, p)) buf[0] = '0';
    pclose(p);
  }
  EXPECT_EQ(std::atoi(buf), 0) << "temporary files named after " << out << " remain";
}


}  // namespace svo::bake::clitest
