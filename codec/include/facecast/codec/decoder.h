// The reference decoder: coded frames in, EllipsoidFrames (bit-exact maps in lossless mode)
// out. Triangulation to meshes is in mesh.h.
#pragma once

#include <memory>

#include "facecast/codec/encoder.h"
#include "facecast/model/maps.h"
#include "facecast/model/status.h"
#include "facecast/proto/stream.pb.h"

namespace facecast {

/// CRC-32 (zlib) of an image's pixel bytes, as carried by lossless frame headers.
uint32_t PictureCrc32(const ImageRgb8& image);

class FrameDecoder {
 public:
  /// Validates `header` (ValidateStreamHeader) and opens both video decoders.
  static Result<std::unique_ptr<FrameDecoder>> Create(const proto::StreamHeader& header);
  virtual ~FrameDecoder() = default;

  /// Decodes one coded frame. Corrupted packets give kInvalidData; the decoder then drops
  /// everything up to the next keyframe, which it decodes normally. A lossless frame whose
  /// decoded pictures fail their CRC-32 is refused the same way.
  virtual Status SendFrame(const EncodedFrame& frame) = 0;
  /// Next decoded frame, or kNeedMoreInput.
  virtual Status ReceiveFrame(EllipsoidFrame* out) = 0;
};

}  // namespace facecast
