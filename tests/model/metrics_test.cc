// Tests of the shared error metrics (facecast/model/metrics.h) against values worked out by
// hand: PSNR of a known error, masks, SSIM's bounds, map errors and point-to-mesh distances.
#include "facecast/model/metrics.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

namespace facecast {
namespace {

TEST(ModelMetrics, PsnrOfAKnownError) {
  EXPECT_DOUBLE_EQ(PsnrDb(0), 99);
  EXPECT_TRUE(std::isnan(PsnrDb(std::nan(""))));
  EXPECT_NEAR(PsnrDb(1), 48.1308, 1e-4);  // 20 log10(255)
  ImageRgb8 a(4, 2), b(4, 2);
  ImageError none;
  EXPECT_TRUE(std::isnan(none.mse()));
  // Every sample off by 2: mse 4, PSNR 20 log10(255 / 2).
  for (size_t k = 0; k < b.pixels.size(); ++k) b.pixels[k] = 2;
  ImageError all;
  all.Add(a, b);
  EXPECT_EQ(all.samples(), 24);
  EXPECT_DOUBLE_EQ(all.mse(), 4);
  EXPECT_NEAR(all.psnr_db(), 20 * std::log10(255.0 / 2), 1e-12);
  // A mask that keeps one pixel whose error is 10 in one channel.
  b.At(3, 1)[1] = 12;
  std::vector<uint8_t> mask(8, 0);
  mask[7] = 1;
  ImageError masked;
  masked.Add(a, b, mask);
  EXPECT_EQ(masked.samples(), 3);
  EXPECT_DOUBLE_EQ(masked.mse(), (4 + 144 + 4) / 3.0);
  // Accumulated over two frames, the mean is over both.
  masked.Add(a, a, mask);
  EXPECT_DOUBLE_EQ(masked.mse(), (4 + 144 + 4) / 6.0);
}

TEST(ModelMetrics, SsimIsOneForIdenticalImagesAndFallsWithNoise) {
  ImageRgb8 a(32, 32);
  for (int y = 0; y < 32; ++y)
    for (int x = 0; x < 32; ++x)
      for (int c = 0; c < 3; ++c) a.At(x, y)[c] = static_cast<uint8_t>(4 * x + 2 * y);
  EXPECT_NEAR(Ssim(a, a), 1.0, 1e-9);
  ImageRgb8 b = a;
  std::mt19937 random(3);
  std::uniform_int_distribution<int> noise(-40, 40);
  for (uint8_t& v : b.pixels) v = static_cast<uint8_t>(std::clamp(v + noise(random), 0, 255));
  const double noisy = Ssim(a, b);
  EXPECT_LT(noisy, 0.9);
  EXPECT_GT(noisy, 0.0);
  // Covering only the untouched left half of a half-noisy image gives (nearly) 1 there.
  ImageRgb8 half = a;
  for (int y = 0; y < 32; ++y)
    for (int x = 24; x < 32; ++x)
      for (int c = 0; c < 3; ++c) half.At(x, y)[c] = b.At(x, y)[c];
  std::vector<uint8_t> left(32 * 32, 0);
  for (int y = 0; y < 32; ++y)
    for (int x = 0; x < 12; ++x) left[static_cast<size_t>(y) * 32 + x] = 1;
  EXPECT_NEAR(Ssim(a, half, left), 1.0, 1e-9);
}

TEST(ModelMetrics, MapErrorCountsValidPixelsAndMismatches) {
  DisplacementMap a(3, 1), b(3, 1);
  a.mask = {1, 1, 0};
  b.mask = {1, 0, 0};
  a.distance_mm = {100, 90, 0};
  b.distance_mm = {103, 0, 0};
  MapError error;
  error.Accumulate(a, b);
  b.mask = {1, 1, 0};
  b.distance_mm = {96, 90, 0};
  error.Accumulate(a, b);
  error.Finish();
  EXPECT_EQ(error.mask_mismatches, 1);
  EXPECT_EQ(error.compared, 3);
  EXPECT_NEAR(error.rms_mm, std::sqrt((9 + 16 + 0) / 3.0), 1e-12);
  EXPECT_DOUBLE_EQ(error.max_mm, 4);
}

TEST(ModelMetrics, SurfaceDistanceIsExactForATriangle) {
  TriangleMesh mesh;
  mesh.vertices = {{0, 0, 0}, {30, 0, 0}, {0, 30, 0}};
  mesh.faces = {{0, 1, 2}};
  const SurfaceDistance surface(mesh);
  EXPECT_NEAR(surface.Distance({5, 5, 7}), 7, 1e-9);                // above the inside: the plane
  EXPECT_NEAR(surface.Distance({-3, -4, 0}), 5, 1e-9);              // beyond a corner: the corner
  EXPECT_NEAR(surface.Distance({20, 20, 0}), std::sqrt(50), 1e-9);  // beyond the long edge
  EXPECT_NEAR(surface.Distance({0, 0, 500}), 100, 1e-9);            // capped at 100 mm
  DistanceError error;
  EXPECT_TRUE(std::isnan(error.rms()));
  error.Add(3);
  error.Add(4);
  EXPECT_NEAR(error.rms(), std::sqrt(12.5), 1e-12);
  EXPECT_DOUBLE_EQ(error.max_mm, 4);
}

}  // namespace
}  // namespace facecast
