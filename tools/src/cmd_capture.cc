// Reconstruction commands (thesis ch. 3-4). Being implemented (issue 3).
#include "args.h"
#include "commands.h"

namespace facecast::tools {
namespace {
int NotYet(const char* name) {
  return Fail(name, Unsupported("not implemented in this build yet (issue 3)"));
}
}  // namespace
int RunCapture(int, char**) { return NotYet("capture"); }
int RunCalibrate(int, char**) { return NotYet("calibrate"); }
int RunStereo(int, char**) { return NotYet("stereo"); }
int RunBenchCapture(int, char**) { return NotYet("bench"); }
}  // namespace facecast::tools
