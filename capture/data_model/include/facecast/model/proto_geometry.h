// Conversions between the geometric vocabulary types (vectors, map geometry, ellipsoid,
// pose) and their protobuf messages (proto/stream.proto). The frame header built from them
// is the codec's: facecast/codec/frame_header.h.
#pragma once

#include "facecast/model/geometry.h"
#include "facecast/model/maps.h"
#include "facecast/model/status.h"
#include "facecast/proto/stream.pb.h"

namespace facecast {

void ToProto(const Eigen::Vector3d& v, proto::Vec3* out);
Eigen::Vector3d FromProto(const proto::Vec3& v);
void ToProto(const MapGeometry& map, proto::MapGeometry* out);
/// Converts and validates (sizes capped by MapGeometry::kMaxDimension).
Result<MapGeometry> FromProto(const proto::MapGeometry& map);
void ToProto(const Ellipsoid& e, proto::Ellipsoid* out);
/// Converts and validates (finite, orthogonal, non-degenerate).
Result<Ellipsoid> FromProto(const proto::Ellipsoid& e);
void ToProto(const Pose& pose, proto::Pose* out);
Pose FromProto(const proto::Pose& pose);

}  // namespace facecast
