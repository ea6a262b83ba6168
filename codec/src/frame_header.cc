#include "facecast/codec/frame_header.h"

#include "facecast/model/proto_geometry.h"

namespace facecast {

proto::FrameHeader MakeFrameHeader(const EllipsoidFrame& frame, bool keyframe, bool compact) {
  proto::FrameHeader header;
  header.set_pts(frame.index);
  header.set_timestamp_us(frame.timestamp_us);
  header.set_keyframe(keyframe);
  if (compact) {
    for (const Eigen::Vector3d* v :
         {&frame.ellipsoid.centre, &frame.ellipsoid.axis1, &frame.ellipsoid.axis2,
          &frame.ellipsoid.axis3, &frame.pose.rotation, &frame.pose.translation_mm})
      for (int k = 0; k < 3; ++k) header.add_compact_geometry(static_cast<float>((*v)[k]));
  } else {
    ToProto(frame.ellipsoid, header.mutable_ellipsoid());
    ToProto(frame.pose, header.mutable_pose());
  }
  header.set_frame_index(frame.index);
  return header;
}

Status ApplyFrameHeader(const proto::FrameHeader& header, EllipsoidFrame* frame) {
  if (header.compact_geometry_size() != 0) {
    if (header.compact_geometry_size() != 18)
      return InvalidData("frame header: compact geometry must hold 18 values");
    Eigen::Vector3d v[6];
    for (int k = 0; k < 18; ++k) v[k / 3][k % 3] = header.compact_geometry(k);
    Ellipsoid e;
    e.centre = v[0];
    e.axis1 = v[1];
    e.axis2 = v[2];
    e.axis3 = v[3];
    Status valid = e.Validate();
    if (!valid.ok()) return valid.WithContext("frame header");
    frame->ellipsoid = e;
    frame->pose.rotation = v[4];
    frame->pose.translation_mm = v[5];
  } else {
    Result<Ellipsoid> ellipsoid = FromProto(header.ellipsoid());
    if (!ellipsoid.ok()) return ellipsoid.status().WithContext("frame header");
    frame->ellipsoid = *ellipsoid;
    frame->pose = FromProto(header.pose());
  }
  if (!frame->pose.rotation.allFinite() || !frame->pose.translation_mm.allFinite())
    return InvalidData("frame header: pose is not finite");
  frame->timestamp_us = header.timestamp_us();
  frame->index = header.frame_index();
  return Status::Ok();
}

}  // namespace facecast
