#include "facecast/model/geometry.h"

#include <cmath>
#include <string>

namespace facecast {

Eigen::Isometry3d Pose::ToIsometry() const {
  Eigen::Isometry3d transform = Eigen::Isometry3d::Identity();
  const double angle = rotation.norm();
  if (angle > 0) transform.linear() = Eigen::AngleAxisd(angle, rotation / angle).toRotationMatrix();
  transform.translation() = translation_mm;
  return transform;
}

Pose Pose::FromIsometry(const Eigen::Isometry3d& transform) {
  Pose pose;
  const Eigen::AngleAxisd angle_axis(transform.rotation());
  pose.rotation = angle_axis.axis() * angle_axis.angle();
  pose.translation_mm = transform.translation();
  return pose;
}

Status MapGeometry::Validate() const {
  if (width < 2 || height < 2 || width > kMaxDimension || height > kMaxDimension)
    return InvalidArgument("map size " + std::to_string(width) + "x" + std::to_string(height) +
                           " outside 2.." + std::to_string(kMaxDimension));
  const double half_pi = 1.5707963267948966 + 1e-12;
  if (!(theta_min < theta_max) || !(phi_min < phi_max) || !std::isfinite(theta_min) ||
      !std::isfinite(theta_max) || theta_min < -3.14159265358979323846 - 1e-12 ||
      theta_max > 3.14159265358979323846 + 1e-12 || phi_min < -half_pi || phi_max > half_pi)
    return InvalidArgument(
        "map angles must satisfy -pi <= theta_min < theta_max <= pi and "
        "-pi/2 <= phi_min < phi_max <= pi/2");
  if (!(alpha >= 0.1 && alpha <= 10.0)) return InvalidArgument("alpha outside [0.1, 10]");
  return Status::Ok();
}

Ellipsoid Ellipsoid::AxisAligned(const Eigen::Vector3d& centre, double radius_mm, double alpha) {
  Ellipsoid e;
  e.centre = centre;
  e.axis1 = Eigen::Vector3d(radius_mm, 0, 0);
  e.axis2 = Eigen::Vector3d(0, radius_mm, 0);
  e.axis3 = Eigen::Vector3d(0, 0, radius_mm * alpha);
  return e;
}

Status Ellipsoid::Validate() const {
  const double n1 = axis1.norm(), n2 = axis2.norm(), n3 = axis3.norm();
  if (!centre.allFinite() || !(n1 > 0 && n2 > 0 && n3 > 0) || !std::isfinite(n1 + n2 + n3))
    return InvalidData("ellipsoid axes must be finite and non-zero");
  const double tolerance = 1e-6;
  if (std::abs(axis1.dot(axis2)) > tolerance * n1 * n2 ||
      std::abs(axis1.dot(axis3)) > tolerance * n1 * n3 ||
      std::abs(axis2.dot(axis3)) > tolerance * n2 * n3)
    return InvalidData("ellipsoid axes are not orthogonal");
  return Status::Ok();
}

Eigen::Vector3d Ellipsoid::Ray(double theta, double phi) const {
  const double cp = std::cos(phi);
  const Eigen::Vector3d e =
      cp * std::sin(theta) * axis1 + std::sin(phi) * axis2 + cp * std::cos(theta) * axis3;
  return e.normalized();
}

bool Ellipsoid::Angles(const Eigen::Vector3d& point, double* theta, double* phi) const {
  const Eigen::Vector3d q = point - centre;
  // Coordinates in the frame where the ellipsoid is the unit sphere.
  const double x1 = q.dot(axis1) / axis1.squaredNorm();
  const double x2 = q.dot(axis2) / axis2.squaredNorm();
  const double x3 = q.dot(axis3) / axis3.squaredNorm();
  if (x1 == 0 && x2 == 0 && x3 == 0) return false;
  *theta = std::atan2(x1, x3);
  *phi = std::atan2(x2, std::hypot(x1, x3));
  return true;
}

Ellipsoid Ellipsoid::Transformed(const Eigen::Isometry3d& transform) const {
  Ellipsoid e;
  e.centre = transform * centre;
  e.axis1 = transform.linear() * axis1;
  e.axis2 = transform.linear() * axis2;
  e.axis3 = transform.linear() * axis3;
  return e;
}

}  // namespace facecast
