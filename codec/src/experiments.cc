#include "facecast/codec/experiments.h"

#include <time.h>

#include <deque>

#include "bilevel_mask.h"
#include "video_track.h"

namespace facecast {

Result<std::vector<ImageRgb8>> CodeNaivePacked(const std::vector<ImageRgb8>& maps, int fps,
                                               double crf, int64_t* bytes) {
  if (maps.empty()) return InvalidArgument("no maps to code");
  EncoderOptions options;
  options.lossless = false;
  proto::VideoTrack track;
  track.set_codec(proto::CODEC_H264_RGB);
  track.set_width(static_cast<uint32_t>(maps[0].width));
  track.set_height(static_cast<uint32_t>(maps[0].height));
  track.set_pixel_format("rgb24");
  track.set_lossless(true);  // pixel-format family for the decoder; the coding is lossy
  Result<av::TrackEncoder> encoder = av::TrackEncoder::Open(
      VideoCodec::kH264Rgb, options, av::TrackRate{false, 0, crf}, fps, 1, &track);
  if (!encoder.ok()) return encoder.status();
  Result<av::TrackDecoder> decoder = av::TrackDecoder::Open(track);
  if (!decoder.ok()) return decoder.status();
  std::deque<av::TrackPacket> packets;
  std::vector<ImageRgb8> decoded;
  *bytes = 0;
  for (size_t k = 0; k <= maps.size(); ++k) {
    if (k < maps.size()) {
      FACECAST_RETURN_IF_ERROR(
          encoder->Send([&](AVFrame* f) { return av::FillFrameFromRgb(maps[k], f); },
                        static_cast<int64_t>(k), k == 0));
    } else {
      FACECAST_RETURN_IF_ERROR(encoder->Flush());
    }
    FACECAST_RETURN_IF_ERROR(encoder->Drain(&packets));
    while (!packets.empty()) {
      *bytes += static_cast<int64_t>(packets.front().data.size());
      FACECAST_RETURN_IF_ERROR(
          decoder->Send(packets.front().data, packets.front().pts, packets.front().keyframe));
      packets.pop_front();
      const AVFrame* picture = nullptr;
      int64_t pts = 0;
      while (decoder->Receive(&picture, &pts).ok()) {
        ImageRgb8 image;
        FACECAST_RETURN_IF_ERROR(av::CopyFrameToRgb(picture, &image));
        decoded.push_back(std::move(image));
      }
    }
  }
  if (decoded.size() != maps.size()) return Internal("naive coding lost frames");
  return decoded;
}

namespace {
double ThreadSeconds() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}
}  // namespace

Result<MaskCodingResult> MeasureMaskCoding(const std::vector<std::vector<uint8_t>>& masks,
                                           int width, int height, MaskCodec codec, bool temporal,
                                           bool typical_prediction, int gop, int fps) {
  if (masks.empty()) return InvalidArgument("no masks to code");
  const size_t pixels = static_cast<size_t>(width) * static_cast<size_t>(height);
  for (const std::vector<uint8_t>& m : masks)
    if (m.size() != pixels) return InvalidArgument("mask size differs from width x height");
  MaskCodingResult result;
  result.exact = true;
  double encode_s = 0, decode_s = 0;
  const double frames = static_cast<double>(masks.size());
  if (codec == MaskCodec::kBilevel) {
    bilevel::MaskEncoder encoder(bilevel::MaskCoderOptions{temporal, typical_prediction});
    bilevel::MaskDecoder decoder(width, height);
    std::vector<uint8_t> packet, decoded;
    for (size_t k = 0; k < masks.size(); ++k) {
      double t = ThreadSeconds();
      FACECAST_RETURN_IF_ERROR(encoder.Encode(masks[k].data(), width, height,
                                              k % static_cast<size_t>(gop) == 0, &packet));
      encode_s += ThreadSeconds() - t;
      result.bytes += static_cast<int64_t>(packet.size());
      if (k == 0) result.keyframe_bytes = result.bytes;
      int w = 0, h = 0;
      t = ThreadSeconds();
      FACECAST_RETURN_IF_ERROR(decoder.Decode(packet.data(), packet.size(), &decoded, &w, &h));
      decode_s += ThreadSeconds() - t;
      for (size_t i = 0; i < pixels; ++i) result.exact &= decoded[i] == (masks[k][i] ? 1 : 0);
    }
  } else {
    EncoderOptions options;
    options.gop_size = gop;
    const VideoCodec video = codec == MaskCodec::kFfv1 ? VideoCodec::kFfv1 : VideoCodec::kH264;
    proto::VideoTrack track;
    track.set_codec(ToProtoCodec(video));
    track.set_width(static_cast<uint32_t>(width));
    track.set_height(static_cast<uint32_t>(height));
    track.set_lossless(true);
    track.set_pixel_format("gray");
    Result<av::TrackEncoder> encoder =
        av::TrackEncoder::Open(video, options, av::TrackRate{true, 0, 0}, fps, 1, &track);
    if (!encoder.ok()) return encoder.status();
    Result<av::TrackDecoder> decoder = av::TrackDecoder::Open(track);
    if (!decoder.ok()) return decoder.status();
    std::deque<av::TrackPacket> packets;
    size_t compared = 0;
    for (size_t k = 0; k <= masks.size(); ++k) {
      double t = ThreadSeconds();
      if (k < masks.size()) {
        FACECAST_RETURN_IF_ERROR(encoder->Send(
            [&](AVFrame* f) {
              for (int y = 0; y < height; ++y) {
                uint8_t* row = f->data[0] + static_cast<ptrdiff_t>(y) * f->linesize[0];
                const uint8_t* in = masks[k].data() + static_cast<size_t>(y) * width;
                for (int x = 0; x < width; ++x) row[x] = in[x] ? 255 : 0;
              }
              return Status::Ok();
            },
            static_cast<int64_t>(k), k % static_cast<size_t>(gop) == 0));
      } else {
        FACECAST_RETURN_IF_ERROR(encoder->Flush());
      }
      FACECAST_RETURN_IF_ERROR(encoder->Drain(&packets));
      encode_s += ThreadSeconds() - t;
      while (!packets.empty()) {
        const av::TrackPacket packet = std::move(packets.front());
        packets.pop_front();
        if (result.bytes == 0) result.keyframe_bytes = static_cast<int64_t>(packet.data.size());
        result.bytes += static_cast<int64_t>(packet.data.size());
        t = ThreadSeconds();
        FACECAST_RETURN_IF_ERROR(decoder->Send(packet.data, packet.pts, packet.keyframe));
        const AVFrame* picture = nullptr;
        int64_t pts = 0;
        while (decoder->Receive(&picture, &pts).ok()) {
          decode_s += ThreadSeconds() - t;
          if (pts < 0 || static_cast<size_t>(pts) >= masks.size()) return Internal("bad pts");
          const std::vector<uint8_t>& m = masks[static_cast<size_t>(pts)];
          for (int y = 0; y < height; ++y) {
            const uint8_t* row =
                picture->data[0] + static_cast<ptrdiff_t>(y) * picture->linesize[0];
            for (int x = 0; x < width; ++x)
              result.exact &= (row[x] == 255) == (m[static_cast<size_t>(y) * width + x] != 0);
          }
          ++compared;
          t = ThreadSeconds();
        }
        decode_s += ThreadSeconds() - t;
      }
    }
    if (compared != masks.size()) return Internal("the mask track lost frames");
  }
  result.encode_ms = 1000 * encode_s / frames;
  result.decode_ms = 1000 * decode_s / frames;
  return result;
}

}  // namespace facecast
