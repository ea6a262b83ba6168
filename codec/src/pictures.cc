#include "pictures.h"

#include <algorithm>
#include <cmath>
#include <vector>

namespace facecast::av {

int LumaBits(int format) {
  // H.264/HEVC decoders return 4:0:0 streams as gray or as 4:2:0 with neutral chroma; only
  // the luma plane carries facecast data.
  switch (format) {
    case AV_PIX_FMT_GRAY8:
    case AV_PIX_FMT_YUV420P:
    case AV_PIX_FMT_YUVJ420P:
      return 8;
    case AV_PIX_FMT_GRAY10LE:
    case AV_PIX_FMT_YUV420P10LE:
      return 10;
    case AV_PIX_FMT_GRAY12LE:
    case AV_PIX_FMT_YUV420P12LE:
      return 12;
    default:
      return 0;
  }
}

namespace {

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

// std::lround for the codes of a picture (0 <= v < 2^16): truncation is floor there and
// v - floor(v) is exact, so "fraction >= 0.5 rounds up" is round-half-away-from-zero
// without the library call.
uint32_t RoundNonNegative(double v) {
  if (!(v >= 0.5)) return 0;
  const uint32_t whole = static_cast<uint32_t>(v);
  return whole + (v - whole >= 0.5 ? 1u : 0u);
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
  // Scratch reused between frames (every element is written before it is read).
  thread_local std::vector<double> codes;
  thread_local std::vector<uint8_t> valid, row_done;
  codes.resize(static_cast<size_t>(w) * h);
  valid.resize(codes.size());
  row_done.resize(static_cast<size_t>(h));
  const double code_mm = quantiser.step_mm();  // quantiser.Distance(code) = code * code_mm
  const uint8_t* source = packed.pixels.data();
  for (size_t k = 0; k < codes.size(); ++k) {
    const uint32_t code = PackedCode(source + 3 * k);
    valid[k] = code != 0;
    codes[k] = code == 0 ? 0.0
                         : std::clamp((code * code_mm - window.min_mm) / step, 0.0,
                                      static_cast<double>(max_code));
  }
  // Rows first, then every column through the rows that had no valid sample.
  bool all_rows = true;
  for (int y = 0; y < h; ++y) {
    row_done[y] =
        FillLine(&codes[static_cast<size_t>(y) * w], &valid[static_cast<size_t>(y) * w], w, 1);
    all_rows = all_rows && row_done[y];
  }
  // The column pass in row order: the valid samples of every column are the same rows, so
  // each missing row is the same per-column expression FillLine would evaluate.
  auto row_at = [&](int y) { return &codes[static_cast<size_t>(y) * w]; };
  if (!all_rows) {
    int previous = -1;
    for (int y = 0; y <= h; ++y) {
      if (y < h && !row_done[y]) continue;
      for (int m = previous + 1; m < y; ++m) {
        double* out = row_at(m);
        if (previous < 0 && y == h) {
          std::fill(out, out + w, max_code / 2.0);  // no valid sample anywhere
        } else if (previous < 0 || y == h) {
          const double* from = row_at(previous < 0 ? y : previous);
          std::copy(from, from + w, out);
        } else {
          const double* a = row_at(previous);
          const double* b = row_at(y);
          for (int x = 0; x < w; ++x)
            out[x] = a[x] + (b[x] - a[x]) * (m - previous) / (y - previous);
        }
      }
      previous = y;
    }
  }
  for (int y = 0; y < h; ++y) {
    const double* row = &codes[static_cast<size_t>(y) * w];
    uint8_t* out = frame->data[0] + static_cast<ptrdiff_t>(y) * frame->linesize[0];
    if (bits == 8) {
      for (int x = 0; x < w; ++x) out[x] = static_cast<uint8_t>(RoundNonNegative(row[x]));
    } else {
      for (int x = 0; x < w; ++x) {
        const uint32_t value = RoundNonNegative(row[x]);
        out[2 * x] = static_cast<uint8_t>(value);
        out[2 * x + 1] = static_cast<uint8_t>(value >> 8);
      }
    }
  }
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

WindowedCodeTable::WindowedCodeTable(const DisplacementQuantiser& quantiser,
                                     const DisplacementWindow& window)
    : quantiser_(quantiser), window_(window) {
  codes_.resize(size_t{1} << window.bits);
  for (size_t s = 0; s < codes_.size(); ++s) codes_[s] = Direct(static_cast<uint32_t>(s));
}

uint32_t WindowedCodeTable::Direct(uint32_t sample) const {
  return quantiser_.Code(window_.min_mm + sample * window_.step_mm());
}

Status PackWindowedDisplacement(const AVFrame* displacement, const AVFrame* mask,
                                const WindowedCodeTable& codes, ImageRgb8* packed) {
  const int bits = LumaBits(displacement->format);
  if (bits != codes.window().bits || LumaBits(mask->format) != 8 ||
      displacement->width != mask->width || displacement->height != mask->height)
    return InvalidData("decoded displacement and mask pictures do not match the stream header");
  const int w = displacement->width, h = displacement->height;
  if (packed->width != w || packed->height != h) *packed = ImageRgb8(w, h);
  for (int y = 0; y < h; ++y) {
    const uint8_t* mask_row = mask->data[0] + static_cast<ptrdiff_t>(y) * mask->linesize[0];
    const uint8_t* row =
        displacement->data[0] + static_cast<ptrdiff_t>(y) * displacement->linesize[0];
    uint8_t* p = packed->At(0, y);
    for (int x = 0; x < w; ++x, p += 3) {
      // Lossless mask: exactly 0 or 255; anything else is corruption, read as "valid" >= 128.
      const uint32_t sample = bits == 8 ? row[x]
                                        : static_cast<uint32_t>(row[2 * x]) |
                                              (static_cast<uint32_t>(row[2 * x + 1]) << 8);
      const uint32_t code = mask_row[x] >= 128 ? codes.Code(sample) : 0;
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
                                 kColourSwsFlags, nullptr, nullptr, nullptr));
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
  FACECAST_RETURN_IF_ERROR(PrepareFrameToRgb(frame->width, frame->height));
  if (tables_ && tables_->width() == frame->width && tables_->height() == frame->height) {
    tables_->Convert(frame, image->pixels.data(), image->width * 3);
    return Status::Ok();
  }
  if (!to_rgb_)
    to_rgb_.reset(sws_getContext(frame->width, frame->height, AV_PIX_FMT_YUV420P, frame->width,
                                 frame->height, AV_PIX_FMT_RGB24, kColourSwsFlags, nullptr, nullptr,
                                 nullptr));
  if (!to_rgb_) return Internal("cannot create the YUV to RGB converter");
  uint8_t* destination[1] = {image->pixels.data()};
  const int stride[1] = {image->width * 3};
  sws_scale(to_rgb_.get(), frame->data, frame->linesize, 0, frame->height, destination, stride);
  return Status::Ok();
}

Status ColourConverter::PrepareFrameToRgb(int width, int height) {
  if (prepared_) return Status::Ok();
  tables_ = Yuv420ToRgb::For(width, height);  // null: sws_scale, created on first use
  prepared_ = true;
  return Status::Ok();
}

}  // namespace facecast::av
