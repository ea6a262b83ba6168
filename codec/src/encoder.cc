#include "facecast/codec/encoder.h"

#include <deque>

#include "facecast/capture/proto_convert.h"
#include "video_track.h"

namespace facecast {
namespace {

class FrameEncoderImpl final : public FrameEncoder {
 public:
  FrameEncoderImpl(const StreamParams& params, const EncoderOptions& options,
                   proto::StreamHeader header, av::TrackEncoder displacement,
                   av::TrackEncoder texture)
      : params_(params), options_(options), header_(std::move(header)),
        displacement_(std::move(displacement)), texture_(std::move(texture)) {}

  const proto::StreamHeader& header() const override { return header_; }

  Status SendFrame(const EllipsoidFrame* frame) override {
    if (flushing_) return InvalidArgument("encoder is flushing; no more frames accepted");
    if (!frame) {
      flushing_ = true;
      FACECAST_RETURN_IF_ERROR(displacement_.Send(nullptr, 0, false));
      FACECAST_RETURN_IF_ERROR(texture_.Send(nullptr, 0, false));
      return Drain();
    }
    if (frame->displacement.width != params_.map.width ||
        frame->displacement.height != params_.map.height)
      return InvalidArgument("displacement map is " + std::to_string(frame->displacement.width) +
                             "x" + std::to_string(frame->displacement.height) +
                             ", the stream expects " + std::to_string(params_.map.width) + "x" +
                             std::to_string(params_.map.height));
    if (frame->texture.width != params_.texture_width ||
        frame->texture.height != params_.texture_height)
      return InvalidArgument("texture map size differs from the stream's");
    FACECAST_RETURN_IF_ERROR(frame->ellipsoid.Validate());
    const int64_t pts = next_pts_++;
    const bool keyframe = force_keyframe_ || pts % options_.gop_size == 0;
    force_keyframe_ = false;
    proto::FrameHeader frame_header = MakeFrameHeader(*frame, keyframe);
    frame_header.set_pts(pts);
    pending_headers_.push_back(std::move(frame_header));
    FACECAST_RETURN_IF_ERROR(displacement_.Send(&frame->displacement, pts, keyframe));
    FACECAST_RETURN_IF_ERROR(texture_.Send(&frame->texture, pts, keyframe));
    return Drain();
  }

  Status ReceiveFrame(EncodedFrame* out) override {
    if (displacement_packets_.empty() || texture_packets_.empty() || pending_headers_.empty()) {
      if (flushing_) return EndOfStream();
      return {StatusCode::kNeedMoreInput, "encoder needs more frames"};
    }
    av::TrackPacket& d = displacement_packets_.front();
    av::TrackPacket& t = texture_packets_.front();
    proto::FrameHeader& h = pending_headers_.front();
    if (d.pts != h.pts() || t.pts != h.pts())
      return Internal("encoders returned packets out of order");
    out->header = std::move(h);
    out->header.set_keyframe(d.keyframe && t.keyframe);
    out->displacement = std::move(d.data);
    out->texture = std::move(t.data);
    displacement_packets_.pop_front();
    texture_packets_.pop_front();
    pending_headers_.pop_front();
    return Status::Ok();
  }

  void RequestKeyframe() override { force_keyframe_ = true; }

 private:
  Status Drain() {
    FACECAST_RETURN_IF_ERROR(displacement_.Drain(&displacement_packets_));
    return texture_.Drain(&texture_packets_);
  }

  StreamParams params_;
  EncoderOptions options_;
  proto::StreamHeader header_;
  av::TrackEncoder displacement_, texture_;
  std::deque<av::TrackPacket> displacement_packets_, texture_packets_;
  std::deque<proto::FrameHeader> pending_headers_;
  int64_t next_pts_ = 0;
  bool force_keyframe_ = false;
  bool flushing_ = false;
};

}  // namespace

Result<std::unique_ptr<FrameEncoder>> FrameEncoder::Create(const StreamParams& params,
                                                           const EncoderOptions& options) {
  FACECAST_RETURN_IF_ERROR(params.Validate());
  FACECAST_RETURN_IF_ERROR(options.Validate());
  proto::StreamHeader header = MakeStreamHeader(params, options);
  Result<av::TrackEncoder> displacement =
      av::TrackEncoder::Open(options.displacement_codec, params.map.width, params.map.height,
                             options, params.frame_rate_num, params.frame_rate_den,
                             header.mutable_displacement());
  if (!displacement.ok()) return displacement.status().WithContext("displacement track");
  Result<av::TrackEncoder> texture =
      av::TrackEncoder::Open(options.texture_codec, params.texture_width, params.texture_height,
                             options, params.frame_rate_num, params.frame_rate_den,
                             header.mutable_texture());
  if (!texture.ok()) return texture.status().WithContext("texture track");
  return std::unique_ptr<FrameEncoder>(new FrameEncoderImpl(
      params, options, std::move(header), std::move(*displacement), std::move(*texture)));
}

}  // namespace facecast
