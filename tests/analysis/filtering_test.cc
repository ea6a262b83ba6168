// Tests of the adaptive spatio-temporal filter (thesis §5.2, eq. 5.3-5.5).
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "facecast/capture/analysis/filtering.h"

namespace facecast {
namespace {

// A sequence over a smooth static surface with i.i.d. noise, plus (optionally) a region whose
// shape changes every frame (a stand-in for the mouth).
struct Synthetic {
  std::vector<DisplacementMap> noisy, truth;
};
Synthetic MakeSequence(int frames, double noise_mm, bool moving_region, uint32_t seed = 7) {
  const int w = 48, h = 48;
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, noise_mm);
  Synthetic s;
  for (int t = 0; t < frames; ++t) {
    DisplacementMap truth(w, h);
    for (int j = 0; j < h; ++j)
      for (int i = 0; i < w; ++i) {
        double d = 100 + 0.01 * (i - 24) * (i - 24);
        if (moving_region && j >= 30 && i >= 12 && i < 36) d += 6 * std::sin(0.7 * t);
        truth.distance_mm[truth.Index(i, j)] = d;
        truth.mask[truth.Index(i, j)] = 1;
      }
    DisplacementMap noisy = truth;
    for (double& d : noisy.distance_mm) d += noise(rng);
    s.truth.push_back(truth);
    s.noisy.push_back(noisy);
  }
  return s;
}

// RMS over rows [row_begin, row_end) and columns 4..43: away from the left and right edges,
// where a window cut by the edge of the map on the curved surface biases the mean.
double Rms(const DisplacementMap& a, const DisplacementMap& b, int row_begin, int row_end) {
  double sum = 0;
  int count = 0;
  for (int j = row_begin; j < row_end; ++j)
    for (int i = 4; i < a.width - 4; ++i) {
      const size_t k = a.Index(i, j);
      if (!a.mask[k] || !b.mask[k]) continue;
      sum += std::pow(a.distance_mm[k] - b.distance_mm[k], 2);
      ++count;
    }
  return std::sqrt(sum / std::max(count, 1));
}

TEST(Filtering, DefaultsAreTheThesisValues) {
  const SpatioTemporalFilterOptions o;
  EXPECT_EQ(o.spatial_size, 4);
  EXPECT_EQ(o.temporal_size, 10);
  EXPECT_DOUBLE_EQ(o.sigma_spatial_px, 5.0);
  EXPECT_DOUBLE_EQ(o.sigma_temporal_frames, 5.0);
  EXPECT_TRUE(o.adaptive);
  EXPECT_TRUE(o.Validate().ok());
}

TEST(Filtering, ZeroWindowIsTheIdentity) {
  const Synthetic s = MakeSequence(5, 1.0, false);
  SpatioTemporalFilterOptions o;
  o.adaptive = false;
  o.spatial_size = 0;
  o.temporal_size = 0;
  Result<std::vector<DisplacementMap>> f = FilterSequence(s.noisy, o);
  ASSERT_TRUE(f.ok());
  for (size_t t = 0; t < s.noisy.size(); ++t)
    for (size_t k = 0; k < s.noisy[t].distance_mm.size(); ++k)
      ASSERT_NEAR((*f)[t].distance_mm[k], s.noisy[t].distance_mm[k], 1e-4);
}

// On a rigid surface the 5x5x11 window (n, m = 4, g = 10) averages 275 samples whose weights
// are nearly flat with sigma 5: i.i.d. noise drops by about sqrt(275) ~ 16 in the middle of the
// sequence (less at its ends, where the window is cut).
TEST(Filtering, FixedWindowAveragesNoiseOnRigidSurfaces) {
  const Synthetic s = MakeSequence(21, 1.0, false);
  SpatioTemporalFilterOptions o;
  o.adaptive = false;
  Result<std::vector<DisplacementMap>> f = FilterSequence(s.noisy, o);
  ASSERT_TRUE(f.ok());
  const double before = Rms(s.noisy[10], s.truth[10], 4, 44);
  const double after = Rms((*f)[10], s.truth[10], 4, 44);
  EXPECT_NEAR(before, 1.0, 0.05);
  EXPECT_LT(after, before / 10);
}

// Eq. 5.5: g follows 1 - CDF of the normalised error.
TEST(Filtering, AdaptiveSizesFollowTheCumulativeHistogram) {
  std::vector<double> error(1000);
  for (size_t k = 0; k < error.size(); ++k) error[k] = 0.5 + 2.0 * k / 999.0;  // uniform
  error[3] = -1;                                                               // never measured
  Result<std::vector<int>> g = AdaptiveTemporalSizes(error, 10, 100);
  ASSERT_TRUE(g.ok());
  EXPECT_EQ((*g)[3], 0);
  EXPECT_EQ((*g)[0], 10);        // the smallest error: nearly nothing below it
  EXPECT_EQ((*g)[999], 0);       // the largest: everything below it
  EXPECT_NEAR((*g)[500], 5, 1);  // the median: half of gmax
  for (size_t k = 1; k < error.size(); ++k)
    if (k != 3 && k != 4) {
      EXPECT_LE((*g)[k], (*g)[k - 1]) << k;
    }
}

// The point of §5.2: with adaptive g the deforming region keeps its motion (fig. 5.20) while
// the rigid part is smoothed about as much as with a fixed window.
TEST(Filtering, AdaptiveWindowPreservesTheDeformingRegion) {
  const Synthetic s = MakeSequence(30, 0.5, true);
  SpatioTemporalFilterOptions fixed;
  fixed.adaptive = false;
  SpatioTemporalFilterOptions adaptive;
  std::vector<int> sizes;
  Result<std::vector<DisplacementMap>> ff = FilterSequence(s.noisy, fixed);
  Result<std::vector<DisplacementMap>> fa = FilterSequence(s.noisy, adaptive, nullptr, &sizes);
  ASSERT_TRUE(ff.ok() && fa.ok());
  // Deforming pixels (19 % of the map, the top of the error histogram) get g <= 2, the
  // rigid ones a long window on average.
  double rigid_g = 0;
  for (int j = 0; j < 26; ++j)
    for (int i = 0; i < 48; ++i) {
      rigid_g += sizes[s.noisy[0].Index(i, j)];
    }
  EXPECT_GE(rigid_g / (26 * 48), 4.0);
  for (int j = 31; j < 48; ++j)
    for (int i = 13; i < 35; ++i) EXPECT_LE(sizes[s.noisy[0].Index(i, j)], 2) << i << "," << j;
  double moving_fixed = 0, moving_adaptive = 0, rigid_fixed = 0, rigid_adaptive = 0;
  for (int t = 5; t < 25; ++t) {
    moving_fixed += Rms((*ff)[t], s.truth[t], 32, 48);
    moving_adaptive += Rms((*fa)[t], s.truth[t], 32, 48);
    rigid_fixed += Rms((*ff)[t], s.truth[t], 4, 26);
    rigid_adaptive += Rms((*fa)[t], s.truth[t], 4, 26);
  }
  EXPECT_LT(moving_adaptive, 0.5 * moving_fixed);
  EXPECT_LT(rigid_adaptive, 3 * rigid_fixed);
  EXPECT_LT(rigid_adaptive / 20, 0.25);  // still well below the 0.5 mm noise
}

TEST(Filtering, HolesStayHolesAndAreNotAveragedIn) {
  Synthetic s = MakeSequence(6, 0.0, false);
  for (auto& m : s.noisy)
    for (int i = 0; i < 10; ++i) {
      m.mask[m.Index(i, 20)] = 0;
      m.distance_mm[m.Index(i, 20)] = 1e6;  // garbage under the hole must not leak out
    }
  SpatioTemporalFilterOptions o;
  o.adaptive = false;
  Result<std::vector<DisplacementMap>> f = FilterSequence(s.noisy, o);
  ASSERT_TRUE(f.ok());
  for (size_t t = 0; t < f->size(); ++t) {
    EXPECT_EQ((*f)[t].mask, s.noisy[t].mask);
    EXPECT_LT(Rms((*f)[t], s.truth[t], 4, 44), 0.05);
  }
}

TEST(Filtering, BadInputFails) {
  SpatioTemporalFilterOptions o;
  EXPECT_FALSE(FilterSequence({}, o).ok());
  const Synthetic s = MakeSequence(3, 1.0, false);
  // One frame has no registration error to adapt to.
  EXPECT_FALSE(FilterSequence({s.noisy[0]}, o).ok());
  std::vector<DisplacementMap> mismatched = {s.noisy[0], DisplacementMap(10, 10)};
  EXPECT_FALSE(FilterSequence(mismatched, o).ok());
  // All holes: nothing to adapt g to.
  std::vector<DisplacementMap> holes(3, DisplacementMap(16, 16));
  EXPECT_FALSE(FilterSequence(holes, o).ok());
  SpatioTemporalFilterOptions bad;
  bad.spatial_size = -1;
  EXPECT_FALSE(FilterSequence(s.noisy, bad).ok());
  bad = {};
  bad.sigma_temporal_frames = 0;
  EXPECT_FALSE(FilterSequence(s.noisy, bad).ok());
  std::vector<int> wrong_sizes(5, 3);
  EXPECT_FALSE(FilterSequence(s.noisy, o, &wrong_sizes).ok());
}

}  // namespace
}  // namespace facecast
