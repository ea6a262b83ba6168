#include "facecast/codec/options.h"

#include <cmath>
#include <cstdio>
#include <string>

#include "facecast/codec/audio.h"
#include "facecast/codec/encoder.h"

#include "facecast/model/proto_geometry.h"

namespace facecast {
namespace {
constexpr size_t kMaxExtradataBytes = 1u << 20;

void FillTrack(VideoCodec codec, TrackKind kind, int width, int height, bool lossless, int bits,
               proto::VideoTrack* track) {
  track->set_codec(ToProtoCodec(codec));
  track->set_width(static_cast<uint32_t>(width));
  track->set_height(static_cast<uint32_t>(height));
  track->set_lossless(lossless);
  track->set_pixel_format(TrackPixelFormat(codec, kind, lossless, bits));
}

Status ValidateTrack(const proto::VideoTrack& track, TrackKind kind, int bits, const char* name) {
  Result<VideoCodec> codec = FromProtoCodec(track.codec());
  if (!codec.ok()) return codec.status().WithContext(name);
  if (track.width() < 2 || track.height() < 2 ||
      track.width() > static_cast<uint32_t>(MapGeometry::kMaxDimension) ||
      track.height() > static_cast<uint32_t>(MapGeometry::kMaxDimension))
    return InvalidData(std::string(name) + " track size " + std::to_string(track.width()) + "x" +
                       std::to_string(track.height()) + " outside 2.." +
                       std::to_string(MapGeometry::kMaxDimension));
  const char* expected = TrackPixelFormat(*codec, kind, track.lossless(), bits);
  if (track.pixel_format() != expected)
    return Unsupported(std::string(name) + " track pixel format '" + track.pixel_format() +
                       "' is not supported with codec " + VideoCodecName(*codec) +
                       (track.lossless() ? " (lossless)" : " (lossy)"));
  if (track.extradata().size() > kMaxExtradataBytes)
    return InvalidData(std::string(name) + " track extradata larger than 1 MiB");
  return Status::Ok();
}
}  // namespace

const char* TrackPixelFormat(VideoCodec codec, TrackKind kind, bool lossless, int bits) {
  if (kind == TrackKind::kMask)
    return (codec == VideoCodec::kH264 || codec == VideoCodec::kFfv1) && lossless ? "gray" : "";
  if (lossless) {
    switch (codec) {
      case VideoCodec::kFfv1:
        return "bgr0";  // FFV1's 8-bit RGB mode (reversible colour transform)
      case VideoCodec::kH264Rgb:
        return "rgb24";
      case VideoCodec::kHevc:
        return "gbrp";
      case VideoCodec::kH264:
        return "";  // 4:2:0/4:4:4 YUV cannot hold RGB losslessly
    }
    return "";
  }
  if (codec != VideoCodec::kH264 && codec != VideoCodec::kHevc) return "";
  if (kind == TrackKind::kTexture) return "yuv420p";
  if (bits == 8) return "gray";
  if (bits <= 10) return "gray10le";
  return codec == VideoCodec::kHevc && bits <= 12 ? "gray12le" : "";
}

Result<MaskCodec> ParseMaskCodec(const std::string& name) {
  if (name == "bilevel") return MaskCodec::kBilevel;
  if (name == "x264" || name == "h264") return MaskCodec::kH264;
  if (name == "ffv1") return MaskCodec::kFfv1;
  return InvalidArgument("unknown mask codec '" + name + "' (expected bilevel, x264 or ffv1)");
}

const char* MaskCodecName(MaskCodec codec) {
  switch (codec) {
    case MaskCodec::kBilevel:
      return "bilevel";
    case MaskCodec::kH264:
      return "x264";
    case MaskCodec::kFfv1:
      return "ffv1";
  }
  return "?";
}

const char* MaskCodecName(proto::Codec codec) {
  switch (codec) {
    case proto::CODEC_BILEVEL_MASK:
      return "bilevel";
    case proto::CODEC_H264:
      return "x264";
    case proto::CODEC_FFV1:
      return "ffv1";
    default:
      return "unknown";
  }
}

Result<VideoCodec> ParseVideoCodec(const std::string& name) {
  if (name == "ffv1") return VideoCodec::kFfv1;
  if (name == "x264rgb" || name == "h264rgb") return VideoCodec::kH264Rgb;
  if (name == "x265" || name == "hevc") return VideoCodec::kHevc;
  if (name == "x264" || name == "h264") return VideoCodec::kH264;
  return InvalidArgument("unknown codec '" + name + "' (expected ffv1, x264rgb, x265 or x264)");
}

const char* VideoCodecName(VideoCodec codec) {
  switch (codec) {
    case VideoCodec::kFfv1:
      return "ffv1";
    case VideoCodec::kH264Rgb:
      return "x264rgb";
    case VideoCodec::kHevc:
      return "x265";
    case VideoCodec::kH264:
      return "x264";
  }
  return "?";
}

proto::Codec ToProtoCodec(VideoCodec codec) {
  switch (codec) {
    case VideoCodec::kFfv1:
      return proto::CODEC_FFV1;
    case VideoCodec::kH264Rgb:
      return proto::CODEC_H264_RGB;
    case VideoCodec::kHevc:
      return proto::CODEC_HEVC;
    case VideoCodec::kH264:
      return proto::CODEC_H264;
  }
  return proto::CODEC_UNSPECIFIED;
}

Result<VideoCodec> FromProtoCodec(proto::Codec codec) {
  switch (codec) {
    case proto::CODEC_FFV1:
      return VideoCodec::kFfv1;
    case proto::CODEC_H264_RGB:
      return VideoCodec::kH264Rgb;
    case proto::CODEC_HEVC:
      return VideoCodec::kHevc;
    case proto::CODEC_H264:
      return VideoCodec::kH264;
    default:
      return Unsupported("unsupported codec id " + std::to_string(static_cast<int>(codec)));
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

EncoderOptions LowRateProfile(int64_t bitrate_bps) {
  EncoderOptions options;
  options.lossless = false;
  options.displacement_codec = options.texture_codec = VideoCodec::kH264;
  options.bitrate_bps = bitrate_bps;
  options.preset = "veryfast";
  options.gop_size = 25;
  return options;
}

Status EncoderOptions::Validate() const {
  if (lossless) {
    if (displacement_codec == VideoCodec::kH264 || texture_codec == VideoCodec::kH264)
      return InvalidArgument(
          "codec x264 (YUV) cannot code losslessly in RGB; use ffv1, x264rgb "
          "or x265, or lossy mode");
  } else {
    for (VideoCodec codec : {displacement_codec, texture_codec})
      if (codec != VideoCodec::kH264 && codec != VideoCodec::kHevc)
        return InvalidArgument(std::string("lossy mode codes with x264 or x265, not ") +
                               VideoCodecName(codec));
    if (displacement_bits < 8 || displacement_bits > 12)
      return InvalidArgument("displacement bits must be in 8..12");
    if (displacement_codec == VideoCodec::kH264 && displacement_bits > 10)
      return Unsupported("x264 codes at most 10 bits per sample; use x265 for " +
                         std::to_string(displacement_bits) + " bits");
    if (bitrate_bps < 0) return InvalidArgument("bit rate must not be negative");
    if (bitrate_bps > 0 && bitrate_bps < 20000)
      return InvalidArgument("bit rate " + std::to_string(bitrate_bps) +
                             " bit/s is below the 20 kbit/s floor of a textured 3D stream");
    if (bitrate_bps > 2000000000) return InvalidArgument("bit rate above 2 Gbit/s");
    if (!(displacement_share == 0 || (displacement_share > 0 && displacement_share < 1)))
      return InvalidArgument("displacement share must be 0 (automatic) or in (0, 1)");
    if (!(texture_psnr_db >= 20 && texture_psnr_db <= 60))
      return InvalidArgument("texture PSNR target must be in 20..60 dB");
    if (max_error_mm < 0 || !std::isfinite(max_error_mm))
      return InvalidArgument("the error bound must be a non-negative number of mm");
    if (max_error_mm > 0 && max_error_mm < 0.005)
      return InvalidArgument(
          "an error bound below 0.005 mm is not reachable by lossy coding; "
          "use lossless mode");
    const bool automatic = window_min_mm == 0 && window_max_mm == 0;
    if (!automatic &&
        !(window_min_mm >= 0 && window_max_mm > window_min_mm && std::isfinite(window_max_mm)))
      return InvalidArgument("displacement window must satisfy 0 <= min < max");
    if (max_error_mm > 0 && !automatic) {
      // The window's own quantisation (uniform, RMS step / sqrt(12)) is a floor.
      const double floor_mm =
          (window_max_mm - window_min_mm) / ((1 << displacement_bits) - 1) / std::sqrt(12.0);
      if (max_error_mm < floor_mm)
        return InvalidArgument("error bound " + std::to_string(max_error_mm) +
                               " mm is below the quantisation floor " + std::to_string(floor_mm) +
                               " mm of a " + std::to_string(displacement_bits) + "-bit window");
    }
    if (!(displacement_crf >= 0 && displacement_crf <= 51 && texture_crf >= 0 && texture_crf <= 51))
      return InvalidArgument("CRF values must be in 0..51");
  }
  if (gop_size < 1 || gop_size > 10000) return InvalidArgument("GOP size outside 1..10000");
  if (threads < 1 || threads > 64) return InvalidArgument("threads outside 1..64");
  static const char* kPresets[] = {"ultrafast", "superfast", "veryfast", "faster",  "fast",
                                   "medium",    "slow",      "slower",   "veryslow"};
  bool known = false;
  for (const char* p : kPresets) known |= preset == p;
  if (!known) return InvalidArgument("unknown preset '" + preset + "' (ultrafast .. veryslow)");
  if (!(mesh_max_edge_mm > 0 && mesh_max_edge_mm < 1000))
    return InvalidArgument("mesh max edge must be in (0, 1000) mm");
  return Status::Ok();
}

proto::StreamHeader MakeStreamHeader(const StreamParams& params, const EncoderOptions& options,
                                     double window_min_mm, double window_max_mm) {
  proto::StreamHeader header;
  header.set_format_version(proto::FORMAT_VERSION_CURRENT);
  header.set_units("mm");
  ToProto(params.map, header.mutable_map());
  header.mutable_quantisation()->set_packing(proto::DISPLACEMENT_PACKING_RGB24);
  header.mutable_quantisation()->set_range_mm(params.range_mm);
  const int bits = options.lossless ? 24 : options.displacement_bits;
  FillTrack(options.displacement_codec, TrackKind::kDisplacement, params.map.width,
            params.map.height, options.lossless, bits, header.mutable_displacement());
  FillTrack(options.texture_codec, TrackKind::kTexture, params.texture_width, params.texture_height,
            options.lossless, bits, header.mutable_texture());
  if (!options.lossless) {
    proto::Quantisation* q = header.mutable_quantisation();
    q->set_packing(proto::DISPLACEMENT_PACKING_WINDOWED);
    q->set_bits(static_cast<uint32_t>(options.displacement_bits));
    q->set_window_min_mm(window_min_mm);
    q->set_window_max_mm(window_max_mm);
    if (options.mask_codec == MaskCodec::kBilevel) {
      proto::VideoTrack* mask = header.mutable_mask();
      mask->set_codec(proto::CODEC_BILEVEL_MASK);
      mask->set_width(static_cast<uint32_t>(params.map.width));
      mask->set_height(static_cast<uint32_t>(params.map.height));
      mask->set_lossless(true);
    } else {
      FillTrack(options.mask_codec == MaskCodec::kFfv1 ? VideoCodec::kFfv1 : VideoCodec::kH264,
                TrackKind::kMask, params.map.width, params.map.height, true, 8,
                header.mutable_mask());
    }
    // Informative: the split of the total (automatic: the total on both tracks, since the
    // loop moves the split as it goes).
    const double share = options.displacement_share;
    header.mutable_displacement()->set_bit_rate(
        static_cast<uint32_t>(options.bitrate_bps * (share > 0 ? share : 1)));
    header.mutable_texture()->set_bit_rate(
        static_cast<uint32_t>(options.bitrate_bps * (share > 0 ? 1 - share : 1)));
  }
  header.mutable_frame_rate()->set_num(params.frame_rate_num);
  header.mutable_frame_rate()->set_den(params.frame_rate_den);
  header.set_gop_size(static_cast<uint32_t>(options.gop_size));
  header.mutable_mesh()->set_max_edge_mm(options.mesh_max_edge_mm);
  header.set_encoder("facecast 0.1.0");
  return header;
}

Status ValidateStreamHeaderCommon(const proto::StreamHeader& header, int min_fps, int max_fps,
                                  const char* reader) {
  if (header.format_version() != proto::FORMAT_VERSION_CURRENT)
    return Unsupported("stream format version " + std::to_string(header.format_version()) +
                       " is not supported (this " + reader + " reads version " +
                       std::to_string(proto::FORMAT_VERSION_CURRENT) + ")");
  if (header.units() != "mm") return InvalidData("stream units must be \"mm\"");
  const int64_t num = header.frame_rate().num(), den = header.frame_rate().den();
  if (num <= 0 || den <= 0 || num < min_fps * den || num > max_fps * den)
    return InvalidData("frame rate must be " + std::to_string(min_fps) + ".." +
                       std::to_string(max_fps) + " fps");
  if (header.gop_size() < 1 || header.gop_size() > 10000) return InvalidData("bad GOP size");
  if (!(header.mesh().max_edge_mm() > 0 && header.mesh().max_edge_mm() < 1000))
    return InvalidData("mesh max edge must be in (0, 1000) mm");
  if (header.has_audio()) {
    Status audio = ValidateAudioTrack(header.audio());
    if (!audio.ok()) return audio.WithContext("stream header audio");
  }
  return Status::Ok();
}

Status ValidateStreamHeader(const proto::StreamHeader& header) {
  // Any positive rate up to 1000 fps (a rate below 1 fps is a valid, if odd, time lapse).
  FACECAST_RETURN_IF_ERROR(ValidateStreamHeaderCommon(header, 0, 1000, "decoder"));
  Result<MapGeometry> map = FromProto(header.map());
  if (!map.ok()) return map.status().WithContext("stream header map");
  const proto::Quantisation& q = header.quantisation();
  Status range = DisplacementQuantiser(q.range_mm()).Validate();
  if (!range.ok()) return InvalidData(range.message());
  if (q.packing() == proto::DISPLACEMENT_PACKING_RGB24) {
    if (!header.displacement().lossless() || !header.texture().lossless())
      return InvalidData("RGB24 packing requires lossless tracks");
    if (header.has_mask()) return InvalidData("RGB24 packing has no mask track");
    FACECAST_RETURN_IF_ERROR(
        ValidateTrack(header.displacement(), TrackKind::kDisplacement, 24, "displacement"));
  } else if (q.packing() == proto::DISPLACEMENT_PACKING_WINDOWED) {
    if (q.bits() < 8 || q.bits() > 12) return InvalidData("windowed packing needs 8..12 bits");
    if (!(q.window_min_mm() >= 0 && q.window_max_mm() > q.window_min_mm() &&
          q.window_max_mm() <= q.range_mm()))
      return InvalidData("displacement window must satisfy 0 <= min < max <= range");
    if (header.displacement().lossless())
      return InvalidData("windowed packing codes the displacement lossy");
    FACECAST_RETURN_IF_ERROR(ValidateTrack(header.displacement(), TrackKind::kDisplacement,
                                           static_cast<int>(q.bits()), "displacement"));
    if (!header.has_mask()) return InvalidData("windowed packing requires the mask track");
    if (header.mask().codec() == proto::CODEC_BILEVEL_MASK) {
      if (!header.mask().pixel_format().empty() || !header.mask().extradata().empty() ||
          !header.mask().lossless())
        return InvalidData(
            "bi-level mask track must be lossless, without pixel format or extradata");
    } else {
      FACECAST_RETURN_IF_ERROR(ValidateTrack(header.mask(), TrackKind::kMask, 8, "mask"));
    }
    if (header.mask().width() != header.map().width() ||
        header.mask().height() != header.map().height())
      return InvalidData("mask track size differs from the map geometry");
  } else {
    return Unsupported("unknown displacement packing " + std::to_string(q.packing()));
  }
  FACECAST_RETURN_IF_ERROR(
      ValidateTrack(header.texture(), TrackKind::kTexture, static_cast<int>(q.bits()), "texture"));
  if (header.displacement().width() != header.map().width() ||
      header.displacement().height() != header.map().height())
    return InvalidData("displacement track size differs from the map geometry");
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

std::string QualityShortfallNote(const EncoderOptions& options, const EncoderStats& stats,
                                 double fps) {
  if (options.lossless || options.bitrate_bps <= 0 || stats.frames_coded == 0) return "";
  std::string note;
  char text[256];
  const double kbps = static_cast<double>(options.bitrate_bps) / 1000;
  const double spent_kbps =
      static_cast<double>(stats.bits_spent) / static_cast<double>(stats.frames_coded) * fps / 1000;
  if (fps > 0 && spent_kbps > 1.05 * kbps) {
    std::snprintf(text, sizeof text, "the total came to %.0f kbit/s", spent_kbps);
    note += text;
  }
  if (options.displacement_share == 0 && std::isfinite(stats.last_texture_psnr_db) &&
      stats.last_texture_psnr_db > 0 && stats.last_texture_psnr_db < options.texture_psnr_db - 1) {
    std::snprintf(text, sizeof text, "the texture holds %.1f dB, not the %.1f dB target",
                  stats.last_texture_psnr_db, options.texture_psnr_db);
    if (!note.empty()) note += ", ";
    note += text;
  }
  if (options.max_error_mm <= 0 && stats.displacement_crf >= 50) {
    if (!note.empty()) note += ", and ";
    note += "the displacement is at its coarsest setting";
  }
  if (note.empty()) return "";
  std::snprintf(text, sizeof text,
                "note: at %.0f kbit/s this content cannot hold its quality: ", kbps);
  return text + note + " (a higher --bitrate restores it)";
}

}  // namespace facecast
