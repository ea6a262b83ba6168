// Seed inputs of fuzz_mask (length-prefixed bi-level mask packets), written by
// facecast_make_corpus into OUT/mask/.
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "bilevel_mask.h"

namespace facecast::fuzz_seeds {

/// (file name, bytes) of each seed: a keyframe and inter frames of a moving disc with a hole,
/// an empty and a full mask, intra-only packets without typical prediction, and a cut one.
inline std::vector<std::pair<std::string, std::vector<uint8_t>>> MaskSeeds() {
  auto disc = [](int w, int h, int shift) {
    std::vector<uint8_t> m(static_cast<size_t>(w) * static_cast<size_t>(h), 0);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const int dx = x - w / 2 - shift, dy = y - h / 2;
        const bool hole = x >= 10 + shift && x < 14 + shift && y >= 8 && y < 11;
        m[static_cast<size_t>(y) * w + x] = dx * dx + dy * dy < 100 && !hole ? 1 : 0;
      }
    return m;
  };
  auto append = [](std::vector<uint8_t>* out, const std::vector<uint8_t>& packet) {
    out->push_back(static_cast<uint8_t>(packet.size() & 0xFF));
    out->push_back(static_cast<uint8_t>(packet.size() >> 8));
    out->insert(out->end(), packet.begin(), packet.end());
  };
  std::vector<std::pair<std::string, std::vector<uint8_t>>> seeds;
  const int w = 32, h = 24;
  for (const bilevel::MaskCoderOptions options :
       {bilevel::MaskCoderOptions{true, true}, bilevel::MaskCoderOptions{false, false}}) {
    bilevel::MaskEncoder encoder(options);
    std::vector<uint8_t> bytes, packet;
    for (int k = 0; k < 4; ++k) {
      const std::vector<uint8_t> m = disc(w, h, k);
      if (!encoder.Encode(m.data(), w, h, k == 0, &packet).ok()) return {};
      append(&bytes, packet);
    }
    seeds.emplace_back(options.temporal ? "disc_4frames.bin" : "disc_4frames_intra.bin", bytes);
    if (options.temporal)
      seeds.emplace_back("disc_cut.bin",
                         std::vector<uint8_t>(bytes.begin(), bytes.begin() + bytes.size() / 2));
  }
  for (uint8_t value : {uint8_t{0}, uint8_t{1}}) {
    const std::vector<uint8_t> m(static_cast<size_t>(w) * static_cast<size_t>(h), value);
    bilevel::MaskEncoder encoder;
    std::vector<uint8_t> bytes, packet;
    if (!encoder.Encode(m.data(), w, h, true, &packet).ok()) return {};
    append(&bytes, packet);
    seeds.emplace_back(value ? "full.bin" : "empty.bin", bytes);
  }
  return seeds;
}

}  // namespace facecast::fuzz_seeds
