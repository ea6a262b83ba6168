// Command-line flags of the encoder options, shared by encode, demo and bench.
#pragma once

#include <vector>

#include "args.h"
#include "facecast/codec/options.h"

namespace facecast::tools {

/// The encoder flags, their help showing `profile`'s values as the defaults.
void AppendEncoderFlags(std::vector<FlagSpec>* flags, const EncoderOptions& profile = {});
/// `profile` (EncoderOptions() for encode and transcode: lossless; LowRateProfile() for
/// publish) with every flag given on the command line applied over it. --lossless, or --lossy,
/// --bitrate or --max-error, switch the mode; switching a lossless profile to lossy codes both
/// tracks with x264 unless a codec is named, and --max-error without --bitrate steers by the
/// error bound alone. Validated.
Result<EncoderOptions> EncoderOptionsFromArgs(const Args& args, const EncoderOptions& profile = {});
/// Parses "300k", "1.5M" or "250000" as bit/s.
Result<int64_t> ParseBitRate(const std::string& text);

}  // namespace facecast::tools
