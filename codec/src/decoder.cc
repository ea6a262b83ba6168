#include "facecast/codec/decoder.h"

#include <deque>
#include <map>

#include "facecast/capture/proto_convert.h"
#include "facecast/codec/options.h"
#include "video_track.h"

namespace facecast {
namespace {

// Frames decoded but not yet received are bounded: intra/low-delay streams have at most
// one in flight; a hostile stream cannot make the decoder hoard pictures.
constexpr size_t kMaxQueuedFrames = 16;

class FrameDecoderImpl final : public FrameDecoder {
 public:
  FrameDecoderImpl(av::TrackDecoder displacement, av::TrackDecoder texture)
      : displacement_(std::move(displacement)), texture_(std::move(texture)) {}

  Status SendFrame(const EncodedFrame& frame) override {
    EllipsoidFrame meta;
    FACECAST_RETURN_IF_ERROR(ApplyFrameHeader(frame.header, &meta));
    const int64_t pts = frame.header.pts();
    if (headers_.size() >= kMaxQueuedFrames) headers_.erase(headers_.begin());
    headers_[pts] = std::move(meta);
    Status d = displacement_.Send(frame.displacement, pts, frame.header.keyframe());
    Status t = texture_.Send(frame.texture, pts, frame.header.keyframe());
    Status collected = Collect();
    if (!d.ok()) return d.WithContext("displacement track");
    if (!t.ok()) return t.WithContext("texture track");
    return collected;
  }

  Status ReceiveFrame(EllipsoidFrame* out) override {
    while (!displacement_images_.empty() && !texture_images_.empty()) {
      auto& [dpts, dimage] = displacement_images_.front();
      auto& [tpts, timage] = texture_images_.front();
      // A picture lost to corruption on one track leaves its partner unmatched: drop the
      // older one.
      if (dpts != tpts) {
        if (dpts < tpts) displacement_images_.pop_front(); else texture_images_.pop_front();
        continue;
      }
      auto header = headers_.find(dpts);
      if (header == headers_.end()) {
        displacement_images_.pop_front();
        texture_images_.pop_front();
        continue;
      }
      *out = std::move(header->second);
      out->displacement = std::move(dimage);
      out->texture = std::move(timage);
      headers_.erase(headers_.begin(), std::next(header));
      displacement_images_.pop_front();
      texture_images_.pop_front();
      return Status::Ok();
    }
    return {StatusCode::kNeedMoreInput, "decoder needs more input"};
  }

 private:
  static Status CollectTrack(av::TrackDecoder* decoder,
                             std::deque<std::pair<int64_t, ImageRgb8>>* images) {
    for (;;) {
      ImageRgb8 image;
      int64_t pts = 0;
      Status status = decoder->Receive(&image, &pts);
      if (status.code() == StatusCode::kNeedMoreInput) return Status::Ok();
      if (!status.ok()) return status;
      if (images->size() >= kMaxQueuedFrames) images->pop_front();
      images->emplace_back(pts, std::move(image));
    }
  }
  Status Collect() {
    Status d = CollectTrack(&displacement_, &displacement_images_);
    Status t = CollectTrack(&texture_, &texture_images_);
    if (!d.ok()) return d.WithContext("displacement track");
    return t.WithContext("texture track");
  }

  av::TrackDecoder displacement_, texture_;
  std::map<int64_t, EllipsoidFrame> headers_;
  std::deque<std::pair<int64_t, ImageRgb8>> displacement_images_, texture_images_;
};

}  // namespace

Result<std::unique_ptr<FrameDecoder>> FrameDecoder::Create(const proto::StreamHeader& header) {
  FACECAST_RETURN_IF_ERROR(ValidateStreamHeader(header));
  Result<av::TrackDecoder> displacement = av::TrackDecoder::Open(header.displacement());
  if (!displacement.ok()) return displacement.status().WithContext("displacement track");
  Result<av::TrackDecoder> texture = av::TrackDecoder::Open(header.texture());
  if (!texture.ok()) return texture.status().WithContext("texture track");
  return std::unique_ptr<FrameDecoder>(
      new FrameDecoderImpl(std::move(*displacement), std::move(*texture)));
}

}  // namespace facecast
