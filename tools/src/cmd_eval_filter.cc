// facecast eval filter: adaptive spatio-temporal filtering as thesis §5.2.1 (Table 5.2,
// fig. 5.20), each beside the thesis's figure.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Dense>

#include "analysis_tools.h"
#include "args.h"
#include "commands.h"
#include "facecast/capture/analysis/filtering.h"
#include "facecast/capture/procedural_head.h"
#include "facecast/model/metrics.h"
#include "pipeline.h"

namespace facecast::tools {
namespace {

struct FitError {
  double rms_mm = 0, max_mm = 0;
};

/// The sphere fit (facecast/model/metrics.h) of the measured points and the RMS / max of its
/// radial residuals: the thesis's "RMS error of the fit".
FitError MeasuredSphereFit(const DisplacementMap& d, const Ellipsoid& e,
                           const std::vector<Eigen::Vector3d>& rays) {
  std::vector<Eigen::Vector3d> points;
  for (size_t k = 0; k < d.distance_mm.size(); ++k)
    if (d.mask[k]) points.push_back(e.centre + d.distance_mm[k] * rays[k]);
  const facecast::SphereFit fit = FitSphere(points);
  return {fit.rms_mm, fit.max_mm};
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
      const FitError e = MeasuredSphereFit(m, ellipsoid, rays);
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

}  // namespace

int RunEvalFilter(int argc, char** argv) { return EvalFilter(argc, argv); }

}  // namespace facecast::tools
