#include "video_track.h"

#include "pictures.h"

extern "C" {
#include <libavutil/opt.h>
#include <libavutil/pixdesc.h>
}

#include <algorithm>
#include <cstring>

namespace facecast::av {
namespace {

const char* EncoderName(VideoCodec codec) {
  switch (codec) {
    case VideoCodec::kFfv1:
      return "ffv1";
    case VideoCodec::kH264Rgb:
      return "libx264rgb";
    case VideoCodec::kHevc:
      return "libx265";
    case VideoCodec::kH264:
      return "libx264";
  }
  return "";
}

AVCodecID CodecId(VideoCodec codec) {
  switch (codec) {
    case VideoCodec::kFfv1:
      return AV_CODEC_ID_FFV1;
    case VideoCodec::kH264Rgb:
    case VideoCodec::kH264:
      return AV_CODEC_ID_H264;
    case VideoCodec::kHevc:
      return AV_CODEC_ID_HEVC;
  }
  return AV_CODEC_ID_NONE;
}

}  // namespace

Result<TrackEncoder> TrackEncoder::Open(VideoCodec codec, const EncoderOptions& options,
                                        const TrackRate& rate, int fps_num, int fps_den,
                                        proto::VideoTrack* track) {
  const int width = static_cast<int>(track->width()), height = static_cast<int>(track->height());
  QuietLogs();
  const AVCodec* encoder = avcodec_find_encoder_by_name(EncoderName(codec));
  if (!encoder)
    return Unsupported(std::string("this FFmpeg build has no ") + EncoderName(codec) + " encoder");
  TrackEncoder result;
  result.context_.reset(avcodec_alloc_context3(encoder));
  result.frame_.reset(av_frame_alloc());
  result.packet_.reset(av_packet_alloc());
  if (!result.context_ || !result.frame_ || !result.packet_)
    return ResourceExhausted("cannot allocate encoder");
  AVCodecContext* c = result.context_.get();
  const AVPixelFormat format = av_get_pix_fmt(track->pixel_format().c_str());
  c->width = width;
  c->height = height;
  c->pix_fmt = format;
  c->time_base = AVRational{fps_den, fps_num};
  c->framerate = AVRational{fps_num, fps_den};
  c->gop_size = codec == VideoCodec::kFfv1 ? 1 : options.gop_size;
  c->max_b_frames = 0;
  c->thread_count = options.threads;
  c->flags |= AV_CODEC_FLAG_GLOBAL_HEADER;  // extradata travels in the stream header
  AVDictionary* raw = nullptr;
  const std::string keyint = std::to_string(options.gop_size);
  // No B-frames and no lookahead: every picture leaves the encoder before the next one
  // enters (low latency for live use), and GOPs of all tracks stay aligned.
  const std::string gop_params =
      "scenecut=0:bframes=0:rc-lookahead=0:keyint=" + keyint + ":min-keyint=" + keyint;
  if (rate.bitrate_bps > 0) {
    c->bit_rate = rate.bitrate_bps;
    c->rc_max_rate = rate.bitrate_bps * 3 / 2;
    c->rc_buffer_size = static_cast<int>(std::min<int64_t>(rate.bitrate_bps, INT32_MAX));
  }
  switch (codec) {
    case VideoCodec::kFfv1:
      c->level = 3;
      av_dict_set(&raw, "slicecrc", "1", 0);  // each slice carries a CRC: corruption is detected
      av_dict_set(&raw, "coder", "range_def", 0);
      av_dict_set(&raw, "context", "1", 0);
      av_dict_set(&raw, "slices", "4", 0);
      break;
    case VideoCodec::kH264Rgb:
    case VideoCodec::kH264:
      av_dict_set(&raw, "preset", options.preset.c_str(), 0);
      av_dict_set(&raw, "forced-idr", "1", 0);
      if (rate.lossless) {
        av_dict_set(&raw, "qp", "0", 0);
      } else {
        av_dict_set(&raw, "tune", "psnr", 0);
        if (rate.bitrate_bps == 0) av_dict_set(&raw, "crf", std::to_string(rate.crf).c_str(), 0);
      }
      av_dict_set(&raw, "x264-params", ("sync-lookahead=0:" + gop_params).c_str(), 0);
      break;
    case VideoCodec::kHevc: {
      av_dict_set(&raw, "preset", options.preset.c_str(), 0);
      av_dict_set(&raw, "forced-idr", "1", 0);
      std::string params = "log-level=error:frame-threads=1:pools=none:" + gop_params;
      if (rate.lossless)
        params += ":lossless=1";
      else if (rate.bitrate_bps == 0)
        params += ":crf=" + std::to_string(rate.crf);
      if (!rate.lossless) av_dict_set(&raw, "tune", "psnr", 0);
      av_dict_set(&raw, "x265-params", params.c_str(), 0);
      break;
    }
  }
  DictionaryPtr dictionary(raw);
  AVDictionary* opened = dictionary.release();
  const int error = avcodec_open2(c, encoder, &opened);
  dictionary.reset(opened);
  if (error < 0) return ToStatus(error, std::string("opening ") + EncoderName(codec));
  if (c->extradata_size > 0)
    track->set_extradata(c->extradata, static_cast<size_t>(c->extradata_size));
  AVFrame* f = result.frame_.get();
  f->format = format;
  f->width = width;
  f->height = height;
  if (const int e = av_frame_get_buffer(f, 0); e < 0) return ToStatus(e, "allocating frame");
  return result;
}

Status TrackEncoder::Flush() {
  return ToStatus(avcodec_send_frame(context_.get(), nullptr), "flushing encoder");
}

Status TrackEncoder::SetCrf(double crf) {
  if (std::string(context_->codec->name) != "libx264")
    return Unsupported("changing the quality of a running encoder needs x264");
  const int error = av_opt_set_double(context_->priv_data, "crf", crf, 0);
  return ToStatus(error, "setting CRF");
}

Status TrackEncoder::Send(const PictureFill& fill, int64_t pts, bool force_keyframe) {
  // The encoder may still reference the previous frame's buffer.
  if (const int e = av_frame_make_writable(frame_.get()); e < 0) return ToStatus(e, "frame buffer");
  FACECAST_RETURN_IF_ERROR(fill(frame_.get()));
  frame_->pts = pts;
  frame_->pict_type = force_keyframe ? AV_PICTURE_TYPE_I : AV_PICTURE_TYPE_NONE;
  frame_->key_frame = force_keyframe ? 1 : 0;
  return ToStatus(avcodec_send_frame(context_.get(), frame_.get()), "encoding");
}

Status TrackEncoder::Drain(std::deque<TrackPacket>* out) {
  for (;;) {
    const int error = avcodec_receive_packet(context_.get(), packet_.get());
    if (error == AVERROR(EAGAIN) || error == AVERROR_EOF) return Status::Ok();
    if (error < 0) return ToStatus(error, "encoding");
    TrackPacket packet;
    packet.pts = packet_->pts;
    packet.keyframe = (packet_->flags & AV_PKT_FLAG_KEY) != 0;
    packet.data.assign(packet_->data, packet_->data + packet_->size);
    out->push_back(std::move(packet));
    av_packet_unref(packet_.get());
  }
}

Result<TrackDecoder> TrackDecoder::Open(const proto::VideoTrack& track) {
  QuietLogs();
  Result<VideoCodec> codec = FromProtoCodec(track.codec());
  if (!codec.ok()) return codec.status();
  const AVCodec* decoder = avcodec_find_decoder(CodecId(*codec));
  if (!decoder) return Unsupported("this FFmpeg build has no decoder for the track's codec");
  TrackDecoder result;
  result.context_.reset(avcodec_alloc_context3(decoder));
  result.frame_.reset(av_frame_alloc());
  result.packet_.reset(av_packet_alloc());
  if (!result.context_ || !result.frame_ || !result.packet_)
    return ResourceExhausted("cannot allocate decoder");
  AVCodecContext* c = result.context_.get();
  c->width = static_cast<int>(track.width());
  c->height = static_cast<int>(track.height());
  c->thread_count = 1;
  c->flags |= AV_CODEC_FLAG_LOW_DELAY;
  c->err_recognition = AV_EF_CRCCHECK | AV_EF_EXPLODE;
  if (!track.extradata().empty()) {
    c->extradata =
        static_cast<uint8_t*>(av_mallocz(track.extradata().size() + AV_INPUT_BUFFER_PADDING_SIZE));
    if (!c->extradata) return ResourceExhausted("cannot allocate extradata");
    std::memcpy(c->extradata, track.extradata().data(), track.extradata().size());
    c->extradata_size = static_cast<int>(track.extradata().size());
  }
  if (const int e = avcodec_open2(c, decoder, nullptr); e < 0)
    return ToStatus(e, "opening decoder");
  result.width_ = c->width;
  result.height_ = c->height;
  result.format_ = av_get_pix_fmt(track.pixel_format().c_str());
  result.track_ = track;
  return result;
}

Status TrackDecoder::Reset() {
  Result<TrackDecoder> fresh = Open(track_);
  if (!fresh.ok()) return fresh.status();
  *this = std::move(*fresh);
  return Status::Ok();
}

Status TrackDecoder::Send(const std::vector<uint8_t>& data, int64_t pts, bool keyframe) {
  if (data.empty()) return InvalidData("empty video packet");
  if (data.size() > static_cast<size_t>(INT32_MAX - AV_INPUT_BUFFER_PADDING_SIZE))
    return InvalidData("video packet too large");
  if (const int e = av_new_packet(packet_.get(), static_cast<int>(data.size())); e < 0)
    return ToStatus(e, "packet");
  std::memcpy(packet_->data, data.data(), data.size());
  packet_->pts = packet_->dts = pts;
  if (keyframe) packet_->flags |= AV_PKT_FLAG_KEY;
  const int error = avcodec_send_packet(context_.get(), packet_.get());
  av_packet_unref(packet_.get());
  if (error == AVERROR(EAGAIN)) return Internal("decoder did not accept a packet");
  if (error < 0) return InvalidData("corrupted video packet: " + ErrorString(error));
  return Status::Ok();
}

Status TrackDecoder::Receive(const AVFrame** picture, int64_t* pts) {
  av_frame_unref(frame_.get());
  const int error = avcodec_receive_frame(context_.get(), frame_.get());
  if (error == AVERROR(EAGAIN) || error == AVERROR_EOF)
    return {StatusCode::kNeedMoreInput, "decoder needs more input"};
  if (error < 0) return InvalidData("corrupted video packet: " + ErrorString(error));
  // An RGB track may come back as another exact channel permutation (x264rgb codes rgb24
  // and decodes to gbrp); the converters accept only the announced family of formats.
  const bool rgb_family = [](int f) {
    return f == AV_PIX_FMT_GBRP || f == AV_PIX_FMT_RGB24 || f == AV_PIX_FMT_BGR0;
  }(format_);
  const bool gray_family = format_ == AV_PIX_FMT_GRAY8 || format_ == AV_PIX_FMT_GRAY10LE ||
                           format_ == AV_PIX_FMT_GRAY12LE;
  const bool matches =
      frame_->width == width_ && frame_->height == height_ &&
      (frame_->format == format_ ||
       (gray_family && LumaBits(frame_->format) == LumaBits(format_)) ||
       (rgb_family && (frame_->format == AV_PIX_FMT_GBRP || frame_->format == AV_PIX_FMT_RGB24 ||
                       frame_->format == AV_PIX_FMT_BGR0)));
  if (!matches || (frame_->decode_error_flags != 0) || (frame_->flags & AV_FRAME_FLAG_CORRUPT)) {
    av_frame_unref(frame_.get());
    return InvalidData(matches ? "decoded picture is corrupt"
                               : "decoded picture does not match the stream header's size or "
                                 "pixel format");
  }
  *pts = frame_->pts != AV_NOPTS_VALUE ? frame_->pts : frame_->best_effort_timestamp;
  *picture = frame_.get();
  return Status::Ok();
}

}  // namespace facecast::av
