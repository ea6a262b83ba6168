// What the network subcommands (token, publish, subscribe) share: their argument handling
// and messages ("facecast CMD: message", usage errors followed by the help, exit code 2)
// and the --server/--room/--token/--ca/--insecure flags of publish and subscribe.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "args.h"
#include "facecast/client/client.h"

namespace facecast::tools {

/// Parses argv. Returns -1 to go on; otherwise the exit code after printing the help (0, for
/// --help) or a usage error (2: an unknown flag, a missing value, a positional argument).
int ParseNetArgs(Args* args, int argc, char** argv);
/// "facecast CMD: message", a blank line and the help on stderr; returns 2.
int UsageError(const Args& args, const std::string& message);
/// "facecast CMD: message" on stderr; returns 1.
int NetFail(const Args& args, const std::string& message);
/// "facecast CMD: message" on stderr (warnings and progress of a running command).
void NetNote(const Args& args, const std::string& message);

/// Args of a client command (publish, subscribe) with the hand-laid `help`: `flags` and the
/// flags every client command has, --server, --room, --token (required), --ca, --insecure.
Args ClientArgs(const std::string& command, const char* help, std::vector<FlagSpec> flags);
/// ParseNetArgs, then `options` from the client flags (client name "facecast CMD"),
/// validated. Returns -1 to go on, or the exit code.
int ParseClientArgs(Args* args, int argc, char** argv, client::ClientOptions* options);
/// --seconds N (a number >= 0) into `seconds`, left as it is when the flag is absent.
/// Returns -1 to go on, or the usage error's exit code.
int SecondsFromArgs(const Args& args, double* seconds);

/// Wall-clock time in microseconds: the frames' capture time and their receive latency.
int64_t UnixMicros();

}  // namespace facecast::tools
