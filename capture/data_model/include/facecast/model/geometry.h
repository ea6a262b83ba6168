// The ellipsoidal map domain of thesis §4.1: the ellipsoid primitive, its (theta, phi)
// sampling grid and the rays along which displacements are measured.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "facecast/model/status.h"

namespace facecast {

/// Rigid head pose: world = R * head + t, with R given as an axis-angle vector.
struct Pose {
  Eigen::Vector3d rotation = Eigen::Vector3d::Zero();        ///< axis * angle, rad
  Eigen::Vector3d translation_mm = Eigen::Vector3d::Zero();  ///< mm

  Eigen::Isometry3d ToIsometry() const;
  static Pose FromIsometry(const Eigen::Isometry3d& transform);
};

/// Sampling of the (theta, phi) domain (eq. 4.5-4.6 with an explicit pixel-centre rule).
///
/// Pixel (i, j) — column i in [0, width), row j in [0, height), row 0 at the top — samples
///   theta_i = theta_min + (i + 0.5) * (theta_max - theta_min) / width
///   phi_j   = phi_max   - (j + 0.5) * (phi_max - phi_min) / height.
/// The thesis's range [-pi/2, +pi/2] for both angles (a semi-ellipsoid facing +v3) is the
/// default.
struct MapGeometry {
  int width = 256;                         ///< n_i, columns
  int height = 256;                        ///< n_j, rows
  double theta_min = -1.5707963267948966;  ///< rad
  double theta_max = 1.5707963267948966;   ///< rad
  double phi_min = -1.5707963267948966;    ///< rad
  double phi_max = 1.5707963267948966;     ///< rad
  double alpha = 1.5;                      ///< |v3| / |v1| (eq. 4.4); thesis uses 1.5

  /// Largest width or height accepted anywhere (a cap on untrusted headers too).
  static constexpr int kMaxDimension = 4096;

  Status Validate() const;
  double Theta(double column) const {
    return theta_min + (column + 0.5) * (theta_max - theta_min) / width;
  }
  double Phi(double row) const { return phi_max - (row + 0.5) * (phi_max - phi_min) / height; }
  /// Continuous pixel coordinates of an angle pair (inverse of Theta/Phi).
  double Column(double theta) const {
    return (theta - theta_min) / (theta_max - theta_min) * width - 0.5;
  }
  double Row(double phi) const { return (phi_max - phi) / (phi_max - phi_min) * height - 0.5; }
};

/// The ellipsoid primitive: centre c and three orthogonal axis vectors v1 (subject's left,
/// +x at frame 0), v2 (up, +y), v3 (frontal, +z), lengths in mm (fig. 4.1).
struct Ellipsoid {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  Eigen::Vector3d axis1 = Eigen::Vector3d::UnitX();
  Eigen::Vector3d axis2 = Eigen::Vector3d::UnitY();
  Eigen::Vector3d axis3 = Eigen::Vector3d::UnitZ();

  /// Axis-aligned ellipsoid with |v1| = |v2| = radius and |v3| = alpha * radius (eq. 4.4).
  static Ellipsoid AxisAligned(const Eigen::Vector3d& centre, double radius_mm, double alpha);

  /// Checks positive, finite lengths and orthogonal axes (to 1e-6 relative).
  Status Validate() const;

  /// Unit direction of the ray through the ellipsoid surface point with parametric angles
  /// (theta, phi): v = e / |e| with e = cos(phi) sin(theta) v1 + sin(phi) v2 +
  /// cos(phi) cos(theta) v3. With alpha > 1 rays crowd towards v3 (the face centre).
  Eigen::Vector3d Ray(double theta, double phi) const;

  /// Parametric angles of the ray from the centre through `point` (inverse of Ray).
  /// Returns false when the point coincides with the centre.
  bool Angles(const Eigen::Vector3d& point, double* theta, double* phi) const;

  /// This ellipsoid moved by a rigid transform (fig. 5.1b: transform the primitive, not the
  /// vertices).
  Ellipsoid Transformed(const Eigen::Isometry3d& transform) const;
};

}  // namespace facecast
