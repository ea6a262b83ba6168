// Tests of the shared error metrics (facecast/model/metrics.h) against values worked out by
// hand: PSNR of a known error, masks, SSIM's bounds, map errors, point-to-mesh distances and
// sphere / plane fits.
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

// The 8 corners of a cube inscribed in the sphere of `radius` about `centre`, each at
// `radius + offset[k]`: the set is symmetric about the centre when antipodal corners share an
// offset.
std::vector<Eigen::Vector3d> CubeCorners(const Eigen::Vector3d& centre, double radius,
                                         const double offset[8]) {
  std::vector<Eigen::Vector3d> points;
  for (int k = 0; k < 8; ++k) {
    const Eigen::Vector3d d(k & 1 ? 1 : -1, k & 2 ? 1 : -1, k & 4 ? 1 : -1);
    points.push_back(centre + (radius + offset[k]) * d / std::sqrt(3.0));
  }
  return points;
}

TEST(ModelMetrics, SphereFitOfPointsOnASphere) {
  const Eigen::Vector3d centre(10, -20, 30);
  const double zero[8] = {};
  std::vector<Eigen::Vector3d> points = CubeCorners(centre, 70, zero);
  for (int axis = 0; axis < 3; ++axis)
    for (const double s : {-70.0, 70.0}) points.push_back(centre + s * Eigen::Vector3d::Unit(axis));
  const SphereFit fit = FitSphere(points);
  EXPECT_EQ(fit.points, 14);
  EXPECT_NEAR(fit.radius_mm, 70, 1e-9);
  EXPECT_NEAR((fit.centre - centre).norm(), 0, 1e-9);
  EXPECT_NEAR(fit.rms_mm, 0, 1e-9);
  EXPECT_NEAR(fit.max_mm, 0, 1e-9);
  // Fewer than 4 points: no fit.
  const SphereFit none = FitSphere({points[0], points[1], points[2]});
  EXPECT_EQ(none.points, 0);
  EXPECT_EQ(none.radius_mm, 0);
  EXPECT_EQ(none.rms_mm, 0);
}

TEST(ModelMetrics, SphereFitOfNoisyPoints) {
  // Corners k and 7 - k are antipodal; two pairs lie 0.5 mm outside the 70 mm sphere, two
  // 0.5 mm inside. By the symmetry the algebraic fit keeps the centre, and its radius^2 is the
  // mean squared distance, 70^2 + 0.5^2; the residuals are |70 +- 0.5 - radius|.
  const Eigen::Vector3d centre(1, 2, 3);
  const double d = 0.5;
  const double offset[8] = {d, d, -d, -d, -d, -d, d, d};  // k and 7 - k alike
  for (int k = 0; k < 8; ++k) ASSERT_EQ(offset[k], offset[7 - k]);
  const SphereFit fit = FitSphere(CubeCorners(centre, 70, offset));
  const double radius = std::sqrt(70.0 * 70 + d * d);
  const double in = radius - (70 - d), out = (70 + d) - radius;
  EXPECT_NEAR((fit.centre - centre).norm(), 0, 1e-9);
  EXPECT_NEAR(fit.radius_mm, radius, 1e-9);
  EXPECT_NEAR(fit.rms_mm, std::sqrt((in * in + out * out) / 2), 1e-9);
  EXPECT_NEAR(fit.max_mm, std::max(in, out), 1e-9);
  EXPECT_NEAR(fit.rms_mm, d, 1e-2 * d);  // the noise, within 1%
}

// A 4 x 4 grid of points on the plane through `origin` spanned by the unit vectors u and v,
// offset along the normal u x v by +delta / -delta in a checkerboard.
std::vector<Eigen::Vector3d> Checkerboard(const Eigen::Vector3d& origin, const Eigen::Vector3d& u,
                                          const Eigen::Vector3d& v, double delta) {
  const Eigen::Vector3d n = u.cross(v);
  std::vector<Eigen::Vector3d> points;
  for (int j = 0; j < 4; ++j)
    for (int i = 0; i < 4; ++i)
      points.push_back(origin + (i - 1.5) * 10 * u + (j - 1.5) * 10 * v +
                       ((i + j) % 2 ? -delta : delta) * n);
  return points;
}

TEST(ModelMetrics, PlaneFitOfPointsOnAPlane) {
  const Eigen::Vector3d origin(5, 6, 7);
  const Eigen::Vector3d u = Eigen::Vector3d(1, 1, 0).normalized();
  const Eigen::Vector3d v = Eigen::Vector3d(-1, 1, 1).normalized();
  const Eigen::Vector3d n = u.cross(v);
  const PlaneFit fit = FitPlane(Checkerboard(origin, u, v, 0));
  EXPECT_EQ(fit.points, 16);
  EXPECT_NEAR((fit.point - origin).norm(), 0, 1e-9);
  EXPECT_NEAR(std::abs(fit.normal.dot(n)), 1, 1e-12);
  EXPECT_NEAR(fit.rms_mm, 0, 1e-9);
  EXPECT_NEAR(fit.max_mm, 0, 1e-9);
  EXPECT_EQ(FitPlane({origin, origin + u}).points, 0);
}

TEST(ModelMetrics, PlaneFitOfNoisyPoints) {
  // The checkerboard's offsets sum to zero and are uncorrelated with the grid coordinates, so
  // the fitted plane is the unperturbed one and every distance is exactly delta.
  const Eigen::Vector3d origin(0, 0, 100);
  const double delta = 0.25;
  const PlaneFit fit =
      FitPlane(Checkerboard(origin, Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitY(), delta));
  EXPECT_NEAR((fit.point - origin).norm(), 0, 1e-12);
  EXPECT_NEAR(std::abs(fit.normal.z()), 1, 1e-12);
  EXPECT_NEAR(fit.rms_mm, delta, 1e-12);
  EXPECT_NEAR(fit.max_mm, delta, 1e-12);
}

}  // namespace
}  // namespace facecast

namespace facecast {
namespace {

TEST(MaxWindowBitRate, SlidesOverTheFramesOfTheWindow) {
  // 25 fps, 2 s = 50 frames: 49 frames of 1000 bits and one of 26000 -> the worst window
  // holds the big one: (49 * 1000 + 26000) bits over 2 s.
  std::vector<double> bits(100, 1000.0);
  bits[60] = 26000;
  EXPECT_DOUBLE_EQ(MaxWindowBitRate(bits, 25, 2), (49 * 1000.0 + 26000) / 2);
  // Shorter than the window: the whole sequence's rate.
  EXPECT_DOUBLE_EQ(MaxWindowBitRate(std::vector<double>(10, 800.0), 25, 2), 800.0 * 25);
  EXPECT_EQ(MaxWindowBitRate({}, 25, 2), 0);
  EXPECT_EQ(MaxWindowBitRate(bits, 0, 2), 0);
}

}  // namespace
}  // namespace facecast
