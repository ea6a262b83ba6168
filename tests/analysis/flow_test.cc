// Tests of the dense flow fields and warps (thesis §5.3.2): convention, backward warp,
// forward warp with bilinear gap filling, masks, composition, resizing and bad input.
#include <gtest/gtest.h>

#include <cmath>

#include "facecast/capture/analysis/flow.h"

namespace facecast {
namespace {

// A smooth test pattern: f(x, y), so exact values at any sub-pixel position are known.
double Pattern(double x, double y) {
  return 100 + 40 * std::sin(0.21 * x) + 30 * std::cos(0.17 * y);
}

ImageRgb8 PatternImage(int w, int h) {
  ImageRgb8 image(w, h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      uint8_t* p = image.At(x, y);
      p[0] = static_cast<uint8_t>(std::lround(Pattern(x, y)));
      p[1] = static_cast<uint8_t>(std::lround(Pattern(y, x)));
      p[2] = 77;
    }
  return image;
}

DisplacementMap PatternMap(int w, int h) {
  DisplacementMap map(w, h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      map.distance_mm[map.Index(x, y)] = Pattern(x, y);
      map.mask[map.Index(x, y)] = 1;
    }
  return map;
}

FlowField Constant(int w, int h, float u, float v) {
  FlowField f(w, h);
  std::fill(f.dx.begin(), f.dx.end(), u);
  std::fill(f.dy.begin(), f.dy.end(), v);
  return f;
}

TEST(Flow, ZeroFlowWarpsAreTheIdentity) {
  const ImageRgb8 image = PatternImage(40, 30);
  const DisplacementMap map = PatternMap(40, 30);
  const FlowField zero(40, 30);
  Result<ImageRgb8> back = BackwardWarp(image, zero);
  Result<ImageRgb8> fwd = ForwardWarp(image, zero);
  Result<DisplacementMap> back_map = BackwardWarp(map, zero);
  Result<DisplacementMap> fwd_map = ForwardWarp(map, zero);
  ASSERT_TRUE(back.ok() && fwd.ok() && back_map.ok() && fwd_map.ok());
  EXPECT_EQ(back->pixels, image.pixels);
  EXPECT_EQ(fwd->pixels, image.pixels);
  EXPECT_EQ(back_map->mask, map.mask);
  EXPECT_EQ(fwd_map->mask, map.mask);
  for (size_t k = 0; k < map.distance_mm.size(); ++k) {
    EXPECT_NEAR(back_map->distance_mm[k], map.distance_mm[k], 1e-12);
    EXPECT_NEAR(fwd_map->distance_mm[k], map.distance_mm[k], 1e-12);
  }
}

// Convention of eq. 5.6: I_p(x) = I_q(x + F_{p,q}(x)). With I_q(x) = f(x) and a constant flow
// (u, v), the backward warp of I_q gives f(x + u, y + v).
TEST(Flow, BackwardWarpSamplesTheTargetAtXPlusF) {
  const DisplacementMap q = PatternMap(50, 40);
  const FlowField f = Constant(50, 40, 2.25f, -1.5f);
  Result<DisplacementMap> p = BackwardWarp(q, f);
  ASSERT_TRUE(p.ok());
  double worst = 0;
  for (int y = 5; y < 35; ++y)
    for (int x = 5; x < 45; ++x) {
      ASSERT_TRUE(p->mask[p->Index(x, y)]);
      worst =
          std::max(worst, std::abs(p->distance_mm[p->Index(x, y)] - Pattern(x + 2.25, y - 1.5)));
    }
  // Bilinear interpolation error of the smooth pattern: |f''| h^2 / 8 ~ 40 * 0.21^2 / 8 = 0.22.
  EXPECT_LT(worst, 0.3);
}

// The forward warp moves the content of pixel x to x + F(x): an integer shift reproduces the
// source exactly, shifted, away from the border it uncovers.
TEST(Flow, ForwardWarpMovesContentAlongTheFlow) {
  const ImageRgb8 image = PatternImage(40, 30);
  Result<ImageRgb8> moved = ForwardWarp(image, Constant(40, 30, 3, 2));
  ASSERT_TRUE(moved.ok());
  for (int y = 2; y < 30; ++y)
    for (int x = 3; x < 40; ++x)
      for (int c = 0; c < 3; ++c) ASSERT_EQ(moved->At(x, y)[c], image.At(x - 3, y - 2)[c]);
}

// Forward and backward warps are inverse to each other for a smooth, invertible motion.
TEST(Flow, ForwardWarpWithFlowInvertsBackwardWarpOfTheInverseMotion) {
  const int w = 64, h = 48;
  const DisplacementMap map = PatternMap(w, h);
  // A smooth non-uniform motion: x -> x + s(x, y) with |grad s| < 1.
  FlowField f(w, h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      f.dx[f.Index(x, y)] = static_cast<float>(2.5 * std::sin(0.1 * y));
      f.dy[f.Index(x, y)] = static_cast<float>(1.5 * std::cos(0.08 * x));
    }
  Result<DisplacementMap> moved = ForwardWarp(map, f);
  ASSERT_TRUE(moved.ok());
  // moved(x + F(x)) = map(x): sample `moved` back at the landing points.
  Result<DisplacementMap> back = BackwardWarp(*moved, f);
  ASSERT_TRUE(back.ok());
  double sum = 0;
  int count = 0;
  for (int y = 6; y < h - 6; ++y)
    for (int x = 6; x < w - 6; ++x) {
      const size_t k = map.Index(x, y);
      ASSERT_TRUE(back->mask[k]);
      const double e = back->distance_mm[k] - map.distance_mm[k];
      sum += e * e;
      ++count;
    }
  EXPECT_LT(std::sqrt(sum / count), 0.5);
}

// A stretching motion leaves gaps between the landed pixels of a forward warp (fig. 5.23a);
// the filling interpolates them (fig. 5.23b): exact for a linear ramp.
TEST(Flow, ForwardWarpFillsStretchGapsByInterpolation) {
  const int w = 60, h = 10;
  DisplacementMap ramp(w, h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      ramp.distance_mm[ramp.Index(x, y)] = 10.0 * x;
      ramp.mask[ramp.Index(x, y)] = x < 20 ? 1 : 0;
    }
  // Stretch by 2.5 horizontally: x -> 2.5 x, so landings are 2.5 px apart.
  FlowField f(w, h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) f.dx[f.Index(x, y)] = static_cast<float>(1.5 * x);
  Result<DisplacementMap> moved = ForwardWarp(ramp, f);
  ASSERT_TRUE(moved.ok());
  for (int x = 0; x <= 47; ++x) {
    const size_t k = moved->Index(x, 5);
    ASSERT_TRUE(moved->mask[k]) << x;
    EXPECT_NEAR(moved->distance_mm[k], 10.0 * x / 2.5, 1e-6) << x;
  }
  // Nothing beyond the last measured source pixel (19 -> 47.5) is invented.
  for (int x = 49; x < w; ++x) EXPECT_FALSE(moved->mask[moved->Index(x, 5)]) << x;

  // A triangle stretched beyond max_edge_px is a tear and stays open (the gaps of fig. 5.23a).
  ForwardWarpOptions tear;
  tear.max_edge_px = 2;
  Result<DisplacementMap> torn = ForwardWarp(ramp, f, tear);
  ASSERT_TRUE(torn.ok());
  EXPECT_LT(torn->ValidCount(), moved->ValidCount() / 2);
}

// The forward warp respects the mask: a real hole of the source stays a hole.
TEST(Flow, ForwardWarpKeepsHolesOfTheMask) {
  DisplacementMap map = PatternMap(40, 40);
  for (int y = 15; y < 20; ++y)
    for (int x = 10; x < 14; ++x) map.mask[map.Index(x, y)] = 0;
  Result<DisplacementMap> moved = ForwardWarp(map, Constant(40, 40, 5, 0));
  ASSERT_TRUE(moved.ok());
  for (int y = 15; y < 20; ++y)
    for (int x = 15; x < 19; ++x) EXPECT_FALSE(moved->mask[moved->Index(x, y)]) << x << "," << y;
  EXPECT_TRUE(moved->mask[moved->Index(14, 17)]);
  EXPECT_TRUE(moved->mask[moved->Index(19, 17)]);
  // Backward warp likewise: no value is made up inside the hole.
  Result<DisplacementMap> pulled = BackwardWarp(map, Constant(40, 40, -5, 0));
  ASSERT_TRUE(pulled.ok());
  for (int y = 15; y < 20; ++y)
    for (int x = 15; x < 19; ++x) EXPECT_FALSE(pulled->mask[pulled->Index(x, y)]);
}

TEST(Flow, ComposeJoinsConsecutiveFlows) {
  const int w = 32, h = 32;
  FlowField ab(w, h), bc(w, h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      ab.dx[ab.Index(x, y)] = 1.0f;
      bc.dx[bc.Index(x, y)] = 0.1f * x;  // depends on position: composition must sample it
      bc.dy[bc.Index(x, y)] = -2.0f;
    }
  Result<FlowField> ac = ComposeFlows(ab, bc);
  ASSERT_TRUE(ac.ok());
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w - 2; ++x) {
      EXPECT_NEAR(ac->dx[ac->Index(x, y)], 1.0 + 0.1 * (x + 1), 1e-5);
      EXPECT_NEAR(ac->dy[ac->Index(x, y)], -2.0, 1e-6);
    }
  const FlowField half = ScaleFlow(bc, 0.5);
  EXPECT_FLOAT_EQ(half.dy[5], -1.0f);
}

TEST(Flow, ResizeScalesVectorsWithTheGrid) {
  FlowField f = Constant(64, 64, 4, -2);
  Result<FlowField> small = ResizeFlow(f, 32, 16);
  ASSERT_TRUE(small.ok());
  EXPECT_EQ(small->width, 32);
  EXPECT_EQ(small->height, 16);
  EXPECT_FLOAT_EQ(small->dx[small->Index(10, 10)], 2.0f);
  EXPECT_FLOAT_EQ(small->dy[small->Index(10, 10)], -0.5f);
}

TEST(Flow, BadInputFails) {
  const ImageRgb8 image = PatternImage(20, 20);
  EXPECT_FALSE(BackwardWarp(image, FlowField(10, 20)).ok());
  EXPECT_FALSE(ForwardWarp(image, FlowField(20, 10)).ok());
  EXPECT_FALSE(BackwardWarp(ImageRgb8(), FlowField()).ok());
  EXPECT_FALSE(ForwardWarp(DisplacementMap(), FlowField()).ok());
  FlowField nan_flow(20, 20);
  nan_flow.dx[3] = std::nanf("");
  EXPECT_FALSE(ForwardWarp(image, nan_flow).ok());
  FlowField wrong(20, 20);
  wrong.dy.pop_back();
  EXPECT_FALSE(wrong.Validate().ok());
  EXPECT_FALSE(ComposeFlows(FlowField(8, 8), FlowField(9, 8)).ok());
  EXPECT_FALSE(ResizeFlow(FlowField(8, 8), 0, 8).ok());
  ForwardWarpOptions bad;
  bad.max_edge_px = 0;
  EXPECT_FALSE(ForwardWarp(image, FlowField(20, 20), bad).ok());
  // Huge flows move everything off the grid: a complete image still comes back.
  Result<ImageRgb8> far = ForwardWarp(image, Constant(20, 20, 1e6f, -1e6f));
  ASSERT_TRUE(far.ok());
  EXPECT_EQ(far->pixels, image.pixels);
}

}  // namespace
}  // namespace facecast
