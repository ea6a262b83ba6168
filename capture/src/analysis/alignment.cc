#include "facecast/capture/analysis/alignment.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>

#include "facecast/model/geometry.h"

namespace facecast {
namespace {

constexpr int kShapeFixedPoint = 16;  // shape grey levels are stored x16 as integers

struct Region {
  int x0 = 0, x1 = 0, y0 = 0, y1 = 0;
  bool Contains(int x, int y) const { return x >= x0 && x < x1 && y >= y0 && y < y1; }
};

Region MakeRegion(const AlignmentOptions& o, int w, int h) {
  Region r;
  r.x0 = std::clamp(static_cast<int>(std::floor(o.region_left * w)), 0, w);
  r.x1 = std::clamp(static_cast<int>(std::ceil(o.region_right * w)), r.x0, w);
  r.y0 = std::clamp(static_cast<int>(std::floor(o.region_top * h)), 0, h);
  r.y1 = std::clamp(static_cast<int>(std::ceil(o.region_bottom * h)), r.y0, h);
  return r;
}

Status CheckTexture(const TextureMap& t, const char* what) {
  if (t.width <= 0 || t.height <= 0 || t.width > MapGeometry::kMaxDimension ||
      t.height > MapGeometry::kMaxDimension ||
      t.pixels.size() != static_cast<size_t>(t.width) * t.height * 3)
    return InvalidArgument(std::string(what) + " texture is empty or inconsistent");
  return Status::Ok();
}
Status CheckMap(const DisplacementMap& d, const char* what) {
  const size_t n = static_cast<size_t>(d.width) * d.height;
  if (d.width <= 0 || d.height <= 0 || d.width > MapGeometry::kMaxDimension ||
      d.height > MapGeometry::kMaxDimension || d.distance_mm.size() != n || d.mask.size() != n)
    return InvalidArgument(std::string(what) + " displacement map is empty or inconsistent");
  return Status::Ok();
}

/// Integer grey level (BT.601 luma) of a texture.
std::vector<int> Grey(const TextureMap& t) {
  std::vector<int> g(static_cast<size_t>(t.width) * t.height);
  for (size_t k = 0; k < g.size(); ++k) {
    const uint8_t* p = &t.pixels[k * 3];
    g[k] = (77 * p[0] + 150 * p[1] + 29 * p[2] + 128) >> 8;
  }
  return g;
}

/// The displacement map resampled bilinearly onto a w x h grid (pixel-centre rule), invalid
/// samples left out of the interpolation; pixels with no valid neighbour get NaN.
std::vector<double> ResampleDisplacement(const DisplacementMap& d, int w, int h) {
  std::vector<double> out(static_cast<size_t>(w) * h, std::numeric_limits<double>::quiet_NaN());
  const double sx = static_cast<double>(d.width) / w, sy = static_cast<double>(d.height) / h;
  for (int j = 0; j < h; ++j) {
    const double y = std::clamp((j + 0.5) * sy - 0.5, 0.0, d.height - 1.0);
    const int y0 = std::min(static_cast<int>(y), std::max(d.height - 2, 0));
    const int y1 = std::min(y0 + 1, d.height - 1);
    const double fy = y - y0;
    for (int i = 0; i < w; ++i) {
      const double x = std::clamp((i + 0.5) * sx - 0.5, 0.0, d.width - 1.0);
      const int x0 = std::min(static_cast<int>(x), std::max(d.width - 2, 0));
      const int x1 = std::min(x0 + 1, d.width - 1);
      const double fx = x - x0;
      const size_t k[4] = {d.Index(x0, y0), d.Index(x1, y0), d.Index(x0, y1), d.Index(x1, y1)};
      const double wt[4] = {(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy};
      double sum = 0, total = 0;
      for (int t = 0; t < 4; ++t)
        if (d.mask[k[t]]) {
          sum += wt[t] * d.distance_mm[k[t]];
          total += wt[t];
        }
      if (total > 1e-9) out[static_cast<size_t>(j) * w + i] = sum / total;
    }
  }
  return out;
}

/// |grad f| = |df/dx| + |df/dy| (central differences, one-sided at the border).
template <typename T>
std::vector<double> GradientMagnitude(const std::vector<T>& f, int w, int h) {
  std::vector<double> g(f.size());
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const int xl = std::max(x - 1, 0), xr = std::min(x + 1, w - 1);
      const int yu = std::max(y - 1, 0), yd = std::min(y + 1, h - 1);
      const double gx = (static_cast<double>(f[static_cast<size_t>(y) * w + xr]) -
                         f[static_cast<size_t>(y) * w + xl]) /
                        std::max(xr - xl, 1);
      const double gy = (static_cast<double>(f[static_cast<size_t>(yd) * w + x]) -
                         f[static_cast<size_t>(yu) * w + x]) /
                        std::max(yd - yu, 1);
      g[static_cast<size_t>(y) * w + x] = std::abs(gx) + std::abs(gy);
    }
  return g;
}

/// Summed-area table with a zero first row and column: (w + 1) x (h + 1).
class Integral {
 public:
  Integral(int w, int h) : w_(w), h_(h), s_(static_cast<size_t>(w + 1) * (h + 1), 0.0) {}
  template <typename F>
  void Build(F value) {
    for (int y = 0; y < h_; ++y) {
      double row = 0;
      for (int x = 0; x < w_; ++x) {
        row += value(x, y);
        s_[At(x + 1, y + 1)] = s_[At(x + 1, y)] + row;
      }
    }
  }
  /// Sum over [x0, x1) x [y0, y1).
  double Sum(int x0, int y0, int x1, int y1) const {
    return s_[At(x1, y1)] - s_[At(x0, y1)] - s_[At(x1, y0)] + s_[At(x0, y0)];
  }

 private:
  size_t At(int x, int y) const { return static_cast<size_t>(y) * (w_ + 1) + x; }
  int w_, h_;
  std::vector<double> s_;
};

/// Eq. 5.9-5.12 over a side x side window around every region pixel, scaled to mean 1 over
/// the region (all zero when the image has no variation there).
std::vector<float> EccentricityWeights(const std::vector<double>& grad, int w, int h,
                                       const Region& region, int side) {
  const int half = side / 2;
  Integral s0(w, h), sx(w, h), sy(w, h), sxx(w, h), syy(w, h), sxy(w, h);
  auto g = [&](int x, int y) { return grad[static_cast<size_t>(y) * w + x]; };
  s0.Build([&](int x, int y) { return g(x, y); });
  sx.Build([&](int x, int y) { return g(x, y) * x; });
  sy.Build([&](int x, int y) { return g(x, y) * y; });
  sxx.Build([&](int x, int y) { return g(x, y) * x * x; });
  syy.Build([&](int x, int y) { return g(x, y) * y * y; });
  sxy.Build([&](int x, int y) { return g(x, y) * x * y; });
  std::vector<float> weight(static_cast<size_t>(w) * h, 0.f);
  double total = 0;
  size_t count = 0;
  for (int y = region.y0; y < region.y1; ++y) {
    for (int x = region.x0; x < region.x1; ++x) {
      const int ax = std::max(0, x - half), bx = std::min(w, x + half + 1);
      const int ay = std::max(0, y - half), by = std::min(h, y + half + 1);
      const double m = s0.Sum(ax, ay, bx, by);
      double value = 0;
      if (m > 1e-12) {
        // |grad f|-weighted central moments of the window's pixel positions (eq. 5.11-5.12).
        const double mx = sx.Sum(ax, ay, bx, by) / m, my = sy.Sum(ax, ay, bx, by) / m;
        const double mu20 = sxx.Sum(ax, ay, bx, by) - m * mx * mx;
        const double mu02 = syy.Sum(ax, ay, bx, by) - m * my * my;
        const double mu11 = sxy.Sum(ax, ay, bx, by) - m * mx * my;
        const double a = mu20 + mu02;
        const double b = std::sqrt((mu20 - mu02) * (mu20 - mu02) + 4 * mu11 * mu11);
        // Eccentricity (eq. 5.10): principal over minor axis; a line has eta -> infinity.
        if (a - b > 1e-9 * std::max(a, 1e-300)) value = m * (a - b) / (a + b);  // m / eta
      }
      weight[static_cast<size_t>(y) * w + x] = static_cast<float>(value);
      total += value;
      ++count;
    }
  }
  if (count == 0 || total <= 0) return std::vector<float>(weight.size(), 0.f);
  const float scale = static_cast<float>(count / total);
  for (float& v : weight) v *= scale;
  return weight;
}

/// Everything EstimateFlow needs about p and q on the texture grid.
struct MatchInputs {
  int w = 0, h = 0;
  Region region;
  std::vector<int> grey_p, grey_q;    // 0..255
  std::vector<int> shape_p, shape_q;  // grey levels x kShapeFixedPoint
  AlignmentWeights weights;
};

Result<MatchInputs> Prepare(const TextureMap& tp, const DisplacementMap& dp, const TextureMap& tq,
                            const DisplacementMap& dq, const AlignmentOptions& o) {
  FACECAST_RETURN_IF_ERROR(o.Validate());
  FACECAST_RETURN_IF_ERROR(CheckTexture(tp, "first"));
  FACECAST_RETURN_IF_ERROR(CheckTexture(tq, "second"));
  FACECAST_RETURN_IF_ERROR(CheckMap(dp, "first"));
  FACECAST_RETURN_IF_ERROR(CheckMap(dq, "second"));
  if (tp.width != tq.width || tp.height != tq.height)
    return InvalidArgument("the two textures differ in size");
  if (dp.width != dq.width || dp.height != dq.height)
    return InvalidArgument("the two displacement maps differ in size");
  MatchInputs in;
  in.w = tp.width;
  in.h = tp.height;
  in.region = MakeRegion(o, in.w, in.h);
  if (in.region.x1 <= in.region.x0 || in.region.y1 <= in.region.y0)
    return InvalidArgument("the alignment region is empty");
  in.grey_p = Grey(tp);
  in.grey_q = Grey(tq);
  std::vector<double> d_p = ResampleDisplacement(dp, in.w, in.h);
  std::vector<double> d_q = ResampleDisplacement(dq, in.w, in.h);
  // Holes compare as the region's mean displacement of p.
  double mean = 0;
  size_t count = 0;
  for (int y = in.region.y0; y < in.region.y1; ++y)
    for (int x = in.region.x0; x < in.region.x1; ++x) {
      const double v = d_p[static_cast<size_t>(y) * in.w + x];
      if (std::isfinite(v)) {
        mean += v;
        ++count;
      }
    }
  if (o.use_shape && count == 0)
    return InvalidData("no measured displacement in the alignment region");
  mean = count ? mean / count : 0;
  for (double& v : d_p)
    if (!std::isfinite(v)) v = mean;
  for (double& v : d_q)
    if (!std::isfinite(v)) v = mean;

  const std::vector<double> grad_t = GradientMagnitude(in.grey_p, in.w, in.h);
  const std::vector<double> grad_s = GradientMagnitude(d_p, in.w, in.h);
  // Shape in grey levels: the ratio of the mean gradient magnitudes over the region.
  double gt = 0, gs = 0;
  for (int y = in.region.y0; y < in.region.y1; ++y)
    for (int x = in.region.x0; x < in.region.x1; ++x) {
      gt += grad_t[static_cast<size_t>(y) * in.w + x];
      gs += grad_s[static_cast<size_t>(y) * in.w + x];
    }
  // A uniform texture (gt = 0) must not switch shape off: at least 1 grey level per px.
  const double region_pixels =
      static_cast<double>(in.region.x1 - in.region.x0) * (in.region.y1 - in.region.y0);
  const double target = std::max(gt, region_pixels);
  const double scale = gs > 1e-12 ? std::min(target / gs, 1e4) : 1.0;
  in.shape_p.resize(d_p.size());
  in.shape_q.resize(d_q.size());
  // Centre on the mean before scaling so the fixed-point values stay small.
  const double limit = 1 << 22;
  for (size_t k = 0; k < d_p.size(); ++k) {
    in.shape_p[k] =
        static_cast<int>(std::clamp((d_p[k] - mean) * scale * kShapeFixedPoint, -limit, limit));
    in.shape_q[k] =
        static_cast<int>(std::clamp((d_q[k] - mean) * scale * kShapeFixedPoint, -limit, limit));
  }
  in.weights.width = in.w;
  in.weights.height = in.h;
  if (o.use_weights) {
    in.weights.texture = EccentricityWeights(grad_t, in.w, in.h, in.region, o.texture_block);
    in.weights.shape = EccentricityWeights(grad_s, in.w, in.h, in.region, o.shape_block);
  } else {
    in.weights.texture.assign(grad_t.size(), 1.f);
    in.weights.shape.assign(grad_t.size(), 1.f);
  }
  if (!o.use_texture) std::fill(in.weights.texture.begin(), in.weights.texture.end(), 0.f);
  if (!o.use_shape) std::fill(in.weights.shape.begin(), in.weights.shape.end(), 0.f);
  return in;
}

/// E(v) of eq. 5.8 at pixel (x, y), evaluated directly (blocks clipped to the image, q's
/// coordinates clamped).
double BlockError(const MatchInputs& in, const AlignmentOptions& o, int x, int y, int u, int v) {
  const size_t k = static_cast<size_t>(y) * in.w + x;
  double e = 0;
  auto term = [&](int half, const std::vector<int>& fp, const std::vector<int>& fq) {
    const int ax = std::max(0, x - half), bx = std::min(in.w, x + half + 1);
    const int ay = std::max(0, y - half), by = std::min(in.h, y + half + 1);
    int64_t sum = 0;
    for (int yy = ay; yy < by; ++yy) {
      const int qy = std::clamp(yy + v, 0, in.h - 1);
      for (int xx = ax; xx < bx; ++xx) {
        const int qx = std::clamp(xx + u, 0, in.w - 1);
        sum += std::abs(fp[static_cast<size_t>(yy) * in.w + xx] -
                        fq[static_cast<size_t>(qy) * in.w + qx]);
      }
    }
    return static_cast<double>(sum) / ((bx - ax) * (by - ay));
  };
  if (in.weights.texture[k] > 0)
    e += in.weights.texture[k] * term(o.texture_block / 2, in.grey_p, in.grey_q);
  if (in.weights.shape[k] > 0)
    e += in.weights.shape[k] * term(o.shape_block / 2, in.shape_p, in.shape_q) / kShapeFixedPoint;
  return e;
}

void MedianFilter(FlowField* flow, const Region& region, int side) {
  const int half = side / 2;
  for (std::vector<float>* comp : {&flow->dx, &flow->dy}) {
    const std::vector<float> src = *comp;
    std::vector<float> window;
    for (int y = region.y0; y < region.y1; ++y)
      for (int x = region.x0; x < region.x1; ++x) {
        window.clear();
        for (int yy = std::max(region.y0, y - half); yy < std::min(region.y1, y + half + 1); ++yy)
          for (int xx = std::max(region.x0, x - half); xx < std::min(region.x1, x + half + 1); ++xx)
            window.push_back(src[flow->Index(xx, yy)]);
        std::nth_element(window.begin(), window.begin() + window.size() / 2, window.end());
        (*comp)[flow->Index(x, y)] = window[window.size() / 2];
      }
  }
}

Result<FlowField> Search(const MatchInputs& in, const AlignmentOptions& o, int radius) {
  const int w = in.w, h = in.h;
  const Region& r = in.region;
  const int ht = o.texture_block / 2, hs = o.shape_block / 2;
  const int margin = std::max(ht, hs);
  // The window of the difference images: the region plus the block margins, clipped.
  const int ex0 = std::max(0, r.x0 - margin), ex1 = std::min(w, r.x1 + margin);
  const int ey0 = std::max(0, r.y0 - margin), ey1 = std::min(h, r.y1 + margin);
  const int ew = ex1 - ex0, eh = ey1 - ey0;
  const int rw = r.x1 - r.x0, rh = r.y1 - r.y0;
  const size_t rn = static_cast<size_t>(rw) * rh;
  std::vector<float> best(rn, std::numeric_limits<float>::infinity());
  std::vector<int8_t> best_u(rn, 0), best_v(rn, 0);

  // Per-pixel weights and block areas inside the region.
  std::vector<float> wt(rn), ws(rn), inv_at(rn), inv_as(rn);
  std::vector<int> box(rn * 8);
  for (int y = r.y0; y < r.y1; ++y)
    for (int x = r.x0; x < r.x1; ++x) {
      const size_t k = static_cast<size_t>(y - r.y0) * rw + (x - r.x0);
      const size_t g = static_cast<size_t>(y) * w + x;
      wt[k] = in.weights.texture[g];
      ws[k] = in.weights.shape[g] / kShapeFixedPoint;
      int* b = &box[k * 8];
      b[0] = std::max(0, x - ht) - ex0;
      b[1] = std::min(w, x + ht + 1) - ex0;
      b[2] = std::max(0, y - ht) - ey0;
      b[3] = std::min(h, y + ht + 1) - ey0;
      b[4] = std::max(0, x - hs) - ex0;
      b[5] = std::min(w, x + hs + 1) - ex0;
      b[6] = std::max(0, y - hs) - ey0;
      b[7] = std::min(h, y + hs + 1) - ey0;
      inv_at[k] = 1.0f / ((b[1] - b[0]) * (b[3] - b[2]));
      inv_as[k] = 1.0f / ((b[5] - b[4]) * (b[7] - b[6]));
    }
  const bool any_texture = o.use_texture, any_shape = o.use_shape;

  // Candidates in order of increasing |v|: on ties the smaller motion wins.
  std::vector<std::pair<int, int>> candidates;
  for (int v = -radius; v <= radius; ++v)
    for (int u = -radius; u <= radius; ++u) candidates.emplace_back(u, v);
  std::stable_sort(candidates.begin(), candidates.end(), [](auto a, auto b) {
    return a.first * a.first + a.second * a.second < b.first * b.first + b.second * b.second;
  });

  // Exhaustive search with summed-area tables: for each v the absolute-difference images
  // of texture and shape over the window, then every block sum in O(1).
  const size_t sw = static_cast<size_t>(ew) + 1;
  std::vector<int64_t> sat_t(sw * (eh + 1), 0), sat_s(sw * (eh + 1), 0);
  std::vector<int> qcol(ew);
  for (const auto& [u, v] : candidates) {
    for (int x = 0; x < ew; ++x) qcol[x] = std::clamp(ex0 + x + u, 0, w - 1);
    for (int y = 0; y < eh; ++y) {
      const int py = ey0 + y, qy = std::clamp(py + v, 0, h - 1);
      const int* gp = &in.grey_p[static_cast<size_t>(py) * w + ex0];
      const int* gq = &in.grey_q[static_cast<size_t>(qy) * w];
      const int* sp = &in.shape_p[static_cast<size_t>(py) * w + ex0];
      const int* sq = &in.shape_q[static_cast<size_t>(qy) * w];
      int64_t row_t = 0, row_s = 0;
      int64_t* out_t = &sat_t[(y + 1) * sw + 1];
      int64_t* out_s = &sat_s[(y + 1) * sw + 1];
      const int64_t* up_t = &sat_t[y * sw + 1];
      const int64_t* up_s = &sat_s[y * sw + 1];
      for (int x = 0; x < ew; ++x) {
        if (any_texture) row_t += std::abs(gp[x] - gq[qcol[x]]);
        if (any_shape) row_s += std::abs(sp[x] - sq[qcol[x]]);
        out_t[x] = up_t[x] + row_t;
        out_s[x] = up_s[x] + row_s;
      }
    }
    auto sum = [sw](const std::vector<int64_t>& s, int x0, int x1, int y0, int y1) {
      return s[y1 * sw + x1] - s[y0 * sw + x1] - s[y1 * sw + x0] + s[y0 * sw + x0];
    };
    for (size_t k = 0; k < rn; ++k) {
      const int* b = &box[k * 8];
      float e = 0;
      if (any_texture)
        e += wt[k] * inv_at[k] * static_cast<float>(sum(sat_t, b[0], b[1], b[2], b[3]));
      if (any_shape)
        e += ws[k] * inv_as[k] * static_cast<float>(sum(sat_s, b[4], b[5], b[6], b[7]));
      if (e < best[k]) {
        best[k] = e;
        best_u[k] = static_cast<int8_t>(u);
        best_v[k] = static_cast<int8_t>(v);
      }
    }
  }

  FlowField flow(w, h);
  for (int y = r.y0; y < r.y1; ++y)
    for (int x = r.x0; x < r.x1; ++x) {
      const size_t k = static_cast<size_t>(y - r.y0) * rw + (x - r.x0);
      const int u = best_u[k], v = best_v[k];
      double fu = u, fv = v;
      if (o.subpixel) {
        // Parabola through E(v - e), E(v), E(v + e) along each axis.
        const double e0 = BlockError(in, o, x, y, u, v);
        auto refine = [&](double em, double ep) {
          const double denom = em - 2 * e0 + ep;
          if (!(denom > 1e-12)) return 0.0;
          return std::clamp(0.5 * (em - ep) / denom, -0.5, 0.5);
        };
        if (std::abs(u) < radius)
          fu += refine(BlockError(in, o, x, y, u - 1, v), BlockError(in, o, x, y, u + 1, v));
        if (std::abs(v) < radius)
          fv += refine(BlockError(in, o, x, y, u, v - 1), BlockError(in, o, x, y, u, v + 1));
      }
      flow.dx[flow.Index(x, y)] = static_cast<float>(fu);
      flow.dy[flow.Index(x, y)] = static_cast<float>(fv);
    }
  if (o.median_size > 0) MedianFilter(&flow, r, o.median_size);
  return flow;
}

// ---------------------------------------------------------------------------------------------
// Variational refinement (beyond the thesis, VariationalOptions)

/// A float image plane.
struct Plane {
  int w = 0, h = 0;
  std::vector<float> v;
  Plane() = default;
  Plane(int width, int height) : w(width), h(height), v(static_cast<size_t>(width) * height, 0.f) {}
  float& operator()(int x, int y) { return v[static_cast<size_t>(y) * w + x]; }
  float operator()(int x, int y) const { return v[static_cast<size_t>(y) * w + x]; }
  /// Bilinear sample, coordinates clamped to the plane.
  float Sample(float x, float y) const {
    x = std::clamp(x, 0.f, static_cast<float>(w - 1));
    y = std::clamp(y, 0.f, static_cast<float>(h - 1));
    const int x0 = std::min(static_cast<int>(x), std::max(w - 2, 0));
    const int y0 = std::min(static_cast<int>(y), std::max(h - 2, 0));
    const int x1 = std::min(x0 + 1, w - 1), y1 = std::min(y0 + 1, h - 1);
    const float fx = x - x0, fy = y - y0;
    const float top = (*this)(x0, y0) + fx * ((*this)(x1, y0) - (*this)(x0, y0));
    const float bottom = (*this)(x0, y1) + fx * ((*this)(x1, y1) - (*this)(x0, y1));
    return top + fy * (bottom - top);
  }
};

/// Binomial [1 4 6 4 1]/16 blur, then every second pixel: pixel i of the result is pixel 2i.
Plane Downsample(const Plane& p) {
  static constexpr float k[5] = {1 / 16.f, 4 / 16.f, 6 / 16.f, 4 / 16.f, 1 / 16.f};
  Plane rows((p.w + 1) / 2, p.h);
  for (int y = 0; y < p.h; ++y)
    for (int i = 0; i < rows.w; ++i) {
      float s = 0;
      for (int t = -2; t <= 2; ++t) s += k[t + 2] * p(std::clamp(2 * i + t, 0, p.w - 1), y);
      rows(i, y) = s;
    }
  Plane out(rows.w, (p.h + 1) / 2);
  for (int j = 0; j < out.h; ++j)
    for (int i = 0; i < out.w; ++i) {
      float s = 0;
      for (int t = -2; t <= 2; ++t) s += k[t + 2] * rows(i, std::clamp(2 * j + t, 0, p.h - 1));
      out(i, j) = s;
    }
  return out;
}

/// Five-point derivatives [1 -8 0 8 -1] / 12 along x and y, clamped at the border.
void Derivatives(const Plane& p, Plane* gx, Plane* gy) {
  *gx = Plane(p.w, p.h);
  *gy = Plane(p.w, p.h);
  auto at = [&](int x, int y) { return p(std::clamp(x, 0, p.w - 1), std::clamp(y, 0, p.h - 1)); };
  for (int y = 0; y < p.h; ++y)
    for (int x = 0; x < p.w; ++x) {
      (*gx)(x, y) = (at(x - 2, y) - 8 * at(x - 1, y) + 8 * at(x + 1, y) - at(x + 2, y)) / 12.f;
      (*gy)(x, y) = (at(x, y - 2) - 8 * at(x, y - 1) + 8 * at(x, y + 1) - at(x, y + 2)) / 12.f;
    }
}

void MedianPlane(Plane* p, int side) {
  const int half = side / 2;
  const Plane src = *p;
  std::vector<float> window;
  for (int y = 0; y < p->h; ++y)
    for (int x = 0; x < p->w; ++x) {
      window.clear();
      for (int yy = std::max(0, y - half); yy < std::min(p->h, y + half + 1); ++yy)
        for (int xx = std::max(0, x - half); xx < std::min(p->w, x + half + 1); ++xx)
          window.push_back(src(xx, yy));
      std::nth_element(window.begin(), window.begin() + window.size() / 2, window.end());
      (*p)(x, y) = window[window.size() / 2];
    }
}

/// One image channel of the data term at one pyramid level.
struct Channel {
  Plane p, q;  // frame p and frame q over the window
  float weight = 0;
};

/// Refines (u, v) on one pyramid level: warping, lagged diffusivity, SOR.
void RefineLevel(const std::vector<Channel>& channels, const VariationalOptions& o, Plane* u,
                 Plane* v) {
  const int w = u->w, h = u->h;
  const size_t n = static_cast<size_t>(w) * h;
  const float alpha = static_cast<float>(o.smoothness);
  constexpr float kEpsData2 = 1.0f, kEpsSmooth2 = 1e-4f;
  constexpr float kOmega = 1.8f;
  std::vector<Plane> qx(channels.size()), qy(channels.size()), px(channels.size()),
      py(channels.size());
  for (size_t c = 0; c < channels.size(); ++c) {
    Derivatives(channels[c].q, &qx[c], &qy[c]);
    Derivatives(channels[c].p, &px[c], &py[c]);
  }
  // Per channel and pixel: gradient (ix, iy) and temporal difference it of the warped q.
  std::vector<std::vector<float>> ix(channels.size(), std::vector<float>(n)),
      iy(channels.size(), std::vector<float>(n)), it(channels.size(), std::vector<float>(n));
  std::vector<uint8_t> inside(n);
  std::vector<float> a11(n), a12(n), a22(n), b1(n), b2(n), diff(n);
  Plane du(w, h), dv(w, h);
  for (int warp = 0; warp < o.warps; ++warp) {
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const size_t k = static_cast<size_t>(y) * w + x;
        const float sx = x + u->v[k], sy = y + v->v[k];
        inside[k] = sx >= 0 && sx <= w - 1 && sy >= 0 && sy <= h - 1;
        for (size_t c = 0; c < channels.size(); ++c) {
          // Gradients averaged between the warped q and p (symmetric linearisation).
          ix[c][k] = 0.5f * (qx[c].Sample(sx, sy) + px[c].v[k]);
          iy[c][k] = 0.5f * (qy[c].Sample(sx, sy) + py[c].v[k]);
          it[c][k] = channels[c].q.Sample(sx, sy) - channels[c].p.v[k];
        }
      }
    std::fill(du.v.begin(), du.v.end(), 0.f);
    std::fill(dv.v.begin(), dv.v.end(), 0.f);
    for (int outer = 0; outer < o.irls; ++outer) {
      // Lagged weights: data psi'(r) and the diffusivity psi_s' of the current total flow.
      for (size_t k = 0; k < n; ++k) {
        a11[k] = a12[k] = a22[k] = b1[k] = b2[k] = 0;
        if (!inside[k]) continue;
        for (size_t c = 0; c < channels.size(); ++c) {
          const float r = it[c][k] + ix[c][k] * du.v[k] + iy[c][k] * dv.v[k];
          const float wd = channels[c].weight / std::sqrt(r * r + kEpsData2);
          a11[k] += wd * ix[c][k] * ix[c][k];
          a12[k] += wd * ix[c][k] * iy[c][k];
          a22[k] += wd * iy[c][k] * iy[c][k];
          b1[k] -= wd * ix[c][k] * it[c][k];
          b2[k] -= wd * iy[c][k] * it[c][k];
        }
      }
      for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
          const int xr = std::min(x + 1, w - 1), yd = std::min(y + 1, h - 1);
          const size_t k = static_cast<size_t>(y) * w + x;
          const size_t kr = static_cast<size_t>(y) * w + xr, kd = static_cast<size_t>(yd) * w + x;
          const float ux = u->v[kr] + du.v[kr] - u->v[k] - du.v[k];
          const float uy = u->v[kd] + du.v[kd] - u->v[k] - du.v[k];
          const float vx = v->v[kr] + dv.v[kr] - v->v[k] - dv.v[k];
          const float vy = v->v[kd] + dv.v[kd] - v->v[k] - dv.v[k];
          diff[k] = alpha / std::sqrt(ux * ux + uy * uy + vx * vx + vy * vy + kEpsSmooth2);
        }
      for (int sweep = 0; sweep < o.sor; ++sweep)
        for (int y = 0; y < h; ++y)
          for (int x = 0; x < w; ++x) {
            const size_t k = static_cast<size_t>(y) * w + x;
            float sum_w = 0, su = 0, sv = 0;
            auto neighbour = [&](size_t m) {
              const float e = 0.5f * (diff[k] + diff[m]);
              sum_w += e;
              su += e * (u->v[m] + du.v[m] - u->v[k]);
              sv += e * (v->v[m] + dv.v[m] - v->v[k]);
            };
            if (x > 0) neighbour(k - 1);
            if (x + 1 < w) neighbour(k + 1);
            if (y > 0) neighbour(k - w);
            if (y + 1 < h) neighbour(k + w);
            const float d1 = a11[k] + sum_w, d2 = a22[k] + sum_w;
            if (d1 > 1e-12f) du.v[k] += kOmega * ((b1[k] - a12[k] * dv.v[k] + su) / d1 - du.v[k]);
            if (d2 > 1e-12f) dv.v[k] += kOmega * ((b2[k] - a12[k] * du.v[k] + sv) / d2 - dv.v[k]);
          }
    }
    for (size_t k = 0; k < n; ++k) {
      u->v[k] += du.v[k];
      v->v[k] += dv.v[k];
    }
    if (o.median_size > 0) {
      MedianPlane(u, o.median_size);
      MedianPlane(v, o.median_size);
    }
  }
}

/// The variational refinement of `initial` (block matching) over the region plus a margin of
/// `margin` px; the result is zero outside the region like the block matching's.
FlowField RefineVariational(const MatchInputs& in, const AlignmentOptions& o,
                            const FlowField& initial, int margin) {
  const VariationalOptions& vo = o.variational;
  const Region& r = in.region;
  const int wx0 = std::max(0, r.x0 - margin), wx1 = std::min(in.w, r.x1 + margin);
  const int wy0 = std::max(0, r.y0 - margin), wy1 = std::min(in.h, r.y1 + margin);
  const int ww = wx1 - wx0, wh = wy1 - wy0;
  // Level-0 channels over the window.
  std::vector<Channel> base;
  auto add = [&](const std::vector<int>& fp, const std::vector<int>& fq, float scale,
                 float weight) {
    Channel c;
    c.p = Plane(ww, wh);
    c.q = Plane(ww, wh);
    c.weight = weight;
    for (int y = 0; y < wh; ++y)
      for (int x = 0; x < ww; ++x) {
        const size_t g = static_cast<size_t>(y + wy0) * in.w + (x + wx0);
        c.p(x, y) = fp[g] * scale;
        c.q(x, y) = fq[g] * scale;
      }
    base.push_back(std::move(c));
  };
  if (o.use_texture) add(in.grey_p, in.grey_q, 1.f, 1.f);
  if (o.use_shape && vo.shape_weight > 0)
    add(in.shape_p, in.shape_q, 1.f / kShapeFixedPoint, static_cast<float>(vo.shape_weight));
  // The initial flow over the window: the region's flow, extended to the margin by the
  // nearest region pixel.
  Plane u0(ww, wh), v0(ww, wh);
  if (vo.init_from_block_matching)
    for (int y = 0; y < wh; ++y)
      for (int x = 0; x < ww; ++x) {
        const int gx = std::clamp(x + wx0, r.x0, r.x1 - 1),
                  gy = std::clamp(y + wy0, r.y0, r.y1 - 1);
        u0(x, y) = initial.dx[initial.Index(gx, gy)];
        v0(x, y) = initial.dy[initial.Index(gx, gy)];
      }
  // Pyramids (level 0 = full resolution); stop before a level gets smaller than 8 px.
  std::vector<std::vector<Channel>> pyramid = {base};
  std::vector<Plane> pu = {u0}, pv = {v0};
  while (static_cast<int>(pyramid.size()) < vo.levels && pyramid.back()[0].p.w >= 16 &&
         pyramid.back()[0].p.h >= 16) {
    std::vector<Channel> next;
    for (const Channel& c : pyramid.back())
      next.push_back({Downsample(c.p), Downsample(c.q), c.weight});
    pyramid.push_back(std::move(next));
    Plane nu = Downsample(pu.back()), nv = Downsample(pv.back());
    for (float& f : nu.v) f *= 0.5f;
    for (float& f : nv.v) f *= 0.5f;
    pu.push_back(std::move(nu));
    pv.push_back(std::move(nv));
  }
  const int top = static_cast<int>(pyramid.size()) - 1;
  Plane u = pu[top], v = pv[top];
  for (int level = top; level >= 0; --level) {
    if (level < top) {
      // Up one level: pixel i here is pixel i / 2 of the coarser level; vectors double.
      const Plane& shape = pyramid[level][0].p;
      Plane uu(shape.w, shape.h), vv(shape.w, shape.h);
      for (int y = 0; y < shape.h; ++y)
        for (int x = 0; x < shape.w; ++x) {
          uu(x, y) = 2.f * u.Sample(0.5f * x, 0.5f * y);
          vv(x, y) = 2.f * v.Sample(0.5f * x, 0.5f * y);
        }
      u = std::move(uu);
      v = std::move(vv);
    }
    RefineLevel(pyramid[level], vo, &u, &v);
  }
  FlowField out(in.w, in.h);
  for (int y = r.y0; y < r.y1; ++y)
    for (int x = r.x0; x < r.x1; ++x) {
      out.dx[out.Index(x, y)] = u(x - wx0, y - wy0);
      out.dy[out.Index(x, y)] = v(x - wx0, y - wy0);
    }
  return out;
}

int ScaledRadius(int radius_512, int width) {
  return std::clamp(static_cast<int>(std::lround(radius_512 * width / 512.0)), 1, 127);
}

}  // namespace

Status AlignmentOptions::Validate() const {
  if (texture_block < 1 || texture_block > 31 || texture_block % 2 == 0)
    return InvalidArgument("texture block must be odd, 1..31");
  if (shape_block < 1 || shape_block > 63 || shape_block % 2 == 0)
    return InvalidArgument("shape block must be odd, 1..63");
  if (search_radius < 1 || search_radius > 64)
    return InvalidArgument("search radius outside 1..64");
  if (!(region_left >= 0 && region_left < region_right && region_right <= 1 && region_top >= 0 &&
        region_top < region_bottom && region_bottom <= 1))
    return InvalidArgument(
        "alignment region must satisfy 0 <= left < right <= 1, 0 <= top < bottom <= 1");
  if (median_size != 0 && (median_size < 3 || median_size > 15 || median_size % 2 == 0))
    return InvalidArgument("median size must be 0 or odd 3..15");
  if (!use_texture && !use_shape) return InvalidArgument("alignment needs texture or shape");
  if (refinement != FlowRefinement::kNone && refinement != FlowRefinement::kVariational)
    return InvalidArgument("unknown flow refinement");
  if (refinement == FlowRefinement::kVariational) {
    FACECAST_RETURN_IF_ERROR(variational.Validate());
    if (!use_texture && variational.shape_weight <= 0)
      return InvalidArgument("variational refinement without texture needs shape_weight > 0");
  }
  return Status::Ok();
}

Status VariationalOptions::Validate() const {
  if (!(smoothness > 0 && smoothness <= 1000))
    return InvalidArgument("smoothness outside (0, 1000]");
  if (!(shape_weight >= 0 && shape_weight <= 100))
    return InvalidArgument("shape weight outside [0, 100]");
  if (levels < 1 || levels > 8) return InvalidArgument("pyramid levels outside 1..8");
  if (warps < 1 || warps > 50) return InvalidArgument("warps outside 1..50");
  if (irls < 1 || irls > 20) return InvalidArgument("lagged-diffusivity iterations outside 1..20");
  if (sor < 1 || sor > 200) return InvalidArgument("SOR sweeps outside 1..200");
  if (median_size != 0 && (median_size < 3 || median_size > 15 || median_size % 2 == 0))
    return InvalidArgument("variational median size must be 0 or odd 3..15");
  return Status::Ok();
}

Status SequenceAlignmentOptions::Validate() const {
  FACECAST_RETURN_IF_ERROR(flow.Validate());
  if (final_search_radius < 1 || final_search_radius > 64)
    return InvalidArgument("final search radius outside 1..64");
  return Status::Ok();
}

Result<AlignmentWeights> ComputeAlignmentWeights(const TextureMap& texture,
                                                 const DisplacementMap& displacement,
                                                 const AlignmentOptions& options) {
  Result<MatchInputs> in = Prepare(texture, displacement, texture, displacement, options);
  if (!in.ok()) return in.status();
  return std::move(in->weights);
}

Result<FlowField> EstimateFlow(const TextureMap& texture_p, const DisplacementMap& displacement_p,
                               const TextureMap& texture_q, const DisplacementMap& displacement_q,
                               const AlignmentOptions& options) {
  Result<MatchInputs> in = Prepare(texture_p, displacement_p, texture_q, displacement_q, options);
  if (!in.ok()) return in.status();
  const int radius = ScaledRadius(options.search_radius, in->w);
  if (options.refinement == FlowRefinement::kNone) return Search(*in, options, radius);
  // The refinement makes the vectors sub-pixel itself: the parabola fit (a fifth of the
  // block matching's time) is skipped, measured without loss (docs/analysis.md).
  AlignmentOptions start = options;
  start.subpixel = false;
  Result<FlowField> matched = Search(*in, start, radius);
  if (!matched.ok()) return matched;
  return RefineVariational(*in, options, *matched, radius + 8);
}

Result<SequenceAlignment> AlignSequence(const std::vector<TextureMap>& textures,
                                        const std::vector<DisplacementMap>& displacements,
                                        const SequenceAlignmentOptions& options) {
  FACECAST_RETURN_IF_ERROR(options.Validate());
  if (textures.size() < 2) return InvalidArgument("alignment needs a sequence of 2+ frames");
  if (textures.size() != displacements.size())
    return InvalidArgument("alignment needs one displacement map per texture");
  if (textures.size() > 100000) return ResourceExhausted("sequence longer than 100000 frames");
  for (size_t t = 0; t < textures.size(); ++t) {
    FACECAST_RETURN_IF_ERROR(
        CheckTexture(textures[t], "a").WithContext("frame " + std::to_string(t)));
    FACECAST_RETURN_IF_ERROR(
        CheckMap(displacements[t], "a").WithContext("frame " + std::to_string(t)));
    if (textures[t].width != textures[0].width || textures[t].height != textures[0].height ||
        displacements[t].width != displacements[0].width ||
        displacements[t].height != displacements[0].height)
      return InvalidArgument("frame " + std::to_string(t) + " differs in size from frame 0");
  }
  const int mw = displacements[0].width, mh = displacements[0].height;
  SequenceAlignment out;
  out.to_first.push_back(FlowField(textures[0].width, textures[0].height));
  out.textures.push_back(textures[0]);
  out.displacements.push_back(displacements[0]);
  AlignmentOptions final_options = options.flow;
  final_options.search_radius = options.final_search_radius;
  for (size_t t = 1; t < textures.size(); ++t) {
    FlowField to_first;
    if (options.recursive && t > 1) {
      Result<FlowField> step = EstimateFlow(textures[t], displacements[t], textures[t - 1],
                                            displacements[t - 1], options.flow);
      if (!step.ok()) return step.status();
      // Joined with the (refined) F_{t-1,0}: F_{t,0} = F_{t,t-1} then F_{t-1,0}.
      Result<FlowField> joined = ComposeFlows(*step, out.to_first[t - 1]);
      if (!joined.ok()) return joined.status();
      to_first = std::move(*joined);
    } else {
      Result<FlowField> direct =
          EstimateFlow(textures[t], displacements[t], textures[0], displacements[0], options.flow);
      if (!direct.ok()) return direct.status();
      to_first = std::move(*direct);
    }
    if (options.final_direct_pass && options.recursive && t > 1) {
      // Align to frame 0 once more: frame 0 pulled onto frame t's grid by the chained flow
      // (a backward warp: no gaps, no fold-overs from the opening mouth) is matched against
      // frame t, and the residual R joined in front: F_{t,0}(x) = R(x) + F(x + R(x)).
      Result<FlowField> map_flow = ResizeFlow(to_first, mw, mh);
      if (!map_flow.ok()) return map_flow.status();
      Result<TextureMap> pulled_t = BackwardWarp(textures[0], to_first);
      Result<DisplacementMap> pulled_d = BackwardWarp(displacements[0], *map_flow);
      if (!pulled_t.ok()) return pulled_t.status();
      if (!pulled_d.ok()) return pulled_d.status();
      Result<FlowField> residual =
          EstimateFlow(textures[t], displacements[t], *pulled_t, *pulled_d, final_options);
      if (!residual.ok()) return residual.status();
      Result<FlowField> refined = ComposeFlows(*residual, to_first);
      if (!refined.ok()) return refined.status();
      to_first = std::move(*refined);
    }
    Result<FlowField> map_flow = ResizeFlow(to_first, mw, mh);
    if (!map_flow.ok()) return map_flow.status();
    Result<TextureMap> aligned_t = ForwardWarp(textures[t], to_first);
    Result<DisplacementMap> aligned_d = ForwardWarp(displacements[t], *map_flow);
    if (!aligned_t.ok()) return aligned_t.status();
    if (!aligned_d.ok()) return aligned_d.status();
    out.to_first.push_back(std::move(to_first));
    out.textures.push_back(std::move(*aligned_t));
    out.displacements.push_back(std::move(*aligned_d));
  }
  return out;
}

}  // namespace facecast
