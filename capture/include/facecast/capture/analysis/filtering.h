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

  Status Validate() const;
};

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
