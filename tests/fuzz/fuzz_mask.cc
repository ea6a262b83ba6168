// libFuzzer target: the bi-level mask decoder (codec/src/bilevel_mask.h). The input is a
// sequence of packets, each behind a 2-byte little-endian length, fed to one decoder capped
// at 64x64 px, so inter packets meet the references earlier packets left. A packet that
// decodes must give a mask of the size it states with 0/1 samples only.
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <vector>

#include "bilevel_mask.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  facecast::bilevel::MaskDecoder decoder(64, 64);
  std::vector<uint8_t> mask;
  size_t position = 0;
  while (position + 2 <= size) {
    const size_t length = std::min<size_t>(
        static_cast<size_t>(data[position] | data[position + 1] << 8), size - position - 2);
    position += 2;
    int width = 0, height = 0;
    if (decoder.Decode(data + position, length, &mask, &width, &height).ok()) {
      if (width < 1 || height < 1 || width > 64 || height > 64 ||
          mask.size() != static_cast<size_t>(width) * static_cast<size_t>(height))
        std::abort();
      for (uint8_t v : mask)
        if (v > 1) std::abort();
    }
    position += length;
  }
  return 0;
}
