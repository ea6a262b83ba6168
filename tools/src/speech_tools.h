// Helpers the speech commands (thesis §6.2-6.3: eval speech, bench speak) share: the head of
// the --map-size/--texture-size flags and the viseme library trained on its frames.
#pragma once

#include "args.h"
#include "facecast/capture/procedural_head.h"
#include "facecast/capture/synthesis/viseme_library.h"
#include "facecast/model/status.h"

namespace facecast::tools {

/// The procedural head of --map-size and --texture-size speaking `timeline`.
ProceduralHeadOptions HeadFor(const Args& args, const VisemeTimeline& timeline);

/// The viseme library built from the head's frames of `timeline`; `*frames_rendered` (when
/// set) counts them.
Result<VisemeLibrary> TrainLibrary(const ProceduralHeadOptions& head_options,
                                   const VisemeTimeline& timeline, int* frames_rendered,
                                   FlowEstimator flow = {});

}  // namespace facecast::tools
