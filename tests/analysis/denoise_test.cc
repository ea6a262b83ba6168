// Tests of denoising before lossy coding: the motion-adaptive displacement filter
// (filtering.h, motion_adaptive), the temporal texture filter and the streaming Denoiser
// (denoise.h), each against the clean truth.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "facecast/capture/analysis/denoise.h"
#include "facecast/capture/analysis/filtering.h"
#include "facecast/model/metrics.h"

namespace facecast {
namespace {

constexpr int kSize = 48;

// A smooth static surface with i.i.d. noise and a region (rows >= 30, columns 12..35) whose
// depth follows 6 sin(0.7 t) mm plus a 20 mm step that opens and closes (a stand-in for the
// mouth: real motion and a moving edge).
struct Synthetic {
  std::vector<DisplacementMap> noisy, truth;
};
bool Moving(int i, int j) { return j >= 30 && i >= 12 && i < 36; }
Synthetic MakeMaps(int frames, double noise_mm, uint32_t seed = 3) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, noise_mm);
  Synthetic s;
  for (int t = 0; t < frames; ++t) {
    DisplacementMap truth(kSize, kSize);
    for (int j = 0; j < kSize; ++j)
      for (int i = 0; i < kSize; ++i) {
        double d = 100 + 0.01 * (i - 24) * (i - 24);
        if (Moving(i, j)) {
          d += 6 * std::sin(0.7 * t);
          if (j >= 38 && i < 12 + (t % 5) * 5) d += 20;  // a cavity edge sweeping sideways
        }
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

// RMS over all frames, in the moving region or the static part (columns 4..43 only: the
// curved surface's window cut at the left/right edge biases the mean).
double RegionRms(const std::vector<DisplacementMap>& a, const std::vector<DisplacementMap>& b,
                 bool moving) {
  double sum = 0;
  int count = 0;
  for (size_t t = 0; t < a.size(); ++t)
    for (int j = 0; j < kSize; ++j)
      for (int i = 4; i < kSize - 4; ++i) {
        if (Moving(i, j) != moving) continue;
        const size_t k = a[t].Index(i, j);
        sum += std::pow(a[t].distance_mm[k] - b[t].distance_mm[k], 2);
        ++count;
      }
  return std::sqrt(sum / count);
}

TEST(MotionAdaptiveFilter, NoiseLevelIsEstimatedDespiteMotion) {
  const Synthetic s = MakeMaps(20, 0.5);
  Result<double> sigma = EstimateNoiseLevel(s.noisy);
  ASSERT_TRUE(sigma.ok());
  EXPECT_NEAR(*sigma, 0.5, 0.05);
  Result<double> one = EstimateNoiseLevel({s.noisy[0]});
  ASSERT_TRUE(one.ok());
  EXPECT_NEAR(*one, 0.5, 0.08);
  EXPECT_FALSE(EstimateNoiseLevel({DisplacementMap(4, 4)}).ok());
}

// The moving region is never made worse (the thesis's filters both make it worse), and the
// static part gains about as much as with the thesis's fixed window.
TEST(MotionAdaptiveFilter, NeverWorseInTheMovingRegionAndSmoothsTheRest) {
  const Synthetic s = MakeMaps(24, 0.5);
  SpatioTemporalFilterOptions fixed, thesis, motion = DenoiseOptions::MotionAdaptiveShape();
  fixed.adaptive = false;
  Result<std::vector<DisplacementMap>> ff = FilterSequence(s.noisy, fixed);
  Result<std::vector<DisplacementMap>> fa = FilterSequence(s.noisy, thesis);
  Result<std::vector<DisplacementMap>> fm = FilterSequence(s.noisy, motion);
  ASSERT_TRUE(ff.ok() && fa.ok() && fm.ok());
  const double moving_none = RegionRms(s.noisy, s.truth, true);
  const double rigid_none = RegionRms(s.noisy, s.truth, false);
  EXPECT_NEAR(moving_none, 0.5, 0.03);
  EXPECT_GT(RegionRms(*ff, s.truth, true), 1.5 * moving_none);
  EXPECT_GT(RegionRms(*fa, s.truth, true), moving_none);
  EXPECT_LE(RegionRms(*fm, s.truth, true), 1.0 * moving_none + 0.01);
  EXPECT_LT(RegionRms(*fm, s.truth, false), 0.25 * rigid_none);
  EXPECT_LT(RegionRms(*fm, s.truth, false), 1.3 * RegionRms(*ff, s.truth, false));
}

// Keeping the whole window at the sequence ends: the first and last frames of a static
// sequence get as much averaging as the middle ones.
TEST(MotionAdaptiveFilter, FullWindowAtTheEnds) {
  const Synthetic s = MakeMaps(16, 1.0);
  SpatioTemporalFilterOptions cut, whole;
  cut.adaptive = whole.adaptive = false;
  cut.spatial_size = whole.spatial_size = 0;
  whole.full_window_at_ends = true;
  Result<std::vector<DisplacementMap>> fc = FilterSequence(s.noisy, cut);
  Result<std::vector<DisplacementMap>> fw = FilterSequence(s.noisy, whole);
  ASSERT_TRUE(fc.ok() && fw.ok());
  const std::vector<DisplacementMap> first_c = {(*fc)[0]}, first_w = {(*fw)[0]},
                                     first_t = {s.truth[0]};
  // 6 frames (cut) against 11: sqrt(11 / 6) ~ 1.35 less noise on the static part.
  EXPECT_LT(RegionRms(first_w, first_t, false), RegionRms(first_c, first_t, false) / 1.2);
}

TEST(MotionAdaptiveFilter, ExactInputStaysExactAndBadOptionsFail) {
  const Synthetic s = MakeMaps(6, 0.0);
  Result<std::vector<DisplacementMap>> f =
      FilterSequence(s.noisy, DenoiseOptions::MotionAdaptiveShape());
  ASSERT_TRUE(f.ok());
  EXPECT_LT(RegionRms(*f, s.truth, true), 0.05);
  EXPECT_LT(RegionRms(*f, s.truth, false), 0.05);
  SpatioTemporalFilterOptions bad = DenoiseOptions::MotionAdaptiveShape();
  bad.range_sigmas = 0;
  EXPECT_FALSE(bad.Validate().ok());
  bad = DenoiseOptions::MotionAdaptiveShape();
  bad.noise_mm = -1;
  EXPECT_FALSE(FilterSequence(s.noisy, bad).ok());
}

// Textures: a smooth static pattern with a square that jumps between two positions and
// changes colour (the moving region), Gaussian noise of 8 grey levels.
struct Textures {
  std::vector<TextureMap> noisy, truth;
  std::vector<uint8_t> moving;  // one per pixel
};
Textures MakeTextures(int frames, double noise, uint32_t seed = 5) {
  const int w = 64, h = 64;
  std::mt19937 rng(seed);
  std::normal_distribution<double> n(0.0, noise);
  Textures s;
  s.moving.assign(static_cast<size_t>(w) * h, 0);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      if (y >= 36 && y < 60 && x >= 8 && x < 56) s.moving[static_cast<size_t>(y) * w + x] = 1;
  for (int t = 0; t < frames; ++t) {
    TextureMap truth(w, h);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        uint8_t* p = truth.At(x, y);
        p[0] = static_cast<uint8_t>(120 + 60 * std::sin(0.1 * x));
        p[1] = static_cast<uint8_t>(100 + 50 * std::cos(0.13 * y));
        p[2] = 90;
        const int x0 = 8 + (t % 3) * 12;  // the square moves every frame
        if (y >= 40 && y < 56 && x >= x0 && x < x0 + 20) {
          p[0] = static_cast<uint8_t>(40 + 30 * (t % 2));
          p[1] = 30;
          p[2] = 200;
        }
      }
    TextureMap noisy = truth;
    for (uint8_t& v : noisy.pixels)
      v = static_cast<uint8_t>(std::clamp(std::lround(v + n(rng)), 0L, 255L));
    s.truth.push_back(truth);
    s.noisy.push_back(noisy);
  }
  return s;
}

double Psnr(const std::vector<TextureMap>& a, const std::vector<TextureMap>& b,
            const std::vector<uint8_t>& mask) {
  ImageError e;
  for (size_t t = 0; t < a.size(); ++t) e.Add(a[t], b[t], mask);
  return e.psnr_db();
}

TEST(TextureFilter, GainsOnStaticTextureAndLosesNothingWhereItMoves) {
  const Textures s = MakeTextures(20, 8.0);
  Result<std::vector<TextureMap>> f = FilterTextureSequence(s.noisy, TextureFilterOptions{});
  ASSERT_TRUE(f.ok());
  std::vector<uint8_t> still(s.moving.size());
  for (size_t k = 0; k < still.size(); ++k) still[k] = !s.moving[k];
  const double still_before = Psnr(s.noisy, s.truth, still);
  const double moving_before = Psnr(s.noisy, s.truth, s.moving);
  EXPECT_NEAR(still_before, 30.0, 0.5);  // 20 log10(255 / 8) = 30.07 dB
  EXPECT_GT(Psnr(*f, s.truth, still), still_before + 7.0);
  EXPECT_GE(Psnr(*f, s.truth, s.moving), moving_before - 0.1);
  // A plain temporal mean over the same window blurs the moving square badly.
  TextureFilterOptions plain;
  plain.range_sigmas = 20;
  plain.guide_noise = 255;
  Result<std::vector<TextureMap>> p = FilterTextureSequence(s.noisy, plain);
  ASSERT_TRUE(p.ok());
  EXPECT_LT(Psnr(*p, s.truth, s.moving), moving_before - 5.0);
}

TEST(TextureFilter, BadInputFails) {
  EXPECT_FALSE(FilterTextureSequence({}, TextureFilterOptions{}).ok());
  EXPECT_FALSE(FilterTextureSequence({TextureMap(4, 4), TextureMap(5, 4)}, {}).ok());
  TextureFilterOptions bad;
  bad.guide_radius = 9;
  EXPECT_FALSE(FilterTextureSequence({TextureMap(4, 4)}, bad).ok());
  Result<std::vector<TextureMap>> one = FilterTextureSequence({TextureMap(4, 4)}, {});
  ASSERT_TRUE(one.ok());
  EXPECT_EQ(one->size(), 1u);
}

// The streaming Denoiser: frames come out in order after lookahead_frames pushes, all of them
// after Flush, and reduce the noise on the static part (maps and textures) while the moving
// region is not made worse.
TEST(Denoiser, StreamsWithItsLatencyAndDenoises) {
  const Synthetic maps = MakeMaps(20, 0.5);
  const Textures textures = MakeTextures(20, 8.0);
  for (int lookahead : {0, 3}) {
    DenoiseOptions o;
    o.lookahead_frames = lookahead;
    Denoiser d(o);
    ASSERT_TRUE(d.Init().ok());
    EXPECT_EQ(d.latency_frames(), lookahead);
    std::vector<DisplacementMap> out_maps;
    std::vector<TextureMap> out_textures;
    for (size_t t = 0; t < maps.noisy.size(); ++t) {
      Result<std::vector<DenoiseFrame>> ready =
          d.Push(DenoiseFrame{maps.noisy[t], textures.noisy[t]});
      ASSERT_TRUE(ready.ok());
      EXPECT_EQ(ready->size(), t < static_cast<size_t>(lookahead) ? 0u : 1u);
      for (DenoiseFrame& f : *ready) {
        out_maps.push_back(std::move(f.map));
        out_textures.push_back(std::move(f.texture));
      }
    }
    Result<std::vector<DenoiseFrame>> rest = d.Flush();
    ASSERT_TRUE(rest.ok());
    EXPECT_EQ(rest->size(), static_cast<size_t>(lookahead));
    for (DenoiseFrame& f : *rest) {
      out_maps.push_back(std::move(f.map));
      out_textures.push_back(std::move(f.texture));
    }
    ASSERT_EQ(out_maps.size(), maps.noisy.size());
    EXPECT_LE(RegionRms(out_maps, maps.truth, true), RegionRms(maps.noisy, maps.truth, true) + 0.01)
        << lookahead;
    EXPECT_LT(RegionRms(out_maps, maps.truth, false),
              0.35 * RegionRms(maps.noisy, maps.truth, false))
        << lookahead;
    std::vector<uint8_t> still(textures.moving.size());
    for (size_t k = 0; k < still.size(); ++k) still[k] = !textures.moving[k];
    EXPECT_GT(Psnr(out_textures, textures.truth, still),
              Psnr(textures.noisy, textures.truth, still) + 6.0)
        << lookahead;
    EXPECT_GE(Psnr(out_textures, textures.truth, textures.moving),
              Psnr(textures.noisy, textures.truth, textures.moving) - 0.1)
        << lookahead;
  }
}

TEST(Denoiser, RejectsBadUse) {
  Denoiser uninitialised;
  EXPECT_FALSE(uninitialised.Push(DenoiseFrame{DisplacementMap(8, 8), {}}).ok());
  DenoiseOptions o;
  o.lookahead_frames = 6;  // more than g / 2
  Denoiser too_late(o);
  EXPECT_FALSE(too_late.Init().ok());
  Denoiser d;
  ASSERT_TRUE(d.Init().ok());
  DisplacementMap m(8, 8);
  for (auto& v : m.mask) v = 1;
  ASSERT_TRUE(d.Push(DenoiseFrame{m, {}}).ok());
  EXPECT_FALSE(d.Push(DenoiseFrame{DisplacementMap(9, 8), {}}).ok());
  EXPECT_FALSE(DenoiseSequence({}, o).ok());
}

}  // namespace
}  // namespace facecast
