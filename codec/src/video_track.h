// One libavcodec encoder or decoder of a facecast video track (private to codec/).
#pragma once

#include <deque>
#include <string>

#include "av_util.h"
#include "facecast/codec/options.h"
#include "facecast/proto/stream.pb.h"

namespace facecast::av {

/// A coded packet leaving a track encoder.
struct TrackPacket {
  int64_t pts = 0;
  bool keyframe = false;
  std::vector<uint8_t> data;
};

class TrackEncoder {
 public:
  /// Opens the encoder for `codec` at `width` x `height`; fills `track->extradata`.
  static Result<TrackEncoder> Open(VideoCodec codec, int width, int height,
                                   const EncoderOptions& options, int fps_num, int fps_den,
                                   proto::VideoTrack* track);
  /// Sends one image (pts in frames); nullptr flushes.
  Status Send(const ImageRgb8* image, int64_t pts, bool force_keyframe);
  /// Moves every packet the encoder has ready into `out`.
  Status Drain(std::deque<TrackPacket>* out);

 private:
  CodecContextPtr context_;
  FramePtr frame_;
  PacketPtr packet_;
};

class TrackDecoder {
 public:
  /// Opens the decoder for a validated track description.
  static Result<TrackDecoder> Open(const proto::VideoTrack& track);
  /// Decodes one packet; kInvalidData for corrupted input.
  Status Send(const std::vector<uint8_t>& data, int64_t pts, bool keyframe);
  /// Next decoded image with its pts, or kNeedMoreInput.
  Status Receive(ImageRgb8* image, int64_t* pts);

 private:
  CodecContextPtr context_;
  FramePtr frame_;
  PacketPtr packet_;
  int width_ = 0, height_ = 0;
  AVPixelFormat format_ = AV_PIX_FMT_NONE;
};

}  // namespace facecast::av
