// cli/common/cli_common.h
// Brief: what every svo CLI shares: the exit-code table (README.md, "Exit codes"), one message
// reporter with the tool's prefix, strict number parsing (bad numbers are rejected, never
// clamped) and SIGINT handling that the libraries poll through an interrupt flag.
#pragma once

#include "svo/format/up_axis.h"

#include "svo/runtime/camera_path.h"
#include "svo/runtime/error.h"
#include "svo/runtime/renderer.h"

#include <atomic>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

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

// "<tool> error: <msg>" / "<tool> warning: <msg>" / "<tool>: <msg>" on stderr. The message goes
// through terminalSafe() first.
// Control bytes but \n and \t, DEL, invalid UTF-8, C1 controls and bidi overrides as \xNN.
std::string terminalSafe(std::string_view msg);
void error(std::string_view msg);
void warning(std::string_view msg);
void info(std::string_view msg);
// Prints "<tool> error: <msg>\nSee '<tool> --help'." and returns kExitInvalidArguments.
int usageError(std::string_view msg);

// The exit code of a failed runtime call, by its code (README.md "Exit codes"): InvalidArgument
// kExitInvalidArguments, IoError kExitIoError, InvalidFile kExitInvalidInput, Unsupported
// kExitUnsupported, BackendFailure and OutOfMemory kExitRuntimeError; Ok is kExitOk.
int exitCodeFor(const runtime::Error& e);
// Reports a failed runtime call as "<tool> error: <prefix><message>" (an InvalidArgument one as
// usageError does, with the "See --help" line) and returns exitCodeFor(e).
int fail(const runtime::Error& e, std::string_view prefix = {});

// Strict parsers: the whole string must be a number in range; false otherwise.
bool parseInt(std::string_view s, long long minValue, long long maxValue, long long* out);
bool parseFloat(std::string_view s, double* out);  // finite values only
bool parseVec3(std::string_view s, double out[3]);  // "x,y,z"
// A byte count: a positive integer, optionally with K, M, G or T (powers of 1024), at most 2^62.
bool parseBytes(const std::string& s, std::uint64_t* out);

// The arguments of argv one at a time, "--name=value" split into the name and an inline value
// (svo-bake and svo-subdivide accept both "--name value" and "--name=value"):
//   for (cli::ArgCursor c(argc, argv); c.next();) { c.arg() ...; c.value(&v) ... }
class ArgCursor {
 public:
  ArgCursor(int argc, char** argv) : argc_(argc), argv_(argv) {}
  // Moves to the next argument; false when none is left.
  bool next();
  const std::string& arg() const { return arg_; }
  // The current option's value: the inline one, else the following argument (consumed);
  // false when there is none.
  bool value(std::string* out);

 private:
  int argc_;
  char** argv_;
  int i_ = 0;
  std::string arg_, inline_;
  bool hasInline_ = false;
};

// The machine's physical memory in bytes (0 when unknown): the default --max-memory.
std::uint64_t physicalMemory();
// This process's peak resident set size so far, in bytes (getrusage).
std::uint64_t peakRssBytes();
// CPU seconds (user + system) of all this process's threads so far (CLOCK_PROCESS_CPUTIME_ID).
double processCpuSeconds();

// The camera flags svo-render and svo-reference share: --width --height --eye --target --up --fov
// --up-axis.
struct CameraFlags {
  long long width = 640, height = 480;
  double fov = 45.0;
  double eye[3] = {0, 0, 0}, target[3] = {0, 0, 0}, up[3] = {0, 1, 0};
  bool have_eye = false, have_target = false, have_up = false;
  // --up-axis (svo/format/up_axis.h); when not given the tool takes the axis from the file.
  bool have_up_axis = false;
  format::UpAxis up_axis = format::UpAxis::PosY;
};
// The help lines of those flags (each "  --flag ...  text\n").
const char* cameraFlagsHelp();
// If `flag` is a camera flag, parses `value` (null when the command line ended) into *flags and
// returns 1 (the value was consumed), or -1 with the usage message in *message. Returns 0 for
// any other flag. `maxSide`: the largest image side accepted.
int parseCameraFlag(const std::string& flag, const char* value, long long maxSide, CameraFlags* flags,
                    std::string* message);

// --path of svo-render and svo-reference: "dolly" and "orbit" are the built-in paths
// (runtime::pathCamera), anything else names a keyframe file (runtime::readCameraKeyframes).
struct CameraPathFlag {
  std::string value;  // as given; empty: no --path
  bool builtin = false;
  runtime::CameraPath path = runtime::CameraPath::Dolly;
  std::vector<runtime::CameraKeyframe> keys;  // a keyframe file's, once read by readCameraPathFile
  bool given() const { return !value.empty(); }
  bool file() const { return given() && !builtin; }
};
// The help lines of --path FILE.json (the tools describe dolly and orbit themselves).
const char* cameraPathFileHelp();
// Records --path's value (null when the command line ended): 1, or -1 with the usage message in
// *message for a missing or empty value.
int parseCameraPathFlag(const char* value, CameraPathFlag* flag, std::string* message);
// Reads the keyframe file a --path names (nothing for dolly and orbit), before the tool loads its
// input, so that a bad file fails at once: kExitOk, or the exit code after reporting the error
// (kExitIoError unreadable, kExitInvalidInput invalid; the message names the file and the reason).
int readCameraPathFile(CameraPathFlag* flag);
// The cameras of a keyframe file's path over `frames` frames from the tool's framed camera `base`
// (its up and fov are the defaults of keyframes without them): kExitOk, or kExitInvalidInput after
// reporting a keyframe or frame whose camera is invalid (runtime::KeyframePath::make).
int makeKeyframePath(const CameraPathFlag& flag, const runtime::Camera& base, int frames,
                     runtime::KeyframePath* out);

// The shading flags svo-render and svo-reference share: --light --one-sided --ambient --diffuse
// (svo::runtime::Shading; the CLIs copy these fields into it and validate the result).
struct ShadingFlags {
  double light[3] = {0, 0, 0};  // --light: fixed world direction toward the light
  bool have_light = false;      // false: the headlight
  bool one_sided = false;       // --one-sided: Shading::two_sided = false
  double ambient = 0.0, diffuse = 0.0;
  bool have_ambient = false, have_diffuse = false;
};
// The help lines of those flags.
const char* shadingFlagsHelp();
// If `flag` is a shading flag, parses it (and `value`, null when the command line ended, for the
// flags that take one) into *flags and returns how many arguments it used (1: the flag alone,
// 2: flag and value), or -1 with the usage message in *message. Returns 0 for any other flag.
int parseShadingFlag(const std::string& flag, const char* value, ShadingFlags* flags, std::string* message);
// The parsed flags into *shading (--light: LightMode::World with that direction; --one-sided;
// --ambient, --diffuse); what no flag named keeps its value. svo-render and svo-reference share
// it so that both tools light alike.
void applyShadingFlags(const ShadingFlags& flags, runtime::Shading* shading);

// SIGINT/SIGTERM set this flag (first signal); a second signal exits immediately with
// kExitInterrupted. Libraries receive &interruptFlag() through their progress callbacks.
void installSignalHandlers();
std::atomic<bool>& interruptFlag();

// True when stderr is a terminal (progress percentages are only drawn there).
bool stderrIsTerminal();

}  // namespace svo::cli
