// Reconstruction commands (thesis ch. 3-4): facecast capture, calibrate, stereo and the
// rig/stereo benchmarks with the thesis's evaluations (Table 3.4, fig. 4.15) beside ours.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <fstream>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Dense>

#include "args.h"
#include "commands.h"
#include "facecast/capture/calibration.h"
#include "facecast/capture/online_registration.h"
#include "facecast/capture/procedural_head.h"
#include "facecast/capture/reconstruction.h"
#include "facecast/capture/rig.h"
#include "facecast/capture/stereo.h"
#include "facecast/codec/encoder.h"
#include "facecast/codec/sequence.h"
#include "pipeline.h"

namespace facecast::tools {
namespace {

constexpr double kPi = 3.14159265358979323846;

// CPU seconds of the whole process (all threads): benchmark figures on a shared machine.
double CpuSeconds() {
  timespec t;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return t.tv_sec + 1e-9 * t.tv_nsec;
}

Result<GrayImage> ReadGray(const std::string& path) {
  Result<ImageRgb8> rgb = ReadPng(path);
  if (!rgb.ok()) return rgb.status();
  if (rgb->empty() || rgb->width < 1 || rgb->height < 1) return InvalidData(path + ": empty image");
  GrayImage gray(rgb->width, rgb->height);
  for (size_t k = 0; k < gray.pixels.size(); ++k)
    gray.pixels[k] = static_cast<uint8_t>((rgb->pixels[3 * k] * 77 + rgb->pixels[3 * k + 1] * 150 +
                                           rgb->pixels[3 * k + 2] * 29 + 128) >>
                                          8);
  return gray;
}

Status WriteGray(const std::string& path, const GrayImage& gray) {
  ImageRgb8 rgb(gray.width, gray.height);
  for (size_t k = 0; k < gray.pixels.size(); ++k)
    rgb.pixels[3 * k] = rgb.pixels[3 * k + 1] = rgb.pixels[3 * k + 2] = gray.pixels[k];
  return WritePng(path, rgb);
}

Result<std::vector<std::string>> ReadList(const std::string& path) {
  std::ifstream file(path);
  if (!file) return IoError("cannot open list " + path);
  std::vector<std::string> lines;
  std::string line;
  while (std::getline(file, line)) {
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
    if (!line.empty() && line[0] != '#') lines.push_back(line);
  }
  if (lines.empty()) return InvalidData(path + ": no image paths");
  return lines;
}

// Scene meshes by name: head (procedural, frame k), plane, sphere, or a PLY path.
Result<TriangleMesh> SceneMesh(const std::string& source, const ProceduralHead& head,
                               uint32_t frame) {
  if (source == "head") return MakeHeadMesh(head, frame, 400);
  if (source == "plane")
    return MakePlane(Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitZ(), 300, 60);
  if (source == "sphere") return MakeSphere(Eigen::Vector3d::Zero(), 100, 300);
  Result<TriangleMesh> mesh = LoadPly(source);
  if (!mesh.ok()) return mesh.status();
  CentreMesh(&*mesh, Eigen::Vector3d(0, 0, 0));
  if (mesh->colours.empty()) PaintSkin(&*mesh);
  // Rigid motion of a shared face: a slow yaw/pitch sway, at most 5 deg.
  const double t = frame / 25.0;
  const Eigen::Matrix3d r =
      (Eigen::AngleAxisd(0.08 * std::sin(2 * kPi * 0.4 * t), Eigen::Vector3d::UnitY()) *
       Eigen::AngleAxisd(0.04 * std::sin(2 * kPi * 0.3 * t), Eigen::Vector3d::UnitX()))
          .toRotationMatrix();
  mesh->Transform(r, Eigen::Vector3d(0, 0, 0));
  return mesh;
}

struct FitError {
  double rms = 0, max = 0;
  int64_t points = 0;
};

// Least-squares plane (orthogonal distances) through points.
FitError FitPlane(const std::vector<Eigen::Vector3f>& pts) {
  FitError e;
  if (pts.size() < 10) return e;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : pts) mean += p.cast<double>();
  mean /= static_cast<double>(pts.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& p : pts)
    cov += (p.cast<double>() - mean) * (p.cast<double>() - mean).transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver(cov);
  const Eigen::Vector3d n = solver.eigenvectors().col(0);
  double s = 0;
  for (const auto& p : pts) {
    const double d = std::abs(n.dot(p.cast<double>() - mean));
    s += d * d;
    e.max = std::max(e.max, d);
  }
  e.points = static_cast<int64_t>(pts.size());
  e.rms = std::sqrt(s / pts.size());
  return e;
}

// Least-squares sphere (eq. 3.17, algebraic fit) with geometric residuals.
FitError FitSphere(const std::vector<Eigen::Vector3f>& pts) {
  FitError e;
  if (pts.size() < 10) return e;
  Eigen::MatrixXd a(pts.size(), 4);
  Eigen::VectorXd b(pts.size());
  for (size_t k = 0; k < pts.size(); ++k) {
    const Eigen::Vector3d p = pts[k].cast<double>();
    a.row(k) << 2 * p.x(), 2 * p.y(), 2 * p.z(), 1;
    b(k) = p.squaredNorm();
  }
  const Eigen::Vector4d x = a.colPivHouseholderQr().solve(b);
  const Eigen::Vector3d c = x.head<3>();
  const double r = std::sqrt(x(3) + c.squaredNorm());
  double s = 0;
  for (const auto& p : pts) {
    const double d = std::abs((p.cast<double>() - c).norm() - r);
    s += d * d;
    e.max = std::max(e.max, d);
  }
  e.points = static_cast<int64_t>(pts.size());
  e.rms = std::sqrt(s / pts.size());
  return e;
}

// --refine, --refine-window, --outlier and --plane-radius into `o` (the sub-pixel refinement and
// outlier filter beyond the thesis).
Status RefinementFromArgs(const Args& args, StereoOptions* o) {
  if (args.Has("refine")) {
    const std::string r = args.Get("refine");
    if (r == "none")
      o->refinement = StereoOptions::Refinement::kNone;
    else if (r == "disparity")
      o->refinement = StereoOptions::Refinement::kDisparity;
    else if (r == "slanted")
      o->refinement = StereoOptions::Refinement::kSlanted;
    else
      return InvalidArgument("--refine must be none, disparity or slanted");
  }
  // Each numeric flag, when given, replaces the option's default.
  auto set_int = [&](const char* flag, int lo, int hi, int* field) -> Status {
    if (!args.Has(flag)) return Status::Ok();
    Result<int> v = args.GetInt(flag, lo, hi);
    if (!v.ok()) return v.status();
    *field = *v;
    return Status::Ok();
  };
  auto set_double = [&](const char* flag, double lo, double hi, double* field) -> Status {
    if (!args.Has(flag)) return Status::Ok();
    Result<double> v = args.GetDouble(flag, lo, hi);
    if (!v.ok()) return v.status();
    *field = *v;
    return Status::Ok();
  };
  FACECAST_RETURN_IF_ERROR(set_int("refine-window", 1, 15, &o->refine_window));
  FACECAST_RETURN_IF_ERROR(set_double("refine-gradient", 0, 10, &o->refine_min_gradient));
  FACECAST_RETURN_IF_ERROR(set_int("refine-iterations", 1, 50, &o->refine_iterations));
  FACECAST_RETURN_IF_ERROR(set_int("plane-radius", 1, 15, &o->plane_radius));
  FACECAST_RETURN_IF_ERROR(set_double("outlier", 0, 100, &o->outlier_max_residual));
  FACECAST_RETURN_IF_ERROR(set_double("outlier-support", 0, 1, &o->outlier_min_support));
  return o->Validate();
}

void AppendRefinementFlags(std::vector<FlagSpec>* flags) {
  flags->push_back({"refine", "MODE",
                    "sub-pixel refinement after the parabola: none (thesis), disparity, slanted",
                    "none"});
  flags->push_back({"refine-window", "W", "refinement window half-size, px", "4"});
  flags->push_back({"refine-gradient", "G",
                    "refine only where the local disparity gradient is >= G px/px", "0.15"});
  flags->push_back({"refine-iterations", "N", "Gauss-Newton steps of the refinement at most", "4"});
  flags->push_back(
      {"plane-radius", "R", "neighbourhood half-size of the local disparity plane fit, px", "3"});
  flags->push_back({"outlier", "PX",
                    "drop disparities farther than PX from their neighbours' plane (0 = off)",
                    "0.5"});
  flags->push_back({"outlier-support", "F",
                    "drop pixels with less than this fraction of matched neighbours", "0.7"});
}

StereoOptions StereoFromArgs(const Args& args, Status* status) {
  StereoOptions o;
  if (Status s = RefinementFromArgs(args, &o); !s.ok()) *status = s;
  auto get_int = [&](const char* name, int lo, int hi, int* out) {
    if (!args.Has(name)) return;
    Result<int> v = args.GetInt(name, lo, hi);
    if (!v.ok())
      *status = v.status();
    else
      *out = *v;
  };
  get_int("min-disp", 0, 4000, &o.min_disparity);
  get_int("max-disp", 0, 4000, &o.max_disparity);
  get_int("guided", 0, 1000, &o.guided_radius);
  get_int("subpixel", 0, 5, &o.subpixel_samples);
  get_int("threads", 1, 64, &o.threads);
  if (args.Has("window")) {
    o.adaptive_window = false;
    get_int("window", 1, 15, &o.fixed_window);
  }
  if (args.Has("no-consistency")) o.neighbourhood_consistency = false;
  return o;
}

void AppendStereoFlags(std::vector<FlagSpec>* flags) {
  flags->push_back({"guided", "R",
                    "dense search only +-R px around the coarse disparities (0 = full range)",
                    "0"});
  flags->push_back({"subpixel", "N", "sub-pixel parabola over 3 or 5 samples, 0 = off", "3"});
  flags->push_back(
      {"window", "W", "fixed window half-size instead of the adaptive window (Table 3.1)", ""});
  flags->push_back(
      {"no-consistency", "", "plain best match above t2 (no neighbourhood consistency)", ""});
  flags->push_back({"threads", "N", "worker threads", "2"});
  AppendRefinementFlags(flags);
}

struct Scene {
  std::unique_ptr<RigSimulator> rig;
  std::unique_ptr<Reconstructor> reconstructor;
};

Result<Scene> MakeScene(const RigOptions& rig_options, const ReconstructionOptions& rec_options) {
  Scene scene;
  Result<std::unique_ptr<RigSimulator>> rig = RigSimulator::Create(rig_options);
  if (!rig.ok()) return rig.status();
  scene.rig = std::move(rig.value());
  std::vector<StereoCalibration> pairs;
  std::vector<CameraModel> colour;
  for (const RigUnit& unit : scene.rig->units()) {
    pairs.push_back(CalibrationFromRig(unit));
    colour.push_back(unit.colour);
  }
  Result<std::unique_ptr<Reconstructor>> rec = Reconstructor::Create(pairs, colour, rec_options);
  if (!rec.ok()) return rec.status();
  scene.reconstructor = std::move(rec.value());
  return scene;
}

// Bad-pixel rate (|error| > 1 px), RMS of the inliers and coverage against ground truth.
struct DisparityScore {
  double coverage = 0, bad = 0, rms = 0;
};
DisparityScore ScoreDisparity(const FloatImage& d, const FloatImage& gt_depth,
                              const Rectification& rect) {
  int64_t truth = 0, matched = 0, bad = 0;
  double s = 0;
  for (size_t k = 0; k < d.values.size(); ++k) {
    if (gt_depth.values[k] <= 0) continue;
    ++truth;
    if (d.values[k] <= 0) continue;
    ++matched;
    const double e = d.values[k] - rect.DisparityAtDepth(gt_depth.values[k]);
    if (std::abs(e) > 1)
      ++bad;
    else
      s += e * e;
  }
  DisparityScore score;
  score.coverage = truth ? 100.0 * matched / truth : 0;
  score.bad = matched ? 100.0 * bad / matched : 0;
  score.rms = matched > bad ? std::sqrt(s / (matched - bad)) : 0;
  return score;
}

}  // namespace

int RunStereo(int argc, char** argv) {
  std::vector<FlagSpec> flags = {
      {"min-disp", "A", "smallest disparity searched, px", "1"},
      {"max-disp", "B", "largest disparity searched, px", "64"},
      {"output", "OUT.pfm", "float disparities u_left - u_right, 0 = unknown (also -o)", ""},
      {"score", "FILE.pfm", "also write the NCC score of each match", ""},
  };
  AppendStereoFlags(&flags);
  Args args("stereo", "LEFT.png RIGHT.png --min-disp A --max-disp B -o OUT.pfm [options]",
            "Matches a rectified stereo pair (rows are epipolar lines) with the NCC algorithm of\n"
            "thesis §3.3.4-3.3.7: adaptive window (w = 2..6 from the coarse disparity gradient),\n"
            "mutual, ordering and neighbourhood-consistency constraints, sub-pixel parabola,\n"
            "silhouette filter and largest connected component.",
            flags);
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  if (args.positionals().size() != 2)
    return Fail("stereo", InvalidArgument("expected LEFT and RIGHT image paths"));
  if (args.Get("output").empty()) return Fail("stereo", InvalidArgument("-o OUT.pfm is required"));
  Status status;
  StereoOptions options = StereoFromArgs(args, &status);
  if (!status.ok()) return Fail("stereo", status);
  if (!args.Has("threads")) options.threads = 2;
  Result<GrayImage> left = ReadGray(args.positionals()[0]);
  if (!left.ok()) return Fail("stereo", left.status());
  Result<GrayImage> right = ReadGray(args.positionals()[1]);
  if (!right.ok()) return Fail("stereo", right.status());
  Result<StereoResult> result = MatchStereo(*left, *right, options);
  if (!result.ok()) return Fail("stereo", result.status());
  Status write = WritePfm(args.Get("output"), result->disparity.width, result->disparity.height,
                          result->disparity.values);
  if (!write.ok()) return Fail("stereo", write);
  if (!args.Get("score").empty()) {
    write = WritePfm(args.Get("score"), result->score.width, result->score.height,
                     result->score.values);
    if (!write.ok()) return Fail("stereo", write);
  }
  const StereoStats& s = result->stats;
  std::printf(
      "stereo: %lld matched px of %dx%d, %.0f ms; best NCC mean %.3f sigma %.3f, t1 %.3f t2 %.3f; "
      "%lld seeds, %lld resolved in %d iterations\n",
      static_cast<long long>(s.valid), left->width, left->height, s.total_ms, s.mean_best,
      s.sigma_best, s.t1, s.t2, static_cast<long long>(s.seeds), static_cast<long long>(s.resolved),
      s.iterations);
  return 0;
}

int RunCalibrate(int argc, char** argv) {
  std::vector<FlagSpec> flags = {
      {"left", "LIST", "text file: left chessboard image paths, one a line", ""},
      {"right", "LIST", "text file: right chessboard image paths, one a line", ""},
      {"board", "CxR", "inner corners per row x per column", "9x6"},
      {"square", "MM", "square side, mm", "25"},
      {"output", "FILE", "calibration file to write (also -o)", ""},
      {"simulate", "DIR",
       "render simulated chart pairs of the rig's middle unit into DIR and write LISTs there", ""},
      {"views", "N", "simulated chart views", "12"},
      {"all-units", "",
       "with --simulate: calibrate every unit and write one file with all pairs (each pair placed "
       "in the world by its left camera's mounting)",
       ""},
      {"scale", "S", "with --simulate: rig image scale (1 = 768x576)", "1"},
  };
  Args args(
      "calibrate", "--left LIST --right LIST --board 9x6 --square MM -o FILE",
      "Zhang chart calibration (OpenCV) of a stereo pair from chessboard images: each camera\n"
      "with 5 distortion coefficients, then the pair; prints each camera's and the stereo\n"
      "reprojection RMS. --simulate DIR first renders chart images with the rig simulator.",
      flags);
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  ChessboardOptions board;
  if (std::sscanf(args.Get("board").c_str(), "%dx%d", &board.cols, &board.rows) != 2)
    return Fail("calibrate", InvalidArgument("--board must look like 9x6"));
  Result<double> square = args.GetDouble("square", 0.01, 1000);
  if (!square.ok()) return Fail("calibrate", square.status());
  board.square_mm = *square;
  if (Status s = board.Validate(); !s.ok()) return Fail("calibrate", s);
  std::string left_list = args.Get("left"), right_list = args.Get("right");
  if (args.Has("all-units")) {
    if (args.Get("simulate").empty())
      return Fail("calibrate", InvalidArgument("--all-units needs --simulate DIR"));
    if (args.Get("output").empty())
      return Fail("calibrate", InvalidArgument("-o FILE is required"));
    Result<int> views = args.GetInt("views", 3, 100);
    Result<double> scale = args.GetDouble("scale", 0.1, 2);
    if (!views.ok() || !scale.ok())
      return Fail("calibrate", !views.ok() ? views.status() : scale.status());
    RigOptions rig_options;
    rig_options.scale = *scale;
    Result<std::unique_ptr<RigSimulator>> rig = RigSimulator::Create(rig_options);
    if (!rig.ok()) return Fail("calibrate", rig.status());
    std::vector<StereoCalibration> pairs;
    for (size_t u = 0; u < (*rig)->units().size(); ++u) {
      const RigUnit& unit = (*rig)->units()[u];
      std::vector<GrayImage> left, right;
      for (const Eigen::Isometry3d& pose :
           CalibrationBoardPoses(unit, *views, board.cols, board.rows, board.square_mm, 25.0,
                                 11 + static_cast<uint32_t>(u))) {
        left.push_back(
            (*rig)->RenderChessboard(unit.left, board.cols, board.rows, board.square_mm, pose));
        right.push_back(
            (*rig)->RenderChessboard(unit.right, board.cols, board.rows, board.square_mm, pose));
      }
      Result<StereoCalibration> c = CalibrateStereoPair(left, right, board);
      if (!c.ok()) return Fail("calibrate", c.status().WithContext("unit " + std::to_string(u)));
      std::printf(
          "unit %zu: left RMS %.3f px, right RMS %.3f px, stereo RMS: %.3f px, baseline %.2f mm\n",
          u, c->left_rms, c->right_rms, c->stereo_rms, c->right.t.norm());
      pairs.push_back(PlaceInWorld(*c, unit.left));
    }
    Status s = SaveCalibration(args.Get("output"), pairs);
    if (!s.ok()) return Fail("calibrate", s);
    return 0;
  }
  if (!args.Get("simulate").empty()) {
    Result<int> views = args.GetInt("views", 3, 100);
    if (!views.ok()) return Fail("calibrate", views.status());
    Result<std::unique_ptr<RigSimulator>> rig = RigSimulator::Create(RigOptions());
    if (!rig.ok()) return Fail("calibrate", rig.status());
    const RigUnit& unit = (*rig)->units()[(*rig)->units().size() / 2];
    const std::string dir = args.Get("simulate");
    if (std::system(("mkdir -p '" + dir + "'").c_str()) != 0)
      return Fail("calibrate", IoError("cannot create " + dir));
    left_list = dir + "/left.txt";
    right_list = dir + "/right.txt";
    std::ofstream lf(left_list), rf(right_list);
    int k = 0;
    for (const Eigen::Isometry3d& pose :
         CalibrationBoardPoses(unit, *views, board.cols, board.rows, board.square_mm, 25.0, 11)) {
      const std::string ln = dir + "/left_" + std::to_string(k) + ".png",
                        rn = dir + "/right_" + std::to_string(k) + ".png";
      Status s = WriteGray(
          ln, (*rig)->RenderChessboard(unit.left, board.cols, board.rows, board.square_mm, pose));
      if (s.ok())
        s = WriteGray(rn, (*rig)->RenderChessboard(unit.right, board.cols, board.rows,
                                                   board.square_mm, pose));
      if (!s.ok()) return Fail("calibrate", s);
      lf << ln << "\n";
      rf << rn << "\n";
      ++k;
    }
  }
  if (left_list.empty() || right_list.empty())
    return Fail("calibrate", InvalidArgument("--left and --right are required"));
  if (args.Get("output").empty()) return Fail("calibrate", InvalidArgument("-o FILE is required"));
  Result<std::vector<std::string>> lp = ReadList(left_list);
  if (!lp.ok()) return Fail("calibrate", lp.status());
  Result<std::vector<std::string>> rp = ReadList(right_list);
  if (!rp.ok()) return Fail("calibrate", rp.status());
  if (lp->size() != rp->size())
    return Fail("calibrate", InvalidArgument("left list has " + std::to_string(lp->size()) +
                                             " images, right list " + std::to_string(rp->size())));
  std::vector<GrayImage> left, right;
  for (size_t k = 0; k < lp->size(); ++k) {
    Result<GrayImage> l = ReadGray((*lp)[k]);
    if (!l.ok()) return Fail("calibrate", l.status());
    Result<GrayImage> r = ReadGray((*rp)[k]);
    if (!r.ok()) return Fail("calibrate", r.status());
    left.push_back(std::move(l.value()));
    right.push_back(std::move(r.value()));
  }
  Result<StereoCalibration> calibration = CalibrateStereoPair(left, right, board);
  if (!calibration.ok()) return Fail("calibrate", calibration.status());
  Status s = SaveCalibration(args.Get("output"), {*calibration});
  if (!s.ok()) return Fail("calibrate", s);
  std::printf("left RMS: %.3f px\nright RMS: %.3f px\nstereo RMS: %.3f px\n", calibration->left_rms,
              calibration->right_rms, calibration->stereo_rms);
  std::printf("baseline: %.2f mm, left focal %.1f px\n", calibration->right.t.norm(),
              calibration->left.K(0, 0));
  return 0;
}

int RunCapture(int argc, char** argv) {
  std::vector<FlagSpec> flags = {
      {"source", "SCENE",
       "head (procedural, in motion), plane, sphere, or a PLY mesh moved rigidly", "head"},
      {"frames", "N", "frames to capture", "5"},
      {"map", "N", "displacement map N x N", "256"},
      {"scale", "S", "rig image scale (1 = 768x576)", "1"},
      {"guided", "R", "stereo dense search +-R px around the coarse pass (0 = full range)", "6"},
      {"threads", "N",
       "reconstruction threads (units, sweeps, mapping, hole filling, texture); same output for "
       "any N",
       "2"},
      {"output", "ARCHIVE", "archive to write for the foundation decoder (also -o)", ""},
      {"dump", "DIR", "also write IR/colour images, disparities and maps of frame 0 here", ""},
      {"calibration", "FILE",
       "reconstruct with this saved calibration (one pair per unit, e.g. from `calibrate "
       "--simulate DIR --all-units`) instead of the simulator's exact cameras",
       ""},
      {"register", "",
       "register every frame to frame 0 in the loop (thesis 5.1, Algorithm 3 frame by frame): "
       "each frame is reconstructed on the last registered ellipsoid, registered, and "
       "reconstructed again on "
       "its own E_t, so the stream carries the estimated head pose and stabilised maps and "
       "textures (twice "
       "the reconstruction work)",
       ""},
  };
  Args args(
      "capture", "[--source head|plane|sphere|FILE.ply] --frames N -o ARCHIVE",
      "Simulates the three-unit IR stereo rig on a scene, reconstructs every frame (rectify,\n"
      "NCC stereo, triangulate, ellipsoidal mapping per view, fusion, hole filling, texture\n"
      "blending) and encodes the EllipsoidFrames into an archive.",
      flags);
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  if (args.Get("output").empty()) return Fail("capture", InvalidArgument("-o ARCHIVE is required"));
  Result<int> frames = args.GetInt("frames", 1, 100000);
  Result<int> map = args.GetInt("map", 16, 2048);
  Result<double> scale = args.GetDouble("scale", 0.1, 2);
  Result<int> guided = args.GetInt("guided", 0, 1000);
  Result<int> threads = args.GetInt("threads", 1, 64);
  if (!threads.ok()) return Fail("capture", threads.status());
  if (!frames.ok() || !map.ok() || !scale.ok() || !guided.ok())
    return Fail("capture", !frames.ok()  ? frames.status()
                           : !map.ok()   ? map.status()
                           : !scale.ok() ? scale.status()
                                         : guided.status());
  RigOptions rig_options;
  rig_options.scale = *scale;
  ReconstructionOptions rec_options;
  rec_options.map.width = rec_options.map.height = *map;
  rec_options.texture.width = rec_options.texture.height = 2 * *map;
  rec_options.stereo.guided_radius = *guided;
  rec_options.threads = *threads;
  Result<Scene> scene = MakeScene(rig_options, rec_options);
  if (!scene.ok()) return Fail("capture", scene.status());
  if (!args.Get("calibration").empty()) {
    Result<std::vector<StereoCalibration>> pairs = LoadCalibration(args.Get("calibration"));
    if (!pairs.ok()) return Fail("capture", pairs.status());
    if (pairs->size() != scene->rig->units().size())
      return Fail("capture",
                  InvalidData(args.Get("calibration") + ": " + std::to_string(pairs->size()) +
                              " calibrated pair(s) for a rig of " +
                              std::to_string(scene->rig->units().size()) + " units"));
    std::vector<CameraModel> colour;
    for (size_t u = 0; u < pairs->size(); ++u) {
      const CameraModel& l = (*pairs)[u].left;
      if (l.width != rig_options.ScaledWidth() || l.height != rig_options.ScaledHeight())
        return Fail("capture", InvalidData(args.Get("calibration") + ": pair " + std::to_string(u) +
                                           " is calibrated for " + std::to_string(l.width) + "x" +
                                           std::to_string(l.height) +
                                           " images, the rig "
                                           "renders " +
                                           std::to_string(rig_options.ScaledWidth()) + "x" +
                                           std::to_string(rig_options.ScaledHeight())));
      colour.push_back(scene->rig->units()[u].colour);
    }
    Result<std::unique_ptr<Reconstructor>> rec = Reconstructor::Create(*pairs, colour, rec_options);
    if (!rec.ok()) return Fail("capture", rec.status());
    scene->reconstructor = std::move(rec.value());
  }
  ProceduralHeadOptions head_options;
  head_options.map = rec_options.map;
  ProceduralHead head(head_options);
  const std::string source = args.Get("source");
  StreamParams params;
  params.map = rec_options.map;
  params.range_mm = rec_options.range_mm;
  params.texture_width = rec_options.texture.width;
  params.texture_height = rec_options.texture.height;
  Ellipsoid first;
  bool have_first = false;
  double reconstruct_seconds = 0;
  const bool register_frames = args.Has("register");
  // Consecutive frames start close to the answer: the further starts for large motions
  // (RegistrationOptions::restart_rms_mm) would only add cost on noisy reconstructed maps.
  SequenceRegistrationOptions loop_options;
  loop_options.icp.restart_rms_mm = 0;
  OnlineRegistration online(rec_options.map, loop_options);
  double pose_rotation_error_deg = 0, pose_translation_error_mm = 0;  // procedural head only
  EncodeStats stats;
  Progress progress("capture", *frames);
  Status status = EncodeToArchive(
      params, EncoderOptions(), *frames,
      [&](int k) -> Result<EllipsoidFrame> {
        Result<TriangleMesh> mesh = SceneMesh(source, head, static_cast<uint32_t>(k));
        if (!mesh.ok()) return mesh.status();
        Result<RigFrame> images = scene->rig->Render(*mesh);
        if (!images.ok()) return images.status();
        const double t0 = NowSeconds();
        // With --register every frame after the first is reconstructed on the last registered
        // ellipsoid. Without it the procedural head's exactly known pose stands in for ch. 5
        // registration, and other scenes keep the frame-0 ellipsoid of eq. 4.3.
        Ellipsoid e = register_frames && online.has_reference() ? online.predicted()
                      : source == "head" ? head.FrameEllipsoid(static_cast<uint32_t>(k))
                                         : first;
        const int64_t timestamp_us = std::llround(k * 1e6 / 25.0);
        Result<Reconstruction> rec = scene->reconstructor->Reconstruct(
            *images, source == "head" || have_first ? &e : nullptr, static_cast<uint32_t>(k),
            timestamp_us);
        if (!rec.ok()) return rec.status();
        if (register_frames && !online.has_reference()) {
          FACECAST_RETURN_IF_ERROR(online.SetReference(rec->fused, rec->frame.ellipsoid));
        } else if (register_frames) {
          // Reconstructed on E_{t-1} (`e` for k > 0), registered to frame 0, then
          // reconstructed again on E_t: the map and texture come straight from the cameras.
          Result<Ellipsoid> registered = online.Register(rec->fused, e);
          if (!registered.ok())
            return registered.status().WithContext("registering frame " + std::to_string(k));
          e = *registered;
          rec = scene->reconstructor->Reconstruct(*images, &e, static_cast<uint32_t>(k),
                                                  timestamp_us);
          if (!rec.ok()) return rec.status();
          FACECAST_RETURN_IF_ERROR(online.Accept(rec->fused));
        }
        reconstruct_seconds += NowSeconds() - t0;
        if (!have_first) {
          first = rec->frame.ellipsoid;
          have_first = true;
        }
        if (register_frames) {
          rec->frame.pose = online.head_pose();
          if (source == "head") {
            const Eigen::Isometry3d truth = head.HeadPose(static_cast<uint32_t>(k)).ToIsometry();
            const Eigen::Isometry3d estimate = rec->frame.pose.ToIsometry();
            pose_rotation_error_deg +=
                RotationError(estimate, truth) * 180 / 3.14159265358979323846;
            pose_translation_error_mm += TranslationError(estimate, truth, first.centre);
          }
        } else if (source == "head") {
          rec->frame.pose = head.HeadPose(static_cast<uint32_t>(k));
        }
        if (k == 0 && !args.Get("dump").empty()) {
          const std::string dir = args.Get("dump");
          if (std::system(("mkdir -p '" + dir + "'").c_str()) == 0) {
            for (size_t u = 0; u < images->units.size(); ++u) {
              const std::string p = dir + "/unit" + std::to_string(u);
              (void)WriteGray(p + "_left.png", images->units[u].left);
              (void)WriteGray(p + "_right.png", images->units[u].right);
              (void)WritePng(p + "_colour.png", images->units[u].colour);
              (void)WritePfm(p + "_disparity.pfm", rec->disparities[u].disparity.width,
                             rec->disparities[u].disparity.height,
                             rec->disparities[u].disparity.values);
            }
            (void)WritePng(dir + "/displacement.png", rec->frame.displacement);
            (void)WritePng(dir + "/texture.png", rec->frame.texture);
          }
        }
        progress.Update(k + 1);
        return std::move(rec->frame);
      },
      args.Get("output"), &stats);
  progress.Finish();
  if (!status.ok()) return Fail("capture", status);
  std::printf("capture: %d frames of '%s' -> %s; reconstruction %.2f frames/s (%d threads)\n",
              stats.frames, source.c_str(), args.Get("output").c_str(),
              stats.frames / std::max(reconstruct_seconds, 1e-9), *threads);
  if (register_frames && source == "head" && stats.frames > 1)
    std::printf(
        "registration in the loop: mean head-pose error %.4f deg, %.4f mm (against the procedural "
        "head's true pose)\n",
        pose_rotation_error_deg / (stats.frames - 1),
        pose_translation_error_mm / (stats.frames - 1));
  return 0;
}

namespace {

int BenchStereo(int argc, char** argv) {
  std::vector<FlagSpec> flags = {
      {"scale", "S", "rig image scale (1 = 768x576)", "1"},
      {"source", "SCENE", "head, plane, sphere or a PLY mesh", "head"},
      {"dump", "DIR",
       "also write the rectified pair (left.png, right.png) and the ground-truth disparity "
       "(truth.pfm)",
       ""},
      {"repeat", "N", "time every matcher as the fastest of N runs", "3"},
      {"json", "", "print JSON", ""},
  };
  AppendStereoFlags(&flags);
  Args args(
      "bench stereo", "[options]",
      "On the rectified IR pairs of the simulated rig (middle unit), the NCC matcher (full\n"
      "range and guided) against OpenCV StereoBM and StereoSGBM on the same pair and range:\n"
      "milliseconds, coverage of the ground-truth pixels, bad-pixel rate (> 1 px) and RMS of\n"
      "the remaining pixels.",
      flags);
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  Result<double> scale = args.GetDouble("scale", 0.1, 2);
  if (!scale.ok()) return Fail("bench", scale.status());
  RigOptions rig_options;
  rig_options.scale = *scale;
  Result<Scene> scene = MakeScene(rig_options, ReconstructionOptions());
  if (!scene.ok()) return Fail("bench", scene.status());
  ProceduralHead head{ProceduralHeadOptions()};
  Result<TriangleMesh> mesh = SceneMesh(args.Get("source"), head, 0);
  if (!mesh.ok()) return Fail("bench", mesh.status());
  Result<RigFrame> images = scene->rig->Render(*mesh);
  if (!images.ok()) return Fail("bench", images.status());
  const int u = static_cast<int>(images->units.size()) / 2;
  const Rectification& rect = scene->reconstructor->rectifications()[u];
  const GrayImage l = rect.RectifyLeft(images->units[u].left),
                  r = rect.RectifyRight(images->units[u].right);
  Result<FloatImage> gt = scene->rig->RenderDepth(*mesh, rect.rectified_left);
  if (!gt.ok()) return Fail("bench", gt.status());
  const int lo = std::max(1, static_cast<int>(std::floor(rect.DisparityAtDepth(950))));
  const int hi = static_cast<int>(std::ceil(rect.DisparityAtDepth(450)));
  Status status;
  StereoOptions base = StereoFromArgs(args, &status);
  if (!status.ok()) return Fail("bench", status);
  base.min_disparity = lo;
  base.max_disparity = hi;
  if (!args.Has("threads")) base.threads = 1;
  if (!args.Get("dump").empty()) {
    const std::string dir = args.Get("dump");
    if (std::system(("mkdir -p '" + dir + "'").c_str()) != 0)
      return Fail("bench", IoError("cannot create " + dir));
    std::vector<float> truth(gt->values.size(), 0.0f);
    for (size_t k = 0; k < truth.size(); ++k)
      if (gt->values[k] > 0) truth[k] = static_cast<float>(rect.DisparityAtDepth(gt->values[k]));
    Status s = WriteGray(dir + "/left.png", l);
    if (s.ok()) s = WriteGray(dir + "/right.png", r);
    if (s.ok()) s = WritePfm(dir + "/truth.pfm", l.width, l.height, truth);
    if (!s.ok()) return Fail("bench", s);
  }
  std::vector<std::string> rows;
  std::printf("bench stereo: %dx%d rectified pair, disparities %d..%d, %d thread(s)\n", l.width,
              l.height, lo, hi, base.threads);
  std::printf("%-28s %9s %9s %8s %9s\n", "matcher", "CPU ms", "cover %", "bad %", "rms px");
  auto report = [&](const std::string& name, double ms, const FloatImage& d) {
    const DisparityScore s = ScoreDisparity(d, *gt, rect);
    std::printf("%-28s %9.1f %9.1f %8.2f %9.3f\n", name.c_str(), ms, s.coverage, s.bad, s.rms);
    rows.push_back(JsonObject()
                       .Add("matcher", name)
                       .Add("ms", ms)
                       .Add("coverage_percent", s.coverage)
                       .Add("bad_percent", s.bad)
                       .Add("rms_px", s.rms)
                       .str());
  };
  Result<int> repeat = args.GetInt("repeat", 1, 100);
  if (!repeat.ok()) return Fail("bench", repeat.status());
  for (int guided : {0, 6}) {
    StereoOptions o = base;
    if (!args.Has("guided"))
      o.guided_radius = guided;
    else if (guided)
      continue;
    double best_ms = 1e30;
    Result<StereoResult> res = InvalidArgument("not run");
    for (int k = 0; k < *repeat; ++k) {
      const double t0 = CpuSeconds();
      res = MatchStereo(l, r, o);
      if (!res.ok()) return Fail("bench", res.status());
      best_ms = std::min(best_ms, 1000 * (CpuSeconds() - t0));
    }
    report(o.guided_radius ? "ncc (guided +-" + std::to_string(o.guided_radius) + ")"
                           : "ncc (full range, thesis)",
           best_ms, res->disparity);
    const StereoStats& st = res->stats;
    std::printf("  stages ms: coarse %.1f, dense %.1f, consistency %.1f, post %.1f\n", st.coarse_ms,
                st.dense_ms, st.consistency_ms, st.post_ms);
  }
  for (int kind = 0; kind < 2; ++kind) {
    double best_ms = 1e30;
    Result<FloatImage> d = InvalidArgument("not run");
    for (int k = 0; k < *repeat; ++k) {
      const double t0 = CpuSeconds();
      d = MatchStereoOpenCv(l, r, lo, hi, kind ? OpenCvStereo::kSgbm : OpenCvStereo::kBlockMatching,
                            kind ? 5 : 11);
      if (!d.ok()) return Fail("bench", d.status());
      best_ms = std::min(best_ms, 1000 * (CpuSeconds() - t0));
    }
    report(kind ? "opencv StereoSGBM (5x5)" : "opencv StereoBM (11x11)", best_ms, *d);
  }
  if (args.Has("json")) std::cout << JsonObject().AddRaw("matchers", JsonArray(rows)).str() << "\n";
  return 0;
}

// Per-stage CPU ms of one frame (summed over units and threads).
struct StageCpu {
  double rectify = 0, stereo = 0, coarse = 0, dense = 0, consistency = 0, post = 0, refine = 0,
         triangulate = 0, map = 0, fuse = 0, holes = 0, texture = 0;
  void Add(const ReconstructionStats& s) {
    rectify += s.rectify_cpu_ms;
    stereo += s.stereo_cpu_ms;
    for (const StereoStats& st : s.stereo) {
      coarse += st.coarse_cpu_ms;
      dense += st.dense_cpu_ms;
      consistency += st.consistency_cpu_ms;
      post += st.post_cpu_ms;
      refine += st.refine_cpu_ms;
    }
    triangulate += s.triangulate_cpu_ms;
    map += s.map_cpu_ms;
    fuse += s.fuse_cpu_ms;
    holes += s.holes_cpu_ms;
    texture += s.texture_cpu_ms;
  }
};

int BenchRig(int argc, char** argv) {
  std::vector<FlagSpec> flags = {
      {"scale", "S", "rig image scale (1 = 768x576)", "1"},
      {"frames", "N", "frames to time (rendered once, reconstructed per pass)", "3"},
      {"threads", "LIST",
       "thread counts to time, comma separated (units, mapping, hole filling and texture "
       "run on a pool of this size)",
       "1,2"},
      {"repeat", "N", "passes over the frames per thread count; the fastest pass is reported", "3"},
      {"guided", "R", "stereo dense search +-R px around the coarse pass (0 = full range, thesis)",
       "6"},
      {"skip-eval", "",
       "accepted for compatibility; the evaluations are in `facecast eval capture`", ""},
      {"json", "", "print JSON", ""},
  };
  AppendRefinementFlags(&flags);
  Args args(
      "bench rig", "[options]",
      "Rig simulator speed (images/s) and reconstruction speed for frames of three units of the\n"
      "procedural head: CPU ms per frame per stage (rendering excluded), frames per CPU-second "
      "and\n"
      "wall-clock frames/s per thread count (fastest of --repeat passes). The thesis's accuracy\n"
      "evaluations are run by `facecast eval capture`.",
      flags);
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  Result<double> scale = args.GetDouble("scale", 0.1, 2);
  Result<int> frames = args.GetInt("frames", 1, 100);
  Result<int> repeat = args.GetInt("repeat", 1, 100);
  Result<int> guided = args.GetInt("guided", 0, 1000);
  for (const Status& s : {scale.status(), frames.status(), repeat.status(), guided.status()})
    if (!s.ok()) return Fail("bench", s);
  std::vector<int> thread_counts;
  {
    std::string list = args.Get("threads");
    size_t at = 0;
    while (at <= list.size()) {
      const size_t comma = std::min(list.find(',', at), list.size());
      const std::string item = list.substr(at, comma - at);
      char* end = nullptr;
      const long v = std::strtol(item.c_str(), &end, 10);
      if (item.empty() || *end != 0 || v < 1 || v > 64)
        return Fail("bench", InvalidArgument("--threads: expected a comma list of 1..64, got '" +
                                             list + "'"));
      thread_counts.push_back(static_cast<int>(v));
      if (thread_counts.size() > 8)
        return Fail("bench", InvalidArgument("--threads: at most 8 counts"));
      at = comma + 1;
    }
  }
  RigOptions rig_options;
  rig_options.scale = *scale;
  ReconstructionOptions rec_options;
  rec_options.stereo.guided_radius = *guided;
  if (Status s = RefinementFromArgs(args, &rec_options.stereo); !s.ok()) return Fail("bench", s);
  Result<Scene> scene = MakeScene(rig_options, rec_options);
  if (!scene.ok()) return Fail("bench", scene.status());
  ProceduralHeadOptions head_options;
  ProceduralHead head(head_options);
  // Render every frame once: the reconstruction passes below time reconstruction only.
  std::vector<RigFrame> rendered;
  std::vector<Ellipsoid> ellipsoids;
  double render_s = 0;
  for (int k = 0; k < *frames; ++k) {
    TriangleMesh mesh = MakeHeadMesh(head, static_cast<uint32_t>(k), 400);
    const double t0 = NowSeconds();
    Result<RigFrame> images = scene->rig->Render(mesh);
    render_s += NowSeconds() - t0;
    if (!images.ok()) return Fail("bench", images.status());
    rendered.push_back(std::move(images.value()));
    ellipsoids.push_back(head.FrameEllipsoid(static_cast<uint32_t>(k)));
  }
  const double n = *frames;
  const int images_per_frame = 3 * static_cast<int>(scene->rig->units().size());
  std::printf(
      "rig simulator: %dx%d, %d units, supersample %d: %.2f images/s (%.2f s per frame of %d "
      "images)\n",
      rig_options.ScaledWidth(), rig_options.ScaledHeight(), rig_options.units,
      rig_options.supersample, images_per_frame * n / render_s, render_s / n, images_per_frame);
  JsonObject json;
  json.Add("images_per_second", images_per_frame * n / render_s)
      .Add("frames", static_cast<int64_t>(*frames));
  std::vector<std::string> rows;
  for (int threads : thread_counts) {
    ReconstructionOptions o = rec_options;
    o.threads = threads;
    std::vector<StereoCalibration> pairs;
    std::vector<CameraModel> colour;
    for (const RigUnit& unit : scene->rig->units()) {
      pairs.push_back(CalibrationFromRig(unit));
      colour.push_back(unit.colour);
    }
    Result<std::unique_ptr<Reconstructor>> rec = Reconstructor::Create(pairs, colour, o);
    if (!rec.ok()) return Fail("bench", rec.status());
    double best_wall = 1e30, best_cpu = 1e30;
    StageCpu best_stages;
    for (int pass = 0; pass < *repeat; ++pass) {
      double wall = 0, cpu = 0;
      StageCpu stages;
      for (int k = 0; k < *frames; ++k) {
        const double t0 = NowSeconds(), c0 = CpuSeconds();
        Result<Reconstruction> r =
            (*rec)->Reconstruct(rendered[k], &ellipsoids[k], static_cast<uint32_t>(k), 0);
        wall += NowSeconds() - t0;
        cpu += CpuSeconds() - c0;
        if (!r.ok()) return Fail("bench", r.status());
        stages.Add(r->stats);
      }
      best_wall = std::min(best_wall, wall);
      if (cpu < best_cpu) {
        best_cpu = cpu;
        best_stages = stages;
      }
    }
    const StageCpu& b = best_stages;
    std::printf(
        "reconstruction, %d thread(s), guided %d, fastest of %d passes over %d frames:\n"
        "  %.2f frames/s wall clock [target >= 5 frames/s]; %.2f frames per CPU-second (%.1f CPU "
        "ms per frame)\n",
        threads, *guided, *repeat, *frames, n / best_wall, n / best_cpu, 1000 * best_cpu / n);
    std::printf(
        "  CPU ms per frame, summed over units: rectify %.1f | stereo %.1f (coarse %.1f, dense "
        "%.1f, "
        "consistency %.1f, post %.1f, refine %.1f)\n  triangulate+mesh %.1f | ellipsoidal mapping "
        "%.1f | fusion %.1f | "
        "hole filling %.1f | texture %.1f\n",
        b.rectify / n, b.stereo / n, b.coarse / n, b.dense / n, b.consistency / n, b.post / n,
        b.refine / n, b.triangulate / n, b.map / n, b.fuse / n, b.holes / n, b.texture / n);
    rows.push_back(JsonObject()
                       .Add("threads", static_cast<int64_t>(threads))
                       .Add("frames_per_second", n / best_wall)
                       .Add("frames_per_cpu_second", n / best_cpu)
                       .Add("cpu_ms_per_frame", 1000 * best_cpu / n)
                       .Add("rectify_cpu_ms", b.rectify / n)
                       .Add("stereo_cpu_ms", b.stereo / n)
                       .Add("coarse_cpu_ms", b.coarse / n)
                       .Add("dense_cpu_ms", b.dense / n)
                       .Add("consistency_cpu_ms", b.consistency / n)
                       .Add("post_cpu_ms", b.post / n)
                       .Add("refine_cpu_ms", b.refine / n)
                       .Add("triangulate_cpu_ms", b.triangulate / n)
                       .Add("map_cpu_ms", b.map / n)
                       .Add("fuse_cpu_ms", b.fuse / n)
                       .Add("holes_cpu_ms", b.holes / n)
                       .Add("texture_cpu_ms", b.texture / n)
                       .str());
  }
  json.AddRaw("reconstruction", JsonArray(rows)).Add("target_frames_per_second", 5.0);
  if (args.Has("json")) std::cout << json.str() << "\n";
  return 0;
}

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

int RunBenchCapture(int argc, char** argv) {
  if (argc >= 1 && std::string(argv[0]) == "stereo") return BenchStereo(argc, argv);
  return BenchRig(argc, argv);
}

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
      fits[shape] = shape == 0 ? FitPlane(*pts) : FitSphere(*pts);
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
