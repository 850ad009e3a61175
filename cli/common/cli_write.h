// cli/common/cli_write.h
// Brief: atomic image writing for the CLIs that produce images (svo-render, svo-reference):
// OpenImageIO picks the format from the extension; the image goes to a temporary file in the
// same directory and is renamed into place, so a failed write leaves nothing behind.
#pragma once

#include <string>
#include <vector>

namespace svo::cli {

// Lower-case extension with the dot (".png"), or "" when the file name has none.
std::string lowerExt(const std::string& path);

enum class PixelType { UInt8, UInt16, Float };

// Writes `channels` interleaved channels of `type` per pixel, row-major, top row first.
// `names`: channel names (empty: the writer's defaults). Returns false with "<path>: <reason>".
bool writeImageAtomic(const std::string& path, int width, int height, int channels, PixelType type,
                      const void* data, const std::vector<std::string>& names, std::string* err);

}  // namespace svo::cli
