// Helpers shared by the speech commands (speech_tools.h).
#include "speech_tools.h"

#include <cmath>
#include <utility>
#include <vector>

namespace facecast::tools {

ProceduralHeadOptions HeadFor(const Args& args, const VisemeTimeline& timeline) {
  ProceduralHeadOptions o;
  o.map.width = o.map.height = std::stoi(args.Get("map-size"));
  o.texture_width = o.texture_height = std::stoi(args.Get("texture-size"));
  o.visemes = timeline;
  return o;
}

Result<VisemeLibrary> TrainLibrary(const ProceduralHeadOptions& head_options,
                                   const VisemeTimeline& timeline, int* frames_rendered,
                                   FlowEstimator flow) {
  ProceduralHeadOptions o = head_options;
  o.visemes = timeline;
  FACECAST_RETURN_IF_ERROR(o.Validate());
  const ProceduralHead head(o);
  const int count = static_cast<int>(std::ceil(timeline.back().end_s * o.frame_rate));
  std::vector<EllipsoidFrame> frames;
  frames.reserve(static_cast<size_t>(count));
  for (int k = 0; k < count; ++k) frames.push_back(head.Frame(static_cast<uint32_t>(k)));
  if (frames_rendered) *frames_rendered = count;
  VisemeLibraryOptions library_options;
  library_options.frame_rate = o.frame_rate;
  library_options.flow = std::move(flow);
  return BuildVisemeLibrary(frames, timeline, o.range_mm, o.map, library_options);
}

}  // namespace facecast::tools
