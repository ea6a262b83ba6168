// Bi-level (1 bit per pixel) coder of the validity mask of lossy streams (private to codec/):
// an LZMA-style adaptive binary range coder with 11-bit probabilities, contexts from a
// JBIG-like causal template and, on inter frames, the co-located 3x3 neighbourhood of the
// previous mask. docs/format.md §3.3 specifies the bitstream exactly.
#pragma once

#include <cstdint>
#include <vector>

#include "facecast/model/status.h"

namespace facecast::bilevel {

/// Version byte of every mask packet.
constexpr uint8_t kPacketVersion = 1;
/// Packet header bytes (version, width, height, flags) and trailer bytes (CRC-32).
constexpr size_t kHeaderBytes = 6;
constexpr size_t kTrailerBytes = 4;
/// Flag bits of the packet header's sixth byte.
constexpr uint8_t kFlagKeyframe = 1;     ///< spatial contexts only, all state reset
constexpr uint8_t kFlagTypicalRows = 2;  ///< every row starts with a "typical row" flag
/// Adaptive state of one context: probability of a 0 (units of 2^-16) and updates so far
/// (saturating at 3).
struct Context {
  uint16_t p = 1u << 15;
  uint8_t updates = 0;
};

/// Largest width or height a packet can state.
constexpr int kMaxDimension = 65535;

/// How the encoder codes; every choice is signalled in the packet, so any decoder reads it.
struct MaskCoderOptions {
  /// Inter frames (not at a GOP start) use the previous mask as context. Default true. When
  /// false every packet is a keyframe.
  bool temporal = true;
  /// Typical prediction: a flag per row says "this row equals its reference row" (the row
  /// above on keyframes, the same row of the previous mask on inter frames), and such rows
  /// code no pixels. Default true.
  bool typical_prediction = true;
};

/// Encodes a sequence of masks; inter packets depend on every packet since the last keyframe.
class MaskEncoder {
 public:
  explicit MaskEncoder(const MaskCoderOptions& options = {}) : options_(options) {}
  /// Codes `mask` (width * height bytes, rows top to bottom, nonzero = measured) into
  /// `packet`. `keyframe` forces spatial contexts only; the first packet and one after a size
  /// change are keyframes whatever it says.
  [[nodiscard]] Status Encode(const uint8_t* mask, int width, int height, bool keyframe,
                              std::vector<uint8_t>* packet);

 private:
  MaskCoderOptions options_;
  std::vector<uint8_t> previous_;  // padded reference plane (see bilevel_mask.cc)
  std::vector<Context> probabilities_;
  int width_ = 0, height_ = 0;
  bool has_reference_ = false;
};

/// Decodes mask packets; refuses packets larger than the caps it was made with.
class MaskDecoder {
 public:
  /// `max_width` x `max_height` px: the stream header's map size.
  MaskDecoder(int max_width, int max_height) : max_width_(max_width), max_height_(max_height) {}
  /// Decodes one packet into `mask` (width * height bytes, 0 or 1) and its size. Errors
  /// (kInvalidData) for a truncated, corrupted or oversized packet or an inter packet without
  /// its reference; after an error only a keyframe decodes.
  [[nodiscard]] Status Decode(const uint8_t* data, size_t size, std::vector<uint8_t>* mask,
                              int* width, int* height);
  /// Forgets the reference: the next packet must be a keyframe.
  void Reset() { has_reference_ = false; }

 private:
  int max_width_, max_height_;
  std::vector<uint8_t> previous_, current_;
  std::vector<Context> probabilities_;
  int width_ = 0, height_ = 0;
  bool has_reference_ = false;
};

}  // namespace facecast::bilevel
