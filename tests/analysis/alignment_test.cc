// Tests of the non-rigid alignment (thesis §5.3): block matching on texture and shape
// (eq. 5.8), the eccentricity weights (eq. 5.9-5.12) and the recursive sequence alignment.
#include <gtest/gtest.h>

#include <cmath>

#include "facecast/capture/analysis/alignment.h"

namespace facecast {
namespace {

constexpr int kSize = 128;  // texture and map side; the search radius scales to 20 * 128/512 = 5

// Smooth, non-periodic texture and shape; (sx, sy) moves the content by that many px.
double TextureValue(double x, double y) {
  return 128 + 50 * std::sin(0.23 * x + 0.05 * y) * std::cos(0.19 * y - 0.03 * x) +
         30 * std::sin(0.071 * x * 0.9 + 0.113 * y);
}
double ShapeValue(double x, double y) {
  return 100 + 8 * std::exp(-((x - 64) * (x - 64) + (y - 90) * (y - 90)) / 300.0) +
         4 * std::sin(0.09 * x) * std::cos(0.07 * y);
}

struct Frame {
  TextureMap texture;
  DisplacementMap shape;
};
Frame MakeFrame(double sx, double sy, bool flat_texture = false) {
  Frame f{TextureMap(kSize, kSize), DisplacementMap(kSize, kSize)};
  for (int y = 0; y < kSize; ++y)
    for (int x = 0; x < kSize; ++x) {
      const double t = flat_texture ? 150 : TextureValue(x - sx, y - sy);
      uint8_t* p = f.texture.At(x, y);
      p[0] = p[1] = p[2] = static_cast<uint8_t>(std::clamp(std::lround(t), 0L, 255L));
      f.shape.distance_mm[f.shape.Index(x, y)] = ShapeValue(x - sx, y - sy);
      f.shape.mask[f.shape.Index(x, y)] = 1;
    }
  return f;
}

// Mean |F - truth| over the interior of the default region (away from its edges, where the
// median filter and the clamped blocks see outside content).
double MeanError(const FlowField& f, double tu, double tv) {
  double sum = 0;
  int count = 0;
  for (int y = 74; y < 112; ++y)
    for (int x = 36; x < 92; ++x) {
      sum += std::hypot(f.dx[f.Index(x, y)] - tu, f.dy[f.Index(x, y)] - tv);
      ++count;
    }
  return sum / count;
}

TEST(Alignment, DefaultsAreTheThesisValues) {
  const AlignmentOptions o;
  EXPECT_EQ(o.texture_block, 5);
  EXPECT_EQ(o.shape_block, 25);
  EXPECT_EQ(o.search_radius, 20);
  EXPECT_TRUE(o.Validate().ok());
}

// Convention F_{p,q}: p(x) = q(x + F(x)). q is p's content moved by (3, -2).
TEST(Alignment, BlockMatchingRecoversATranslation) {
  const Frame p = MakeFrame(0, 0), q = MakeFrame(3, -2);
  Result<FlowField> f = EstimateFlow(p.texture, p.shape, q.texture, q.shape);
  ASSERT_TRUE(f.ok()) << f.status().message();
  EXPECT_LT(MeanError(*f, 3, -2), 0.2);
  // Outside the lower-face region the flow is zero.
  EXPECT_EQ(f->dx[f->Index(64, 10)], 0.f);
  // Sub-pixel refinement beats integer vectors on a fractional motion.
  const Frame q2 = MakeFrame(2.5, 1.5);
  AlignmentOptions block;  // block matching alone (the refinement would even out both)
  block.refinement = FlowRefinement::kNone;
  AlignmentOptions integer = block;
  integer.subpixel = false;
  Result<FlowField> fs = EstimateFlow(p.texture, p.shape, q2.texture, q2.shape, block);
  Result<FlowField> fi = EstimateFlow(p.texture, p.shape, q2.texture, q2.shape, integer);
  ASSERT_TRUE(fs.ok() && fi.ok());
  EXPECT_LT(MeanError(*fs, 2.5, 1.5), MeanError(*fi, 2.5, 1.5));
}

// Where the texture is uniform only shape can align (the chin of §5.3.1).
TEST(Alignment, ShapeAlignsWhereTextureIsUniform) {
  const Frame p = MakeFrame(0, 0, true), q = MakeFrame(-2, 3, true);
  AlignmentOptions texture_only;
  texture_only.use_shape = false;
  Result<FlowField> combined = EstimateFlow(p.texture, p.shape, q.texture, q.shape);
  Result<FlowField> texture = EstimateFlow(p.texture, p.shape, q.texture, q.shape, texture_only);
  ASSERT_TRUE(combined.ok() && texture.ok());
  EXPECT_LT(MeanError(*combined, -2, 3), 0.5);
  EXPECT_GT(MeanError(*texture, -2, 3), 2.0);  // uniform texture: no motion is found
}

// Eq. 5.9-5.10: a corner outweighs a straight edge of the same contrast (eccentricity).
TEST(Alignment, EccentricityWeightsPreferCornersToEdges) {
  TextureMap t(kSize, kSize);
  for (int y = 0; y < kSize; ++y)
    for (int x = 0; x < kSize; ++x) {
      const bool edge = x >= 40 && y >= 64;    // vertical edge at x = 40, rows 64..
      const bool corner = x >= 90 && y >= 90;  // corner at (90, 90)
      uint8_t* p = t.At(x, y);
      p[0] = p[1] = p[2] = (edge && x < 70) || corner ? 200 : 50;
    }
  const Frame shape = MakeFrame(0, 0);
  Result<AlignmentWeights> w = ComputeAlignmentWeights(t, shape.shape, {});
  ASSERT_TRUE(w.ok());
  const float on_edge = w->texture[static_cast<size_t>(80) * kSize + 40];
  const float at_corner = w->texture[static_cast<size_t>(90) * kSize + 90];
  EXPECT_GT(at_corner, 2 * on_edge);
  EXPECT_EQ(w->texture[static_cast<size_t>(10) * kSize + 10], 0.f);  // outside the region
}

// §5.3.3: recursive alignment with the final direct pass follows a motion that grows beyond
// what one direct search could reach (radius 5 px here), and the aligned frames match frame 0.
TEST(Alignment, RecursiveAlignmentFollowsLargeMotion) {
  std::vector<TextureMap> textures;
  std::vector<DisplacementMap> shapes;
  for (int t = 0; t < 5; ++t) {
    const Frame f = MakeFrame(0, 2.0 * t);  // 8 px by the last frame
    textures.push_back(f.texture);
    shapes.push_back(f.shape);
  }
  Result<SequenceAlignment> recursive = AlignSequence(textures, shapes);
  ASSERT_TRUE(recursive.ok()) << recursive.status().message();
  ASSERT_EQ(recursive->to_first.size(), 5u);
  // F_{t,0}: frame t's content is frame 0's moved down by 2t, so it points up by 2t.
  EXPECT_LT(MeanError(recursive->to_first[4], 0, -8), 0.3);
  SequenceAlignmentOptions direct;
  direct.recursive = false;
  direct.flow.refinement = FlowRefinement::kNone;  // the search radius alone limits it
  Result<SequenceAlignment> direct_only = AlignSequence(textures, shapes, direct);
  ASSERT_TRUE(direct_only.ok());
  EXPECT_GT(MeanError(direct_only->to_first[4], 0, -8), 2.0);
  // The aligned texture of the last frame matches frame 0 in the interior.
  double diff = 0;
  int count = 0;
  for (int y = 74; y < 100; ++y)
    for (int x = 36; x < 92; ++x) {
      diff += std::abs(recursive->textures[4].At(x, y)[0] - textures[0].At(x, y)[0]);
      ++count;
    }
  EXPECT_LT(diff / count, 3.0);
  ASSERT_EQ(recursive->displacements[4].width, kSize);
}

// The aperture problem of §5.3.1: on a straight horizontal edge (the lip line) a block sees
// no horizontal structure, so block matching cannot find the along-edge component of a
// diagonal motion; the variational refinement carries it in from the textured parts around.
TEST(Alignment, VariationalRefinementRecoversTheAlongEdgeComponent) {
  constexpr double kEdgeRow = 92, kBand = 12;  // uniform band around the edge, rows 80..104
  auto make = [&](double sx, double sy) {
    Frame f{TextureMap(kSize, kSize), DisplacementMap(kSize, kSize)};
    for (int y = 0; y < kSize; ++y)
      for (int x = 0; x < kSize; ++x) {
        const double xs = x - sx, ys = y - sy;
        const double t = std::abs(ys - kEdgeRow) < kBand
                             ? 70 + 120 / (1 + std::exp(-(ys - kEdgeRow) / 1.0))
                             : TextureValue(xs, ys);
        uint8_t* p = f.texture.At(x, y);
        p[0] = p[1] = p[2] = static_cast<uint8_t>(std::clamp(std::lround(t), 0L, 255L));
        f.shape.distance_mm[f.shape.Index(x, y)] = 100;  // flat: shape says nothing
        f.shape.mask[f.shape.Index(x, y)] = 1;
      }
    return f;
  };
  const Frame p = make(0, 0), q = make(2, 2);  // F_{p,q} = (2, 2)
  AlignmentOptions block;
  block.use_shape = false;
  block.refinement = FlowRefinement::kNone;
  AlignmentOptions refined = block;
  refined.refinement = FlowRefinement::kVariational;
  Result<FlowField> fb = EstimateFlow(p.texture, p.shape, q.texture, q.shape, block);
  Result<FlowField> fr = EstimateFlow(p.texture, p.shape, q.texture, q.shape, refined);
  ASSERT_TRUE(fb.ok() && fr.ok());
  // Mean error of each component on the edge (rows 90..94, columns 40..88).
  auto edge_error = [](const FlowField& f, bool horizontal) {
    double sum = 0;
    int count = 0;
    for (int y = 90; y <= 94; ++y)
      for (int x = 40; x < 88; ++x) {
        sum += std::abs((horizontal ? f.dx[f.Index(x, y)] : f.dy[f.Index(x, y)]) - 2.0);
        ++count;
      }
    return sum / count;
  };
  // Across the edge both are right; along it only the refinement is.
  EXPECT_LT(edge_error(*fb, false), 0.3);
  EXPECT_LT(edge_error(*fr, false), 0.3);
  EXPECT_GT(edge_error(*fb, true), 1.5);
  EXPECT_LT(edge_error(*fr, true), 0.3);
  // On the textured parts the refinement keeps the block-matching accuracy.
  EXPECT_LT(MeanError(*fr, 2, 2), 0.3);
}

TEST(Alignment, ThesisConfigurationIsSelectableAndOptionsAreChecked) {
  AlignmentOptions thesis;
  thesis.subpixel = false;
  thesis.median_size = 0;
  thesis.refinement = FlowRefinement::kNone;
  EXPECT_TRUE(thesis.Validate().ok());
  const Frame p = MakeFrame(0, 0), q = MakeFrame(3, -2);
  Result<FlowField> f = EstimateFlow(p.texture, p.shape, q.texture, q.shape, thesis);
  ASSERT_TRUE(f.ok());
  // Integer vectors only.
  for (int y = 74; y < 112; ++y)
    for (int x = 36; x < 92; ++x)
      ASSERT_EQ(f->dx[f->Index(x, y)], std::round(f->dx[f->Index(x, y)]));
  EXPECT_LT(MeanError(*f, 3, -2), 0.2);
  AlignmentOptions bad;
  bad.variational.smoothness = 0;
  EXPECT_FALSE(bad.Validate().ok());
  bad = {};
  bad.variational.levels = 0;
  EXPECT_FALSE(bad.Validate().ok());
  bad = {};
  bad.variational.median_size = 4;
  EXPECT_FALSE(bad.Validate().ok());
  bad = {};
  bad.use_texture = false;
  bad.variational.shape_weight = 0;
  EXPECT_FALSE(bad.Validate().ok());
  bad.refinement = FlowRefinement::kNone;  // block matching on shape alone is fine
  EXPECT_TRUE(bad.Validate().ok());
}

TEST(Alignment, BadInputFails) {
  const Frame f = MakeFrame(0, 0);
  EXPECT_FALSE(AlignSequence({f.texture}, {f.shape}).ok());  // one frame
  EXPECT_FALSE(AlignSequence({}, {}).ok());
  EXPECT_FALSE(AlignSequence({f.texture, f.texture}, {f.shape}).ok());
  EXPECT_FALSE(AlignSequence({f.texture, TextureMap(64, 64)}, {f.shape, f.shape}).ok());
  EXPECT_FALSE(EstimateFlow(TextureMap(), f.shape, f.texture, f.shape).ok());
  EXPECT_FALSE(EstimateFlow(f.texture, DisplacementMap(), f.texture, f.shape).ok());
  // All holes in the region: no shape to match.
  DisplacementMap holes(kSize, kSize);
  EXPECT_FALSE(EstimateFlow(f.texture, holes, f.texture, holes).ok());
  AlignmentOptions bad;
  bad.texture_block = 4;
  EXPECT_FALSE(EstimateFlow(f.texture, f.shape, f.texture, f.shape, bad).ok());
  bad = {};
  bad.region_top = 0.9;
  bad.region_bottom = 0.5;
  EXPECT_FALSE(EstimateFlow(f.texture, f.shape, f.texture, f.shape, bad).ok());
}

}  // namespace
}  // namespace facecast
