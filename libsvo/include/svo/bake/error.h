// svo/bake/error.h
// Brief: the result type of every libsvo operation. A failed operation leaves no output behind;
// `message` is one sentence naming the file, the item and the reason.
#pragma once

#include <string>

namespace svo::bake {

enum class ErrorCode : int {
  Ok = 0,
  IoError,       // a file could not be opened, read or written
  InvalidInput,  // the input is malformed (bad accessor, NaN position, no triangles, ...)
  Unsupported,   // valid input this library cannot handle (unknown extension, ...)
  OverBudget,    // the estimated voxels or memory exceed the requested limit
  Cancelled,     // Progress::poll returned false
  InvalidArgument,  // a parameter out of range (resolution not a power of two, ...)
  Internal,      // an OpenVDB or other library failure
};

struct Error {
  ErrorCode code = ErrorCode::Ok;
  std::string message;
  explicit operator bool() const { return code != ErrorCode::Ok; }
  static Error ok() { return {}; }
  static Error make(ErrorCode c, std::string m) { return Error{c, std::move(m)}; }
};

}  // namespace svo::bake
