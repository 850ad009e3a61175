// The CLIs' exit code for each runtime::ErrorCode (cli/common cli::exitCodeFor, README.md "Exit
// codes"): a caller of svo-render relies on 1 meaning "fix the flags", 3 "fix the file" and 5
// "this machine cannot do it" whatever call failed.
#include "cli_common.h"

#include <gtest/gtest.h>

namespace svo::cli {
namespace {

using runtime::Error;
using runtime::ErrorCode;

TEST(ExitCodes, EveryRuntimeCodeMapsToTheReadmeTable) {
  EXPECT_EQ(exitCodeFor(Error{}), kExitOk);
  EXPECT_EQ(exitCodeFor(Error::make(ErrorCode::InvalidArgument, "x")), kExitInvalidArguments);
  EXPECT_EQ(exitCodeFor(Error::make(ErrorCode::IoError, "x")), kExitIoError);
  EXPECT_EQ(exitCodeFor(Error::make(ErrorCode::InvalidFile, "x")), kExitInvalidInput);
  EXPECT_EQ(exitCodeFor(Error::make(ErrorCode::Unsupported, "x")), kExitUnsupported);
  EXPECT_EQ(exitCodeFor(Error::make(ErrorCode::BackendFailure, "x")), kExitRuntimeError);
  EXPECT_EQ(exitCodeFor(Error::make(ErrorCode::OutOfMemory, "x")), kExitRuntimeError);
  // The numbers themselves are the documented interface.
  EXPECT_EQ(kExitInvalidArguments, 1);
  EXPECT_EQ(kExitIoError, 2);
  EXPECT_EQ(kExitInvalidInput, 3);
  EXPECT_EQ(kExitRuntimeError, 4);
  EXPECT_EQ(kExitUnsupported, 5);
}

TEST(ExitCodes, FailPrintsThePrefixedMessageAndTheHelpLineForArguments) {
  init("svo-test");
  testing::internal::CaptureStderr();
  EXPECT_EQ(fail(Error::make(ErrorCode::InvalidFile, "level 3: checksum mismatch"), "a.svo: "), kExitInvalidInput);
  std::string err = testing::internal::GetCapturedStderr();
  EXPECT_EQ(err, "svo-test error: a.svo: level 3: checksum mismatch\n");
  testing::internal::CaptureStderr();
  EXPECT_EQ(fail(Error::make(ErrorCode::InvalidArgument, "fov must be in (0, 180)"), "camera: "),
            kExitInvalidArguments);
  err = testing::internal::GetCapturedStderr();
  EXPECT_EQ(err, "svo-test error: camera: fov must be in (0, 180)\nSee 'svo-test --help'.\n");
}

}  // namespace
}  // namespace svo::cli
