#include "facecast/codec/experiments.h"

#include <deque>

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

}  // namespace facecast
