// facecast eval alignment: thesis §5.3, lip-feature RMS against the procedural head's exact
// mouth motion, side by side with OpenCV's Farneback and DIS optical flow.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <string>
#include <vector>

#include <Eigen/Dense>
#include <opencv2/core.hpp>
#include <opencv2/video/tracking.hpp>

#include "args.h"
#include "commands.h"
#include "facecast/capture/analysis/alignment.h"
#include "facecast/capture/analysis/flow.h"
#include "facecast/capture/procedural_head.h"
#include "pipeline.h"

namespace facecast::tools {
namespace {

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

}  // namespace

int RunEvalAlignment(int argc, char** argv) { return EvalAlignment(argc, argv); }

}  // namespace facecast::tools
