// The thesis's matching steps in isolation (§3.3.4-3.3.7), each switched off on a crafted pair
// with known disparities, must change the result in the expected direction: the ordering and
// mutual constraints remove matches in the half-occluded band, the neighbourhood consistency
// resolves a repetitive texture that the plain best match gets wrong, the adaptive window of
// Table 3.1 follows the disparity gradient, and the face-capture steps (silhouette filter, largest
// component) drop what they should. Also the bounds on t1 where mean + sigma is not
// meaningful.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <vector>

#include <gtest/gtest.h>

#include "facecast/capture/reconstruction/stereo.h"

namespace facecast {
namespace {

// Band-limited value noise: a hashed lattice with cell `cell` px, bilinear in between, so that
// it can be sampled at the sub-pixel positions the right view sees.
double Lattice(int i, int j, uint32_t seed) {
  uint32_t h = static_cast<uint32_t>(i) * 73856093u ^ static_cast<uint32_t>(j) * 19349663u ^
               seed * 83492791u;
  h ^= h >> 13;
  h *= 0x5bd1e995u;
  h ^= h >> 15;
  return (h & 0xffff) / 65535.0;
}

double Noise(double x, double y, double cell, uint32_t seed) {
  const double u = x / cell, v = y / cell;
  const int i = static_cast<int>(std::floor(u)), j = static_cast<int>(std::floor(v));
  const double fu = u - i, fv = v - j;
  const double a = Lattice(i, j, seed), b = Lattice(i + 1, j, seed), c = Lattice(i, j + 1, seed),
               d = Lattice(i + 1, j + 1, seed);
  return (a * (1 - fu) + b * fu) * (1 - fv) + (c * (1 - fu) + d * fu) * fv;
}

// A layered scene in left-image coordinates: a slanted background d = bg0 + bg_g x and
// fronto-parallel boxes in front of it, each with its own texture (or flat grey).
struct Box {
  int x0, x1, y0, y1;
  double d;
  uint32_t seed;
};
struct Scene {
  int width = 240, height = 120;
  double bg0 = 12, bg_g = 0.05;
  bool bg_textured = true;
  int periodic_x0 = 0, periodic_x1 = 0;  // background columns with a texture periodic in x
  double period = 13;
  double noise = 60;          // sensor noise per view, grey levels peak to peak
  double periodic_noise = 4;  // the same in the periodic band (all its aliases score high)
  std::vector<Box> boxes;
};

double BackgroundTexture(const Scene& s, double x, double y) {
  if (!s.bg_textured) return 128;
  if (x >= s.periodic_x0 && x < s.periodic_x1)
    return 40 + 170 * Noise(std::fmod(x - s.periodic_x0, s.period), y, 1.5, 7);
  return 40 + 170 * Noise(x, y, 1.5, 1);
}

struct Crafted {
  GrayImage left, right;
  FloatImage truth;               // px, 0 where occluded in the right view
  std::vector<uint8_t> occluded;  // left pixels the right camera does not see
};

Crafted Render(const Scene& s) {
  Crafted c{GrayImage(s.width, s.height), GrayImage(s.width, s.height),
            FloatImage(s.width, s.height),
            std::vector<uint8_t>(static_cast<size_t>(s.width) * s.height, 0)};
  // Small independent sensor noise per view, deterministic.
  // Sensor noise at a pixel that sees the background at left position xb (or a box: xb < 0).
  auto sensor = [&](int x, int y, uint32_t view, double xb) {
    const bool quiet = xb >= s.periodic_x0 && xb < s.periodic_x1;
    return (quiet ? s.periodic_noise : s.noise) * (Lattice(x, y, 100 + view) - 0.5);
  };
  auto front = [&](double xl, int y) -> const Box* {  // the box a left position lies on
    const Box* hit = nullptr;
    for (const Box& b : s.boxes)
      if (xl >= b.x0 && xl < b.x1 && y >= b.y0 && y < b.y1 && (!hit || b.d > hit->d)) hit = &b;
    return hit;
  };
  auto shade = [&](const Box* b, double xl, int y) {
    return b ? 40 + 170 * Noise(xl, y, 1.5, b->seed) : BackgroundTexture(s, xl, y);
  };
  for (int y = 0; y < s.height; ++y)
    for (int x = 0; x < s.width; ++x) {
      const Box* b = front(x, y);
      c.left.At(x, y) = static_cast<uint8_t>(
          std::clamp(std::lround(shade(b, x, y) + sensor(x, y, 0, b ? -1.0 : x)), 0L, 255L));
      const double d = b ? b->d : s.bg0 + s.bg_g * x;
      // Visible in the right view unless a nearer box covers its right position.
      bool hidden = false;
      for (const Box& o : s.boxes)
        if (o.d > d + 0.5 && y >= o.y0 && y < o.y1 && x - d + o.d >= o.x0 && x - d + o.d < o.x1)
          hidden = true;
      c.occluded[static_cast<size_t>(y) * s.width + x] = hidden;
      c.truth.At(x, y) = hidden ? 0.0f : static_cast<float>(d);
    }
  for (int y = 0; y < s.height; ++y)
    for (int xr = 0; xr < s.width; ++xr) {
      // The nearest surface seen at xr: boxes first (largest disparity), then the background.
      const Box* hit = nullptr;
      for (const Box& o : s.boxes)
        if (y >= o.y0 && y < o.y1 && xr + o.d >= o.x0 && xr + o.d < o.x1 && (!hit || o.d > hit->d))
          hit = &o;
      const double xb = hit ? -1.0 : (xr + s.bg0) / (1 - s.bg_g);
      const double v = hit ? shade(hit, xr + hit->d, y) : BackgroundTexture(s, xb, y);
      c.right.At(xr, y) =
          static_cast<uint8_t>(std::clamp(std::lround(v + sensor(xr, y, 1, xb)), 0L, 255L));
    }
  return c;
}

// Matched pixels, and the wrong ones among them: off by > 1 px, or in the half-occluded band
// (where no match is right).
struct Errors {
  int64_t matched = 0, wrong = 0, occluded_matched = 0;
};
Errors Count(const FloatImage& d, const Crafted& c, int x0 = 0, int x1 = 1 << 30) {
  Errors e;
  for (int y = 0; y < d.height; ++y)
    for (int x = std::max(0, x0); x < std::min(d.width, x1); ++x) {
      const float v = d.At(x, y);
      if (v <= 0) continue;
      ++e.matched;
      if (c.occluded[static_cast<size_t>(y) * d.width + x]) {
        ++e.wrong;
        ++e.occluded_matched;
      } else if (std::abs(v - c.truth.At(x, y)) > 1) {
        ++e.wrong;
      }
    }
  return e;
}

// The thesis's steps only: no face-capture post-processing, no outlier filter.
StereoOptions Thesis() {
  StereoOptions o;
  o.min_disparity = 4;
  o.max_disparity = 52;
  o.closing_size = 0;
  o.erosion_size = 0;
  o.largest_component = false;
  o.outlier_max_residual = 0;
  o.threads = 2;
  return o;
}

Scene BoxScene() {
  Scene s;
  s.boxes.push_back({90, 150, 30, 90, 40, 11});
  return s;
}

StereoResult Match(const Crafted& c, const StereoOptions& o) {
  Result<StereoResult> r = MatchStereo(c.left, c.right, o);
  EXPECT_TRUE(r.ok()) << r.status().message();
  return r.ok() ? std::move(*r) : StereoResult{};
}

TEST(StereoSteps, MutualConstraintRemovesHalfOccludedMatches) {
  const Crafted c = Render(BoxScene());
  StereoOptions o = Thesis();
  // The plain best match above t2: with the neighbourhood consistency the half-occluded band
  // gets no seed and is never reached, so that the mutual check has nothing left to remove.
  o.neighbourhood_consistency = false;
  const Errors on = Count(Match(c, o).disparity, c);
  o.mutual_tolerance = -1;
  const Errors off = Count(Match(c, o).disparity, c);
  std::printf("mutual on: %lld matched, %lld wrong (%lld occluded); off: %lld, %lld (%lld)\n",
              static_cast<long long>(on.matched), static_cast<long long>(on.wrong),
              static_cast<long long>(on.occluded_matched), static_cast<long long>(off.matched),
              static_cast<long long>(off.wrong), static_cast<long long>(off.occluded_matched));
  EXPECT_GT(on.matched, 15000);
  EXPECT_GT(off.matched, on.matched);
  EXPECT_GT(off.wrong, on.wrong + 100);
  EXPECT_GT(off.occluded_matched, on.occluded_matched);
}

TEST(StereoSteps, OrderingConstraintRemovesCrossingMatches) {
  const Crafted c = Render(BoxScene());
  StereoOptions o = Thesis();
  o.neighbourhood_consistency = false;
  o.mutual_tolerance = -1;  // the occluded band's matches reach the ordering step
  const Errors on = Count(Match(c, o).disparity, c);
  o.ordering = false;
  const Errors off = Count(Match(c, o).disparity, c);
  std::printf("ordering on: %lld matched, %lld wrong (%lld occluded); off: %lld, %lld (%lld)\n",
              static_cast<long long>(on.matched), static_cast<long long>(on.wrong),
              static_cast<long long>(on.occluded_matched), static_cast<long long>(off.matched),
              static_cast<long long>(off.wrong), static_cast<long long>(off.occluded_matched));
  EXPECT_GT(off.matched, on.matched);
  EXPECT_GT(off.wrong, on.wrong);
  EXPECT_GT(off.occluded_matched, on.occluded_matched);
}

// Fig. 3.9b / 3.10: in a band whose texture repeats every 19 px (each pixel has several
// strong peaks, none of them a seed) the neighbourhood consistency resolves the pixels from
// their neighbours, and over the whole pair it gives more matches with fewer wrong ones than
// the plain best match above t2 (which the mutual check has to thin out there).
TEST(StereoSteps, NeighbourhoodConsistencyResolvesARepetitiveTexture) {
  Scene s = BoxScene();
  s.periodic_x0 = 10;
  s.periodic_x1 = 60;
  s.period = 19;
  const Crafted c = Render(s);
  StereoOptions o = Thesis();
  const StereoResult with = Match(c, o);
  o.neighbourhood_consistency = false;
  const StereoResult without = Match(c, o);
  const Errors on = Count(with.disparity, c, 16, 54), off = Count(without.disparity, c, 16, 54);
  const Errors all_on = Count(with.disparity, c), all_off = Count(without.disparity, c);
  std::printf(
      "repetitive band: consistency %lld matched, %lld wrong; plain best match %lld, %lld; "
      "whole pair %lld / %lld vs %lld / %lld; %lld seeds, %lld resolved; t1 %.3f t2 %.3f\n",
      static_cast<long long>(on.matched), static_cast<long long>(on.wrong),
      static_cast<long long>(off.matched), static_cast<long long>(off.wrong),
      static_cast<long long>(all_on.matched), static_cast<long long>(all_on.wrong),
      static_cast<long long>(all_off.matched), static_cast<long long>(all_off.wrong),
      static_cast<long long>(with.stats.seeds), static_cast<long long>(with.stats.resolved),
      with.stats.t1, with.stats.t2);
  EXPECT_GT(with.stats.resolved, with.stats.seeds);
  EXPECT_GT(on.matched, off.matched + off.matched / 5);
  EXPECT_LT(static_cast<double>(on.wrong) / static_cast<double>(on.matched),
            static_cast<double>(off.wrong) / static_cast<double>(off.matched));
  EXPECT_GT(all_on.matched, all_off.matched);
  EXPECT_LT(all_on.wrong, all_off.wrong);
}

// Table 3.1: the window half-size falls from w = 6 to w = 2 in equal steps of the disparity
// gradient g = |grad D| / g_max of the coarse pass (eq. 3.8): flat areas get the largest window,
// the box's depth edges smaller ones, and a smaller g_max shrinks more of them.
TEST(StereoSteps, AdaptiveWindowFollowsTheDisparityGradient) {
  const Crafted c = Render(BoxScene());
  StereoOptions o = Thesis();
  auto histogram = [&](const StereoOptions& options, int64_t* total, int64_t* small) {
    const StereoResult r = Match(c, options);
    *total = *small = 0;
    for (int w = 0; w < 16; ++w) *total += r.stats.window_histogram[w];
    for (int w = options.min_window; w < options.max_window; ++w)
      *small += r.stats.window_histogram[w];
    return std::vector<int>(r.stats.window_histogram, r.stats.window_histogram + 16);
  };
  int64_t total = 0, small = 0;
  const std::vector<int> h = histogram(o, &total, &small);
  std::printf("windows w = 2..6: %d %d %d %d %d of %lld matched px\n", h[2], h[3], h[4], h[5], h[6],
              static_cast<long long>(total));
  EXPECT_GT(h[6], total * 3 / 4);  // flat: the largest window
  EXPECT_GT(small, 500);           // depth edges: smaller ones
  EXPECT_GT(h[2], 0);              // the steepest: the smallest
  EXPECT_EQ(h[0] + h[1] + h[7], 0);
  // g_max of eq. 3.8-3.9 halved: the same jumps are steeper, more windows shrink.
  StereoOptions steep = o;
  steep.gradient_max = 0.5 * std::sqrt(2.0) * (o.max_disparity - o.min_disparity);
  int64_t total_steep = 0, small_steep = 0;
  histogram(steep, &total_steep, &small_steep);
  EXPECT_GT(small_steep, small + small / 4);
  // Switched off: every pixel uses the fixed window.
  o.adaptive_window = false;
  o.fixed_window = 4;
  int64_t total_fixed = 0, small_fixed = 0;
  const std::vector<int> hf = histogram(o, &total_fixed, &small_fixed);
  EXPECT_EQ(hf[4], total_fixed);
}

TEST(StereoSteps, SilhouetteFilterOnlyTrimsTheRims) {
  const Crafted c = Render(BoxScene());
  StereoOptions o = Thesis();
  const StereoResult off = Match(c, o);
  o.closing_size = 5;
  o.erosion_size = 3;
  const StereoResult on = Match(c, o);
  int64_t removed = 0, removed_inside = 0, added = 0;
  for (int y = 0; y < c.left.height; ++y)
    for (int x = 0; x < c.left.width; ++x) {
      const bool a = off.disparity.At(x, y) > 0, b = on.disparity.At(x, y) > 0;
      added += b && !a;
      if (!a || b) continue;
      ++removed;
      bool hole_near = false;  // an unmatched pixel (or the border) in the 3x3 neighbourhood
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const int nx = x + dx, ny = y + dy;
          if (nx < 0 || ny < 0 || nx >= c.left.width || ny >= c.left.height ||
              off.disparity.At(nx, ny) <= 0)
            hole_near = true;
        }
      removed_inside += !hole_near;
    }
  std::printf("silhouette filter: %lld px removed, %lld away from a hole\n",
              static_cast<long long>(removed), static_cast<long long>(removed_inside));
  EXPECT_GT(removed, 100);
  EXPECT_EQ(added, 0);
  EXPECT_EQ(removed_inside, 0);
}

TEST(StereoSteps, LargestComponentKeepsOneObject) {
  Scene s;
  s.bg_textured = false;  // flat grey: below min_texture, never matched
  s.boxes.push_back({30, 130, 20, 100, 30, 11});
  s.boxes.push_back({170, 210, 40, 80, 20, 12});
  const Crafted c = Render(s);
  StereoOptions o = Thesis();
  const StereoResult off = Match(c, o);
  o.largest_component = true;
  const StereoResult on = Match(c, o);
  const Errors big_off = Count(off.disparity, c, 30, 130),
               small_off = Count(off.disparity, c, 170, 210),
               big_on = Count(on.disparity, c, 30, 130),
               small_on = Count(on.disparity, c, 170, 210);
  std::printf("largest component: big box %lld -> %lld px, small box %lld -> %lld px\n",
              static_cast<long long>(big_off.matched), static_cast<long long>(big_on.matched),
              static_cast<long long>(small_off.matched), static_cast<long long>(small_on.matched));
  EXPECT_GT(small_off.matched, 40 * 40 / 2);
  EXPECT_EQ(small_on.matched, 0);
  EXPECT_GT(big_on.matched, big_off.matched * 9 / 10);
}

// The bounds on t1: a nearly noise-free, strongly textured pair has its best scores piled up
// near 1, mean + sigma above 1 (as on a photograph); the cap applies and is reported, and
// without it there is no seed. A noisy pair (the thesis's regime, Table 3.2) keeps
// t1 = mean + sigma exactly.
TEST(StereoSteps, ThresholdBoundsApplyOnlyWhereNeeded) {
  Scene clean = BoxScene();
  clean.noise = 2;
  const Crafted c = Render(clean);
  StereoOptions o = Thesis();
  const StereoResult bounded = Match(c, o);
  std::printf("clean pair: mean %.3f sigma %.3f, t1 %.3f (mean + sigma %.3f), %lld seeds\n",
              bounded.stats.mean_best, bounded.stats.sigma_best, bounded.stats.t1,
              bounded.stats.t1_thesis, static_cast<long long>(bounded.stats.seeds));
  EXPECT_GT(bounded.stats.t1_thesis, 1.0);
  EXPECT_TRUE(bounded.stats.t1_capped);
  EXPECT_LE(bounded.stats.t1, o.t1_max);
  EXPECT_GE(
      bounded.stats.seeds,
      static_cast<int64_t>(o.min_seed_fraction * static_cast<double>(bounded.stats.candidates)));
  EXPECT_GT(bounded.stats.valid, 15000);
  o.t1_max = 0.9999;  // as good as unbounded: NCC does not reach it
  o.min_seed_fraction = 0;
  const StereoResult unbounded = Match(c, o);
  EXPECT_LT(unbounded.stats.seeds, bounded.stats.seeds / 10);
  EXPECT_LT(unbounded.stats.valid, bounded.stats.valid / 2);
  Scene noisy = BoxScene();
  noisy.noise = 90;
  const StereoResult thesis = Match(Render(noisy), Thesis());
  std::printf("noisy pair: mean %.3f sigma %.3f, t1 %.3f, %lld seeds of %lld\n",
              thesis.stats.mean_best, thesis.stats.sigma_best, thesis.stats.t1,
              static_cast<long long>(thesis.stats.seeds),
              static_cast<long long>(thesis.stats.candidates));
  EXPECT_FALSE(thesis.stats.t1_capped);
  EXPECT_FALSE(thesis.stats.t1_lowered);
  EXPECT_DOUBLE_EQ(thesis.stats.t1, thesis.stats.t1_thesis);
  StereoOptions bad = Thesis();
  bad.t1_max = 1.0;
  EXPECT_FALSE(bad.Validate().ok());
  bad = Thesis();
  bad.min_seed_fraction = -0.1;
  EXPECT_FALSE(bad.Validate().ok());
}

}  // namespace
}  // namespace facecast
