#include "encoder_flags.h"

namespace facecast::tools {

void AppendEncoderFlags(std::vector<FlagSpec>* flags) {
  const EncoderOptions defaults;
  flags->push_back({"lossless", "", "lossless coding; decoded maps are bit-exact (the only mode "
                    "of format version 1)", ""});
  flags->push_back({"displacement-codec", "NAME", "ffv1, x264rgb or x265",
                    VideoCodecName(defaults.displacement_codec)});
  flags->push_back({"texture-codec", "NAME", "ffv1, x264rgb or x265",
                    VideoCodecName(defaults.texture_codec)});
  flags->push_back({"gop", "N", "frames from one keyframe to the next",
                    std::to_string(defaults.gop_size)});
  flags->push_back({"preset", "NAME", "x264/x265 speed preset", defaults.preset});
  flags->push_back({"threads", "N", "encoder threads per track", std::to_string(defaults.threads)});
  flags->push_back({"max-edge", "MM", "step-discontinuity threshold for meshing (mm)", "10"});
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
  options.lossless = true;
  FACECAST_RETURN_IF_ERROR(options.Validate());
  return options;
}

}  // namespace facecast::tools
