#include "facecast/capture/analysis/flow.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <string>

#include "facecast/model/geometry.h"

namespace facecast {
namespace {

std::string SizeText(int w, int h) { return std::to_string(w) + "x" + std::to_string(h); }

Status CheckSameSize(const FlowField& flow, int width, int height, const char* what) {
  FACECAST_RETURN_IF_ERROR(flow.Validate());
  if (flow.width != width || flow.height != height)
    return InvalidArgument(std::string("flow ") + SizeText(flow.width, flow.height) +
                           " does not match the " + what + " " + SizeText(width, height));
  return Status::Ok();
}

/// Bilinear taps of a continuous coordinate clamped to [0, n - 1].
struct Taps {
  int i0, i1;
  double f;  ///< weight of i1
};
inline Taps MakeTaps(double x, int n) {
  x = std::clamp(x, 0.0, static_cast<double>(n - 1));
  int i0 = static_cast<int>(x);
  if (i0 > n - 2) i0 = std::max(n - 2, 0);
  const int i1 = std::min(i0 + 1, n - 1);
  return {i0, i1, x - i0};
}

/// Forward warp of C channels per pixel (§5.3.2) as a warp of the pixel grid: every pixel x
/// lands at x + F(x); the gaps between landed pixels are filled by interpolating the landed
/// values, triangle by triangle of the grid (each pixel quad split along its diagonal), i.e.
/// each output pixel covered by a landed triangle gets the linear interpolation of its three
/// corners. Fold-overs are averaged. Triangles touching an invalid source pixel (`valid` may
/// be null: all valid) are not filled and block the output pixels they cover; triangles
/// stretched beyond max_edge_px are tears and are left open. Returns per output pixel
/// whether it received a value.
template <int C>
std::vector<uint8_t> ForwardRaster(const std::vector<double>& values, const uint8_t* valid,
                                   const FlowField& flow, const ForwardWarpOptions& options,
                                   std::vector<double>* out) {
  const int w = flow.width, h = flow.height;
  const size_t n = static_cast<size_t>(w) * h;
  std::vector<double> acc(n * C, 0.0);
  std::vector<float> weight(n, 0.f);
  std::vector<uint8_t> blocked(n, 0);
  const double max_edge2 = options.max_edge_px * options.max_edge_px;
  constexpr double kEps = 1e-9;

  auto raster = [&](const std::array<size_t, 3>& k) {
    double px[3], py[3];
    bool hole = false;
    for (int t = 0; t < 3; ++t) {
      const int i = static_cast<int>(k[t] % w), j = static_cast<int>(k[t] / w);
      px[t] = i + flow.dx[k[t]];
      py[t] = j + flow.dy[k[t]];
      if (valid && !valid[k[t]]) hole = true;
    }
    for (int t = 0; t < 3; ++t) {
      const int u = (t + 1) % 3;
      const double ex = px[u] - px[t], ey = py[u] - py[t];
      if (ex * ex + ey * ey > max_edge2) return;  // a tear: leave it open
    }
    const double det = (px[1] - px[0]) * (py[2] - py[0]) - (px[2] - px[0]) * (py[1] - py[0]);
    if (std::abs(det) < 1e-12) return;  // degenerate (collapsed) triangle
    // Clamp in double before converting: hostile flows may land anywhere.
    const double fx0 = std::max(0.0, std::ceil(std::min({px[0], px[1], px[2]}) - kEps));
    const double fx1 = std::min(w - 1.0, std::floor(std::max({px[0], px[1], px[2]}) + kEps));
    const double fy0 = std::max(0.0, std::ceil(std::min({py[0], py[1], py[2]}) - kEps));
    const double fy1 = std::min(h - 1.0, std::floor(std::max({py[0], py[1], py[2]}) + kEps));
    if (fx0 > fx1 || fy0 > fy1) return;
    const int x0 = static_cast<int>(fx0), x1 = static_cast<int>(fx1);
    const int y0 = static_cast<int>(fy0), y1 = static_cast<int>(fy1);
    const double inv = 1.0 / det;
    for (int y = y0; y <= y1; ++y) {
      for (int x = x0; x <= x1; ++x) {
        // Barycentric coordinates of (x, y).
        const double b1 = ((x - px[0]) * (py[2] - py[0]) - (px[2] - px[0]) * (y - py[0])) * inv;
        const double b2 = ((px[1] - px[0]) * (y - py[0]) - (x - px[0]) * (py[1] - py[0])) * inv;
        const double b0 = 1 - b1 - b2;
        if (b0 < -kEps || b1 < -kEps || b2 < -kEps) continue;
        const size_t o = static_cast<size_t>(y) * w + x;
        if (hole) {
          blocked[o] = 1;
          continue;
        }
        weight[o] += 1.f;
        for (int c = 0; c < C; ++c)
          acc[o * C + c] +=
              b0 * values[k[0] * C + c] + b1 * values[k[1] * C + c] + b2 * values[k[2] * C + c];
      }
    }
  };
  for (int j = 0; j + 1 < h; ++j) {
    for (int i = 0; i + 1 < w; ++i) {
      const size_t k00 = flow.Index(i, j), k10 = k00 + 1, k01 = k00 + w, k11 = k01 + 1;
      raster({k00, k10, k11});
      raster({k00, k11, k01});
    }
  }
  out->assign(n * C, 0.0);
  std::vector<uint8_t> landed(n, 0);
  for (size_t o = 0; o < n; ++o) {
    if (weight[o] == 0) continue;
    landed[o] = 1;
    for (int c = 0; c < C; ++c) (*out)[o * C + c] = acc[o * C + c] / weight[o];
  }
  return landed;
}

uint8_t ToByte(double v) { return static_cast<uint8_t>(std::clamp(std::lround(v), 0L, 255L)); }

}  // namespace

Status FlowField::Validate() const {
  if (width <= 0 || height <= 0 || width > MapGeometry::kMaxDimension ||
      height > MapGeometry::kMaxDimension)
    return InvalidArgument("flow size " + SizeText(width, height) + " outside 1.." +
                           std::to_string(MapGeometry::kMaxDimension));
  const size_t n = static_cast<size_t>(width) * height;
  if (dx.size() != n || dy.size() != n)
    return InvalidArgument("flow " + SizeText(width, height) + " holds " +
                           std::to_string(dx.size()) + "/" + std::to_string(dy.size()) +
                           " samples");
  for (size_t k = 0; k < n; ++k)
    if (!std::isfinite(dx[k]) || !std::isfinite(dy[k]))
      return InvalidArgument("flow has a non-finite vector at sample " + std::to_string(k));
  return Status::Ok();
}

void FlowField::Sample(double x, double y, double* u, double* v) const {
  const Taps tx = MakeTaps(x, width), ty = MakeTaps(y, height);
  auto lerp2 = [&](const std::vector<float>& f) {
    const double a = f[Index(tx.i0, ty.i0)] * (1 - tx.f) + f[Index(tx.i1, ty.i0)] * tx.f;
    const double b = f[Index(tx.i0, ty.i1)] * (1 - tx.f) + f[Index(tx.i1, ty.i1)] * tx.f;
    return a * (1 - ty.f) + b * ty.f;
  };
  *u = lerp2(dx);
  *v = lerp2(dy);
}

Result<FlowField> ResizeFlow(const FlowField& flow, int width, int height) {
  FACECAST_RETURN_IF_ERROR(flow.Validate());
  if (width <= 0 || height <= 0 || width > MapGeometry::kMaxDimension ||
      height > MapGeometry::kMaxDimension)
    return InvalidArgument("flow target size " + SizeText(width, height) + " out of range");
  FlowField out(width, height);
  const double sx = static_cast<double>(width) / flow.width;
  const double sy = static_cast<double>(height) / flow.height;
  for (int j = 0; j < height; ++j) {
    for (int i = 0; i < width; ++i) {
      double u, v;
      flow.Sample((i + 0.5) / sx - 0.5, (j + 0.5) / sy - 0.5, &u, &v);
      out.dx[out.Index(i, j)] = static_cast<float>(u * sx);
      out.dy[out.Index(i, j)] = static_cast<float>(v * sy);
    }
  }
  return out;
}

Result<FlowField> ComposeFlows(const FlowField& a_to_b, const FlowField& b_to_c) {
  FACECAST_RETURN_IF_ERROR(a_to_b.Validate());
  FACECAST_RETURN_IF_ERROR(CheckSameSize(b_to_c, a_to_b.width, a_to_b.height, "first flow"));
  FlowField out(a_to_b.width, a_to_b.height);
  for (int j = 0; j < out.height; ++j) {
    for (int i = 0; i < out.width; ++i) {
      const size_t k = out.Index(i, j);
      double u, v;
      b_to_c.Sample(i + a_to_b.dx[k], j + a_to_b.dy[k], &u, &v);
      out.dx[k] = static_cast<float>(a_to_b.dx[k] + u);
      out.dy[k] = static_cast<float>(a_to_b.dy[k] + v);
    }
  }
  return out;
}

FlowField ScaleFlow(const FlowField& flow, double s) {
  FlowField out = flow;
  for (float& u : out.dx) u = static_cast<float>(u * s);
  for (float& v : out.dy) v = static_cast<float>(v * s);
  return out;
}

Result<ImageRgb8> BackwardWarp(const ImageRgb8& image, const FlowField& flow) {
  if (image.empty() || image.pixels.size() != static_cast<size_t>(image.width) * image.height * 3)
    return InvalidArgument("backward warp of an empty or inconsistent image");
  FACECAST_RETURN_IF_ERROR(CheckSameSize(flow, image.width, image.height, "image"));
  ImageRgb8 out(image.width, image.height);
  for (int j = 0; j < image.height; ++j) {
    for (int i = 0; i < image.width; ++i) {
      const size_t k = flow.Index(i, j);
      const Taps tx = MakeTaps(i + flow.dx[k], image.width);
      const Taps ty = MakeTaps(j + flow.dy[k], image.height);
      const uint8_t* p00 = image.At(tx.i0, ty.i0);
      const uint8_t* p10 = image.At(tx.i1, ty.i0);
      const uint8_t* p01 = image.At(tx.i0, ty.i1);
      const uint8_t* p11 = image.At(tx.i1, ty.i1);
      uint8_t* o = out.At(i, j);
      for (int c = 0; c < 3; ++c) {
        const double a = p00[c] * (1 - tx.f) + p10[c] * tx.f;
        const double b = p01[c] * (1 - tx.f) + p11[c] * tx.f;
        o[c] = ToByte(a * (1 - ty.f) + b * ty.f);
      }
    }
  }
  return out;
}

Result<DisplacementMap> BackwardWarp(const DisplacementMap& map, const FlowField& flow) {
  const size_t n = static_cast<size_t>(map.width) * map.height;
  if (n == 0 || map.distance_mm.size() != n || map.mask.size() != n)
    return InvalidArgument("backward warp of an empty or inconsistent displacement map");
  FACECAST_RETURN_IF_ERROR(CheckSameSize(flow, map.width, map.height, "displacement map"));
  DisplacementMap out(map.width, map.height);
  for (int j = 0; j < map.height; ++j) {
    for (int i = 0; i < map.width; ++i) {
      const size_t k = flow.Index(i, j);
      const double x = i + flow.dx[k], y = j + flow.dy[k];
      if (x < -0.5 || y < -0.5 || x > map.width - 0.5 || y > map.height - 0.5) continue;
      const Taps tx = MakeTaps(x, map.width), ty = MakeTaps(y, map.height);
      const std::array<size_t, 4> idx = {map.Index(tx.i0, ty.i0), map.Index(tx.i1, ty.i0),
                                         map.Index(tx.i0, ty.i1), map.Index(tx.i1, ty.i1)};
      const std::array<double, 4> wt = {(1 - tx.f) * (1 - ty.f), tx.f * (1 - ty.f),
                                        (1 - tx.f) * ty.f, tx.f * ty.f};
      double sum = 0, total = 0;
      for (int t = 0; t < 4; ++t) {
        if (!map.mask[idx[t]]) continue;
        sum += wt[t] * map.distance_mm[idx[t]];
        total += wt[t];
      }
      if (total < 0.5) continue;
      out.distance_mm[k] = sum / total;
      out.mask[k] = 1;
    }
  }
  return out;
}

Status ForwardWarpOptions::Validate() const {
  if (!(max_edge_px >= 1 && max_edge_px <= 256))
    return InvalidArgument("forward warp max_edge_px " + std::to_string(max_edge_px) +
                           " outside [1, 256]");
  return Status::Ok();
}

Result<ImageRgb8> ForwardWarp(const ImageRgb8& image, const FlowField& flow,
                              const ForwardWarpOptions& options) {
  FACECAST_RETURN_IF_ERROR(options.Validate());
  if (image.empty() || image.pixels.size() != static_cast<size_t>(image.width) * image.height * 3)
    return InvalidArgument("forward warp of an empty or inconsistent image");
  FACECAST_RETURN_IF_ERROR(CheckSameSize(flow, image.width, image.height, "image"));
  const std::vector<double> values(image.pixels.begin(), image.pixels.end());
  std::vector<double> warped;
  const std::vector<uint8_t> landed = ForwardRaster<3>(values, nullptr, flow, options, &warped);
  ImageRgb8 out = image;  // unreached pixels keep the source pixel (zero motion)
  for (size_t k = 0; k < landed.size(); ++k)
    if (landed[k])
      for (int c = 0; c < 3; ++c) out.pixels[k * 3 + c] = ToByte(warped[k * 3 + c]);
  return out;
}

Result<DisplacementMap> ForwardWarp(const DisplacementMap& map, const FlowField& flow,
                                    const ForwardWarpOptions& options) {
  FACECAST_RETURN_IF_ERROR(options.Validate());
  const size_t n = static_cast<size_t>(map.width) * map.height;
  if (n == 0 || map.distance_mm.size() != n || map.mask.size() != n)
    return InvalidArgument("forward warp of an empty or inconsistent displacement map");
  FACECAST_RETURN_IF_ERROR(CheckSameSize(flow, map.width, map.height, "displacement map"));
  std::vector<double> warped;
  const std::vector<uint8_t> landed =
      ForwardRaster<1>(map.distance_mm, map.mask.data(), flow, options, &warped);
  DisplacementMap out(map.width, map.height);
  for (size_t k = 0; k < n; ++k) {
    if (!landed[k]) continue;
    out.distance_mm[k] = warped[k];
    out.mask[k] = 1;
  }
  return out;
}

}  // namespace facecast
