// facecast::eval::EvaluateChain on a small case: the simulated rig through the low-rate
// profile to the decoder, every figure against the simulator's ground truth.
#include "facecast/eval/chain.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>

namespace facecast::eval {
namespace {

// 25 frames (1 s: the rate loop repays the first keyframe within it) of the procedural head,
// 128 x 128 map (256 x 256 texture), rig images at half size (384 x 288), at 100 kbit/s (a
// 256 x 256 map at 300 kbit/s has about three times the pixels per bit). The half-size rig
// measures the surface to about 2.4 mm (the full-size rig of `eval chain`'s defaults to 0.37).
ChainOptions SmallCase() {
  ChainOptions options;
  options.frames = 25;
  options.map_size = 128;
  options.rig_scale = 0.5;
  options.encoder = LowRateProfile(100000);
  return options;
}

TEST(EvalChain, RefusesBadOptionsBeforeAnyWork) {
  ChainOptions o = SmallCase();
  o.frames = 0;
  EXPECT_EQ(o.Validate().code(), StatusCode::kInvalidArgument);
  o = SmallCase();
  o.encoder = EncoderOptions();  // lossless
  EXPECT_NE(o.Validate().message().find("lossy"), std::string::npos);
  o = SmallCase();
  o.frames = 250;
  o.map_size = 512;
  EXPECT_NE(o.Validate().message().find("at most 250 frames"), std::string::npos);
  o = SmallCase();
  o.source = "/nonexistent/face.ply";
  EXPECT_FALSE(EvaluateChain(o).ok());
}

TEST(EvalChain, SmallCaseMeetsTheTargetsAgainstGroundTruth) {
  Result<Report> report = EvaluateChain(SmallCase());
  ASSERT_TRUE(report.ok()) << report.status().message();
  std::printf("%s", report->Text().c_str());
  for (const char* key :
       {"total_kbit_per_s", "max_2s_kbit_per_s", "surface_rms_mm", "capture_surface_rms_mm",
        "texture_psnr_db", "capture_texture_psnr_db", "texture_hole_fraction"})
    ASSERT_NE(report->Find(key), nullptr) << key;
  const std::string json = report->Json();
  EXPECT_NE(json.find("\"surface_rms_mm\":"), std::string::npos);
  // The rate is held within 5 % of the target.
  EXPECT_LE(report->Value("total_kbit_per_s"), 105.0);
  EXPECT_LE(report->Value("max_2s_kbit_per_s"), 105.0);
  // The lossless capture is close to the true surface; coding adds little to that.
  const double capture = report->Value("capture_surface_rms_mm");
  EXPECT_LT(capture, 3.0);
  EXPECT_LE(report->Value("surface_rms_mm"), std::max(1.1 * capture, capture + 0.05));
  // Texture: within 1 dB of the capture's PSNR against the true colour; no holes.
  EXPECT_GE(report->Value("texture_psnr_db"), report->Value("capture_texture_psnr_db") - 1);
  EXPECT_GT(report->Value("capture_texture_psnr_db"), 22);
  EXPECT_LE(report->Value("texture_hole_fraction"), 0.005);
  EXPECT_LE(report->Value("capture_texture_hole_fraction"), 0.005);
}

}  // namespace
}  // namespace facecast::eval
