// Live-stream framing: every message is a proto::Envelope preceded by its length as a
// 4-byte big-endian unsigned integer. Shared by the client and the server.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "facecast/codec/encoder.h"
#include "facecast/model/status.h"
#include "facecast/proto/stream.pb.h"

namespace facecast {

/// Default cap on one framed message (bytes, length prefix excluded): 16 MiB.
constexpr uint32_t kDefaultMaxMessageBytes = 16u << 20;
constexpr size_t kFrameLengthBytes = 4;

/// Serialises `envelope` with its length prefix.
std::vector<uint8_t> FrameMessage(const proto::Envelope& envelope);
/// Reads the length prefix at `data`; kInvalidData when it exceeds `max_bytes`.
Result<uint32_t> ReadFrameLength(const uint8_t* data, uint32_t max_bytes);

/// Incremental parser of a byte stream of framed Envelopes. Never buffers more than one
/// message of at most max_bytes.
class EnvelopeParser {
 public:
  explicit EnvelopeParser(uint32_t max_bytes = kDefaultMaxMessageBytes) : max_bytes_(max_bytes) {}
  /// Appends received bytes.
  void Feed(const uint8_t* data, size_t size);
  /// Extracts the next complete message: kOk, kNeedMoreInput, or kInvalidData (oversized
  /// length or unparsable body; the stream cannot be resynchronised after that).
  Status Next(proto::Envelope* out);

 private:
  uint32_t max_bytes_;
  std::vector<uint8_t> buffer_;
  size_t consumed_ = 0;
  bool failed_ = false;
};

/// Conversions between coded frames and their live-stream message.
proto::Envelope MakeFrameEnvelope(const EncodedFrame& frame);
proto::Envelope MakeHeaderEnvelope(const proto::StreamHeader& header);
/// Moves a FramePacket's content into an EncodedFrame. `audio_frame_samples` is the stream
/// header's audio.frame_samples: audio packet k gets pts = header.audio_pts + k * it.
EncodedFrame TakeEncodedFrame(proto::FramePacket* packet, uint32_t audio_frame_samples = 0);

}  // namespace facecast
