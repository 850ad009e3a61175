// cli/common/cli_common.h
// Brief: what every svo CLI shares: the exit-code table (README.md, "Exit codes"), one message
// reporter with the tool's prefix, strict number parsing (bad numbers are rejected, never
// clamped) and SIGINT handling that the libraries poll through an interrupt flag.
#pragma once

#include <atomic>
#include <cstdint>
#include <string>
#include <string_view>

namespace svo::cli {

enum ExitCode : int {
  kExitOk = 0,
  kExitInvalidArguments = 1,  // bad flags or flag values; usage printed
  kExitIoError = 2,           // a file could not be read or written
  kExitInvalidInput = 3,      // an input file is malformed or fails validation
  kExitRuntimeError = 4,      // the work itself failed (e.g. over a memory or voxel budget)
  kExitUnsupported = 5,       // valid input this build cannot handle (e.g. no OpenGL context)
  kExitInterrupted = 6,       // stopped by SIGINT/SIGTERM; no output written
};

// Sets the C locale for number parsing and remembers the tool name for messages.
void init(const char* toolName);
const std::string& toolName();

// "<tool> error: <msg>" / "<tool> warning: <msg>" / "<tool>: <msg>" on stderr.
void error(std::string_view msg);
void warning(std::string_view msg);
void info(std::string_view msg);
// Prints "<tool> error: <msg>\nSee '<tool> --help'." and returns kExitInvalidArguments.
int usageError(std::string_view msg);

// Strict parsers: the whole string must be a number in range; false otherwise.
bool parseInt(std::string_view s, long long minValue, long long maxValue, long long* out);
bool parseFloat(std::string_view s, double* out);  // finite values only
bool parseVec3(std::string_view s, double out[3]);  // "x,y,z"

// SIGINT/SIGTERM set this flag (first signal); a second signal exits immediately with
// kExitInterrupted. Libraries receive &interruptFlag() through their progress callbacks.
void installSignalHandlers();
std::atomic<bool>& interruptFlag();

// True when stderr is a terminal (progress percentages are only drawn there).
bool stderrIsTerminal();

}  // namespace svo::cli
