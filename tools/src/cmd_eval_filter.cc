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
#include "facecast/capture/analysis/denoise.h"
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
             {"texture-noise", "GREY", "texture noise (grey levels RMS, per channel)", "8"},
             {"seed", "N", "random seed", "1"}});
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  Result<int> size = args.GetInt("size", 32, 512);
  Result<int> frames = args.GetInt("frames", 2, 400);
  Result<double> noise = args.GetDouble("noise", 0, 20);
  Result<double> corr = args.GetDouble("correlation", 0.1, 10);
  Result<int> seed = args.GetInt("seed", 0, 1 << 30);
  Result<double> texture_noise = args.GetDouble("texture-noise", 0, 64);
  for (const Status& s : {size.status(), frames.status(), noise.status(), corr.status(),
                          seed.status(), texture_noise.status()})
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
    FitError fit, motion;  // the thesis's fixed filter; the motion-adaptive one, same n, m, g
  };
  std::vector<Measured> table;
  for (const TableRow& row : kTable52) {
    SpatioTemporalFilterOptions o;
    o.adaptive = false;
    o.spatial_size = row.spatial;
    o.temporal_size = row.temporal;
    SpatioTemporalFilterOptions motion = DenoiseOptions::MotionAdaptiveShape();
    motion.spatial_size = row.spatial;
    motion.temporal_size = row.temporal;
    FitError scores[2];
    for (int which = 0; which < 2; ++which) {
      Result<std::vector<DisplacementMap>> filtered =
          FilterSequence(noisy, which == 0 ? o : motion);
      if (!filtered.ok()) return Fail("eval filter", filtered.status());
      double sum = 0;
      for (const auto& m : *filtered) {
        const FitError e = MeasuredSphereFit(m, ellipsoid, rays);
        sum += e.rms_mm * e.rms_mm;
        scores[which].max_mm = std::max(scores[which].max_mm, e.max_mm);
      }
      scores[which].rms_mm = std::sqrt(sum / filtered->size());
    }
    table.push_back({row, scores[0], scores[1]});
  }

  // --- fig. 5.20: the talking head, fixed against adaptive g ---
  ProceduralHeadOptions head_options;
  head_options.map = g;
  ProceduralHead head(head_options);
  std::vector<DisplacementMap> head_truth, head_noisy;
  std::vector<TextureMap> texture_truth, texture_noisy;
  // The texture noise has its own generator: the map figures stay those of earlier versions.
  std::mt19937 texture_rng(static_cast<uint32_t>(*seed) + 1);
  std::normal_distribution<double> grey_noise(0.0, *texture_noise);
  for (int t = 0; t < *frames; ++t) {
    DisplacementMap exact;
    EllipsoidFrame frame = head.Frame(static_cast<uint32_t>(t), &exact);
    head_truth.push_back(std::move(exact));
    head_noisy.push_back(head_truth.back());
    AddNoise(&head_noisy.back(), *noise, *corr, &rng);
    texture_truth.push_back(frame.texture);
    TextureMap noisy_texture = frame.texture;
    for (uint8_t& v : noisy_texture.pixels)
      v = static_cast<uint8_t>(std::clamp(std::lround(v + grey_noise(texture_rng)), 0L, 255L));
    texture_noisy.push_back(std::move(noisy_texture));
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
  // Beyond the thesis: the motion-adaptive filter offline, and the streaming Denoiser (causal
  // and with 5 frames of look-ahead) on maps and textures together.
  Result<std::vector<DisplacementMap>> head_motion =
      FilterSequence(head_noisy, DenoiseOptions::MotionAdaptiveShape());
  if (!head_motion.ok()) return Fail("eval filter", head_motion.status());
  struct Streamed {
    std::vector<DisplacementMap> maps;
    std::vector<TextureMap> textures;
  };
  auto stream = [&](int lookahead) -> Result<Streamed> {
    DenoiseOptions o;
    o.lookahead_frames = lookahead;
    Denoiser denoiser(o);
    FACECAST_RETURN_IF_ERROR(denoiser.Init());
    Streamed out;
    auto keep = [&](std::vector<DenoiseFrame>& ready) {
      for (DenoiseFrame& f : ready) {
        out.maps.push_back(std::move(f.map));
        out.textures.push_back(std::move(f.texture));
      }
    };
    for (size_t t = 0; t < head_noisy.size(); ++t) {
      Result<std::vector<DenoiseFrame>> ready =
          denoiser.Push(DenoiseFrame{head_noisy[t], texture_noisy[t]});
      if (!ready.ok()) return ready.status();
      keep(*ready);
    }
    Result<std::vector<DenoiseFrame>> rest = denoiser.Flush();
    if (!rest.ok()) return rest.status();
    keep(*rest);
    return out;
  };
  Result<Streamed> causal = stream(0), delayed = stream(5);
  if (!causal.ok()) return Fail("eval filter", causal.status());
  if (!delayed.ok()) return Fail("eval filter", delayed.status());
  Result<std::vector<TextureMap>> texture_offline =
      FilterTextureSequence(texture_noisy, TextureFilterOptions{});
  if (!texture_offline.ok()) return Fail("eval filter", texture_offline.status());
  const std::vector<uint8_t> texture_mouth =
      ProceduralHead::MouthRegion(g, texture_truth[0].width, texture_truth[0].height);
  struct TextureScore {
    double all_db = 0, mouth_db = 0;
  };
  auto texture_score = [&](const std::vector<TextureMap>& textures) {
    ImageError all, in_mouth;
    for (size_t t = 0; t < textures.size(); ++t) {
      all.Add(textures[t], texture_truth[t]);
      in_mouth.Add(textures[t], texture_truth[t], texture_mouth);
    }
    return TextureScore{all.psnr_db(), in_mouth.psnr_db()};
  };
  const TextureScore t_none = texture_score(texture_noisy),
                     t_offline = texture_score(*texture_offline),
                     t_causal = texture_score(causal->textures),
                     t_delayed = texture_score(delayed->textures);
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
                    e_adaptive = region_error(*head_adaptive),
                    e_motion = region_error(*head_motion), e_causal = region_error(causal->maps),
                    e_delayed = region_error(delayed->maps);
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
                         .Add("motion_adaptive_rms_mm", m.motion.rms_mm)
                         .Add("motion_adaptive_max_mm", m.motion.max_mm)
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
                     .AddRaw("head_motion_adaptive", region(e_motion))
                     .AddRaw("head_denoiser_causal", region(e_causal))
                     .AddRaw("head_denoiser_lookahead5", region(e_delayed))
                     .AddRaw("texture_psnr_db", JsonObject()
                                                    .Add("unfiltered", t_none.all_db)
                                                    .Add("unfiltered_mouth", t_none.mouth_db)
                                                    .Add("offline", t_offline.all_db)
                                                    .Add("offline_mouth", t_offline.mouth_db)
                                                    .Add("causal", t_causal.all_db)
                                                    .Add("causal_mouth", t_causal.mouth_db)
                                                    .Add("lookahead5", t_delayed.all_db)
                                                    .Add("lookahead5_mouth", t_delayed.mouth_db)
                                                    .str())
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
  std::printf("%6s %6s | %12s %12s | %12s %12s | %12s %12s\n", "m,n", "g", "thesis RMS",
              "thesis max", "RMS mm", "max mm", "motion RMS", "motion max");
  for (const Measured& m : table)
    std::printf("%6d %6d | %12.3f %12.3f | %12.3f %12.3f | %12.3f %12.3f\n", m.row.spatial,
                m.row.temporal, m.row.thesis_rms, m.row.thesis_max, m.fit.rms_mm, m.fit.max_mm,
                m.motion.rms_mm, m.motion.max_mm);
  std::printf(
      "(RMS/max: the thesis's filter as written; motion: the motion-adaptive filter with the\n"
      "same n, m, g, window kept whole at the sequence ends)\n");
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
  std::printf("%-28s %12.3f %12.3f\n", "motion-adaptive g = 10 (ours)", e_motion.mouth,
              e_motion.rigid);
  std::printf("%-28s %12.3f %12.3f\n", "Denoiser causal (latency 0)", e_causal.mouth,
              e_causal.rigid);
  std::printf("%-28s %12.3f %12.3f\n", "Denoiser look-ahead 5", e_delayed.mouth, e_delayed.rigid);
  std::printf("adaptive g: mean %.2f frames in the mouth, %.2f on the rigid part\n", g_mouth,
              g_rigid);
  std::printf(
      "\nTemporal texture filter (no thesis figure): PSNR against the clean texture (dB), noise\n"
      "%.1f grey levels RMS per channel; mouth = ProceduralHead::MouthRegion\n\n",
      *texture_noise);
  std::printf("%-28s %12s %12s\n", "", "whole map", "mouth");
  std::printf("%-28s %12.2f %12.2f\n", "no filtering", t_none.all_db, t_none.mouth_db);
  std::printf("%-28s %12.2f %12.2f\n", "offline g = 10", t_offline.all_db, t_offline.mouth_db);
  std::printf("%-28s %12.2f %12.2f\n", "Denoiser causal", t_causal.all_db, t_causal.mouth_db);
  std::printf("%-28s %12.2f %12.2f\n", "Denoiser look-ahead 5", t_delayed.all_db,
              t_delayed.mouth_db);
  return 0;
}

}  // namespace

int RunEvalFilter(int argc, char** argv) { return EvalFilter(argc, argv); }

}  // namespace facecast::tools
