#include "pictures.h"

#include <algorithm>
#include <cmath>
#include <vector>

namespace facecast::av {
namespace {

}  // namespace

int LumaBits(int format) {
  // H.264/HEVC decoders return 4:0:0 streams as gray or as 4:2:0 with neutral chroma; only
  // the luma plane carries facecast data.
  switch (format) {
    case AV_PIX_FMT_GRAY8:
    case AV_PIX_FMT_YUV420P:
    case AV_PIX_FMT_YUVJ420P: return 8;
    case AV_PIX_FMT_GRAY10LE:
    case AV_PIX_FMT_YUV420P10LE: return 10;
    case AV_PIX_FMT_GRAY12LE:
    case AV_PIX_FMT_YUV420P12LE: return 12;
    default: return 0;
  }
}

namespace {

uint32_t SampleAt(const AVFrame* frame, int x, int y) {
  const uint8_t* row = frame->data[0] + static_cast<ptrdiff_t>(y) * frame->linesize[0];
  if (LumaBits(frame->format) == 8) return row[x];
  return static_cast<uint32_t>(row[2 * x]) | (static_cast<uint32_t>(row[2 * x + 1]) << 8);
}

void StoreAt(AVFrame* frame, int x, int y, uint32_t value) {
  uint8_t* row = frame->data[0] + static_cast<ptrdiff_t>(y) * frame->linesize[0];
  if (LumaBits(frame->format) == 8) {
    row[x] = static_cast<uint8_t>(value);
  } else {
    row[2 * x] = static_cast<uint8_t>(value);
    row[2 * x + 1] = static_cast<uint8_t>(value >> 8);
  }
}

// Fills the gaps of `values` (valid[k] == 0) along one line by linear interpolation between
// the nearest valid samples, constant beyond the ends. Returns false when no sample is valid.
bool FillLine(double* values, const uint8_t* valid, int n, int stride) {
  int previous = -1;
  for (int k = 0; k < n; ++k) {
    if (!valid[k * stride]) continue;
    if (previous < 0) {
      for (int m = 0; m < k; ++m) values[m * stride] = values[k * stride];
    } else if (k - previous > 1) {
      const double a = values[previous * stride], b = values[k * stride];
      for (int m = previous + 1; m < k; ++m)
        values[m * stride] = a + (b - a) * (m - previous) / (k - previous);
    }
    previous = k;
  }
  if (previous < 0) return false;
  for (int m = previous + 1; m < n; ++m) values[m * stride] = values[previous * stride];
  return true;
}

}  // namespace

Status FillWindowedDisplacement(const ImageRgb8& packed, const DisplacementQuantiser& quantiser,
                                const DisplacementWindow& window, AVFrame* frame) {
  const int bits = LumaBits(frame->format);
  if (bits != window.bits) return Internal("displacement picture format does not match the window");
  if (frame->width != packed.width || frame->height != packed.height)
    return InvalidArgument("displacement map size does not match the encoder");
  const int w = packed.width, h = packed.height;
  const uint32_t max_code = (1u << bits) - 1;
  const double step = window.step_mm();
  std::vector<double> codes(static_cast<size_t>(w) * h, 0.0);
  std::vector<uint8_t> valid(codes.size(), 0), row_done(static_cast<size_t>(h), 0);
  for (size_t k = 0; k < codes.size(); ++k) {
    const uint32_t code = PackedCode(&packed.pixels[3 * k]);
    if (code == 0) continue;
    valid[k] = 1;
    codes[k] = std::clamp((quantiser.Distance(code) - window.min_mm) / step, 0.0,
                          static_cast<double>(max_code));
  }
  // Rows first, then every column through the rows that had no valid sample.
  for (int y = 0; y < h; ++y)
    row_done[y] = FillLine(&codes[static_cast<size_t>(y) * w], &valid[static_cast<size_t>(y) * w], w, 1);
  for (int x = 0; x < w; ++x) {
    std::vector<double> column(static_cast<size_t>(h));
    for (int y = 0; y < h; ++y) column[y] = codes[static_cast<size_t>(y) * w + x];
    if (!FillLine(column.data(), row_done.data(), h, 1)) std::fill(column.begin(), column.end(), max_code / 2.0);
    for (int y = 0; y < h; ++y)
      if (!row_done[y]) codes[static_cast<size_t>(y) * w + x] = column[y];
  }
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      StoreAt(frame, x, y, static_cast<uint32_t>(std::lround(codes[static_cast<size_t>(y) * w + x])));
  return Status::Ok();
}

Status FillMask(const ImageRgb8& packed, AVFrame* frame) {
  if (frame->format != AV_PIX_FMT_GRAY8 || frame->width != packed.width ||
      frame->height != packed.height)
    return Internal("mask picture does not match the map");
  for (int y = 0; y < packed.height; ++y) {
    uint8_t* row = frame->data[0] + static_cast<ptrdiff_t>(y) * frame->linesize[0];
    for (int x = 0; x < packed.width; ++x) row[x] = PackedCode(packed.At(x, y)) ? 255 : 0;
  }
  return Status::Ok();
}

Status PackWindowedDisplacement(const AVFrame* displacement, const AVFrame* mask,
                                const DisplacementQuantiser& quantiser,
                                const DisplacementWindow& window, ImageRgb8* packed) {
  if (LumaBits(displacement->format) != window.bits || LumaBits(mask->format) != 8 ||
      displacement->width != mask->width || displacement->height != mask->height)
    return InvalidData("decoded displacement and mask pictures do not match the stream header");
  const int w = displacement->width, h = displacement->height;
  if (packed->width != w || packed->height != h) *packed = ImageRgb8(w, h);
  const double step = window.step_mm();
  for (int y = 0; y < h; ++y) {
    const uint8_t* mask_row = mask->data[0] + static_cast<ptrdiff_t>(y) * mask->linesize[0];
    for (int x = 0; x < w; ++x) {
      // Lossless mask: exactly 0 or 255; anything else is corruption, read as "valid" >= 128.
      const uint32_t code = mask_row[x] >= 128
                                ? quantiser.Code(window.min_mm + SampleAt(displacement, x, y) * step)
                                : 0;
      uint8_t* p = packed->At(x, y);
      p[0] = static_cast<uint8_t>(code >> 16);
      p[1] = static_cast<uint8_t>(code >> 8);
      p[2] = static_cast<uint8_t>(code);
    }
  }
  return Status::Ok();
}

Status ColourConverter::RgbToFrame(const ImageRgb8& image, AVFrame* frame) {
  if (frame->width != image.width || frame->height != image.height)
    return InvalidArgument("texture size does not match the encoder");
  if (!to_yuv_)
    to_yuv_.reset(sws_getContext(image.width, image.height, AV_PIX_FMT_RGB24, frame->width,
                                 frame->height, static_cast<AVPixelFormat>(frame->format),
                                 SWS_BICUBIC | SWS_ACCURATE_RND | SWS_BITEXACT, nullptr, nullptr,
                                 nullptr));
  if (!to_yuv_) return Internal("cannot create the RGB to YUV converter");
  const uint8_t* source[1] = {image.pixels.data()};
  const int stride[1] = {image.width * 3};
  sws_scale(to_yuv_.get(), source, stride, 0, image.height, frame->data, frame->linesize);
  return Status::Ok();
}

Status ColourConverter::FrameToRgb(const AVFrame* frame, ImageRgb8* image) {
  if (frame->format != AV_PIX_FMT_YUV420P) return CopyFrameToRgb(frame, image);
  if (image->width != frame->width || image->height != frame->height)
    *image = ImageRgb8(frame->width, frame->height);
  if (!to_rgb_)
    to_rgb_.reset(sws_getContext(frame->width, frame->height, AV_PIX_FMT_YUV420P, frame->width,
                                 frame->height, AV_PIX_FMT_RGB24,
                                 SWS_BICUBIC | SWS_ACCURATE_RND | SWS_BITEXACT, nullptr, nullptr,
                                 nullptr));
  if (!to_rgb_) return Internal("cannot create the YUV to RGB converter");
  uint8_t* destination[1] = {image->pixels.data()};
  const int stride[1] = {image->width * 3};
  sws_scale(to_rgb_.get(), frame->data, frame->linesize, 0, frame->height, destination, stride);
  return Status::Ok();
}

}  // namespace facecast::av
