// Picture helpers shared by the codec sources (private). The RAII owners of FFmpeg handles
// and FFmpeg errors as Status are facecast::av's (facecast/av/ffmpeg.h), shared with speech.
#pragma once

#include "facecast/av/ffmpeg.h"
#include "facecast/model/maps.h"
#include "facecast/model/status.h"

namespace facecast::av {

/// Copies an interleaved RGB image into `frame` (already allocated in `frame->format`),
/// permuting channels only, so the conversion is exact. Supports rgb24, gbrp and bgr0.
Status FillFrameFromRgb(const ImageRgb8& image, AVFrame* frame);
/// Inverse of FillFrameFromRgb for a decoded frame of the same formats.
Status CopyFrameToRgb(const AVFrame* frame, ImageRgb8* image);

}  // namespace facecast::av
