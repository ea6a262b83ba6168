// Command-line flags of the encoder options, shared by encode, demo and bench.
#pragma once

#include <vector>

#include "args.h"
#include "facecast/codec/options.h"

namespace facecast::tools {

void AppendEncoderFlags(std::vector<FlagSpec>* flags);
Result<EncoderOptions> EncoderOptionsFromArgs(const Args& args);

}  // namespace facecast::tools
