// Shared helpers of the synthesis tests: a small viseme-driven head and its frames.
#pragma once

#include <vector>

#include "facecast/capture/procedural_head.h"
#include "facecast/capture/speech/viseme.h"

namespace facecast::testing {

inline ProceduralHeadOptions SmallTalkingHead(const VisemeTimeline& timeline) {
  ProceduralHeadOptions options;
  options.map.width = 96;
  options.map.height = 96;
  options.texture_width = 96;
  options.texture_height = 96;
  options.visemes = timeline;
  return options;
}

/// Silence, then each viseme for `duration` s, then silence.
inline VisemeTimeline TimelineOf(const std::vector<Viseme>& visemes, double duration = 0.12) {
  VisemeTimeline timeline;
  double t = 0;
  timeline.push_back({Viseme::kSilence, 0.0, 0.2});
  t = 0.2;
  for (Viseme v : visemes) {
    timeline.push_back({v, t, t + duration});
    t += duration;
  }
  timeline.push_back({Viseme::kSilence, t, t + 0.2});
  return timeline;
}

inline std::vector<EllipsoidFrame> Render(const ProceduralHead& head, int count,
                                          std::vector<DisplacementMap>* truth = nullptr) {
  std::vector<EllipsoidFrame> frames;
  if (truth) truth->resize(static_cast<size_t>(count));
  for (int k = 0; k < count; ++k)
    frames.push_back(head.Frame(static_cast<uint32_t>(k), truth ? &(*truth)[k] : nullptr));
  return frames;
}

}  // namespace facecast::testing
