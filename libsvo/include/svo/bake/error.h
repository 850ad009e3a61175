// svo/bake/error.h
// Brief: the result type of every libsvo operation. A failed operation leaves no output behind;
// `message` is one sentence naming the file, the item and the reason.
#pragma once

#include <cstddef>
#include <string>
#include <string_view>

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

// Text from a file made safe to quote in a message: text that is valid UTF-8 keeps its
// characters; every other byte (a control character but tab, DEL, a C1 control, a bidirectional
// override, and every byte >= 0x80 of text that is not valid UTF-8 as a whole, i.e. binary data)
// becomes "\xNN". At most `max_bytes` bytes of `text` are shown (never cutting a UTF-8
// sequence), followed by "..." when it was cut. Every importer quotes file content (tokens,
// lines, header words, names) through this, and importScene() passes its final messages and
// warnings through it once more (no length limit), so raw binary bytes never reach a terminal.
std::string printable(std::string_view text, std::size_t max_bytes = std::string_view::npos);

}  // namespace svo::bake
