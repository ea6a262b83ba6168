#include "encoder_flags.h"

#include <cstdio>
#include <cstdlib>

namespace facecast::tools {

void AppendEncoderFlags(std::vector<FlagSpec>* flags, const EncoderOptions& profile) {
  auto number = [](double value) {
    char text[32];
    std::snprintf(text, sizeof text, "%g", value);
    return std::string(text);
  };
  flags->push_back({"lossless", "", "lossless coding; decoded maps are bit-exact", ""});
  flags->push_back({"displacement-codec", "NAME",
                    "lossless: ffv1, x264rgb or x265; lossy: x264 "
                    "(default) or x265",
                    VideoCodecName(profile.displacement_codec)});
  flags->push_back({"texture-codec", "NAME",
                    "lossless: ffv1, x264rgb or x265; lossy: x264 "
                    "(default) or x265",
                    VideoCodecName(profile.texture_codec)});
  flags->push_back(
      {"gop", "N", "frames from one keyframe to the next", std::to_string(profile.gop_size)});
  flags->push_back({"preset", "NAME", "x264/x265 speed preset", profile.preset});
  flags->push_back({"threads", "N", "encoder threads per track", std::to_string(profile.threads)});
  flags->push_back({"max-edge", "MM", "step-discontinuity threshold for meshing (mm)",
                    number(profile.mesh_max_edge_mm)});
  flags->push_back({"lossy", "",
                    "lossy coding: windowed displacement (x264/x265), exact mask, "
                    "lossy texture; implied by --bitrate and --max-error",
                    ""});
  flags->push_back({"bitrate", "RATE", "lossy: total target bit rate, e.g. 300k or 1.5M",
                    profile.bitrate_bps > 0 ? number(profile.bitrate_bps / 1000.0) + "k" : ""});
  flags->push_back({"max-error", "MM",
                    "lossy: hold the RMS displacement error per frame at or "
                    "below this bound (mm)",
                    ""});
  flags->push_back({"displacement-bits", "N", "lossy: bits per displacement sample (8..12)",
                    std::to_string(profile.displacement_bits)});
  flags->push_back({"displacement-share", "F",
                    "lossy --bitrate: share of the video bit rate for "
                    "displacement, 0.01..0.99, or auto: the texture gets what holds "
                    "--texture-psnr, the displacement the rest",
                    profile.displacement_share > 0 ? number(profile.displacement_share) : "auto"});
  flags->push_back({"texture-psnr", "DB", "lossy --bitrate, automatic split: texture PSNR to hold",
                    number(profile.texture_psnr_db)});
  flags->push_back({"displacement-crf", "Q", "lossy without --bitrate: displacement quality",
                    number(profile.displacement_crf)});
  flags->push_back({"texture-crf", "Q", "lossy without --bitrate: texture quality",
                    number(profile.texture_crf)});
  flags->push_back({"mask-codec", "NAME",
                    "lossy: codec of the exact validity mask: bilevel (context coder), "
                    "x264 (lossless H.264, the format before issue 15) or ffv1",
                    MaskCodecName(profile.mask_codec)});
  flags->push_back({"mask-intra", "", "lossy, bilevel mask: no temporal context", ""});
  flags->push_back({"mask-no-tp", "", "lossy, bilevel mask: no typical-row prediction", ""});
}

Result<int64_t> ParseBitRate(const std::string& text) {
  char* end = nullptr;
  const double value = std::strtod(text.c_str(), &end);
  double scale = 1;
  const std::string suffix = end ? end : "";
  if (suffix == "k" || suffix == "K")
    scale = 1e3;
  else if (suffix == "m" || suffix == "M")
    scale = 1e6;
  else if (!suffix.empty())
    return InvalidArgument("bit rate '" + text + "' is not a number with an optional k or M");
  if (text.empty() || !(value > 0) || value * scale > 2e9)
    return InvalidArgument("bit rate '" + text + "' must be positive and at most 2000M");
  return static_cast<int64_t>(value * scale);
}

Result<EncoderOptions> EncoderOptionsFromArgs(const Args& args, const EncoderOptions& profile) {
  EncoderOptions options = profile;
  if (args.Has("displacement-codec")) {
    Result<VideoCodec> codec = ParseVideoCodec(args.Get("displacement-codec"));
    if (!codec.ok()) return codec.status().WithContext("--displacement-codec");
    options.displacement_codec = *codec;
  }
  if (args.Has("texture-codec")) {
    Result<VideoCodec> codec = ParseVideoCodec(args.Get("texture-codec"));
    if (!codec.ok()) return codec.status().WithContext("--texture-codec");
    options.texture_codec = *codec;
  }
  // Each numeric flag, when given, replaces the profile's value (Args::SetIfGiven).
  FACECAST_RETURN_IF_ERROR(args.SetIfGiven("gop", 1, 10000, &options.gop_size));
  FACECAST_RETURN_IF_ERROR(args.SetIfGiven("threads", 1, 64, &options.threads));
  FACECAST_RETURN_IF_ERROR(args.SetIfGiven("max-edge", 0.001, 999, &options.mesh_max_edge_mm));
  if (args.Has("preset")) options.preset = args.Get("preset");
  const bool lossy_flag = args.Has("lossy") || args.Has("bitrate") || args.Has("max-error");
  if (lossy_flag && args.Has("lossless"))
    return InvalidArgument("--lossless contradicts --lossy, --bitrate and --max-error");
  if (args.Has("lossless") && !profile.lossless) {
    // A lossy profile switched to lossless: the lossless default codecs unless named.
    const EncoderOptions lossless;
    options.lossless = true;
    options.bitrate_bps = 0;
    if (!args.Has("displacement-codec")) options.displacement_codec = lossless.displacement_codec;
    if (!args.Has("texture-codec")) options.texture_codec = lossless.texture_codec;
  }
  if (lossy_flag && profile.lossless) {
    options.lossless = false;
    // Lossy tracks code with x264 unless a lossy-capable codec was named.
    if (!args.Has("displacement-codec")) options.displacement_codec = VideoCodec::kH264;
    if (!args.Has("texture-codec")) options.texture_codec = VideoCodec::kH264;
    options.bitrate_bps = 0;  // constant quality unless --bitrate
  }
  if (!options.lossless) {
    if (args.Has("bitrate")) {
      Result<int64_t> rate = ParseBitRate(args.Get("bitrate"));
      if (!rate.ok()) return rate.status();
      options.bitrate_bps = *rate;
    }
    if (args.Has("max-error")) {
      Result<double> bound = args.GetDouble("max-error", -1e9, 1000);
      if (!bound.ok()) return bound.status();
      if (*bound <= 0) return InvalidArgument("--max-error must be a positive number of mm");
      options.max_error_mm = *bound;
      if (!args.Has("bitrate")) options.bitrate_bps = 0;
    }
    FACECAST_RETURN_IF_ERROR(
        args.SetIfGiven("displacement-bits", 8, 12, &options.displacement_bits));
    if (args.Has("displacement-share")) {
      if (args.Get("displacement-share") == "auto") {
        options.displacement_share = 0;
      } else {
        FACECAST_RETURN_IF_ERROR(
            args.SetIfGiven("displacement-share", 0.01, 0.99, &options.displacement_share));
      }
    }
    FACECAST_RETURN_IF_ERROR(args.SetIfGiven("texture-psnr", 20, 60, &options.texture_psnr_db));
    FACECAST_RETURN_IF_ERROR(args.SetIfGiven("displacement-crf", 0, 51, &options.displacement_crf));
    FACECAST_RETURN_IF_ERROR(args.SetIfGiven("texture-crf", 0, 51, &options.texture_crf));
    if (args.Has("mask-codec")) {
      Result<MaskCodec> mask = ParseMaskCodec(args.Get("mask-codec"));
      if (!mask.ok()) return mask.status().WithContext("--mask-codec");
      options.mask_codec = *mask;
    }
    if (args.Has("mask-intra")) options.mask_temporal = false;
    if (args.Has("mask-no-tp")) options.mask_typical_prediction = false;
  } else if (lossy_flag || args.Has("displacement-bits") || args.Has("displacement-share") ||
             args.Has("texture-psnr") || args.Has("displacement-crf") || args.Has("texture-crf") ||
             args.Has("mask-codec") || args.Has("mask-intra") || args.Has("mask-no-tp")) {
    return InvalidArgument("the lossy settings need --lossy (or --bitrate / --max-error)");
  }
  FACECAST_RETURN_IF_ERROR(options.Validate());
  return options;
}

}  // namespace facecast::tools
