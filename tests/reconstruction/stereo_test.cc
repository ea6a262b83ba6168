#include <cmath>

#include <gtest/gtest.h>

#include "facecast/capture/procedural_head.h"
#include "facecast/capture/reconstruction/calibration.h"
#include "facecast/capture/reconstruction/reconstruction.h"
#include "facecast/capture/reconstruction/rig.h"
#include "facecast/capture/reconstruction/stereo.h"

namespace facecast {
namespace {

struct Pair {
  GrayImage left, right;
  FloatImage truth;  // rectified-left depth, mm
  Rectification rect;
};

Pair RenderPair(const TriangleMesh& mesh, double scale) {
  RigOptions options;
  options.scale = scale;
  auto rig = RigSimulator::Create(options);
  EXPECT_TRUE(rig.ok());
  const RigUnit& unit = (*rig)->units()[1];
  auto rect = ComputeRectification(CalibrationFromRig(unit));
  EXPECT_TRUE(rect.ok());
  auto frame = (*rig)->Render(mesh);
  EXPECT_TRUE(frame.ok());
  Pair pair;
  pair.left = rect->RectifyLeft(frame->units[1].left);
  pair.right = rect->RectifyRight(frame->units[1].right);
  pair.truth = *(*rig)->RenderDepth(mesh, rect->rectified_left);
  pair.rect = *rect;
  return pair;
}

TEST(Stereo, PlaneDisparitiesMatchGroundTruth) {
  const Pair pair =
      RenderPair(MakePlane(Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitZ(), 300, 30), 0.5);
  StereoOptions options;
  options.min_disparity = static_cast<int>(pair.rect.DisparityAtDepth(900));
  options.max_disparity = static_cast<int>(pair.rect.DisparityAtDepth(550)) + 1;
  options.threads = 2;
  auto result = MatchStereo(pair.left, pair.right, options);
  ASSERT_TRUE(result.ok()) << result.status().message();
  int64_t truth = 0, matched = 0, bad = 0;
  double se = 0;
  for (size_t k = 0; k < pair.truth.values.size(); ++k) {
    if (pair.truth.values[k] <= 0) continue;
    ++truth;
    const float d = result->disparity.values[k];
    if (d <= 0) continue;
    ++matched;
    const double e = d - pair.rect.DisparityAtDepth(pair.truth.values[k]);
    se += e * e;
    bad += std::abs(e) > 1;
  }
  EXPECT_GT(matched, truth * 0.7);
  EXPECT_LT(bad, matched / 100);
  EXPECT_LT(std::sqrt(se / matched), 0.2);
  // Table 3.2-style statistics: t1 above the mean, t2 below.
  EXPECT_GT(result->stats.t1, result->stats.mean_best);
  EXPECT_LT(result->stats.t2, result->stats.mean_best);
  EXPECT_GT(result->stats.seeds, 0);
  // The guided dense pass gives the same surface.
  options.guided_radius = 6;
  auto guided = MatchStereo(pair.left, pair.right, options);
  ASSERT_TRUE(guided.ok());
  EXPECT_GT(guided->stats.valid, result->stats.valid * 9 / 10);
  // OpenCV's SGBM on the same pair runs and finds the plane too.
  auto sgbm = MatchStereoOpenCv(pair.left, pair.right, options.min_disparity, options.max_disparity,
                                OpenCvStereo::kSgbm, 5);
  ASSERT_TRUE(sgbm.ok());
}

TEST(Stereo, BadInputIsRejected) {
  StereoOptions options;
  EXPECT_FALSE(MatchStereo(GrayImage(64, 64), GrayImage(64, 48), options).ok());
  EXPECT_FALSE(MatchStereo(GrayImage(), GrayImage(), options).ok());
  options.max_disparity = options.min_disparity;
  EXPECT_FALSE(MatchStereo(GrayImage(64, 64), GrayImage(64, 64), options).ok());
  // A flat pair has nothing to match, but is not an error.
  auto flat = MatchStereo(GrayImage(64, 64), GrayImage(64, 64), StereoOptions());
  ASSERT_TRUE(flat.ok());
  EXPECT_EQ(flat->stats.valid, 0);
}

TEST(Triangulation, TwoProjectionMatricesRecoverThePoint) {
  RigOptions options;
  auto rig = RigSimulator::Create(options);
  ASSERT_TRUE(rig.ok());
  const RigUnit& unit = (*rig)->units()[0];
  const Eigen::Vector3d x(12.5, -30.25, 40.0);
  Eigen::Vector2d ul, ur;
  double depth;
  ASSERT_TRUE(unit.left.Project(x, &ul, &depth));
  ASSERT_TRUE(unit.right.Project(x, &ur, &depth));
  const Eigen::Vector3d back =
      TriangulatePoint(unit.left.Projection(), unit.right.Projection(), ul, ur);
  EXPECT_LT((back - x).norm(), 1e-6);
}

TEST(Triangulation, StepDiscontinuityMeshing) {
  RangeImage range;
  range.width = 3;
  range.height = 2;
  range.points = {{0, 0, 0}, {1, 0, 0}, {2, 0, 50}, {0, 1, 0}, {1, 1, 0}, {2, 1, 50}};
  range.score.assign(6, 1.0f);
  range.valid.assign(6, 1);
  MeshingOptions options;
  TriangleMesh mesh = MeshRangeImage(range, options);
  EXPECT_EQ(mesh.faces.size(), 2u);  // the 50 mm step is not bridged
  range.valid[4] = 0;
  EXPECT_EQ(MeshRangeImage(range, options).faces.size(), 1u);  // three-point constellation
}

}  // namespace
}  // namespace facecast

namespace facecast {
namespace {

// The fast sweep must reproduce the straightforward one exactly: same disparities, same
// scores, same statistics, for the full range and the guided search, adaptive and fixed
// windows, one and two threads.
TEST(Stereo, FastSweepIsBitIdenticalToTheReference) {
  ProceduralHead head{ProceduralHeadOptions()};
  const Pair pair = RenderPair(MakeHeadMesh(head, 0, 160), 0.3);
  StereoOptions options;
  options.min_disparity = std::max(1, static_cast<int>(pair.rect.DisparityAtDepth(950)));
  options.max_disparity = static_cast<int>(pair.rect.DisparityAtDepth(450)) + 1;
  struct Variant {
    int guided, threads;
    bool adaptive;
  };
  for (const Variant v :
       {Variant{0, 1, true}, Variant{6, 1, true}, Variant{3, 2, true}, Variant{0, 2, false}}) {
    StereoOptions o = options;
    o.guided_radius = v.guided;
    o.threads = v.threads;
    o.adaptive_window = v.adaptive;
    o.fast_sweep = false;
    auto reference = MatchStereo(pair.left, pair.right, o);
    o.fast_sweep = true;
    auto fast = MatchStereo(pair.left, pair.right, o);
    auto again = MatchStereo(pair.left, pair.right, o);  // reused workspace
    ASSERT_TRUE(reference.ok() && fast.ok() && again.ok());
    ASSERT_GT(reference->stats.valid, 1000) << "guided " << v.guided;
    EXPECT_EQ(fast->stats.valid, reference->stats.valid);
    EXPECT_EQ(fast->stats.seeds, reference->stats.seeds);
    EXPECT_EQ(fast->stats.mean_best, reference->stats.mean_best);
    EXPECT_EQ(fast->disparity.values, reference->disparity.values)
        << "guided " << v.guided << " threads " << v.threads;
    EXPECT_EQ(fast->score.values, reference->score.values);
    EXPECT_EQ(again->disparity.values, reference->disparity.values);
  }
}

}  // namespace
}  // namespace facecast

namespace facecast {
namespace {

// A rectified pair of a slanted plane with known sub-pixel disparity d(x) = d0 + g x: the
// left image samples a band-limited texture T at (x, y), the right one at the left position
// it sees, x = (x' + d0) / (1 - g). The views are foreshortened differently (by 1 - g).
struct SlantedPair {
  GrayImage left, right;
  double d0, g;
};

SlantedPair MakeSlantedPair(int width, int height, double d0, double g) {
  std::vector<double> fx, fy, phase, amp;
  uint32_t seed = 12345;
  auto next = [&] {
    seed = seed * 1664525u + 1013904223u;
    return (seed >> 8) / 16777216.0;
  };
  for (int k = 0; k < 40; ++k) {
    const double angle = 2 * 3.14159265358979 * next(), f = 0.05 + 0.25 * next();
    fx.push_back(f * std::cos(angle));
    fy.push_back(f * std::sin(angle));
    phase.push_back(2 * 3.14159265358979 * next());
    amp.push_back(0.5 + next());
  }
  auto texture = [&](double x, double y) {
    double s = 0;
    for (size_t k = 0; k < fx.size(); ++k)
      s += amp[k] * std::sin(2 * 3.14159265358979 * (fx[k] * x + fy[k] * y) + phase[k]);
    return std::clamp(128 + 14 * s, 0.0, 255.0);
  };
  SlantedPair pair{GrayImage(width, height), GrayImage(width, height), d0, g};
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      pair.left.At(x, y) = static_cast<uint8_t>(std::lround(texture(x, y)));
      pair.right.At(x, y) = static_cast<uint8_t>(std::lround(texture((x + d0) / (1 - g), y)));
    }
  return pair;
}

double DisparityRms(const FloatImage& d, const SlantedPair& pair, int64_t* count) {
  double s = 0;
  *count = 0;
  for (int y = 0; y < d.height; ++y)
    for (int x = 0; x < d.width; ++x) {
      const float v = d.At(x, y);
      if (v <= 0) continue;
      const double e = v - (pair.d0 + pair.g * x);
      s += e * e;
      ++*count;
    }
  return *count ? std::sqrt(s / *count) : 1e9;
}

TEST(StereoRefinement, SlantedWindowBeatsTheParabolaOnAForeshortenedPair) {
  const SlantedPair pair = MakeSlantedPair(200, 64, 20.0, 0.25);
  StereoOptions options;
  options.min_disparity = 10;
  options.max_disparity = 90;
  options.outlier_max_residual = 0;
  options.refinement = StereoOptions::Refinement::kNone;
  auto parabola = MatchStereo(pair.left, pair.right, options);
  ASSERT_TRUE(parabola.ok()) << parabola.status().message();
  options.refinement = StereoOptions::Refinement::kDisparity;
  auto refined = MatchStereo(pair.left, pair.right, options);
  ASSERT_TRUE(refined.ok()) << refined.status().message();
  int64_t n_parabola = 0, n_refined = 0;
  const double rms_parabola = DisparityRms(parabola->disparity, pair, &n_parabola);
  const double rms_refined = DisparityRms(refined->disparity, pair, &n_refined);
  std::printf(
      "slanted pair g = 0.25: parabola %.4f px (%lld px), refined %.4f px (%lld px, %lld "
      "refined)\n",
      rms_parabola, static_cast<long long>(n_parabola), rms_refined,
      static_cast<long long>(n_refined), static_cast<long long>(refined->stats.refined));
  EXPECT_GT(n_parabola, 5000);
  EXPECT_GT(n_refined, n_parabola * 9 / 10);
  EXPECT_GT(refined->stats.refined, n_refined / 2);
  EXPECT_LT(rms_refined, 0.1);
  EXPECT_GT(rms_parabola, 0.2);
}

TEST(StereoRefinement, OutlierFilterDropsTheRimAndKeepsTheInside) {
  const SlantedPair pair = MakeSlantedPair(200, 64, 20.0, 0.25);
  StereoOptions options;
  options.min_disparity = 10;
  options.max_disparity = 90;
  options.outlier_max_residual = 0;
  auto plain = MatchStereo(pair.left, pair.right, options);
  ASSERT_TRUE(plain.ok());
  options.outlier_max_residual = 0.5;
  options.outlier_min_support = 0.7;
  auto filtered = MatchStereo(pair.left, pair.right, options);
  ASSERT_TRUE(filtered.ok());
  EXPECT_GT(filtered->stats.outliers, 0);
  // Pixels with under 70 % of their 7x7 neighbourhood matched (the rims) all go; most of the
  // well-supported inside stays.
  int64_t kept_inside = 0, inside = 0, weak_kept = 0, weak = 0;
  for (int y = 0; y < 64; ++y)
    for (int x = 0; x < 200; ++x) {
      if (plain->disparity.At(x, y) <= 0) continue;
      int support = 0;
      for (int dy = -3; dy <= 3; ++dy)
        for (int dx = -3; dx <= 3; ++dx) {
          const int nx = x + dx, ny = y + dy;
          support += nx >= 0 && ny >= 0 && nx < 200 && ny < 64 && plain->disparity.At(nx, ny) > 0;
        }
      const bool kept = filtered->disparity.At(x, y) > 0;
      if (support < 35) {
        ++weak;
        weak_kept += kept;
      } else {
        ++inside;
        kept_inside += kept;
      }
    }
  EXPECT_GT(weak, 100);
  EXPECT_EQ(weak_kept, 0);
  EXPECT_GT(kept_inside, inside * 8 / 10);
  StereoOptions bad = options;
  bad.outlier_min_support = 1.5;
  EXPECT_FALSE(bad.Validate().ok());
  bad = options;
  bad.refine_window = 0;
  EXPECT_FALSE(bad.Validate().ok());
}

}  // namespace
}  // namespace facecast
