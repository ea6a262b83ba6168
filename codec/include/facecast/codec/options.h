// Options of the facecast encoder: codecs per track, lossless or lossy, GOP structure.
#pragma once

#include <string>

#include "facecast/model/geometry.h"
#include "facecast/model/maps.h"
#include "facecast/model/status.h"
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

/// Codecs of the validity mask of lossy streams (docs/mask-coding.md compares them).
enum class MaskCodec {
  kBilevel,  ///< facecast's bi-level context coder (CODEC_BILEVEL_MASK, docs/format.md §3.3)
  kH264,     ///< lossless 8-bit gray H.264 [libx264 qp 0] (the format before issue 15)
  kFfv1,     ///< lossless 8-bit gray FFV1 [ffv1], intra only
};
/// Parses "bilevel", "x264"/"h264", "ffv1"; the error names the accepted values.
Result<MaskCodec> ParseMaskCodec(const std::string& name);
const char* MaskCodecName(MaskCodec codec);
/// Human-readable name of the mask codec a stream header states ("bilevel", "x264", ...).
const char* MaskCodecName(proto::Codec codec);

/// What a stream carries, independent of how it is coded.
struct StreamParams {
  MapGeometry map;                                           ///< displacement map geometry
  double range_mm = DisplacementQuantiser::kDefaultRangeMm;  ///< 24-bit packing range
  int texture_width = 512;                                   ///< px
  int texture_height = 512;                                  ///< px
  int frame_rate_num = 25;                                   ///< frames per second =
  int frame_rate_den = 1;                                    ///<   num / den
  Status Validate() const;
};

/// Which track a picture belongs to (the mask track exists in lossy mode only).
enum class TrackKind { kDisplacement, kTexture, kMask };

struct EncoderOptions {
  /// Codec of the displacement track. Lossless: ffv1, x264rgb or x265 on the 24-bit packed
  /// map; default x264rgb, which of the candidates measured in docs/codec-selection.md is
  /// within 12% of the smallest stream and 3-10x faster. Lossy: x264 (10-bit monochrome) or
  /// x265 (10- or 12-bit monochrome) on the windowed map.
  VideoCodec displacement_codec = VideoCodec::kH264Rgb;
  /// Codec of the texture track. Lossless: ffv1, x264rgb or x265 (default x264rgb). Lossy:
  /// x264 or x265 in 4:2:0.
  VideoCodec texture_codec = VideoCodec::kH264Rgb;
  /// Lossless coding of every track; decoded maps are bit-exact. Default true. When false,
  /// the displacement is re-quantised to `displacement_bits` over a window and coded lossy,
  /// the mask travels exact in its own lossless track, and the texture is coded lossy.
  bool lossless = true;
  /// Frames from one keyframe to the next (all tracks keyframe together). Default 25.
  int gop_size = 25;
  /// Encoder threads per track; 1 keeps output deterministic and measures one core.
  int threads = 1;
  /// x264/x265 speed preset ("ultrafast" .. "veryslow"). Default "ultrafast".
  std::string preset = "ultrafast";
  /// Step-discontinuity threshold written to the stream header for decoders (mm).
  double mesh_max_edge_mm = 10.0;

  // ---- lossy mode only ----
  /// Total target bit rate (displacement + texture + mask + frame headers) in bit/s; 0
  /// selects constant-quality coding with the CRFs below. Default 0. With x264 on both
  /// tracks a closed loop holds the total: after every frame it compares the bits spent by
  /// all tracks and headers with the target so far and sets the next frame's CRFs from a
  /// per-track rate model (bits halve per +6 CRF) refitted on every coded frame; the first
  /// frame's CRFs come from a trial intra coding of that frame. With x265 the two tracks
  /// run x265's own average-bit-rate control on the total less a fixed header allowance.
  int64_t bitrate_bps = 0;
  /// Share of the video bit rate (the total less the measured mask and frame-header bits)
  /// given to the displacement track: 0 = automatic (default), or an explicit value in
  /// (0, 1). Automatic: with x264 on both tracks the texture track gets the rate that holds
  /// `texture_psnr_db` (its quality is steered by the PSNR of its own decoded pictures) and
  /// the displacement track gets the rest of the total, which gives the least geometric
  /// error the target allows (both errors fall as their rates grow); the texture never takes
  /// more than `1 - kMinDisplacementShare` of the video rate. With x265 (no closed loop)
  /// automatic means 0.25.
  double displacement_share = 0;
  /// Automatic split: texture PSNR to hold (dB, RGB, over the texture pixels whose
  /// displacement sample is valid). Default 38.5: the 38 dB target plus a margin for the
  /// frame-to-frame spread of the loop (docs/results.md).
  double texture_psnr_db = 38.5;
  /// Automatic split: the displacement track's least share of the video rate.
  static constexpr double kMinDisplacementShare = 0.15;
  /// When > 0, the displacement track's quality is steered frame by frame so that the RMS
  /// displacement error over valid pixels stays at or below this bound (mm). Default 0.
  double max_error_mm = 0;
  /// Bits per sample of the windowed displacement (8..12; x264 supports at most 10).
  /// Default 10.
  int displacement_bits = 10;
  /// Displacement window in mm; both 0 = automatic: the first frame's valid range widened by
  /// 20% on either side. Values outside the window are clamped.
  double window_min_mm = 0;
  double window_max_mm = 0;
  /// Codec of the exact validity mask. Default kBilevel (9x smaller than the lossless
  /// H.264 mask on a captured session, docs/mask-coding.md); kH264 writes the format used
  /// before issue 15.
  MaskCodec mask_codec = MaskCodec::kBilevel;
  /// Bi-level mask coder only: use the previous mask as context on inter frames (default
  /// true) and the per-row typical prediction (default true). Off: measured alternatives.
  bool mask_temporal = true;
  bool mask_typical_prediction = true;
  /// Constant-quality settings when bitrate_bps == 0 (x264/x265 CRF, 0..51).
  double displacement_crf = 18;
  double texture_crf = 24;

  Status Validate() const;
};

/// The low-rate profile for teleconference endpoints and distribution: lossy, x264 on both
/// tracks (H.264 4:2:0 texture, which browsers' WebCodecs decode), the closed-loop rate
/// control at `bitrate_bps` in total (default 300 kbit/s) with the automatic split, preset
/// "veryfast" (real time for a 256x256 map and a 512x512 texture on one core), GOP 25.
/// What `publish` sends by default and `eval chain` measures.
EncoderOptions LowRateProfile(int64_t bitrate_bps = 300000);

/// Builds the stream header for `params` coded with `options` (extradata not yet filled).
/// `window_min_mm`/`window_max_mm` are the resolved lossy window (ignored when lossless).
proto::StreamHeader MakeStreamHeader(const StreamParams& params, const EncoderOptions& options,
                                     double window_min_mm = 0, double window_max_mm = 0);
/// FFmpeg pixel format name a track of `kind` uses with `codec`.
const char* TrackPixelFormat(VideoCodec codec, TrackKind kind, bool lossless, int bits);
/// Checks a header read from untrusted bytes: version, units, geometry, sizes, codecs.
Status ValidateStreamHeader(const proto::StreamHeader& header);
/// The part of ValidateStreamHeader that holds for every stream whatever it carries (video
/// tracks or, in viseme mode, a viseme library): format version, units, a frame rate of
/// `min_fps`..`max_fps` frames per second, GOP size, mesh parameters and the audio track.
/// `reader` names the caller in the version message ("decoder", "viseme receiver").
Status ValidateStreamHeaderCommon(const proto::StreamHeader& header, int min_fps, int max_fps,
                                  const char* reader);
/// Reads StreamParams back from a validated header.
StreamParams StreamParamsFromHeader(const proto::StreamHeader& header);

}  // namespace facecast
