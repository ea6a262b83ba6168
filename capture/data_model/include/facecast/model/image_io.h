// Image files of the data model: 8-bit RGB PNG (packed displacement and texture maps) and
// float32 single-channel PFM (ground-truth displacement in mm), through OpenCV's imgcodecs.
#pragma once

#include <string>
#include <vector>

#include "facecast/model/maps.h"
#include "facecast/model/status.h"

namespace facecast {

/// Writes an 8-bit RGB PNG (fast compression). Fails on an empty image or a write error.
[[nodiscard]] Status WritePng(const std::string& path, const ImageRgb8& image);
/// Reads any image OpenCV decodes as 8-bit RGB; refuses images over
/// MapGeometry::kMaxDimension on a side.
[[nodiscard]] Result<ImageRgb8> ReadPng(const std::string& path);
/// Writes `values` (width * height, rows top to bottom) as a little-endian PFM.
[[nodiscard]] Status WritePfm(const std::string& path, int width, int height,
                              const std::vector<float>& values);
/// Reads a little-endian single-channel PFM into rows top to bottom; sizes capped as ReadPng.
[[nodiscard]] Result<std::vector<float>> ReadPfm(const std::string& path, int* width, int* height);

}  // namespace facecast
