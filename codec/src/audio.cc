#include "facecast/codec/audio.h"

extern "C" {
#include <libavutil/channel_layout.h>
#include <libavutil/intreadwrite.h>
#include <libavutil/opt.h>
#include <libswresample/swresample.h>
}

#include <algorithm>
#include <cstring>
#include <deque>

#include "av_util.h"
#include "facecast/codec/encoder.h"

namespace facecast {
namespace {

constexpr size_t kMaxExtradataBytes = 1024;
// Opus packets are at most 120 ms; 60 ms at 510 kbit/s is under 4 KiB. Larger is corruption.
constexpr size_t kMaxPacketBytes = 1 << 16;

using av::ResamplerPtr;

class AudioEncoderImpl final : public AudioEncoder {
 public:
  Status Init(int input_rate_hz, int channels, const AudioEncoderOptions& options) {
    av::QuietLogs();
    channels_ = channels;
    const AVCodec* codec = avcodec_find_encoder_by_name("libopus");
    if (!codec) return Unsupported("this FFmpeg has no libopus encoder");
    context_.reset(avcodec_alloc_context3(codec));
    if (!context_) return ResourceExhausted("cannot allocate Opus encoder");
    AVCodecContext* c = context_.get();
    c->sample_fmt = AV_SAMPLE_FMT_S16;
    c->sample_rate = kAudioSampleRateHz;
    av_channel_layout_default(&c->ch_layout, channels);
    c->bit_rate = options.bitrate_bps;
    c->time_base = AVRational{1, kAudioSampleRateHz};
    AVDictionary* raw_options = nullptr;
    av_dict_set(&raw_options, "application", options.speech ? "voip" : "audio", 0);
    av_dict_set(&raw_options, "frame_duration", std::to_string(options.frame_ms).c_str(), 0);
    int error = avcodec_open2(c, codec, &raw_options);
    av_dict_free(&raw_options);
    if (error < 0) return av::ToStatus(error, "opening the Opus encoder");
    frame_samples_ = c->frame_size;

    SwrContext* raw_resampler = nullptr;
    AVChannelLayout layout;
    av_channel_layout_default(&layout, channels);
    error = swr_alloc_set_opts2(&raw_resampler, &layout, AV_SAMPLE_FMT_S16, kAudioSampleRateHz,
                                &layout, AV_SAMPLE_FMT_S16, input_rate_hz, 0, nullptr);
    av_channel_layout_uninit(&layout);
    if (error < 0) return av::ToStatus(error, "configuring the resampler");
    resampler_.reset(raw_resampler);
    if ((error = swr_init(resampler_.get())) < 0)
      return av::ToStatus(error, "opening the resampler");

    frame_.reset(av_frame_alloc());
    packet_.reset(av_packet_alloc());
    if (!frame_ || !packet_) return ResourceExhausted("cannot allocate Opus frame");

    track_.set_codec(proto::CODEC_OPUS);
    track_.set_sample_rate(kAudioSampleRateHz);
    track_.set_channels(static_cast<uint32_t>(channels));
    track_.set_frame_samples(static_cast<uint32_t>(frame_samples_));
    track_.set_bit_rate(static_cast<uint32_t>(options.bitrate_bps));
    if (c->extradata_size > 0)
      track_.set_extradata(c->extradata, static_cast<size_t>(c->extradata_size));
    return Status::Ok();
  }

  const proto::AudioTrack& track() const override { return track_; }

  Status Send(const int16_t* pcm, size_t frames) override {
    if (flushed_) return InvalidArgument("audio encoder already flushed");
    if (!pcm) return Flush();
    if (frames > static_cast<size_t>(INT32_MAX / 8))
      return InvalidArgument("audio chunk too large; send it in parts");
    FACECAST_RETURN_IF_ERROR(
        Resample(reinterpret_cast<const uint8_t*>(pcm), static_cast<int>(frames)));
    return EncodeWholeFrames();
  }

  Status Receive(AudioPacket* out) override {
    if (ready_.empty())
      return ended_ ? EndOfStream() : Status{StatusCode::kNeedMoreInput, "need more samples"};
    *out = std::move(ready_.front());
    ready_.pop_front();
    return Status::Ok();
  }

 private:
  Status Resample(const uint8_t* input, int frames) {
    const int capacity = swr_get_out_samples(resampler_.get(), frames);
    if (capacity < 0) return av::ToStatus(capacity, "resampling");
    const size_t start = pending_.size();
    pending_.resize(start + static_cast<size_t>(capacity) * channels_);
    uint8_t* output = reinterpret_cast<uint8_t*>(pending_.data() + start);
    const uint8_t* inputs[] = {input};
    const int produced =
        swr_convert(resampler_.get(), &output, capacity, input ? inputs : nullptr, frames);
    if (produced < 0) return av::ToStatus(produced, "resampling");
    pending_.resize(start + static_cast<size_t>(produced) * channels_);
    return Status::Ok();
  }

  Status EncodeWholeFrames() {
    const size_t per_frame = static_cast<size_t>(frame_samples_) * channels_;
    size_t offset = 0;
    while (pending_.size() - offset >= per_frame) {
      FACECAST_RETURN_IF_ERROR(SendFrame(pending_.data() + offset));
      offset += per_frame;
    }
    pending_.erase(pending_.begin(), pending_.begin() + static_cast<std::ptrdiff_t>(offset));
    return Status::Ok();
  }

  Status SendFrame(const int16_t* samples) {
    AVFrame* f = frame_.get();
    av_frame_unref(f);
    f->format = AV_SAMPLE_FMT_S16;
    f->nb_samples = frame_samples_;
    f->sample_rate = kAudioSampleRateHz;
    if (int e = av_channel_layout_copy(&f->ch_layout, &context_->ch_layout); e < 0)
      return av::ToStatus(e, "audio frame");
    if (int e = av_frame_get_buffer(f, 0); e < 0) return av::ToStatus(e, "audio frame");
    std::memcpy(f->data[0], samples,
                static_cast<size_t>(frame_samples_) * channels_ * sizeof(int16_t));
    f->pts = frames_in_++ * frame_samples_;
    const int error = avcodec_send_frame(context_.get(), f);
    if (error < 0) return av::ToStatus(error, "encoding audio");
    return CollectPackets();
  }

  // Moves every packet the encoder has ready into ready_ (the encoder holds at most one).
  Status CollectPackets() {
    for (;;) {
      const int error = avcodec_receive_packet(context_.get(), packet_.get());
      if (error == AVERROR(EAGAIN)) return Status::Ok();
      if (error == AVERROR_EOF) {
        ended_ = true;
        return Status::Ok();
      }
      if (error < 0) return av::ToStatus(error, "encoding audio");
      // Coded timeline: packet k starts at k * frame_samples; the decoder drops the pre-skip.
      ready_.push_back(
          AudioPacket{std::vector<uint8_t>(packet_->data, packet_->data + packet_->size),
                      packets_out_++ * frame_samples_});
      av_packet_unref(packet_.get());
    }
  }

  Status Flush() {
    flushed_ = true;
    FACECAST_RETURN_IF_ERROR(Resample(nullptr, 0));  // the resampler's delay line
    FACECAST_RETURN_IF_ERROR(EncodeWholeFrames());
    if (!pending_.empty()) {  // pad the tail to a whole packet
      pending_.resize(static_cast<size_t>(frame_samples_) * channels_, 0);
      FACECAST_RETURN_IF_ERROR(SendFrame(pending_.data()));
      pending_.clear();
    }
    const int error = avcodec_send_frame(context_.get(), nullptr);
    if (error < 0) return av::ToStatus(error, "flushing the Opus encoder");
    return CollectPackets();
  }

  av::CodecContextPtr context_;
  ResamplerPtr resampler_;
  av::FramePtr frame_;
  av::PacketPtr packet_;
  proto::AudioTrack track_;
  std::vector<int16_t> pending_;  // resampled samples not yet coded, interleaved
  int channels_ = 1;
  int frame_samples_ = 960;
  int64_t frames_in_ = 0;
  int64_t packets_out_ = 0;
  bool flushed_ = false;
  bool ended_ = false;
  std::deque<AudioPacket> ready_;
};

class AudioDecoderImpl final : public AudioDecoder {
 public:
  Status Init(const proto::AudioTrack& track) {
    av::QuietLogs();
    const AVCodec* codec = avcodec_find_decoder(AV_CODEC_ID_OPUS);
    if (!codec) return Unsupported("this FFmpeg has no Opus decoder");
    context_.reset(avcodec_alloc_context3(codec));
    if (!context_) return ResourceExhausted("cannot allocate Opus decoder");
    AVCodecContext* c = context_.get();
    c->sample_rate = kAudioSampleRateHz;
    channels_ = static_cast<int>(track.channels());
    av_channel_layout_default(&c->ch_layout, channels_);
    const std::string& head = track.extradata();
    if (!head.empty()) {
      c->extradata = static_cast<uint8_t*>(av_mallocz(head.size() + AV_INPUT_BUFFER_PADDING_SIZE));
      if (!c->extradata) return ResourceExhausted("cannot allocate extradata");
      std::memcpy(c->extradata, head.data(), head.size());
      c->extradata_size = static_cast<int>(head.size());
      // FFmpeg's Opus decoder reads the pre-skip from OpusHead and drops it itself.
    }
    if (const int e = avcodec_open2(c, codec, nullptr); e < 0)
      return av::ToStatus(e, "opening the Opus decoder");
    frame_.reset(av_frame_alloc());
    packet_.reset(av_packet_alloc());
    if (!frame_ || !packet_) return ResourceExhausted("cannot allocate Opus frame");
    return Status::Ok();
  }

  Status Decode(const std::vector<uint8_t>& data, std::vector<int16_t>* pcm) override {
    if (data.empty() || data.size() > kMaxPacketBytes)
      return InvalidData("audio packet of " + std::to_string(data.size()) + " bytes");
    AVPacket* p = packet_.get();
    if (const int e = av_new_packet(p, static_cast<int>(data.size())); e < 0)
      return av::ToStatus(e, "audio packet");
    std::memcpy(p->data, data.data(), data.size());
    int error = avcodec_send_packet(context_.get(), p);
    av_packet_unref(p);
    if (error < 0) return InvalidData("corrupted audio packet: " + av::ErrorString(error));
    while ((error = avcodec_receive_frame(context_.get(), frame_.get())) >= 0) {
      AppendSamples(frame_.get(), pcm);
      av_frame_unref(frame_.get());
    }
    if (error != AVERROR(EAGAIN) && error != AVERROR_EOF)
      return InvalidData("corrupted audio packet: " + av::ErrorString(error));
    return Status::Ok();
  }

 private:
  void AppendSamples(const AVFrame* f, std::vector<int16_t>* pcm) {
    const int frame_channels = std::min(f->ch_layout.nb_channels, channels_);
    const bool planar = av_sample_fmt_is_planar(static_cast<AVSampleFormat>(f->format));
    for (int s = 0; s < f->nb_samples; ++s) {
      for (int ch = 0; ch < channels_; ++ch) {
        const int source = std::min(ch, frame_channels - 1);
        float v = 0;
        if (f->format == AV_SAMPLE_FMT_FLTP || f->format == AV_SAMPLE_FMT_FLT) {
          const float* plane = reinterpret_cast<const float*>(f->data[planar ? source : 0]);
          v = plane[planar ? s : s * f->ch_layout.nb_channels + source];
        } else {
          const int16_t* plane = reinterpret_cast<const int16_t*>(f->data[planar ? source : 0]);
          v = plane[planar ? s : s * f->ch_layout.nb_channels + source] / 32768.0f;
        }
        pcm->push_back(static_cast<int16_t>(std::clamp(v * 32768.0f, -32768.0f, 32767.0f)));
      }
    }
  }

  av::CodecContextPtr context_;
  av::FramePtr frame_;
  av::PacketPtr packet_;
  int channels_ = 1;
};

}  // namespace

Status AudioEncoderOptions::Validate() const {
  if (bitrate_bps < 6000 || bitrate_bps > 510000)
    return InvalidArgument("Opus bit rate must be 6000 to 510000 bit/s, got " +
                           std::to_string(bitrate_bps));
  if (frame_ms != 10 && frame_ms != 20 && frame_ms != 40 && frame_ms != 60)
    return InvalidArgument("Opus packet duration must be 10, 20, 40 or 60 ms, got " +
                           std::to_string(frame_ms));
  return Status::Ok();
}

Status ValidateAudioTrack(const proto::AudioTrack& track) {
  if (track.codec() != proto::CODEC_OPUS) return Unsupported("audio track is not Opus");
  if (track.sample_rate() != static_cast<uint32_t>(kAudioSampleRateHz))
    return InvalidData("Opus audio track must be at 48000 Hz, header says " +
                       std::to_string(track.sample_rate()));
  if (track.channels() < 1 || track.channels() > 2)
    return InvalidData("audio track must have 1 or 2 channels, header says " +
                       std::to_string(track.channels()));
  const uint32_t ms10 = kAudioSampleRateHz / 100;
  if (track.frame_samples() < ms10 || track.frame_samples() > 6 * ms10 ||
      track.frame_samples() % (ms10 / 4) != 0)
    return InvalidData("audio packet duration of " + std::to_string(track.frame_samples()) +
                       " samples is not 10 to 60 ms");
  if (track.extradata().size() > kMaxExtradataBytes)
    return InvalidData("audio extradata larger than 1 KiB");
  return Status::Ok();
}

Result<std::unique_ptr<AudioEncoder>> AudioEncoder::Create(int input_rate_hz, int channels,
                                                           const AudioEncoderOptions& options) {
  FACECAST_RETURN_IF_ERROR(options.Validate());
  if (input_rate_hz < 8000 || input_rate_hz > 192000)
    return InvalidArgument("audio input rate must be 8000 to 192000 Hz, got " +
                           std::to_string(input_rate_hz));
  if (channels < 1 || channels > 2)
    return InvalidArgument("audio must have 1 or 2 channels, got " + std::to_string(channels));
  auto encoder = std::make_unique<AudioEncoderImpl>();
  FACECAST_RETURN_IF_ERROR(encoder->Init(input_rate_hz, channels, options));
  return std::unique_ptr<AudioEncoder>(std::move(encoder));
}

Result<std::unique_ptr<AudioDecoder>> AudioDecoder::Create(const proto::AudioTrack& track) {
  FACECAST_RETURN_IF_ERROR(ValidateAudioTrack(track));
  auto decoder = std::make_unique<AudioDecoderImpl>();
  FACECAST_RETURN_IF_ERROR(decoder->Init(track));
  return std::unique_ptr<AudioDecoder>(std::move(decoder));
}

Result<std::vector<AudioPacket>> EncodeAudioClip(const int16_t* pcm, size_t frames,
                                                 int input_rate_hz, int channels,
                                                 const AudioEncoderOptions& options,
                                                 proto::AudioTrack* track) {
  auto created = AudioEncoder::Create(input_rate_hz, channels, options);
  if (!created.ok()) return created.status();
  std::unique_ptr<AudioEncoder> encoder = std::move(created).value();
  std::vector<AudioPacket> packets;
  auto drain = [&]() -> Status {
    for (;;) {
      AudioPacket packet;
      Status s = encoder->Receive(&packet);
      if (s.code() == StatusCode::kNeedMoreInput || s.code() == StatusCode::kEndOfStream)
        return Status::Ok();
      FACECAST_RETURN_IF_ERROR(s);
      packets.push_back(std::move(packet));
    }
  };
  constexpr size_t kChunk = 4800;
  for (size_t done = 0; done < frames; done += kChunk) {
    const size_t n = std::min(kChunk, frames - done);
    FACECAST_RETURN_IF_ERROR(encoder->Send(pcm + done * channels, n));
    FACECAST_RETURN_IF_ERROR(drain());
  }
  FACECAST_RETURN_IF_ERROR(encoder->Send(nullptr, 0));
  FACECAST_RETURN_IF_ERROR(drain());
  if (track) *track = encoder->track();
  return packets;
}

int64_t VideoFrameOfAudioPts(int64_t pts, int fps_num, int fps_den) {
  if (fps_num <= 0 || fps_den <= 0 || pts < 0) return 0;
  return pts * fps_num / (static_cast<int64_t>(kAudioSampleRateHz) * fps_den);
}

Status AttachAudioToFrames(std::vector<AudioPacket> packets, int fps_num, int fps_den,
                           std::vector<EncodedFrame>* frames) {
  if (packets.empty()) return Status::Ok();
  if (!frames || frames->empty()) return InvalidArgument("audio without video frames");
  size_t frame = 0;
  for (AudioPacket& packet : packets) {
    const int64_t target = VideoFrameOfAudioPts(packet.pts, fps_num, fps_den);
    while (frame + 1 < frames->size() && (*frames)[frame + 1].header.pts() <= target) ++frame;
    if ((*frames)[frame].header.pts() > target && frame > 0)
      return InvalidArgument("audio packets out of order");
    EncodedFrame& owner = (*frames)[frame];
    if (owner.audio.empty()) owner.header.set_audio_pts(packet.pts);
    owner.audio.push_back(std::move(packet));
  }
  return Status::Ok();
}

}  // namespace facecast
