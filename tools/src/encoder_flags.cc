#include "encoder_flags.h"

#include <cstdlib>

namespace facecast::tools {

void AppendEncoderFlags(std::vector<FlagSpec>* flags) {
  const EncoderOptions defaults;
  flags->push_back({"lossless", "", "lossless coding; decoded maps are bit-exact (default)", ""});
  flags->push_back({"displacement-codec", "NAME",
                    "lossless: ffv1, x264rgb or x265; lossy: x264 "
                    "(default) or x265",
                    VideoCodecName(defaults.displacement_codec)});
  flags->push_back({"texture-codec", "NAME",
                    "lossless: ffv1, x264rgb or x265; lossy: x264 "
                    "(default) or x265",
                    VideoCodecName(defaults.texture_codec)});
  flags->push_back(
      {"gop", "N", "frames from one keyframe to the next", std::to_string(defaults.gop_size)});
  flags->push_back({"preset", "NAME", "x264/x265 speed preset", defaults.preset});
  flags->push_back({"threads", "N", "encoder threads per track", std::to_string(defaults.threads)});
  flags->push_back({"max-edge", "MM", "step-discontinuity threshold for meshing (mm)", "10"});
  flags->push_back({"lossy", "",
                    "lossy coding: windowed displacement (x264/x265), exact mask, "
                    "lossy texture; implied by --bitrate and --max-error",
                    ""});
  flags->push_back({"bitrate", "RATE", "lossy: total target bit rate, e.g. 300k or 1.5M", ""});
  flags->push_back({"max-error", "MM",
                    "lossy: hold the RMS displacement error per frame at or "
                    "below this bound (mm)",
                    ""});
  flags->push_back({"displacement-bits", "N", "lossy: bits per displacement sample (8..12)",
                    std::to_string(defaults.displacement_bits)});
  flags->push_back({"displacement-share", "F",
                    "lossy --bitrate: share of the video bit rate for "
                    "displacement, 0.01..0.99, or auto: the texture gets what holds "
                    "--texture-psnr, the displacement the rest",
                    "auto"});
  flags->push_back(
      {"texture-psnr", "DB", "lossy --bitrate, automatic split: texture PSNR to hold", "38.5"});
  flags->push_back(
      {"displacement-crf", "Q", "lossy without --bitrate: displacement quality", "18"});
  flags->push_back({"texture-crf", "Q", "lossy without --bitrate: texture quality", "24"});
  flags->push_back({"mask-codec", "NAME",
                    "lossy: codec of the exact validity mask: bilevel (context coder), "
                    "x264 (lossless H.264, the format before issue 15) or ffv1",
                    MaskCodecName(defaults.mask_codec)});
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

Result<EncoderOptions> EncoderOptionsFromArgs(const Args& args) {
  EncoderOptions options;
  Result<VideoCodec> displacement = ParseVideoCodec(args.Get("displacement-codec"));
  if (!displacement.ok()) return displacement.status().WithContext("--displacement-codec");
  Result<VideoCodec> texture = ParseVideoCodec(args.Get("texture-codec"));
  if (!texture.ok()) return texture.status().WithContext("--texture-codec");
  Result<int> gop = args.GetInt("gop", 1, 10000);
  if (!gop.ok()) return gop.status();
  Result<int> threads = args.GetInt("threads", 1, 64);
  if (!threads.ok()) return threads.status();
  Result<double> max_edge = args.GetDouble("max-edge", 0.001, 999);
  if (!max_edge.ok()) return max_edge.status();
  options.displacement_codec = *displacement;
  options.texture_codec = *texture;
  options.gop_size = *gop;
  options.threads = *threads;
  options.preset = args.Get("preset");
  options.mesh_max_edge_mm = *max_edge;
  const bool lossy = args.Has("lossy") || args.Has("bitrate") || args.Has("max-error");
  if (lossy && args.Has("lossless"))
    return InvalidArgument("--lossless contradicts --lossy, --bitrate and --max-error");
  options.lossless = !lossy;
  if (lossy) {
    // Lossy tracks code with x264 unless a lossy-capable codec was named.
    if (!args.Has("displacement-codec")) options.displacement_codec = VideoCodec::kH264;
    if (!args.Has("texture-codec")) options.texture_codec = VideoCodec::kH264;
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
    }
    Result<int> bits = args.GetInt("displacement-bits", 8, 12);
    if (!bits.ok()) return bits.status();
    options.displacement_bits = *bits;
    if (args.Get("displacement-share") != "auto") {
      Result<double> share = args.GetDouble("displacement-share", 0.01, 0.99);
      if (!share.ok()) return share.status();
      options.displacement_share = *share;
    }
    Result<double> psnr = args.GetDouble("texture-psnr", 20, 60);
    if (!psnr.ok()) return psnr.status();
    options.texture_psnr_db = *psnr;
    Result<double> dcrf = args.GetDouble("displacement-crf", 0, 51);
    if (!dcrf.ok()) return dcrf.status();
    Result<double> tcrf = args.GetDouble("texture-crf", 0, 51);
    if (!tcrf.ok()) return tcrf.status();
    options.displacement_crf = *dcrf;
    options.texture_crf = *tcrf;
    Result<MaskCodec> mask = ParseMaskCodec(args.Get("mask-codec"));
    if (!mask.ok()) return mask.status().WithContext("--mask-codec");
    options.mask_codec = *mask;
    options.mask_temporal = !args.Has("mask-intra");
    options.mask_typical_prediction = !args.Has("mask-no-tp");
  }
  FACECAST_RETURN_IF_ERROR(options.Validate());
  return options;
}

}  // namespace facecast::tools
