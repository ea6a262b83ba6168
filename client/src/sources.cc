#include "facecast/client/sources.h"

#include <cmath>
#include <cstdint>

#include "facecast/capture/procedural_head.h"
#include "facecast/codec/archive.h"
#include "facecast/codec/encoder.h"
#include "facecast/codec/framing.h"
#include "facecast/codec/options.h"

namespace facecast::client {
namespace {

/// The frame message of a coded frame.
proto::FramePacket PacketOf(const EncodedFrame& frame) {
  proto::Envelope envelope = MakeFrameEnvelope(frame);
  return std::move(*envelope.mutable_frame());
}

class LiveHeadSource final : public FrameSource {
 public:
  LiveHeadSource(const ProceduralHeadOptions& options, std::unique_ptr<FrameEncoder> encoder)
      : head_(options), encoder_(std::move(encoder)) {}
  const proto::StreamHeader& header() const override { return encoder_->header(); }

  Status Next(bool keyframe_wanted, std::vector<proto::FramePacket>* out) override {
    if (keyframe_wanted) encoder_->RequestKeyframe();
    EllipsoidFrame frame = head_.Frame(next_++);
    FACECAST_RETURN_IF_ERROR(encoder_->SendFrame(&frame));
    Drain(out);
    return Status::Ok();
  }

  Status Flush(std::vector<proto::FramePacket>* out) override {
    FACECAST_RETURN_IF_ERROR(encoder_->SendFrame(nullptr));
    Drain(out);
    return Status::Ok();
  }

 private:
  void Drain(std::vector<proto::FramePacket>* out) {
    EncodedFrame coded;
    while (encoder_->ReceiveFrame(&coded).ok()) out->push_back(PacketOf(coded));
  }

  ProceduralHead head_;
  std::unique_ptr<FrameEncoder> encoder_;
  uint32_t next_ = 0;
};

class ArchiveSource final : public FrameSource {
 public:
  explicit ArchiveSource(std::unique_ptr<ArchiveReader> reader) : reader_(std::move(reader)) {}
  const proto::StreamHeader& header() const override { return reader_->header(); }
  bool makes_keyframes() const override { return false; }
  const char* end_reason() const override { return "end of archive"; }

  Status Next(bool /*keyframe_wanted*/, std::vector<proto::FramePacket>* out) override {
    EncodedFrame coded;
    FACECAST_RETURN_IF_ERROR(reader_->Read(&coded));
    out->push_back(PacketOf(coded));
    return Status::Ok();
  }

 private:
  std::unique_ptr<ArchiveReader> reader_;
};

class VisemeSource final : public FrameSource {
 public:
  explicit VisemeSource(std::unique_ptr<VisemeStreamSource> visemes)
      : visemes_(std::move(visemes)) {}
  const proto::StreamHeader& header() const override { return visemes_->header(); }

  Status Next(bool keyframe_wanted, std::vector<proto::FramePacket>* out) override {
    Result<proto::FramePacket> packet = visemes_->Next(keyframe_wanted);
    if (!packet.ok()) return packet.status();
    out->push_back(std::move(*packet));
    return Status::Ok();
  }

 private:
  std::unique_ptr<VisemeStreamSource> visemes_;
};

}  // namespace

double FrameSource::frame_rate() const {
  const proto::StreamHeader& h = header();
  if (h.frame_rate().num() > 0 && h.frame_rate().den() > 0)
    return static_cast<double>(h.frame_rate().num()) / h.frame_rate().den();
  return 25.0;
}

Result<std::unique_ptr<FrameSource>> MakeLiveHeadSource() {
  ProceduralHeadOptions head;
  FACECAST_RETURN_IF_ERROR(head.Validate());
  StreamParams params;
  params.map = head.map;
  params.range_mm = head.range_mm;
  params.texture_width = head.texture_width;
  params.texture_height = head.texture_height;
  params.frame_rate_num = static_cast<int>(std::lround(head.frame_rate));
  params.frame_rate_den = 1;
  Result<std::unique_ptr<FrameEncoder>> encoder = FrameEncoder::Create(params, EncoderOptions());
  if (!encoder.ok()) return encoder.status();
  return std::unique_ptr<FrameSource>(new LiveHeadSource(head, std::move(*encoder)));
}

Result<std::unique_ptr<FrameSource>> MakeArchiveSource(const std::string& path) {
  Result<std::unique_ptr<ArchiveReader>> reader = ArchiveReader::Open(path);
  if (!reader.ok()) return reader.status();
  return std::unique_ptr<FrameSource>(new ArchiveSource(std::move(*reader)));
}

std::unique_ptr<FrameSource> MakeVisemeSource(std::unique_ptr<VisemeStreamSource> visemes) {
  return std::make_unique<VisemeSource>(std::move(visemes));
}

}  // namespace facecast::client
