// RAII owners for FFmpeg handles and small helpers shared by the codec sources (private).
#pragma once

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/error.h>
#include <libavutil/frame.h>
}

#include <memory>
#include <string>

#include "facecast/capture/maps.h"
#include "facecast/capture/status.h"

namespace facecast::av {

struct CodecContextDeleter {
  void operator()(AVCodecContext* context) const { avcodec_free_context(&context); }
};
struct FrameDeleter {
  void operator()(AVFrame* frame) const { av_frame_free(&frame); }
};
struct PacketDeleter {
  void operator()(AVPacket* packet) const { av_packet_free(&packet); }
};
struct DictionaryDeleter {
  void operator()(AVDictionary* dictionary) const { av_dict_free(&dictionary); }
};
using CodecContextPtr = std::unique_ptr<AVCodecContext, CodecContextDeleter>;
using FramePtr = std::unique_ptr<AVFrame, FrameDeleter>;
using PacketPtr = std::unique_ptr<AVPacket, PacketDeleter>;

/// FFmpeg's message for an error code, e.g. "Invalid data found when processing input".
std::string ErrorString(int error);
/// Status for a negative FFmpeg return value; `what` names the failed operation.
Status ToStatus(int error, const std::string& what);

/// Copies an interleaved RGB image into `frame` (already allocated in `frame->format`),
/// permuting channels only, so the conversion is exact. Supports rgb24, gbrp and bgr0.
Status FillFrameFromRgb(const ImageRgb8& image, AVFrame* frame);
/// Inverse of FillFrameFromRgb for a decoded frame of the same formats.
Status CopyFrameToRgb(const AVFrame* frame, ImageRgb8* image);

/// Silences FFmpeg's log below errors once per process (decoders of hostile input are noisy).
void QuietLogs();

}  // namespace facecast::av
