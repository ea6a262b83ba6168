// The codec's private picture conversions (codec/src/pictures.h): the windowed displacement
// packing must stay exactly what it was when the stream format was fixed, however it is
// computed.
#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <vector>

#include "pictures.h"

extern "C" {
#include <libavutil/frame.h>
}

namespace facecast::av {
namespace {

struct FrameDeleter {
  void operator()(AVFrame* frame) const { av_frame_free(&frame); }
};
using Frame = std::unique_ptr<AVFrame, FrameDeleter>;

Frame MakeFrame(AVPixelFormat format, int w, int h) {
  Frame frame(av_frame_alloc());
  frame->format = format;
  frame->width = w;
  frame->height = h;
  EXPECT_EQ(av_frame_get_buffer(frame.get(), 0), 0);
  return frame;
}

uint32_t Sample(const AVFrame* frame, int x, int y) {
  const uint8_t* row = frame->data[0] + static_cast<ptrdiff_t>(y) * frame->linesize[0];
  if (LumaBits(frame->format) == 8) return row[x];
  return row[2 * x] | (static_cast<uint32_t>(row[2 * x + 1]) << 8);
}

// The fill as first written: clamp to the window, interpolate the gaps along rows, then along
// columns through the rows without a valid sample, round with std::lround.
std::vector<uint32_t> ReferenceFill(const ImageRgb8& packed, const DisplacementQuantiser& q,
                                    const DisplacementWindow& window) {
  const int w = packed.width, h = packed.height;
  const uint32_t max_code = (1u << window.bits) - 1;
  std::vector<double> codes(static_cast<size_t>(w) * h, 0.0);
  std::vector<uint8_t> valid(codes.size(), 0), row_done(static_cast<size_t>(h), 0);
  for (size_t k = 0; k < codes.size(); ++k) {
    const uint32_t code = PackedCode(&packed.pixels[3 * k]);
    if (code == 0) continue;
    valid[k] = 1;
    codes[k] = std::clamp((q.Distance(code) - window.min_mm) / window.step_mm(), 0.0,
                          static_cast<double>(max_code));
  }
  auto fill = [](double* values, const uint8_t* ok, int n) {
    int previous = -1;
    for (int k = 0; k < n; ++k) {
      if (!ok[k]) continue;
      if (previous < 0) {
        for (int m = 0; m < k; ++m) values[m] = values[k];
      } else {
        for (int m = previous + 1; m < k; ++m)
          values[m] =
              values[previous] + (values[k] - values[previous]) * (m - previous) / (k - previous);
      }
      previous = k;
    }
    if (previous < 0) return false;
    for (int m = previous + 1; m < n; ++m) values[m] = values[previous];
    return true;
  };
  for (int y = 0; y < h; ++y)
    row_done[y] = fill(&codes[static_cast<size_t>(y) * w], &valid[static_cast<size_t>(y) * w], w);
  for (int x = 0; x < w; ++x) {
    std::vector<double> column(static_cast<size_t>(h));
    for (int y = 0; y < h; ++y) column[y] = codes[static_cast<size_t>(y) * w + x];
    if (!fill(column.data(), row_done.data(), h))
      std::fill(column.begin(), column.end(), max_code / 2.0);
    for (int y = 0; y < h; ++y)
      if (!row_done[y]) codes[static_cast<size_t>(y) * w + x] = column[y];
  }
  std::vector<uint32_t> out(codes.size());
  for (size_t k = 0; k < codes.size(); ++k) out[k] = static_cast<uint32_t>(std::lround(codes[k]));
  return out;
}

void SetCode(ImageRgb8* image, int x, int y, uint32_t code) {
  uint8_t* p = image->At(x, y);
  p[0] = static_cast<uint8_t>(code >> 16);
  p[1] = static_cast<uint8_t>(code >> 8);
  p[2] = static_cast<uint8_t>(code);
}

// Maps with scattered holes, whole invalid rows (top, middle, bottom), codes outside the
// window on both sides, and one map with no valid pixel at all.
std::vector<ImageRgb8> TestMaps(const DisplacementQuantiser& q, int w, int h) {
  std::vector<ImageRgb8> maps;
  uint32_t state = 99;
  auto next = [&] { return (state = state * 1664525u + 1013904223u) >> 8; };
  for (int variant = 0; variant < 4; ++variant) {
    ImageRgb8 map(w, h);
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        const uint32_t u = next();
        const bool empty_row =
            variant >= 1 && (y == 0 || y == h / 2 || y == h / 2 + 1 || y == h - 1);
        const bool hole = variant == 3 || empty_row || u % 5 == 0;
        SetCode(&map, x, y, hole ? 0 : q.Code(80.0 + (u % 10000) * 0.01));  // 80..180 mm
      }
    }
    maps.push_back(std::move(map));
  }
  return maps;
}

TEST(CodecPictures, WindowedFillEqualsTheReference) {
  const DisplacementQuantiser q;
  for (const auto& [format, bits] :
       {std::pair{AV_PIX_FMT_GRAY8, 8}, std::pair{AV_PIX_FMT_GRAY10LE, 10},
        std::pair{AV_PIX_FMT_GRAY12LE, 12}}) {
    const DisplacementWindow window{90.0, 170.0, bits};  // some codes fall outside
    for (const ImageRgb8& map : TestMaps(q, 37, 23)) {
      Frame frame = MakeFrame(format, map.width, map.height);
      ASSERT_TRUE(FillWindowedDisplacement(map, q, window, frame.get()).ok());
      const std::vector<uint32_t> expected = ReferenceFill(map, q, window);
      for (int y = 0; y < map.height; ++y)
        for (int x = 0; x < map.width; ++x)
          ASSERT_EQ(Sample(frame.get(), x, y), expected[static_cast<size_t>(y) * map.width + x])
              << bits << " bits at " << x << "," << y;
    }
  }
}

TEST(CodecPictures, WindowedCodeTableEqualsTheDirectCode) {
  const DisplacementQuantiser q(450.0);
  for (int bits : {8, 10, 12}) {
    const DisplacementWindow window{37.0, 211.0, bits};
    const WindowedCodeTable table(q, window);
    for (uint32_t s = 0; s < (1u << bits) + 300; ++s)  // beyond the table: direct evaluation
      ASSERT_EQ(table.Code(s), q.Code(window.min_mm + s * window.step_mm())) << bits << " " << s;
  }
}

TEST(CodecPictures, PackWindowedDisplacementFollowsTheMask) {
  const DisplacementQuantiser q;
  const DisplacementWindow window{90.0, 170.0, 10};
  const WindowedCodeTable table(q, window);
  const int w = 19, h = 7;
  Frame d = MakeFrame(AV_PIX_FMT_GRAY10LE, w, h), m = MakeFrame(AV_PIX_FMT_GRAY8, w, h);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const uint32_t s = static_cast<uint32_t>((x * 131 + y * 71) % 1024);
      d->data[0][y * d->linesize[0] + 2 * x] = static_cast<uint8_t>(s);
      d->data[0][y * d->linesize[0] + 2 * x + 1] = static_cast<uint8_t>(s >> 8);
      m->data[0][y * m->linesize[0] + x] =
          static_cast<uint8_t>((x + y) % 3 == 0 ? 0 : (x % 2 ? 255 : 130));
    }
  }
  ImageRgb8 packed;
  ASSERT_TRUE(PackWindowedDisplacement(d.get(), m.get(), table, &packed).ok());
  ASSERT_EQ(packed.width, w);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const bool valid = m->data[0][y * m->linesize[0] + x] >= 128;
      const uint32_t expected =
          valid ? q.Code(window.min_mm + Sample(d.get(), x, y) * window.step_mm()) : 0;
      ASSERT_EQ(PackedCode(packed.At(x, y)), expected) << x << "," << y;
    }
  // A picture whose depth differs from the stream's window is refused.
  Frame wrong = MakeFrame(AV_PIX_FMT_GRAY8, w, h);
  EXPECT_EQ(PackWindowedDisplacement(wrong.get(), m.get(), table, &packed).code(),
            StatusCode::kInvalidData);
}

// sws_scale itself, as the converter called it before the tables.
ImageRgb8 SwsRgb(const AVFrame* frame) {
  SwsContext* context =
      sws_getContext(frame->width, frame->height, AV_PIX_FMT_YUV420P, frame->width, frame->height,
                     AV_PIX_FMT_RGB24, kColourSwsFlags, nullptr, nullptr, nullptr);
  ImageRgb8 image(frame->width, frame->height);
  uint8_t* destination[1] = {image.pixels.data()};
  const int stride[1] = {image.width * 3};
  sws_scale(context, frame->data, frame->linesize, 0, frame->height, destination, stride);
  sws_freeContext(context);
  return image;
}

TEST(CodecPictures, YuvToRgbEqualsSwsScale) {
  // Random pictures, smooth ones and hard chroma edges (the filter overshoots 0..255 there),
  // at the texture sizes of the codec and odd multiples of the SIMD width.
  uint32_t state = 5;
  auto next = [&] { return static_cast<uint8_t>((state = state * 1664525u + 1013904223u) >> 24); };
  for (const auto& [w, h] :
       {std::pair{512, 512}, std::pair{128, 128}, std::pair{198, 90}, std::pair{64, 8}}) {
    ColourConverter converter;
    ASSERT_TRUE(converter.PrepareFrameToRgb(w, h).ok());
    if (w == 512 && !converter.uses_tables())
      GTEST_SKIP() << "this libswscale does not match the tables; sws_scale is used";
    // One libswscale: the tables hold at every codec size; a 32x4 chroma plane gets another
    // filter from libswscale, so 64x8 checks the fallback to sws_scale.
    EXPECT_EQ(converter.uses_tables(), h >= 64) << w << "x" << h;
    for (int variant = 0; variant < 4; ++variant) {
      Frame frame = MakeFrame(AV_PIX_FMT_YUV420P, w, h);
      for (int plane = 0; plane < 3; ++plane) {
        const int pw = plane ? w / 2 : w, ph = plane ? h / 2 : h;
        for (int y = 0; y < ph; ++y)
          for (int x = 0; x < pw; ++x) {
            uint8_t value = next();
            if (variant == 1)
              value = static_cast<uint8_t>(128 + 100 * std::sin(0.05 * x + 0.03 * y + plane));
            if (variant == 2 && plane) value = ((x / 3 + y / 2) % 2) ? 255 : 0;
            if (variant == 3 && plane) value = (y % 2) ? 250 : 3;
            frame->data[plane][y * frame->linesize[plane] + x] = value;
          }
      }
      ImageRgb8 rgb;
      ASSERT_TRUE(converter.FrameToRgb(frame.get(), &rgb).ok());
      EXPECT_EQ(rgb.pixels, SwsRgb(frame.get()).pixels) << w << "x" << h << " variant " << variant;
    }
  }
}

}  // namespace
}  // namespace facecast::av
