// Conversions between facecast maps and the pictures of each track (private to codec/).
#pragma once

extern "C" {
#include <libswscale/swscale.h>
}

#include <memory>

#include "av_util.h"
#include "facecast/capture/maps.h"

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
/// Rebuilds a 24-bit packed map from a decoded windowed picture and mask picture.
Status PackWindowedDisplacement(const AVFrame* displacement, const AVFrame* mask,
                                const DisplacementQuantiser& quantiser,
                                const DisplacementWindow& window, ImageRgb8* packed);

/// RGB <-> YUV 4:2:0 through libswscale (BT.601, full-range chroma interpolation).
class ColourConverter {
 public:
  Status RgbToFrame(const ImageRgb8& image, AVFrame* frame);
  Status FrameToRgb(const AVFrame* frame, ImageRgb8* image);

 private:
  struct SwsDeleter {
    void operator()(SwsContext* context) const { sws_freeContext(context); }
  };
  std::unique_ptr<SwsContext, SwsDeleter> to_yuv_, to_rgb_;
};

}  // namespace facecast::av
