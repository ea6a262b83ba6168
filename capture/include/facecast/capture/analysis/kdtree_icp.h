// The standard alternative to the displacement-map ICP, for benchmarks and evaluations: a
// point-to-point ICP (Besl & McKay) whose closest points come from an exact k-d tree
// (OpenCV's FLANN KDTreeSingleIndex) over the same rigid-part points of the two maps.
#pragma once

#include <Eigen/Geometry>

#include "facecast/capture/analysis/registration.h"
#include "facecast/model/geometry.h"
#include "facecast/model/maps.h"
#include "facecast/model/status.h"

namespace facecast {

struct KdTreeIcpOptions {
  double rigid_fraction = 0.5;  ///< rows [0, fraction * height) of both maps
  int max_iterations = 200;
  double min_rotation_step_rad = 2e-6;  ///< stop when a step is below both bounds
  double min_translation_step_mm = 2e-4;
  int min_correspondences = 200;
  Status Validate() const;
};

/// T_{p,q} (x_p ≈ T x_q) by k-d-tree ICP over the map points of the rigid parts; the k-d tree
/// is built on p's points in every call (as a frame-to-frame registration would have to).
[[nodiscard]] Result<Registration> RegisterKdTreeIcp(
    const DisplacementMap& p, const Ellipsoid& ellipsoid_p, const DisplacementMap& q,
    const Ellipsoid& ellipsoid_q, const MapGeometry& geometry, const KdTreeIcpOptions& options = {},
    const Eigen::Isometry3d& initial = Eigen::Isometry3d::Identity());

}  // namespace facecast
