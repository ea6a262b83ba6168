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

/// The frames [*lo, *hi] of the temporal window of half-length `half` around frame t: centred
/// and cut at the ends of the sequence (eq. 5.3), or shifted inside it to keep 2 half + 1
/// frames where the sequence is that long.
void TemporalRange(int t, int half, int frames, bool full_at_ends, int* lo, int* hi) {
  int a = t - half, b = t + half;
  if (full_at_ends) {
    if (a < 0) {
      b -= a;
      a = 0;
    }
    if (b > frames - 1) {
      a -= b - (frames - 1);
      b = frames - 1;
    }
  }
  *lo = std::max(0, a);
  *hi = std::min(frames - 1, b);
}

/// The standard deviation of Gaussian samples |values| robust to outliers (moving pixels):
/// the median / 0.6745, then a few times the median of the values below 2.5 sigma / 0.665
/// (the median of a normal's magnitude truncated at 2.5 sigma), so that outliers beyond the
/// noise stop inflating it. Reorders `values`.
double RobustSigma(std::vector<float>* values) {
  if (values->empty()) return 0.0;
  auto median_of = [](std::vector<float>::iterator begin, std::vector<float>::iterator end) {
    auto mid = begin + (end - begin) / 2;
    std::nth_element(begin, mid, end);
    return static_cast<double>(*mid);
  };
  double sigma = median_of(values->begin(), values->end()) / 0.6745;
  for (int iteration = 0; iteration < 5 && sigma > 0; ++iteration) {
    const float cut = static_cast<float>(2.5 * sigma);
    auto end = std::partition(values->begin(), values->end(), [cut](float v) { return v < cut; });
    if (end - values->begin() < 16) break;
    sigma = median_of(values->begin(), end) / 0.665;
  }
  return sigma;
}

/// At most this many frame pairs enter a noise estimate (spread over the sequence).
constexpr size_t kNoisePairs = 16;

/// |A_t(k) - A_{t-1}(k)| over the pixels valid in both of up to kNoisePairs consecutive pairs.
template <typename Valid, typename Value>
std::vector<float> FrameDifferences(size_t frames, size_t n, Valid valid, Value value) {
  std::vector<float> diffs;
  const size_t pairs = frames - 1;
  const size_t step = std::max<size_t>(1, pairs / kNoisePairs);
  for (size_t t = 1; t < frames; t += step)
    for (size_t k = 0; k < n; ++k)
      if (valid(t, k) && valid(t - 1, k))
        diffs.push_back(static_cast<float>(std::abs(value(t, k) - value(t - 1, k))));
  return diffs;
}

/// Agreement weight exp(-d^2 / 2 s^2), s = k sigma (the motion-adaptive kernels).
double Agreement(double d, double inv_two_s2) { return std::exp(-d * d * inv_two_s2); }

}  // namespace

double RobustNoiseSigma(std::vector<float>* magnitudes) { return RobustSigma(magnitudes); }

namespace {

/// SpatioTemporalFilterOptions::safeguard_ratio: pulls pixels whose local residual energy is
/// beyond the noise back towards their measurement.
void Safeguard(const std::vector<DisplacementMap>& raw, double ratio,
               std::vector<DisplacementMap>* filtered) {
  const int w = raw[0].width, h = raw[0].height;
  const size_t n = static_cast<size_t>(w) * h;
  std::vector<std::vector<float>> r2(raw.size(), std::vector<float>(n, 0.0f));
  std::vector<float> sample;
  const size_t step = std::max<size_t>(1, raw.size() / kNoisePairs);
  for (size_t t = 0; t < raw.size(); ++t)
    for (size_t k = 0; k < n; ++k) {
      if (!raw[t].mask[k]) continue;
      const double r = raw[t].distance_mm[k] - (*filtered)[t].distance_mm[k];
      r2[t][k] = static_cast<float>(r * r);
      if (t % step == 0) sample.push_back(r2[t][k]);
    }
  if (sample.empty()) return;
  auto mid = sample.begin() + static_cast<std::ptrdiff_t>(sample.size() / 2);
  std::nth_element(sample.begin(), mid, sample.end());
  const double sigma_r2 = *mid / 0.455;  // the median of chi^2 with one degree of freedom
  if (!(sigma_r2 > 0)) return;
  constexpr int kHalf = 2;  // the 5 x 5 x 5 neighbourhood
  for (size_t t = 0; t < raw.size(); ++t) {
    const DisplacementMap& d = raw[t];
    DisplacementMap& o = (*filtered)[t];
    for (int j = 0; j < h; ++j)
      for (int i = 0; i < w; ++i) {
        const size_t c = d.Index(i, j);
        if (!d.mask[c]) continue;
        double e = 0;
        int count = 0;
        const size_t t_lo = t >= kHalf ? t - kHalf : 0;
        const size_t t_hi = std::min(raw.size() - 1, t + kHalf);
        for (size_t tau = t_lo; tau <= t_hi; ++tau)
          for (int s = std::max(0, j - kHalf); s <= std::min(h - 1, j + kHalf); ++s)
            for (int r = std::max(0, i - kHalf); r <= std::min(w - 1, i + kHalf); ++r)
              if (raw[tau].mask[d.Index(r, s)]) {
                e += r2[tau][d.Index(r, s)];
                ++count;
              }
        e /= count;
        if (e <= ratio * sigma_r2) continue;
        const double alpha = ratio * sigma_r2 / e;
        o.distance_mm[c] = d.distance_mm[c] - alpha * (d.distance_mm[c] - o.distance_mm[c]);
      }
  }
}

/// Above min_rest_fraction + kRestRamp the filtered value is taken whole.
constexpr double kRestRamp = 0.3;

/// The motion-adaptive filter (SpatioTemporalFilterOptions::motion_adaptive).
Result<std::vector<DisplacementMap>> FilterMotionAdaptive(
    const std::vector<DisplacementMap>& registered, const SpatioTemporalFilterOptions& options,
    const std::vector<int>& sizes) {
  const int w = registered[0].width, h = registered[0].height;
  const size_t n = static_cast<size_t>(w) * h;
  const int frames = static_cast<int>(registered.size());
  double sigma_d = options.noise_mm;
  if (sigma_d <= 0) {
    Result<double> estimated = EstimateNoiseLevel(registered);
    if (!estimated.ok()) return estimated.status();
    sigma_d = *estimated;
  }
  constexpr double kFloorMm = 1e-6;  // noise-free input: only exact agreement is averaged
  const double k = options.range_sigmas;
  const double inv_spatial =
      1.0 / (2 * std::pow(options.spatial_range_sigmas * std::max(sigma_d, kFloorMm), 2));

  // Spatial pass: bilateral around each measured pixel of each frame.
  const int half_s = options.spatial_size / 2;
  const std::vector<double> fs = GaussianTaps(half_s, options.sigma_spatial_px);
  std::vector<std::vector<float>> num(frames, std::vector<float>(n, 0.0f)),
      den(frames, std::vector<float>(n, 0.0f));
  for (int t = 0; t < frames; ++t) {
    const DisplacementMap& d = registered[t];
    for (int j = 0; j < h; ++j)
      for (int i = 0; i < w; ++i) {
        const size_t c = d.Index(i, j);
        if (!d.mask[c]) continue;
        const double centre = d.distance_mm[c];
        double a = 0, b = 0;
        for (int s = std::max(0, j - half_s); s <= std::min(h - 1, j + half_s); ++s)
          for (int r = std::max(0, i - half_s); r <= std::min(w - 1, i + half_s); ++r) {
            const size_t q = d.Index(r, s);
            if (!d.mask[q]) continue;
            const double v = d.distance_mm[q];
            const double wt =
                fs[r - i + half_s] * fs[s - j + half_s] * Agreement(v - centre, inv_spatial);
            a += wt * v;
            b += wt;
          }
        num[t][c] = static_cast<float>(a);
        den[t][c] = static_cast<float>(b);
      }
  }
  // Noise of the frame differences of the spatially filtered maps S = num / den.
  auto valid = [&](size_t t, size_t q) { return den[t][q] > 0; };
  auto value = [&](size_t t, size_t q) { return static_cast<double>(num[t][q] / den[t][q]); };
  std::vector<float> diffs = FrameDifferences(registered.size(), n, valid, value);
  const double sigma_ds = frames > 1 ? RobustSigma(&diffs) : sigma_d;
  const double inv_temporal = 1.0 / (2 * std::pow(k * std::max(sigma_ds, kFloorMm), 2));

  const int max_half = 64;
  const std::vector<double> ft = GaussianTaps(max_half, options.sigma_temporal_frames);
  std::vector<DisplacementMap> out(frames, DisplacementMap(w, h));
  for (int t = 0; t < frames; ++t) {
    const DisplacementMap& d = registered[t];
    DisplacementMap& o = out[t];
    for (size_t q = 0; q < n; ++q) {
      if (!d.mask[q]) continue;
      o.mask[q] = 1;
      if (!(den[t][q] > 0)) {
        o.distance_mm[q] = d.distance_mm[q];
        continue;
      }
      const double centre = num[t][q] / den[t][q];
      int lo = t, hi = t;
      TemporalRange(t, sizes[q] / 2, frames, options.full_window_at_ends, &lo, &hi);
      double a = 0, b = 0, all = 0;
      for (int tau = lo; tau <= hi; ++tau) {
        if (!(den[tau][q] > 0)) continue;
        const double s_tau = num[tau][q] / den[tau][q];
        const double wt = ft[tau - t + max_half] * Agreement(s_tau - centre, inv_temporal);
        a += wt * num[tau][q];
        b += wt * den[tau][q];
        all += ft[tau - t + max_half] * den[tau][q];
      }
      const double raw = d.distance_mm[q];
      if (!(b > 0)) {
        o.distance_mm[q] = raw;
        continue;
      }
      // The rest fraction: how much of the window agrees with frame t. A pixel that moves
      // through most of its window falls back to its measurement.
      const double rest = b / all;
      const double keep = std::clamp((rest - options.min_rest_fraction) / kRestRamp, 0.0, 1.0);
      o.distance_mm[q] = raw + keep * (a / b - raw);
    }
  }
  if (options.safeguard_ratio > 0) Safeguard(registered, options.safeguard_ratio, &out);
  return out;
}

}  // namespace

Result<double> EstimateNoiseLevel(const std::vector<DisplacementMap>& registered) {
  FACECAST_RETURN_IF_ERROR(CheckSequence(registered, 1));
  const size_t n = registered[0].distance_mm.size();
  std::vector<float> diffs;
  if (registered.size() >= 2) {
    diffs = FrameDifferences(
        registered.size(), n, [&](size_t t, size_t k) { return registered[t].mask[k] != 0; },
        [&](size_t t, size_t k) { return registered[t].distance_mm[k]; });
  } else {
    const DisplacementMap& d = registered[0];
    for (int j = 0; j < d.height; ++j)
      for (int i = 1; i < d.width; ++i) {
        const size_t a = d.Index(i - 1, j), b = d.Index(i, j);
        if (d.mask[a] && d.mask[b])
          diffs.push_back(static_cast<float>(std::abs(d.distance_mm[b] - d.distance_mm[a])));
      }
  }
  if (diffs.size() < 16) return InvalidData("too few measured differences to estimate noise");
  return RobustSigma(&diffs) / std::sqrt(2.0);
}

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
  if (!(range_sigmas >= 0.5 && range_sigmas <= 20))
    return InvalidArgument("range_sigmas outside 0.5..20");
  if (!(spatial_range_sigmas >= 0.5 && spatial_range_sigmas <= 20))
    return InvalidArgument("spatial_range_sigmas outside 0.5..20");
  if (!(safeguard_ratio == 0 || (safeguard_ratio >= 1 && safeguard_ratio <= 100)))
    return InvalidArgument("safeguard_ratio must be 0 or in 1..100");
  if (!(min_rest_fraction >= 0 && min_rest_fraction <= 0.7))
    return InvalidArgument("min_rest_fraction outside 0..0.7");
  if (!(noise_mm >= 0 && noise_mm < 1e3)) return InvalidArgument("noise_mm outside [0, 1000)");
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
  const bool eq55 = options.adaptive && !options.motion_adaptive;
  const bool needs_error = eq55 && temporal_sizes == nullptr;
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
  } else if (eq55) {
    Result<std::vector<double>> error = LocalRegistrationError(registered);
    if (!error.ok()) return error.status();
    Result<std::vector<int>> adapted =
        AdaptiveTemporalSizes(*error, options.temporal_size, options.histogram_bins);
    if (!adapted.ok()) return adapted.status();
    sizes = std::move(*adapted);
  } else {
    sizes.assign(n, options.temporal_size);
  }
  if (options.motion_adaptive) {
    Result<std::vector<DisplacementMap>> out = FilterMotionAdaptive(registered, options, sizes);
    if (out.ok() && used_sizes) *used_sizes = std::move(sizes);
    return out;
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

  const int max_half = 64;
  const std::vector<double> ft = GaussianTaps(max_half, options.sigma_temporal_frames);
  std::vector<DisplacementMap> out(frames, DisplacementMap(w, h));
  for (int t = 0; t < frames; ++t) {
    const DisplacementMap& d = registered[t];
    DisplacementMap& o = out[t];
    for (size_t k = 0; k < n; ++k) {
      if (!d.mask[k]) continue;
      int lo = t, hi = t;
      TemporalRange(t, sizes[k] / 2, frames, options.full_window_at_ends, &lo, &hi);
      double a = 0, b = 0;
      for (int tau = lo; tau <= hi; ++tau) {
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
