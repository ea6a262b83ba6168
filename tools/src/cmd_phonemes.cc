// facecast phonemes: placeholder until the speech work lands (replaced by its owner).
#include <iostream>

#include "commands.h"

namespace facecast::tools {
int RunPhonemes(int, char**) {
  std::cerr << "facecast phonemes: not available in this build yet\n";
  return 1;
}
int RunEvalPhonemes(int, char**) {
  std::cerr << "facecast: RunEvalPhonemes not available in this build yet\n";
  return 1;
}
}  // namespace facecast::tools
