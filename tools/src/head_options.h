// Command-line flags shared by the commands that synthesise the procedural head.
#pragma once

#include <vector>

#include "args.h"
#include "facecast/capture/procedural_head.h"

namespace facecast::tools {

void AppendHeadFlags(std::vector<FlagSpec>* flags);
Result<ProceduralHeadOptions> HeadOptionsFromArgs(const Args& args);

}  // namespace facecast::tools
