// Helpers the reconstruction commands (capture, calibrate, stereo, bench rig|stereo, eval
// capture) share: grey images, scene meshes, the stereo flags and the simulated rig.
#include "capture_tools.h"

#include <cmath>
#include <filesystem>
#include <system_error>

#include <Eigen/Geometry>

#include "facecast/capture/reconstruction/calibration.h"
#include "facecast/capture/reconstruction/rig_scene.h"
#include "facecast/codec/sequence.h"

namespace facecast::tools {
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

Status MakeDirectories(const std::string& dir) {
  std::error_code error;
  std::filesystem::create_directories(dir, error);
  if (error) return IoError("cannot create " + dir + ": " + error.message());
  return Status::Ok();
}

// Scene meshes by name (RigScene; a mesh file is loaded for every call).
Result<TriangleMesh> SceneMesh(const std::string& source, const ProceduralHead& head,
                               uint32_t frame) {
  Result<RigScene> scene = RigScene::Create(source, head.options());
  if (!scene.ok()) return scene.status();
  return scene->Frame(frame);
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

}  // namespace facecast::tools
