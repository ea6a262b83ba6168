#include "facecast/model/maps.h"

#include <algorithm>
#include <cmath>
#include <string>

namespace facecast {

size_t DisplacementMap::ValidCount() const {
  return static_cast<size_t>(std::count(mask.begin(), mask.end(), uint8_t{1}));
}

Status DisplacementQuantiser::Validate() const {
  if (!(range_mm_ >= 1.0 && range_mm_ <= 100000.0))
    return InvalidArgument("displacement range " + std::to_string(range_mm_) +
                           " mm outside [1, 100000]");
  return Status::Ok();
}

uint32_t DisplacementQuantiser::Code(double distance_mm) const {
  const double code = std::nearbyint(distance_mm / step_mm());
  if (!(code >= 1.0)) return 1;  // also catches NaN: a measurement never becomes "none"
  if (code >= kMaxCode) return kMaxCode;
  return static_cast<uint32_t>(code);
}

ImageRgb8 DisplacementQuantiser::Pack(const DisplacementMap& map) const {
  ImageRgb8 packed(map.width, map.height);
  for (size_t k = 0; k < map.distance_mm.size(); ++k) {
    const uint32_t code = map.mask[k] ? Code(map.distance_mm[k]) : 0;
    uint8_t* p = &packed.pixels[k * 3];
    p[0] = static_cast<uint8_t>(code >> 16);
    p[1] = static_cast<uint8_t>(code >> 8);
    p[2] = static_cast<uint8_t>(code);
  }
  return packed;
}

DisplacementMap DisplacementQuantiser::Unpack(const ImageRgb8& packed) const {
  DisplacementMap map(packed.width, packed.height);
  const double step = step_mm();
  for (size_t k = 0; k < map.distance_mm.size(); ++k) {
    const uint32_t code = PackedCode(&packed.pixels[k * 3]);
    map.mask[k] = code != 0;
    map.distance_mm[k] = code * step;
  }
  return map;
}

}  // namespace facecast
