#include "facecast/client/sources.h"

#include <cmath>
#include <cstdint>
#include <memory>
#include <string>
#include <utility>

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

class LiveSource final : public FrameSource {
 public:
  LiveSource(FrameProducer producer, std::unique_ptr<FrameEncoder> encoder,
             const EncoderOptions& options)
      : producer_(std::move(producer)), encoder_(std::move(encoder)), options_(options) {}
  const proto::StreamHeader& header() const override { return encoder_->header(); }
  std::string QualityNote() const override {
    return QualityShortfallNote(options_, encoder_->stats(), frame_rate());
  }

  // Codes frame 0 ahead: a lossy encoder completes its header (the displacement window) from
  // the first frame, and the header goes out before any frame.
  Status Prime() {
    primed_ = true;
    return Produce(&pending_);
  }

  Status Next(bool keyframe_wanted, std::vector<proto::FramePacket>* out) override {
    if (primed_) {  // frame 0 is coded already (and is a keyframe)
      primed_ = false;
      for (proto::FramePacket& packet : pending_) out->push_back(std::move(packet));
      pending_.clear();
      return Status::Ok();
    }
    if (keyframe_wanted) encoder_->RequestKeyframe();
    return Produce(out);
  }

  Status Flush(std::vector<proto::FramePacket>* out) override {
    FACECAST_RETURN_IF_ERROR(encoder_->SendFrame(nullptr));
    Drain(out);
    return Status::Ok();
  }

 private:
  Status Produce(std::vector<proto::FramePacket>* out) {
    Result<EllipsoidFrame> frame = producer_(next_);
    if (!frame.ok()) return frame.status().WithContext("frame " + std::to_string(next_));
    ++next_;
    FACECAST_RETURN_IF_ERROR(encoder_->SendFrame(&*frame));
    Drain(out);
    return Status::Ok();
  }

  void Drain(std::vector<proto::FramePacket>* out) {
    EncodedFrame coded;
    while (encoder_->ReceiveFrame(&coded).ok()) out->push_back(PacketOf(coded));
  }

  FrameProducer producer_;
  std::unique_ptr<FrameEncoder> encoder_;
  EncoderOptions options_;
  uint32_t next_ = 0;
  bool primed_ = false;
  std::vector<proto::FramePacket> pending_;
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

Result<std::unique_ptr<FrameSource>> MakeLiveSource(const StreamParams& params,
                                                    const EncoderOptions& encoder,
                                                    FrameProducer producer) {
  if (!producer) return InvalidArgument("live source without a frame producer");
  Result<std::unique_ptr<FrameEncoder>> coder = FrameEncoder::Create(params, encoder);
  if (!coder.ok()) return coder.status();
  auto source = std::make_unique<LiveSource>(std::move(producer), std::move(*coder), encoder);
  FACECAST_RETURN_IF_ERROR(source->Prime());
  return std::unique_ptr<FrameSource>(std::move(source));
}

Result<std::unique_ptr<FrameSource>> MakeLiveHeadSource(const EncoderOptions& encoder) {
  ProceduralHeadOptions head;
  FACECAST_RETURN_IF_ERROR(head.Validate());
  StreamParams params;
  params.map = head.map;
  params.range_mm = head.range_mm;
  params.texture_width = head.texture_width;
  params.texture_height = head.texture_height;
  params.frame_rate_num = static_cast<int>(std::lround(head.frame_rate));
  params.frame_rate_den = 1;
  auto generator = std::make_shared<const ProceduralHead>(head);
  return MakeLiveSource(params, encoder, [generator](uint32_t index) -> Result<EllipsoidFrame> {
    return generator->Frame(index);
  });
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
