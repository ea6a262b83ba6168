// facecast speak: placeholder until the speech work lands (replaced by its owner).
#include <iostream>

#include "commands.h"

namespace facecast::tools {
int RunSpeak(int, char**) {
  std::cerr << "facecast speak: not available in this build yet\n";
  return 1;
}
}  // namespace facecast::tools
