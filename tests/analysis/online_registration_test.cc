// Tests of the registration in the capture loop (OnlineRegistration): the procedural head,
// mapped exactly onto whatever ellipsoid the loop asks for (the stand-in for the rig's
// reconstruction), moves by a known rigid motion while its mouth opens; the estimated head
// pose must follow the true one and the maps measured on the registered ellipsoids must line
// up with frame 0 on the rigid part.
#include <gtest/gtest.h>

#include <cmath>

#include "facecast/capture/analysis/mesh_mapping.h"
#include "facecast/capture/analysis/online_registration.h"
#include "facecast/capture/analysis/registration.h"
#include "facecast/capture/procedural_head.h"

namespace facecast {
namespace {

constexpr double kDeg = 3.14159265358979323846 / 180;
constexpr int kSize = 96;

MapGeometry Geometry() {
  MapGeometry g;
  g.width = g.height = kSize;
  return g;
}

ProceduralHeadOptions HeadOptions() {
  ProceduralHeadOptions o;
  o.map = Geometry();
  return o;
}

// Frame t: 1.2 deg per frame about a tilted axis and (1.5, -0.8, 1.0) mm per frame.
Eigen::Isometry3d TrueMotion(int t) {
  Eigen::Isometry3d m = Eigen::Isometry3d::Identity();
  m.linear() = Eigen::AngleAxisd(1.2 * t * kDeg, Eigen::Vector3d(0.3, 1.0, 0.2).normalized())
                   .toRotationMatrix();
  m.translation() = Eigen::Vector3d(1.5, -0.8, 1.0) * t;
  return m;
}

// RMS of the displacement difference (mm) over the upper half of the map (the rigid part
// registration uses), over pixels measured in both; *compared receives their count.
double RigidRowsRms(const DisplacementMap& a, const DisplacementMap& b, int* compared) {
  double sum = 0;
  int n = 0;
  for (int j = 0; j < kSize / 2; ++j)
    for (int i = 0; i < kSize; ++i) {
      const size_t k = a.Index(i, j);
      if (!a.mask[k] || !b.mask[k]) continue;
      const double d = a.distance_mm[k] - b.distance_mm[k];
      sum += d * d;
      ++n;
    }
  *compared = n;
  return n ? std::sqrt(sum / n) : 0;
}

class OnlineRegistrationTest : public ::testing::Test {
 protected:
  OnlineRegistrationTest()
      : geometry_(Geometry()),
        head_(HeadOptions()),
        world_(Ellipsoid::AxisAligned(Eigen::Vector3d::Zero(), 100.0, geometry_.alpha)) {}
  // Frame t of the head mapped on `ellipsoid` (the mouth opens as t grows).
  DisplacementMap Capture(int t, const Ellipsoid& ellipsoid) const {
    Result<DisplacementMap> map =
        MapProceduralHead(head_, 0.15 * t, TrueMotion(t), ellipsoid, geometry_);
    EXPECT_TRUE(map.ok()) << map.status().message();
    return map.ok() ? *map : DisplacementMap();
  }
  MapGeometry geometry_;
  ProceduralHead head_;
  Ellipsoid world_;
};

TEST_F(OnlineRegistrationTest, PoseFollowsTheHeadAndMapsLineUpWithFrameZero) {
  OnlineRegistration loop(geometry_);
  const DisplacementMap first = Capture(0, world_);
  ASSERT_TRUE(loop.SetReference(first, world_).ok());
  for (int t = 1; t <= 6; ++t) {
    const Ellipsoid predicted = loop.predicted();
    Result<Ellipsoid> registered = loop.Register(Capture(t, predicted), predicted);
    ASSERT_TRUE(registered.ok()) << "frame " << t << ": " << registered.status().message();
    const DisplacementMap stabilised = Capture(t, *registered);
    ASSERT_TRUE(loop.Accept(stabilised).ok());
    // The head pose is T_{0,t}^-1, the true motion of frame t. 96² maps have 3.75 deg per
    // pixel: frame 1 (a plain ICP from frame 0's ellipsoid) is 0.21 deg / 0.04 mm off, and the
    // later frames stay within twice that (the eval at 200² is ten times closer).
    const Eigen::Isometry3d pose = loop.head_pose().ToIsometry();
    EXPECT_LT(RotationError(pose, TrueMotion(t)) / kDeg, 0.4) << "frame " << t;
    EXPECT_LT(TranslationError(pose, TrueMotion(t), Eigen::Vector3d::Zero()), 0.15)
        << "frame " << t;
    // Stabilised: on the rigid rows frame t's map equals frame 0's pixel by pixel.
    int compared = 0;
    EXPECT_LT(RigidRowsRms(stabilised, first, &compared), 0.2) << "frame " << t;
    ASSERT_GT(compared, 1000);
    // Without registration the same frame on frame 0's ellipsoid is far off.
    if (t == 6) {
      EXPECT_GT(RigidRowsRms(Capture(t, world_), first, &compared), 1.0);
    }
  }
}

TEST_F(OnlineRegistrationTest, FailuresLeaveTheStateOfTheLastGoodFrame) {
  OnlineRegistration loop(geometry_);
  EXPECT_FALSE(loop.Register(Capture(1, world_), world_).ok()) << "no reference yet";
  EXPECT_FALSE(loop.Accept(Capture(1, world_)).ok());
  ASSERT_TRUE(loop.SetReference(Capture(0, world_), world_).ok());
  Result<Ellipsoid> good = loop.Register(Capture(1, world_), world_);
  ASSERT_TRUE(good.ok()) << good.status().message();
  const Eigen::Isometry3d before = loop.to_first();
  // An all-hole map is a failure, not a pose.
  DisplacementMap empty(kSize, kSize);
  Result<Ellipsoid> bad = loop.Register(empty, loop.predicted());
  EXPECT_FALSE(bad.ok());
  EXPECT_TRUE(loop.to_first().isApprox(before));
  // A map of the wrong size is refused.
  EXPECT_FALSE(loop.SetReference(DisplacementMap(kSize / 2, kSize / 2), world_).ok());
}

}  // namespace
}  // namespace facecast
