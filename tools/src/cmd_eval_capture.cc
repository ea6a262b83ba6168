// facecast eval capture: the thesis's capture evaluations on the simulated rig (calibration,
// Table 3.4, fig. 4.15), each beside the thesis's figure.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Dense>

#include "args.h"
#include "capture_tools.h"
#include "commands.h"
#include "facecast/capture/procedural_head.h"
#include "facecast/capture/reconstruction/calibration.h"
#include "facecast/capture/reconstruction/reconstruction.h"
#include "facecast/capture/reconstruction/rig.h"
#include "facecast/capture/reconstruction/stereo.h"
#include "facecast/codec/sequence.h"
#include "facecast/model/metrics.h"
#include "pipeline.h"

namespace facecast::tools {
namespace {

struct FitError {
  double rms = 0, max = 0;
  int64_t points = 0;
};

// Where the disparity error of one pair lies (--diagnose of eval capture): against the
// simulator's ground truth (depth of the rectified left camera at pixel centres), the
// sub-pixel histogram (pixel locking), the bias against the true sub-pixel position, and the
// error by distance to the border of the matched region and by surface slant; `truth_mm`
// gives each triangulated point's distance to the true surface (mm).
template <typename TruthMm>
void PrintDisparityDiagnosis(const char* label, const FloatImage& disparity,
                             const RangeImage& range, const FloatImage& gt_depth,
                             const Rectification& rect, const TruthMm& truth_mm) {
  const int W = disparity.width, H = disparity.height;
  const size_t n = static_cast<size_t>(W) * H;
  std::vector<float> truth(n, 0.0f);
  for (size_t k = 0; k < n; ++k)
    if (gt_depth.values[k] > 0)
      truth[k] = static_cast<float>(rect.DisparityAtDepth(gt_depth.values[k]));
  // Chessboard distance (px) of each matched pixel to the nearest unmatched one.
  std::vector<int> border(n, 0);
  std::vector<size_t> queue;
  for (size_t k = 0; k < n; ++k)
    if (disparity.values[k] > 0)
      border[k] = -1;
    else
      queue.push_back(k);
  for (size_t head = 0; head < queue.size(); ++head) {
    const size_t p = queue[head];
    const int x = static_cast<int>(p % W), y = static_cast<int>(p / W);
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx) {
        const int nx = x + dx, ny = y + dy;
        if (nx < 0 || ny < 0 || nx >= W || ny >= H) continue;
        const size_t q = static_cast<size_t>(ny) * W + nx;
        if (border[q] >= 0) continue;
        border[q] = border[p] + 1;
        queue.push_back(q);
      }
  }
  struct Bin {
    int64_t count = 0;
    double e2 = 0, mm2 = 0, e = 0;
  };
  Bin all, bad_bin;
  int64_t bad = 0, background = 0;
  double background_mm2 = 0;
  int frac_count[10] = {};
  Bin by_true_frac[10];
  const int border_edges[] = {1, 2, 3, 4, 6, 10, 20, 1 << 30};
  Bin by_border[8];
  const double slant_edges[] = {0.05, 0.1, 0.15, 0.2, 0.3, 1e30};
  Bin by_slant[6];
  for (int y = 1; y + 1 < H; ++y)
    for (int x = 1; x + 1 < W; ++x) {
      const size_t k = static_cast<size_t>(y) * W + x;
      const float d = disparity.values[k];
      if (d <= 0) continue;
      if (truth[k] <= 0) {
        ++background;
        if (range.valid[k]) {
          const double mm = truth_mm(range.points[k].cast<double>());
          background_mm2 += mm * mm;
        }
        continue;
      }
      const double e = d - truth[k];
      const double mm = range.valid[k] ? truth_mm(range.points[k].cast<double>()) : 0.0;
      auto add = [&](Bin& b) {
        ++b.count;
        b.e += e;
        b.e2 += e * e;
        b.mm2 += mm * mm;
      };
      add(all);
      if (std::abs(e) > 1) {
        ++bad;
        add(bad_bin);
      }
      frac_count[std::min(9, static_cast<int>(10 * (d - std::floor(d))))]++;
      add(by_true_frac[std::min(9, static_cast<int>(10 * (truth[k] - std::floor(truth[k]))))]);
      int b = 0;
      while (border[k] > border_edges[b]) ++b;
      add(by_border[b]);
      double slant = 1e30;
      if (truth[k - 1] > 0 && truth[k + 1] > 0 && truth[k - W] > 0 && truth[k + W] > 0)
        slant =
            std::hypot(0.5 * (truth[k + 1] - truth[k - 1]), 0.5 * (truth[k + W] - truth[k - W]));
      int sb = 0;
      while (slant > slant_edges[sb]) ++sb;
      add(by_slant[sb]);
    }
  const double total_mm2 = std::max(1e-30, all.mm2);
  auto rms = [](double s, int64_t c) { return c ? std::sqrt(s / c) : 0.0; };
  std::printf(
      "  %s: %lld matched on the surface (+%lld on background), disparity error mean %+.3f px, RMS "
      "%.3f px, "
      "|e| > 1 px %.2f %%; point-to-true-surface RMS %.3f mm\n",
      label, static_cast<long long>(all.count), static_cast<long long>(background),
      all.count ? all.e / all.count : 0.0, rms(all.e2, all.count),
      all.count ? 100.0 * bad / all.count : 0.0, rms(all.mm2, all.count));
  std::printf(
      "    matches on the background: distance to the true surface (extended) RMS %.3f mm\n",
      background ? std::sqrt(background_mm2 / background) : 0.0);
  std::printf(
      "    matches off by > 1 px: mm RMS %.3f, share of mm^2 %.1f %%; the others: disparity RMS "
      "%.3f px, mm RMS %.3f\n",
      rms(bad_bin.mm2, bad_bin.count), 100.0 * bad_bin.mm2 / total_mm2,
      rms(all.e2 - bad_bin.e2, all.count - bad_bin.count),
      rms(all.mm2 - bad_bin.mm2, all.count - bad_bin.count));
  std::printf("    sub-pixel part of our disparity, %% per tenth (uniform = 10):");
  for (int c : frac_count) std::printf(" %.1f", all.count ? 100.0 * c / all.count : 0.0);
  std::printf("\n    mean error (px) by true sub-pixel part, tenths:");
  for (const Bin& b : by_true_frac) std::printf(" %+.3f", b.count ? b.e / b.count : 0.0);
  std::printf(
      "\n    by distance to the region border (px): count %% / disparity RMS px / mm RMS / share "
      "of mm^2\n");
  const char* border_names[] = {"1", "2", "3", "4", "5-6", "7-10", "11-20", ">20"};
  for (int b = 0; b < 8; ++b)
    std::printf("      %-6s %5.1f %% %7.3f %7.3f %5.1f %%\n", border_names[b],
                100.0 * by_border[b].count / std::max<int64_t>(1, all.count),
                rms(by_border[b].e2, by_border[b].count), rms(by_border[b].mm2, by_border[b].count),
                100.0 * by_border[b].mm2 / total_mm2);
  std::printf(
      "    by true disparity gradient |grad d| (px/px): count %% / disparity RMS px / mean px / mm "
      "RMS / share\n");
  const char* slant_names[] = {"<0.05", "<0.1", "<0.15", "<0.2", "<0.3", ">=0.3"};
  for (int b = 0; b < 6; ++b)
    std::printf("      %-6s %5.1f %% %7.3f %+7.3f %7.3f %5.1f %%\n", slant_names[b],
                100.0 * by_slant[b].count / std::max<int64_t>(1, all.count),
                rms(by_slant[b].e2, by_slant[b].count),
                by_slant[b].count ? by_slant[b].e / by_slant[b].count : 0.0,
                rms(by_slant[b].mm2, by_slant[b].count), 100.0 * by_slant[b].mm2 / total_mm2);
}

// Points of the middle unit's stereo pair of `mesh` under `rig_options` (one pair, as Table 3.4);
// with `diagnose`, also prints where the disparity error lies (`truth_mm`: distance of a
// point to the true surface).
Result<std::vector<Eigen::Vector3f>> SinglePairPoints(
    const RigOptions& rig_options, const ReconstructionOptions& rec, const TriangleMesh& mesh,
    const char* diagnose = nullptr, double (*truth_mm)(const Eigen::Vector3d&) = nullptr) {
  Result<Scene> s = MakeScene(rig_options, rec);
  if (!s.ok()) return s.status();
  const int u = static_cast<int>(s->rig->units().size()) / 2;
  Result<RigFrame> images = s->rig->Render(mesh, u);
  if (!images.ok()) return images.status();
  const Rectification& rect = s->reconstructor->rectifications()[u];
  StereoOptions so = rec.stereo;
  so.min_disparity = std::max(1, static_cast<int>(std::floor(rect.DisparityAtDepth(rec.far_mm))));
  so.max_disparity = static_cast<int>(std::ceil(rect.DisparityAtDepth(rec.near_mm)));
  Result<StereoResult> match = MatchStereo(rect.RectifyLeft(images->units[u].left),
                                           rect.RectifyRight(images->units[u].right), so);
  if (!match.ok()) return match.status();
  Result<RangeImage> range = TriangulateDisparity(match->disparity, match->score, rect);
  if (!range.ok()) return range.status();
  if (diagnose != nullptr && truth_mm != nullptr) {
    Result<FloatImage> gt = s->rig->RenderDepth(mesh, rect.rectified_left);
    if (!gt.ok()) return gt.status();
    PrintDisparityDiagnosis(diagnose, match->disparity, *range, *gt, rect, truth_mm);
  }
  std::vector<Eigen::Vector3f> pts;
  for (size_t k = 0; k < range->points.size(); ++k)
    if (range->valid[k]) pts.push_back(range->points[k]);
  return pts;
}

}  // namespace

int RunEvalCapture(int argc, char** argv) {
  std::vector<FlagSpec> flags = {
      {"scale", "S", "rig image scale (1 = 768x576, the thesis's cameras)", "1"},
      {"views", "N", "simulated chessboard views for the calibration", "12"},
      {"guided", "R", "stereo dense search +-R px around the coarse pass (0 = full range, thesis)",
       "6"},
      {"patterns", "LIST",
       "Table 3.3 patterns: all, or a comma list of lines,spaghetti,d1l2,d1l10,d2l10,d5l10,d5l2",
       "all"},
      {"supersample", "N", "IR rays per pixel side in the simulator (pixel integration)", "2"},
      {"subpixel", "N", "sub-pixel parabola over 3 or 5 samples", "3"},
      {"skip-map", "", "skip the fig. 4.15 part", ""},
      {"diagnose", "",
       "Table 3.4: also print where the disparity error lies (against the simulator's ground "
       "truth)",
       ""},
      {"skip-calibration", "", "skip the calibration part", ""},
      {"json", "", "print JSON", ""},
  };
  AppendRefinementFlags(&flags);
  Args args(
      "eval capture", "[--json] [options]",
      "The thesis's capture evaluations on the simulated rig, each beside the thesis's figure:\n"
      "  calibration reprojection RMS on simulated charts (§3.3.2; thesis < 0.5 px),\n"
      "  Table 3.4: RMS / MAX of least-squares plane and sphere fits to one stereo pair's\n"
      "    points for every projected pattern of Table 3.3,\n"
      "  Fig. 4.15: the procedural head captured by the three units and represented by the\n"
      "    ellipsoidal map at 100^2, 200^2, 300^2, against its exact ground truth over the face\n"
      "    (|theta|, |phi| <= 1 rad), with the fraction of non-injective rays (thesis 0.24 %).",
      flags);
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  Result<double> scale = args.GetDouble("scale", 0.1, 2);
  Result<int> views = args.GetInt("views", 3, 100);
  Result<int> guided = args.GetInt("guided", 0, 1000);
  Result<int> supersample = args.GetInt("supersample", 1, 8);
  Result<int> subpixel = args.GetInt("subpixel", 0, 5);
  for (const Status& s :
       {scale.status(), views.status(), guided.status(), supersample.status(), subpixel.status()})
    if (!s.ok()) return Fail("eval capture", s);
  const double start = NowSeconds();
  RigOptions rig_options;
  rig_options.scale = *scale;
  rig_options.supersample = *supersample;
  ReconstructionOptions rec_options;
  rec_options.stereo.guided_radius = *guided;
  rec_options.stereo.subpixel_samples = *subpixel;
  rec_options.stereo.threads = 2;
  if (Status s = RefinementFromArgs(args, &rec_options.stereo); !s.ok())
    return Fail("eval capture", s);
  JsonObject json;
  json.Add("scale", *scale).Add("guided_radius", static_cast<int64_t>(*guided));

  // --- Calibration on simulated charts (middle unit). ---
  if (!args.Has("skip-calibration")) {
    Result<std::unique_ptr<RigSimulator>> rig = RigSimulator::Create(rig_options);
    if (!rig.ok()) return Fail("eval capture", rig.status());
    const RigUnit& unit = (*rig)->units()[(*rig)->units().size() / 2];
    ChessboardOptions board;
    std::vector<GrayImage> left, right;
    for (const Eigen::Isometry3d& pose :
         CalibrationBoardPoses(unit, *views, board.cols, board.rows, board.square_mm, 25.0, 11)) {
      left.push_back(
          (*rig)->RenderChessboard(unit.left, board.cols, board.rows, board.square_mm, pose));
      right.push_back(
          (*rig)->RenderChessboard(unit.right, board.cols, board.rows, board.square_mm, pose));
    }
    Result<StereoCalibration> c = CalibrateStereoPair(left, right, board);
    if (!c.ok()) return Fail("eval capture", c.status());
    const double focal_error = 100.0 * std::abs(c->left.K(0, 0) / unit.left.K(0, 0) - 1);
    const double baseline = c->right.t.norm();
    std::printf(
        "Calibration, %d simulated 9x6 chart views (Zhang / OpenCV), ours | thesis | target\n",
        *views);
    std::printf(
        "  left RMS %.3f px, right RMS %.3f px, stereo RMS %.3f px | < 0.5 px | <= 0.3 px\n",
        c->left_rms, c->right_rms, c->stereo_rms);
    std::printf("  baseline %.2f mm (true %.1f), focal error %.2f %%\n", baseline,
                rig_options.baseline_mm, focal_error);
    json.AddRaw("calibration", JsonObject()
                                   .Add("views", static_cast<int64_t>(*views))
                                   .Add("left_rms_px", c->left_rms)
                                   .Add("right_rms_px", c->right_rms)
                                   .Add("stereo_rms_px", c->stereo_rms)
                                   .Add("thesis_rms_px", 0.5)
                                   .Add("baseline_mm", baseline)
                                   .Add("focal_error_percent", focal_error)
                                   .str());
  }

  // --- Table 3.4: plane and sphere per projected pattern of Table 3.3 (one stereo pair). ---
  struct Pattern {
    const char* key;
    const char* name;
    SlidePattern kind;
    int dot, levels;
    double plane_rms, sphere_rms, plane_max, sphere_max;  // thesis Table 3.4
  };
  const Pattern patterns[] = {
      {"lines", "lines", SlidePattern::kLines, 1, 2, 1.4185, 1.1183, 4.0238, 4.2962},
      {"spaghetti", "spaghetti", SlidePattern::kSpaghetti, 1, 2, 0.9428, 0.9049, 3.2286, 3.5359},
      {"d1l2", "dot 1, 2 levels", SlidePattern::kRandomDots, 1, 2, 0.8940, 0.6321, 2.8534, 2.8275},
      {"d1l10", "dot 1, 10 levels", SlidePattern::kRandomDots, 1, 10, 0.5329, 0.6398, 2.3006,
       2.5343},
      {"d2l10", "dot 2, 10 levels", SlidePattern::kRandomDots, 2, 10, 0.5657, 0.7763, 2.8625,
       2.7243},
      {"d5l10", "dot 5, 10 levels", SlidePattern::kRandomDots, 5, 10, 0.5932, 0.8723, 2.8227,
       2.8722},
      {"d5l2", "dot 5, 2 levels", SlidePattern::kRandomDots, 5, 2, 0.6622, 0.7271, 3.0176, 2.9312}};
  const std::string wanted = "," + args.Get("patterns") + ",";
  std::printf(
      "\nTable 3.4: RMS / MAX of least-squares fits (mm), one stereo pair (middle unit); ours | "
      "thesis\n");
  std::printf(
      "  plane 300x300 mm at the head centre (700 mm), sphere r = 100 mm; target RMS <= 0.3 mm\n");
  std::printf("%-18s %18s %18s %18s %18s %9s\n", "pattern", "plane RMS", "sphere RMS", "plane MAX",
              "sphere MAX", "points");
  std::vector<std::string> table;
  const TriangleMesh plane = MakePlane(Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitZ(), 300, 60);
  const TriangleMesh sphere = MakeSphere(Eigen::Vector3d::Zero(), 100, 300);
  for (const Pattern& p : patterns) {
    if (wanted != ",all," && wanted.find("," + std::string(p.key) + ",") == std::string::npos)
      continue;
    RigOptions o = rig_options;
    o.slide.pattern = p.kind;
    o.slide.dot_size = p.dot;
    o.slide.grey_levels = p.levels;
    FitError fits[2];
    for (int shape = 0; shape < 2; ++shape) {
      const bool diagnose = args.Has("diagnose");
      Result<std::vector<Eigen::Vector3f>> pts = SinglePairPoints(
          o, rec_options, shape == 0 ? plane : sphere,
          diagnose ? (shape == 0 ? "plane" : "sphere") : nullptr,
          shape == 0 ? +[](const Eigen::Vector3d& q) { return q.z(); }
                     : +[](const Eigen::Vector3d& q) { return q.norm() - 100.0; });
      if (!pts.ok()) return Fail("eval capture", pts.status());
      // The plane and sphere fits of facecast/model/metrics.h; under 10 points count as none.
      if (pts->size() < 10) continue;
      std::vector<Eigen::Vector3d> points;
      points.reserve(pts->size());
      for (const Eigen::Vector3f& q : *pts) points.push_back(q.cast<double>());
      if (shape == 0) {
        const PlaneFit f = FitPlane(points);
        fits[shape] = {f.rms_mm, f.max_mm, f.points};
      } else {
        const SphereFit f = FitSphere(points);
        fits[shape] = {f.rms_mm, f.max_mm, f.points};
      }
    }
    std::printf("%-18s %7.3f | %-8.4f %7.3f | %-8.4f %7.3f | %-8.4f %7.3f | %-8.4f %4lld/%lld\n",
                p.name, fits[0].rms, p.plane_rms, fits[1].rms, p.sphere_rms, fits[0].max,
                p.plane_max, fits[1].max, p.sphere_max,
                static_cast<long long>(fits[0].points / 1000),
                static_cast<long long>(fits[1].points / 1000));
    table.push_back(JsonObject()
                        .Add("pattern", p.name)
                        .Add("plane_rms_mm", fits[0].rms)
                        .Add("sphere_rms_mm", fits[1].rms)
                        .Add("plane_max_mm", fits[0].max)
                        .Add("sphere_max_mm", fits[1].max)
                        .Add("plane_points", fits[0].points)
                        .Add("sphere_points", fits[1].points)
                        .Add("thesis_plane_rms_mm", p.plane_rms)
                        .Add("thesis_sphere_rms_mm", p.sphere_rms)
                        .Add("thesis_plane_max_mm", p.plane_max)
                        .Add("thesis_sphere_max_mm", p.sphere_max)
                        .str());
  }
  std::printf("(points: thousands, plane/sphere)\n");
  json.AddRaw("table_3_4", JsonArray(table));

  // --- Fig. 4.15: ellipsoidal representation of the captured head at 100^2, 200^2, 300^2. ---
  std::printf(
      "\nFig. 4.15: procedural head, frame 0, three units; error over the face (|theta|, |phi| <= "
      "1 rad)\n");
  std::printf("%-8s %12s %10s %10s %12s %12s %12s\n", "map", "captured RMS", "thesis", "coverage%",
              "map-only RMS", "non-inj. %", "vs stereo");
  const double thesis[3] = {2.14, 1.63, 1.35};
  std::vector<std::string> fig;
  const int map_sizes = args.Has("skip-map") ? 0 : 3;
  ProceduralHead head0{ProceduralHeadOptions()};
  const TriangleMesh head_mesh = MakeHeadMesh(head0, 0, 400);
  Result<Scene> scene = MakeScene(rig_options, rec_options);
  if (!scene.ok()) return Fail("eval capture", scene.status());
  Result<RigFrame> images =
      map_sizes ? scene->rig->Render(head_mesh) : Result<RigFrame>(RigFrame());
  if (!images.ok()) return Fail("eval capture", images.status());
  for (int size_index = 0; size_index < map_sizes; ++size_index) {
    const int size = 100 * (size_index + 1);
    ReconstructionOptions o = rec_options;
    o.map.width = o.map.height = size;
    o.texture.width = o.texture.height = size;
    std::vector<StereoCalibration> pairs;
    std::vector<CameraModel> colour;
    for (const RigUnit& unit : scene->rig->units()) {
      pairs.push_back(CalibrationFromRig(unit));
      colour.push_back(unit.colour);
    }
    Result<std::unique_ptr<Reconstructor>> rec_or = Reconstructor::Create(pairs, colour, o);
    if (!rec_or.ok()) return Fail("eval capture", rec_or.status());
    ProceduralHeadOptions ho;
    ho.map = o.map;
    ProceduralHead h(ho);
    const Ellipsoid e = h.FrameEllipsoid(0);
    Result<Reconstruction> rec = (*rec_or)->Reconstruct(*images, &e, 0, 0);
    if (!rec.ok()) return Fail("eval capture", rec.status());
    const DisplacementMap truth = h.GroundTruth(0);
    const ViewMap mapped_truth = MapMeshToEllipsoid(head_mesh, e, o.map);  // representation alone
    double s_cap = 0, s_map = 0;
    int64_t n_cap = 0, n_map = 0, n_face = 0, n_multi = 0;
    for (int j = 0; j < size; ++j)
      for (int i = 0; i < size; ++i) {
        if (std::abs(o.map.Theta(i)) > 1.0 || std::abs(o.map.Phi(j)) > 1.0) continue;
        const size_t k = truth.Index(i, j);
        if (!truth.mask[k]) continue;
        ++n_face;
        if (rec->fused.mask[k]) {
          const double d = rec->fused.distance_mm[k] - truth.distance_mm[k];
          s_cap += d * d;
          ++n_cap;
        }
        if (mapped_truth.map.mask[k]) {
          const double d = mapped_truth.map.distance_mm[k] - truth.distance_mm[k];
          s_map += d * d;
          ++n_map;
          n_multi += mapped_truth.multiple[k];
        }
      }
    // The thesis's measure: the map's surface against the raw stereo points of one pair
    // (middle unit), each point compared with the map surface along its own ray.
    double s_raw = 0;
    int64_t n_raw = 0;
    const TriangleMesh& raw = rec->meshes[rec->meshes.size() / 2];
    for (const Eigen::Vector3f& v : raw.vertices) {
      double theta, phi;
      if (!e.Angles(v.cast<double>(), &theta, &phi) || std::abs(theta) > 1.0 || std::abs(phi) > 1.0)
        continue;
      const double col = o.map.Column(theta), row = o.map.Row(phi);
      const int i0 = static_cast<int>(std::floor(col)), j0 = static_cast<int>(std::floor(row));
      if (i0 < 0 || j0 < 0 || i0 + 1 >= size || j0 + 1 >= size) continue;
      const double fx = col - i0, fy = row - j0;
      double d = 0;
      bool ok = true;
      for (int dj = 0; dj < 2 && ok; ++dj)
        for (int di = 0; di < 2 && ok; ++di) {
          const size_t k = rec->fused.Index(i0 + di, j0 + dj);
          ok = rec->fused.mask[k];
          d += (di ? fx : 1 - fx) * (dj ? fy : 1 - fy) * rec->fused.distance_mm[k];
        }
      if (!ok) continue;
      const double err = (e.centre + d * e.Ray(theta, phi) - v.cast<double>()).norm();
      s_raw += err * err;
      ++n_raw;
    }
    const double cap_rms = n_cap ? std::sqrt(s_cap / n_cap) : 0,
                 map_rms = n_map ? std::sqrt(s_map / n_map) : 0;
    const double raw_rms = n_raw ? std::sqrt(s_raw / n_raw) : 0;
    const double coverage = n_face ? 100.0 * n_cap / n_face : 0,
                 multi = n_map ? 100.0 * n_multi / n_map : 0;
    std::printf("%3dx%-4d %9.3f mm %7.2f mm %10.1f %9.3f mm %12.3f %9.3f mm\n", size, size, cap_rms,
                thesis[size_index], coverage, map_rms, multi, raw_rms);
    fig.push_back(JsonObject()
                      .Add("map", static_cast<int64_t>(size))
                      .Add("capture_rms_mm", cap_rms)
                      .Add("thesis_rms_mm", thesis[size_index])
                      .Add("coverage_percent", coverage)
                      .Add("map_only_rms_mm", map_rms)
                      .Add("non_injective_percent", multi)
                      .Add("vs_stereo_points_rms_mm", raw_rms)
                      .str());
  }
  std::printf(
      "(target <= 0.5 mm at 200^2; thesis: 0.24 %% non-injective rays around the mouth; \"vs "
      "stereo\" is the\n"
      " thesis's own measure, the map surface against the raw points of one stereo pair)\n");
  json.AddRaw("fig_4_15", JsonArray(fig));
  std::printf("eval capture: %.1f s\n", NowSeconds() - start);
  json.Add("seconds", NowSeconds() - start);
  if (args.Has("json")) std::cout << json.str() << "\n";
  return 0;
}

}  // namespace facecast::tools
