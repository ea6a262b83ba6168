// Options of the facecast encoder: codecs per track, lossless or lossy, GOP structure.
#pragma once

#include <string>

#include "facecast/capture/geometry.h"
#include "facecast/capture/maps.h"
#include "facecast/capture/status.h"
#include "facecast/proto/stream.pb.h"

namespace facecast {

/// Video codecs a track can use (libavcodec encoders in brackets).
enum class VideoCodec {
  kFfv1,     ///< FFV1 v3 [ffv1], lossless intra
  kH264Rgb,  ///< H.264 4:4:4 RGB [libx264rgb], lossless at qp 0
  kHevc,     ///< H.265 [libx265], lossless (x265 lossless=1) or lossy
  kH264,     ///< H.264 YUV [libx264], lossy only
};

/// Parses "ffv1", "x264rgb", "x265"/"hevc", "x264"/"h264"; error names the accepted values.
Result<VideoCodec> ParseVideoCodec(const std::string& name);
const char* VideoCodecName(VideoCodec codec);
proto::Codec ToProtoCodec(VideoCodec codec);
Result<VideoCodec> FromProtoCodec(proto::Codec codec);

/// What a stream carries, independent of how it is coded.
struct StreamParams {
  MapGeometry map;                                            ///< displacement map geometry
  double range_mm = DisplacementQuantiser::kDefaultRangeMm;   ///< 24-bit packing range
  int texture_width = 512;                                    ///< px
  int texture_height = 512;                                   ///< px
  int frame_rate_num = 25;                                    ///< frames per second =
  int frame_rate_den = 1;                                     ///<   num / den
  Status Validate() const;
};

struct EncoderOptions {
  /// Codec of the 24-bit packed displacement track. Default lossless H.264 RGB: of the
  /// candidates measured in docs/codec-selection.md (FFV1, x264rgb, x265) it is within 12% of
  /// the smallest stream and 3-10x faster.
  VideoCodec displacement_codec = VideoCodec::kH264Rgb;
  /// Codec of the texture track. Default lossless H.264 RGB (same measurement).
  VideoCodec texture_codec = VideoCodec::kH264Rgb;
  /// Lossless coding of both tracks; decoded maps are bit-exact. Only mode in format v1.
  bool lossless = true;
  /// Frames from one keyframe to the next (both tracks keyframe together). Default 25.
  int gop_size = 25;
  /// Encoder threads per track; 1 keeps output deterministic and measures one core.
  int threads = 1;
  /// x264/x265 speed preset ("ultrafast" .. "veryslow"). Default "ultrafast".
  std::string preset = "ultrafast";
  /// Step-discontinuity threshold written to the stream header for decoders (mm).
  double mesh_max_edge_mm = 10.0;

  Status Validate() const;
};

/// Builds the stream header for `params` coded with `options` (extradata not yet filled).
proto::StreamHeader MakeStreamHeader(const StreamParams& params, const EncoderOptions& options);
/// Checks a header read from untrusted bytes: version, units, geometry, sizes, codecs.
Status ValidateStreamHeader(const proto::StreamHeader& header);
/// Reads StreamParams back from a validated header.
StreamParams StreamParamsFromHeader(const proto::StreamHeader& header);

}  // namespace facecast
