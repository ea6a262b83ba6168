// Helpers shared by the spatio-temporal analysis commands (analysis_tools.h).
#include "analysis_tools.h"

#include <algorithm>
#include <cmath>

namespace facecast::tools {

void AddNoise(DisplacementMap* map, double rms_mm, double correlation_px, std::mt19937* rng) {
  std::normal_distribution<double> normal;
  const int w = map->width, h = map->height;
  std::vector<double> white(static_cast<size_t>(w) * h), tmp(white.size()), blurred(white.size());
  for (double& v : white) v = normal(*rng);
  const int half = std::max(1, static_cast<int>(std::ceil(3 * correlation_px)));
  std::vector<double> taps(2 * half + 1);
  for (int k = -half; k <= half; ++k)
    taps[k + half] = std::exp(-k * k / (2 * correlation_px * correlation_px));
  for (int j = 0; j < h; ++j)
    for (int i = 0; i < w; ++i) {
      double s = 0;
      for (int k = -half; k <= half; ++k)
        s += taps[k + half] * white[map->Index(std::clamp(i + k, 0, w - 1), j)];
      tmp[map->Index(i, j)] = s;
    }
  for (int j = 0; j < h; ++j)
    for (int i = 0; i < w; ++i) {
      double s = 0;
      for (int k = -half; k <= half; ++k)
        s += taps[k + half] * tmp[map->Index(i, std::clamp(j + k, 0, h - 1))];
      blurred[map->Index(i, j)] = s;
    }
  double sum = 0;
  size_t count = 0;
  for (size_t k = 0; k < blurred.size(); ++k)
    if (map->mask[k]) {
      sum += blurred[k] * blurred[k];
      ++count;
    }
  const double scale = count ? rms_mm / std::sqrt(sum / count) : 0;
  for (size_t k = 0; k < blurred.size(); ++k)
    if (map->mask[k]) map->distance_mm[k] += scale * blurred[k];
}

std::vector<Eigen::Vector3d> Rays(const Ellipsoid& e, const MapGeometry& g) {
  std::vector<Eigen::Vector3d> rays(static_cast<size_t>(g.width) * g.height);
  for (int j = 0; j < g.height; ++j)
    for (int i = 0; i < g.width; ++i)
      rays[static_cast<size_t>(j) * g.width + i] = e.Ray(g.Theta(i), g.Phi(j));
  return rays;
}

}  // namespace facecast::tools
