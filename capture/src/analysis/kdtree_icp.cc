#include "facecast/capture/analysis/kdtree_icp.h"

#include <cmath>
#include <string>
#include <vector>

#include <Eigen/SVD>
#include <opencv2/core.hpp>
#include <opencv2/flann.hpp>

#include "map_rays.h"

namespace facecast {

Status KdTreeIcpOptions::Validate() const {
  if (!(rigid_fraction > 0 && rigid_fraction <= 1))
    return InvalidArgument("rigid fraction must be in (0, 1]");
  if (max_iterations < 1 || max_iterations > 100000)
    return InvalidArgument("max iterations must be in 1..100000");
  if (!(min_rotation_step_rad > 0 && min_translation_step_mm > 0))
    return InvalidArgument("convergence steps must be positive");
  if (min_correspondences < 6) return InvalidArgument("min correspondences must be >= 6");
  return Status::Ok();
}

Result<Registration> RegisterKdTreeIcp(const DisplacementMap& p, const Ellipsoid& ellipsoid_p,
                                       const DisplacementMap& q, const Ellipsoid& ellipsoid_q,
                                       const MapGeometry& geometry, const KdTreeIcpOptions& options,
                                       const Eigen::Isometry3d& initial) {
  FACECAST_RETURN_IF_ERROR(options.Validate());
  FACECAST_RETURN_IF_ERROR(geometry.Validate());
  FACECAST_RETURN_IF_ERROR(ellipsoid_p.Validate());
  FACECAST_RETURN_IF_ERROR(ellipsoid_q.Validate());
  const int w = geometry.width, h = geometry.height;
  const size_t pixels = static_cast<size_t>(w) * h;
  for (const DisplacementMap* map : {&p, &q})
    if (map->width != w || map->height != h || map->mask.size() != pixels ||
        map->distance_mm.size() != pixels)
      return InvalidArgument("displacement map size differs from the map geometry");
  const int rows = std::max(1, static_cast<int>(options.rigid_fraction * h));
  auto points = [&](const DisplacementMap& map, const Ellipsoid& e) {
    analysis::RayTable rays;
    rays.Build(geometry, analysis::AxisLengths(e));
    const Eigen::Matrix3d frame = analysis::Frame(e);
    std::vector<Eigen::Vector3d> out;
    for (size_t k = 0; k < static_cast<size_t>(rows) * w; ++k)
      if (map.mask[k] && map.distance_mm[k] > 0)
        out.push_back(e.centre + frame * (rays.local[k] * map.distance_mm[k]));
    return out;
  };
  const std::vector<Eigen::Vector3d> target = points(p, ellipsoid_p);
  const std::vector<Eigen::Vector3d> source = points(q, ellipsoid_q);
  if (target.size() < static_cast<size_t>(options.min_correspondences) ||
      source.size() < static_cast<size_t>(options.min_correspondences))
    return InvalidData("too few measurements in the rigid parts");

  std::vector<float> data(target.size() * 3);
  for (size_t k = 0; k < target.size(); ++k)
    for (int c = 0; c < 3; ++c) data[k * 3 + c] = static_cast<float>(target[k][c]);
  const cvflann::Matrix<float> dataset(data.data(), target.size(), 3);
  cvflann::KDTreeSingleIndex<cvflann::L2_Simple<float>> index(dataset,
                                                              cvflann::KDTreeSingleIndexParams(10));
  index.buildIndex();

  Registration out;
  out.transform = initial;
  std::vector<float> query(source.size() * 3), distances(source.size());
  std::vector<int> neighbours(source.size());
  for (int iteration = 0; iteration < options.max_iterations; ++iteration) {
    for (size_t k = 0; k < source.size(); ++k) {
      const Eigen::Vector3d x = out.transform * source[k];
      for (int c = 0; c < 3; ++c) query[k * 3 + c] = static_cast<float>(x[c]);
    }
    cvflann::Matrix<float> queries(query.data(), source.size(), 3);
    cvflann::Matrix<int> indices(neighbours.data(), source.size(), 1);
    cvflann::Matrix<float> dists(distances.data(), source.size(), 1);
    index.knnSearch(queries, indices, dists, 1, cvflann::SearchParams(-1, 0.0f, false));
    // Procrustes (appendix A) of source -> matched target points.
    Eigen::Vector3d mx = Eigen::Vector3d::Zero(), my = Eigen::Vector3d::Zero();
    for (size_t k = 0; k < source.size(); ++k) {
      mx += source[k];
      my += target[neighbours[k]];
    }
    mx /= static_cast<double>(source.size());
    my /= static_cast<double>(source.size());
    Eigen::Matrix3d hm = Eigen::Matrix3d::Zero();
    double residual = 0;
    for (size_t k = 0; k < source.size(); ++k) {
      hm.noalias() += (source[k] - mx) * (target[neighbours[k]] - my).transpose();
      residual += distances[k];
    }
    const Eigen::JacobiSVD<Eigen::Matrix3d> svd(hm, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
    if ((svd.matrixV() * svd.matrixU().transpose()).determinant() < 0) d(2, 2) = -1;
    Eigen::Isometry3d next = Eigen::Isometry3d::Identity();
    next.linear() = svd.matrixV() * d * svd.matrixU().transpose();
    next.translation() = my - next.linear() * mx;
    const double rotation_step = RotationError(next, out.transform);
    const double translation_step = TranslationError(next, out.transform, mx);
    out.transform = next;
    out.iterations = iteration + 1;
    out.correspondences = source.size();
    out.rms_mm = std::sqrt(residual / source.size());
    if (rotation_step < options.min_rotation_step_rad &&
        translation_step < options.min_translation_step_mm) {
      out.converged = true;
      break;
    }
  }
  if (!out.transform.matrix().allFinite())
    return Internal("k-d tree ICP produced a non-finite pose");
  return out;
}

}  // namespace facecast
