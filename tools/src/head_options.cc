#include "head_options.h"

namespace facecast::tools {

void AppendHeadFlags(std::vector<FlagSpec>* flags) {
  flags->push_back({"seed", "S", "procedural head seed (skin detail, motion phase)", "1"});
  flags->push_back({"map-size", "N", "displacement map width and height in px", "256"});
  flags->push_back({"texture-size", "N", "texture map width and height in px", "512"});
  flags->push_back({"fps", "F", "frame rate", "25"});
  flags->push_back({"alpha", "A", "ellipsoid axis ratio |v3|/|v1| (thesis eq. 4.4)", "1.5"});
}

Result<ProceduralHeadOptions> HeadOptionsFromArgs(const Args& args) {
  ProceduralHeadOptions options;
  Result<int> seed = args.GetInt("seed", 0, 1 << 30);
  if (!seed.ok()) return seed.status();
  Result<int> map_size = args.GetInt("map-size", 8, MapGeometry::kMaxDimension);
  if (!map_size.ok()) return map_size.status();
  Result<int> texture_size = args.GetInt("texture-size", 8, MapGeometry::kMaxDimension);
  if (!texture_size.ok()) return texture_size.status();
  Result<int> fps = args.GetInt("fps", 1, 240);
  if (!fps.ok()) return fps.status();
  Result<double> alpha = args.GetDouble("alpha", 0.1, 10);
  if (!alpha.ok()) return alpha.status();
  options.seed = static_cast<uint32_t>(*seed);
  options.map.width = options.map.height = *map_size;
  options.texture_width = options.texture_height = *texture_size;
  options.frame_rate = *fps;
  options.map.alpha = *alpha;
  FACECAST_RETURN_IF_ERROR(options.Validate());
  return options;
}

}  // namespace facecast::tools
