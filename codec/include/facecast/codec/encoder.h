// The facecast encoder: EllipsoidFrames in, coded frames (a FrameHeader plus one packet per
// video track) out, with FFmpeg's send/receive pattern.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "facecast/codec/audio.h"
#include "facecast/codec/options.h"
#include "facecast/model/maps.h"
#include "facecast/model/status.h"
#include "facecast/proto/stream.pb.h"

namespace facecast {

/// One coded frame: the frame header and the coded packets of both video tracks. The same
/// object is muxed into an archive or sent as a FramePacket on a live stream.
struct EncodedFrame {
  proto::FrameHeader header;
  std::vector<uint8_t> displacement;  ///< one libavcodec packet of the displacement track
  std::vector<uint8_t> texture;       ///< one libavcodec packet of the texture track
  std::vector<uint8_t> mask;          ///< lossy mode: one packet of the lossless mask track
  /// Audio packets starting within this frame's interval, in order; their pts are
  /// header.audio_pts + k * frame_samples (the archive and the live framing keep them so).
  std::vector<AudioPacket> audio;
};

/// Figures an encoder reports about itself.
struct EncoderStats {
  double last_displacement_rms_mm = 0;  ///< error-bound mode: RMS of the last frame (mm)
  double displacement_crf = 0;          ///< error-bound mode: current quality setting
  int frames_over_bound = 0;            ///< error-bound mode: frames whose RMS exceeded it
  double texture_crf = 0;               ///< closed-loop modes: current texture quality
  double last_texture_psnr_db =
      0;  ///< automatic split: PSNR of the last measured texture (every 2nd inter frame, dB)
  int64_t bits_spent = 0;    ///< bits of every coded frame so far (all tracks +
                             ///< frame headers)
  int64_t frames_coded = 0;  ///< frames whose bits are in bits_spent
};

/// One line saying where a rate-controlled lossy coding (options.bitrate_bps > 0) could not
/// hold its quality or its rate, from the encoder's final `stats` at `fps` frames per second:
/// the total over 5 % above the target (the exact mask and the frame headers are not
/// rate-controlled), the automatic split's texture PSNR more than 1 dB under
/// options.texture_psnr_db, or the displacement track at its coarsest setting (CRF >= 50).
/// Empty when none happened, or for lossless and constant-quality coding.
std::string QualityShortfallNote(const EncoderOptions& options, const EncoderStats& stats,
                                 double fps);

class FrameEncoder {
 public:
  /// Opens the track encoders. The stream header (extradata included) is complete on
  /// return, except in lossy mode with an automatic displacement window, where the first
  /// SendFrame sets the window and completes it; send header() before any coded frame.
  static Result<std::unique_ptr<FrameEncoder>> Create(const StreamParams& params,
                                                      const EncoderOptions& options);
  virtual ~FrameEncoder() = default;

  virtual const proto::StreamHeader& header() const = 0;

  /// Queues a frame; its maps must match the stream's sizes. nullptr starts flushing.
  virtual Status SendFrame(const EllipsoidFrame* frame) = 0;
  /// Next coded frame; kNeedMoreInput when the encoders need more frames, kEndOfStream
  /// after a flush has drained.
  virtual Status ReceiveFrame(EncodedFrame* out) = 0;
  /// Makes the next frame sent a keyframe (e.g. on a subscriber's request).
  virtual void RequestKeyframe() = 0;
  virtual EncoderStats stats() const = 0;
};

}  // namespace facecast
