#include "commands.h"
namespace facecast::tools {
int RunConformance(int, char**) { return 1; }
}
