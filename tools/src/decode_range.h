// Decoding part of an archive: `facecast decode --start S --duration D` and `bench seek`.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "facecast/model/maps.h"
#include "facecast/model/status.h"
#include "facecast/proto/stream.pb.h"

namespace facecast::tools {

/// The part of an archive DecodeArchiveRange decodes (times in seconds from the first frame).
struct DecodeRange {
  /// First frame shown: frame floor(start_s * fps). Default 0 (the whole archive). A start
  /// past the last complete frame is an error.
  double start_s = 0;
  /// > 0: stop after the frames shown in [start_s, start_s + duration_s), i.e. before frame
  /// ceil((start_s + duration_s) * fps). Default 0: to the end.
  double duration_s = 0;
  /// true (default): ArchiveReader::Seek to the keyframe at or before the start (through the
  /// Cues, or a linear scan when the file has none). false: read and decode from frame 0 and
  /// drop the frames before the start (the benchmark's baseline).
  bool seek = true;
  Status Validate() const;
};

/// DecodeArchive (pipeline.h) over `range`: calls `on_frame` for every decoded frame in it.
/// Frames from the keyframe before the start up to the start are decoded (the decoder needs
/// them) but not passed on. With `audio_pcm`, the audio of the frames passed on is decoded
/// into it (interleaved, 48 kHz; the run-up frames' audio primes the Opus decoder and is
/// dropped). `frames` (the count passed on) and `decode_seconds` may be null.
Status DecodeArchiveRange(
    const std::string& archive_path, const DecodeRange& range,
    const std::function<Status(const proto::StreamHeader&, EllipsoidFrame&&)>& on_frame,
    int* frames, double* decode_seconds, std::vector<int16_t>* audio_pcm = nullptr);

}  // namespace facecast::tools
