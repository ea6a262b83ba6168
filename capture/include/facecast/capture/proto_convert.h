// Conversions between the capture data model and the protobuf stream messages.
#pragma once

#include "facecast/capture/geometry.h"
#include "facecast/capture/maps.h"
#include "facecast/capture/status.h"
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

/// Frame header of an EllipsoidFrame (pts = index unless the caller overrides it). With
/// `compact`, ellipsoid and pose travel as float32 in compact_geometry (lossy streams).
proto::FrameHeader MakeFrameHeader(const EllipsoidFrame& frame, bool keyframe,
                                   bool compact = false);
/// Copies ellipsoid, pose, timestamp and index from a header into `frame`.
Status ApplyFrameHeader(const proto::FrameHeader& header, EllipsoidFrame* frame);

}  // namespace facecast
