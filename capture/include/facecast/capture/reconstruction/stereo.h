// Correlation stereo of thesis §3.3.4-3.3.7 on a rectified pair: normalised cross-correlation
// (eq. 3.5) along the epipolar line (image row), the mutual (left-right), ordering,
// neighbourhood-consistency (t1 = mean + sigma, t2 = mean - sigma of the best scores,
// resolved iteratively) and window-similarity constraints, the two-pass adaptive window of
// Table 3.1 (w = 2..6 from the coarse disparity gradient, eq. 3.6-3.9), sub-pixel parabola
// fit, silhouette filter (closing then erosion, eq. 3.10) and largest-component segmentation.
// Also OpenCV's StereoBM / StereoSGBM on the same input, for the benchmark.
#pragma once

#include "facecast/capture/reconstruction/mesh_types.h"
#include "facecast/model/status.h"

namespace facecast {

struct StereoOptions {
  /// Disparity search range D = u - u' (eq. 3.6), px, inclusive. A disparity of exactly 0
  /// marks "unknown" in the output, so keep min_disparity >= 1 for scenes where 0 is real.
  int min_disparity = 1;
  int max_disparity = 64;
  /// Window half-sizes w (window (2w+1)^2), Table 3.1: w = 2 at high disparity gradient
  /// up to 6 at low gradient, in (max - min + 1) equal steps of g.
  int min_window = 2;
  int max_window = 6;
  bool adaptive_window = true;  ///< false: every pixel uses fixed_window
  int fixed_window = 5;         ///< w when adaptive_window is false
  /// Coarse pass (§3.3.6): disparity at every coarse_step-th pixel with a fixed window of
  /// half-size coarse_window, computed on the 2x box-downsampled pair (so coarse_window is
  /// in half-resolution pixels and the window spans 2 * (2 * coarse_window + 1) px).
  int coarse_step = 4;    ///< px, even
  int coarse_window = 3;  ///< half-resolution px
  /// g_max of eq. 3.8-3.9 in px of disparity per coarse step; 0 = sqrt(2) * (max - min),
  /// the thesis's sqrt(2) * max{D} with max{D} the disparity range of the capture volume.
  double gradient_max = 0;
  /// Dense pass search: 0 = the full [min, max] range for every pixel (thesis); r > 0 =
  /// only the disparities of the pixel's 3x3 coarse neighbourhood +- r (faster).
  int guided_radius = 0;
  /// Neighbourhood consistency: t1 = mean + t1_sigmas * sigma, t2 = mean - t2_sigmas * sigma
  /// of the best NCC scores over the scene (§3.4.2).
  bool neighbourhood_consistency = true;
  double t1_sigmas = 1.0;
  double t2_sigmas = 1.0;
  /// Bounds on t1 where the thesis's definition is not meaningful (its rig's best scores are
  /// spread around 0.6-0.8, Table 3.2; on a textured photograph they pile up near 1, so that
  /// mean + sigma can exceed 1 and admit no seed at all):
  /// t1 is capped at t1_max (NCC <= 1, keep it < 1), and when fewer than min_seed_fraction of
  /// the candidate pixels are seeds, t1 is lowered to the best-score quantile that this
  /// fraction exceeds (doubling the fraction until there are enough seeds, never below t2).
  /// StereoStats::t1_capped / t1_lowered say when a bound applied; 0 disables the seed bound.
  double t1_max = 0.99;
  double min_seed_fraction = 0.02;
  /// A resolved match must lie within this many px of its reliable neighbours' mean.
  double consistency_max_jump = 2.0;
  /// Mutual constraint: the right-to-left best match must come back within this many px;
  /// negative disables.
  int mutual_tolerance = 1;
  bool ordering = true;      ///< drop matches whose right positions cross on a row
  double min_texture = 1.5;  ///< windows with grey-level std-dev below this are unmatched
  /// Sub-pixel fit of the correlation peak: 3 = parabola through the peak and its two
  /// neighbours, 5 = least-squares parabola over the 5-sample neighbourhood (§3.3.7), 0 = off.
  int subpixel_samples = 3;
  /// Sub-pixel refinement after the parabola (beyond the thesis, which stops at the parabola):
  /// kNone = the thesis's parabola only; kDisparity = Gauss-Newton (Lucas-Kanade) on the
  /// disparity alone, matching the left window against the right image resampled along the
  /// row with a gain and offset, the window sheared by the local disparity gradient from a
  /// plane fit of the neighbours' disparities (fixed); kSlanted = the same, also estimating
  /// the horizontal disparity gradient (the window's foreshortening between the two views).
  enum class Refinement { kNone, kDisparity, kSlanted };
  Refinement refinement = Refinement::kNone;
  int refine_window = 4;      ///< half-size w of the refinement window ((2w+1)^2 px), 1..15
  int refine_iterations = 4;  ///< Gauss-Newton steps at most (stops earlier below 0.005 px)
  /// A refinement that moves the disparity by more than this (px) from the parabola's, or
  /// leaves the image, is rejected and the pixel dropped.
  double refine_max_shift = 1.0;
  /// Only pixels whose local disparity gradient |grad d| (px per px, from the plane fit
  /// below) is at least this are refined; the others keep the parabola. 0 refines all.
  double refine_min_gradient = 0.15;
  /// Neighbourhood (half-size, px) of the local plane fit d = c0 + c1 u + c2 v of the
  /// disparities, used for the window slant and by the outlier filter.
  int plane_radius = 3;
  /// Outlier filter (beyond the thesis; after refinement): a pixel is dropped when fewer than
  /// outlier_min_support of its plane_radius neighbourhood is matched (the silhouette and
  /// hole rims) or its disparity is more than outlier_max_residual px from the plane fitted
  /// to its neighbours. outlier_max_residual = 0 disables the filter.
  double outlier_max_residual = 0.5;
  double outlier_min_support = 0.7;
  /// Silhouette filter (eq. 3.10): square closing then erosion of the valid mask, sizes px
  /// (0 skips a step).
  int closing_size = 5;
  int erosion_size = 3;
  /// Keep only the largest 4-connected component; neighbours join when their disparities
  /// differ by at most component_max_step px.
  bool largest_component = true;
  double component_max_step = 2.0;
  int threads = 1;  ///< worker threads for the correlation sweeps
  /// true: the fast correlation sweep (integral images per tile, reused buffers); false: the
  /// straightforward reference sweep. Both give bit-identical disparities and scores.
  bool fast_sweep = true;

  Status Validate() const;
};

struct StereoStats {
  double coarse_ms = 0, dense_ms = 0, consistency_ms = 0, post_ms = 0,
         total_ms = 0;  ///< wall clock
  /// CPU ms of each stage: the calling thread's plus the sweep worker threads' (all cores).
  double coarse_cpu_ms = 0, dense_cpu_ms = 0, consistency_cpu_ms = 0, post_cpu_ms = 0;
  double refine_ms = 0, refine_cpu_ms = 0;  ///< sub-pixel refinement and outlier filter
  int64_t refined = 0;                      ///< pixels whose disparity the refinement replaced
  int64_t refine_rejected = 0;              ///< pixels dropped because the refinement failed
  int64_t outliers = 0;                     ///< pixels dropped by the outlier filter
  double mean_best = 0, sigma_best = 0, t1 = 0, t2 = 0;  ///< NCC statistics (Table 3.2)
  double t1_thesis = 0;     ///< mean + t1_sigmas * sigma before the bounds
  bool t1_capped = false;   ///< t1_thesis exceeded StereoOptions::t1_max
  bool t1_lowered = false;  ///< t1 lowered to reach StereoOptions::min_seed_fraction
  int64_t candidates = 0;   ///< pixels with a textured window
  int64_t seeds = 0;        ///< single peak above t1 (first iteration)
  int64_t resolved = 0;     ///< added by the neighbourhood iterations
  int iterations = 0;
  int64_t valid = 0;              ///< non-zero disparities in the output
  int window_histogram[16] = {};  ///< pixels per window half-size
};

struct StereoResult {
  FloatImage disparity;  ///< px; 0 = unknown
  FloatImage score;      ///< NCC of the chosen match (0 where unknown), the fusion weight
  StereoStats stats;
};

/// Matches a rectified pair (same size, epipolar lines = rows, disparity u_left - u_right).
Result<StereoResult> MatchStereo(const GrayImage& left, const GrayImage& right,
                                 const StereoOptions& options);

enum class OpenCvStereo { kBlockMatching, kSgbm };
/// OpenCV's StereoBM or StereoSGBM (full dynamic programming over 8 paths for kSgbm) with
/// the same range; returns px, 0 = unknown. block_size odd.
Result<FloatImage> MatchStereoOpenCv(const GrayImage& left, const GrayImage& right,
                                     int min_disparity, int max_disparity, OpenCvStereo kind,
                                     int block_size);

/// A disparity map against a ground-truth map of the same size (px; truth <= 0 or not finite
/// = unknown, disparity <= 0 = unmatched): the Middlebury bad-pixel rates.
struct DisparityComparison {
  int64_t pixels = 0;          ///< width * height
  int64_t matched = 0;         ///< disparity > 0
  int64_t truth = 0;           ///< pixels with a known truth
  int64_t truth_matched = 0;   ///< of those, matched
  double density_percent = 0;  ///< matched / pixels
  /// Truth pixels off by more than 1, 2, 4 px, unmatched ones counted as bad, % of truth.
  double bad_percent[3] = {};
  /// The same among the matched truth pixels only, % of truth_matched.
  double bad_matched_percent[3] = {};
  double rms_px = 0;  ///< RMS error of the matched truth pixels within 2 px
};
/// Thresholds of DisparityComparison::bad_percent, px.
inline constexpr double kBadThresholds[3] = {1.0, 2.0, 4.0};
DisparityComparison CompareDisparities(const FloatImage& disparity, const FloatImage& truth);

/// Box-downscales a rectified image by an integer factor (1..16; the remainder rows and
/// columns are dropped), for matching big photographs at a reduced size.
GrayImage DownscaleImage(const GrayImage& image, int factor);
/// The matching ground-truth disparity map: the mean of each factor x factor block divided by
/// factor where the whole block is known (> 0, finite) and spans at most `factor` px of
/// disparity; 0 (unknown) elsewhere.
FloatImage DownscaleDisparity(const FloatImage& disparity, int factor);

/// Binary-mask helpers shared with the ellipsoidal hole filling: square structuring
/// elements of side `size` (odd) on a 0/1 mask.
std::vector<uint8_t> Dilate(const std::vector<uint8_t>& mask, int width, int height, int size);
std::vector<uint8_t> Erode(const std::vector<uint8_t>& mask, int width, int height, int size);

}  // namespace facecast
