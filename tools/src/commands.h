// The facecast subcommands. Each takes argv with argv[0] = the subcommand name and returns
// the process exit code (0 success, 1 failure, 2 usage error).
#pragma once

namespace facecast::tools {
int RunDemo(int argc, char** argv);
int RunSynth(int argc, char** argv);
int RunEncode(int argc, char** argv);
int RunDecode(int argc, char** argv);
int RunInspect(int argc, char** argv);
int RunConformance(int argc, char** argv);
int RunBench(int argc, char** argv);
}  // namespace facecast::tools
