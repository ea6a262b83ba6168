// Lossy rate control: the closed loop holds the total target (every track and the frame
// headers) and the split rule does what it says.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "codec_test_util.h"
#include "facecast/codec/decoder.h"
#include "facecast/codec/encoder.h"

namespace facecast {
namespace {

using testing::Decode;
using testing::HeadOptions;
using testing::MakeFrames;
using testing::ParamsFor;

struct Coded {
  double total_kbps = 0, displacement_kbps = 0, texture_kbps = 0;
  double psnr_db = 0;  // texture, over the pixels whose displacement sample is valid
  double rms_mm = 0;   // displacement, over valid pixels
};

// Two GOPs of the procedural head (64x64 map, 128x128 texture, 25 fps), coded and decoded.
Coded CodeAndMeasure(const EncoderOptions& options, int frame_count = 50) {
  const ProceduralHeadOptions head = HeadOptions(64, 128);
  const StreamParams params = ParamsFor(head);
  const std::vector<EllipsoidFrame> frames = MakeFrames(head, frame_count);
  Result<std::unique_ptr<FrameEncoder>> encoder = FrameEncoder::Create(params, options);
  EXPECT_TRUE(encoder.ok()) << encoder.status().message();
  if (!encoder.ok()) return {};
  const std::vector<EncodedFrame> coded = testing::EncodeAll(encoder->get(), frames);
  const proto::StreamHeader header = (*encoder)->header();  // complete after the first frame
  EXPECT_EQ(coded.size(), frames.size());
  Coded result;
  int64_t d = 0, t = 0, all = 0;
  for (const EncodedFrame& f : coded) {
    d += static_cast<int64_t>(f.displacement.size());
    t += static_cast<int64_t>(f.texture.size());
    all += static_cast<int64_t>(f.displacement.size() + f.texture.size() + f.mask.size() +
                                f.header.ByteSizeLong());
  }
  const double seconds = frames.size() / 25.0;
  result.total_kbps = all * 8 / seconds / 1000;
  result.displacement_kbps = d * 8 / seconds / 1000;
  result.texture_kbps = t * 8 / seconds / 1000;
  const std::vector<EllipsoidFrame> decoded = Decode(header, coded);
  EXPECT_EQ(decoded.size(), frames.size());
  const DisplacementQuantiser quantiser(params.range_mm);
  double squared = 0, geometric = 0;
  int64_t samples = 0, valid = 0;
  for (size_t k = 0; k < decoded.size() && k < frames.size(); ++k) {
    const ImageRgb8& in = frames[k].texture;
    const ImageRgb8& out = decoded[k].texture;
    const ImageRgb8& map = frames[k].displacement;
    for (int y = 0; y < in.height; ++y)
      for (int x = 0; x < in.width; ++x) {
        if (!PackedCode(map.At(x * map.width / in.width, y * map.height / in.height))) continue;
        for (int c = 0; c < 3; ++c) {
          const double e = static_cast<double>(in.At(x, y)[c]) - out.At(x, y)[c];
          squared += e * e;
          ++samples;
        }
      }
    for (size_t n = 0; n < map.pixels.size(); n += 3) {
      const uint32_t a = PackedCode(&map.pixels[n]);
      const uint32_t b = PackedCode(&decoded[k].displacement.pixels[n]);
      EXPECT_EQ(a != 0, b != 0);  // the mask stays exact
      if (!a || !b) continue;
      const double e = quantiser.Distance(a) - quantiser.Distance(b);
      geometric += e * e;
      ++valid;
    }
  }
  result.psnr_db = 10 * std::log10(255.0 * 255.0 * samples / std::max(squared, 1e-9));
  result.rms_mm = std::sqrt(geometric / std::max<int64_t>(valid, 1));
  std::printf(
      "target %lld bit/s share %.2f psnr target %.1f: total %.1f kbit/s (disp %.1f, tex %.1f), "
      "PSNR %.2f dB, RMS %.3f mm\n",
      static_cast<long long>(options.bitrate_bps), options.displacement_share,
      options.texture_psnr_db, result.total_kbps, result.displacement_kbps, result.texture_kbps,
      result.psnr_db, result.rms_mm);
  return result;
}

EncoderOptions Lossy(int64_t bitrate) {
  EncoderOptions o;
  o.lossless = false;
  o.displacement_codec = o.texture_codec = VideoCodec::kH264;
  o.bitrate_bps = bitrate;
  o.gop_size = 25;
  o.preset = "veryfast";
  return o;
}

TEST(CodecRateControl, HoldsTheTotalTargetOverTwoGops) {
  for (int64_t target : {80000, 160000}) {
    const Coded c = CodeAndMeasure(Lossy(target));
    EXPECT_NEAR(c.total_kbps, target / 1000.0, 0.15 * target / 1000.0) << "target " << target;
  }
}

TEST(CodecRateControl, ExplicitShareSplitsTheVideoRate) {
  for (double share : {0.25, 0.5}) {
    EncoderOptions o = Lossy(160000);
    o.displacement_share = share;
    const Coded c = CodeAndMeasure(o);
    EXPECT_NEAR(c.total_kbps, 160, 0.15 * 160) << "share " << share;
    const double measured = c.displacement_kbps / (c.displacement_kbps + c.texture_kbps);
    EXPECT_NEAR(measured, share, 0.1) << "share " << share;
  }
}

TEST(CodecRateControl, AutomaticSplitHoldsThePsnrAndGivesTheRestToGeometry) {
  // A reachable PSNR target is held (within the loop's spread), and a higher target moves
  // bits from the displacement to the texture at the same total.
  EncoderOptions low = Lossy(100000), high = Lossy(100000);
  low.texture_psnr_db = 32;
  high.texture_psnr_db = 35;
  const Coded a = CodeAndMeasure(low), b = CodeAndMeasure(high);
  EXPECT_NEAR(a.psnr_db, 32, 1.0);
  EXPECT_NEAR(b.psnr_db, 35, 1.0);
  EXPECT_GT(b.texture_kbps, a.texture_kbps * 1.2);
  EXPECT_LT(b.displacement_kbps, a.displacement_kbps);
  EXPECT_LT(a.rms_mm, b.rms_mm);
  for (const Coded& c : {a, b}) EXPECT_NEAR(c.total_kbps, 100, 0.15 * 100);
}

TEST(CodecRateControl, BadTargetsAreRefusedBeforeAnyWork) {
  const StreamParams params = ParamsFor(HeadOptions(64, 128));
  EncoderOptions o = Lossy(160000);
  o.displacement_share = 1.5;
  Result<std::unique_ptr<FrameEncoder>> e = FrameEncoder::Create(params, o);
  ASSERT_FALSE(e.ok());
  EXPECT_NE(e.status().message().find("share"), std::string::npos) << e.status().message();
  o = Lossy(160000);
  o.texture_psnr_db = 5;
  e = FrameEncoder::Create(params, o);
  ASSERT_FALSE(e.ok());
  EXPECT_NE(e.status().message().find("PSNR"), std::string::npos) << e.status().message();
  o = Lossy(5000);
  e = FrameEncoder::Create(params, o);
  ASSERT_FALSE(e.ok());
  EXPECT_NE(e.status().message().find("bit rate"), std::string::npos) << e.status().message();
}

}  // namespace
}  // namespace facecast
