#include "facecast/codec/options.h"

#include <cmath>
#include <string>

#include "facecast/capture/proto_convert.h"

namespace facecast {
namespace {
constexpr size_t kMaxExtradataBytes = 1u << 20;

const char* PixelFormatOf(VideoCodec codec) {
  switch (codec) {
    case VideoCodec::kFfv1:
      return "bgr0";  // FFV1's 8-bit RGB mode (coded with its reversible colour transform)
    case VideoCodec::kHevc:
      return "gbrp";
    case VideoCodec::kH264Rgb:
      return "rgb24";
    case VideoCodec::kH264:
      return "yuv444p";
  }
  return "";
}

void FillTrack(VideoCodec codec, int width, int height, bool lossless, proto::VideoTrack* track) {
  track->set_codec(ToProtoCodec(codec));
  track->set_width(static_cast<uint32_t>(width));
  track->set_height(static_cast<uint32_t>(height));
  track->set_lossless(lossless);
  track->set_pixel_format(PixelFormatOf(codec));
}

Status ValidateTrack(const proto::VideoTrack& track, const char* name) {
  Result<VideoCodec> codec = FromProtoCodec(track.codec());
  if (!codec.ok()) return codec.status().WithContext(name);
  if (track.width() < 2 || track.height() < 2 ||
      track.width() > static_cast<uint32_t>(MapGeometry::kMaxDimension) ||
      track.height() > static_cast<uint32_t>(MapGeometry::kMaxDimension))
    return InvalidData(std::string(name) + " track size " + std::to_string(track.width()) + "x" +
                       std::to_string(track.height()) + " outside 2.." +
                       std::to_string(MapGeometry::kMaxDimension));
  if (track.pixel_format() != PixelFormatOf(*codec))
    return Unsupported(std::string(name) + " track pixel format '" + track.pixel_format() +
                       "' is not supported with codec " + VideoCodecName(*codec));
  if (!track.lossless())
    return Unsupported(std::string(name) + " track is lossy; format version 1 decoders of "
                       "this build support lossless tracks only");
  if (track.extradata().size() > kMaxExtradataBytes)
    return InvalidData(std::string(name) + " track extradata larger than 1 MiB");
  return Status::Ok();
}
}  // namespace

Result<VideoCodec> ParseVideoCodec(const std::string& name) {
  if (name == "ffv1") return VideoCodec::kFfv1;
  if (name == "x264rgb" || name == "h264rgb") return VideoCodec::kH264Rgb;
  if (name == "x265" || name == "hevc") return VideoCodec::kHevc;
  if (name == "x264" || name == "h264") return VideoCodec::kH264;
  return InvalidArgument("unknown codec '" + name + "' (expected ffv1, x264rgb, x265 or x264)");
}

const char* VideoCodecName(VideoCodec codec) {
  switch (codec) {
    case VideoCodec::kFfv1: return "ffv1";
    case VideoCodec::kH264Rgb: return "x264rgb";
    case VideoCodec::kHevc: return "x265";
    case VideoCodec::kH264: return "x264";
  }
  return "?";
}

proto::Codec ToProtoCodec(VideoCodec codec) {
  switch (codec) {
    case VideoCodec::kFfv1: return proto::CODEC_FFV1;
    case VideoCodec::kH264Rgb: return proto::CODEC_H264_RGB;
    case VideoCodec::kHevc: return proto::CODEC_HEVC;
    case VideoCodec::kH264: return proto::CODEC_H264;
  }
  return proto::CODEC_UNSPECIFIED;
}

Result<VideoCodec> FromProtoCodec(proto::Codec codec) {
  switch (codec) {
    case proto::CODEC_FFV1: return VideoCodec::kFfv1;
    case proto::CODEC_H264_RGB: return VideoCodec::kH264Rgb;
    case proto::CODEC_HEVC: return VideoCodec::kHevc;
    case proto::CODEC_H264: return VideoCodec::kH264;
    default: return Unsupported("unsupported codec id " + std::to_string(static_cast<int>(codec)));
  }
}

Status StreamParams::Validate() const {
  FACECAST_RETURN_IF_ERROR(map.Validate());
  FACECAST_RETURN_IF_ERROR(DisplacementQuantiser(range_mm).Validate());
  if (texture_width < 2 || texture_height < 2 || texture_width > MapGeometry::kMaxDimension ||
      texture_height > MapGeometry::kMaxDimension)
    return InvalidArgument("texture size outside 2.." + std::to_string(MapGeometry::kMaxDimension));
  if (frame_rate_num <= 0 || frame_rate_den <= 0 ||
      frame_rate_num > 1000 * static_cast<int64_t>(frame_rate_den))
    return InvalidArgument("frame rate must be positive and at most 1000 fps");
  return Status::Ok();
}

Status EncoderOptions::Validate() const {
  if (!lossless)
    return Unsupported("lossy coding is not available in this build; use --lossless");
  if (displacement_codec == VideoCodec::kH264 || texture_codec == VideoCodec::kH264)
    return InvalidArgument("codec x264 (YUV) cannot code losslessly in RGB; use ffv1, x264rgb "
                           "or x265");
  if (gop_size < 1 || gop_size > 10000) return InvalidArgument("GOP size outside 1..10000");
  if (threads < 1 || threads > 64) return InvalidArgument("threads outside 1..64");
  static const char* kPresets[] = {"ultrafast", "superfast", "veryfast", "faster", "fast",
                                   "medium",    "slow",      "slower",   "veryslow"};
  bool known = false;
  for (const char* p : kPresets) known |= preset == p;
  if (!known) return InvalidArgument("unknown preset '" + preset + "' (ultrafast .. veryslow)");
  if (!(mesh_max_edge_mm > 0 && mesh_max_edge_mm < 1000))
    return InvalidArgument("mesh max edge must be in (0, 1000) mm");
  return Status::Ok();
}

proto::StreamHeader MakeStreamHeader(const StreamParams& params, const EncoderOptions& options) {
  proto::StreamHeader header;
  header.set_format_version(proto::FORMAT_VERSION_CURRENT);
  header.set_units("mm");
  ToProto(params.map, header.mutable_map());
  header.mutable_quantisation()->set_packing(proto::DISPLACEMENT_PACKING_RGB24);
  header.mutable_quantisation()->set_range_mm(params.range_mm);
  FillTrack(options.displacement_codec, params.map.width, params.map.height, options.lossless,
            header.mutable_displacement());
  FillTrack(options.texture_codec, params.texture_width, params.texture_height, options.lossless,
            header.mutable_texture());
  header.mutable_frame_rate()->set_num(params.frame_rate_num);
  header.mutable_frame_rate()->set_den(params.frame_rate_den);
  header.set_gop_size(static_cast<uint32_t>(options.gop_size));
  header.mutable_mesh()->set_max_edge_mm(options.mesh_max_edge_mm);
  header.set_encoder("facecast 0.1.0");
  return header;
}

Status ValidateStreamHeader(const proto::StreamHeader& header) {
  if (header.format_version() != proto::FORMAT_VERSION_CURRENT)
    return Unsupported("stream format version " + std::to_string(header.format_version()) +
                       " is not supported (this decoder reads version " +
                       std::to_string(proto::FORMAT_VERSION_CURRENT) + ")");
  if (header.units() != "mm") return InvalidData("stream units must be \"mm\"");
  Result<MapGeometry> map = FromProto(header.map());
  if (!map.ok()) return map.status().WithContext("stream header map");
  if (header.quantisation().packing() != proto::DISPLACEMENT_PACKING_RGB24)
    return Unsupported("unknown displacement packing");
  Status range = DisplacementQuantiser(header.quantisation().range_mm()).Validate();
  if (!range.ok()) return InvalidData(range.message());
  FACECAST_RETURN_IF_ERROR(ValidateTrack(header.displacement(), "displacement"));
  FACECAST_RETURN_IF_ERROR(ValidateTrack(header.texture(), "texture"));
  if (header.displacement().width() != header.map().width() ||
      header.displacement().height() != header.map().height())
    return InvalidData("displacement track size differs from the map geometry");
  const int64_t num = header.frame_rate().num(), den = header.frame_rate().den();
  if (num <= 0 || den <= 0 || num > 1000 * den)
    return InvalidData("frame rate must be positive and at most 1000 fps");
  if (header.gop_size() < 1 || header.gop_size() > 10000) return InvalidData("bad GOP size");
  if (!(header.mesh().max_edge_mm() > 0 && header.mesh().max_edge_mm() < 1000))
    return InvalidData("mesh max edge must be in (0, 1000) mm");
  return Status::Ok();
}

StreamParams StreamParamsFromHeader(const proto::StreamHeader& header) {
  StreamParams params;
  params.map = FromProto(header.map()).value();
  params.range_mm = header.quantisation().range_mm();
  params.texture_width = static_cast<int>(header.texture().width());
  params.texture_height = static_cast<int>(header.texture().height());
  params.frame_rate_num = header.frame_rate().num();
  params.frame_rate_den = header.frame_rate().den();
  return params;
}

}  // namespace facecast
