// Tests of the ellipsoidal map domain (thesis §4.1): MapGeometry sampling, Ellipsoid rays,
// angles and rigid transforms, Pose conversions and validation.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <numbers>

#include "facecast/model/geometry.h"

namespace facecast {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

Ellipsoid RotatedEllipsoid() {
  Ellipsoid e = Ellipsoid::AxisAligned(Eigen::Vector3d(10, -20, 30), 100.0, 1.5);
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  t.translation() = Eigen::Vector3d(5, 6, -7);
  return e.Transformed(t);
}

TEST(CaptureMapGeometry, PixelCentresFollowTheDocumentedRule) {
  MapGeometry g;
  g.width = 64;
  g.height = 32;
  EXPECT_DOUBLE_EQ(g.Theta(0), -kPi / 2 + 0.5 * kPi / 64);
  EXPECT_DOUBLE_EQ(g.Theta(63), kPi / 2 - 0.5 * kPi / 64);
  EXPECT_DOUBLE_EQ(g.Phi(0), kPi / 2 - 0.5 * kPi / 32);  // row 0 at the top
  EXPECT_DOUBLE_EQ(g.Phi(31), -kPi / 2 + 0.5 * kPi / 32);
  EXPECT_NEAR(g.Theta(31.5), 0.0, 1e-15);
  EXPECT_NEAR(g.Phi(15.5), 0.0, 1e-15);
}

TEST(CaptureMapGeometry, ColumnAndRowInvertThetaAndPhi) {
  MapGeometry g;
  g.width = 200;
  g.height = 70;
  g.theta_min = -1.0;
  g.theta_max = 2.5;
  g.phi_min = -0.4;
  g.phi_max = 1.2;
  for (double c = -0.5; c <= 200; c += 3.25) {
    EXPECT_NEAR(g.Column(g.Theta(c)), c, 1e-10);
  }
  for (double r = -0.5; r <= 70; r += 1.75) {
    EXPECT_NEAR(g.Row(g.Phi(r)), r, 1e-10);
  }
  for (double theta = -1.0; theta <= 2.5; theta += 0.1)
    EXPECT_NEAR(g.Theta(g.Column(theta)), theta, 1e-12);
  for (double phi = -0.4; phi <= 1.2; phi += 0.1) EXPECT_NEAR(g.Phi(g.Row(phi)), phi, 1e-12);
}

TEST(CaptureMapGeometry, ValidateAcceptsDefaultsAndRejectsBadValues) {
  EXPECT_TRUE(MapGeometry{}.Validate().ok());
  auto rejected = [](auto mutate) {
    MapGeometry g;
    mutate(g);
    const Status s = g.Validate();
    EXPECT_EQ(s.code(), StatusCode::kInvalidArgument) << s.message();
    EXPECT_FALSE(s.message().empty());
    return s.message();
  };
  EXPECT_NE(rejected([](MapGeometry& g) { g.width = 1; }).find("map size"), std::string::npos);
  EXPECT_NE(rejected([](MapGeometry& g) { g.height = 0; }).find("map size"), std::string::npos);
  EXPECT_NE(rejected([](MapGeometry& g) { g.width = -5; }).find("map size"), std::string::npos);
  EXPECT_NE(rejected([](MapGeometry& g) { g.width = MapGeometry::kMaxDimension + 1; }).find("4096"),
            std::string::npos);
  EXPECT_NE(rejected([](MapGeometry& g) { g.theta_min = g.theta_max; }).find("angles"),
            std::string::npos);
  rejected([](MapGeometry& g) { g.phi_min = 0.5, g.phi_max = 0.2; });
  rejected([](MapGeometry& g) { g.theta_min = -4.0; });
  rejected([](MapGeometry& g) { g.theta_max = 3.5; });
  rejected([](MapGeometry& g) { g.phi_max = 1.6; });
  rejected([](MapGeometry& g) { g.phi_min = -1.6; });
  rejected([](MapGeometry& g) { g.theta_min = kNan; });
  rejected([](MapGeometry& g) { g.theta_max = kNan; });
  rejected([](MapGeometry& g) { g.phi_min = kNan; });
  rejected([](MapGeometry& g) { g.phi_max = kNan; });
  rejected([](MapGeometry& g) { g.theta_min = -std::numeric_limits<double>::infinity(); });
  EXPECT_NE(rejected([](MapGeometry& g) { g.alpha = 0.0; }).find("alpha"), std::string::npos);
  rejected([](MapGeometry& g) { g.alpha = 11.0; });
  rejected([](MapGeometry& g) { g.alpha = kNan; });
  MapGeometry edge;
  edge.width = edge.height = MapGeometry::kMaxDimension;
  edge.theta_min = -kPi;
  edge.theta_max = kPi;
  EXPECT_TRUE(edge.Validate().ok());
}

TEST(CaptureEllipsoid, AxisAlignedFollowsAlpha) {
  const Ellipsoid e = Ellipsoid::AxisAligned(Eigen::Vector3d(1, 2, 3), 80.0, 1.5);
  EXPECT_EQ(e.centre, Eigen::Vector3d(1, 2, 3));
  EXPECT_DOUBLE_EQ(e.axis1.norm(), 80.0);
  EXPECT_DOUBLE_EQ(e.axis2.norm(), 80.0);
  EXPECT_DOUBLE_EQ(e.axis3.norm(), 120.0);
  EXPECT_TRUE(e.Validate().ok());
}

TEST(CaptureEllipsoid, RayIsUnitAndFollowsTheParametrisation) {
  const Ellipsoid e = Ellipsoid::AxisAligned(Eigen::Vector3d::Zero(), 100.0, 1.5);
  EXPECT_TRUE(e.Ray(0, 0).isApprox(Eigen::Vector3d::UnitZ()));
  EXPECT_TRUE(e.Ray(kPi / 2, 0).isApprox(Eigen::Vector3d::UnitX()));
  EXPECT_TRUE(e.Ray(0, kPi / 2).isApprox(Eigen::Vector3d::UnitY()));
  // alpha > 1 crowds rays towards v3: at theta = 45 deg the ray is closer to +z than 45 deg.
  const Eigen::Vector3d r = e.Ray(kPi / 4, 0);
  EXPECT_NEAR(r.norm(), 1.0, 1e-12);
  EXPECT_NEAR(std::atan2(r.x(), r.z()), std::atan2(1.0, 1.5), 1e-12);
}

TEST(CaptureEllipsoid, AnglesInvertRay) {
  for (const Ellipsoid& e :
       {Ellipsoid::AxisAligned(Eigen::Vector3d::Zero(), 100.0, 1.5), RotatedEllipsoid(),
        Ellipsoid::AxisAligned(Eigen::Vector3d(-3, 4, 5), 50.0, 0.5)}) {
    for (double theta = -3.0; theta <= 3.0; theta += 0.37) {
      for (double phi = -1.5; phi <= 1.5; phi += 0.29) {
        for (double distance : {0.5, 120.0, 4000.0}) {
          const Eigen::Vector3d point = e.centre + distance * e.Ray(theta, phi);
          double t = 0, p = 0;
          ASSERT_TRUE(e.Angles(point, &t, &p));
          EXPECT_NEAR(t, theta, 1e-9) << theta << " " << phi;
          EXPECT_NEAR(p, phi, 1e-9) << theta << " " << phi;
        }
      }
    }
    double t = 0, p = 0;
    EXPECT_FALSE(e.Angles(e.centre, &t, &p));
  }
}

TEST(CaptureEllipsoid, TransformedMovesThePrimitiveRigidly) {
  const Ellipsoid base = Ellipsoid::AxisAligned(Eigen::Vector3d(1, 2, 3), 100.0, 1.5);
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() =
      Eigen::AngleAxisd(0.7, Eigen::Vector3d(0.2, 1, -0.4).normalized()).toRotationMatrix();
  t.translation() = Eigen::Vector3d(-40, 15, 9);
  const Ellipsoid moved = base.Transformed(t);
  EXPECT_TRUE(moved.Validate().ok());
  EXPECT_TRUE(moved.centre.isApprox(t * base.centre));
  EXPECT_NEAR(moved.axis1.norm(), 100.0, 1e-9);
  EXPECT_NEAR(moved.axis3.norm(), 150.0, 1e-9);
  for (double theta = -1.5; theta <= 1.5; theta += 0.5) {
    for (double phi = -1.2; phi <= 1.2; phi += 0.4) {
      // The ray of the moved primitive is the rotated ray; points map to the same angles.
      EXPECT_TRUE(moved.Ray(theta, phi).isApprox(t.linear() * base.Ray(theta, phi), 1e-12));
      const Eigen::Vector3d point = base.centre + 77.0 * base.Ray(theta, phi);
      double t0 = 0, p0 = 0, t1 = 0, p1 = 0;
      ASSERT_TRUE(base.Angles(point, &t0, &p0));
      ASSERT_TRUE(moved.Angles(t * point, &t1, &p1));
      EXPECT_NEAR(t0, t1, 1e-9);
      EXPECT_NEAR(p0, p1, 1e-9);
    }
  }
  // Identity leaves it unchanged; inverse brings it back.
  const Ellipsoid same = base.Transformed(Eigen::Isometry3d::Identity());
  EXPECT_EQ(same.centre, base.centre);
  EXPECT_EQ(same.axis3, base.axis3);
  const Ellipsoid back = moved.Transformed(t.inverse());
  EXPECT_TRUE(back.centre.isApprox(base.centre, 1e-12));
  EXPECT_TRUE(back.axis1.isApprox(base.axis1, 1e-12));
  EXPECT_TRUE(back.axis2.isApprox(base.axis2, 1e-12));
  EXPECT_TRUE(back.axis3.isApprox(base.axis3, 1e-12));
}

TEST(CaptureEllipsoid, ValidateRejectsDegenerateAndSkewAxes) {
  EXPECT_TRUE(RotatedEllipsoid().Validate().ok());
  auto rejected = [](auto mutate) {
    Ellipsoid e = Ellipsoid::AxisAligned(Eigen::Vector3d::Zero(), 100.0, 1.5);
    mutate(e);
    const Status s = e.Validate();
    EXPECT_EQ(s.code(), StatusCode::kInvalidData);
    return s.message();
  };
  EXPECT_NE(rejected([](Ellipsoid& e) { e.axis1.setZero(); }).find("non-zero"), std::string::npos);
  rejected([](Ellipsoid& e) { e.axis2.setZero(); });
  rejected([](Ellipsoid& e) { e.axis3.setZero(); });
  rejected([](Ellipsoid& e) { e.centre.x() = kNan; });
  rejected([](Ellipsoid& e) { e.centre.y() = std::numeric_limits<double>::infinity(); });
  rejected([](Ellipsoid& e) { e.axis1.x() = kNan; });
  rejected([](Ellipsoid& e) { e.axis3.z() = std::numeric_limits<double>::infinity(); });
  EXPECT_NE(rejected([](Ellipsoid& e) { e.axis2 = Eigen::Vector3d(1, 100, 0); }).find("orthogonal"),
            std::string::npos);
  rejected([](Ellipsoid& e) { e.axis3 = Eigen::Vector3d(0, 1, 150); });
  rejected([](Ellipsoid& e) { e.axis3 = e.axis1; });
}

TEST(CapturePose, IsometryRoundTrip) {
  Pose pose;
  pose.rotation = Eigen::Vector3d(0.1, -0.2, 0.05);
  pose.translation_mm = Eigen::Vector3d(3, -4, 12);
  const Eigen::Isometry3d t = pose.ToIsometry();
  EXPECT_NEAR((t.linear() * t.linear().transpose() - Eigen::Matrix3d::Identity()).norm(), 0, 1e-12);
  EXPECT_NEAR(Eigen::AngleAxisd(t.rotation()).angle(), pose.rotation.norm(), 1e-12);
  EXPECT_EQ(t.translation(), pose.translation_mm);
  const Pose back = Pose::FromIsometry(t);
  EXPECT_TRUE(back.rotation.isApprox(pose.rotation, 1e-12));
  EXPECT_EQ(back.translation_mm, pose.translation_mm);
  // Zero rotation is the identity (no division by a zero angle).
  const Eigen::Isometry3d identity = Pose{}.ToIsometry();
  EXPECT_TRUE(identity.matrix().isApprox(Eigen::Matrix4d::Identity()));
  EXPECT_TRUE(identity.matrix().allFinite());
}

}  // namespace
}  // namespace facecast
