// cli/common/cli_write.h
// Brief: atomic image writing for the CLIs that produce images (svo-render, svo-reference):
// OpenImageIO picks the format from the extension; the image goes to a temporary file in the
// same directory and is renamed into place, so a failed write leaves nothing behind.
// StagedOutputs makes a whole run's outputs (several files, a numbered sequence) all or
// nothing.
#pragma once

#include <cstddef>
#include <string>
#include <utility>
#include <vector>

namespace svo::cli {

// Lower-case extension with the dot (".png"), or "" when the file name has none.
std::string lowerExt(const std::string& path);

// Frame `frame` of a numbered sequence: OUT.png -> OUT_0007.png (the extension stays last).
std::string numberedName(const std::string& path, int frame);

enum class PixelType { UInt8, UInt16, Float };

// Writes `channels` interleaved channels of `type` per pixel, row-major, top row first.
// `names`: channel names (empty: the writer's defaults). Returns false with "<path>: <reason>".
bool writeImageAtomic(const std::string& path, int width, int height, int channels, PixelType type,
                      const void* data, const std::vector<std::string>& names, std::string* err);

// The outputs of one run, written all or nothing. writeImage() and writeFile() write each
// output to a hidden temporary beside it (".NAME.tmp-stage-PID-K.EXT"); commit() renames them
// all into place, in the order written. If a write fails, the run stops or is interrupted, or
// commit() is never reached, the destructor removes every temporary and no destination is
// touched. commit() first checks that no destination has become a directory; after that only a
// failing rename (a full or vanished directory) can leave the files renamed before it in
// place, and commit() names the file and removes the remaining temporaries. Errors are
// "<destination>: <reason>".
class StagedOutputs {
 public:
  StagedOutputs() = default;
  StagedOutputs(const StagedOutputs&) = delete;
  StagedOutputs& operator=(const StagedOutputs&) = delete;
  ~StagedOutputs();
  bool writeImage(const std::string& path, int width, int height, int channels, PixelType type, const void* data,
                  const std::vector<std::string>& names, std::string* err);
  bool writeFile(const std::string& path, const void* data, std::size_t size, std::string* err);
  bool commit(std::string* err);

 private:
  std::string stage(const std::string& path);
  std::vector<std::pair<std::string, std::string>> files_;  // {temporary, destination}
  bool committed_ = false;
};

}  // namespace svo::cli
