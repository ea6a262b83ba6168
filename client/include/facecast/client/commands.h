// Entry points of the `facecast token`, `facecast publish` and `facecast subscribe`
// subcommands. Each takes argv with argv[0] = the subcommand name, accepts --help, and
// returns the process exit code: 0 success, 1 failure (refused, unreachable, bad input),
// 2 usage error. Messages go to stderr, results (a token, statistics) to stdout.
#pragma once

namespace facecast::client {

/// facecast token --room R --role publish|subscribe --ttl SECONDS [--secret S]
/// Prints a token; the secret defaults to FACECAST_SECRET.
int RunTokenCommand(int argc, char** argv);

/// facecast publish --server HOST:PORT --room R --token T --source synth|FILE.mkv
///                  [--seconds N]
/// Sends the procedural head (encoded live) or an archive at its native frame rate.
int RunPublishCommand(int argc, char** argv);

/// facecast subscribe --server HOST:PORT --room R --token T [--seconds N]
///                    [--out DIR | --archive FILE.mkv | --stats]
/// Decodes into PLY meshes in DIR, re-muxes into an archive, or prints statistics lines.
int RunSubscribeCommand(int argc, char** argv);

}  // namespace facecast::client
