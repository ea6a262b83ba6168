// libswscale's YUV 4:2:0 -> RGB24 conversion, as ColourConverter asks for it, computed from
// tables measured on libswscale itself (private to codec/).
#pragma once

extern "C" {
#include <libavutil/frame.h>
#include <libswscale/swscale.h>
}

#include <array>
#include <cstdint>
#include <memory>
#include <vector>

namespace facecast::av {

/// The libswscale flags of every colour conversion of the codec.
inline constexpr int kColourSwsFlags = SWS_BICUBIC | SWS_ACCURATE_RND | SWS_BITEXACT;

/// Exactly what sws_scale gives for a `width` x `height` YUV 4:2:0 picture converted to RGB24
/// with kColourSwsFlags, about three times faster. Those flags leave libswscale one path, its
/// C code: chroma is upsampled vertically by a fixed integer filter per output row (taps
/// summing to 4096, result floored and clipped to 0..255), one chroma sample serves two
/// pixels horizontally, and (Y, U, V) becomes R, G, B through lookup tables (R from Y and V,
/// B from Y and U, G from Y plus a U offset plus a V offset). The filter and the tables are
/// measured by converting probe pictures with libswscale, and the result is compared with
/// sws_scale on a test picture: For() returns null if the measurement fails or anything
/// differs (another libswscale), and the caller keeps calling sws_scale.
/// Immutable once made; one instance per picture size is shared by all threads.
class Yuv420ToRgb {
 public:
  /// The converter for this size (measured once per process and size), or null.
  static std::shared_ptr<const Yuv420ToRgb> For(int width, int height);

  /// Converts a YUV420P `frame` of this size into interleaved RGB rows of `stride` bytes.
  void Convert(const AVFrame* frame, uint8_t* rgb, int stride) const;

  int width() const { return width_; }
  int height() const { return height_; }

 private:
  struct Taps {
    int first = 0;                   ///< first chroma row read
    std::array<int16_t, 4> weights;  ///< weights of rows first .. first + 3
  };
  static std::unique_ptr<Yuv420ToRgb> Measure(int width, int height);
  bool MeasureFilter();
  bool MeasureTables();

  int width_ = 0, height_ = 0;
  std::vector<Taps> rows_;      ///< per output row
  std::vector<uint8_t> red_;    ///< [V * 256 + Y]
  std::vector<uint8_t> blue_;   ///< [U * 256 + Y]
  std::vector<uint8_t> green_;  ///< [Y + green_u_[U] + green_v_[V]]
  std::array<int, 256> green_u_{}, green_v_{};
};

}  // namespace facecast::av
