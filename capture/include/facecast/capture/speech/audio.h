// Audio clips for the speech front-end (thesis §6.1): reading any audio file that FFmpeg's
// libavformat understands (WAV, FLAC, Ogg/Opus, MP3, the audio track of a Matroska file, ...),
// down-mixed and resampled with libswresample to mono at a chosen rate (16 kHz for
// PocketSphinx), and writing 16-bit PCM WAV files.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "facecast/model/status.h"

namespace facecast {

/// Mono 16-bit PCM audio. Owns its samples.
struct AudioClip {
  std::vector<int16_t> samples;  ///< one channel, full scale = ±32767
  int sample_rate_hz = 16000;    ///< samples per second, > 0

  /// Length of the clip in seconds.
  double DurationSeconds() const {
    return sample_rate_hz > 0 ? static_cast<double>(samples.size()) / sample_rate_hz : 0.0;
  }
  /// The samples as floats in [-1, 1] (divided by 32768).
  std::vector<float> ToFloat() const;
};

/// The sample rate PocketSphinx's en-us acoustic model expects.
inline constexpr int kSpeechSampleRateHz = 16000;

/// How ReadAudioFile / ReadAudioMemory decode and convert.
struct AudioReadOptions {
  /// Output rate in Hz; the input is resampled to it. Default 16000 (PocketSphinx).
  int target_rate_hz = kSpeechSampleRateHz;
  /// Longest clip accepted, seconds; longer input fails with kResourceExhausted before more
  /// than this much is held in memory. Default 600 s (10 min, 19 MB at 16 kHz).
  double max_duration_s = 600.0;
  /// Largest input accepted, bytes (files and memory buffers). Default 1 GiB.
  int64_t max_input_bytes = int64_t{1} << 30;
  /// libavformat demuxer name to force ("wav"); empty = probe the content. Default empty.
  std::string format;

  /// kInvalidArgument when a field is out of range (rate outside 1000..192000 Hz,
  /// duration not in (0, 86400], non-positive byte cap).
  Status Validate() const;
};

/// Reads the first audio stream of the file at `path`, mixes it down to mono and resamples
/// it to options.target_rate_hz. Errors: kIoError (cannot open), kInvalidData (not audio,
/// truncated or corrupted beyond decoding, no samples), kResourceExhausted (over the caps).
Result<AudioClip> ReadAudioFile(const std::string& path, const AudioReadOptions& options = {});

/// Same as ReadAudioFile for a file held in memory (`data` is borrowed for the call only).
Result<AudioClip> ReadAudioMemory(const uint8_t* data, size_t size,
                                  const AudioReadOptions& options = {});

/// Resamples a clip to `rate_hz` with libswresample (returns a copy when the rate matches).
Result<AudioClip> ResampleAudio(const AudioClip& clip, int rate_hz);

/// The clip as a canonical 44-byte-header RIFF/WAVE file, 16-bit PCM mono.
std::vector<uint8_t> EncodeWav(const AudioClip& clip);

/// Writes EncodeWav(clip) to `path` (replacing it). kIoError on failure.
Status WriteWav(const std::string& path, const AudioClip& clip);

/// Simple level statistics used to flag unusable audio.
struct AudioLevels {
  double rms = 0.0;               ///< RMS of the samples, full scale = 1
  double peak = 0.0;              ///< largest |sample|, full scale = 1
  double clipped_fraction = 0.0;  ///< fraction of samples at or within 1% of full scale
};
AudioLevels MeasureLevels(const AudioClip& clip);

}  // namespace facecast
