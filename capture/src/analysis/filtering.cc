#include "facecast/capture/analysis/filtering.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "facecast/model/geometry.h"

namespace facecast {
namespace {

constexpr size_t kMaxFrames = 100000;

Status CheckSequence(const std::vector<DisplacementMap>& maps, size_t min_frames) {
  if (maps.size() < min_frames)
    return InvalidArgument("sequence has " + std::to_string(maps.size()) +
                           " frame(s), filtering needs at least " + std::to_string(min_frames));
  if (maps.size() > kMaxFrames) return ResourceExhausted("sequence longer than 100000 frames");
  const int w = maps[0].width, h = maps[0].height;
  if (w <= 0 || h <= 0 || w > MapGeometry::kMaxDimension || h > MapGeometry::kMaxDimension)
    return InvalidArgument("map size out of range");
  const size_t n = static_cast<size_t>(w) * h;
  for (size_t t = 0; t < maps.size(); ++t) {
    if (maps[t].width != w || maps[t].height != h)
      return InvalidArgument("frame " + std::to_string(t) + " has a different map size");
    if (maps[t].distance_mm.size() != n || maps[t].mask.size() != n)
      return InvalidArgument("frame " + std::to_string(t) + " is inconsistent");
  }
  return Status::Ok();
}

/// Discrete Gaussian taps exp(-x^2 / 2 sigma^2) for x in [-half, half]; the constant factors of
/// eq. 5.4 cancel in the normalisation.
std::vector<double> GaussianTaps(int half, double sigma) {
  std::vector<double> taps(2 * half + 1);
  for (int x = -half; x <= half; ++x) taps[x + half] = std::exp(-x * x / (2 * sigma * sigma));
  return taps;
}

}  // namespace

Status SpatioTemporalFilterOptions::Validate() const {
  if (spatial_size < 0 || spatial_size > 32)
    return InvalidArgument("spatial window " + std::to_string(spatial_size) + " outside 0..32");
  if (temporal_size < 0 || temporal_size > 64)
    return InvalidArgument("temporal window " + std::to_string(temporal_size) + " outside 0..64");
  if (!(sigma_spatial_px > 0 && sigma_spatial_px < 1e4) ||
      !(sigma_temporal_frames > 0 && sigma_temporal_frames < 1e4))
    return InvalidArgument("filter sigmas must be positive");
  if (histogram_bins < 2 || histogram_bins > 10000)
    return InvalidArgument("histogram bins outside 2..10000");
  return Status::Ok();
}

Result<std::vector<double>> LocalRegistrationError(const std::vector<DisplacementMap>& registered) {
  FACECAST_RETURN_IF_ERROR(CheckSequence(registered, 2));
  const DisplacementMap& first = registered[0];
  const size_t n = first.distance_mm.size();
  std::vector<double> sum(n, 0.0);
  std::vector<int> count(n, 0);
  for (size_t t = 1; t < registered.size(); ++t) {
    const DisplacementMap& d = registered[t];
    for (size_t k = 0; k < n; ++k) {
      if (!first.mask[k] || !d.mask[k]) continue;
      const double e = d.distance_mm[k] - first.distance_mm[k];
      sum[k] += e * e;
      ++count[k];
    }
  }
  std::vector<double> error(n, -1.0);
  for (size_t k = 0; k < n; ++k)
    if (count[k] > 0) error[k] = std::sqrt(sum[k] / count[k]);
  return error;
}

Result<std::vector<int>> AdaptiveTemporalSizes(const std::vector<double>& error, int gmax,
                                               int histogram_bins) {
  if (gmax < 0 || gmax > 64) return InvalidArgument("gmax outside 0..64");
  if (histogram_bins < 2 || histogram_bins > 10000)
    return InvalidArgument("histogram bins outside 2..10000");
  double lo = INFINITY, hi = -INFINITY;
  size_t measured = 0;
  for (double e : error) {
    if (!(e >= 0)) continue;
    if (!std::isfinite(e)) return InvalidArgument("non-finite registration error");
    lo = std::min(lo, e);
    hi = std::max(hi, e);
    ++measured;
  }
  if (measured == 0) return InvalidData("no measured pixel to adapt the temporal window to");
  // Normalise E to [0, 1], histogram it, and read g off the cumulative histogram (eq. 5.5).
  const double span = hi - lo;
  auto bin_of = [&](double e) {
    if (span <= 0) return 0;
    return std::min(histogram_bins - 1, static_cast<int>((e - lo) / span * histogram_bins));
  };
  std::vector<double> cumulative(histogram_bins, 0.0);
  for (double e : error)
    if (e >= 0) cumulative[bin_of(e)] += 1;
  for (int b = 1; b < histogram_bins; ++b) cumulative[b] += cumulative[b - 1];
  std::vector<int> sizes(error.size(), 0);
  for (size_t k = 0; k < error.size(); ++k) {
    if (!(error[k] >= 0)) continue;
    // With every pixel in one bin (a perfectly rigid sequence) the whole map is rigid: gmax.
    const double fraction = span <= 0 ? 0.0 : cumulative[bin_of(error[k])] / measured;
    sizes[k] = static_cast<int>(std::lround(gmax * (1.0 - fraction)));
  }
  return sizes;
}

Result<std::vector<DisplacementMap>> FilterSequence(const std::vector<DisplacementMap>& registered,
                                                    const SpatioTemporalFilterOptions& options,
                                                    const std::vector<int>* temporal_sizes,
                                                    std::vector<int>* used_sizes) {
  FACECAST_RETURN_IF_ERROR(options.Validate());
  const bool needs_error = options.adaptive && temporal_sizes == nullptr;
  FACECAST_RETURN_IF_ERROR(CheckSequence(registered, needs_error ? 2 : 1));
  const int w = registered[0].width, h = registered[0].height;
  const size_t n = static_cast<size_t>(w) * h;
  const int frames = static_cast<int>(registered.size());

  std::vector<int> sizes;
  if (temporal_sizes) {
    if (temporal_sizes->size() != n)
      return InvalidArgument("temporal sizes do not match the map size");
    sizes = *temporal_sizes;
    for (int& g : sizes) g = std::clamp(g, 0, 64);
  } else if (options.adaptive) {
    Result<std::vector<double>> error = LocalRegistrationError(registered);
    if (!error.ok()) return error.status();
    Result<std::vector<int>> adapted =
        AdaptiveTemporalSizes(*error, options.temporal_size, options.histogram_bins);
    if (!adapted.ok()) return adapted.status();
    sizes = std::move(*adapted);
  } else {
    sizes.assign(n, options.temporal_size);
  }

  // Spatial pass per frame: numerator sum f D m and denominator sum f m. The window is a
  // product of its axes, so the temporal pass over these sums is the exact normalised 3D
  // convolution of eq. 5.3 over the measured samples.
  const int half_s = options.spatial_size / 2;
  const std::vector<double> fs = GaussianTaps(half_s, options.sigma_spatial_px);
  std::vector<std::vector<float>> num(frames, std::vector<float>(n)),
      den(frames, std::vector<float>(n));
  std::vector<double> row_num(n), row_den(n);
  for (int t = 0; t < frames; ++t) {
    const DisplacementMap& d = registered[t];
    for (int j = 0; j < h; ++j) {
      for (int i = 0; i < w; ++i) {
        double a = 0, b = 0;
        for (int r = std::max(0, i - half_s); r <= std::min(w - 1, i + half_s); ++r) {
          const size_t k = d.Index(r, j);
          if (!d.mask[k]) continue;
          a += fs[r - i + half_s] * d.distance_mm[k];
          b += fs[r - i + half_s];
        }
        row_num[d.Index(i, j)] = a;
        row_den[d.Index(i, j)] = b;
      }
    }
    for (int j = 0; j < h; ++j) {
      for (int i = 0; i < w; ++i) {
        double a = 0, b = 0;
        for (int s = std::max(0, j - half_s); s <= std::min(h - 1, j + half_s); ++s) {
          a += fs[s - j + half_s] * row_num[d.Index(i, s)];
          b += fs[s - j + half_s] * row_den[d.Index(i, s)];
        }
        num[t][d.Index(i, j)] = static_cast<float>(a);
        den[t][d.Index(i, j)] = static_cast<float>(b);
      }
    }
  }

  const int max_half = 32;
  const std::vector<double> ft = GaussianTaps(max_half, options.sigma_temporal_frames);
  std::vector<DisplacementMap> out(frames, DisplacementMap(w, h));
  for (int t = 0; t < frames; ++t) {
    const DisplacementMap& d = registered[t];
    DisplacementMap& o = out[t];
    for (size_t k = 0; k < n; ++k) {
      if (!d.mask[k]) continue;
      const int half_t = sizes[k] / 2;
      double a = 0, b = 0;
      for (int tau = std::max(0, t - half_t); tau <= std::min(frames - 1, t + half_t); ++tau) {
        const double wt = ft[tau - t + max_half];
        a += wt * num[tau][k];
        b += wt * den[tau][k];
      }
      o.mask[k] = 1;
      o.distance_mm[k] = b > 0 ? a / b : d.distance_mm[k];
    }
  }
  if (used_sizes) *used_sizes = std::move(sizes);
  return out;
}

}  // namespace facecast
