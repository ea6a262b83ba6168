#include "facecast/codec/framing.h"

#include <cstring>

namespace facecast {

std::vector<uint8_t> FrameMessage(const proto::Envelope& envelope) {
  const size_t size = envelope.ByteSizeLong();
  std::vector<uint8_t> bytes(kFrameLengthBytes + size);
  bytes[0] = static_cast<uint8_t>(size >> 24);
  bytes[1] = static_cast<uint8_t>(size >> 16);
  bytes[2] = static_cast<uint8_t>(size >> 8);
  bytes[3] = static_cast<uint8_t>(size);
  envelope.SerializeWithCachedSizesToArray(bytes.data() + kFrameLengthBytes);
  return bytes;
}

Result<uint32_t> ReadFrameLength(const uint8_t* data, uint32_t max_bytes) {
  const uint32_t length = (static_cast<uint32_t>(data[0]) << 24) |
                          (static_cast<uint32_t>(data[1]) << 16) |
                          (static_cast<uint32_t>(data[2]) << 8) | data[3];
  if (length > max_bytes)
    return InvalidData("message of " + std::to_string(length) + " bytes exceeds the limit of " +
                       std::to_string(max_bytes));
  return length;
}

void EnvelopeParser::Feed(const uint8_t* data, size_t size) {
  if (failed_ || size == 0) return;
  // Compact before growing so the buffer never holds more than one partial message.
  if (consumed_ > 0 && consumed_ == buffer_.size()) {
    buffer_.clear();
    consumed_ = 0;
  } else if (consumed_ > (1u << 16) && consumed_ * 2 > buffer_.size()) {
    buffer_.erase(buffer_.begin(), buffer_.begin() + static_cast<ptrdiff_t>(consumed_));
    consumed_ = 0;
  }
  buffer_.insert(buffer_.end(), data, data + size);
}

Status EnvelopeParser::Next(proto::Envelope* out) {
  if (failed_) return InvalidData("stream is unusable after an earlier framing error");
  const size_t available = buffer_.size() - consumed_;
  if (available < kFrameLengthBytes) return {StatusCode::kNeedMoreInput, "need more bytes"};
  Result<uint32_t> length = ReadFrameLength(buffer_.data() + consumed_, max_bytes_);
  if (!length.ok()) {
    failed_ = true;
    buffer_.clear();
    return length.status();
  }
  if (available < kFrameLengthBytes + *length)
    return {StatusCode::kNeedMoreInput, "need more bytes"};
  const uint8_t* body = buffer_.data() + consumed_ + kFrameLengthBytes;
  if (!out->ParseFromArray(body, static_cast<int>(*length))) {
    failed_ = true;
    buffer_.clear();
    return InvalidData("malformed message body");
  }
  consumed_ += kFrameLengthBytes + *length;
  return Status::Ok();
}

proto::Envelope MakeFrameEnvelope(const EncodedFrame& frame) {
  proto::Envelope envelope;
  proto::FramePacket* packet = envelope.mutable_frame();
  *packet->mutable_header() = frame.header;
  packet->set_displacement(frame.displacement.data(), frame.displacement.size());
  packet->set_texture(frame.texture.data(), frame.texture.size());
  if (!frame.mask.empty()) packet->set_mask(frame.mask.data(), frame.mask.size());
  for (const AudioPacket& audio : frame.audio)
    packet->add_audio(audio.data.data(), audio.data.size());
  return envelope;
}

proto::Envelope MakeHeaderEnvelope(const proto::StreamHeader& header) {
  proto::Envelope envelope;
  *envelope.mutable_stream_header() = header;
  return envelope;
}

EncodedFrame TakeEncodedFrame(proto::FramePacket* packet, uint32_t audio_frame_samples) {
  EncodedFrame frame;
  frame.header = std::move(*packet->mutable_header());
  const std::string& d = packet->displacement();
  const std::string& t = packet->texture();
  frame.displacement.assign(d.begin(), d.end());
  frame.texture.assign(t.begin(), t.end());
  frame.mask.assign(packet->mask().begin(), packet->mask().end());
  frame.audio.reserve(static_cast<size_t>(packet->audio_size()));
  for (int k = 0; k < packet->audio_size(); ++k) {
    const std::string& bytes = packet->audio(k);
    frame.audio.push_back(AudioPacket{std::vector<uint8_t>(bytes.begin(), bytes.end()),
                                      frame.header.audio_pts() + k * int64_t{audio_frame_samples}});
  }
  return frame;
}

}  // namespace facecast
