// The per-frame header of the stream (proto/stream.proto FrameHeader, docs/format.md §5):
// what travels beside every frame's pictures, built from and applied to an EllipsoidFrame.
#pragma once

#include "facecast/model/maps.h"
#include "facecast/model/status.h"
#include "facecast/proto/stream.pb.h"

namespace facecast {

/// Frame header of an EllipsoidFrame (pts = index unless the caller overrides it). With
/// `compact`, ellipsoid and pose travel as float32 in compact_geometry (lossy streams).
proto::FrameHeader MakeFrameHeader(const EllipsoidFrame& frame, bool keyframe,
                                   bool compact = false);
/// Copies ellipsoid, pose, timestamp and index from a header into `frame`. Fails on a
/// degenerate ellipsoid, a non-finite pose or a compact geometry of the wrong length.
[[nodiscard]] Status ApplyFrameHeader(const proto::FrameHeader& header, EllipsoidFrame* frame);

}  // namespace facecast
