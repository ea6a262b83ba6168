#include "bilevel_mask.h"

#include <zlib.h>

#include <algorithm>
#include <string>

namespace facecast::bilevel {
namespace {

// Probabilities are of the bit being 0, in units of 2^-16 (docs/format.md §3.3.2). LZMA uses
// 11 bits; with its update that floors the cost of a certain pixel at 0.022 bit, 1440 bits for
// a 256x256 mask of nothing but background, more than the whole mask budget. 16 bits (with
// the update below) floor it at 0.0003 bit.
constexpr int kProbBits = 16;
constexpr uint32_t kProbOne = 1u << kProbBits;
// Adaptation: the k-th update of a context (k = 1, 2, ...) moves p 2^-min(k, 4) of the way to
// the coded bit, so a fresh context learns fast and a seasoned one averages over ~16 bits.
constexpr int kMaxMoveBits = 4;
constexpr uint32_t kTop = 1u << 24;
constexpr int kRangeInitBytes = 5;

// Context tables: 2^10 spatial (keyframe) contexts, 2^11 inter contexts, then the typical-row
// flags (keyframe or inter, previous row typical or not).
constexpr size_t kIntraBase = 0;
constexpr size_t kInterBase = kIntraBase + (1u << 10);
constexpr size_t kTypicalBase = kInterBase + (1u << 11);
constexpr size_t kContexts = kTypicalBase + 4;

// Planes are padded by 2 zero pixels on every side: pixel (x, y) lives at
// (y + 2) * (width + 4) + x + 2, and every template position reads inside the buffer.
constexpr int kPad = 2;
size_t PaddedSize(int width, int height) {
  return static_cast<size_t>(width + 2 * kPad) * static_cast<size_t>(height + 2 * kPad);
}
uint8_t* Row(std::vector<uint8_t>& plane, int width, int y) {
  return plane.data() + static_cast<ptrdiff_t>(y + kPad) * (width + 2 * kPad) + kPad;
}
const uint8_t* Row(const std::vector<uint8_t>& plane, int width, int y) {
  return plane.data() + static_cast<ptrdiff_t>(y + kPad) * (width + 2 * kPad) + kPad;
}

void Update(Context* c, int bit) {
  const int shift = c->updates + 1;
  if (c->updates < kMaxMoveBits - 1) ++c->updates;
  if (bit == 0)
    c->p = static_cast<uint16_t>(c->p + ((kProbOne - c->p) >> shift));
  else
    c->p = static_cast<uint16_t>(c->p - (c->p >> shift));
}

class RangeEncoder {
 public:
  static constexpr bool kEncoding = true;
  explicit RangeEncoder(std::vector<uint8_t>* out) : out_(out) {}

  int Bit(Context* c, int bit) {
    const uint32_t bound = (range_ >> kProbBits) * c->p;
    if (bit == 0) {
      range_ = bound;
    } else {
      low_ += bound;
      range_ -= bound;
    }
    Update(c, bit);
    while (range_ < kTop) {
      range_ <<= 8;
      ShiftLow();
    }
    return bit;
  }
  void Finish() {
    for (int k = 0; k < kRangeInitBytes; ++k) ShiftLow();
  }

 private:
  void ShiftLow() {
    if (static_cast<uint32_t>(low_) < 0xFF000000u || (low_ >> 32) != 0) {
      const uint8_t carry = static_cast<uint8_t>(low_ >> 32);
      uint8_t byte = cache_;
      do {
        out_->push_back(static_cast<uint8_t>(byte + carry));
        byte = 0xFF;
      } while (--pending_ != 0);
      cache_ = static_cast<uint8_t>(low_ >> 24);
    }
    ++pending_;
    low_ = (low_ & 0x00FFFFFFu) << 8;
  }

  std::vector<uint8_t>* out_;
  uint64_t low_ = 0;
  uint32_t range_ = 0xFFFFFFFFu;
  uint8_t cache_ = 0;
  uint64_t pending_ = 1;
};

class RangeDecoder {
 public:
  static constexpr bool kEncoding = false;
  RangeDecoder(const uint8_t* data, size_t size) : data_(data), size_(size) {
    first_ = Next();
    for (int k = 1; k < kRangeInitBytes; ++k) code_ = (code_ << 8) | Next();
  }

  int Bit(Context* c, int /*unused*/) {
    const uint32_t bound = (range_ >> kProbBits) * c->p;
    int bit = 0;
    if (code_ < bound) {
      range_ = bound;
    } else {
      code_ -= bound;
      range_ -= bound;
      bit = 1;
    }
    Update(c, bit);
    while (range_ < kTop) {
      range_ <<= 8;
      code_ = (code_ << 8) | Next();
    }
    return bit;
  }
  /// The encoder's first byte is always 0; anything else is corruption.
  bool first_byte_ok() const { return first_ == 0; }
  bool overrun() const { return overrun_; }
  bool consumed_all() const { return position_ == size_; }

 private:
  uint8_t Next() {
    if (position_ < size_) return data_[position_++];
    overrun_ = true;
    return 0;
  }

  const uint8_t* data_;
  size_t size_, position_ = 0;
  uint32_t code_ = 0, range_ = 0xFFFFFFFFu;
  uint8_t first_ = 0;
  bool overrun_ = false;
};

// The one coding loop, shared by encoder and decoder (Coder::Bit returns the coded bit; the
// encoder takes it from `current`, the decoder writes it there). `previous` is read on inter
// frames only.
template <class Coder>
void CodeMask(Coder& coder, int width, int height, bool keyframe, bool typical_rows,
              std::vector<uint8_t>& current, const std::vector<uint8_t>& previous,
              Context* probabilities) {
  const ptrdiff_t stride = width + 2 * kPad;
  int previous_typical = 0;
  for (int y = 0; y < height; ++y) {
    uint8_t* r0 = Row(current, width, y);
    const uint8_t* r1 = r0 - stride;
    const uint8_t* r2 = r1 - stride;
    const uint8_t* p0 = keyframe ? nullptr : Row(previous, width, y);
    if (typical_rows) {
      const uint8_t* reference = keyframe ? r1 : p0;
      int typical = 0;
      if constexpr (Coder::kEncoding) typical = std::equal(r0, r0 + width, reference) ? 1 : 0;
      typical = coder.Bit(&probabilities[kTypicalBase + (keyframe ? 0u : 2u) +
                                         static_cast<size_t>(previous_typical)],
                          typical);
      previous_typical = typical;
      if (typical) {
        if constexpr (!Coder::kEncoding) std::copy(reference, reference + width, r0);
        continue;
      }
    }
    if (keyframe) {
      Context* table = probabilities + kIntraBase;
      for (int x = 0; x < width; ++x) {
        const unsigned context = static_cast<unsigned>(
            r0[x - 1] | r0[x - 2] << 1 | r1[x - 2] << 2 | r1[x - 1] << 3 | r1[x] << 4 |
            r1[x + 1] << 5 | r1[x + 2] << 6 | r2[x - 1] << 7 | r2[x] << 8 | r2[x + 1] << 9);
        r0[x] = static_cast<uint8_t>(coder.Bit(&table[context], r0[x]));
      }
    } else {
      Context* table = probabilities + kInterBase;
      const uint8_t* pu = p0 - stride;  // previous mask, row above
      const uint8_t* pd = p0 + stride;  // previous mask, row below
      for (int x = 0; x < width; ++x) {
        // 6 causal pixels of this mask, the co-located pixel of the previous mask and its 4
        // neighbours (docs/format.md §3.3.3).
        const unsigned context = static_cast<unsigned>(
            r0[x - 1] | r1[x - 1] << 1 | r1[x] << 2 | r1[x + 1] << 3 | r0[x - 2] << 4 | r2[x] << 5 |
            pu[x] << 6 | p0[x - 1] << 7 | p0[x] << 8 | p0[x + 1] << 9 | pd[x] << 10);
        r0[x] = static_cast<uint8_t>(coder.Bit(&table[context], r0[x]));
      }
    }
  }
}

uint32_t PlaneCrc32(const std::vector<uint8_t>& plane, int width, int height) {
  uLong crc = crc32(0L, Z_NULL, 0);
  for (int y = 0; y < height; ++y) crc = crc32(crc, Row(plane, width, y), static_cast<uInt>(width));
  return static_cast<uint32_t>(crc);
}

}  // namespace

Status MaskEncoder::Encode(const uint8_t* mask, int width, int height, bool keyframe,
                           std::vector<uint8_t>* packet) {
  if (width < 1 || height < 1 || width > kMaxDimension || height > kMaxDimension)
    return InvalidArgument("mask size " + std::to_string(width) + "x" + std::to_string(height) +
                           " outside 1.." + std::to_string(kMaxDimension));
  const bool key =
      keyframe || !options_.temporal || !has_reference_ || width != width_ || height != height_;
  std::vector<uint8_t> current(PaddedSize(width, height), 0);
  for (int y = 0; y < height; ++y) {
    const uint8_t* in = mask + static_cast<ptrdiff_t>(y) * width;
    uint8_t* out = Row(current, width, y);
    for (int x = 0; x < width; ++x) out[x] = in[x] ? 1 : 0;
  }
  if (key) probabilities_.assign(kContexts, Context{});
  const uint8_t flags = static_cast<uint8_t>((key ? kFlagKeyframe : 0) |
                                             (options_.typical_prediction ? kFlagTypicalRows : 0));
  packet->clear();
  packet->push_back(kPacketVersion);
  packet->push_back(static_cast<uint8_t>(width & 0xFF));
  packet->push_back(static_cast<uint8_t>(width >> 8));
  packet->push_back(static_cast<uint8_t>(height & 0xFF));
  packet->push_back(static_cast<uint8_t>(height >> 8));
  packet->push_back(flags);
  RangeEncoder coder(packet);
  CodeMask(coder, width, height, key, options_.typical_prediction, current, previous_,
           probabilities_.data());
  coder.Finish();
  const uint32_t crc = PlaneCrc32(current, width, height);
  for (int k = 0; k < 4; ++k) packet->push_back(static_cast<uint8_t>(crc >> (8 * k)));
  previous_ = std::move(current);
  width_ = width;
  height_ = height;
  has_reference_ = true;
  return Status::Ok();
}

Status MaskDecoder::Decode(const uint8_t* data, size_t size, std::vector<uint8_t>* mask,
                           int* width_out, int* height_out) {
  const bool had_reference = has_reference_;
  has_reference_ = false;  // set again only when this packet decodes
  if (size < kHeaderBytes + kRangeInitBytes + kTrailerBytes)
    return InvalidData("mask packet of " + std::to_string(size) + " bytes is truncated");
  if (data[0] != kPacketVersion)
    return InvalidData("mask packet version " + std::to_string(data[0]) + " is not supported");
  const int width = data[1] | data[2] << 8, height = data[3] | data[4] << 8;
  const uint8_t flags = data[5];
  if (flags & ~(kFlagKeyframe | kFlagTypicalRows))
    return InvalidData("mask packet has unknown flags " + std::to_string(flags));
  if (width < 1 || height < 1 || width > max_width_ || height > max_height_)
    return InvalidData("mask packet of " + std::to_string(width) + "x" + std::to_string(height) +
                       " outside the stream's " + std::to_string(max_width_) + "x" +
                       std::to_string(max_height_));
  const bool key = flags & kFlagKeyframe;
  if (!key && (!had_reference || width != width_ || height != height_))
    return InvalidData("inter mask packet without its reference (decoding starts at a keyframe)");
  if (current_.size() != PaddedSize(width, height) || width != width_) {
    current_.assign(PaddedSize(width, height), 0);
    if (key) previous_.assign(PaddedSize(width, height), 0);
  }
  if (key) probabilities_.assign(kContexts, Context{});
  const size_t coded = size - kHeaderBytes - kTrailerBytes;
  RangeDecoder coder(data + kHeaderBytes, coded);
  if (!coder.first_byte_ok()) return InvalidData("mask packet is corrupted (bad first byte)");
  CodeMask(coder, width, height, key, (flags & kFlagTypicalRows) != 0, current_, previous_,
           probabilities_.data());
  if (coder.overrun()) return InvalidData("mask packet is truncated");
  if (!coder.consumed_all()) return InvalidData("mask packet is corrupted (trailing bytes)");
  const uint8_t* trailer = data + kHeaderBytes + coded;
  const uint32_t stated =
      static_cast<uint32_t>(trailer[0]) | static_cast<uint32_t>(trailer[1]) << 8 |
      static_cast<uint32_t>(trailer[2]) << 16 | static_cast<uint32_t>(trailer[3]) << 24;
  if (PlaneCrc32(current_, width, height) != stated)
    return InvalidData("mask packet is corrupted (CRC-32 mismatch)");
  mask->resize(static_cast<size_t>(width) * static_cast<size_t>(height));
  for (int y = 0; y < height; ++y) {
    const uint8_t* row = Row(current_, width, y);
    std::copy(row, row + width, mask->begin() + static_cast<ptrdiff_t>(y) * width);
  }
  std::swap(previous_, current_);
  width_ = width;
  height_ = height;
  has_reference_ = true;
  *width_out = width;
  *height_out = height;
  return Status::Ok();
}

}  // namespace facecast::bilevel
