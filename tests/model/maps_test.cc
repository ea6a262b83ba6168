// Tests of the 24-bit displacement packing of thesis §4.2 (DisplacementQuantiser).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <random>

#include "facecast/model/maps.h"

namespace facecast {
namespace {

TEST(CapturePacking, StepIsRangeOverMaxCode) {
  const DisplacementQuantiser q(450.0);
  EXPECT_EQ(DisplacementQuantiser::kMaxCode, 16777215u);
  EXPECT_DOUBLE_EQ(q.step_mm(), 450.0 / 16777215.0);
  EXPECT_DOUBLE_EQ(q.Distance(DisplacementQuantiser::kMaxCode), 450.0);
  EXPECT_EQ(q.Distance(0), 0.0);
}

TEST(CapturePacking, CodeIsNearestStep) {
  const DisplacementQuantiser q(450.0);
  const double step = q.step_mm();
  EXPECT_EQ(q.Code(100 * step), 100u);
  EXPECT_EQ(q.Code(100.4 * step), 100u);
  EXPECT_EQ(q.Code(100.6 * step), 101u);
  EXPECT_EQ(q.Code(225.0), static_cast<uint32_t>(std::nearbyint(225.0 / step)));
}

TEST(CapturePacking, ValidValuesAreClampedToStepAndRange) {
  const DisplacementQuantiser q(450.0);
  // A measurement never becomes code 0 ("no measurement").
  EXPECT_EQ(q.Code(0.0), 1u);
  EXPECT_EQ(q.Code(-5.0), 1u);
  EXPECT_EQ(q.Code(0.1 * q.step_mm()), 1u);
  EXPECT_EQ(q.Code(-std::numeric_limits<double>::infinity()), 1u);
  EXPECT_EQ(q.Code(450.0), DisplacementQuantiser::kMaxCode);
  EXPECT_EQ(q.Code(1e9), DisplacementQuantiser::kMaxCode);
  EXPECT_EQ(q.Code(std::numeric_limits<double>::infinity()), DisplacementQuantiser::kMaxCode);
}

TEST(CapturePacking, NanBecomesCodeOneNotZero) {
  const DisplacementQuantiser q;
  EXPECT_EQ(q.Code(std::numeric_limits<double>::quiet_NaN()), 1u);
  DisplacementMap map(2, 1);
  map.distance_mm = {std::numeric_limits<double>::quiet_NaN(), 10.0};
  map.mask = {1, 1};
  const ImageRgb8 packed = q.Pack(map);
  EXPECT_EQ(PackedCode(packed.At(0, 0)), 1u);
  const DisplacementMap back = q.Unpack(packed);
  EXPECT_EQ(back.mask[0], 1);  // still a measurement
  EXPECT_DOUBLE_EQ(back.distance_mm[0], q.step_mm());
}

TEST(CapturePacking, ChannelLayoutIsBigEndianRgb) {
  const DisplacementQuantiser q(450.0);
  DisplacementMap map(1, 1);
  const uint32_t code = 0x123456;
  map.distance_mm[0] = code * q.step_mm();
  map.mask[0] = 1;
  const ImageRgb8 packed = q.Pack(map);
  ASSERT_EQ(packed.pixels.size(), 3u);
  EXPECT_EQ(packed.pixels[0], 0x12);
  EXPECT_EQ(packed.pixels[1], 0x34);
  EXPECT_EQ(packed.pixels[2], 0x56);
  EXPECT_EQ(PackedCode(packed.pixels.data()), code);
}

TEST(CapturePacking, UnmaskedPixelsPackToZeroAndUnpackInvalid) {
  const DisplacementQuantiser q;
  DisplacementMap map(3, 2);
  for (size_t k = 0; k < map.distance_mm.size(); ++k) {
    map.distance_mm[k] = 100.0 + k;
    map.mask[k] = k % 2;
  }
  const ImageRgb8 packed = q.Pack(map);
  const DisplacementMap back = q.Unpack(packed);
  ASSERT_EQ(back.width, 3);
  ASSERT_EQ(back.height, 2);
  for (size_t k = 0; k < map.mask.size(); ++k) {
    EXPECT_EQ(back.mask[k], map.mask[k]) << k;
    if (!map.mask[k]) {
      EXPECT_EQ(PackedCode(&packed.pixels[k * 3]), 0u);
      EXPECT_EQ(back.distance_mm[k], 0.0);
    }
  }
  EXPECT_EQ(back.ValidCount(), 3u);
}

TEST(CapturePacking, PackUnpackRoundTripWithinHalfStepAndExactOnCodes) {
  const DisplacementQuantiser q(450.0);
  const double step = q.step_mm();
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> distance(step, 450.0);
  std::uniform_int_distribution<uint32_t> codes(1, DisplacementQuantiser::kMaxCode);
  DisplacementMap map(64, 64);
  DisplacementMap exact(64, 64);
  for (size_t k = 0; k < map.distance_mm.size(); ++k) {
    map.distance_mm[k] = distance(rng);
    map.mask[k] = 1;
    exact.distance_mm[k] = q.Distance(codes(rng));
    exact.mask[k] = 1;
  }
  const DisplacementMap back = q.Unpack(q.Pack(map));
  for (size_t k = 0; k < map.distance_mm.size(); ++k) {
    ASSERT_EQ(back.mask[k], 1);
    ASSERT_LE(std::abs(back.distance_mm[k] - map.distance_mm[k]), step / 2 * (1 + 1e-9)) << k;
  }
  // Values that are exactly representable survive unchanged.
  const DisplacementMap exact_back = q.Unpack(q.Pack(exact));
  EXPECT_EQ(exact_back.distance_mm, exact.distance_mm);
}

TEST(CapturePacking, RepackIsIdempotent) {
  for (double range : {1.0, 450.0, 100000.0}) {
    const DisplacementQuantiser q(range);
    std::mt19937 rng(11);
    ImageRgb8 packed(32, 32);
    for (uint8_t& byte : packed.pixels) byte = static_cast<uint8_t>(rng());
    // Some holes.
    for (int k = 0; k < 32; ++k) std::fill_n(packed.At(k, k), 3, uint8_t{0});
    const ImageRgb8 repacked = q.Pack(q.Unpack(packed));
    EXPECT_EQ(repacked.pixels, packed.pixels) << "range " << range;
  }
}

TEST(CapturePacking, EveryCodeRoundTripsThroughDistance) {
  // Exhaustive over a strided subset of the 2^24 codes plus both ends.
  const DisplacementQuantiser q(450.0);
  for (uint32_t code = 1; code <= DisplacementQuantiser::kMaxCode; code += 997)
    ASSERT_EQ(q.Code(q.Distance(code)), code);
  EXPECT_EQ(q.Code(q.Distance(DisplacementQuantiser::kMaxCode)), DisplacementQuantiser::kMaxCode);
  EXPECT_EQ(q.Code(q.Distance(1)), 1u);
}

TEST(CapturePacking, ValidateRejectsBadRanges) {
  EXPECT_TRUE(DisplacementQuantiser(450.0).Validate().ok());
  EXPECT_TRUE(DisplacementQuantiser(1.0).Validate().ok());
  EXPECT_TRUE(DisplacementQuantiser(100000.0).Validate().ok());
  for (double bad : {0.0, -450.0, 0.5, 100001.0, std::numeric_limits<double>::quiet_NaN(),
                     std::numeric_limits<double>::infinity()}) {
    const Status status = DisplacementQuantiser(bad).Validate();
    EXPECT_FALSE(status.ok()) << bad;
    EXPECT_EQ(status.code(), StatusCode::kInvalidArgument);
    EXPECT_NE(status.message().find("range"), std::string::npos) << status.message();
  }
}

TEST(CaptureImage, ConstructorsSizeBuffers) {
  ImageRgb8 image(5, 3);
  EXPECT_EQ(image.pixels.size(), 45u);
  EXPECT_FALSE(image.empty());
  image.At(4, 2)[2] = 9;
  EXPECT_EQ(image.pixels.back(), 9);
  DisplacementMap map(5, 3);
  EXPECT_EQ(map.distance_mm.size(), 15u);
  EXPECT_EQ(map.Index(4, 2), 14u);
  EXPECT_EQ(map.ValidCount(), 0u);
  EXPECT_TRUE(ImageRgb8().empty());
}

}  // namespace
}  // namespace facecast
