// facecast calibrate: Zhang chart calibration of a stereo pair (thesis §3.3.2), from image
// lists or from charts the rig simulator renders.
#include <cstdio>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "args.h"
#include "capture_tools.h"
#include "commands.h"
#include "facecast/capture/reconstruction/calibration.h"
#include "facecast/capture/reconstruction/rig.h"
#include "pipeline.h"

namespace facecast::tools {
namespace {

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

}  // namespace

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
    if (Status s = MakeDirectories(dir); !s.ok()) return Fail("calibrate", s);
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

}  // namespace facecast::tools
