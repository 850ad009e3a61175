// Runs a CLI as a child process with its stderr captured, waits until stderr shows a marker,
// sends a signal and collects the rest of stderr and the exit status. Shared by the SIGINT tests
// of svo-bake and svo-render.
#pragma once

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <string>
#include <vector>

namespace svo::testutil {

struct InterruptedRun {
  bool marker_seen = false;      // else the child was killed (SIGKILL) at the 60 s deadline
  int wait_status = -1;          // waitpid's status; -1 when the child could not be started
  std::string err;               // everything the child wrote to stderr
  double seconds_to_exit = 0.0;  // from the signal to the end of the child's stderr
};

// argv[0] is the program's path.
inline InterruptedRun interruptWhenSeen(const std::vector<std::string>& argv, const std::string& marker, int sig) {
  InterruptedRun r;
  int fds[2];
  if (pipe(fds) != 0) return r;
  const pid_t pid = fork();
  if (pid < 0) {
    close(fds[0]);
    close(fds[1]);
    return r;
  }
  if (pid == 0) {
    close(fds[0]);
    dup2(fds[1], 2);
    std::vector<char*> args;
    for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    execv(args[0], args.data());
    _exit(127);
  }
  close(fds[1]);
  char buf[512];
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (r.err.find(marker) == std::string::npos && std::chrono::steady_clock::now() < deadline) {
    const ssize_t n = read(fds[0], buf, sizeof buf);
    if (n <= 0) break;
    r.err.append(buf, static_cast<std::size_t>(n));
  }
  r.marker_seen = r.err.find(marker) != std::string::npos;
  const auto t0 = std::chrono::steady_clock::now();
  kill(pid, r.marker_seen ? sig : SIGKILL);
  ssize_t n;
  while ((n = read(fds[0], buf, sizeof buf)) > 0) r.err.append(buf, static_cast<std::size_t>(n));
  close(fds[0]);
  waitpid(pid, &r.wait_status, 0);
  r.seconds_to_exit = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return r;
}

}  // namespace svo::testutil
