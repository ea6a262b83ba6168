// Audio I/O with libavformat/libavcodec (demux + decode anything FFmpeg reads) and
// libswresample (mix to mono, resample, convert to s16), plus a plain WAV writer.
#include "facecast/capture/speech/audio.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>

#include "facecast/av/ffmpeg.h"

extern "C" {
#include <libavutil/channel_layout.h>
#include <libavutil/error.h>
#include <libavutil/opt.h>
#include <libswresample/swresample.h>
}

namespace facecast {
namespace {

using av::CodecContextPtr;
using av::FramePtr;
using av::PacketPtr;
using FormatInputPtr = av::InputContextPtr;
using SwrPtr = av::ResamplerPtr;

std::string AvError(int code) { return av::ErrorString(code); }

// Bounds on what a decoded frame may claim before we build a resampler for it.
constexpr int kMaxInputRateHz = 768000;
constexpr int kMaxInputChannels = 64;

// Converts decoded frames of any layout/format/rate to mono s16 at a fixed rate, appending to
// a clip with a cap on the number of samples.
class MonoConverter {
 public:
  MonoConverter(int rate_hz, size_t max_samples) : rate_hz_(rate_hz), max_samples_(max_samples) {
    clip_.sample_rate_hz = rate_hz;
  }
  ~MonoConverter() { av_channel_layout_uninit(&in_layout_); }
  MonoConverter(const MonoConverter&) = delete;
  MonoConverter& operator=(const MonoConverter&) = delete;

  // Converts one input block (nullptr data to flush).
  Status Add(const uint8_t* const* data, int samples, const AVChannelLayout& layout, int format,
             int rate) {
    if (rate <= 0 || rate > kMaxInputRateHz) {
      return InvalidData("audio sample rate " + std::to_string(rate) + " Hz out of range");
    }
    if (layout.nb_channels <= 0 || layout.nb_channels > kMaxInputChannels) {
      return InvalidData("audio with " + std::to_string(layout.nb_channels) + " channels");
    }
    if (samples < 0 || samples > (1 << 24)) return InvalidData("implausible audio frame size");
    if (!swr_ || rate != in_rate_ || format != in_format_ ||
        av_channel_layout_compare(&layout, &in_layout_) != 0) {
      FACECAST_RETURN_IF_ERROR(Flush());
      FACECAST_RETURN_IF_ERROR(Configure(layout, format, rate));
    }
    return Convert(data, samples);
  }

  // Drains the resampler's delay line.
  Status Flush() {
    if (!swr_) return Status::Ok();
    Status s = Convert(nullptr, 0);
    swr_.reset();
    return s;
  }

  AudioClip Take() { return std::move(clip_); }

 private:
  Status Configure(const AVChannelLayout& layout, int format, int rate) {
    av_channel_layout_uninit(&in_layout_);
    AVChannelLayout in = {};
    // Files that give only a channel count (unspecified order) get the default layout.
    if (layout.order == AV_CHANNEL_ORDER_UNSPEC) {
      av_channel_layout_default(&in, layout.nb_channels);
    } else if (av_channel_layout_copy(&in, &layout) < 0) {
      return Internal("cannot copy the channel layout");
    }
    AVChannelLayout mono = AV_CHANNEL_LAYOUT_MONO;
    SwrContext* raw = nullptr;
    int err = swr_alloc_set_opts2(&raw, &mono, AV_SAMPLE_FMT_S16, rate_hz_, &in,
                                  static_cast<AVSampleFormat>(format), rate, 0, nullptr);
    av_channel_layout_uninit(&in);
    SwrPtr swr(raw);
    if (err < 0 || !swr) return Internal("swr_alloc_set_opts2: " + AvError(err));
    if ((err = swr_init(swr.get())) < 0) {
      return InvalidData("cannot convert this audio format: " + AvError(err));
    }
    swr_ = std::move(swr);
    in_rate_ = rate;
    in_format_ = format;
    if (av_channel_layout_copy(&in_layout_, &layout) < 0) {
      return Internal("cannot copy the channel layout");
    }
    return Status::Ok();
  }

  Status Convert(const uint8_t* const* data, int samples) {
    const int capacity = swr_get_out_samples(swr_.get(), samples);
    if (capacity < 0) return Internal("swr_get_out_samples failed");
    if (capacity == 0) return Status::Ok();
    const size_t old = clip_.samples.size();
    if (old + static_cast<size_t>(capacity) > max_samples_ + rate_hz_) {
      // Allow a little slack for the resampler's rounding, then enforce the exact cap below.
      return ResourceExhausted("audio longer than the " + std::to_string(max_samples_ / rate_hz_) +
                               " s limit");
    }
    clip_.samples.resize(old + static_cast<size_t>(capacity));
    uint8_t* out[1] = {reinterpret_cast<uint8_t*>(clip_.samples.data() + old)};
    const int produced =
        swr_convert(swr_.get(), out, capacity, const_cast<const uint8_t**>(data), samples);
    if (produced < 0) {
      clip_.samples.resize(old);
      return InvalidData("resampling failed: " + AvError(produced));
    }
    clip_.samples.resize(old + static_cast<size_t>(produced));
    if (clip_.samples.size() > max_samples_) {
      return ResourceExhausted("audio longer than the " + std::to_string(max_samples_ / rate_hz_) +
                               " s limit");
    }
    return Status::Ok();
  }

  int rate_hz_;
  size_t max_samples_;
  AudioClip clip_;
  SwrPtr swr_;
  int in_rate_ = 0, in_format_ = -1;
  AVChannelLayout in_layout_ = {};
};

Result<AudioClip> DecodeOpened(AVFormatContext* format, const AudioReadOptions& options) {
  int err = avformat_find_stream_info(format, nullptr);
  if (err < 0) return InvalidData("cannot read stream information: " + AvError(err));
  const int stream_index = av_find_best_stream(format, AVMEDIA_TYPE_AUDIO, -1, -1, nullptr, 0);
  if (stream_index < 0) return InvalidData("no audio stream");
  const AVCodecParameters* par = format->streams[stream_index]->codecpar;
  const AVCodec* codec = avcodec_find_decoder(par->codec_id);
  if (codec == nullptr) {
    return Unsupported(std::string("no decoder for audio codec ") +
                       avcodec_get_name(par->codec_id));
  }
  CodecContextPtr decoder(avcodec_alloc_context3(codec));
  if (!decoder) return Internal("avcodec_alloc_context3 failed");
  if ((err = avcodec_parameters_to_context(decoder.get(), par)) < 0) {
    return InvalidData("bad audio parameters: " + AvError(err));
  }
  decoder->thread_count = 1;
  if ((err = avcodec_open2(decoder.get(), codec, nullptr)) < 0) {
    return InvalidData(std::string("cannot open the ") + codec->name + " decoder: " + AvError(err));
  }

  const size_t max_samples = static_cast<size_t>(options.max_duration_s * options.target_rate_hz);
  MonoConverter converter(options.target_rate_hz, max_samples);
  PacketPtr packet(av_packet_alloc());
  FramePtr frame(av_frame_alloc());
  if (!packet || !frame) return Internal("out of memory");

  int bad_packets = 0, good_frames = 0;
  auto drain = [&]() -> Status {
    while (true) {
      const int r = avcodec_receive_frame(decoder.get(), frame.get());
      if (r == AVERROR(EAGAIN) || r == AVERROR_EOF) return Status::Ok();
      if (r < 0) {
        ++bad_packets;
        return Status::Ok();
      }
      ++good_frames;
      Status s = converter.Add(frame->extended_data, frame->nb_samples, frame->ch_layout,
                               frame->format, frame->sample_rate);
      av_frame_unref(frame.get());
      FACECAST_RETURN_IF_ERROR(s);
    }
  };
  while ((err = av_read_frame(format, packet.get())) >= 0) {
    if (packet->stream_index == stream_index) {
      const int r = avcodec_send_packet(decoder.get(), packet.get());
      if (r < 0 && r != AVERROR(EAGAIN)) ++bad_packets;  // corrupted packet: skip it
      av_packet_unref(packet.get());
      FACECAST_RETURN_IF_ERROR(drain());
    } else {
      av_packet_unref(packet.get());
    }
  }
  if (err != AVERROR_EOF && good_frames == 0) {
    return InvalidData("cannot read the audio: " + AvError(err));
  }
  if (avcodec_send_packet(decoder.get(), nullptr) >= 0) FACECAST_RETURN_IF_ERROR(drain());
  FACECAST_RETURN_IF_ERROR(converter.Flush());
  AudioClip clip = converter.Take();
  if (clip.samples.empty()) {
    return InvalidData(bad_packets > 0 ? "no decodable audio (corrupted data)"
                                       : "the audio stream holds no samples");
  }
  return clip;
}

const AVInputFormat* FindFormat(const AudioReadOptions& options, Status* status) {
  if (options.format.empty()) return nullptr;
  const AVInputFormat* f = av_find_input_format(options.format.c_str());
  if (f == nullptr) *status = InvalidArgument("unknown audio format '" + options.format + "'");
  return f;
}

}  // namespace

std::vector<float> AudioClip::ToFloat() const {
  std::vector<float> out(samples.size());
  for (size_t i = 0; i < samples.size(); ++i) out[i] = samples[i] / 32768.0f;
  return out;
}

Status AudioReadOptions::Validate() const {
  if (target_rate_hz < 1000 || target_rate_hz > 192000) {
    return InvalidArgument("target_rate_hz must be in 1000..192000");
  }
  if (!(max_duration_s > 0) || max_duration_s > 86400) {
    return InvalidArgument("max_duration_s must be in (0, 86400]");
  }
  if (max_input_bytes <= 0) return InvalidArgument("max_input_bytes must be positive");
  return Status::Ok();
}

Result<AudioClip> ReadAudioFile(const std::string& path, const AudioReadOptions& options) {
  FACECAST_RETURN_IF_ERROR(options.Validate());
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    return IoError("cannot open '" + path + "': not a readable file");
  }
  const auto bytes = std::filesystem::file_size(path, ec);
  if (ec) return IoError("cannot stat '" + path + "': " + ec.message());
  if (bytes == 0) return InvalidData("'" + path + "' is empty");
  if (static_cast<int64_t>(bytes) > options.max_input_bytes) {
    return ResourceExhausted("'" + path + "' is larger than the input limit");
  }
  Status status;
  const AVInputFormat* forced = FindFormat(options, &status);
  FACECAST_RETURN_IF_ERROR(status);
  AVFormatContext* raw = nullptr;
  const int err = avformat_open_input(&raw, path.c_str(), forced, nullptr);
  if (err < 0) {
    if (err == AVERROR(ENOENT) || err == AVERROR(EACCES)) {
      return IoError("cannot open '" + path + "': " + AvError(err));
    }
    return InvalidData("'" + path + "' is not a readable audio file: " + AvError(err));
  }
  FormatInputPtr format(raw);
  Result<AudioClip> clip = DecodeOpened(format.get(), options);
  if (!clip.ok()) return clip.status().WithContext(path);
  return clip;
}

Result<AudioClip> ReadAudioMemory(const uint8_t* data, size_t size,
                                  const AudioReadOptions& options) {
  FACECAST_RETURN_IF_ERROR(options.Validate());
  if (data == nullptr || size == 0) return InvalidData("empty audio buffer");
  if (static_cast<int64_t>(size) > options.max_input_bytes) {
    return ResourceExhausted("audio buffer larger than the input limit");
  }
  Status status;
  const AVInputFormat* forced = FindFormat(options, &status);
  FACECAST_RETURN_IF_ERROR(status);
  av::MemoryReader reader{data, size, 0};
  Result<av::IoContextPtr> opened = av::OpenMemoryIo(&reader);
  if (!opened.ok()) return opened.status();
  av::IoContextPtr io = std::move(*opened);
  AVFormatContext* raw = avformat_alloc_context();
  if (raw == nullptr) return Internal("avformat_alloc_context failed");
  raw->pb = io.get();
  raw->flags |= AVFMT_FLAG_CUSTOM_IO;
  // On failure avformat_open_input frees the context (not the custom AVIOContext).
  const int err = avformat_open_input(&raw, nullptr, forced, nullptr);
  if (err < 0) return InvalidData("not a readable audio file: " + AvError(err));
  FormatInputPtr format(raw);
  Result<AudioClip> clip = DecodeOpened(format.get(), options);
  format.reset();  // before the AVIOContext it reads from
  return clip;
}

Result<AudioClip> ResampleAudio(const AudioClip& clip, int rate_hz) {
  if (rate_hz < 1000 || rate_hz > 192000) return InvalidArgument("rate out of range");
  if (clip.sample_rate_hz == rate_hz) return clip;
  const double seconds = clip.DurationSeconds() + 1.0;
  MonoConverter converter(rate_hz, static_cast<size_t>(seconds * rate_hz) + 1024);
  AVChannelLayout mono = AV_CHANNEL_LAYOUT_MONO;
  const uint8_t* in[1] = {reinterpret_cast<const uint8_t*>(clip.samples.data())};
  // Feed in blocks so that one call's output buffer stays small.
  constexpr size_t kBlock = 1 << 16;
  for (size_t offset = 0; offset < clip.samples.size(); offset += kBlock) {
    const int n = static_cast<int>(std::min(kBlock, clip.samples.size() - offset));
    in[0] = reinterpret_cast<const uint8_t*>(clip.samples.data() + offset);
    FACECAST_RETURN_IF_ERROR(converter.Add(in, n, mono, AV_SAMPLE_FMT_S16, clip.sample_rate_hz));
  }
  FACECAST_RETURN_IF_ERROR(converter.Flush());
  return converter.Take();
}

std::vector<uint8_t> EncodeWav(const AudioClip& clip) {
  const uint32_t data_bytes = static_cast<uint32_t>(clip.samples.size() * 2);
  std::vector<uint8_t> out(44 + static_cast<size_t>(data_bytes));
  size_t at = 0;
  auto put32 = [&](uint32_t v) {
    for (int i = 0; i < 4; ++i) out[at++] = static_cast<uint8_t>(v >> (8 * i));
  };
  auto put16 = [&](uint16_t v) {
    out[at++] = static_cast<uint8_t>(v);
    out[at++] = static_cast<uint8_t>(v >> 8);
  };
  auto tag = [&](const char(&t)[5]) {
    for (int i = 0; i < 4; ++i) out[at++] = static_cast<uint8_t>(t[i]);
  };
  const uint32_t rate = static_cast<uint32_t>(clip.sample_rate_hz);
  tag("RIFF");
  put32(36 + data_bytes);
  tag("WAVE");
  tag("fmt ");
  put32(16);
  put16(1);  // PCM
  put16(1);  // mono
  put32(rate);
  put32(rate * 2);  // byte rate
  put16(2);         // block align
  put16(16);        // bits per sample
  tag("data");
  put32(data_bytes);
  for (int16_t s : clip.samples) put16(static_cast<uint16_t>(s));
  return out;
}

Status WriteWav(const std::string& path, const AudioClip& clip) {
  if (clip.sample_rate_hz <= 0) return InvalidArgument("clip without a sample rate");
  if (clip.samples.size() > (size_t{1} << 30)) return InvalidArgument("clip too long for WAV");
  const std::vector<uint8_t> bytes = EncodeWav(clip);
  std::ofstream file(path, std::ios::binary | std::ios::trunc);
  if (!file) return IoError("cannot create '" + path + "'");
  file.write(reinterpret_cast<const char*>(bytes.data()),
             static_cast<std::streamsize>(bytes.size()));
  if (!file) return IoError("cannot write '" + path + "'");
  return Status::Ok();
}

AudioLevels MeasureLevels(const AudioClip& clip) {
  AudioLevels levels;
  if (clip.samples.empty()) return levels;
  double sum = 0;
  int peak = 0;
  size_t clipped = 0;
  for (int16_t s : clip.samples) {
    const int a = std::abs(static_cast<int>(s));
    sum += static_cast<double>(s) * s;
    peak = std::max(peak, a);
    if (a >= 32440) ++clipped;  // within 1% of full scale
  }
  levels.rms = std::sqrt(sum / clip.samples.size()) / 32768.0;
  levels.peak = peak / 32768.0;
  levels.clipped_fraction = static_cast<double>(clipped) / clip.samples.size();
  return levels;
}

}  // namespace facecast
