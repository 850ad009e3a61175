// svo/runtime/error.h
// Brief (API): the one error type of the runtime's API (scene, open, render, evaluate): a code a
// caller can switch on plus one sentence. [[nodiscard]]: ignoring a failure is a compile warning.
#pragma once

#include "svo/format/format.h"

#include <string>
#include <utility>

namespace svo::runtime {

enum class ErrorCode : int {
  Ok = 0,
  InvalidArgument,  // a bad camera, option, transform, handle or parameter (the caller's input)
  IoError,          // a file could not be read or written
  InvalidFile,      // a file was read but is not a valid .svo or scene file
  Unsupported,      // valid input this backend or build cannot handle (a GPU limit, no GL)
  BackendFailure,   // the backend failed (a GL error, a lost context)
  OutOfMemory,      // an allocation the call needed failed or would exceed a stated limit
};
const char* errorCodeName(ErrorCode c);  // "ok", "invalid-argument", ...

struct [[nodiscard]] Error {
  ErrorCode code = ErrorCode::Ok;
  std::string message;  // one sentence; empty when ok
  // True when the call FAILED (as format::Error): `if (Error e = f(); e) report(e.message);`
  explicit operator bool() const { return code != ErrorCode::Ok; }
  bool ok() const { return code == ErrorCode::Ok; }
  static Error none() { return {}; }
  static Error make(ErrorCode c, std::string m) { return Error{c, std::move(m)}; }
  // From the older string convention (empty = success): a non-empty string becomes `c`.
  static Error fromMessage(std::string m, ErrorCode c = ErrorCode::InvalidArgument) {
    if (m.empty()) return {};
    return Error{c, std::move(m)};
  }
};

// format::Status -> ErrorCode: IoError stays IoError, InvalidArgument stays, every other
// failure is InvalidFile.
Error fromFormat(const format::Error& e);

}  // namespace svo::runtime
