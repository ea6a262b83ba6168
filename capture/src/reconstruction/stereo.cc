#include "facecast/capture/reconstruction/stereo.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include <time.h>

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include <Eigen/Dense>

#include "parallel.h"

namespace facecast {
namespace {

constexpr int kPeaks = 4;
constexpr float kNone = -2.0f;

using parallel::ThreadCpuMs;
double Ms(std::chrono::steady_clock::time_point since) { return parallel::ElapsedMs(since); }

// Box mean and 1/sqrt(sum of squared deviations) of every (2w+1)^2 window; inv = 0 where the
// window leaves the image or is flatter than min_texture (grey-level std-dev).
struct WindowStats {
  std::vector<float> sum, inv;
};

WindowStats ComputeStats(const GrayImage& image, int w, double min_texture) {
  const int W = image.width, H = image.height;
  std::vector<uint64_t> s((W + 1) * static_cast<size_t>(H + 1), 0), q(s.size(), 0);
  for (int y = 0; y < H; ++y) {
    uint64_t rs = 0, rq = 0;
    for (int x = 0; x < W; ++x) {
      const uint64_t v = image.At(x, y);
      rs += v;
      rq += v * v;
      s[(y + 1) * static_cast<size_t>(W + 1) + x + 1] =
          s[y * static_cast<size_t>(W + 1) + x + 1] + rs;
      q[(y + 1) * static_cast<size_t>(W + 1) + x + 1] =
          q[y * static_cast<size_t>(W + 1) + x + 1] + rq;
    }
  }
  WindowStats stats;
  stats.sum.assign(static_cast<size_t>(W) * H, 0.0f);
  stats.inv.assign(stats.sum.size(), 0.0f);
  const double n = (2.0 * w + 1) * (2.0 * w + 1);
  const double min_var = min_texture * min_texture * n;
  auto box = [&](const std::vector<uint64_t>& ii, int x, int y) {
    const size_t stride = W + 1;
    return static_cast<double>(ii[(y + w + 1) * stride + x + w + 1] -
                               ii[(y - w) * stride + x + w + 1] - ii[(y + w + 1) * stride + x - w] +
                               ii[(y - w) * stride + x - w]);
  };
  for (int y = w; y < H - w; ++y)
    for (int x = w; x < W - w; ++x) {
      const double sum = box(s, x, y), sq = box(q, x, y);
      const double var = sq - sum * sum / n;
      const size_t p = static_cast<size_t>(y) * W + x;
      stats.sum[p] = static_cast<float>(sum);
      if (var > min_var) stats.inv[p] = static_cast<float>(1.0 / std::sqrt(var));
    }
  return stats;
}

struct Peak {
  float s[5];  // scores at d-2 .. d+2 (kNone outside the searched range)
  int d;
};

// Keeps the kPeaks best-scoring peaks of a pixel: appends while there is room, else replaces
// the weakest when `peak` scores higher.
inline void KeepPeak(const Peak& peak, Peak* list, uint8_t* count) {
  if (*count < kPeaks) {
    list[(*count)++] = peak;
    return;
  }
  int worst = 0;
  for (int k = 1; k < kPeaks; ++k)
    if (list[k].s[2] < list[worst].s[2]) worst = k;
  if (list[worst].s[2] < peak.s[2]) list[worst] = peak;
}

// One correlation sweep over a set of pixels, each with its own window and range.
struct Sweep {
  int width = 0, height = 0;
  // Inputs per pixel.
  std::vector<int16_t> lo, hi;  // inclusive range; lo > hi: pixel not matched
  std::vector<uint8_t> window;  // half-size
  // Outputs per pixel.
  std::vector<Peak> peaks;  // kPeaks per pixel
  std::vector<uint8_t> npeaks;
  std::vector<float> best;  // best score, kNone when never evaluated
  std::vector<int> best_d;
  std::vector<float> best_r;  // right-to-left best score per right pixel
  std::vector<int> best_r_d;

  void Init(int w, int h) {
    width = w;
    height = h;
    const size_t n = static_cast<size_t>(w) * h;
    lo.assign(n, 1);
    hi.assign(n, 0);
    window.assign(n, 0);
  }
};

void RunSweep(const GrayImage& left, const GrayImage& right, int min_w, int max_w,
              const std::vector<WindowStats>& left_stats,
              const std::vector<WindowStats>& right_stats, int tile, int threads, Sweep* sweep,
              double* helper_cpu_ms) {
  const int W = left.width, H = left.height;
  const size_t n = static_cast<size_t>(W) * H;
  sweep->peaks.assign(n * kPeaks, Peak{});
  sweep->npeaks.assign(n, 0);
  sweep->best.assign(n, kNone);
  sweep->best_d.assign(n, 0);
  sweep->best_r.assign(n, kNone);
  sweep->best_r_d.assign(n, 0);
  // Per-pixel left mean and inverse norm for the pixel's own window.
  std::vector<float> mean_l(n, 0.0f), inv_l(n, 0.0f);
  for (size_t p = 0; p < n; ++p) {
    if (sweep->lo[p] > sweep->hi[p]) continue;
    const int w = sweep->window[p];
    const WindowStats& st = left_stats[w - min_w];
    const float count = static_cast<float>((2 * w + 1) * (2 * w + 1));
    mean_l[p] = st.sum[p] / count;
    inv_l[p] = st.inv[p];
  }
  const int tiles_x = (W + tile - 1) / tile, tiles_y = (H + tile - 1) / tile;
  std::atomic<int> next_row{0};
  auto worker = [&] {
    std::vector<uint32_t> ii;
    std::vector<float> ring;
    for (int ty = next_row++; ty < tiles_y; ty = next_row++) {
      for (int tx = 0; tx < tiles_x; ++tx) {
        const int x0 = tx * tile, x1 = std::min(W, x0 + tile), y0 = ty * tile,
                  y1 = std::min(H, y0 + tile);
        int dlo = 1 << 30, dhi = -(1 << 30), wmax = 0;
        for (int y = y0; y < y1; ++y)
          for (int x = x0; x < x1; ++x) {
            const size_t p = static_cast<size_t>(y) * W + x;
            if (sweep->lo[p] > sweep->hi[p] || inv_l[p] <= 0) continue;
            dlo = std::min<int>(dlo, sweep->lo[p]);
            dhi = std::max<int>(dhi, sweep->hi[p]);
            wmax = std::max<int>(wmax, sweep->window[p]);
          }
        if (dlo > dhi) continue;
        const int rx0 = std::max(0, x0 - wmax), rx1 = std::min(W, x1 + wmax);
        const int ry0 = std::max(0, y0 - wmax), ry1 = std::min(H, y1 + wmax);
        const int rw = rx1 - rx0, rh = ry1 - ry0;
        const size_t stride = rw + 1;
        ii.assign(stride * (rh + 1), 0u);
        const int tw = x1 - x0;
        ring.assign(static_cast<size_t>(tw) * (y1 - y0) * 5, kNone);
        for (int d = dlo; d <= dhi + 2; ++d) {
          if (d <= dhi) {
            for (int y = ry0; y < ry1; ++y) {
              const uint8_t* lrow = &left.pixels[static_cast<size_t>(y) * W];
              const uint8_t* rrow = &right.pixels[static_cast<size_t>(y) * W];
              uint32_t* out = &ii[(y - ry0 + 1) * stride];
              const uint32_t* above = &ii[(y - ry0) * stride];
              uint32_t run = 0;
              for (int x = rx0; x < rx1; ++x) {
                const int xr = x - d;
                if (xr >= 0 && xr < W) run += static_cast<uint32_t>(lrow[x]) * rrow[xr];
                out[x - rx0 + 1] = above[x - rx0 + 1] + run;
              }
            }
          }
          const int slot = ((d % 5) + 5) % 5;
          for (int y = y0; y < y1; ++y)
            for (int x = x0; x < x1; ++x) {
              const size_t p = static_cast<size_t>(y) * W + x;
              const int lo = sweep->lo[p], hi = sweep->hi[p];
              if (d < lo || d > hi + 2 || inv_l[p] <= 0) continue;
              float* r = &ring[((static_cast<size_t>(y - y0) * tw) + (x - x0)) * 5];
              if (d == lo)
                for (int k = 0; k < 5; ++k) r[k] = kNone;
              float s = kNone;
              const int w = sweep->window[p];
              const int xr = x - d;
              if (d <= hi && xr - w >= 0 && xr + w < W) {
                const size_t q = static_cast<size_t>(y) * W + xr;
                const WindowStats& rs = right_stats[w - min_w];
                if (rs.inv[q] > 0) {
                  const int ax = x - w - rx0, bx = x + w + 1 - rx0, ay = y - w - ry0,
                            by = y + w + 1 - ry0;
                  const uint32_t cross = ii[by * stride + bx] - ii[ay * stride + bx] -
                                         ii[by * stride + ax] + ii[ay * stride + ax];
                  s = (static_cast<float>(cross) - mean_l[p] * rs.sum[q]) * inv_l[p] * rs.inv[q];
                  if (s > sweep->best[p]) {
                    sweep->best[p] = s;
                    sweep->best_d[p] = d;
                  }
                  if (s > sweep->best_r[q]) {
                    sweep->best_r[q] = s;
                    sweep->best_r_d[q] = d;
                  }
                }
              }
              r[slot] = s;
              // Local maximum at c = d - 2 with both neighbours searched.
              const float sc = r[(slot + 3) % 5], sm = r[(slot + 2) % 5], sp = r[(slot + 4) % 5];
              if (sc > 0.0f && sm > kNone && sp > kNone && sc > sm && sc >= sp) {
                Peak peak;
                peak.d = d - 2;
                peak.s[0] = r[(slot + 1) % 5];
                peak.s[1] = sm;
                peak.s[2] = sc;
                peak.s[3] = sp;
                peak.s[4] = s;
                KeepPeak(peak, &sweep->peaks[p * kPeaks], &sweep->npeaks[p]);
              }
            }
        }
      }
    }
  };
  *helper_cpu_ms += parallel::RunOnThreads(threads, worker);
  (void)max_w;
}

// ---------------------------------------------------------------------------------------------
// The fast sweep: the same scores, peaks and best matches as RunSweep, bit for bit, computed
// with one modular integral image per image for the window statistics, per-tile integral
// images of the products for the cross sums (stored per pixel and disparity), and a tight
// per-pixel pass over each pixel's own range. Buffers live in a reusable workspace so that
// repeated calls neither zero nor fault in ~100 MB of fresh pages.

// Modular uint32 integral image (box sums below 2^32 are exact).
void Integral(const GrayImage& image, bool squares, std::vector<uint32_t>* out) {
  const int W = image.width, H = image.height;
  const size_t stride = W + 1;
  out->resize(stride * (H + 1));
  uint32_t* ii = out->data();
  std::fill(ii, ii + stride, 0u);
  for (int y = 0; y < H; ++y) {
    const uint8_t* row = &image.pixels[static_cast<size_t>(y) * W];
    uint32_t* o = ii + (y + 1) * stride;
    const uint32_t* a = ii + y * stride;
    o[0] = 0;
    uint32_t run = 0;
    for (int x = 0; x < W; ++x) {
      const uint32_t v = row[x];
      run += squares ? v * v : v;
      o[x + 1] = a[x + 1] + run;
    }
  }
}

struct Workspace {
  std::vector<uint32_t> sum_left, sq_left, sum_right, sq_right;
  std::vector<float> mean_l, inv_l;
  std::vector<float> right_sum[16], right_inv[16];
  std::vector<uint8_t> rows_needed[16];
  Sweep coarse, dense;
  // Post-processing buffers.
  std::vector<int8_t> chosen;
  std::vector<uint8_t> mask, mask_scratch, mask_tmp;
  std::vector<int> next, label;
};

std::mutex g_workspace_mutex;
std::vector<std::unique_ptr<Workspace>> g_workspaces;

// RAII lease of a workspace from the process-wide pool.
class WorkspaceLease {
 public:
  WorkspaceLease() {
    std::lock_guard<std::mutex> lock(g_workspace_mutex);
    if (!g_workspaces.empty()) {
      ws_ = std::move(g_workspaces.back());
      g_workspaces.pop_back();
    } else {
      ws_ = std::make_unique<Workspace>();
    }
  }
  ~WorkspaceLease() {
    std::lock_guard<std::mutex> lock(g_workspace_mutex);
    if (g_workspaces.size() < 8) g_workspaces.push_back(std::move(ws_));
  }
  WorkspaceLease(const WorkspaceLease&) = delete;
  WorkspaceLease& operator=(const WorkspaceLease&) = delete;
  Workspace* operator->() { return ws_.get(); }
  Workspace& operator*() { return *ws_; }

 private:
  std::unique_ptr<Workspace> ws_;
};

// Box statistics exactly as ComputeStats (same double expressions, same float results).
inline void BoxStats(const uint32_t* s, const uint32_t* q, size_t stride, int x, int y, int w,
                     double n, double min_var, float* sum_out, float* inv_out) {
  const size_t a = (y - w) * stride, b = (y + w + 1) * stride;
  const double sum =
      static_cast<double>(s[b + x + w + 1] - s[a + x + w + 1] - s[b + x - w] + s[a + x - w]);
  const double sq =
      static_cast<double>(q[b + x + w + 1] - q[a + x + w + 1] - q[b + x - w] + q[a + x - w]);
  const double var = sq - sum * sum / n;
  *sum_out = static_cast<float>(sum);
  *inv_out = var > min_var ? static_cast<float>(1.0 / std::sqrt(var)) : 0.0f;
}

void RunSweepFast(const GrayImage& left, const GrayImage& right, int min_w, int max_w,
                  double min_texture, int tile, int threads, Workspace* ws, Sweep* sweep,
                  double* helper_cpu_ms) {
  const int W = left.width, H = left.height;
  const size_t n = static_cast<size_t>(W) * H, stride = W + 1;
  sweep->peaks.resize(n * kPeaks);  // no reset: npeaks says how many are valid
  sweep->npeaks.assign(n, 0);
  sweep->best.assign(n, kNone);
  sweep->best_d.assign(n, 0);
  sweep->best_r.assign(n, kNone);
  sweep->best_r_d.assign(n, 0);
  Integral(left, false, &ws->sum_left);
  Integral(left, true, &ws->sq_left);
  Integral(right, false, &ws->sum_right);
  Integral(right, true, &ws->sq_right);
  // Left statistics for each pixel's own window; right statistics for every window size.
  ws->mean_l.assign(n, 0.0f);
  ws->inv_l.assign(n, 0.0f);
  // Rows holding a pixel to match with window w: the only rows whose right statistics for w
  // are read (a pixel reads its own row, at in-image windows).
  for (int w = min_w; w <= max_w; ++w) ws->rows_needed[w].assign(H, 0);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      const size_t p = static_cast<size_t>(y) * W + x;
      if (sweep->lo[p] > sweep->hi[p]) continue;
      const int w = sweep->window[p];
      if (w >= min_w && w <= max_w) ws->rows_needed[w][y] = 1;
      if (y < w || y >= H - w || x < w || x >= W - w) continue;
      const double count = (2.0 * w + 1) * (2.0 * w + 1);
      float sum, inv;
      BoxStats(ws->sum_left.data(), ws->sq_left.data(), stride, x, y, w, count,
               min_texture * min_texture * count, &sum, &inv);
      ws->mean_l[p] = sum / static_cast<float>((2 * w + 1) * (2 * w + 1));
      ws->inv_l[p] = inv;
    }
  for (int w = min_w; w <= max_w; ++w) {
    std::vector<float>& rs = ws->right_sum[w];
    std::vector<float>& ri = ws->right_inv[w];
    rs.resize(n);  // entries of rows not computed below are never read
    ri.resize(n);
    const double count = (2.0 * w + 1) * (2.0 * w + 1), min_var = min_texture * min_texture * count;
    for (int y = w; y < H - w; ++y) {
      if (!ws->rows_needed[w][y]) continue;
      for (int x = w; x < W - w; ++x) {
        const size_t p = static_cast<size_t>(y) * W + x;
        BoxStats(ws->sum_right.data(), ws->sq_right.data(), stride, x, y, w, count, min_var, &rs[p],
                 &ri[p]);
      }
    }
  }
  const float* mean_l = ws->mean_l.data();
  const float* inv_l = ws->inv_l.data();
  const int tiles_x = (W + tile - 1) / tile, tiles_y = (H + tile - 1) / tile;
  std::atomic<int> next_row{0};
  auto worker = [&] {
    std::vector<uint32_t> ii, cross;
    std::vector<int> active;  // pixel indices of the tile with a range and a textured window
    std::vector<float> scores;
    for (int ty = next_row++; ty < tiles_y; ty = next_row++) {
      for (int tx = 0; tx < tiles_x; ++tx) {
        const int x0 = tx * tile, x1 = std::min(W, x0 + tile), y0 = ty * tile,
                  y1 = std::min(H, y0 + tile);
        int dlo = 1 << 30, dhi = -(1 << 30), wmax = 0;
        active.clear();
        for (int y = y0; y < y1; ++y)
          for (int x = x0; x < x1; ++x) {
            const size_t p = static_cast<size_t>(y) * W + x;
            if (sweep->lo[p] > sweep->hi[p] || inv_l[p] <= 0) continue;
            active.push_back(static_cast<int>(p));
            dlo = std::min<int>(dlo, sweep->lo[p]);
            dhi = std::max<int>(dhi, sweep->hi[p]);
            wmax = std::max<int>(wmax, sweep->window[p]);
          }
        if (active.empty()) continue;
        const int nd = dhi - dlo + 1;
        const int rx0 = std::max(0, x0 - wmax), rx1 = std::min(W, x1 + wmax);
        const int ry0 = std::max(0, y0 - wmax), ry1 = std::min(H, y1 + wmax);
        const int rw = rx1 - rx0;
        const size_t istride = rw + 1;
        ii.resize(istride * (ry1 - ry0 + 1));
        std::fill(ii.begin(), ii.begin() + istride, 0u);
        cross.resize(active.size() * static_cast<size_t>(nd));
        // Phase A: cross sums per disparity from the integral image of the products.
        for (int d = dlo; d <= dhi; ++d) {
          // Columns whose right partner x - d lies outside the image contribute 0.
          const int xa = std::clamp(d, rx0, rx1), xb = std::clamp(W + d, xa, rx1);
          for (int y = ry0; y < ry1; ++y) {
            const uint8_t* lrow = &left.pixels[static_cast<size_t>(y) * W];
            const uint8_t* rrow = &right.pixels[static_cast<size_t>(y) * W];
            uint32_t* out = &ii[(y - ry0 + 1) * istride];
            const uint32_t* above = &ii[(y - ry0) * istride];
            out[0] = 0;
            uint32_t run = 0;
            int x = rx0;
            for (; x < xa; ++x) out[x - rx0 + 1] = above[x - rx0 + 1];
            for (; x < xb; ++x) {
              run += static_cast<uint32_t>(lrow[x]) * rrow[x - d];
              out[x - rx0 + 1] = above[x - rx0 + 1] + run;
            }
            for (; x < rx1; ++x) out[x - rx0 + 1] = above[x - rx0 + 1] + run;
          }
          for (size_t a = 0; a < active.size(); ++a) {
            const int p = active[a];
            if (d < sweep->lo[p] || d > sweep->hi[p]) continue;
            const int x = p % W, y = p / W, w = sweep->window[p];
            const int ax = x - w - rx0, bx = x + w + 1 - rx0, ay = y - w - ry0,
                      by = y + w + 1 - ry0;
            cross[a * nd + (d - dlo)] = ii[by * istride + bx] - ii[ay * istride + bx] -
                                        ii[by * istride + ax] + ii[ay * istride + ax];
          }
        }
        // Phase B: scores, best matches and correlation peaks per pixel over its own range.
        for (size_t a = 0; a < active.size(); ++a) {
          const int p = active[a];
          const int x = p % W, lo = sweep->lo[p], hi = sweep->hi[p], w = sweep->window[p];
          const float* rsum = ws->right_sum[w].data();
          const float* rinv = ws->right_inv[w].data();
          const float ml = mean_l[p], il = inv_l[p];
          const uint32_t* cr = cross.data() + a * nd;              // cr[d - dlo]
          scores.assign(static_cast<size_t>(hi - lo + 5), kNone);  // d = lo-2 .. hi+2 at d - lo + 2
          float* sc = scores.data();
          float best = sweep->best[p];
          int best_d = sweep->best_d[p];
          for (int d = lo; d <= hi; ++d) {
            const int xr = x - d;
            if (xr - w < 0 || xr + w >= W) continue;
            const int q = p - d;
            if (rinv[q] > 0) {
              const float s = (static_cast<float>(cr[d - dlo]) - ml * rsum[q]) * il * rinv[q];
              sc[d - lo + 2] = s;
              if (s > best) {
                best = s;
                best_d = d;
              }
              if (s > sweep->best_r[q]) {
                sweep->best_r[q] = s;
                sweep->best_r_d[q] = d;
              }
            }
          }
          sweep->best[p] = best;
          sweep->best_d[p] = best_d;
          Peak* list = &sweep->peaks[static_cast<size_t>(p) * kPeaks];
          uint8_t& count = sweep->npeaks[p];
          for (int c = lo; c <= hi; ++c) {
            const float* around = sc + (c - lo);  // scores at c - 2 .. c + 2
            const float s0 = around[2], sm = around[1], sp = around[3];
            if (!(s0 > 0.0f && sm > kNone && sp > kNone && s0 > sm && s0 >= sp)) continue;
            Peak peak;
            peak.d = c;
            for (int k = 0; k < 5; ++k) peak.s[k] = around[k];
            KeepPeak(peak, list, &count);
          }
        }
      }
    }
  };
  *helper_cpu_ms += parallel::RunOnThreads(threads, worker);
}

std::vector<WindowStats> StatsFor(const GrayImage& image, int min_w, int max_w,
                                  double min_texture) {
  std::vector<WindowStats> stats;
  for (int w = min_w; w <= max_w; ++w) stats.push_back(ComputeStats(image, w, min_texture));
  return stats;
}

GrayImage Downsample2(const GrayImage& image) {
  GrayImage out(image.width / 2, image.height / 2);
  for (int y = 0; y < out.height; ++y)
    for (int x = 0; x < out.width; ++x)
      out.At(x, y) =
          static_cast<uint8_t>((image.At(2 * x, 2 * y) + image.At(2 * x + 1, 2 * y) +
                                image.At(2 * x, 2 * y + 1) + image.At(2 * x + 1, 2 * y + 1) + 2) /
                               4);
  return out;
}

void MeanSigma(const std::vector<float>& values, double* mean, double* sigma, int64_t* count) {
  double s = 0, q = 0;
  int64_t n = 0;
  for (float v : values)
    if (v > kNone) {
      s += v;
      q += static_cast<double>(v) * v;
      ++n;
    }
  *count = n;
  *mean = n ? s / n : 0;
  *sigma = n ? std::sqrt(std::max(0.0, q / n - *mean * *mean)) : 0;
}

double SubPixel(const Peak& peak, int samples) {
  const float* s = peak.s;
  if (samples == 5 && s[0] > kNone && s[4] > kNone) {
    const double a = (2 * s[0] - s[1] - 2 * s[2] - s[3] + 2 * s[4]) / 14.0;
    const double b = (-2 * s[0] - s[1] + s[3] + 2 * s[4]) / 10.0;
    if (a < 0) {
      const double offset = -b / (2 * a);
      if (std::abs(offset) <= 1.0) return peak.d + offset;
    }
  }
  if (samples >= 3) {
    const double denominator = s[1] - 2.0 * s[2] + s[3];
    if (denominator < 0) return peak.d + std::clamp(0.5 * (s[1] - s[3]) / denominator, -0.5, 0.5);
  }
  return peak.d;
}

}  // namespace

namespace {

// Dilate into caller-owned buffers (reused across frames: no fresh pages per call). Each
// output is the first non-zero value of its square window (left to right, then top to
// bottom), found in O(1) from the position of the next non-zero value.
void DilateInto(const std::vector<uint8_t>& mask, int width, int height, int size,
                std::vector<uint8_t>* out, std::vector<uint8_t>* tmp,
                std::vector<int>* next_buffer) {
  const int r = size / 2;
  tmp->resize(mask.size());
  out->resize(mask.size());
  next_buffer->resize(static_cast<size_t>(std::max(width, height)) + 1);
  int* next = next_buffer->data();
  for (int y = 0; y < height; ++y) {
    const uint8_t* row = &mask[static_cast<size_t>(y) * width];
    next[width] = width;
    for (int x = width - 1; x >= 0; --x) next[x] = row[x] ? x : next[x + 1];
    uint8_t* o = &(*tmp)[static_cast<size_t>(y) * width];
    for (int x = 0; x < width; ++x) {
      const int k = next[std::max(0, x - r)];
      o[x] = k <= std::min(width - 1, x + r) ? row[k] : 0;
    }
  }
  const uint8_t* t = tmp->data();
  for (int x = 0; x < width; ++x) {
    next[height] = height;
    for (int y = height - 1; y >= 0; --y)
      next[y] = t[static_cast<size_t>(y) * width + x] ? y : next[y + 1];
    for (int y = 0; y < height; ++y) {
      const int k = next[std::max(0, y - r)];
      (*out)[static_cast<size_t>(y) * width + x] =
          k <= std::min(height - 1, y + r) ? t[static_cast<size_t>(k) * width + x] : 0;
    }
  }
}

// Erode(mask) in place: the complement of the dilated complement.
void ErodeInPlace(std::vector<uint8_t>* mask, int width, int height, int size,
                  std::vector<uint8_t>* scratch, std::vector<uint8_t>* tmp,
                  std::vector<int>* next) {
  for (uint8_t& v : *mask) v = !v;
  DilateInto(*mask, width, height, size, scratch, tmp, next);
  for (size_t k = 0; k < mask->size(); ++k) (*mask)[k] = !(*scratch)[k];
}

// ---- Sub-pixel refinement and outlier filter (beyond the thesis). ----

// Moments of the matched disparities of a window about its centre (u, v relative to it).
struct PlaneSums {
  double s1 = 0, su = 0, sv = 0, suu = 0, suv = 0, svv = 0, sd = 0, sdu = 0, sdv = 0;
};

// Least-squares plane d = c0 + c1 u + c2 v from a window's moments; false with fewer than 3
// samples or a degenerate layout.
bool PlaneFromSums(const PlaneSums& m, double plane[3]) {
  if (m.s1 < 3) return false;
  // The symmetric 3x3 normal equations solved by the adjugate (Cramer): this runs once per
  // matched pixel, where a factorisation cost as much as the rest of the filter.
  const double a00 = m.s1, a01 = m.su, a02 = m.sv, a11 = m.suu, a12 = m.suv, a22 = m.svv;
  const double c00 = a11 * a22 - a12 * a12, c01 = a02 * a12 - a01 * a22,
               c02 = a01 * a12 - a02 * a11;
  const double det = a00 * c00 + a01 * c01 + a02 * c02;
  if (!(std::abs(det) >= 1e-9 * m.s1 * m.s1 * m.s1)) return false;
  const double c11 = a00 * a22 - a02 * a02, c12 = a01 * a02 - a00 * a12,
               c22 = a00 * a11 - a01 * a01;
  plane[0] = (c00 * m.sd + c01 * m.sdu + c02 * m.sdv) / det;
  plane[1] = (c01 * m.sd + c11 * m.sdu + c12 * m.sdv) / det;
  plane[2] = (c02 * m.sd + c12 * m.sdu + c22 * m.sdv) / det;
  return std::isfinite(plane[0]) && std::isfinite(plane[1]) && std::isfinite(plane[2]);
}

// Least-squares plane d = c0 + c1 u + c2 v through the matched disparities of the
// (2r+1)^2 neighbourhood of (x, y) (the centre included); false with fewer than 3 samples or
// a degenerate layout. *support = matched samples.
bool FitLocalPlane(const float* disparity, int W, int H, int x, int y, int r, double plane[3],
                   int* support) {
  PlaneSums m;
  for (int v = -r; v <= r; ++v) {
    const int yy = y + v;
    if (yy < 0 || yy >= H) continue;
    const float* row = disparity + static_cast<size_t>(yy) * W;
    for (int u = -r; u <= r; ++u) {
      const int xx = x + u;
      if (xx < 0 || xx >= W || row[xx] <= 0) continue;
      const double d = row[xx];
      m.s1 += 1;
      m.su += u;
      m.sv += v;
      m.suu += u * u;
      m.suv += u * v;
      m.svv += v * v;
      m.sd += d;
      m.sdu += d * u;
      m.sdv += d * v;
    }
  }
  *support = static_cast<int>(m.s1);
  return PlaneFromSums(m, plane);
}

// The outlier filter's plane fits for rows [y_begin, y_end) in O(1) per pixel: sliding
// (2r+1)^2 window sums of the moments in absolute coordinates, shifted to each centre. Every
// term is an integer or a float times an integer below 2^11, so for disparities of at least
// 1 px in images up to 2048 px every partial sum is exact in double and the moments, the
// planes and the decisions equal FitLocalPlane's bit for bit (checked: identical disparities
// and eval capture figures); smaller disparities may differ in the last bits only.
// Calls keep(x, y, fitted, support, plane) for every matched pixel.
template <typename Keep>
void SlidingPlaneFits(const float* disparity, int W, int H, int r, int y_begin, int y_end,
                      const Keep& keep) {
  constexpr int kMoments = 9;  // 1, X, Y, XX, XY, YY, d, dX, dY
  std::vector<double> column(static_cast<size_t>(kMoments) * W, 0.0);
  auto add_row = [&](int yy, double sign) {
    if (yy < 0 || yy >= H) return;
    const float* row = disparity + static_cast<size_t>(yy) * W;
    const double Y = yy;
    for (int X = 0; X < W; ++X) {
      if (row[X] <= 0) continue;
      const double d = row[X], x = X;
      double* c = &column[static_cast<size_t>(X) * kMoments];
      c[0] += sign;
      c[1] += sign * x;
      c[2] += sign * Y;
      c[3] += sign * (x * x);
      c[4] += sign * (x * Y);
      c[5] += sign * (Y * Y);
      c[6] += sign * d;
      c[7] += sign * (d * x);
      c[8] += sign * (d * Y);
    }
  };
  for (int yy = y_begin - r; yy <= y_begin + r; ++yy) add_row(yy, 1);
  for (int y = y_begin; y < y_end; ++y) {
    if (y > y_begin) {
      add_row(y - r - 1, -1);
      add_row(y + r, 1);
    }
    double window[kMoments] = {};
    for (int X = 0; X < std::min(r, W); ++X)
      for (int k = 0; k < kMoments; ++k) window[k] += column[static_cast<size_t>(X) * kMoments + k];
    const float* row = disparity + static_cast<size_t>(y) * W;
    for (int x = 0; x < W; ++x) {
      if (x + r < W)
        for (int k = 0; k < kMoments; ++k)
          window[k] += column[static_cast<size_t>(x + r) * kMoments + k];
      if (x - r - 1 >= 0)
        for (int k = 0; k < kMoments; ++k)
          window[k] -= column[static_cast<size_t>(x - r - 1) * kMoments + k];
      if (row[x] <= 0) continue;
      const double cx = x, cy = y, n = window[0];
      PlaneSums m;
      m.s1 = n;
      m.su = window[1] - cx * n;
      m.sv = window[2] - cy * n;
      m.suu = window[3] - 2 * cx * window[1] + cx * cx * n;
      m.suv = window[4] - cx * window[2] - cy * window[1] + cx * cy * n;
      m.svv = window[5] - 2 * cy * window[2] + cy * cy * n;
      m.sd = window[6];
      m.sdu = window[7] - cx * window[6];
      m.sdv = window[8] - cy * window[6];
      double plane[3] = {0, 0, 0};
      const bool fitted = PlaneFromSums(m, plane);
      keep(x, y, fitted, static_cast<int>(n), plane);
    }
  }
}

// Gauss-Newton (Lucas-Kanade) refinement of the disparity d (and with estimate_gx the
// horizontal disparity gradient gx) of left pixel (x0, y0): the left window
// L(x0 + u, y0 + v), |u|, |v| <= w, is matched against the right image sampled along row
// y0 + v at x0 + u - (d + gx u + gy v) (linear interpolation of the image and of its central-
// difference derivative), with the gain and offset fitted in closed form (as NCC is
// invariant to them). Returns false when the window leaves the image, the system is
// degenerate or d moves more than max_shift from its start.
bool RefineDisparity(const float* left, const float* right, const float* gradient, int W, int H,
                     int x0, int y0, int w, int iterations, bool estimate_gx, double max_shift,
                     double gy, double* d, double* gx) {
  if (x0 - w < 0 || x0 + w >= W || y0 - w < 0 || y0 + w >= H) return false;
  const int side = 2 * w + 1, n = side * side;
  float rs[31 * 31], gs[31 * 31];
  double sl = 0, sll = 0;
  for (int v = -w; v <= w; ++v)
    for (int u = -w; u <= w; ++u) {
      const double l = left[static_cast<size_t>(y0 + v) * W + x0 + u];
      sl += l;
      sll += l * l;
    }
  const double ml = sl / n, vl = sll - sl * ml;
  if (!(vl > 1e-6)) return false;
  const double d0 = *d;
  double dd = *d, g = *gx;
  for (int it = 0; it < iterations; ++it) {
    double sr = 0, srr = 0, slr = 0;
    int k = 0;
    for (int v = -w; v <= w; ++v) {
      const size_t row = static_cast<size_t>(y0 + v) * W;
      const double shift = dd + gy * v;
      for (int u = -w; u <= w; ++u, ++k) {
        const double xr = x0 + u - shift - g * u;
        const int i = static_cast<int>(std::floor(xr));
        if (i < 1 || i + 2 >= W) return false;
        const float f = static_cast<float>(xr - i);
        const float* rr = right + row + i;
        const float* gg = gradient + row + i;
        const float r = rr[0] + f * (rr[1] - rr[0]);
        rs[k] = r;
        gs[k] = gg[0] + f * (gg[1] - gg[0]);
        sr += r;
        srr += static_cast<double>(r) * r;
        slr += static_cast<double>(r) * left[row + x0 + u];
      }
    }
    const double mr = sr / n, vr = srr - sr * mr;
    if (!(vr > 1e-6)) return false;
    const double a = (slr - sl * mr) / vr, b = ml - a * mr;
    // Normal equations of sum (e + a G (dd' + u dg'))^2, e = L - a R - b.
    double h00 = 0, h01 = 0, h11 = 0, j0 = 0, j1 = 0;
    k = 0;
    for (int v = -w; v <= w; ++v) {
      const size_t row = static_cast<size_t>(y0 + v) * W;
      for (int u = -w; u <= w; ++u, ++k) {
        const double e = left[row + x0 + u] - a * rs[k] - b;
        const double jg = a * gs[k];
        h00 += jg * jg;
        j0 += jg * e;
        if (estimate_gx) {
          h01 += jg * jg * u;
          h11 += jg * jg * u * u;
          j1 += jg * e * u;
        }
      }
    }
    double step_d, step_g = 0;
    if (estimate_gx) {
      const double det = h00 * h11 - h01 * h01;
      if (!(det > 1e-12 * h00 * h11)) return false;
      step_d = -(h11 * j0 - h01 * j1) / det;
      step_g = -(h00 * j1 - h01 * j0) / det;
    } else {
      if (!(h00 > 1e-12)) return false;
      step_d = -j0 / h00;
    }
    step_d = std::clamp(step_d, -0.5, 0.5);
    step_g = std::clamp(step_g, -0.2, 0.2);
    dd += step_d;
    g += step_g;
    if (std::abs(dd - d0) > max_shift || std::abs(g) > 0.9) return false;
    if (std::abs(step_d) < 0.005 && std::abs(step_g) < 0.001) break;
  }
  *d = dd;
  *gx = g;
  return std::isfinite(dd);
}

// Refinement and outlier filter in place on `disparity` / `score` (0 = unknown).
void RefineAndFilter(const GrayImage& left_image, const GrayImage& right_image,
                     const StereoOptions& options, FloatImage* disparity, FloatImage* score,
                     StereoStats* stats, double* helper_cpu_ms) {
  const int W = disparity->width, H = disparity->height;
  const size_t n = static_cast<size_t>(W) * H;
  const int r = options.plane_radius;
  std::atomic<int64_t> refined{0}, rejected{0}, outliers{0};
  if (options.refinement != StereoOptions::Refinement::kNone) {
    std::vector<float> left(n), right(n), gradient(n, 0.0f);
    for (size_t k = 0; k < n; ++k) {
      left[k] = left_image.pixels[k];
      right[k] = right_image.pixels[k];
    }
    for (int y = 0; y < H; ++y)
      for (int x = 1; x + 1 < W; ++x) {
        const size_t k = static_cast<size_t>(y) * W + x;
        gradient[k] = 0.5f * (right[k + 1] - right[k - 1]);
      }
    const std::vector<float> initial = disparity->values;
    std::atomic<int> next_row{0};
    const bool estimate_gx = options.refinement == StereoOptions::Refinement::kSlanted;
    auto worker = [&] {
      int64_t local_refined = 0, local_rejected = 0;
      for (int y = next_row++; y < H; y = next_row++)
        for (int x = 0; x < W; ++x) {
          const size_t p = static_cast<size_t>(y) * W + x;
          if (initial[p] <= 0) continue;
          double plane[3] = {initial[p], 0, 0};
          int support = 0;
          if (!FitLocalPlane(initial.data(), W, H, x, y, r, plane, &support))
            plane[1] = plane[2] = 0;
          // Where the surface faces both cameras the parabola is as good (measured): refine only
          // where the views are foreshortened differently.
          if (std::hypot(plane[1], plane[2]) < options.refine_min_gradient) continue;
          double d = initial[p], gx = plane[1];
          if (RefineDisparity(left.data(), right.data(), gradient.data(), W, H, x, y,
                              options.refine_window, options.refine_iterations, estimate_gx,
                              options.refine_max_shift, plane[2], &d, &gx)) {
            disparity->values[p] = static_cast<float>(d);
            ++local_refined;
          } else {
            disparity->values[p] = score->values[p] = 0;
            ++local_rejected;
          }
        }
      refined += local_refined;
      rejected += local_rejected;
    };
    *helper_cpu_ms += parallel::RunOnThreads(options.threads, worker);
  }
  if (options.outlier_max_residual > 0) {
    const std::vector<float> current = disparity->values;
    const int needed =
        static_cast<int>(std::ceil(options.outlier_min_support * (2 * r + 1) * (2 * r + 1)));
    // Bands of rows, so that each worker slides its window sums down its own band.
    constexpr int kBandRows = 32;
    std::atomic<int> next_band{0};
    auto worker = [&] {
      int64_t local = 0;
      for (int band = next_band++; band * kBandRows < H; band = next_band++) {
        const int y_begin = band * kBandRows, y_end = std::min(H, y_begin + kBandRows);
        SlidingPlaneFits(current.data(), W, H, r, y_begin, y_end,
                         [&](int x, int y, bool fitted, int support, const double plane[3]) {
                           const size_t p = static_cast<size_t>(y) * W + x;
                           if (!fitted || support < needed ||
                               std::abs(current[p] - plane[0]) > options.outlier_max_residual) {
                             disparity->values[p] = score->values[p] = 0;
                             ++local;
                           }
                         });
      }
      outliers += local;
    };
    *helper_cpu_ms += parallel::RunOnThreads(options.threads, worker);
  }
  stats->refined = refined;
  stats->refine_rejected = rejected;
  stats->outliers = outliers;
}

}  // namespace

std::vector<uint8_t> Dilate(const std::vector<uint8_t>& mask, int width, int height, int size) {
  if (size <= 1) return mask;
  std::vector<uint8_t> out, tmp;
  std::vector<int> next;
  DilateInto(mask, width, height, size, &out, &tmp, &next);
  return out;
}

std::vector<uint8_t> Erode(const std::vector<uint8_t>& mask, int width, int height, int size) {
  std::vector<uint8_t> inverse(mask.size());
  for (size_t k = 0; k < mask.size(); ++k) inverse[k] = !mask[k];
  std::vector<uint8_t> grown = Dilate(inverse, width, height, size);
  for (size_t k = 0; k < mask.size(); ++k) grown[k] = !grown[k];
  return grown;
}

Status StereoOptions::Validate() const {
  if (min_disparity < 0 || max_disparity < min_disparity + 2 || max_disparity > 4000)
    return InvalidArgument("disparity range must satisfy 0 <= min, min + 2 <= max <= 4000");
  if (min_window < 1 || max_window < min_window || max_window > 15)
    return InvalidArgument("window half-sizes must satisfy 1 <= min <= max <= 15");
  if (!adaptive_window && (fixed_window < 1 || fixed_window > 15))
    return InvalidArgument("fixed window half-size outside 1..15");
  if (coarse_step < 2 || coarse_step % 2 || coarse_step > 32)
    return InvalidArgument("coarse step must be even, 2..32");
  if (coarse_window < 1 || coarse_window > 15)
    return InvalidArgument("coarse window outside 1..15");
  if (guided_radius < 0 || guided_radius > 1000)
    return InvalidArgument("guided radius outside 0..1000");
  if (subpixel_samples != 0 && subpixel_samples != 3 && subpixel_samples != 5)
    return InvalidArgument("subpixel samples must be 0, 3 or 5");
  if (threads < 1 || threads > 256) return InvalidArgument("threads outside 1..256");
  if (refinement != Refinement::kNone && refinement != Refinement::kDisparity &&
      refinement != Refinement::kSlanted)
    return InvalidArgument("unknown sub-pixel refinement");
  if (refine_window < 1 || refine_window > 15)
    return InvalidArgument("refine window half-size outside 1..15");
  if (refine_iterations < 1 || refine_iterations > 50)
    return InvalidArgument("refine iterations outside 1..50");
  if (!(refine_max_shift > 0 && refine_max_shift <= 10))
    return InvalidArgument("refine max shift outside (0, 10] px");
  if (!(refine_min_gradient >= 0 && refine_min_gradient <= 10))
    return InvalidArgument("refine min gradient outside 0..10");
  if (plane_radius < 1 || plane_radius > 15) return InvalidArgument("plane radius outside 1..15");
  if (!(outlier_max_residual >= 0 && outlier_max_residual <= 100))
    return InvalidArgument("outlier max residual outside 0..100 px");
  if (!(outlier_min_support >= 0 && outlier_min_support <= 1))
    return InvalidArgument("outlier min support outside 0..1");
  if (closing_size < 0 || closing_size > 31 || erosion_size < 0 || erosion_size > 31)
    return InvalidArgument("closing and erosion sizes outside 0..31");
  if (!(gradient_max >= 0)) return InvalidArgument("gradient_max must be >= 0");
  if (!(t1_max > 0 && t1_max < 1)) return InvalidArgument("t1_max outside (0, 1)");
  if (!(min_seed_fraction >= 0 && min_seed_fraction <= 0.5))
    return InvalidArgument("min_seed_fraction outside 0..0.5");
  return Status::Ok();
}

Result<StereoResult> MatchStereo(const GrayImage& left, const GrayImage& right,
                                 const StereoOptions& options) {
  FACECAST_RETURN_IF_ERROR(options.Validate());
  if (left.empty() || right.empty()) return InvalidArgument("stereo: empty image");
  if (left.width != right.width || left.height != right.height)
    return InvalidArgument("stereo: left " + std::to_string(left.width) + "x" +
                           std::to_string(left.height) + " and right " +
                           std::to_string(right.width) + "x" + std::to_string(right.height) +
                           " differ in size");
  const int W = left.width, H = left.height;
  if (W < 32 || H < 32) return InvalidArgument("stereo: images smaller than 32x32");
  const auto start = std::chrono::steady_clock::now();
  const double cpu_start = ThreadCpuMs();
  double helper_cpu = 0;  // sweep helper threads' CPU ms of the current stage
  WorkspaceLease workspace;
  StereoResult result;
  StereoStats& stats = result.stats;
  const int min_w = options.adaptive_window ? options.min_window : options.fixed_window;
  const int max_w = options.adaptive_window ? options.max_window : options.fixed_window;

  // ---- Pass 1: coarse disparities on the half-resolution pair (for the gradient map). ----
  const int step = options.coarse_step, half_step = step / 2;
  const int gw = (W + step - 1) / step, gh = (H + step - 1) / step;
  std::vector<float> coarse(static_cast<size_t>(gw) * gh, 0.0f);
  if (options.adaptive_window || options.guided_radius > 0) {
    const GrayImage hl = Downsample2(left), hr = Downsample2(right);
    const int cw = options.coarse_window;
    Sweep& sweep = workspace->coarse;
    sweep.Init(hl.width, hl.height);
    const int clo = std::max(0, options.min_disparity / 2), chi = (options.max_disparity + 1) / 2;
    for (int y = 0; y < hl.height; y += half_step)
      for (int x = 0; x < hl.width; x += half_step) {
        const size_t p = static_cast<size_t>(y) * hl.width + x;
        sweep.lo[p] = static_cast<int16_t>(clo);
        sweep.hi[p] = static_cast<int16_t>(chi);
        sweep.window[p] = static_cast<uint8_t>(cw);
      }
    if (options.fast_sweep) {
      RunSweepFast(hl, hr, cw, cw, options.min_texture, 32, options.threads, &*workspace, &sweep,
                   &helper_cpu);
    } else {
      const std::vector<WindowStats> cl = StatsFor(hl, cw, cw, options.min_texture);
      const std::vector<WindowStats> cr = StatsFor(hr, cw, cw, options.min_texture);
      RunSweep(hl, hr, cw, cw, cl, cr,
               std::max(16, (hl.height + options.threads - 1) / options.threads), options.threads,
               &sweep, &helper_cpu);
    }
    double mean, sigma;
    int64_t count;
    MeanSigma(sweep.best, &mean, &sigma, &count);
    for (int gy = 0; gy < gh; ++gy)
      for (int gx = 0; gx < gw; ++gx) {
        const int x = gx * half_step, y = gy * half_step;
        if (x >= hl.width || y >= hl.height) continue;
        const size_t p = static_cast<size_t>(y) * hl.width + x;
        if (!(sweep.best[p] > kNone) || sweep.best[p] < mean - sigma) continue;
        const int d = sweep.best_d[p];
        const int xr = x - d;
        if (xr < 0 || std::abs(sweep.best_r_d[static_cast<size_t>(y) * hl.width + xr] - d) > 1)
          continue;
        coarse[static_cast<size_t>(gy) * gw + gx] = static_cast<float>(2 * d);
      }
  }
  stats.coarse_ms = Ms(start);
  double cpu_mark = ThreadCpuMs();
  stats.coarse_cpu_ms = cpu_mark - cpu_start + helper_cpu;
  helper_cpu = 0;

  // ---- Pass 2: dense matching with the adaptive window (Table 3.1). ----
  const auto dense_start = std::chrono::steady_clock::now();
  const double gmax = options.gradient_max > 0
                          ? options.gradient_max
                          : std::sqrt(2.0) * (options.max_disparity - options.min_disparity);
  auto coarse_at = [&](int gx, int gy) -> float {
    if (gx < 0 || gy < 0 || gx >= gw || gy >= gh) return 0.0f;
    return coarse[static_cast<size_t>(gy) * gw + gx];
  };
  std::vector<uint8_t> grid_window(coarse.size(), static_cast<uint8_t>(max_w));
  if (options.adaptive_window) {
    const int levels = max_w - min_w + 1;
    for (int gy = 0; gy < gh; ++gy)
      for (int gx = 0; gx < gw; ++gx) {
        double g = 1.0;
        if (coarse_at(gx, gy) > 0) {
          const double du = 0.5 * (coarse_at(gx + 1, gy) - coarse_at(gx - 1, gy));
          const double dv = 0.5 * (coarse_at(gx, gy + 1) - coarse_at(gx, gy - 1));
          g = std::min(1.0, std::hypot(du, dv) / gmax);  // eq. 3.8
        }
        const int level = std::min(levels - 1, static_cast<int>(g * levels));
        grid_window[static_cast<size_t>(gy) * gw + gx] = static_cast<uint8_t>(max_w - level);
      }
  }
  Sweep& sweep = workspace->dense;
  sweep.Init(W, H);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      const size_t p = static_cast<size_t>(y) * W + x;
      const int gx = std::min(gw - 1, (x + half_step) / step),
                gy = std::min(gh - 1, (y + half_step) / step);
      int lo = options.min_disparity, hi = options.max_disparity;
      if (options.guided_radius > 0) {
        float cmin = 1e9f, cmax = -1e9f;
        for (int dy = -1; dy <= 1; ++dy)
          for (int dx = -1; dx <= 1; ++dx) {
            const float c = coarse_at(gx + dx, gy + dy);
            if (c > 0) {
              cmin = std::min(cmin, c);
              cmax = std::max(cmax, c);
            }
          }
        if (cmin > cmax) continue;
        lo = std::max(lo, static_cast<int>(std::floor(cmin)) - options.guided_radius);
        hi = std::min(hi, static_cast<int>(std::ceil(cmax)) + options.guided_radius);
        if (lo > hi) continue;
      }
      sweep.lo[p] = static_cast<int16_t>(lo);
      sweep.hi[p] = static_cast<int16_t>(hi);
      sweep.window[p] = options.adaptive_window ? grid_window[static_cast<size_t>(gy) * gw + gx]
                                                : static_cast<uint8_t>(options.fixed_window);
    }
  if (options.fast_sweep) {
    RunSweepFast(left, right, min_w, max_w, options.min_texture,
                 options.guided_radius > 0 ? 24 : 32, options.threads, &*workspace, &sweep,
                 &helper_cpu);
  } else {
    const std::vector<WindowStats> ls = StatsFor(left, min_w, max_w, options.min_texture);
    const std::vector<WindowStats> rs = StatsFor(right, min_w, max_w, options.min_texture);
    const int tile =
        options.guided_radius > 0 ? 32 : std::max(16, (H + options.threads - 1) / options.threads);
    RunSweep(left, right, min_w, max_w, ls, rs, options.guided_radius > 0 ? 32 : tile,
             options.threads, &sweep, &helper_cpu);
  }
  stats.dense_ms = Ms(dense_start);
  stats.dense_cpu_ms = ThreadCpuMs() - cpu_mark + helper_cpu;
  cpu_mark = ThreadCpuMs();

  // ---- Neighbourhood consistency (§3.3.5) with the mutual constraint. ----
  const auto nc_start = std::chrono::steady_clock::now();
  MeanSigma(sweep.best, &stats.mean_best, &stats.sigma_best, &stats.candidates);
  stats.t1 = stats.t1_thesis = stats.mean_best + options.t1_sigmas * stats.sigma_best;
  stats.t2 = stats.mean_best - options.t2_sigmas * stats.sigma_best;
  const float t2 = static_cast<float>(stats.t2);
  const size_t n = static_cast<size_t>(W) * H;
  std::vector<int8_t>& chosen = workspace->chosen;
  auto mutual_ok = [&](size_t p, int d) {
    if (options.mutual_tolerance < 0) return true;
    const int x = static_cast<int>(p % W), xr = x - d;
    if (xr < 0) return false;
    return std::abs(sweep.best_r_d[p - d] - d) <= options.mutual_tolerance;
  };
  // First iteration: a single peak above t1 (consistency) or the best peak above t2 (plain
  // best match); returns the number of pixels chosen.
  auto select_seeds = [&](float t1) {
    chosen.assign(n, -1);
    int64_t seeds = 0;
    for (size_t p = 0; p < n; ++p) {
      const Peak* list = &sweep.peaks[p * kPeaks];
      int strong = 0, strong_index = -1, best_index = -1;
      for (int k = 0; k < sweep.npeaks[p]; ++k) {
        if (list[k].s[2] > t1) {
          ++strong;
          strong_index = k;
        }
        if (best_index < 0 || list[k].s[2] > list[best_index].s[2]) best_index = k;
      }
      if (options.neighbourhood_consistency) {
        if (strong == 1 && mutual_ok(p, list[strong_index].d)) {
          chosen[p] = static_cast<int8_t>(strong_index);
          ++seeds;
        }
      } else if (best_index >= 0 && list[best_index].s[2] > t2 &&
                 mutual_ok(p, list[best_index].d)) {
        chosen[p] = static_cast<int8_t>(best_index);
        ++seeds;
      }
    }
    return seeds;
  };
  if (options.neighbourhood_consistency && stats.t1 > options.t1_max) {
    // Scores piled up near 1 (a textured photograph): mean + sigma would admit no seed.
    stats.t1 = options.t1_max;
    stats.t1_capped = true;
  }
  stats.seeds = select_seeds(static_cast<float>(stats.t1));
  const double wanted_seeds = options.min_seed_fraction * static_cast<double>(stats.candidates);
  if (options.neighbourhood_consistency && stats.seeds < wanted_seeds && stats.candidates > 0) {
    // Too few seeds for the iterations to spread from: lower t1 to the best-score quantile
    // that q of the candidates exceed, doubling q until enough seeds (or t1 reaches t2).
    std::vector<float> best;
    best.reserve(static_cast<size_t>(stats.candidates));
    for (float v : sweep.best)
      if (v > kNone) best.push_back(v);
    for (double q = options.min_seed_fraction; q <= 0.5 && stats.seeds < wanted_seeds; q *= 2) {
      const size_t rank =
          std::min(best.size() - 1,
                   static_cast<size_t>(std::floor((1.0 - q) * static_cast<double>(best.size()))));
      std::nth_element(best.begin(), best.begin() + static_cast<std::ptrdiff_t>(rank), best.end());
      const double t = std::max(stats.t2, static_cast<double>(best[rank]));
      if (t >= stats.t1) continue;
      stats.t1 = t;
      stats.t1_lowered = true;
      stats.seeds = select_seeds(static_cast<float>(stats.t1));
      if (t <= stats.t2) break;
    }
  }
  if (options.neighbourhood_consistency) {
    // The unresolved pixels with peaks, in raster order: each iteration visits them forwards
    // or backwards exactly as a full raster scan would, without walking the rest.
    std::vector<int> pending;
    for (size_t p = 0; p < n; ++p)
      if (chosen[p] < 0 && sweep.npeaks[p] > 0) pending.push_back(static_cast<int>(p));
    for (int iteration = 0; iteration < 2000; ++iteration) {
      int64_t changed = 0;
      const bool forward = iteration % 2 == 0;
      const int count_pending = static_cast<int>(pending.size());
      for (int index = 0; index < count_pending; ++index) {
        {
          const size_t p =
              static_cast<size_t>(pending[forward ? index : count_pending - 1 - index]);
          const int x = static_cast<int>(p % W), y = static_cast<int>(p / W);
          if (chosen[p] >= 0) continue;
          double sum = 0;
          int count = 0;
          for (int dy = -1; dy <= 1; ++dy)
            for (int dx = -1; dx <= 1; ++dx) {
              const int nx = x + dx, ny = y + dy;
              if ((dx == 0 && dy == 0) || nx < 0 || ny < 0 || nx >= W || ny >= H) continue;
              const size_t q = static_cast<size_t>(ny) * W + nx;
              if (chosen[q] >= 0) {
                sum += sweep.peaks[q * kPeaks + chosen[q]].d;
                ++count;
              }
            }
          if (count == 0) continue;
          const double mean = sum / count;
          const Peak* list = &sweep.peaks[p * kPeaks];
          int pick = -1;
          double distance = options.consistency_max_jump;
          for (int k = 0; k < sweep.npeaks[p]; ++k) {
            if (list[k].s[2] <= t2) continue;
            const double dd = std::abs(list[k].d - mean);
            if (dd <= distance) {
              distance = dd;
              pick = k;
            }
          }
          if (pick >= 0) {
            chosen[p] = static_cast<int8_t>(pick);
            ++changed;
          }
        }
      }
      stats.resolved += changed;
      stats.iterations = iteration + 1;
      if (changed == 0) break;
      pending.erase(
          std::remove_if(pending.begin(), pending.end(), [&](int p) { return chosen[p] >= 0; }),
          pending.end());
    }
  }
  stats.consistency_ms = Ms(nc_start);
  stats.consistency_cpu_ms = ThreadCpuMs() - cpu_mark;
  cpu_mark = ThreadCpuMs();

  // ---- Sub-pixel disparity, ordering constraint, silhouette filter, largest component. ----
  const auto post_start = std::chrono::steady_clock::now();
  result.disparity = FloatImage(W, H);
  result.score = FloatImage(W, H);
  for (size_t p = 0; p < n; ++p) {
    if (chosen[p] < 0) continue;
    const Peak& peak = sweep.peaks[p * kPeaks + chosen[p]];
    result.disparity.values[p] = static_cast<float>(SubPixel(peak, options.subpixel_samples));
    result.score.values[p] = peak.s[2];
    stats.window_histogram[std::min(15, static_cast<int>(sweep.window[p]))]++;
  }
  if (options.ordering) {
    for (int y = 0; y < H; ++y) {
      int last = -1;
      for (int x = 0; x < W; ++x) {
        const size_t p = static_cast<size_t>(y) * W + x;
        if (result.disparity.values[p] == 0) continue;
        if (last >= 0) {
          const size_t q = static_cast<size_t>(y) * W + last;
          // Right positions must keep their order: x - d increases with x.
          if (x - result.disparity.values[p] <= last - result.disparity.values[q] - 0.5f) {
            if (result.score.values[p] < result.score.values[q]) {
              result.disparity.values[p] = result.score.values[p] = 0;
              continue;
            }
            result.disparity.values[q] = result.score.values[q] = 0;
          }
        }
        last = x;
      }
    }
  }
  std::vector<uint8_t>& mask = workspace->mask;
  mask.resize(n);
  for (size_t p = 0; p < n; ++p) mask[p] = result.disparity.values[p] > 0;
  if (options.closing_size > 1) {
    DilateInto(mask, W, H, options.closing_size, &workspace->mask_scratch, &workspace->mask_tmp,
               &workspace->next);
    mask.swap(workspace->mask_scratch);
    ErodeInPlace(&mask, W, H, options.closing_size, &workspace->mask_scratch, &workspace->mask_tmp,
                 &workspace->next);
  }
  if (options.erosion_size > 1)
    ErodeInPlace(&mask, W, H, options.erosion_size, &workspace->mask_scratch, &workspace->mask_tmp,
                 &workspace->next);
  for (size_t p = 0; p < n; ++p)
    if (!mask[p]) result.disparity.values[p] = result.score.values[p] = 0;
  if (options.largest_component) {
    std::vector<int>& label = workspace->label;
    label.assign(n, -1);
    std::vector<size_t> stack;
    int best_label = -1;
    size_t best_size = 0;
    int next = 0;
    for (size_t seed = 0; seed < n; ++seed) {
      if (result.disparity.values[seed] == 0 || label[seed] >= 0) continue;
      size_t size = 0;
      stack.push_back(seed);
      label[seed] = next;
      while (!stack.empty()) {
        const size_t p = stack.back();
        stack.pop_back();
        ++size;
        const int x = static_cast<int>(p % W), y = static_cast<int>(p / W);
        const int nx[4] = {x - 1, x + 1, x, x}, ny[4] = {y, y, y - 1, y + 1};
        for (int k = 0; k < 4; ++k) {
          if (nx[k] < 0 || ny[k] < 0 || nx[k] >= W || ny[k] >= H) continue;
          const size_t q = static_cast<size_t>(ny[k]) * W + nx[k];
          if (label[q] >= 0 || result.disparity.values[q] == 0) continue;
          if (std::abs(result.disparity.values[q] - result.disparity.values[p]) >
              options.component_max_step)
            continue;
          label[q] = next;
          stack.push_back(q);
        }
      }
      if (size > best_size) {
        best_size = size;
        best_label = next;
      }
      ++next;
    }
    for (size_t p = 0; p < n; ++p)
      if (label[p] != best_label) result.disparity.values[p] = result.score.values[p] = 0;
  }
  stats.post_ms = Ms(post_start);
  stats.post_cpu_ms = ThreadCpuMs() - cpu_mark;
  cpu_mark = ThreadCpuMs();
  if (options.refinement != StereoOptions::Refinement::kNone || options.outlier_max_residual > 0) {
    const auto refine_start = std::chrono::steady_clock::now();
    helper_cpu = 0;
    RefineAndFilter(left, right, options, &result.disparity, &result.score, &stats, &helper_cpu);
    stats.refine_ms = Ms(refine_start);
    stats.refine_cpu_ms = ThreadCpuMs() - cpu_mark + helper_cpu;
  }
  for (size_t p = 0; p < n; ++p) stats.valid += result.disparity.values[p] > 0;
  stats.total_ms = Ms(start);
  return result;
}

GrayImage DownscaleImage(const GrayImage& image, int factor) {
  factor = std::clamp(factor, 1, 16);
  GrayImage out(image.width / factor, image.height / factor);
  const int area = factor * factor;
  for (int y = 0; y < out.height; ++y)
    for (int x = 0; x < out.width; ++x) {
      int sum = 0;
      for (int v = 0; v < factor; ++v)
        for (int u = 0; u < factor; ++u) sum += image.At(factor * x + u, factor * y + v);
      out.At(x, y) = static_cast<uint8_t>((sum + area / 2) / area);
    }
  return out;
}

FloatImage DownscaleDisparity(const FloatImage& disparity, int factor) {
  factor = std::clamp(factor, 1, 16);
  FloatImage out(disparity.width / factor, disparity.height / factor);
  for (int y = 0; y < out.height; ++y)
    for (int x = 0; x < out.width; ++x) {
      double sum = 0;
      float lo = 1e30f, hi = -1e30f;
      bool known = true;
      for (int v = 0; v < factor && known; ++v)
        for (int u = 0; u < factor; ++u) {
          const float d = disparity.At(factor * x + u, factor * y + v);
          if (!(d > 0) || !std::isfinite(d)) {
            known = false;
            break;
          }
          sum += d;
          lo = std::min(lo, d);
          hi = std::max(hi, d);
        }
      if (known && hi - lo <= static_cast<float>(factor))
        out.At(x, y) = static_cast<float>(sum / (factor * factor) / factor);
    }
  return out;
}

DisparityComparison CompareDisparities(const FloatImage& disparity, const FloatImage& truth) {
  DisparityComparison c;
  const size_t n = std::min(disparity.values.size(), truth.values.size());
  c.pixels = static_cast<int64_t>(disparity.values.size());
  int64_t bad[3] = {}, bad_matched[3] = {}, inliers = 0;
  double se = 0;
  for (size_t k = 0; k < disparity.values.size(); ++k) c.matched += disparity.values[k] > 0;
  for (size_t k = 0; k < n; ++k) {
    const float t = truth.values[k], d = disparity.values[k];
    if (!(t > 0) || !std::isfinite(t)) continue;
    ++c.truth;
    if (!(d > 0)) {
      for (int64_t& b : bad) ++b;
      continue;
    }
    ++c.truth_matched;
    const double e = std::abs(static_cast<double>(d) - t);
    for (int i = 0; i < 3; ++i)
      if (e > kBadThresholds[i]) {
        ++bad[i];
        ++bad_matched[i];
      }
    if (e <= 2) {
      se += e * e;
      ++inliers;
    }
  }
  c.density_percent = c.pixels ? 100.0 * static_cast<double>(c.matched) / c.pixels : 0;
  for (int i = 0; i < 3; ++i) {
    c.bad_percent[i] = c.truth ? 100.0 * static_cast<double>(bad[i]) / c.truth : 0;
    c.bad_matched_percent[i] =
        c.truth_matched ? 100.0 * static_cast<double>(bad_matched[i]) / c.truth_matched : 0;
  }
  c.rms_px = inliers ? std::sqrt(se / static_cast<double>(inliers)) : 0;
  return c;
}

Result<FloatImage> MatchStereoOpenCv(const GrayImage& left, const GrayImage& right,
                                     int min_disparity, int max_disparity, OpenCvStereo kind,
                                     int block_size) {
  if (left.empty() || right.empty()) return InvalidArgument("stereo: empty image");
  if (left.width != right.width || left.height != right.height)
    return InvalidArgument("stereo: images differ in size");
  if (block_size < 3 || block_size % 2 == 0)
    return InvalidArgument("block size must be odd and >= 3");
  const int range = ((max_disparity - min_disparity + 1 + 15) / 16) * 16;
  const cv::Mat l(left.height, left.width, CV_8UC1, const_cast<uint8_t*>(left.pixels.data()));
  const cv::Mat r(right.height, right.width, CV_8UC1, const_cast<uint8_t*>(right.pixels.data()));
  cv::Mat disparity;
  try {
    if (kind == OpenCvStereo::kBlockMatching) {
      cv::Ptr<cv::StereoBM> bm = cv::StereoBM::create(range, block_size);
      bm->setMinDisparity(min_disparity);
      bm->compute(l, r, disparity);
    } else {
      cv::Ptr<cv::StereoSGBM> sgbm = cv::StereoSGBM::create(
          min_disparity, range, block_size, 8 * block_size * block_size,
          32 * block_size * block_size, 1, 63, 10, 100, 2, cv::StereoSGBM::MODE_SGBM);
      sgbm->compute(l, r, disparity);
    }
  } catch (const cv::Exception& e) {
    return Internal(std::string("opencv stereo: ") + e.what());
  }
  FloatImage out(left.width, left.height);
  for (int y = 0; y < left.height; ++y)
    for (int x = 0; x < left.width; ++x) {
      const int16_t v = disparity.at<int16_t>(y, x);
      if (v >= min_disparity * 16) out.At(x, y) = v / 16.0f;
    }
  return out;
}

}  // namespace facecast
