// The bi-level mask coder (codec/src/bilevel_mask.h): bit-exact round trips on synthetic
// masks of many sizes, inter frames, decoding from a keyframe, corrupted and truncated
// packets; and the lossy stream end to end with its mask exact and small.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "bilevel_mask.h"
#include "codec_test_util.h"
#include "facecast/codec/archive.h"
#include "facecast/codec/framing.h"

namespace facecast {
namespace {

using bilevel::MaskCoderOptions;
using bilevel::MaskDecoder;
using bilevel::MaskEncoder;
using Mask = std::vector<uint8_t>;

Mask Random(int w, int h, double density, uint32_t seed) {
  std::mt19937 rng(seed);
  std::bernoulli_distribution bit(density);
  Mask m(static_cast<size_t>(w) * static_cast<size_t>(h));
  for (uint8_t& v : m) v = bit(rng) ? 1 : 0;
  return m;
}

// A face-like mask: an ellipse of valid samples with square holes (stereo failures) and a
// ragged top edge, shifted by (dx, dy) px; the holes move with `seed`.
Mask FaceLike(int w, int h, double dx, double dy, uint32_t seed) {
  Mask m(static_cast<size_t>(w) * static_cast<size_t>(h), 0);
  const double cx = 0.5 * w + dx, cy = 0.55 * h + dy, rx = 0.4 * w, ry = 0.42 * h;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const double u = (x - cx) / rx, v = (y - cy) / ry;
      const bool ragged = v < -0.8 && ((x / 4 + y / 3) % 3 == 0);
      m[static_cast<size_t>(y) * w + x] = (u * u + v * v <= 1 && !ragged) ? 1 : 0;
    }
  std::mt19937 rng(seed);
  for (int k = 0; k < 6; ++k) {
    const int size = 2 + static_cast<int>(rng() % 5);
    const int x0 = static_cast<int>(rng() % static_cast<uint32_t>(w));
    const int y0 = static_cast<int>(rng() % static_cast<uint32_t>(h));
    for (int y = y0; y < std::min(h, y0 + size); ++y)
      for (int x = x0; x < std::min(w, x0 + size); ++x) m[static_cast<size_t>(y) * w + x] = 0;
  }
  return m;
}

// Codes `masks` with one encoder (keyframe every `gop`), decodes them with one decoder and
// checks every mask is exact; returns the total packet bytes.
size_t RoundTrip(const std::vector<Mask>& masks, int w, int h, int gop,
                 const MaskCoderOptions& options = {}) {
  MaskEncoder encoder(options);
  MaskDecoder decoder(w, h);
  size_t bytes = 0;
  for (size_t k = 0; k < masks.size(); ++k) {
    std::vector<uint8_t> packet;
    const Status e =
        encoder.Encode(masks[k].data(), w, h, k % static_cast<size_t>(gop) == 0, &packet);
    EXPECT_TRUE(e.ok()) << e.message();
    bytes += packet.size();
    Mask decoded;
    int dw = 0, dh = 0;
    const Status d = decoder.Decode(packet.data(), packet.size(), &decoded, &dw, &dh);
    EXPECT_TRUE(d.ok()) << w << "x" << h << " frame " << k << ": " << d.message();
    EXPECT_EQ(dw, w);
    EXPECT_EQ(dh, h);
    EXPECT_EQ(decoded, masks[k]) << w << "x" << h << " frame " << k;
  }
  return bytes;
}

TEST(BilevelMask, SyntheticMasksRoundTripBitExactAtManySizes) {
  const int sizes[][2] = {{1, 1},   {1, 7},   {7, 1},     {2, 2},    {3, 5},
                          {17, 13}, {64, 64}, {255, 129}, {256, 256}};
  for (const auto& size : sizes) {
    const int w = size[0], h = size[1];
    const size_t n = static_cast<size_t>(w) * static_cast<size_t>(h);
    std::vector<Mask> masks;
    masks.push_back(Mask(n, 0));             // empty
    masks.push_back(Mask(n, 1));             // full
    masks.push_back(Random(w, h, 0.5, 1));   // noise
    masks.push_back(Random(w, h, 0.05, 2));  // sparse noise
    Mask single(n, 0);
    single[n / 2] = 1;
    masks.push_back(single);  // one pixel in the middle
    Mask corner(n, 0);
    corner[n - 1] = 1;
    masks.push_back(corner);  // one pixel at the last position
    Mask checker(n);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) checker[static_cast<size_t>(y) * w + x] = (x + y) % 2 ? 1 : 0;
    masks.push_back(checker);
    masks.push_back(FaceLike(w, h, 0, 0, 3));
    for (bool temporal : {false, true})
      for (bool tp : {false, true}) {
        SCOPED_TRACE(::testing::Message()
                     << w << "x" << h << " temporal " << temporal << " tp " << tp);
        // As intra pictures, and as a sequence of inter frames (every switch is an edit).
        RoundTrip(masks, w, h, 1, {temporal, tp});
        RoundTrip(masks, w, h, 100, {temporal, tp});
      }
  }
}

TEST(BilevelMask, UniformMasksCostAlmostNothing) {
  // 256x256 of one value: a header, the range coder's 5 bytes and a CRC, plus a few bytes.
  for (uint8_t value : {uint8_t{0}, uint8_t{1}}) {
    const Mask m(256 * 256, value);
    EXPECT_LE(RoundTrip({m}, 256, 256, 1, {true, false}), 40u);
    EXPECT_LE(RoundTrip({m}, 256, 256, 1, {true, true}), 20u);
  }
}

TEST(BilevelMask, TemporalContextAndTypicalRowsShrinkAMovingFace) {
  const int w = 256, h = 256;
  std::vector<Mask> masks;
  for (int k = 0; k < 25; ++k) masks.push_back(FaceLike(w, h, 0.4 * k, 0.2 * k, 7));
  const size_t intra = RoundTrip(masks, w, h, 1, {false, false});
  const size_t temporal = RoundTrip(masks, w, h, 25, {true, false});
  const size_t both = RoundTrip(masks, w, h, 25, {true, true});
  std::printf("25 moving 256x256 face masks: intra %zu bytes, temporal %zu, temporal+tp %zu\n",
              intra, temporal, both);
  // Typical rows pay a flag per row; on this sub-pixel motion few rows repeat, so they need not
  // win here (they do on a captured mask at rest, docs/mask-coding.md).
  EXPECT_LT(temporal, intra / 2);
  EXPECT_LT(both, intra / 2);
}

TEST(BilevelMask, DecodingStartsAtAnyKeyframe) {
  const int w = 64, h = 48, gop = 5;
  std::vector<Mask> masks;
  for (int k = 0; k < 12; ++k)
    masks.push_back(FaceLike(w, h, k, 0.5 * k, static_cast<uint32_t>(k)));
  MaskEncoder encoder;
  std::vector<std::vector<uint8_t>> packets(masks.size());
  for (size_t k = 0; k < masks.size(); ++k)
    ASSERT_TRUE(encoder.Encode(masks[k].data(), w, h, k % gop == 0, &packets[k]).ok());
  for (size_t k = 0; k < packets.size(); ++k)
    EXPECT_EQ((packets[k][5] & bilevel::kFlagKeyframe) != 0, k % gop == 0) << k;
  MaskDecoder decoder(w, h);
  Mask decoded;
  int dw = 0, dh = 0;
  // An inter packet first: refused, with a message that says why.
  const Status inter = decoder.Decode(packets[3].data(), packets[3].size(), &decoded, &dw, &dh);
  EXPECT_EQ(inter.code(), StatusCode::kInvalidData);
  EXPECT_NE(inter.message().find("keyframe"), std::string::npos) << inter.message();
  for (size_t k = 5; k < packets.size(); ++k) {
    ASSERT_TRUE(decoder.Decode(packets[k].data(), packets[k].size(), &decoded, &dw, &dh).ok());
    EXPECT_EQ(decoded, masks[k]) << k;
  }
  // After an error the decoder waits for the next keyframe, then decodes again.
  std::vector<uint8_t> bad = packets[6];
  bad[bad.size() / 2] ^= 0x10;
  EXPECT_FALSE(decoder.Decode(bad.data(), bad.size(), &decoded, &dw, &dh).ok());
  EXPECT_FALSE(decoder.Decode(packets[7].data(), packets[7].size(), &decoded, &dw, &dh).ok());
  ASSERT_TRUE(decoder.Decode(packets[10].data(), packets[10].size(), &decoded, &dw, &dh).ok());
  EXPECT_EQ(decoded, masks[10]);
}

TEST(BilevelMask, TruncatedAndCorruptedPacketsAreErrors) {
  const int w = 40, h = 30;
  const Mask key = FaceLike(w, h, 0, 0, 1), next = FaceLike(w, h, 1, 1, 2);
  MaskEncoder encoder;
  std::vector<uint8_t> intra, inter;
  ASSERT_TRUE(encoder.Encode(key.data(), w, h, true, &intra).ok());
  ASSERT_TRUE(encoder.Encode(next.data(), w, h, false, &inter).ok());
  Mask decoded;
  int dw = 0, dh = 0;
  for (const std::vector<uint8_t>* packet : {&intra, &inter}) {
    const bool is_inter = packet == &inter;
    auto decode = [&](const std::vector<uint8_t>& bytes) {
      MaskDecoder decoder(w, h);
      if (is_inter) {
        EXPECT_TRUE(decoder.Decode(intra.data(), intra.size(), &decoded, &dw, &dh).ok());
      }
      return decoder.Decode(bytes.data(), bytes.size(), &decoded, &dw, &dh);
    };
    ASSERT_TRUE(decode(*packet).ok());
    for (size_t n = 0; n < packet->size(); ++n) {  // every truncation
      const std::vector<uint8_t> cut(packet->begin(), packet->begin() + static_cast<ptrdiff_t>(n));
      const Status s = decode(cut);
      EXPECT_EQ(s.code(), StatusCode::kInvalidData) << "cut at " << n;
    }
    // Every single-bit corruption: an error, or (the range coder's last flushed bytes are
    // partly slack) the very same mask, which the CRC-32 vouches for. Never a wrong mask.
    const Mask& expected = is_inter ? next : key;
    int errors = 0, corruptions = 0;
    for (size_t n = 0; n < packet->size(); ++n)
      for (uint8_t flip : {uint8_t{0x01}, uint8_t{0x80}}) {
        std::vector<uint8_t> bad = *packet;
        bad[n] ^= flip;
        ++corruptions;
        const Status s = decode(bad);
        if (s.ok()) {
          EXPECT_EQ(decoded, expected) << "byte " << n;
          EXPECT_GE(n, packet->size() - bilevel::kTrailerBytes - 5) << "byte " << n;
        } else {
          EXPECT_EQ(s.code(), StatusCode::kInvalidData) << "byte " << n;
          ++errors;
        }
      }
    EXPECT_GE(errors, corruptions * 3 / 4);
    std::vector<uint8_t> longer = *packet;  // a stray byte before the CRC
    longer.insert(longer.end() - 4, 0);
    EXPECT_EQ(decode(longer).code(), StatusCode::kInvalidData);
  }
  // A packet larger than the stream's map is refused before anything is allocated.
  MaskDecoder small(w - 1, h);
  const Status big = small.Decode(intra.data(), intra.size(), &decoded, &dw, &dh);
  EXPECT_EQ(big.code(), StatusCode::kInvalidData);
  EXPECT_NE(big.message().find("outside"), std::string::npos) << big.message();
}

// ---- the lossy stream end to end ----

// Procedural-head frames whose valid region is a blob moving across the map with a few
// holes that change from frame to frame, as a capture's mask does.
std::vector<EllipsoidFrame> MovingBlobFrames(int map, int count) {
  std::vector<EllipsoidFrame> frames = testing::MakeFrames(testing::HeadOptions(map, 128), count);
  for (int k = 0; k < count; ++k) {
    const Mask m = FaceLike(map, map, 0.5 * k, 0.25 * k, static_cast<uint32_t>(k));
    ImageRgb8& d = frames[static_cast<size_t>(k)].displacement;
    for (size_t i = 0; i < m.size(); ++i) {
      uint8_t* p = &d.pixels[3 * i];
      if (!m[i]) {
        p[0] = p[1] = p[2] = 0;
      } else if (!(p[0] | p[1] | p[2])) {
        p[2] = 1;  // keep the pixel valid where the head had no sample
      }
    }
  }
  return frames;
}

// Lossy streams with an automatic window complete their header on the first frame.
std::vector<EncodedFrame> EncodeLossy(const StreamParams& params, const EncoderOptions& options,
                                      const std::vector<EllipsoidFrame>& frames,
                                      proto::StreamHeader* header) {
  Result<std::unique_ptr<FrameEncoder>> encoder = FrameEncoder::Create(params, options);
  EXPECT_TRUE(encoder.ok()) << encoder.status().message();
  if (!encoder.ok()) return {};
  std::vector<EncodedFrame> coded = testing::EncodeAll(encoder->get(), frames);
  *header = (*encoder)->header();
  return coded;
}

Mask MaskOf(const ImageRgb8& packed) {
  Mask m(packed.pixels.size() / 3);
  for (size_t i = 0; i < m.size(); ++i)
    m[i] = (packed.pixels[3 * i] | packed.pixels[3 * i + 1] | packed.pixels[3 * i + 2]) ? 1 : 0;
  return m;
}

TEST(BilevelMask, LossyStreamDecodesTheExactMaskAndCodesItSmall) {
  const int map = 128, count = 20;
  const std::vector<EllipsoidFrame> frames = MovingBlobFrames(map, count);
  const StreamParams params = testing::ParamsFor(testing::HeadOptions(map, 128));
  int64_t bytes[2] = {0, 0};
  for (MaskCodec codec : {MaskCodec::kBilevel, MaskCodec::kH264}) {
    EncoderOptions options;
    options.lossless = false;
    options.displacement_codec = options.texture_codec = VideoCodec::kH264;
    options.gop_size = 10;
    options.mask_codec = codec;
    proto::StreamHeader header;
    const std::vector<EncodedFrame> coded = EncodeLossy(params, options, frames, &header);
    ASSERT_EQ(coded.size(), frames.size());
    EXPECT_EQ(header.mask().codec(),
              codec == MaskCodec::kBilevel ? proto::CODEC_BILEVEL_MASK : proto::CODEC_H264);
    const std::vector<EllipsoidFrame> decoded = testing::Decode(header, coded);
    ASSERT_EQ(decoded.size(), frames.size());
    for (int k = 0; k < count; ++k)
      EXPECT_EQ(MaskOf(decoded[static_cast<size_t>(k)].displacement),
                MaskOf(frames[static_cast<size_t>(k)].displacement))
          << "frame " << k;
    for (const EncodedFrame& f : coded)
      bytes[codec == MaskCodec::kBilevel ? 0 : 1] += static_cast<int64_t>(f.mask.size());
  }
  const double seconds = count / 25.0;
  std::printf("moving blob %dx%d, %d frames: mask bilevel %.1f kbit/s, x264 %.1f kbit/s\n", map,
              map, count, bytes[0] * 8 / seconds / 1000, bytes[1] * 8 / seconds / 1000);
  // Measured when written: bilevel 14.1 kbit/s, x264 113.0 kbit/s (six new holes every frame
  // dominate); the bounds leave a margin of about 25%.
  EXPECT_LT(bytes[0] * 8 / seconds / 1000, 18.0);
  EXPECT_LT(bytes[0] * 5, bytes[1]);
}

TEST(BilevelMask, CorruptedMaskPacketStopsDecodingUntilTheNextKeyframe) {
  const int map = 64, count = 12;
  const std::vector<EllipsoidFrame> frames = MovingBlobFrames(map, count);
  const StreamParams params = testing::ParamsFor(testing::HeadOptions(map, 128));
  EncoderOptions options;
  options.lossless = false;
  options.displacement_codec = options.texture_codec = VideoCodec::kH264;
  options.gop_size = 6;
  proto::StreamHeader header;
  std::vector<EncodedFrame> coded = EncodeLossy(params, options, frames, &header);
  ASSERT_EQ(coded.size(), frames.size());
  coded[2].mask[coded[2].mask.size() / 2] ^= 0x40;  // an inter frame's mask packet
  Result<std::unique_ptr<FrameDecoder>> decoder = FrameDecoder::Create(header);
  ASSERT_TRUE(decoder.ok()) << decoder.status().message();
  int decoded = 0;
  for (int k = 0; k < count; ++k) {
    const Status s = (*decoder)->SendFrame(coded[static_cast<size_t>(k)]);
    if (k >= 2 && k < 6) {  // the corrupted frame, then inter frames without their reference
      EXPECT_EQ(s.code(), StatusCode::kInvalidData) << "frame " << k;
      if (k == 2) {
        EXPECT_NE(s.message().find("mask"), std::string::npos) << s.message();
      }
      continue;
    }
    ASSERT_TRUE(s.ok()) << "frame " << k << ": " << s.message();
    EllipsoidFrame out;
    ASSERT_TRUE((*decoder)->ReceiveFrame(&out).ok()) << "frame " << k;
    EXPECT_EQ(MaskOf(out.displacement), MaskOf(frames[static_cast<size_t>(k)].displacement))
        << "frame " << k;
    ++decoded;
  }
  EXPECT_EQ(decoded, count - 4);
}

TEST(BilevelMask, ArchiveCarriesTheMaskPacketOnTheTextureBlock) {
  const int map = 64, count = 6;
  const std::vector<EllipsoidFrame> frames = MovingBlobFrames(map, count);
  const StreamParams params = testing::ParamsFor(testing::HeadOptions(map, 128));
  EncoderOptions options;
  options.lossless = false;
  options.displacement_codec = options.texture_codec = VideoCodec::kH264;
  options.gop_size = 3;
  proto::StreamHeader header;
  const std::vector<EncodedFrame> coded = EncodeLossy(params, options, frames, &header);
  ASSERT_EQ(coded.size(), frames.size());
  testing::TempDir dir;
  const std::string path = dir.File("bilevel.mkv");
  {
    Result<std::unique_ptr<ArchiveWriter>> writer = ArchiveWriter::Open(path, header);
    ASSERT_TRUE(writer.ok()) << writer.status().message();
    for (const EncodedFrame& f : coded) ASSERT_TRUE((*writer)->Write(f).ok());
    ASSERT_TRUE((*writer)->Close().ok());
  }
  Result<std::unique_ptr<ArchiveReader>> reader = ArchiveReader::Open(path);
  ASSERT_TRUE(reader.ok()) << reader.status().message();
  EXPECT_EQ((*reader)->header().mask().codec(), proto::CODEC_BILEVEL_MASK);
  std::vector<EncodedFrame> read;
  for (;;) {
    EncodedFrame f;
    const Status s = (*reader)->Read(&f);
    if (s.code() == StatusCode::kEndOfStream) break;
    ASSERT_TRUE(s.ok()) << s.message();
    read.push_back(std::move(f));
  }
  ASSERT_EQ(read.size(), coded.size());
  int64_t mask_bytes = 0;
  for (size_t k = 0; k < read.size(); ++k) {
    EXPECT_EQ(read[k].mask, coded[k].mask) << k;
    mask_bytes += static_cast<int64_t>(coded[k].mask.size());
  }
  EXPECT_EQ((*reader)->mask_stats().packets, count);
  EXPECT_EQ((*reader)->mask_stats().bytes, mask_bytes);
  const std::vector<EllipsoidFrame> decoded = testing::Decode((*reader)->header(), read);
  ASSERT_EQ(decoded.size(), frames.size());
  for (size_t k = 0; k < frames.size(); ++k)
    EXPECT_EQ(MaskOf(decoded[k].displacement), MaskOf(frames[k].displacement));
  // The live framing carries the same packet.
  for (const EncodedFrame& f : coded) {
    const std::vector<uint8_t> framed = FrameMessage(MakeFrameEnvelope(f));
    EnvelopeParser parser;
    parser.Feed(framed.data(), framed.size());
    proto::Envelope envelope;
    ASSERT_TRUE(parser.Next(&envelope).ok());
    EXPECT_EQ(TakeEncodedFrame(envelope.mutable_frame()).mask, f.mask);
  }
}

}  // namespace
}  // namespace facecast
