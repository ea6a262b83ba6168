#include "facecast/model/proto_geometry.h"

#include <cmath>
#include <limits>

namespace facecast {

void ToProto(const Eigen::Vector3d& v, proto::Vec3* out) {
  out->set_x(v.x());
  out->set_y(v.y());
  out->set_z(v.z());
}

Eigen::Vector3d FromProto(const proto::Vec3& v) { return {v.x(), v.y(), v.z()}; }

void ToProto(const MapGeometry& map, proto::MapGeometry* out) {
  out->set_width(static_cast<uint32_t>(map.width));
  out->set_height(static_cast<uint32_t>(map.height));
  out->set_theta_min_rad(map.theta_min);
  out->set_theta_max_rad(map.theta_max);
  out->set_phi_min_rad(map.phi_min);
  out->set_phi_max_rad(map.phi_max);
  out->set_alpha(map.alpha);
}

Result<MapGeometry> FromProto(const proto::MapGeometry& in) {
  if (in.width() > static_cast<uint32_t>(MapGeometry::kMaxDimension) ||
      in.height() > static_cast<uint32_t>(MapGeometry::kMaxDimension))
    return InvalidData("map dimensions " + std::to_string(in.width()) + "x" +
                       std::to_string(in.height()) + " exceed the limit " +
                       std::to_string(MapGeometry::kMaxDimension));
  MapGeometry map;
  map.width = static_cast<int>(in.width());
  map.height = static_cast<int>(in.height());
  map.theta_min = in.theta_min_rad();
  map.theta_max = in.theta_max_rad();
  map.phi_min = in.phi_min_rad();
  map.phi_max = in.phi_max_rad();
  map.alpha = in.alpha();
  Status status = map.Validate();
  if (!status.ok()) return InvalidData(status.message());
  return map;
}

void ToProto(const Ellipsoid& e, proto::Ellipsoid* out) {
  ToProto(e.centre, out->mutable_centre());
  ToProto(e.axis1, out->mutable_axis1());
  ToProto(e.axis2, out->mutable_axis2());
  ToProto(e.axis3, out->mutable_axis3());
}

Result<Ellipsoid> FromProto(const proto::Ellipsoid& in) {
  Ellipsoid e;
  e.centre = FromProto(in.centre());
  e.axis1 = FromProto(in.axis1());
  e.axis2 = FromProto(in.axis2());
  e.axis3 = FromProto(in.axis3());
  FACECAST_RETURN_IF_ERROR(e.Validate());
  return e;
}

void ToProto(const Pose& pose, proto::Pose* out) {
  ToProto(pose.rotation, out->mutable_rotation());
  ToProto(pose.translation_mm, out->mutable_translation_mm());
}

Pose FromProto(const proto::Pose& in) {
  Pose pose;
  pose.rotation = FromProto(in.rotation());
  pose.translation_mm = FromProto(in.translation_mm());
  return pose;
}

}  // namespace facecast
