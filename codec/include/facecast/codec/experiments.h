// Measurements behind design decisions, kept runnable (used by `facecast bench rd`).
#pragma once

#include <cstdint>
#include <vector>

#include "facecast/model/maps.h"
#include "facecast/model/status.h"

namespace facecast {

/// Codes 24-bit packed displacement maps as ordinary RGB video with lossy H.264 (libx264rgb,
/// 4:4:4, constant quality `crf`) and returns the decoded packed maps — the naive path that
/// the windowed lossy mode replaces. `bytes` receives the coded size.
Result<std::vector<ImageRgb8>> CodeNaivePacked(const std::vector<ImageRgb8>& maps, int fps,
                                               double crf, int64_t* bytes);

}  // namespace facecast
