// Adaptive spatio-temporal filtering of registered displacement maps (thesis §5.2).
//
// A registered sequence (RegisterSequence + RemapDisplacementMap, or maps that already follow
// the head) has corresponding points at the same pixel in every frame, so noise can be
// averaged over space and time with an n x m x g Gaussian window (eq. 5.3-5.4). The temporal
// size g is chosen per pixel from the cumulative histogram of the local registration error
// (eq. 5.5): long windows on the rigid skull, short ones where the face deforms (the mouth).
#pragma once

#include <vector>

#include "facecast/model/maps.h"
#include "facecast/model/status.h"

namespace facecast {

/// Options of the spatio-temporal filter. Defaults are the thesis's (§5.2.1).
struct SpatioTemporalFilterOptions {
  /// Spatial window n = m (eq. 5.3: r from i - n/2 to i + n/2, i.e. n + 1 taps for even n;
  /// 0 = no spatial smoothing). Thesis 4. 0..32.
  int spatial_size = 4;
  /// Temporal window g (τ from t - g/2 to t + g/2; 0 = no temporal smoothing); with
  /// `adaptive` this is gmax of eq. 5.5. Thesis 10. 0..64.
  int temporal_size = 10;
  double sigma_spatial_px = 5.0;       ///< σs of eq. 5.4 (px); thesis 5.0
  double sigma_temporal_frames = 5.0;  ///< σt of eq. 5.4 (frames); thesis 5.0
  /// Per-pixel g from the registration error (eq. 5.5); false = fixed g everywhere.
  bool adaptive = true;
  int histogram_bins = 100;  ///< bins of H(k) over the normalised error k in [0, 1]; 2..10000

  /// Beyond the thesis: motion-adaptive support, so that no region is made worse by
  /// averaging across real motion. Every pixel gets the full window g = temporal_size
  /// (eq. 5.5 is not used, `adaptive` is ignored), but each sample is weighted by how well it
  /// agrees with the pixel being filtered, against the noise level: spatially, a neighbour
  /// (r, s) of frame t is kept with weight exp(-(D_t(r,s) - D_t(i,j))^2 / 2 (k sigma_D)^2)
  /// (a bilateral kernel: the edge of the opening mouth is not blurred); temporally, frame tau
  /// is kept with weight exp(-(S_tau(i,j) - S_t(i,j))^2 / 2 (k sigma_dS)^2), S the spatially
  /// filtered maps and sigma_dS the noise of their frame differences, so a pixel that moves
  /// by more than a few noise sigmas falls back to its own frame (spatial-only filtering),
  /// while it is still averaged over the frames in which it is at rest. Noise levels are
  /// estimated from the sequence (robust MAD of the frame differences) unless noise_mm > 0.
  bool motion_adaptive = false;
  /// k above for the temporal kernel: its width in noise sigmas of the difference; 0.5..20.
  /// 2 by default (a pure noise difference keeps ~90 % weight, a 4-sigma motion ~13 %).
  double range_sigmas = 2.0;
  /// k above for the spatial (bilateral) kernel, in noise sigmas of one sample; 0.5..20.
  /// 2.5 by default: noise between neighbours keeps ~85 % weight, a step of 6 sigmas ~6 %
  /// (measured: 4 leaks across the lips and makes the mouth 5 % worse than unfiltered).
  double spatial_range_sigmas = 2.5;
  /// Safeguard: where the filter moved pixels by more than the noise explains, they are
  /// pulled back towards their measurement. With r = D - filtered and E the mean of r^2 over
  /// the 5 x 5 x 5 (pixels x frames) neighbourhood, the output is D - min(1, c sigma_r^2 / E) r,
  /// sigma_r^2 the robust (median) r^2 of the whole sequence: a local bias b above
  /// sqrt(c - 1) sigma_r (about the measurement noise for c = 2) shrinks the correction.
  /// 0 = off; 1..100.
  double safeguard_ratio = 0.0;
  /// Fallback of moving pixels: the rest fraction rho of a pixel is the share of its
  /// window's (Gaussian-weighted) samples that the temporal kernel keeps; below this value
  /// the pixel keeps its measurement, above it + 0.3 it takes the filtered value, linear in
  /// between (a rigid pixel has rho ~ 0.9 with range_sigmas 2, one that moves through its
  /// window ~ 1 / (g + 1)). 0..0.7; 0 = never fall back.
  double min_rest_fraction = 0.4;
  /// Measurement noise of the displacement (mm RMS) for the spatial kernel; 0 = estimated.
  double noise_mm = 0.0;
  /// Keep the temporal window's g + 1 frames at the ends of the sequence by shifting it
  /// inside (instead of cutting it): the first and last g/2 frames get as many samples as
  /// the middle ones. Off = the thesis's centred window, cut at the ends.
  bool full_window_at_ends = false;

  Status Validate() const;
};

/// Robust noise level of a registered sequence (mm RMS of one sample): RobustNoiseSigma of
/// the frame-to-frame differences (up to 16 pairs) over the pixels measured in both frames,
/// / sqrt 2; a minority of moving pixels barely biases it. With one frame, the horizontal neighbour
/// differences are used instead (an underestimate for spatially correlated noise). Fails
/// when fewer than 16 differences are measured.
[[nodiscard]] Result<double> EstimateNoiseLevel(const std::vector<DisplacementMap>& registered);

/// The standard deviation of zero-mean Gaussian noise from sample magnitudes |x| of which a
/// minority are outliers (motion): median / 0.6745, refined five times as the median of the
/// magnitudes below 2.5 sigma / 0.665. Reorders `magnitudes`; 0 when empty.
double RobustNoiseSigma(std::vector<float>* magnitudes);

/// Local registration error E(i, j) of a registered sequence (fig. 5.13): the RMS over the
/// frames t >= 1 of D_t(i, j) - D_0(i, j) where both are measured (mm); -1 where a pixel is
/// never measured in frame 0 and a later frame. Needs two frames of one size.
[[nodiscard]] Result<std::vector<double>> LocalRegistrationError(
    const std::vector<DisplacementMap>& registered);

/// Eq. 5.5: g(E) = gmax (1 - sum_{k<=E} H(k) / sum_l H(l)) with E normalised to [0, 1] over
/// the pixels with error >= 0, rounded to whole frames; pixels with error < 0 get 0.
[[nodiscard]] Result<std::vector<int>> AdaptiveTemporalSizes(const std::vector<double>& error,
                                                             int gmax, int histogram_bins);

/// Filters a registered sequence with the n x m x g window of eq. 5.3-5.4: a normalised
/// Gaussian convolution over the measured samples only (the kernel renormalised where the
/// window meets holes, the map edge or the sequence ends). A pixel stays measured exactly
/// where it was. With options.adaptive, g per pixel comes from LocalRegistrationError and
/// AdaptiveTemporalSizes unless `temporal_sizes` (one per pixel) is given; the sizes used
/// are returned through `used_sizes` when non-null.
[[nodiscard]] Result<std::vector<DisplacementMap>> FilterSequence(
    const std::vector<DisplacementMap>& registered, const SpatioTemporalFilterOptions& options,
    const std::vector<int>* temporal_sizes = nullptr, std::vector<int>* used_sizes = nullptr);

}  // namespace facecast
