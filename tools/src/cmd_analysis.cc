// facecast register|filter|align: placeholder until the analysis work lands (replaced by its
// owner).
#include <iostream>

#include "commands.h"

namespace facecast::tools {
namespace {
int NotYet(const char* name) {
  std::cerr << "facecast " << name << ": not available in this build yet\n";
  return 1;
}
}  // namespace
int RunRegister(int, char**) { return NotYet("register"); }
int RunFilter(int, char**) { return NotYet("filter"); }
int RunAlign(int, char**) { return NotYet("align"); }
}  // namespace facecast::tools
namespace facecast::tools {
int RunEvalFilter(int, char**) { return NotYet("eval filter"); }
int RunEvalAlignment(int, char**) { return NotYet("eval alignment"); }
int RunBenchFilterAlign(int, char**) { return NotYet("bench filter|alignment"); }
}  // namespace facecast::tools
