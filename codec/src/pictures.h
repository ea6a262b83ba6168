// Conversions between facecast maps and the pictures of each track (private to codec/).
#pragma once

extern "C" {
#include <libswscale/swscale.h>
}

#include <memory>
#include <vector>

#include "av_util.h"
#include "facecast/model/maps.h"
#include "yuv_to_rgb.h"

namespace facecast::av {

/// The window of the lossy displacement packing: code c <-> window_min + c * step.
struct DisplacementWindow {
  double min_mm = 0;
  double max_mm = 0;
  int bits = 10;
  double step_mm() const { return (max_mm - min_mm) / ((1 << bits) - 1); }
};

/// Bits per sample of the luma plane of a gray or 4:2:0 format; 0 for any other format.
int LumaBits(int format);

/// Writes the windowed codes of a packed 24-bit map into a gray/gray10le/gray12le frame.
/// Invalid pixels are filled by interpolating their row's valid neighbours (then columns),
/// so that the coder sees a smooth picture; the mask track says which pixels are real.
Status FillWindowedDisplacement(const ImageRgb8& packed, const DisplacementQuantiser& quantiser,
                                const DisplacementWindow& window, AVFrame* frame);
/// Writes the validity mask of a packed map into a gray frame (255 valid, 0 none).
Status FillMask(const ImageRgb8& packed, AVFrame* frame);
/// The 24-bit code of every windowed sample of a stream, quantiser.Code(window.min_mm +
/// sample * step), tabulated once for the 2^bits samples a conforming picture holds.
class WindowedCodeTable {
 public:
  WindowedCodeTable() = default;
  WindowedCodeTable(const DisplacementQuantiser& quantiser, const DisplacementWindow& window);
  /// Same value as the direct evaluation for every sample (beyond the table too).
  uint32_t Code(uint32_t sample) const {
    return sample < codes_.size() ? codes_[sample] : Direct(sample);
  }
  const DisplacementWindow& window() const { return window_; }

 private:
  uint32_t Direct(uint32_t sample) const;
  DisplacementQuantiser quantiser_;
  DisplacementWindow window_;
  std::vector<uint32_t> codes_;
};

/// Rebuilds a 24-bit packed map from a decoded windowed picture and mask picture.
Status PackWindowedDisplacement(const AVFrame* displacement, const AVFrame* mask,
                                const WindowedCodeTable& codes, ImageRgb8* packed);

/// RGB <-> YUV 4:2:0 through libswscale (BT.601, full-range chroma interpolation). YUV to
/// RGB gives exactly sws_scale's pictures, through Yuv420ToRgb's tables where they match
/// this libswscale (yuv_to_rgb.h), through sws_scale itself otherwise.
class ColourConverter {
 public:
  Status RgbToFrame(const ImageRgb8& image, AVFrame* frame);
  Status FrameToRgb(const AVFrame* frame, ImageRgb8* image);
  /// Creates the YUV 4:2:0 to RGB converter for `width` x `height` pictures now rather than
  /// on the first FrameToRgb (a decoder does it when it opens, outside its frame loop).
  Status PrepareFrameToRgb(int width, int height);
  /// Whether YUV to RGB runs through the measured tables (for tests and benchmarks).
  bool uses_tables() const { return tables_ != nullptr; }

 private:
  struct SwsDeleter {
    void operator()(SwsContext* context) const { sws_freeContext(context); }
  };
  std::unique_ptr<SwsContext, SwsDeleter> to_yuv_, to_rgb_;
  std::shared_ptr<const Yuv420ToRgb> tables_;
  bool prepared_ = false;
};

}  // namespace facecast::av
