// Whole-file reads and writes with the project's error handling: a size cap checked before
// allocating, and write, close and open failures reported with the path and errno text.
#pragma once

#include <cstddef>
#include <string>

#include "facecast/model/status.h"

namespace facecast {

/// Writes `size` bytes at `data` to `path` in one call, replacing any existing file.
[[nodiscard]] Status WriteFileBytes(const std::string& path, const void* data, size_t size);

/// Reads the whole file at `path`; refuses files larger than `max_bytes` (kInvalidData)
/// before allocating.
[[nodiscard]] Result<std::string> ReadFileBytes(const std::string& path, size_t max_bytes);

}  // namespace facecast
