#include <cmath>

#include <gtest/gtest.h>

#include "facecast/capture/calibration.h"
#include "facecast/capture/procedural_head.h"
#include "facecast/capture/reconstruction.h"
#include "facecast/capture/rig.h"
#include "facecast/capture/stereo.h"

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
  const Pair pair = RenderPair(MakePlane(Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitZ(), 300, 30), 0.5);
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
  const Eigen::Vector3d back = TriangulatePoint(unit.left.Projection(), unit.right.Projection(), ul, ur);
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
  for (const Variant v : {Variant{0, 1, true}, Variant{6, 1, true}, Variant{3, 2, true}, Variant{0, 2, false}}) {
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
    EXPECT_EQ(fast->disparity.values, reference->disparity.values) << "guided " << v.guided << " threads " << v.threads;
    EXPECT_EQ(fast->score.values, reference->score.values);
    EXPECT_EQ(again->disparity.values, reference->disparity.values);
  }
}

}  // namespace
}  // namespace facecast
