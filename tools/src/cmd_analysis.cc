// Thesis §5.2-5.3 on the command line: `facecast eval filter|alignment` (Table 5.2, fig. 5.20,
// lip-feature RMS against the procedural head's exact mouth motion, side by side with OpenCV's
// Farneback and DIS optical flow), `facecast bench filter|alignment` (frames per second) and
// the archive-to-archive commands `facecast register|filter|align IN.mkv -o OUT.mkv`.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <memory>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Dense>
#include <opencv2/core.hpp>
#include <opencv2/video/tracking.hpp>

#include "args.h"
#include "commands.h"
#include "encoder_flags.h"
#include "facecast/capture/analysis/alignment.h"
#include "facecast/capture/analysis/filtering.h"
#include "facecast/capture/analysis/flow.h"
#include "facecast/capture/analysis/registration.h"
#include "facecast/capture/procedural_head.h"
#include "facecast/codec/archive.h"
#include "facecast/codec/options.h"
#include "pipeline.h"

namespace facecast::tools {
namespace {

// ---------------------------------------------------------------------------------------------
// Shared helpers

/// Spatially correlated, temporally independent measurement noise: white Gaussian noise
/// blurred with a Gaussian of `correlation_px`, rescaled to `rms_mm` over the measured pixels
/// (stereo noise is correlated over the NCC window, independent between frames).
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

// ---------------------------------------------------------------------------------------------
// eval filter: Table 5.2 and fig. 5.20

struct FitError {
  double rms_mm = 0, max_mm = 0;
};

/// Least-squares sphere fit (algebraic, |x|^2 + a.x + b = 0) to the measured points and the
/// RMS / max of the radial residuals: the thesis's "RMS error of the fit".
FitError SphereFit(const DisplacementMap& d, const Ellipsoid& e,
                   const std::vector<Eigen::Vector3d>& rays) {
  std::vector<Eigen::Vector3d> points;
  for (size_t k = 0; k < d.distance_mm.size(); ++k)
    if (d.mask[k]) points.push_back(e.centre + d.distance_mm[k] * rays[k]);
  FitError out;
  if (points.size() < 4) return out;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : points) mean += p;
  mean /= static_cast<double>(points.size());
  Eigen::Matrix4d ata = Eigen::Matrix4d::Zero();
  Eigen::Vector4d atb = Eigen::Vector4d::Zero();
  for (const auto& p0 : points) {
    const Eigen::Vector3d p = p0 - mean;
    const Eigen::Vector4d row(p.x(), p.y(), p.z(), 1.0);
    ata += row * row.transpose();
    atb += row * (-p.squaredNorm());
  }
  const Eigen::Vector4d x = ata.ldlt().solve(atb);
  const Eigen::Vector3d centre = -0.5 * x.head<3>();
  const double radius = std::sqrt(std::max(centre.squaredNorm() - x(3), 0.0));
  double sum = 0;
  for (const auto& p0 : points) {
    const double r = std::abs((p0 - mean - centre).norm() - radius);
    sum += r * r;
    out.max_mm = std::max(out.max_mm, r);
  }
  out.rms_mm = std::sqrt(sum / points.size());
  return out;
}

struct TableRow {
  int spatial, temporal;
  double thesis_rms, thesis_max;
};
constexpr TableRow kTable52[] = {
    {0, 0, 1.036, 5.238},  {2, 0, 0.972, 5.043},  {4, 0, 0.614, 4.087},  {6, 0, 0.603, 3.625},
    {8, 0, 0.738, 2.923},  {10, 0, 0.947, 2.438}, {0, 2, 0.834, 5.123},  {0, 4, 0.584, 4.774},
    {0, 6, 0.323, 4.429},  {0, 8, 0.318, 4.198},  {0, 10, 0.316, 3.463}, {0, 12, 0.317, 3.192},
    {0, 14, 0.318, 3.243}, {0, 16, 0.317, 3.238}, {4, 8, 0.315, 3.731},  {4, 10, 0.312, 2.967},
    {4, 12, 0.314, 2.872}};

int EvalFilter(int argc, char** argv) {
  Args args("eval filter", "[--json] [options]",
            "Adaptive spatio-temporal filtering as thesis §5.2.1.\n"
            "Table 5.2: a sphere (radius 70 mm, its centre 30 mm off the ellipsoid centre so the\n"
            "displacements vary) moving through the capture volume; the registered maps (the\n"
            "ellipsoid carried with the ball by its known motion) get spatially correlated,\n"
            "temporally independent noise; each fixed n x m x g filter (sigma_s = sigma_t = 5)\n"
            "is scored by the RMS / max residual of a sphere fitted to every filtered frame.\n"
            "Fig. 5.20: the talking procedural head with the same noise, fixed g = 10 against\n"
            "adaptive gmax = 10 (m, n = 4): error in the mouth (where the exact surface moves)\n"
            "and on the rigid part.",
            {{"json", "", "print JSON instead of tables", ""},
             {"size", "N", "map width and height (px)", "128"},
             {"frames", "N", "frames per sequence", "30"},
             {"noise", "MM", "RMS measurement noise (mm)", "1.036"},
             {"correlation", "PX", "noise correlation length (Gaussian sigma, px)", "1.5"},
             {"seed", "N", "random seed", "1"}});
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  Result<int> size = args.GetInt("size", 32, 512);
  Result<int> frames = args.GetInt("frames", 2, 400);
  Result<double> noise = args.GetDouble("noise", 0, 20);
  Result<double> corr = args.GetDouble("correlation", 0.1, 10);
  Result<int> seed = args.GetInt("seed", 0, 1 << 30);
  for (const Status& s :
       {size.status(), frames.status(), noise.status(), corr.status(), seed.status()})
    if (!s.ok()) return Fail("eval filter", s);
  const bool json = args.Has("json");
  std::mt19937 rng(static_cast<uint32_t>(*seed));

  // --- Table 5.2: the noisy moving sphere ---
  MapGeometry g;
  g.width = g.height = *size;
  const Ellipsoid ellipsoid = Ellipsoid::AxisAligned(Eigen::Vector3d::Zero(), 100.0, g.alpha);
  const std::vector<Eigen::Vector3d> rays = Rays(ellipsoid, g);
  const Eigen::Vector3d ball(0, 0, 30);
  const double radius = 70;
  DisplacementMap truth(g.width, g.height);
  for (int j = 0; j < g.height; ++j)
    for (int i = 0; i < g.width; ++i) {
      if (std::abs(g.Theta(i)) > 1.0 || std::abs(g.Phi(j)) > 1.0) continue;  // the visible cap
      const Eigen::Vector3d& r = rays[truth.Index(i, j)];
      const double b = r.dot(ball);
      truth.distance_mm[truth.Index(i, j)] =
          b + std::sqrt(b * b - ball.squaredNorm() + radius * radius);
      truth.mask[truth.Index(i, j)] = 1;
    }
  std::vector<DisplacementMap> noisy(*frames, truth);
  for (auto& m : noisy) AddNoise(&m, *noise, *corr, &rng);
  struct Measured {
    TableRow row;
    FitError fit;
  };
  std::vector<Measured> table;
  for (const TableRow& row : kTable52) {
    SpatioTemporalFilterOptions o;
    o.adaptive = false;
    o.spatial_size = row.spatial;
    o.temporal_size = row.temporal;
    Result<std::vector<DisplacementMap>> filtered = FilterSequence(noisy, o);
    if (!filtered.ok()) return Fail("eval filter", filtered.status());
    FitError total;
    double sum = 0;
    for (const auto& m : *filtered) {
      const FitError e = SphereFit(m, ellipsoid, rays);
      sum += e.rms_mm * e.rms_mm;
      total.max_mm = std::max(total.max_mm, e.max_mm);
    }
    total.rms_mm = std::sqrt(sum / filtered->size());
    table.push_back({row, total});
  }

  // --- fig. 5.20: the talking head, fixed against adaptive g ---
  ProceduralHeadOptions head_options;
  head_options.map = g;
  ProceduralHead head(head_options);
  std::vector<DisplacementMap> head_truth, head_noisy;
  for (int t = 0; t < *frames; ++t) {
    head_truth.push_back(head.GroundTruth(static_cast<uint32_t>(t)));
    head_noisy.push_back(head_truth.back());
    AddNoise(&head_noisy.back(), *noise, *corr, &rng);
  }
  // The mouth: where the exact surface itself moves by more than 0.5 mm RMS over time.
  const size_t n = head_truth[0].distance_mm.size();
  std::vector<uint8_t> mouth(n, 0);
  for (size_t k = 0; k < n; ++k) {
    double s = 0, s2 = 0;
    int c = 0;
    for (const auto& m : head_truth)
      if (m.mask[k]) {
        s += m.distance_mm[k];
        s2 += m.distance_mm[k] * m.distance_mm[k];
        ++c;
      }
    if (c == *frames && std::sqrt(std::max(s2 / c - (s / c) * (s / c), 0.0)) > 0.5) mouth[k] = 1;
  }
  SpatioTemporalFilterOptions fixed;
  fixed.adaptive = false;
  SpatioTemporalFilterOptions adaptive;
  std::vector<int> sizes;
  Result<std::vector<DisplacementMap>> head_fixed = FilterSequence(head_noisy, fixed);
  Result<std::vector<DisplacementMap>> head_adaptive =
      FilterSequence(head_noisy, adaptive, nullptr, &sizes);
  if (!head_fixed.ok()) return Fail("eval filter", head_fixed.status());
  if (!head_adaptive.ok()) return Fail("eval filter", head_adaptive.status());
  struct RegionError {
    double mouth = 0, rigid = 0;
  };
  auto region_error = [&](const std::vector<DisplacementMap>& maps) {
    double sm = 0, sr = 0;
    size_t cm = 0, cr = 0;
    for (size_t t = 0; t < maps.size(); ++t)
      for (size_t k = 0; k < n; ++k) {
        if (!maps[t].mask[k] || !head_truth[t].mask[k]) continue;
        const double e = maps[t].distance_mm[k] - head_truth[t].distance_mm[k];
        (mouth[k] ? sm : sr) += e * e;
        ++(mouth[k] ? cm : cr);
      }
    return RegionError{std::sqrt(sm / std::max<size_t>(cm, 1)),
                       std::sqrt(sr / std::max<size_t>(cr, 1))};
  };
  const RegionError e_none = region_error(head_noisy), e_fixed = region_error(*head_fixed),
                    e_adaptive = region_error(*head_adaptive);
  double g_mouth = 0, g_rigid = 0;
  size_t c_mouth = 0, c_rigid = 0;
  for (size_t k = 0; k < n; ++k) {
    if (!head_truth[0].mask[k]) continue;
    (mouth[k] ? g_mouth : g_rigid) += sizes[k];
    ++(mouth[k] ? c_mouth : c_rigid);
  }
  g_mouth /= std::max<size_t>(c_mouth, 1);
  g_rigid /= std::max<size_t>(c_rigid, 1);

  if (json) {
    std::vector<std::string> rows;
    for (const Measured& m : table)
      rows.push_back(JsonObject()
                         .Add("spatial", m.row.spatial)
                         .Add("temporal", m.row.temporal)
                         .Add("thesis_rms_mm", m.row.thesis_rms)
                         .Add("thesis_max_mm", m.row.thesis_max)
                         .Add("rms_mm", m.fit.rms_mm)
                         .Add("max_mm", m.fit.max_mm)
                         .str());
    auto region = [](const RegionError& e) {
      return JsonObject().Add("mouth_rms_mm", e.mouth).Add("rigid_rms_mm", e.rigid).str();
    };
    std::cout << JsonObject()
                     .Add("map_size", *size)
                     .Add("frames", *frames)
                     .Add("noise_mm", *noise)
                     .AddRaw("table_5_2", JsonArray(rows))
                     .AddRaw("head_unfiltered", region(e_none))
                     .AddRaw("head_fixed_g10", region(e_fixed))
                     .AddRaw("head_adaptive_gmax10", region(e_adaptive))
                     .Add("adaptive_mean_g_mouth", g_mouth)
                     .Add("adaptive_mean_g_rigid", g_rigid)
                     .Add("mouth_pixels", static_cast<int64_t>(c_mouth))
                     .str()
              << "\n";
    return 0;
  }
  std::printf(
      "Table 5.2: RMS error of a sphere fitted to the filtered surface, sigma_s = sigma_t = 5\n"
      "(%dx%d maps, %d frames, noise %.3f mm RMS, correlation %.1f px)\n\n",
      *size, *size, *frames, *noise, *corr);
  std::printf("%6s %6s | %12s %12s | %12s %12s\n", "m,n", "g", "thesis RMS", "thesis max", "RMS mm",
              "max mm");
  for (const Measured& m : table)
    std::printf("%6d %6d | %12.3f %12.3f | %12.3f %12.3f\n", m.row.spatial, m.row.temporal,
                m.row.thesis_rms, m.row.thesis_max, m.fit.rms_mm, m.fit.max_mm);
  std::printf(
      "\nFig. 5.20: talking procedural head, error against the exact surface (mm RMS)\n"
      "(mouth = %zu pixels whose exact surface moves > 0.5 mm RMS; thesis: the adaptive\n"
      "filter's error in the mouth area is smaller)\n\n",
      c_mouth);
  std::printf("%-28s %12s %12s\n", "", "mouth", "rigid part");
  std::printf("%-28s %12.3f %12.3f\n", "no filtering", e_none.mouth, e_none.rigid);
  std::printf("%-28s %12.3f %12.3f\n", "fixed g = 10, m,n = 4", e_fixed.mouth, e_fixed.rigid);
  std::printf("%-28s %12.3f %12.3f\n", "adaptive gmax = 10, m,n = 4", e_adaptive.mouth,
              e_adaptive.rigid);
  std::printf("adaptive g: mean %.2f frames in the mouth, %.2f on the rigid part\n", g_mouth,
              g_rigid);
  return 0;
}

// ---------------------------------------------------------------------------------------------
// eval alignment: lip features of the procedural head

// The procedural head's mouth model (capture/src/procedural_head.cc): below the lip seam at
// latitude -0.435 rad the jaw drops the face by 0.13 rad * opening * exp(-(lon / 0.55)^2) of
// latitude (fully between -0.9 and the seam). A feature at closed-mouth coordinates
// (lon, lat0) is therefore seen at lat0 - drop in a frame with that opening. The evaluation
// checks this against the head itself: the colour there must equal the closed-mouth colour.
constexpr double kLipSeamLat = -0.435, kJawDropRad = 0.13;
struct LipFeature {
  const char* name;
  double lon, lat;  // closed-mouth head-frame coordinates, rad
};
constexpr LipFeature kLipFeatures[] = {{"upper lip", 0.0, -0.375},
                                       {"lower lip", 0.0, -0.52},
                                       {"lower lip left", 0.12, -0.51},
                                       {"lower lip right", -0.12, -0.51}};

Eigen::Vector3d FeatureDirection(const LipFeature& f, double opening) {
  double lat = f.lat;
  if (lat < kLipSeamLat) lat -= kJawDropRad * opening * std::exp(-std::pow(f.lon / 0.55, 2));
  return {std::cos(lat) * std::sin(f.lon), std::sin(lat), std::cos(lat) * std::cos(f.lon)};
}

/// Texture pixel (continuous) of a head-frame direction.
Eigen::Vector2d TexturePixel(const Eigen::Vector3d& d, const MapGeometry& texture_grid) {
  const Ellipsoid head_frame =
      Ellipsoid::AxisAligned(Eigen::Vector3d::Zero(), 100.0, texture_grid.alpha);
  double theta = 0, phi = 0;
  (void)head_frame.Angles(d * 100.0, &theta, &phi);
  return {texture_grid.Column(theta), texture_grid.Row(phi)};
}

/// The exact F(t,0) of the procedural head on the texture grid (dense ground truth): a pixel
/// of frame t seen below the lip seam moved down with the jaw (the head's Locate), so its
/// frame-0 position is its closed-mouth coordinates'. Pixels in the open mouth (no frame-0
/// counterpart), unmeasured ones and those outside `region` (fractions of the texture size,
/// as AlignmentOptions) are marked invalid.
struct DenseTruth {
  FlowField flow;
  std::vector<uint8_t> valid;
};
DenseTruth TrueFlowToFirst(double opening, const MapGeometry& texture_grid,
                           const AlignmentOptions& region) {
  const int w = texture_grid.width, h = texture_grid.height;
  DenseTruth truth{FlowField(w, h), std::vector<uint8_t>(static_cast<size_t>(w) * h, 0)};
  const Ellipsoid head_frame =
      Ellipsoid::AxisAligned(Eigen::Vector3d::Zero(), 100.0, texture_grid.alpha);
  const int x0 = static_cast<int>(std::floor(region.region_left * w));
  const int x1 = static_cast<int>(std::ceil(region.region_right * w));
  const int y0 = static_cast<int>(std::floor(region.region_top * h));
  const int y1 = static_cast<int>(std::ceil(region.region_bottom * h));
  for (int y = std::max(y0, 0); y < std::min(y1, h); ++y)
    for (int x = std::max(x0, 0); x < std::min(x1, w); ++x) {
      const Eigen::Vector3d d = head_frame.Ray(texture_grid.Theta(x), texture_grid.Phi(y));
      const double lon = std::atan2(d.x(), d.z()), lat = std::asin(std::clamp(d.y(), -1.0, 1.0));
      if (lat <= -1.15 || std::abs(lon) >= 1.40) continue;  // not measured (neck, behind the ears)
      double lat0 = lat;
      if (opening > 0 && lat < kLipSeamLat) {
        const double t = std::clamp((lat + 1.3) / 0.4, 0.0, 1.0);  // SmoothStep(-1.3, -0.9, lat)
        const double shift =
            kJawDropRad * opening * std::exp(-std::pow(lon / 0.55, 2)) * t * t * (3 - 2 * t);
        if (lat >= kLipSeamLat - shift) continue;  // inside the open mouth
        lat0 = lat + shift;
      }
      const Eigen::Vector3d d0(std::cos(lat0) * std::sin(lon), std::sin(lat0),
                               std::cos(lat0) * std::cos(lon));
      const Eigen::Vector2d x_0 = TexturePixel(d0, texture_grid);
      const size_t k = truth.flow.Index(x, y);
      truth.flow.dx[k] = static_cast<float>(x_0.x() - x);
      truth.flow.dy[k] = static_cast<float>(x_0.y() - y);
      truth.valid[k] = 1;
    }
  return truth;
}

cv::Mat GreyMat(const TextureMap& t) {
  cv::Mat m(t.height, t.width, CV_8UC1);
  for (int y = 0; y < t.height; ++y)
    for (int x = 0; x < t.width; ++x) {
      const uint8_t* p = t.At(x, y);
      m.at<uint8_t>(y, x) = static_cast<uint8_t>((77 * p[0] + 150 * p[1] + 29 * p[2] + 128) >> 8);
    }
  return m;
}
FlowField FromCv(const cv::Mat& flow) {
  FlowField f(flow.cols, flow.rows);
  for (int y = 0; y < flow.rows; ++y)
    for (int x = 0; x < flow.cols; ++x) {
      const cv::Point2f v = flow.at<cv::Point2f>(y, x);
      f.dx[f.Index(x, y)] = v.x;
      f.dy[f.Index(x, y)] = v.y;
    }
  return f;
}

struct MethodResult {
  std::string name;
  double rms_px = 0, max_px = 0, seconds = 0;
  double epe_px = 0, epe_moving_px = 0;  // dense mean end-point error: all valid / moving pixels
  std::vector<double> per_frame_rms;
  std::vector<double> per_feature_rms;
};

int EvalAlignment(int argc, char** argv) {
  Args args(
      "eval alignment", "[--json] [options]",
      "Non-rigid alignment as thesis §5.3.4 on the talking procedural head: every frame is\n"
      "aligned to frame 0 (closed mouth) and four lip-outline features, whose exact position\n"
      "in every frame follows from the head's jaw model, are carried to frame 0 by the flow\n"
      "F(t,0); the error is their distance from the features' frame-0 position (RMS over\n"
      "features and frames; thesis: 4.267 px before, 0.735 px after, manual ground truth).\n"
      "Side by side on the same grey textures: OpenCV Farneback and DIS optical flow,\n"
      "directly t -> 0 and chained frame to frame like §5.3.3. Dense measure: mean\n"
      "end-point error of F(t,0) against the head's exact flow over the lower-face window\n"
      "(open-mouth pixels left out), over all pixels and over those moving > 1 px.",
      {{"json", "", "print JSON instead of tables", ""},
       {"frames", "N", "frames (25 fps; 3 syllables/s)", "10"},
       {"texture", "N", "texture width and height (px; the thesis's 512)", "512"},
       {"seed", "N", "procedural head seed", "1"},
       {"smoothness", "A", "variational smoothness alpha of the refined rows", "15"},
       {"shape-weight", "B", "variational shape weight of the refined rows", "0"},
       {"thesis-only", "", "only the thesis configuration and the baselines (faster)", ""},
       {"quick", "", "only the thesis, the refined default and the baselines", ""}});
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  Result<int> frames = args.GetInt("frames", 2, 300);
  Result<int> texture = args.GetInt("texture", 64, 1024);
  Result<int> seed = args.GetInt("seed", 0, 1 << 30);
  for (const Status& s : {frames.status(), texture.status(), seed.status()})
    if (!s.ok()) return Fail("eval alignment", s);
  const bool json = args.Has("json");
  VariationalOptions variational;
  Result<double> smoothness = args.GetDouble("smoothness", 1e-3, 1000);
  Result<double> shape_weight = args.GetDouble("shape-weight", 0, 100);
  for (const Status& s : {smoothness.status(), shape_weight.status()})
    if (!s.ok()) return Fail("eval alignment", s);
  variational.smoothness = *smoothness;
  variational.shape_weight = *shape_weight;
  if (Status v = variational.Validate(); !v.ok()) return Fail("eval alignment", v);

  ProceduralHeadOptions head_options;
  head_options.texture_width = head_options.texture_height = *texture;
  head_options.map.width = head_options.map.height = *texture / 2;
  head_options.seed = static_cast<uint32_t>(*seed);
  ProceduralHead head(head_options);
  MapGeometry texture_grid = head_options.map;
  texture_grid.width = texture_grid.height = *texture;
  std::vector<TextureMap> textures;
  std::vector<DisplacementMap> maps;
  std::vector<std::vector<Eigen::Vector2d>> truth;  // [t][feature]
  std::vector<DenseTruth> dense;                    // [t]
  double model_check = 0;  // colour mismatch at the tracked features (grey levels)
  for (int t = 0; t < *frames; ++t) {
    DisplacementMap gt;
    EllipsoidFrame frame = head.Frame(static_cast<uint32_t>(t), &gt);
    textures.push_back(std::move(frame.texture));
    maps.push_back(std::move(gt));
    const double opening = head.MouthOpening(static_cast<uint32_t>(t));
    std::vector<Eigen::Vector2d> features;
    for (const LipFeature& f : kLipFeatures) {
      const Eigen::Vector3d d = FeatureDirection(f, opening);
      features.push_back(TexturePixel(d, texture_grid));
      uint8_t now[3], closed[3];
      head.SurfaceColour(d, opening, now);
      head.SurfaceColour(FeatureDirection(f, 0), 0, closed);
      for (int c = 0; c < 3; ++c)
        model_check = std::max(model_check, std::abs(double(now[c]) - closed[c]));
    }
    truth.push_back(std::move(features));
    dense.push_back(TrueFlowToFirst(opening, texture_grid, AlignmentOptions()));
  }
  auto score = [&](const std::string& name, const std::vector<FlowField>& to_first,
                   double seconds) {
    MethodResult r;
    r.name = name;
    r.seconds = seconds;
    double sum = 0;
    int count = 0;
    for (int t = 1; t < *frames; ++t) {
      double frame_sum = 0;
      for (size_t f = 0; f < truth[t].size(); ++f) {
        const Eigen::Vector2d& x = truth[t][f];
        double u = 0, v = 0;
        if (!to_first.empty()) to_first[t].Sample(x.x(), x.y(), &u, &v);
        const double e = (x + Eigen::Vector2d(u, v) - truth[0][f]).norm();
        sum += e * e;
        frame_sum += e * e;
        r.max_px = std::max(r.max_px, e);
        ++count;
      }
      r.per_frame_rms.push_back(std::sqrt(frame_sum / truth[t].size()));
    }
    r.rms_px = std::sqrt(sum / std::max(count, 1));
    for (size_t f = 0; f < truth[0].size(); ++f) {
      double fs = 0;
      for (int t = 1; t < *frames; ++t) {
        double u = 0, v = 0;
        if (!to_first.empty()) to_first[t].Sample(truth[t][f].x(), truth[t][f].y(), &u, &v);
        fs += (truth[t][f] + Eigen::Vector2d(u, v) - truth[0][f]).squaredNorm();
      }
      r.per_feature_rms.push_back(std::sqrt(fs / (*frames - 1)));
    }
    double epe = 0, epe_moving = 0;
    size_t n = 0, n_moving = 0;
    for (int t = 1; t < *frames; ++t) {
      const DenseTruth& d = dense[t];
      for (size_t k = 0; k < d.valid.size(); ++k) {
        if (!d.valid[k]) continue;
        const double u = to_first.empty() ? 0.0 : to_first[t].dx[k];
        const double v = to_first.empty() ? 0.0 : to_first[t].dy[k];
        const double e = std::hypot(u - d.flow.dx[k], v - d.flow.dy[k]);
        epe += e;
        ++n;
        if (std::hypot(d.flow.dx[k], d.flow.dy[k]) > 1.0) {
          epe_moving += e;
          ++n_moving;
        }
      }
    }
    r.epe_px = epe / std::max<size_t>(n, 1);
    r.epe_moving_px = epe_moving / std::max<size_t>(n_moving, 1);
    return r;
  };
  std::vector<MethodResult> results;
  results.push_back(score("before alignment", {}, 0));

  auto run_proposed = [&](const std::string& name, const SequenceAlignmentOptions& o) -> Status {
    if (!json) std::cerr << "eval alignment: " << name << " ...\n";
    const double start = ThreadCpuSeconds();
    Result<SequenceAlignment> a = AlignSequence(textures, maps, o);
    if (!a.ok()) return a.status();
    results.push_back(score(name, a->to_first, ThreadCpuSeconds() - start));
    return Status::Ok();
  };
  SequenceAlignmentOptions thesis;
  thesis.flow.subpixel = false;
  thesis.flow.median_size = 0;
  thesis.flow.refinement = FlowRefinement::kNone;
  Status s = run_proposed("thesis: block matching (integer, recursive + direct)", thesis);
  if (!s.ok()) return Fail("eval alignment", s);
  if (!args.Has("thesis-only")) {
    SequenceAlignmentOptions refined;
    refined.flow.variational = variational;
    s = run_proposed("block matching + variational (default)", refined);
    if (!s.ok()) return Fail("eval alignment", s);
  }
  if (!args.Has("thesis-only") && !args.Has("quick")) {
    SequenceAlignmentOptions plain;
    plain.flow.refinement = FlowRefinement::kNone;
    s = run_proposed("block matching + sub-pixel + median 5", plain);
    if (!s.ok()) return Fail("eval alignment", s);
    SequenceAlignmentOptions from_thesis = thesis;
    from_thesis.flow.refinement = FlowRefinement::kVariational;
    from_thesis.flow.variational = variational;
    s = run_proposed("thesis block matching + variational", from_thesis);
    if (!s.ok()) return Fail("eval alignment", s);
    SequenceAlignmentOptions zero;
    zero.flow.variational = variational;
    zero.flow.variational.init_from_block_matching = false;
    s = run_proposed("variational from zero flow (no block matching)", zero);
    if (!s.ok()) return Fail("eval alignment", s);
    SequenceAlignmentOptions direct;
    direct.flow.variational = variational;
    direct.recursive = false;
    s = run_proposed("block matching + variational, direct only", direct);
    if (!s.ok()) return Fail("eval alignment", s);
    SequenceAlignmentOptions texture_only;
    texture_only.flow.variational = variational;
    texture_only.flow.use_shape = false;
    s = run_proposed("block matching + variational, texture only", texture_only);
    if (!s.ok()) return Fail("eval alignment", s);
    SequenceAlignmentOptions with_shape;
    with_shape.flow.variational = variational;
    with_shape.flow.variational.shape_weight = 1;
    s = run_proposed("block matching + variational, shape weight 1", with_shape);
    if (!s.ok()) return Fail("eval alignment", s);
  }

  // OpenCV baselines on the grey textures, directly t -> 0 and chained.
  std::vector<cv::Mat> grey;
  for (const auto& t : textures) grey.push_back(GreyMat(t));
  auto farneback = [](const cv::Mat& a, const cv::Mat& b) {
    cv::Mat flow;
    cv::calcOpticalFlowFarneback(a, b, flow, 0.5, 5, 15, 3, 5, 1.2, 0);
    return FromCv(flow);
  };
  cv::Ptr<cv::DISOpticalFlow> dis = cv::DISOpticalFlow::create(cv::DISOpticalFlow::PRESET_MEDIUM);
  auto dis_flow = [&](const cv::Mat& a, const cv::Mat& b) {
    cv::Mat flow;
    dis->calc(a, b, flow);
    return FromCv(flow);
  };
  for (int method = 0; method < 2; ++method) {
    for (int chained = 0; chained < 2; ++chained) {
      const double start = ThreadCpuSeconds();
      std::vector<FlowField> to_first = {FlowField(*texture, *texture)};
      for (int t = 1; t < *frames; ++t) {
        if (chained && t > 1) {
          const FlowField step =
              method == 0 ? farneback(grey[t], grey[t - 1]) : dis_flow(grey[t], grey[t - 1]);
          Result<FlowField> joined = ComposeFlows(step, to_first[t - 1]);
          if (!joined.ok()) return Fail("eval alignment", joined.status());
          to_first.push_back(std::move(*joined));
        } else {
          to_first.push_back(method == 0 ? farneback(grey[t], grey[0])
                                         : dis_flow(grey[t], grey[0]));
        }
      }
      const std::string name =
          std::string(method == 0 ? "OpenCV Farneback" : "OpenCV DIS (medium)") +
          (chained ? ", chained" : ", direct");
      results.push_back(score(name, to_first, ThreadCpuSeconds() - start));
    }
  }

  if (json) {
    std::vector<std::string> rows;
    for (const MethodResult& r : results) {
      std::vector<std::string> per_frame;
      for (double v : r.per_frame_rms) per_frame.push_back(JsonObject().Add("rms_px", v).str());
      rows.push_back(JsonObject()
                         .Add("method", r.name)
                         .Add("rms_px", r.rms_px)
                         .Add("max_px", r.max_px)
                         .Add("cpu_seconds", r.seconds)
                         .Add("dense_epe_px", r.epe_px)
                         .Add("dense_epe_moving_px", r.epe_moving_px)
                         .AddRaw("per_frame", JsonArray(per_frame))
                         .str());
    }
    std::cout << JsonObject()
                     .Add("frames", *frames)
                     .Add("texture", *texture)
                     .Add("thesis_before_px", 4.267)
                     .Add("thesis_after_px", 0.7348)
                     .Add("model_check_grey_levels", model_check)
                     .AddRaw("methods", JsonArray(rows))
                     .str()
              << "\n";
    return 0;
  }
  std::printf(
      "Lip-feature alignment error, %d frames of %dx%d textures (thesis: 4.267 px before,\n"
      "0.735 px after alignment; target <= 0.7 px). Jaw-model check: colour at the tracked\n"
      "features differs from frame 0 by at most %.0f grey levels.\n\n",
      *frames, *texture, *texture, model_check);
  std::printf("%-52s %8s %8s %8s %8s %8s |", "method", "RMS px", "max px", "EPE px", "EPE mov",
              "CPU s");
  for (const LipFeature& f : kLipFeatures) std::printf(" %16s", f.name);
  std::printf("\n");
  for (const MethodResult& r : results) {
    std::printf("%-52s %8.3f %8.3f %8.3f %8.3f %8.2f |", r.name.c_str(), r.rms_px, r.max_px,
                r.epe_px, r.epe_moving_px, r.seconds);
    for (double v : r.per_feature_rms) std::printf(" %16.3f", v);
    std::printf("\n");
  }
  return 0;
}

// ---------------------------------------------------------------------------------------------
// bench filter|alignment

int BenchFilterAlign(int argc, char** argv) {
  const std::string which = argc >= 1 ? argv[0] : "";
  Args args("bench " + which, which + " [--json] [options]",
            "Throughput in frames per CPU-second of this process (one thread).\n"
            "filter: the adaptive 4x4x10 filter over a registered procedural-head sequence.\n"
            "alignment: flow estimation between consecutive procedural-head frames (512^2\n"
            "textures, +-20 px exhaustive search): the default options (block matching refined\n"
            "variationally), block matching alone and the thesis settings.",
            {{"json", "", "print JSON", ""},
             {"frames", "N", "frames", "20"},
             {"size", "N", "map size (filter) / texture size (alignment)", "0"}});
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  Result<int> frames = args.GetInt("frames", 2, 1000);
  Result<int> size = args.GetInt("size", 0, 1024);
  if (!frames.ok()) return Fail("bench", frames.status());
  if (!size.ok()) return Fail("bench", size.status());
  ProceduralHeadOptions o;
  if (which == "filter") {
    o.map.width = o.map.height = *size > 0 ? *size : 256;
    ProceduralHead head(o);
    std::vector<DisplacementMap> maps;
    std::mt19937 rng(1);
    for (int t = 0; t < *frames; ++t) {
      maps.push_back(head.GroundTruth(static_cast<uint32_t>(t)));
      AddNoise(&maps.back(), 1.0, 1.5, &rng);
    }
    const double start = ThreadCpuSeconds();
    Result<std::vector<DisplacementMap>> f = FilterSequence(maps, SpatioTemporalFilterOptions());
    const double seconds = ThreadCpuSeconds() - start;
    if (!f.ok()) return Fail("bench filter", f.status());
    const double fps = *frames / std::max(seconds, 1e-9);
    if (args.Has("json"))
      std::cout
          << JsonObject().Add("map_size", o.map.width).Add("frames", *frames).Add("fps", fps).str()
          << "\n";
    else
      std::printf("adaptive filter 4x4x10, %dx%d maps, %d frames: %.1f frames/s\n", o.map.width,
                  o.map.height, *frames, fps);
    return 0;
  }
  if (which != "alignment") return Fail("bench", InvalidArgument("expected filter or alignment"));
  o.texture_width = o.texture_height = *size > 0 ? *size : 512;
  o.map.width = o.map.height = o.texture_width / 2;
  ProceduralHead head(o);
  std::vector<TextureMap> textures;
  std::vector<DisplacementMap> maps;
  for (int t = 0; t < *frames; ++t) {
    DisplacementMap gt;
    EllipsoidFrame frame = head.Frame(static_cast<uint32_t>(t), &gt);
    textures.push_back(std::move(frame.texture));
    maps.push_back(std::move(gt));
  }
  AlignmentOptions thesis;
  thesis.subpixel = false;
  thesis.median_size = 0;
  thesis.refinement = FlowRefinement::kNone;
  AlignmentOptions plain;
  plain.refinement = FlowRefinement::kNone;
  struct Case {
    const char* name;
    AlignmentOptions options;
  };
  const Case cases[] = {{"default (block matching + variational)", AlignmentOptions()},
                        {"block matching + sub-pixel + median 5", plain},
                        {"thesis (integer block matching)", thesis}};
  std::vector<std::string> rows;
  for (const Case& c : cases) {
    const double start = ThreadCpuSeconds();
    for (int t = 1; t < *frames; ++t) {
      Result<FlowField> f =
          EstimateFlow(textures[t], maps[t], textures[t - 1], maps[t - 1], c.options);
      if (!f.ok()) return Fail("bench alignment", f.status());
    }
    const double fps = (*frames - 1) / std::max(ThreadCpuSeconds() - start, 1e-9);
    if (args.Has("json"))
      rows.push_back(JsonObject().Add("options", c.name).Add("flows_per_second", fps).str());
    else
      std::printf("flow estimation %dx%d, %s: %.2f frames/s\n", o.texture_width, o.texture_height,
                  c.name, fps);
  }
  if (args.Has("json"))
    std::cout << JsonObject().Add("texture", o.texture_width).AddRaw("rows", JsonArray(rows)).str()
              << "\n";
  return 0;
}

}  // namespace

int RunEvalFilter(int argc, char** argv) { return EvalFilter(argc, argv); }
int RunEvalAlignment(int argc, char** argv) { return EvalAlignment(argc, argv); }
int RunBenchFilterAlign(int argc, char** argv) { return BenchFilterAlign(argc, argv); }

namespace {

// ---------------------------------------------------------------------------------------------
// register | filter | align: archive to archive

constexpr int kMaxArchiveFrames = 3000;  // frames held in memory by one command

struct DecodedSequence {
  proto::StreamHeader header;
  StreamParams params;
  std::vector<EllipsoidFrame> frames;
  std::vector<DisplacementMap> maps;  // unpacked displacement, mm
};

Result<DecodedSequence> ReadSequence(const std::string& path) {
  DecodedSequence seq;
  int count = 0;
  Status status = DecodeArchive(
      path,
      [&](const proto::StreamHeader& header, EllipsoidFrame&& frame) -> Status {
        if (seq.frames.empty()) {
          seq.header = header;
          seq.params = StreamParamsFromHeader(header);
        }
        if (seq.frames.size() >= static_cast<size_t>(kMaxArchiveFrames))
          return ResourceExhausted("archive has more than " + std::to_string(kMaxArchiveFrames) +
                                   " frames; split it first");
        seq.maps.push_back(DisplacementQuantiser(seq.params.range_mm).Unpack(frame.displacement));
        seq.frames.push_back(std::move(frame));
        return Status::Ok();
      },
      &count, nullptr);
  if (!status.ok()) return status;
  if (seq.frames.size() < 2)
    return InvalidData("archive holds " + std::to_string(seq.frames.size()) +
                       " frame(s); the analysis needs a sequence of 2+");
  return seq;
}

Status WriteSequence(const DecodedSequence& seq, const Args& args, const std::string& path,
                     EncodeStats* stats) {
  Result<EncoderOptions> options = EncoderOptionsFromArgs(args);
  if (!options.ok()) return options.status();
  const DisplacementQuantiser quantiser(seq.params.range_mm);
  return EncodeToArchive(
      seq.params, *options, static_cast<int>(seq.frames.size()),
      [&](int k) -> Result<EllipsoidFrame> {
        EllipsoidFrame frame = seq.frames[k];
        frame.displacement = quantiser.Pack(seq.maps[k]);
        return frame;
      },
      path, stats);
}

std::vector<FlagSpec> ArchiveFlags(std::vector<FlagSpec> own) {
  own.push_back({"output", "ARCHIVE", "archive to write (also -o)", ""});
  own.push_back({"json", "", "print the figures as JSON", ""});
  AppendEncoderFlags(&own);
  return own;
}

int ParseArchiveCommand(Args* args, int argc, char** argv, const char* name, bool* done) {
  const int code = ParseOrExit(args, argc, argv, done);
  if (*done) return code;
  if (args->positionals().size() != 1 || args->Get("output").empty()) {
    *done = true;
    return Fail(name, InvalidArgument("expected one input archive and -o OUT.mkv"));
  }
  return 0;
}

/// The texture of a frame resampled onto another ellipsoid: each texture pixel's ray of `to`
/// meets the (already remapped) surface `map_to`; the point is looked up in the texture of
/// `from`. Pixels whose ray has no surface keep the texture at the same angles.
TextureMap RemapTexture(const TextureMap& texture, const Ellipsoid& from, const Ellipsoid& to,
                        const DisplacementMap& map_to, const MapGeometry& map_geometry) {
  MapGeometry tg = map_geometry;
  tg.width = texture.width;
  tg.height = texture.height;
  TextureMap out = texture;
  for (int j = 0; j < texture.height; ++j) {
    for (int i = 0; i < texture.width; ++i) {
      // The displacement along this ray, bilinear over the valid map samples.
      const double mx = (i + 0.5) * map_to.width / texture.width - 0.5;
      const double my = (j + 0.5) * map_to.height / texture.height - 0.5;
      const int x0 = std::clamp(static_cast<int>(std::floor(mx)), 0, map_to.width - 1);
      const int y0 = std::clamp(static_cast<int>(std::floor(my)), 0, map_to.height - 1);
      const int x1 = std::min(x0 + 1, map_to.width - 1), y1 = std::min(y0 + 1, map_to.height - 1);
      const double fx = std::clamp(mx - x0, 0.0, 1.0), fy = std::clamp(my - y0, 0.0, 1.0);
      double sum = 0, total = 0;
      const int xs[4] = {x0, x1, x0, x1}, ys[4] = {y0, y0, y1, y1};
      const double ws[4] = {(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy};
      for (int t = 0; t < 4; ++t) {
        const size_t k = map_to.Index(xs[t], ys[t]);
        if (map_to.mask[k]) {
          sum += ws[t] * map_to.distance_mm[k];
          total += ws[t];
        }
      }
      if (total < 0.5) continue;
      const Eigen::Vector3d point = to.centre + (sum / total) * to.Ray(tg.Theta(i), tg.Phi(j));
      double theta = 0, phi = 0;
      if (!from.Angles(point, &theta, &phi)) continue;
      const double sx = std::clamp(tg.Column(theta), 0.0, texture.width - 1.0);
      const double sy = std::clamp(tg.Row(phi), 0.0, texture.height - 1.0);
      const int a0 = std::min(static_cast<int>(sx), texture.width - 1),
                b0 = std::min(static_cast<int>(sy), texture.height - 1);
      const int a1 = std::min(a0 + 1, texture.width - 1), b1 = std::min(b0 + 1, texture.height - 1);
      const double gx = sx - a0, gy = sy - b0;
      uint8_t* o = out.At(i, j);
      for (int c = 0; c < 3; ++c) {
        const double top = texture.At(a0, b0)[c] * (1 - gx) + texture.At(a1, b0)[c] * gx;
        const double bottom = texture.At(a0, b1)[c] * (1 - gx) + texture.At(a1, b1)[c] * gx;
        o[c] =
            static_cast<uint8_t>(std::clamp(std::lround(top * (1 - gy) + bottom * gy), 0L, 255L));
      }
    }
  }
  return out;
}

int64_t ArchiveBytes(const std::string& path) {
  Result<std::unique_ptr<ArchiveReader>> reader = ArchiveReader::Open(path);
  if (!reader.ok()) return -1;
  EncodedFrame frame;
  while ((*reader)->Read(&frame).ok()) {
  }
  return (*reader)->displacement_stats().bytes + (*reader)->texture_stats().bytes;
}

/// RMS over every frame's pixels measured both in the decoded archive and in `reference` of
/// the displacement difference (mm): the coding error of a lossy archive, 0 for lossless.
Result<double> CodingRms(const std::string& path, const std::vector<DisplacementMap>& reference) {
  Result<DecodedSequence> decoded = ReadSequence(path);
  if (!decoded.ok()) return decoded.status();
  if (decoded->maps.size() != reference.size())
    return Internal("the archive holds " + std::to_string(decoded->maps.size()) + " frames, not " +
                    std::to_string(reference.size()));
  double sum = 0;
  size_t n = 0;
  for (size_t t = 0; t < reference.size(); ++t) {
    const DisplacementMap& a = decoded->maps[t];
    const DisplacementMap& b = reference[t];
    if (a.mask.size() != b.mask.size()) return Internal("map size changed in coding");
    for (size_t k = 0; k < a.mask.size(); ++k) {
      if (!a.mask[k] || !b.mask[k]) continue;
      const double d = a.distance_mm[k] - b.distance_mm[k];
      sum += d * d;
      ++n;
    }
  }
  if (n == 0) return InvalidData("no pixel is measured in both");
  return std::sqrt(sum / n);
}

}  // namespace

int RunRegister(int argc, char** argv) {
  Args args("register", "IN.mkv -o OUT.mkv [options]",
            "Rigid registration of an archive's frames (thesis §5.1, Algorithm 3): every frame\n"
            "is registered to frame 0 (frame to frame, then a direct refinement), its map and\n"
            "texture are resampled onto the registered ellipsoid E_t = T_{0,t}^-1(E_0) and the\n"
            "stream carries E_t and the head pose T_{0,t}^-1. Prints the pose per frame and the\n"
            "coded size of the maps before and after (same encoder settings). With --baseline\n"
            "the unregistered frames are also coded with the same settings, and the rates per\n"
            "track and the RMS coding error of both archives are printed side by side.",
            ArchiveFlags({{"baseline", "ARCHIVE",
                           "also code the unregistered frames here with the same settings", ""}}));
  bool done = false;
  const int code = ParseArchiveCommand(&args, argc, argv, "register", &done);
  if (done) return code;
  const std::string in = args.positionals()[0], out = args.Get("output");
  Result<DecodedSequence> seq = ReadSequence(in);
  if (!seq.ok()) return Fail("register", seq.status());
  const std::string baseline = args.Get("baseline");
  std::optional<DecodedSequence> original;
  if (!baseline.empty()) original = *seq;  // the unregistered frames, coded as they are
  std::vector<Ellipsoid> ellipsoids;
  for (const auto& f : seq->frames) ellipsoids.push_back(f.ellipsoid);
  Result<SequenceRegistration> reg = RegisterSequence(seq->maps, ellipsoids, seq->params.map);
  if (!reg.ok()) return Fail("register", reg.status());
  for (size_t t = 1; t < seq->frames.size(); ++t) {
    Result<DisplacementMap> remapped =
        RemapDisplacementMap(seq->maps[t], ellipsoids[t], reg->ellipsoids[t], seq->params.map);
    if (!remapped.ok())
      return Fail("register", remapped.status().WithContext("frame " + std::to_string(t)));
    seq->frames[t].texture = RemapTexture(seq->frames[t].texture, ellipsoids[t], reg->ellipsoids[t],
                                          *remapped, seq->params.map);
    seq->maps[t] = std::move(*remapped);
    seq->frames[t].ellipsoid = reg->ellipsoids[t];
    seq->frames[t].pose = Pose::FromIsometry(reg->to_first[t].inverse());
  }
  EncodeStats stats;
  Status written = WriteSequence(*seq, args, out, &stats);
  if (!written.ok()) return Fail("register", written);
  const int64_t before = ArchiveBytes(in);
  const int64_t after = stats.displacement_bytes + stats.texture_bytes;
  const double seconds = seq->frames.size() / (seq->params.frame_rate_num /
                                               static_cast<double>(seq->params.frame_rate_den));
  auto kbps = [seconds](int64_t bytes) { return bytes * 8 / seconds / 1000; };
  // Bit rate with and without registration at the same encoder settings (issue 6).
  EncodeStats base_stats;
  double base_rms = 0, registered_rms = 0;
  if (original) {
    Status coded = WriteSequence(*original, args, baseline, &base_stats);
    if (!coded.ok()) return Fail("register", coded.WithContext("baseline"));
    Result<double> b = CodingRms(baseline, original->maps);
    Result<double> r = CodingRms(out, seq->maps);
    if (!b.ok()) return Fail("register", b.status().WithContext("baseline"));
    if (!r.ok()) return Fail("register", r.status());
    base_rms = *b;
    registered_rms = *r;
  }
  if (args.Has("json")) {
    std::vector<std::string> poses;
    for (size_t t = 0; t < reg->to_first.size(); ++t) {
      const Pose p = Pose::FromIsometry(reg->to_first[t].inverse());
      poses.push_back(JsonObject()
                          .Add("frame", static_cast<int>(t))
                          .Add("rotation_deg", p.rotation.norm() * 180 / 3.14159265358979323846)
                          .Add("translation_mm", p.translation_mm.norm())
                          .Add("rms_mm", t ? reg->refinements[t].rms_mm : 0.0)
                          .str());
    }
    JsonObject json;
    json.Add("frames", static_cast<int>(seq->frames.size()))
        .Add("input_map_kbps", before * 8 / seconds / 1000)
        .Add("output_map_kbps", after * 8 / seconds / 1000)
        .AddRaw("poses", JsonArray(poses));
    if (original) {
      auto rates = [&](const EncodeStats& st, double rms) {
        return JsonObject()
            .Add("displacement_kbps", kbps(st.displacement_bytes))
            .Add("mask_kbps", kbps(st.mask_bytes))
            .Add("texture_kbps", kbps(st.texture_bytes))
            .Add("coding_rms_mm", rms)
            .str();
      };
      json.AddRaw("unregistered", rates(base_stats, base_rms))
          .AddRaw("registered", rates(stats, registered_rms));
    }
    std::cout << json.str() << "\n";
    return 0;
  }
  for (size_t t = 0; t < reg->to_first.size(); ++t) {
    const Pose p = Pose::FromIsometry(reg->to_first[t].inverse());
    std::printf("frame %3zu: head rotation %7.3f deg, translation %8.3f mm, ICP RMS %.3f mm\n", t,
                p.rotation.norm() * 180 / 3.14159265358979323846, p.translation_mm.norm(),
                t ? reg->refinements[t].rms_mm : 0.0);
  }
  std::printf(
      "register: %zu frames -> %s; displacement+texture %.1f kbit/s before, %.1f kbit/s after\n",
      seq->frames.size(), out.c_str(), before * 8 / seconds / 1000, after * 8 / seconds / 1000);
  if (original) {
    std::printf("%-14s %18s %10s %13s %15s\n", "same settings", "displacement kb/s", "mask kb/s",
                "texture kb/s", "coding RMS mm");
    std::printf("%-14s %18.1f %10.1f %13.1f %15.4f\n", "unregistered",
                kbps(base_stats.displacement_bytes), kbps(base_stats.mask_bytes),
                kbps(base_stats.texture_bytes), base_rms);
    std::printf("%-14s %18.1f %10.1f %13.1f %15.4f\n", "registered", kbps(stats.displacement_bytes),
                kbps(stats.mask_bytes), kbps(stats.texture_bytes), registered_rms);
  }
  return 0;
}

int RunFilter(int argc, char** argv) {
  Args args("filter", "IN.mkv -o OUT.mkv [options]",
            "Adaptive spatio-temporal filtering of a registered archive (thesis §5.2): n x m x g\n"
            "Gaussian smoothing (eq. 5.3-5.4) with g per pixel from the cumulative histogram of\n"
            "the registration error (eq. 5.5). Run `facecast register` first on archives whose\n"
            "ellipsoid does not follow the head. Textures pass through unchanged.",
            ArchiveFlags({{"spatial", "N", "spatial window n = m", "4"},
                          {"temporal", "N", "temporal window g (gmax when adaptive)", "10"},
                          {"fixed", "", "use a fixed g instead of the adaptive one", ""}}));
  bool done = false;
  const int code = ParseArchiveCommand(&args, argc, argv, "filter", &done);
  if (done) return code;
  Result<int> spatial = args.GetInt("spatial", 0, 32);
  Result<int> temporal = args.GetInt("temporal", 0, 64);
  if (!spatial.ok()) return Fail("filter", spatial.status());
  if (!temporal.ok()) return Fail("filter", temporal.status());
  Result<DecodedSequence> seq = ReadSequence(args.positionals()[0]);
  if (!seq.ok()) return Fail("filter", seq.status());
  SpatioTemporalFilterOptions options;
  options.spatial_size = *spatial;
  options.temporal_size = *temporal;
  options.adaptive = !args.Has("fixed");
  const double start = ThreadCpuSeconds();
  Result<std::vector<DisplacementMap>> filtered = FilterSequence(seq->maps, options);
  const double seconds = ThreadCpuSeconds() - start;
  if (!filtered.ok()) return Fail("filter", filtered.status());
  seq->maps = std::move(*filtered);
  EncodeStats stats;
  Status written = WriteSequence(*seq, args, args.Get("output"), &stats);
  if (!written.ok()) return Fail("filter", written);
  const double fps = seq->frames.size() / std::max(seconds, 1e-9);
  if (args.Has("json"))
    std::cout << JsonObject()
                     .Add("frames", static_cast<int>(seq->frames.size()))
                     .Add("filter_fps", fps)
                     .str()
              << "\n";
  else
    std::printf("filter: %zu frames -> %s (%.1f frames/s filtering)\n", seq->frames.size(),
                args.Get("output").c_str(), fps);
  return 0;
}

int RunAlign(int argc, char** argv) {
  Args args("align", "IN.mkv -o OUT.mkv [--flows DIR] [options]",
            "Non-rigid alignment of a registered archive to its first frame (thesis §5.3): flow\n"
            "fields F(t,0) by combined texture/shape block matching refined by a coarse-to-fine\n"
            "variational flow, recursive with a final direct pass; the aligned maps and textures\n"
            "are written to OUT.mkv and, with --flows, every F(t,0) as a Middlebury .flo file\n"
            "(float32 u, v per texture pixel).",
            ArchiveFlags({{"flows", "DIR", "folder for the flow fields (flow_NNNNN.flo)", ""},
                          {"thesis", "",
                           "thesis block matching alone (integer, no median or refinement)", ""}}));
  bool done = false;
  const int code = ParseArchiveCommand(&args, argc, argv, "align", &done);
  if (done) return code;
  Result<DecodedSequence> seq = ReadSequence(args.positionals()[0]);
  if (!seq.ok()) return Fail("align", seq.status());
  std::vector<TextureMap> textures;
  for (const auto& f : seq->frames) textures.push_back(f.texture);
  SequenceAlignmentOptions options;
  if (args.Has("thesis")) {
    options.flow.subpixel = false;
    options.flow.median_size = 0;
    options.flow.refinement = FlowRefinement::kNone;
  }
  Progress progress("align", static_cast<int>(textures.size()));
  const double start = ThreadCpuSeconds();
  Result<SequenceAlignment> aligned = AlignSequence(textures, seq->maps, options);
  const double seconds = ThreadCpuSeconds() - start;
  progress.Finish();
  if (!aligned.ok()) return Fail("align", aligned.status());
  for (size_t t = 0; t < seq->frames.size(); ++t) {
    seq->frames[t].texture = aligned->textures[t];
    seq->maps[t] = aligned->displacements[t];
  }
  const std::string flows = args.Get("flows");
  if (!flows.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(flows, ec);
    if (ec) return Fail("align", IoError("cannot create " + flows));
    for (size_t t = 0; t < aligned->to_first.size(); ++t) {
      const FlowField& f = aligned->to_first[t];
      const std::string path = flows + "/" + FrameFileName("flow", static_cast<int>(t), "flo");
      std::FILE* file = std::fopen(path.c_str(), "wb");
      if (!file) return Fail("align", IoError("cannot write " + path));
      const float magic = 202021.25f;
      const int32_t size[2] = {f.width, f.height};
      bool ok = std::fwrite(&magic, 4, 1, file) == 1 && std::fwrite(size, 4, 2, file) == 2;
      for (size_t k = 0; ok && k < f.dx.size(); ++k) {
        const float uv[2] = {f.dx[k], f.dy[k]};
        ok = std::fwrite(uv, 4, 2, file) == 2;
      }
      if (std::fclose(file) != 0 || !ok) return Fail("align", IoError("cannot write " + path));
    }
  }
  EncodeStats stats;
  Status written = WriteSequence(*seq, args, args.Get("output"), &stats);
  if (!written.ok()) return Fail("align", written);
  const double fps = (seq->frames.size() - 1) / std::max(seconds, 1e-9);
  if (args.Has("json"))
    std::cout << JsonObject()
                     .Add("frames", static_cast<int>(seq->frames.size()))
                     .Add("align_fps", fps)
                     .str()
              << "\n";
  else
    std::printf("align: %zu frames -> %s (%.2f frames/s alignment)\n", seq->frames.size(),
                args.Get("output").c_str(), fps);
  return 0;
}

}  // namespace facecast::tools
