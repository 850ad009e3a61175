// The runtime's error type: names and the mapping from format::Status.
#include "svo/runtime/error.h"

namespace svo::runtime {

const char* errorCodeName(ErrorCode c) {
  switch (c) {
    case ErrorCode::Ok: return "ok";
    case ErrorCode::InvalidArgument: return "invalid-argument";
    case ErrorCode::IoError: return "io-error";
    case ErrorCode::InvalidFile: return "invalid-file";
    case ErrorCode::Unsupported: return "unsupported";
    case ErrorCode::BackendFailure: return "backend-failure";
    case ErrorCode::OutOfMemory: return "out-of-memory";
  }
  return "unknown";
}

Error fromFormat(const format::Error& e) {
  if (!e) return {};
  ErrorCode c = ErrorCode::InvalidFile;
  if (e.status == format::Status::IoError) c = ErrorCode::IoError;
  if (e.status == format::Status::InvalidArgument) c = ErrorCode::InvalidArgument;
  return Error{c, e.message};
}

}  // namespace svo::runtime
