// Private helpers of the spatio-temporal analysis: per-pixel ray tables in an ellipsoid's own
// orthonormal frame and the conversion between world points and continuous pixel coordinates.
#pragma once

#include <cmath>
#include <vector>

#include <Eigen/Core>

#include "facecast/model/geometry.h"

namespace facecast::analysis {

/// Unit ray directions of every pixel in the ellipsoid's orthonormal frame (u1, u2, u3):
/// normalize(cos(phi) sin(theta) |v1|, sin(phi) |v2|, cos(phi) cos(theta) |v3|). They depend
/// on the map geometry and the axis lengths only, so a rigidly moved ellipsoid reuses them.
struct RayTable {
  MapGeometry geometry;
  Eigen::Vector3d lengths = Eigen::Vector3d::Zero();
  std::vector<Eigen::Vector3d> local;

  bool Matches(const MapGeometry& g, const Eigen::Vector3d& l) const {
    return !local.empty() && geometry.width == g.width && geometry.height == g.height &&
           geometry.theta_min == g.theta_min && geometry.theta_max == g.theta_max &&
           geometry.phi_min == g.phi_min && geometry.phi_max == g.phi_max && lengths == l;
  }
  void Build(const MapGeometry& g, const Eigen::Vector3d& l) {
    if (Matches(g, l)) return;
    geometry = g;
    lengths = l;
    local.resize(static_cast<size_t>(g.width) * g.height);
    for (int j = 0; j < g.height; ++j) {
      const double phi = g.Phi(j);
      for (int i = 0; i < g.width; ++i) {
        const double theta = g.Theta(i);
        local[static_cast<size_t>(j) * g.width + i] =
            Eigen::Vector3d(std::cos(phi) * std::sin(theta) * l.x(), std::sin(phi) * l.y(),
                            std::cos(phi) * std::cos(theta) * l.z())
                .normalized();
      }
    }
  }
};

inline Eigen::Vector3d AxisLengths(const Ellipsoid& e) {
  return {e.axis1.norm(), e.axis2.norm(), e.axis3.norm()};
}

/// Columns are the unit axes: world = centre + Frame(e) * local.
inline Eigen::Matrix3d Frame(const Ellipsoid& e) {
  Eigen::Matrix3d m;
  m.col(0) = e.axis1.normalized();
  m.col(1) = e.axis2.normalized();
  m.col(2) = e.axis3.normalized();
  return m;
}

/// atan2 to within 2e-8 rad (Abramowitz & Stegun 4.4.49 on [0, 1] with octant reduction),
/// several times faster than std::atan2; 2e-8 rad is 1e-6 of a pixel of a 256-wide map.
inline double FastAtan2(double y, double x) {
  const double ax = std::abs(x), ay = std::abs(y);
  const double hi = ax > ay ? ax : ay, lo = ax > ay ? ay : ax;
  if (hi == 0) return 0;
  const double a = lo / hi, s = a * a;
  double r = 0.0028662257;
  r = r * s - 0.0161657367;
  r = r * s + 0.0429096138;
  r = r * s - 0.0752896400;
  r = r * s + 0.1065626393;
  r = r * s - 0.1420889944;
  r = r * s + 0.1999355085;
  r = r * s - 0.3333314528;
  r = a + a * s * r;
  if (ay > ax) r = 1.5707963267948966 - r;
  if (x < 0) r = 3.141592653589793 - r;
  return y < 0 ? -r : r;
}

/// Continuous pixel coordinates of a point given in the ellipsoid's orthonormal frame.
struct PixelLocator {
  double inv_l1 = 1, inv_l2 = 1, inv_l3 = 1;
  double col_scale = 1, col_offset = 0, row_scale = 1, row_offset = 0;

  PixelLocator() = default;  ///< unit axes and scales: a placeholder until one is assigned
  PixelLocator(const MapGeometry& g, const Eigen::Vector3d& lengths)
      : inv_l1(1 / lengths.x()), inv_l2(1 / lengths.y()), inv_l3(1 / lengths.z()) {
    col_scale = g.width / (g.theta_max - g.theta_min);
    col_offset = -g.theta_min * col_scale - 0.5;
    row_scale = -g.height / (g.phi_max - g.phi_min);
    row_offset = g.phi_max * g.height / (g.phi_max - g.phi_min) - 0.5;
  }
  /// False for the centre itself.
  bool Locate(const Eigen::Vector3d& z, double* column, double* row) const {
    const double x1 = z.x() * inv_l1, x2 = z.y() * inv_l2, x3 = z.z() * inv_l3;
    const double r = std::sqrt(x1 * x1 + x3 * x3);
    if (r == 0 && x2 == 0) return false;
    *column = FastAtan2(x1, x3) * col_scale + col_offset;
    *row = FastAtan2(x2, r) * row_scale + row_offset;
    return true;
  }
};

}  // namespace facecast::analysis
