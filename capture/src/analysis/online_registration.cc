#include "facecast/capture/analysis/online_registration.h"

#include <string>

#include <Eigen/SVD>
#include <utility>

namespace facecast {

OnlineRegistration::OnlineRegistration(const MapGeometry& geometry,
                                       const SequenceRegistrationOptions& options)
    : geometry_(geometry), options_(options), registrar_(geometry, options.icp) {}

Status OnlineRegistration::SetReference(const DisplacementMap& map, const Ellipsoid& ellipsoid) {
  FACECAST_RETURN_IF_ERROR(options_.Validate());
  FACECAST_RETURN_IF_ERROR(geometry_.Validate());
  FACECAST_RETURN_IF_ERROR(ellipsoid.Validate());
  if (map.width != geometry_.width || map.height != geometry_.height)
    return InvalidArgument("reference map is " + std::to_string(map.width) + "x" +
                           std::to_string(map.height) + ", the geometry " +
                           std::to_string(geometry_.width) + "x" +
                           std::to_string(geometry_.height));
  reference_ = map;
  reference_ellipsoid_ = ellipsoid;
  previous_ = map;
  previous_ellipsoid_ = ellipsoid;
  registered_ = ellipsoid;
  to_first_ = Eigen::Isometry3d::Identity();
  last_step_ = last_refinement_ = Registration();
  has_reference_ = true;
  return Status::Ok();
}

Result<Ellipsoid> OnlineRegistration::Register(const DisplacementMap& map,
                                               const Ellipsoid& measured_on) {
  if (!has_reference_) return InvalidArgument("the reference frame is not set");
  // T_{t-1,t} from the identity (constant velocity is not assumed), as RegisterSequence.
  Result<Registration> step = registrar_.Register(previous_, previous_ellipsoid_, map, measured_on);
  if (!step.ok()) return step.status().WithContext("frame-to-frame registration");
  Eigen::Isometry3d product = to_first_ * step->transform;
  Registration refined = *step;
  if (options_.direct_refinement) {
    Result<Registration> direct =
        registrar_.Register(reference_, reference_ellipsoid_, map, measured_on, product);
    if (!direct.ok()) return direct.status().WithContext("direct registration to frame 0");
    refined = *direct;
    product = direct->transform;
  }
  // Keep T_{0,t} a proper rotation: every frame's estimate is computed on the previous
  // frame's registered ellipsoid, so rounding off SO(3) would otherwise compound frame by frame
  // (measured: axes non-orthogonal beyond 1e-6 after 23 captured frames).
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(product.linear(),
                                              Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d rotation = svd.matrixU() * svd.matrixV().transpose();
  if (rotation.determinant() < 0) return Internal("registration produced a reflection");
  product.linear() = rotation;
  last_step_ = *step;
  last_refinement_ = refined;
  to_first_ = product;
  // E_t carries E_0 with the head (see SequenceRegistration::ellipsoids).
  registered_ = reference_ellipsoid_.Transformed(product.inverse());
  previous_ = map;
  previous_ellipsoid_ = measured_on;
  return registered_;
}

Status OnlineRegistration::Accept(const DisplacementMap& map_on_registered) {
  if (!has_reference_) return InvalidArgument("the reference frame is not set");
  if (map_on_registered.width != geometry_.width || map_on_registered.height != geometry_.height)
    return InvalidArgument("map size differs from the geometry");
  previous_ = map_on_registered;
  previous_ellipsoid_ = registered_;
  return Status::Ok();
}

// Algorithm 3 over a whole sequence: the same step, frame after frame, as the capture loop.
Result<SequenceRegistration> RegisterSequence(const std::vector<DisplacementMap>& maps,
                                              const std::vector<Ellipsoid>& ellipsoids,
                                              const MapGeometry& geometry,
                                              const SequenceRegistrationOptions& options) {
  FACECAST_RETURN_IF_ERROR(options.Validate());
  if (maps.size() < 2) return InvalidArgument("a sequence to register needs at least two frames");
  if (ellipsoids.size() != maps.size()) return InvalidArgument("one ellipsoid per frame is needed");
  OnlineRegistration online(geometry, options);
  FACECAST_RETURN_IF_ERROR(online.SetReference(maps[0], ellipsoids[0]).WithContext("frame 0"));
  SequenceRegistration out;
  out.to_first.push_back(Eigen::Isometry3d::Identity());
  out.steps.emplace_back();
  out.refinements.emplace_back();
  out.ellipsoids.push_back(ellipsoids[0]);
  for (size_t t = 1; t < maps.size(); ++t) {
    Result<Ellipsoid> registered = online.Register(maps[t], ellipsoids[t]);
    if (!registered.ok()) return registered.status().WithContext("frame " + std::to_string(t));
    out.steps.push_back(online.last_step());
    out.refinements.push_back(online.last_refinement());
    out.to_first.push_back(online.to_first());
    out.ellipsoids.push_back(*registered);
  }
  return out;
}

}  // namespace facecast
