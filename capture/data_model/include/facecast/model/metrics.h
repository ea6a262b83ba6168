// Error metrics written once for every evaluation, benchmark and encoder that reports them:
// PSNR and SSIM of texture maps, RMS / maximum error of displacement maps, and the distance of
// points to a triangle mesh and least-squares sphere / plane fits of points. Units: mm for
// lengths, dB for PSNR.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include <Eigen/Core>

#include "facecast/model/maps.h"
#include "facecast/model/mesh.h"

namespace facecast {

/// PSNR of 8-bit samples, 10 log10(255^2 / mse) dB; 99 dB for mse 0 (identical), NaN for NaN
/// (nothing compared).
double PsnrDb(double mse);

/// Squared error of 8-bit RGB samples accumulated over images (one PSNR for a sequence).
class ImageError {
 public:
  /// Adds every pixel of `a` against `b`, or only those whose `mask` byte (one per pixel) is
  /// non-zero when `mask` has one entry per pixel; sizes that differ compare the common prefix.
  void Add(const ImageRgb8& a, const ImageRgb8& b, const std::vector<uint8_t>& mask = {});
  int64_t samples() const { return samples_; }
  /// Mean squared error per sample; NaN when nothing was compared.
  double mse() const;
  /// PsnrDb(mse()).
  double psnr_db() const;

 private:
  int64_t sum_squares_ = 0;
  int64_t samples_ = 0;
};

/// SSIM of the luma (BT.601) of two RGB images of one size, Gaussian 11x11 window, sigma 1.5
/// (Wang et al. 2004 constants); the mean over the pixels `covered` marks (all when empty).
double Ssim(const ImageRgb8& a, const ImageRgb8& b, const std::vector<uint8_t>& covered = {});

/// Error of a decoded displacement map against a reference, accumulated over frames: RMS and
/// maximum over the pixels valid in both, and the pixels whose validity differs.
struct MapError {
  double rms_mm = 0;  ///< after Finish; 0 when nothing was compared
  double max_mm = 0;
  int64_t compared = 0;
  int64_t mask_mismatches = 0;
  void Accumulate(const DisplacementMap& decoded, const DisplacementMap& reference);
  void Finish();

 private:
  double sum_squares_ = 0;
};

/// RMS and maximum of distances (mm) added one at a time.
struct DistanceError {
  double sum_squares = 0, max_mm = 0;
  int64_t count = 0;
  void Add(double distance_mm);
  /// NaN when nothing was added.
  double rms() const;
};

/// The highest bit rate over any window of `window_s` seconds of a sequence of frames coded at
/// `fps` frames per second, `frame_bits[k]` bits each, in bit/s: the sliding sum over
/// round(window_s * fps) consecutive frames (the whole sequence when it is shorter), divided by
/// that many frames' duration. 0 for an empty sequence or a non-positive fps or window.
double MaxWindowBitRate(const std::vector<double>& frame_bits, double fps, double window_s);

class SurfaceGridImpl;

/// Distance from points to a triangle mesh (mm), through a uniform 3 mm grid of triangle
/// references; exact closest-point distances, capped at 100 mm. Copies share the grid.
class SurfaceDistance {
 public:
  explicit SurfaceDistance(const TriangleMesh& mesh);
  double Distance(const Eigen::Vector3d& point) const;

 private:
  std::shared_ptr<const SurfaceGridImpl> impl_;
};

/// A least-squares sphere through points (mm): the algebraic fit |x|^2 + a.x + b = 0 (thesis
/// eq. 3.17) about the points' mean, scored by the radial residuals | |p - centre| - radius |.
struct SphereFit {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  double radius_mm = 0;
  double rms_mm = 0, max_mm = 0;  ///< of the residuals
  int64_t points = 0;
};
/// All zero for fewer than 4 points.
SphereFit FitSphere(const std::vector<Eigen::Vector3d>& points);

/// A least-squares plane through points (mm, orthogonal distances): through their mean,
/// normal along the covariance's least eigenvector; scored by the distances to it.
struct PlaneFit {
  Eigen::Vector3d point = Eigen::Vector3d::Zero();
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();
  double rms_mm = 0, max_mm = 0;  ///< of the distances
  int64_t points = 0;
};
/// All zero (normal +z) for fewer than 3 points.
PlaneFit FitPlane(const std::vector<Eigen::Vector3d>& points);

}  // namespace facecast
