// One libavcodec encoder or decoder of a facecast video track (private to codec/).
#pragma once

#include <deque>
#include <functional>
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

/// How a track encoder controls its rate.
struct TrackRate {
  bool lossless = true;
  int64_t bitrate_bps = 0;  ///< > 0: average bit rate with a one-second VBV buffer
  double crf = 23;          ///< used when bitrate_bps == 0 and not lossless
};

/// Fills an allocated AVFrame of the track's pixel format from a source picture.
using PictureFill = std::function<Status(AVFrame*)>;

class TrackEncoder {
 public:
  /// Opens the encoder for a track already described in `track` (codec, size, pixel
  /// format); fills `track->extradata`.
  static Result<TrackEncoder> Open(VideoCodec codec, const EncoderOptions& options,
                                   const TrackRate& rate, int fps_num, int fps_den,
                                   proto::VideoTrack* track);
  /// Sends one picture (pts in frames); `fill` writes it into the encoder's frame.
  Status Send(const PictureFill& fill, int64_t pts, bool force_keyframe);
  Status Flush();
  /// Moves every packet the encoder has ready into `out`.
  Status Drain(std::deque<TrackPacket>* out);
  /// Changes the constant-quality factor from the next frame on (x264 only).
  Status SetCrf(double crf);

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
  /// Next decoded picture (owned by the decoder, valid until the next call) and its pts,
  /// or kNeedMoreInput.
  Status Receive(const AVFrame** picture, int64_t* pts);
  /// Reopens the decoder, dropping every reference picture and queued output (after
  /// corruption: a flushed H.264 decoder can still mix a damaged IDR into the next one).
  Status Reset();

 private:
  CodecContextPtr context_;
  FramePtr frame_;
  PacketPtr packet_;
  int width_ = 0, height_ = 0;
  AVPixelFormat format_ = AV_PIX_FMT_NONE;
  proto::VideoTrack track_;
};

}  // namespace facecast::av
