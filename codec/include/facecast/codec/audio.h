// The audio track: Opus through libavcodec (libopus encoder, FFmpeg's native decoder).
//
// Audio is always coded at 48 kHz (Opus's own clock); input at any rate is resampled with
// libswresample. Every packet of a stream has the same duration (AudioTrack.frame_samples),
// so a packet's presentation time is FrameHeader.audio_pts + k * frame_samples for the k-th
// packet a frame carries (docs/format.md §4). Packets travel with the video frame in whose
// interval [pts / fps, (pts + 1) / fps) they start, in the archive and on the live stream.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "facecast/model/status.h"
#include "facecast/proto/stream.pb.h"

namespace facecast {

/// Opus's clock: audio timestamps and decoded PCM are at this rate.
inline constexpr int kAudioSampleRateHz = 48000;

/// One coded audio packet.
struct AudioPacket {
  std::vector<uint8_t> data;  ///< one Opus packet
  int64_t pts = 0;            ///< first sample, in 48 kHz samples from the stream start
};

struct AudioEncoderOptions {
  /// Opus target bit rate in bits per second, 6 000 to 510 000. Default 16 000: wideband
  /// speech (the viseme mode's budget is 32 kbit/s with the audio included).
  int bitrate_bps = 16000;
  /// Packet duration in milliseconds: 10, 20, 40 or 60. Default 20.
  int frame_ms = 20;
  /// Tune for speech (Opus "voip" application) rather than music. Default true.
  bool speech = true;
  Status Validate() const;
};

/// Opus encoder: 16-bit PCM at any rate in, packets out, send/receive style.
class AudioEncoder {
 public:
  /// `input_rate_hz` 8 000 to 192 000, `channels` 1 or 2 (interleaved input).
  static Result<std::unique_ptr<AudioEncoder>> Create(int input_rate_hz, int channels,
                                                      const AudioEncoderOptions& options = {});
  virtual ~AudioEncoder() = default;
  /// The track description for StreamHeader.audio (codec, 48 kHz, channels, frame_samples,
  /// OpusHead extradata with the encoder's pre-skip).
  virtual const proto::AudioTrack& track() const = 0;
  /// Queues `frames` sample frames (frames * channels int16 values, borrowed for the call).
  /// A null `pcm` flushes: the rest is padded to a whole packet and drained.
  virtual Status Send(const int16_t* pcm, size_t frames) = 0;
  /// Next packet; kNeedMoreInput when more samples are needed, kEndOfStream after a flush.
  virtual Status Receive(AudioPacket* out) = 0;
};

/// Opus decoder for a validated AudioTrack.
class AudioDecoder {
 public:
  static Result<std::unique_ptr<AudioDecoder>> Create(const proto::AudioTrack& track);
  virtual ~AudioDecoder() = default;
  /// Decodes one packet and appends its samples (interleaved, 48 kHz) to `pcm`. The
  /// encoder's pre-skip is dropped from the start of the stream, so the output lines up
  /// with the encoder's input. kInvalidData for a corrupted packet (the decoder stays
  /// usable).
  virtual Status Decode(const std::vector<uint8_t>& packet, std::vector<int16_t>* pcm) = 0;
};

/// Checks an AudioTrack from an untrusted header: Opus, 48 kHz, 1–2 channels, a packet
/// duration of 10–60 ms, extradata no larger than 1 KiB.
Status ValidateAudioTrack(const proto::AudioTrack& track);

/// Encodes a whole clip (e.g. a WAV file's samples) into packets, flushing at the end.
Result<std::vector<AudioPacket>> EncodeAudioClip(const int16_t* pcm, size_t frames,
                                                 int input_rate_hz, int channels,
                                                 const AudioEncoderOptions& options,
                                                 proto::AudioTrack* track);

/// Index of the video frame (at fps_num / fps_den) a packet starting at `pts` travels with.
int64_t VideoFrameOfAudioPts(int64_t pts, int fps_num, int fps_den);

struct EncodedFrame;

/// Hands every packet to the video frame it travels with (by header.pts, in frames at
/// fps_num / fps_den) and sets that frame's header.audio_pts; packets past the last frame go
/// with the last one. `packets` must be consecutive (pts k * frame_samples). Frames must be
/// in pts order.
Status AttachAudioToFrames(std::vector<AudioPacket> packets, int fps_num, int fps_den,
                           std::vector<EncodedFrame>* frames);

}  // namespace facecast
