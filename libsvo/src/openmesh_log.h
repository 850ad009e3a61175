// openmesh_log.h (private to libsvo): OpenMesh's process-wide state made safe to share between
// the OpenMesh readers (import_openmesh.cpp) and the subdivider (subdivide.cpp): one mutex for
// every OpenMesh call that may log, and the capture of its log streams during such a call.
#pragma once

#include <OpenMesh/Core/System/omstream.hh>

#include <algorithm>
#include <iostream>
#include <mutex>
#include <sstream>
#include <string>
#include <vector>

namespace svo::bake::detail {

// OpenMesh's IO manager and its log streams are process-wide.
inline std::mutex& openMeshMutex() {
  static std::mutex m;
  return m;
}

// OpenMesh's omerr/omlog write to std::cerr/std::clog. During a read (under openMeshMutex())
// those two streams are pointed at a string buffer, so OpenMesh's messages become warnings or the
// error text instead of terminal noise. (Disconnecting OpenMesh's streams instead would leak
// their target wrappers, which LeakSanitizer reports.) Anything another thread writes to
// std::cerr/std::clog during a read lands in the buffer too.
class CaptureOpenMeshLog {  // construct and use only while holding openMeshMutex()
 public:
  CaptureOpenMeshLog() {
    omerr().flush();
    omlog().flush();
    old_cerr_ = std::cerr.rdbuf(text_.rdbuf());
    old_clog_ = std::clog.rdbuf(text_.rdbuf());
  }
  ~CaptureOpenMeshLog() {
    omerr().flush();
    omlog().flush();
    std::cerr.rdbuf(old_cerr_);
    std::clog.rdbuf(old_clog_);
  }
  CaptureOpenMeshLog(const CaptureOpenMeshLog&) = delete;
  CaptureOpenMeshLog& operator=(const CaptureOpenMeshLog&) = delete;

  std::vector<std::string> lines() {
    omerr().flush();
    omlog().flush();
    std::vector<std::string> out;
    std::istringstream in(text_.str());
    std::string line;
    while (std::getline(in, line)) {
      while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
      if (line.empty()) continue;
      if (std::find(out.begin(), out.end(), line) == out.end()) out.push_back(line);
    }
    return out;
  }

 private:
  std::ostringstream text_;
  std::streambuf* old_cerr_ = nullptr;
  std::streambuf* old_clog_ = nullptr;
};

}  // namespace svo::bake::detail
