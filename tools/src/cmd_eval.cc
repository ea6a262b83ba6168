// Thesis ch. 5 evaluations and benchmarks. Being implemented (issue 6).
#include "args.h"
#include "commands.h"

namespace facecast::tools {
int RunEval(int, char**) {
  return Fail("eval", Unsupported("not implemented in this build yet (issue 6)"));
}
int RunBenchAnalysis(int, char**) {
  return Fail("bench", Unsupported("not implemented in this build yet (issue 6)"));
}
}  // namespace facecast::tools
