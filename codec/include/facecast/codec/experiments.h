// Measurements behind design decisions, kept runnable (used by `facecast bench rd`).
#pragma once

#include <cstdint>
#include <vector>

#include "facecast/codec/options.h"
#include "facecast/model/maps.h"
#include "facecast/model/status.h"

namespace facecast {

/// Codes 24-bit packed displacement maps as ordinary RGB video with lossy H.264 (libx264rgb,
/// 4:4:4, constant quality `crf`) and returns the decoded packed maps — the naive path that
/// the windowed lossy mode replaces. `bytes` receives the coded size.
Result<std::vector<ImageRgb8>> CodeNaivePacked(const std::vector<ImageRgb8>& maps, int fps,
                                               double crf, int64_t* bytes);

/// What coding a sequence of validity masks cost (docs/mask-coding.md, `facecast bench mask`).
struct MaskCodingResult {
  int64_t bytes = 0;           ///< all packets
  int64_t keyframe_bytes = 0;  ///< the first packet
  double encode_ms = 0;        ///< thread CPU time per frame, encoder
  double decode_ms = 0;        ///< thread CPU time per frame, decoder
  bool exact = false;          ///< every decoded mask equals its input
};

/// Codes `masks` (width * height bytes each, nonzero = measured) with `codec` as the lossy
/// encoder would (keyframe every `gop` frames; `temporal` and `typical_prediction` apply to
/// the bi-level coder), decodes them again and compares.
Result<MaskCodingResult> MeasureMaskCoding(const std::vector<std::vector<uint8_t>>& masks,
                                           int width, int height, MaskCodec codec, bool temporal,
                                           bool typical_prediction, int gop, int fps);

}  // namespace facecast
