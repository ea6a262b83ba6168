// The reference decoder: coded frames in, EllipsoidFrames (bit-exact maps in lossless mode)
// out. Triangulation to meshes is in mesh.h.
#pragma once

#include <memory>

#include "facecast/capture/maps.h"
#include "facecast/capture/status.h"
#include "facecast/codec/encoder.h"
#include "facecast/proto/stream.pb.h"

namespace facecast {

class FrameDecoder {
 public:
  /// Validates `header` (ValidateStreamHeader) and opens both video decoders.
  static Result<std::unique_ptr<FrameDecoder>> Create(const proto::StreamHeader& header);
  virtual ~FrameDecoder() = default;

  /// Decodes one coded frame. Corrupted packets give kInvalidData; the decoder stays usable
  /// and recovers at the next keyframe.
  virtual Status SendFrame(const EncodedFrame& frame) = 0;
  /// Next decoded frame, or kNeedMoreInput.
  virtual Status ReceiveFrame(EllipsoidFrame* out) = 0;
};

}  // namespace facecast
