// libFuzzer target: the viseme-library file parser and the viseme-mode packet parser
// (thesis ch. 6 synthesis). An even first byte feeds the rest to DecodeVisemeLibrary, an odd
// one to DecodeVisemePacket; a library that parses must re-encode and parse again equally.
#include <cstddef>
#include <cstdint>
#include <cstdlib>

#include "facecast/capture/synthesis/speech_synthesis.h"
#include "facecast/capture/synthesis/viseme_library.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace facecast;
  if (size < 1) return 0;
  if (data[0] & 1) {
    Result<VisemeStreamPacket> packet = DecodeVisemePacket(data + 1, size - 1, Pose{});
    if (packet.ok() && packet->events.size() > 64) std::abort();
    return 0;
  }
  Result<VisemeLibrary> library = DecodeVisemeLibrary(data + 1, size - 1);
  if (!library.ok()) return 0;
  Result<std::vector<uint8_t>> again = EncodeVisemeLibrary(*library);
  if (!again.ok()) std::abort();
  Result<VisemeLibrary> back = DecodeVisemeLibrary(again->data(), again->size());
  if (!back.ok() || back->entries.size() != library->entries.size()) std::abort();
  return 0;
}
