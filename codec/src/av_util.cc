#include "av_util.h"

#include <cstring>

namespace facecast::av {

Status FillFrameFromRgb(const ImageRgb8& image, AVFrame* frame) {
  if (frame->width != image.width || frame->height != image.height)
    return InvalidArgument("image size does not match the encoder");
  const int w = image.width;
  for (int y = 0; y < image.height; ++y) {
    const uint8_t* src = image.At(0, y);
    switch (frame->format) {
      case AV_PIX_FMT_RGB24:
        std::memcpy(frame->data[0] + static_cast<ptrdiff_t>(y) * frame->linesize[0], src,
                    static_cast<size_t>(w) * 3);
        break;
      case AV_PIX_FMT_GBRP: {
        uint8_t* g = frame->data[0] + static_cast<ptrdiff_t>(y) * frame->linesize[0];
        uint8_t* b = frame->data[1] + static_cast<ptrdiff_t>(y) * frame->linesize[1];
        uint8_t* r = frame->data[2] + static_cast<ptrdiff_t>(y) * frame->linesize[2];
        for (int x = 0; x < w; ++x) {
          r[x] = src[3 * x];
          g[x] = src[3 * x + 1];
          b[x] = src[3 * x + 2];
        }
        break;
      }
      case AV_PIX_FMT_BGR0: {
        uint8_t* dst = frame->data[0] + static_cast<ptrdiff_t>(y) * frame->linesize[0];
        for (int x = 0; x < w; ++x) {
          dst[4 * x] = src[3 * x + 2];
          dst[4 * x + 1] = src[3 * x + 1];
          dst[4 * x + 2] = src[3 * x];
          dst[4 * x + 3] = 0;
        }
        break;
      }
      default:
        return Unsupported("pixel format " + std::to_string(frame->format) + " not supported");
    }
  }
  return Status::Ok();
}

Status CopyFrameToRgb(const AVFrame* frame, ImageRgb8* image) {
  if (image->width != frame->width || image->height != frame->height ||
      image->pixels.size() != static_cast<size_t>(frame->width) * frame->height * 3)
    *image = ImageRgb8(frame->width, frame->height);
  const int w = frame->width;
  for (int y = 0; y < frame->height; ++y) {
    uint8_t* dst = image->At(0, y);
    switch (frame->format) {
      case AV_PIX_FMT_RGB24:
        std::memcpy(dst, frame->data[0] + static_cast<ptrdiff_t>(y) * frame->linesize[0],
                    static_cast<size_t>(w) * 3);
        break;
      case AV_PIX_FMT_GBRP: {
        const uint8_t* g = frame->data[0] + static_cast<ptrdiff_t>(y) * frame->linesize[0];
        const uint8_t* b = frame->data[1] + static_cast<ptrdiff_t>(y) * frame->linesize[1];
        const uint8_t* r = frame->data[2] + static_cast<ptrdiff_t>(y) * frame->linesize[2];
        for (int x = 0; x < w; ++x) {
          dst[3 * x] = r[x];
          dst[3 * x + 1] = g[x];
          dst[3 * x + 2] = b[x];
        }
        break;
      }
      case AV_PIX_FMT_BGR0: {
        const uint8_t* src = frame->data[0] + static_cast<ptrdiff_t>(y) * frame->linesize[0];
        for (int x = 0; x < w; ++x) {
          dst[3 * x] = src[4 * x + 2];
          dst[3 * x + 1] = src[4 * x + 1];
          dst[3 * x + 2] = src[4 * x];
        }
        break;
      }
      default:
        return InvalidData("decoded pixel format " + std::to_string(frame->format) +
                           " is not the one the stream header announces");
    }
  }
  return Status::Ok();
}

}  // namespace facecast::av
