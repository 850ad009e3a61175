// tests/common/run_command.h
// Brief: runs a shell command line as a user would and captures what it printed (stdout and
// stderr together) and its exit status; -1 when it did not exit normally.
#pragma once

#include <sys/wait.h>

#include <cstdio>
#include <string>

namespace svo::test {

struct CommandResult {
  int code = -1;
  std::string out;
};

inline CommandResult runCommand(const std::string& cmd) {
  CommandResult r;
  FILE* p = popen((cmd + " 2>&1").c_str(), "r");
  if (p == nullptr) return r;
  char buf[4096];
  std::size_t n;
  while ((n = fread(buf, 1, sizeof buf, p)) > 0) r.out.append(buf, n);
  const int st = pclose(p);
  r.code = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return r;
}

}  // namespace svo::test
