// svo/bake/progress.h
// Brief: progress reporting and cancellation for long bake stages, in the style of OpenVDB's
// interrupter: start(stage), then poll(fraction) inside the long loops, end(). poll() returns
// false once the caller asked to stop; the stage then unwinds and reports Cancelled.
#pragma once

#include <atomic>
#include <string>

namespace svo::bake {

class Progress {
 public:
  virtual ~Progress() = default;
  virtual void start(const char* stage) { (void)stage; }
  // fraction in [0,1]. Returns false when the work must stop. Called from worker threads too.
  virtual bool poll(float fraction) { (void)fraction; return !cancelled(); }
  virtual void end() {}
  virtual void warn(const std::string& message) { (void)message; }
  bool cancelled() const { return cancel_ != nullptr && cancel_->load(std::memory_order_relaxed); }
  void setCancelFlag(const std::atomic<bool>* flag) { cancel_ = flag; }

 private:
  const std::atomic<bool>* cancel_ = nullptr;
};

}  // namespace svo::bake
