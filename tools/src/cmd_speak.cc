// facecast speak: placeholder until the speech work lands (replaced by its owner).
#include <iostream>

#include "commands.h"

namespace facecast::tools {
int RunSpeak(int, char**) {
  std::cerr << "facecast speak: not available in this build yet\n";
  return 1;
}
int RunEvalSpeech(int, char**) {
  std::cerr << "facecast: RunEvalSpeech not available in this build yet\n";
  return 1;
}
int RunBenchSpeak(int, char**) {
  std::cerr << "facecast: RunBenchSpeak not available in this build yet\n";
  return 1;
}
}  // namespace facecast::tools
