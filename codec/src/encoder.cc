#include "facecast/codec/encoder.h"

#include <cmath>
#include <deque>
#include <optional>

#include "facecast/capture/proto_convert.h"
#include "facecast/codec/decoder.h"
#include "pictures.h"
#include "video_track.h"

namespace facecast {
namespace {

// Bits a frame's header costs on the wire, taken out of the video budget.
constexpr int64_t kMetadataBitsPerFrame = 8 * 100;

class FrameEncoderImpl final : public FrameEncoder {
 public:
  Status Init(const StreamParams& params, const EncoderOptions& options) {
    params_ = params;
    options_ = options;
    quantiser_ = DisplacementQuantiser(params.range_mm);
    return Status::Ok();
  }

  const proto::StreamHeader& header() const override { return header_; }
  EncoderStats stats() const override { return stats_; }

  // Opens the track encoders; in lossy mode with an automatic window this waits for the
  // first frame, whose valid range sets the window.
  Status OpenTracks(const EllipsoidFrame* first) {
    double window_min = options_.window_min_mm, window_max = options_.window_max_mm;
    if (!options_.lossless && window_min == 0 && window_max == 0) {
      double lo = 1e300, hi = -1e300;
      for (size_t k = 0; k < first->displacement.pixels.size(); k += 3) {
        const uint32_t code = PackedCode(&first->displacement.pixels[k]);
        if (!code) continue;
        lo = std::min(lo, quantiser_.Distance(code));
        hi = std::max(hi, quantiser_.Distance(code));
      }
      if (lo > hi) return InvalidArgument("the first frame has no valid displacement to set the "
                                          "lossy window from; give the window explicitly");
      const double margin = std::max(0.2 * (hi - lo), 5.0);
      window_min = std::max(0.0, std::floor(lo - margin));
      window_max = std::min(params_.range_mm, std::ceil(hi + margin));
    }
    header_ = MakeStreamHeader(params_, options_, window_min, window_max);
    window_ = {window_min, window_max, options_.displacement_bits};
    const int64_t frames_per_second_num = params_.frame_rate_num, den = params_.frame_rate_den;
    av::TrackRate displacement_rate{options_.lossless, 0, options_.displacement_crf};
    av::TrackRate texture_rate{options_.lossless, 0, options_.texture_crf};
    if (!options_.lossless && options_.bitrate_bps > 0) {
      const int64_t metadata = kMetadataBitsPerFrame * frames_per_second_num / den;
      const int64_t video = options_.bitrate_bps - metadata;
      if (video < 10000)
        return InvalidArgument("bit rate too low: the frame headers alone need " +
                               std::to_string(metadata / 1000) + " kbit/s");
      displacement_rate.bitrate_bps = static_cast<int64_t>(video * options_.displacement_share);
      texture_rate.bitrate_bps = video - displacement_rate.bitrate_bps;
      if (options_.max_error_mm > 0) displacement_rate.bitrate_bps = 0;  // the bound rules
    }
    auto open = [&](VideoCodec codec, const av::TrackRate& rate, proto::VideoTrack* track,
                    const char* name) -> Result<av::TrackEncoder> {
      Result<av::TrackEncoder> encoder = av::TrackEncoder::Open(
          codec, options_, rate, params_.frame_rate_num, params_.frame_rate_den, track);
      if (!encoder.ok()) return encoder.status().WithContext(std::string(name) + " track");
      return encoder;
    };
    Result<av::TrackEncoder> d = open(options_.displacement_codec, displacement_rate,
                                      header_.mutable_displacement(), "displacement");
    if (!d.ok()) return d.status();
    Result<av::TrackEncoder> t =
        open(options_.texture_codec, texture_rate, header_.mutable_texture(), "texture");
    if (!t.ok()) return t.status();
    displacement_ = std::move(*d);
    texture_ = std::move(*t);
    if (!options_.lossless) {
      Result<av::TrackEncoder> m = open(VideoCodec::kH264, av::TrackRate{true, 0, 0},
                                        header_.mutable_mask(), "mask");
      if (!m.ok()) return m.status();
      mask_ = std::move(*m);
      if (options_.max_error_mm > 0) {
        // A decoder of our own displacement track closes the loop on the error bound.
        Result<av::TrackDecoder> check = av::TrackDecoder::Open(header_.displacement());
        if (!check.ok()) return check.status();
        check_ = std::move(*check);
        crf_ = options_.displacement_crf;
      }
    }
    opened_ = true;
    return Status::Ok();
  }

  Status SendFrame(const EllipsoidFrame* frame) override {
    if (flushing_) return InvalidArgument("encoder is flushing; no more frames accepted");
    if (!frame) {
      flushing_ = true;
      if (!opened_) return Status::Ok();
      FACECAST_RETURN_IF_ERROR(displacement_->Flush());
      FACECAST_RETURN_IF_ERROR(texture_->Flush());
      if (mask_) FACECAST_RETURN_IF_ERROR(mask_->Flush());
      return Drain();
    }
    if (frame->displacement.width != params_.map.width ||
        frame->displacement.height != params_.map.height ||
        frame->displacement.pixels.size() != static_cast<size_t>(params_.map.width) * params_.map.height * 3)
      return InvalidArgument("displacement map is " + std::to_string(frame->displacement.width) +
                             "x" + std::to_string(frame->displacement.height) +
                             ", the stream expects " + std::to_string(params_.map.width) + "x" +
                             std::to_string(params_.map.height));
    if (frame->texture.width != params_.texture_width ||
        frame->texture.height != params_.texture_height ||
        frame->texture.pixels.size() != static_cast<size_t>(params_.texture_width) * params_.texture_height * 3)
      return InvalidArgument("texture map size differs from the stream's");
    FACECAST_RETURN_IF_ERROR(frame->ellipsoid.Validate());
    if (!opened_) FACECAST_RETURN_IF_ERROR(OpenTracks(frame));
    const int64_t pts = next_pts_++;
    const bool keyframe = force_keyframe_ || pts % options_.gop_size == 0;
    force_keyframe_ = false;
    proto::FrameHeader frame_header = MakeFrameHeader(*frame, keyframe, !options_.lossless);
    frame_header.set_pts(pts);
    if (options_.lossless) {
      // Lossless decoding is bit-exact, so the decoder can check every picture it outputs.
      frame_header.set_has_crc32(true);
      frame_header.set_displacement_crc32(PictureCrc32(frame->displacement));
      frame_header.set_texture_crc32(PictureCrc32(frame->texture));
    }
    pending_headers_.push_back(std::move(frame_header));
    if (options_.lossless) {
      FACECAST_RETURN_IF_ERROR(displacement_->Send(
          [&](AVFrame* f) { return av::FillFrameFromRgb(frame->displacement, f); }, pts, keyframe));
      FACECAST_RETURN_IF_ERROR(texture_->Send(
          [&](AVFrame* f) { return av::FillFrameFromRgb(frame->texture, f); }, pts, keyframe));
    } else {
      FACECAST_RETURN_IF_ERROR(displacement_->Send(
          [&](AVFrame* f) {
            return av::FillWindowedDisplacement(frame->displacement, quantiser_, window_, f);
          },
          pts, keyframe));
      FACECAST_RETURN_IF_ERROR(texture_->Send(
          [&](AVFrame* f) { return colour_.RgbToFrame(frame->texture, f); }, pts, keyframe));
      FACECAST_RETURN_IF_ERROR(mask_->Send(
          [&](AVFrame* f) { return av::FillMask(frame->displacement, f); }, pts, keyframe));
      if (check_) sources_.push_back(frame->displacement);
    }
    return Drain();
  }

  Status ReceiveFrame(EncodedFrame* out) override {
    const bool ready = !displacement_packets_.empty() && !texture_packets_.empty() &&
                       !pending_headers_.empty() && (!mask_ || !mask_packets_.empty());
    if (!ready) {
      if (flushing_) return EndOfStream();
      return {StatusCode::kNeedMoreInput, "encoder needs more frames"};
    }
    av::TrackPacket& d = displacement_packets_.front();
    av::TrackPacket& t = texture_packets_.front();
    proto::FrameHeader& h = pending_headers_.front();
    if (d.pts != h.pts() || t.pts != h.pts() || (mask_ && mask_packets_.front().pts != h.pts()))
      return Internal("encoders returned packets out of order");
    bool keyframe = d.keyframe && t.keyframe;
    if (mask_) {
      keyframe = keyframe && mask_packets_.front().keyframe;
      out->mask = std::move(mask_packets_.front().data);
      mask_packets_.pop_front();
    } else {
      out->mask.clear();
    }
    out->header = std::move(h);
    out->header.set_keyframe(keyframe);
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
    const size_t before = displacement_packets_.size();
    FACECAST_RETURN_IF_ERROR(displacement_->Drain(&displacement_packets_));
    if (check_) {
      for (size_t k = before; k < displacement_packets_.size(); ++k)
        FACECAST_RETURN_IF_ERROR(SteerQuality(displacement_packets_[k]));
    }
    FACECAST_RETURN_IF_ERROR(texture_->Drain(&texture_packets_));
    if (mask_) FACECAST_RETURN_IF_ERROR(mask_->Drain(&mask_packets_));
    return Status::Ok();
  }

  // Error-bound mode: decode the packet just produced, measure its RMS displacement error
  // against the source over valid pixels, and move the quality factor for the next frames.
  Status SteerQuality(const av::TrackPacket& packet) {
    FACECAST_RETURN_IF_ERROR(check_->Send(packet.data, packet.pts, packet.keyframe));
    const AVFrame* picture = nullptr;
    int64_t pts = 0;
    FACECAST_RETURN_IF_ERROR(check_->Receive(&picture, &pts));
    if (sources_.empty()) return Internal("error-bound check without a source frame");
    const ImageRgb8 source = std::move(sources_.front());
    sources_.pop_front();
    const double step = window_.step_mm();
    double sum = 0;
    int64_t count = 0;
    for (int y = 0; y < source.height; ++y) {
      const uint8_t* row = picture->data[0] + static_cast<ptrdiff_t>(y) * picture->linesize[0];
      for (int x = 0; x < source.width; ++x) {
        const uint32_t code = PackedCode(source.At(x, y));
        if (!code) continue;
        const uint32_t sample = av::LumaBits(picture->format) == 8
                                    ? row[x]
                                    : (row[2 * x] | (static_cast<uint32_t>(row[2 * x + 1]) << 8));
        const double e = window_.min_mm + sample * step - quantiser_.Distance(code);
        sum += e * e;
        ++count;
      }
    }
    const double rms = count ? std::sqrt(sum / count) : 0;
    stats_.last_displacement_rms_mm = rms;
    if (rms > options_.max_error_mm) ++stats_.frames_over_bound;
    // Proportional steering in CRF steps: 6 CRF halve or double the error roughly.
    const double ratio = rms > 0 ? options_.max_error_mm / rms : 2.0;
    double next = crf_;
    if (ratio < 1.0) next -= std::min(6.0, 6.0 * std::log2(1.0 / ratio) + 1.0);
    else if (ratio > 1.25) next += std::min(1.0, 6.0 * std::log2(ratio / 1.15));
    next = std::clamp(next, 0.0, 51.0);
    if (std::abs(next - crf_) >= 0.25) {
      crf_ = next;
      FACECAST_RETURN_IF_ERROR(displacement_->SetCrf(crf_));
    }
    stats_.displacement_crf = crf_;
    return Status::Ok();
  }

  StreamParams params_;
  EncoderOptions options_;
  DisplacementQuantiser quantiser_;
  proto::StreamHeader header_;
  av::DisplacementWindow window_;
  std::optional<av::TrackEncoder> displacement_, texture_, mask_;
  std::optional<av::TrackDecoder> check_;
  av::ColourConverter colour_;
  std::deque<av::TrackPacket> displacement_packets_, texture_packets_, mask_packets_;
  std::deque<proto::FrameHeader> pending_headers_;
  std::deque<ImageRgb8> sources_;
  EncoderStats stats_;
  double crf_ = 0;
  int64_t next_pts_ = 0;
  bool opened_ = false;
  bool force_keyframe_ = false;
  bool flushing_ = false;
};

}  // namespace

Result<std::unique_ptr<FrameEncoder>> FrameEncoder::Create(const StreamParams& params,
                                                           const EncoderOptions& options) {
  FACECAST_RETURN_IF_ERROR(params.Validate());
  FACECAST_RETURN_IF_ERROR(options.Validate());
  if (options.max_error_mm > 0 && options.displacement_codec != VideoCodec::kH264)
    return Unsupported("the error bound steers x264; use --displacement-codec x264");
  auto encoder = std::make_unique<FrameEncoderImpl>();
  FACECAST_RETURN_IF_ERROR(encoder->Init(params, options));
  // Lossless streams and explicit windows open at once, so header() is complete now.
  const bool automatic_window =
      !options.lossless && options.window_min_mm == 0 && options.window_max_mm == 0;
  if (!automatic_window) FACECAST_RETURN_IF_ERROR(encoder->OpenTracks(nullptr));
  return std::unique_ptr<FrameEncoder>(std::move(encoder));
}

}  // namespace facecast
