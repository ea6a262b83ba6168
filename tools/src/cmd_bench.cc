#include "commands.h"
namespace facecast::tools {
int RunBench(int, char**) { return 1; }
}
