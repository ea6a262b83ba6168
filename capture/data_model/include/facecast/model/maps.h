// Images and maps of the 3D video representation (thesis ch. 4): displacement maps in mm,
// their 24-bit RGB packing (§4.2), texture maps and the per-frame EllipsoidFrame.
#pragma once

#include <cstdint>
#include <vector>

#include "facecast/model/geometry.h"
#include "facecast/model/status.h"

namespace facecast {

/// An 8-bit RGB image, rows top to bottom, pixels interleaved R, G, B.
struct ImageRgb8 {
  int width = 0;
  int height = 0;
  std::vector<uint8_t> pixels;  ///< width * height * 3 bytes

  ImageRgb8() = default;
  ImageRgb8(int w, int h) : width(w), height(h), pixels(static_cast<size_t>(w) * h * 3, 0) {}
  uint8_t* At(int x, int y) { return &pixels[(static_cast<size_t>(y) * width + x) * 3]; }
  const uint8_t* At(int x, int y) const {
    return &pixels[(static_cast<size_t>(y) * width + x) * 3];
  }
  bool empty() const { return pixels.empty(); }
};

/// Texture map over the same (theta, phi) domain as the displacement map (§4.3).
using TextureMap = ImageRgb8;

/// Displacements D(i, j) in mm along the rays of a MapGeometry; mask 0 = no measurement.
struct DisplacementMap {
  int width = 0;
  int height = 0;
  std::vector<double> distance_mm;  ///< width * height, row-major
  std::vector<uint8_t> mask;        ///< 1 where distance_mm holds a measurement

  DisplacementMap() = default;
  DisplacementMap(int w, int h)
      : width(w),
        height(h),
        distance_mm(static_cast<size_t>(w) * h, 0.0),
        mask(static_cast<size_t>(w) * h, 0) {}
  size_t Index(int i, int j) const { return static_cast<size_t>(j) * width + i; }
  size_t ValidCount() const;
};

/// The 24-bit packing of §4.2: code q = round(d / step), step = range / (2^24 - 1), stored
/// as R = q >> 16, G = (q >> 8) & 255, B = q & 255. Code 0 means "no measurement", so valid
/// displacements are clamped to [step, range].
class DisplacementQuantiser {
 public:
  static constexpr uint32_t kMaxCode = (1u << 24) - 1;
  static constexpr double kDefaultRangeMm = 450.0;  ///< thesis capture-volume diameter

  explicit DisplacementQuantiser(double range_mm = kDefaultRangeMm) : range_mm_(range_mm) {}
  Status Validate() const;

  double range_mm() const { return range_mm_; }
  double step_mm() const { return range_mm_ / kMaxCode; }
  uint32_t Code(double distance_mm) const;
  double Distance(uint32_t code) const { return code * step_mm(); }

  /// Packs a map into an RGB image of the same size.
  ImageRgb8 Pack(const DisplacementMap& map) const;
  /// Unpacks an RGB image; pixels with code 0 become invalid.
  DisplacementMap Unpack(const ImageRgb8& packed) const;

 private:
  double range_mm_;
};

inline uint32_t PackedCode(const uint8_t* rgb) {
  return (static_cast<uint32_t>(rgb[0]) << 16) | (static_cast<uint32_t>(rgb[1]) << 8) | rgb[2];
}

/// One frame of 3D video: what capture emits and the codec consumes.
struct EllipsoidFrame {
  ImageRgb8 displacement;    ///< 24-bit packed displacement map (DisplacementQuantiser)
  TextureMap texture;        ///< RGB8 texture over the same angular domain
  Ellipsoid ellipsoid;       ///< primitive the rays of this frame start from (world frame)
  Pose pose;                 ///< head pose relative to frame 0
  int64_t timestamp_us = 0;  ///< capture time
  uint32_t index = 0;        ///< frame number in its sequence
};

}  // namespace facecast
