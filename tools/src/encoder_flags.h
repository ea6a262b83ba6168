// Command-line flags of the encoder options, shared by encode, demo and bench.
#pragma once

#include <vector>

#include "args.h"
#include "facecast/codec/options.h"

namespace facecast::tools {

void AppendEncoderFlags(std::vector<FlagSpec>* flags);
Result<EncoderOptions> EncoderOptionsFromArgs(const Args& args);
/// Parses "300k", "1.5M" or "250000" as bit/s.
Result<int64_t> ParseBitRate(const std::string& text);

}  // namespace facecast::tools
