#include "facecast/codec/encoder.h"

#include <cmath>
#include <deque>
#include <limits>
#include <optional>

#include "bilevel_mask.h"
#include "facecast/codec/decoder.h"
#include "facecast/codec/frame_header.h"
#include "facecast/model/metrics.h"
#include "facecast/model/proto_geometry.h"
#include "pictures.h"
#include "video_track.h"

namespace facecast {
namespace {

// Bits a frame's header costs on the wire, taken out of the video budget when x265's own
// rate control runs (the closed loop measures them instead).
constexpr int64_t kMetadataBitsPerFrame = 8 * 100;
// Displacement share when the split is automatic but cannot be steered (x265).
constexpr double kX265Share = 0.25;
constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
// Closed loop: frames over which a debt is repaid, the largest CRF change per frame, the
// finest CRF used, the probe CRF of the trial coding, the keyframe size the first frame
// aims at (in per-frame budgets) and the texture's PSNR slope (dB per CRF step).
constexpr double kDebtFrames = 8;
// The loop aims this much below the target so that a stream cut short (its last debt not
// yet repaid) still stays within it.
constexpr double kTargetFraction = 0.96;
// The automatic split measures the texture PSNR on every kPsnrInterval-th inter frame.
constexpr int kPsnrInterval = 2;
constexpr double kMaxCrfStep = 3;
constexpr double kMinCrf = 4;
constexpr double kProbeCrf = 26;
constexpr double kKeyframeBudgets = 4;
constexpr double kDbPerCrf = 0.33;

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
      if (lo > hi)
        return InvalidArgument(
            "the first frame has no valid displacement to set the "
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
    const bool steerable = options_.displacement_codec == VideoCodec::kH264 &&
                           options_.texture_codec == VideoCodec::kH264;
    if (!options_.lossless && options_.bitrate_bps > 0) {
      const int64_t metadata = kMetadataBitsPerFrame * frames_per_second_num / den;
      const int64_t video = options_.bitrate_bps - metadata;
      if (video < 10000)
        return InvalidArgument("bit rate too low: the frame headers alone need " +
                               std::to_string(metadata / 1000) + " kbit/s");
      if (steerable) {
        // Closed loop (x264): both tracks run constant quality, re-set before every frame.
        rate_loop_ = true;
        budget_bits_ = kTargetFraction * static_cast<double>(options_.bitrate_bps) * den /
                       frames_per_second_num;
        psnr_loop_ = options_.displacement_share == 0;
        // The first frame's trial coding sets both CRFs (SendFrame) before it is coded.
        crf_ = options_.displacement_crf;
        texture_crf_ = options_.texture_crf;
      } else {
        const double share =
            options_.displacement_share > 0 ? options_.displacement_share : kX265Share;
        displacement_rate.bitrate_bps = static_cast<int64_t>(video * share);
        texture_rate.bitrate_bps = video - displacement_rate.bitrate_bps;
      }
      if (options_.max_error_mm > 0) {  // the bound rules the displacement track
        displacement_rate.bitrate_bps = 0;
        displacement_rate.crf = options_.displacement_crf;
      }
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
      has_mask_ = true;
      if (options_.mask_codec == MaskCodec::kBilevel) {
        bilevel_.emplace(
            bilevel::MaskCoderOptions{options_.mask_temporal, options_.mask_typical_prediction});
      } else {
        Result<av::TrackEncoder> m =
            open(options_.mask_codec == MaskCodec::kFfv1 ? VideoCodec::kFfv1 : VideoCodec::kH264,
                 av::TrackRate{true, 0, 0}, header_.mutable_mask(), "mask");
        if (!m.ok()) return m.status();
        mask_ = std::move(*m);
      }
      if (options_.max_error_mm > 0) {
        // A decoder of our own displacement track closes the loop on the error bound.
        Result<av::TrackDecoder> check = av::TrackDecoder::Open(header_.displacement());
        if (!check.ok()) return check.status();
        check_ = std::move(*check);
        crf_ = options_.displacement_crf;
      }
      if (psnr_loop_) {
        // A decoder of our own texture track measures the PSNR the split is steered by.
        Result<av::TrackDecoder> check = av::TrackDecoder::Open(header_.texture());
        if (!check.ok()) return check.status();
        texture_check_ = std::move(*check);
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
        frame->displacement.pixels.size() !=
            static_cast<size_t>(params_.map.width) * params_.map.height * 3)
      return InvalidArgument("displacement map is " + std::to_string(frame->displacement.width) +
                             "x" + std::to_string(frame->displacement.height) +
                             ", the stream expects " + std::to_string(params_.map.width) + "x" +
                             std::to_string(params_.map.height));
    if (frame->texture.width != params_.texture_width ||
        frame->texture.height != params_.texture_height ||
        frame->texture.pixels.size() !=
            static_cast<size_t>(params_.texture_width) * params_.texture_height * 3)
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
    if (rate_loop_) {
      stats_.bits_spent += 8 * static_cast<int64_t>(frame_header.ByteSizeLong());
      header_bits_ += 8 * static_cast<double>(frame_header.ByteSizeLong());
      if (pts == 0) {
        FACECAST_RETURN_IF_ERROR(TrialCode(*frame));
        FACECAST_RETURN_IF_ERROR(texture_->SetCrf(texture_crf_));
        if (options_.max_error_mm == 0) FACECAST_RETURN_IF_ERROR(displacement_->SetCrf(crf_));
      } else {
        FACECAST_RETURN_IF_ERROR(ChooseQuality(keyframe));
      }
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
      if (bilevel_) {
        FACECAST_RETURN_IF_ERROR(CodeBilevelMask(frame->displacement, pts, keyframe));
      } else {
        FACECAST_RETURN_IF_ERROR(mask_->Send(
            [&](AVFrame* f) { return av::FillMask(frame->displacement, f); }, pts, keyframe));
      }
      if (check_) sources_.push_back(frame->displacement);
      if (texture_check_) texture_sources_.push_back({frame->texture, frame->displacement});
    }
    return Drain();
  }

  Status ReceiveFrame(EncodedFrame* out) override {
    const bool ready = !displacement_packets_.empty() && !texture_packets_.empty() &&
                       !pending_headers_.empty() && (!has_mask_ || !mask_packets_.empty());
    if (!ready) {
      if (flushing_) return EndOfStream();
      return {StatusCode::kNeedMoreInput, "encoder needs more frames"};
    }
    av::TrackPacket& d = displacement_packets_.front();
    av::TrackPacket& t = texture_packets_.front();
    proto::FrameHeader& h = pending_headers_.front();
    if (d.pts != h.pts() || t.pts != h.pts() || (has_mask_ && mask_packets_.front().pts != h.pts()))
      return Internal("encoders returned packets out of order");
    bool keyframe = d.keyframe && t.keyframe;
    if (has_mask_) {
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
    const size_t texture_before = texture_packets_.size();
    FACECAST_RETURN_IF_ERROR(texture_->Drain(&texture_packets_));
    if (texture_check_) {
      for (size_t k = texture_before; k < texture_packets_.size(); ++k)
        FACECAST_RETURN_IF_ERROR(MeasureTexture(texture_packets_[k]));
    }
    const size_t mask_before = mask_packets_.size();
    if (mask_) FACECAST_RETURN_IF_ERROR(mask_->Drain(&mask_packets_));
    while (!bilevel_packets_.empty()) {
      mask_packets_.push_back(std::move(bilevel_packets_.front()));
      bilevel_packets_.pop_front();
    }
    if (rate_loop_) {
      for (size_t k = before; k < displacement_packets_.size(); ++k)
        Account(displacement_packets_[k], crf_, &displacement_model_);
      for (size_t k = texture_before; k < texture_packets_.size(); ++k)
        Account(texture_packets_[k], texture_crf_, &texture_model_);
      for (size_t k = mask_before; k < mask_packets_.size(); ++k) {
        const double bits = 8.0 * static_cast<double>(mask_packets_[k].data.size());
        stats_.bits_spent += static_cast<int64_t>(bits);
        // Mask and header bits of the frames between keyframes: what the video tracks
        // cannot have (keyframes' extra cost is repaid through the debt).
        if (!mask_packets_[k].keyframe) {
          const double overhead = bits + header_bits_;
          overhead_bits_ =
              std::isnan(overhead_bits_) ? overhead : 0.7 * overhead_bits_ + 0.3 * overhead;
        }
        header_bits_ = 0;
        ++stats_.frames_coded;
      }
    }
    return Status::Ok();
  }

  // Codes the validity mask of a packed map (code 0: no measurement) with the bi-level coder.
  Status CodeBilevelMask(const ImageRgb8& packed, int64_t pts, bool keyframe) {
    mask_plane_.resize(static_cast<size_t>(packed.width) * static_cast<size_t>(packed.height));
    for (size_t k = 0; k < mask_plane_.size(); ++k) {
      const uint8_t* p = &packed.pixels[3 * k];
      mask_plane_[k] = (p[0] | p[1] | p[2]) ? 1 : 0;
    }
    av::TrackPacket packet;
    packet.pts = pts;
    FACECAST_RETURN_IF_ERROR(
        bilevel_->Encode(mask_plane_.data(), packed.width, packed.height, keyframe, &packet.data));
    packet.keyframe = packet.data.size() > bilevel::kHeaderBytes &&
                      (packet.data[5] & bilevel::kFlagKeyframe) != 0;
    bilevel_packets_.push_back(std::move(packet));
    return Status::Ok();
  }

  // ---- closed-loop rate control (x264, bitrate_bps > 0) ----

  // Bits of a track's picture at CRF c are modelled as 2^(m - c/6) (x264 halves the bits
  // per +6 QP); m is refitted from every coded picture, separately for intra and inter.
  struct RateModel {
    double inter = kNan, intra = kNan;  // m
    double Bits(double crf, bool key) const { return std::exp2((key ? intra : inter) - crf / 6); }
    double Crf(double bits, bool key) const {
      return 6 * ((key ? intra : inter) - std::log2(bits));
    }
  };

  void Account(const av::TrackPacket& packet, double crf, RateModel* model) {
    const double bits = 8.0 * static_cast<double>(packet.data.size());
    stats_.bits_spent += static_cast<int64_t>(bits);
    const double m = std::log2(std::max(bits, 64.0)) + crf / 6;
    double& slot = packet.keyframe ? model->intra : model->inter;
    slot = std::isnan(slot) ? m : 0.6 * slot + 0.4 * m;
    if (!packet.keyframe && std::isnan(model->intra)) model->intra = m + 2;
  }

  // Before frame `pts` > 0: the bits this frame may spend are the per-frame budget less a
  // tenth of the debt (bits spent beyond the budget of the frames so far; a keyframe's cost
  // is repaid over the next frames); the mask and header take their measured share and the
  // tracks split the rest.
  Status ChooseQuality(bool keyframe) {
    const double debt = static_cast<double>(stats_.bits_spent) -
                        budget_bits_ * static_cast<double>(stats_.frames_coded);
    const double frame =
        std::clamp(budget_bits_ - debt / kDebtFrames, 0.25 * budget_bits_, 2.0 * budget_bits_);
    const double overhead = std::isnan(overhead_bits_) ? 0.1 * budget_bits_ : overhead_bits_;
    const double video = std::max(frame - overhead, 0.1 * budget_bits_);
    const double share = options_.displacement_share;
    double texture_crf = texture_crf_;
    double displacement_bits = 0;
    if (std::isnan(texture_model_.inter) || std::isnan(displacement_model_.inter)) {
      // Only a keyframe coded so far: assume inter pictures cost a quarter of it.
      for (RateModel* model : {&texture_model_, &displacement_model_})
        if (std::isnan(model->inter) && !std::isnan(model->intra)) model->inter = model->intra - 2;
    }
    if (keyframe) return Status::Ok();  // same quality; the extra bits become debt
    if (psnr_loop_) {
      // texture_crf_psnr_ holds the PSNR target; the texture never takes more than its cap.
      const double cap = (1 - EncoderOptions::kMinDisplacementShare) * video;
      texture_crf = std::max(texture_crf_psnr_, texture_model_.Crf(cap, false));
      displacement_bits = video - texture_model_.Bits(texture_crf, false);
      // A displacement track at its finest CRF cannot take more: the texture gets the rest.
      const double most = displacement_model_.Bits(kMinCrf, false);
      if (crf_ <= kMinCrf + kMaxCrfStep && displacement_bits > most) {
        texture_crf = std::min(texture_crf, texture_model_.Crf(video - most, false));
        displacement_bits = most;
      }
    } else {
      texture_crf = texture_model_.Crf((1 - share) * video, false);
      displacement_bits = share * video;
    }
    FACECAST_RETURN_IF_ERROR(SetTextureCrf(texture_crf));
    if (options_.max_error_mm > 0) return Status::Ok();  // the bound rules the displacement
    displacement_bits = std::max(displacement_bits, 0.05 * video);
    double crf = std::clamp(displacement_model_.Crf(displacement_bits, false), crf_ - kMaxCrfStep,
                            crf_ + kMaxCrfStep);
    crf = std::clamp(crf, kMinCrf, 51.0);
    if (std::abs(crf - crf_) >= 0.05) {
      crf_ = crf;
      FACECAST_RETURN_IF_ERROR(displacement_->SetCrf(crf_));
    }
    stats_.displacement_crf = crf_;
    return Status::Ok();
  }

  Status SetTextureCrf(double crf) {
    crf = std::clamp(crf, std::max(kMinCrf, texture_crf_ - kMaxCrfStep),
                     std::min(51.0, texture_crf_ + kMaxCrfStep));
    if (std::abs(crf - texture_crf_) >= 0.05) {
      texture_crf_ = crf;
      FACECAST_RETURN_IF_ERROR(texture_->SetCrf(texture_crf_));
    }
    stats_.texture_crf = texture_crf_;
    return Status::Ok();
  }

  // RGB PSNR (dB) of a decoded texture against its source over the texture pixels whose
  // displacement sample is valid (all pixels when none is).
  static double TexturePsnr(const ImageRgb8& decoded, const ImageRgb8& source,
                            const ImageRgb8& displacement) {
    int64_t sum = 0, count = 0;
    std::vector<int> column(static_cast<size_t>(source.width));
    for (int x = 0; x < source.width; ++x)
      column[static_cast<size_t>(x)] =
          static_cast<int>(static_cast<int64_t>(x) * displacement.width / source.width);
    for (int y = 0; y < source.height; ++y) {
      const int dy =
          static_cast<int>(static_cast<int64_t>(y) * displacement.height / source.height);
      const uint8_t* a = decoded.At(0, y);
      const uint8_t* b = source.At(0, y);
      const uint8_t* d = displacement.At(0, dy);
      for (int x = 0; x < source.width; ++x) {
        const uint8_t* p = d + 3 * column[static_cast<size_t>(x)];
        if (!(p[0] | p[1] | p[2])) continue;  // packed code 0: no measurement
        for (int c = 0; c < 3; ++c) {
          const int e = static_cast<int>(a[3 * x + c]) - b[3 * x + c];
          sum += e * e;
        }
        count += 3;
      }
    }
    if (count == 0) return kNan;
    return PsnrDb(static_cast<double>(sum) / static_cast<double>(count));
  }

  // Automatic split: decode the texture packet just produced and move the texture's
  // quality towards the PSNR target (about 1/3 dB per CRF step at these rates).
  Status MeasureTexture(const av::TrackPacket& packet) {
    FACECAST_RETURN_IF_ERROR(texture_check_->Send(packet.data, packet.pts, packet.keyframe));
    const AVFrame* picture = nullptr;
    int64_t pts = 0;
    FACECAST_RETURN_IF_ERROR(texture_check_->Receive(&picture, &pts));
    if (texture_sources_.empty()) return Internal("texture check without a source frame");
    const TextureSource source = std::move(texture_sources_.front());
    texture_sources_.pop_front();
    // Every picture is decoded (the check decoder needs its references), but only every
    // kPsnrInterval-th inter frame is converted and measured: the conversion and the PSNR
    // cost as much as a third of the encoder's time, and the steering moves the CRF by at most
    // a fraction of a step per measurement anyway. Keyframes are not steered on.
    if (packet.keyframe || inter_frames_checked_++ % kPsnrInterval != 0) return Status::Ok();
    FACECAST_RETURN_IF_ERROR(check_colour_.FrameToRgb(picture, &decoded_texture_));
    const double psnr = TexturePsnr(decoded_texture_, source.texture, source.displacement);
    stats_.last_texture_psnr_db = psnr;
    if (std::isnan(psnr)) return Status::Ok();
    // Keyframes are coded finer than inter frames at the same CRF: steer on inter frames.
    const double step =
        std::clamp(0.6 * (psnr - options_.texture_psnr_db) / kDbPerCrf, -kMaxCrfStep, kMaxCrfStep);
    texture_crf_psnr_ = texture_crf_ + step;
    return Status::Ok();
  }

  // Before the first frame: code it intra once per track at a probe CRF to fit each
  // track's intra rate model (and, for the automatic split, the texture's PSNR), then pick
  // starting CRFs that give a keyframe of kKeyframeBudgets per-frame budgets.
  Status TrialCode(const EllipsoidFrame& first) {
    auto probe = [&](VideoCodec codec, proto::VideoTrack track, double crf,
                     const av::PictureFill& fill, std::vector<uint8_t>* data) -> Status {
      Result<av::TrackEncoder> encoder =
          av::TrackEncoder::Open(codec, options_, av::TrackRate{false, 0, crf},
                                 params_.frame_rate_num, params_.frame_rate_den, &track);
      if (!encoder.ok()) return encoder.status().WithContext("trial coding");
      FACECAST_RETURN_IF_ERROR(encoder->Send(fill, 0, true));
      FACECAST_RETURN_IF_ERROR(encoder->Flush());
      std::deque<av::TrackPacket> packets;
      FACECAST_RETURN_IF_ERROR(encoder->Drain(&packets));
      if (packets.empty()) return Internal("trial coding gave no packet");
      *data = std::move(packets.front().data);
      if (!psnr_loop_ || data != &texture_probe_) return Status::Ok();
      // The texture probe is decoded to see how far its PSNR is from the target.
      Result<av::TrackDecoder> decoder = av::TrackDecoder::Open(track);
      if (!decoder.ok()) return decoder.status();
      FACECAST_RETURN_IF_ERROR(decoder->Send(*data, 0, true));
      const AVFrame* picture = nullptr;
      int64_t pts = 0;
      FACECAST_RETURN_IF_ERROR(decoder->Receive(&picture, &pts));
      FACECAST_RETURN_IF_ERROR(check_colour_.FrameToRgb(picture, &decoded_texture_));
      probe_psnr_ = TexturePsnr(decoded_texture_, first.texture, first.displacement);
      return Status::Ok();
    };
    std::vector<uint8_t> displacement_probe;
    FACECAST_RETURN_IF_ERROR(probe(
        VideoCodec::kH264, header_.displacement(), kProbeCrf,
        [&](AVFrame* f) {
          return av::FillWindowedDisplacement(first.displacement, quantiser_, window_, f);
        },
        &displacement_probe));
    FACECAST_RETURN_IF_ERROR(probe(
        VideoCodec::kH264, header_.texture(), kProbeCrf,
        [&](AVFrame* f) { return colour_.RgbToFrame(first.texture, f); }, &texture_probe_));
    displacement_model_.intra = std::log2(8.0 * displacement_probe.size()) + kProbeCrf / 6;
    texture_model_.intra = std::log2(8.0 * texture_probe_.size()) + kProbeCrf / 6;
    const double video = budget_bits_ * kKeyframeBudgets;
    const double share = options_.displacement_share;
    if (psnr_loop_ && !std::isnan(probe_psnr_)) {
      const double cap = (1 - EncoderOptions::kMinDisplacementShare) * video;
      texture_crf_ = std::max(kProbeCrf + (probe_psnr_ - options_.texture_psnr_db) / kDbPerCrf,
                              texture_model_.Crf(cap, true));
    } else {
      texture_crf_ = texture_model_.Crf((1 - (share > 0 ? share : 0.5)) * video, true);
    }
    texture_crf_ = std::clamp(texture_crf_, kMinCrf, 51.0);
    const double rest = std::max(video - texture_model_.Bits(texture_crf_, true),
                                 EncoderOptions::kMinDisplacementShare * video);
    crf_ =
        std::clamp(displacement_model_.Crf(share > 0 ? share * video : rest, true), kMinCrf, 51.0);
    texture_crf_psnr_ = texture_crf_;
    stats_.displacement_crf = crf_;
    stats_.texture_crf = texture_crf_;
    texture_probe_.clear();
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
    if (ratio < 1.0)
      next -= std::min(6.0, 6.0 * std::log2(1.0 / ratio) + 1.0);
    else if (ratio > 1.25)
      next += std::min(1.0, 6.0 * std::log2(ratio / 1.15));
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
  // Bi-level mask (the default mask codec): coded at once, queued until the next Drain.
  bool has_mask_ = false;
  std::optional<bilevel::MaskEncoder> bilevel_;
  std::deque<av::TrackPacket> bilevel_packets_;
  std::vector<uint8_t> mask_plane_;
  std::deque<proto::FrameHeader> pending_headers_;
  std::deque<ImageRgb8> sources_;
  // Closed-loop rate control.
  struct TextureSource {
    ImageRgb8 texture, displacement;
  };
  std::optional<av::TrackDecoder> texture_check_;
  av::ColourConverter check_colour_;
  std::deque<TextureSource> texture_sources_;
  ImageRgb8 decoded_texture_;
  std::vector<uint8_t> texture_probe_;
  double probe_psnr_ = kNan;
  int64_t inter_frames_checked_ = 0;  ///< inter frames seen by MeasureTexture
  bool rate_loop_ = false, psnr_loop_ = false;
  double budget_bits_ = 0;       // per frame
  double header_bits_ = 0;       // frame headers not yet paired with a mask packet
  double overhead_bits_ = kNan;  // mask + header bits of an inter frame (average)
  RateModel displacement_model_, texture_model_;
  double texture_crf_ = 0, texture_crf_psnr_ = 0;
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
