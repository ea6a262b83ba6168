// What a publisher sends: a stream header, then frame messages one tick at a time at the
// header's frame rate. Three sources: the procedural head through the live encoder, a
// facecast archive, and viseme mode (VisemeStreamSource). `facecast publish` paces them.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "facecast/client/viseme_mode.h"
#include "facecast/codec/options.h"
#include "facecast/model/maps.h"
#include "facecast/model/status.h"
#include "facecast/proto/stream.pb.h"

namespace facecast::client {

class FrameSource {
 public:
  virtual ~FrameSource() = default;
  /// The stream header, sent before the first frame.
  virtual const proto::StreamHeader& header() const = 0;
  /// The frames of the next tick, appended to `out` (none while an encoder holds frames
  /// back). `keyframe_wanted`: a subscriber asked for a keyframe, or the publisher
  /// reconnected. kEndOfStream once the source is exhausted; other errors end the stream.
  virtual Status Next(bool keyframe_wanted, std::vector<proto::FramePacket>* out) = 0;
  /// After the last Next: the frames still held back (the encoder's), appended to `out`.
  virtual Status Flush(std::vector<proto::FramePacket>* /*out*/) { return Status::Ok(); }
  /// False when keyframe requests cannot be honoured (an archive keeps its GOPs).
  virtual bool makes_keyframes() const { return true; }
  /// The EndOfStream reason once the source is exhausted.
  virtual const char* end_reason() const { return "source finished"; }
  /// Frames per second from the header (25 when the header has none).
  double frame_rate() const;
};

/// Produces frame `index` of a live performance (0, 1, 2, ... in order).
using FrameProducer = std::function<Result<EllipsoidFrame>(uint32_t index)>;

/// Frames from `producer`, encoded live with `encoder` (the stream's sizes and frame rate in
/// `params`); keyframe requests make the encoder emit a keyframe. Endless: the caller decides
/// when to stop; an error of the producer ends the stream.
Result<std::unique_ptr<FrameSource>> MakeLiveSource(const StreamParams& params,
                                                    const EncoderOptions& encoder,
                                                    FrameProducer producer);

/// The procedural head (default ProceduralHeadOptions) through MakeLiveSource at the head's
/// frame rate.
Result<std::unique_ptr<FrameSource>> MakeLiveHeadSource(const EncoderOptions& encoder);

/// The coded frames of a facecast archive, in order; end reason "end of archive".
Result<std::unique_ptr<FrameSource>> MakeArchiveSource(const std::string& path);

/// A viseme-mode stream (one VisemeStreamSource packet per tick).
std::unique_ptr<FrameSource> MakeVisemeSource(std::unique_ptr<VisemeStreamSource> visemes);

}  // namespace facecast::client
