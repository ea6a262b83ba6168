// Helpers the reconstruction commands (capture, calibrate, stereo, bench rig|stereo, eval
// capture) share: grey images, scene meshes, the stereo flags and the simulated rig.
#include "capture_tools.h"

#include <cmath>
#include <cstdio>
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
  FACECAST_RETURN_IF_ERROR(args.SetIfGiven("refine-window", 1, 15, &o->refine_window));
  FACECAST_RETURN_IF_ERROR(args.SetIfGiven("refine-gradient", 0, 10, &o->refine_min_gradient));
  FACECAST_RETURN_IF_ERROR(args.SetIfGiven("refine-iterations", 1, 50, &o->refine_iterations));
  FACECAST_RETURN_IF_ERROR(args.SetIfGiven("plane-radius", 1, 15, &o->plane_radius));
  FACECAST_RETURN_IF_ERROR(args.SetIfGiven("outlier", 0, 100, &o->outlier_max_residual));
  FACECAST_RETURN_IF_ERROR(args.SetIfGiven("outlier-support", 0, 1, &o->outlier_min_support));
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

StereoOptions StereoFromArgs(const Args& args, Status* status, bool face_steps) {
  StereoOptions o;
  const StereoOptions defaults;
  auto on_off = [&](const char* name, bool fallback) {
    if (!args.Has(name)) return fallback;
    const std::string v = args.Get(name);
    if (v == "on") return true;
    if (v == "off") return false;
    *status = InvalidArgument(std::string("--") + name + " must be on or off");
    return fallback;
  };
  const bool silhouette = on_off("silhouette", face_steps);
  o.closing_size = silhouette ? defaults.closing_size : 0;
  o.erosion_size = silhouette ? defaults.erosion_size : 0;
  o.largest_component = on_off("largest-component", face_steps);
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
  auto get_double = [&](const char* name, double lo, double hi, double* out) {
    if (!args.Has(name)) return;
    Result<double> v = args.GetDouble(name, lo, hi);
    if (!v.ok())
      *status = v.status();
    else
      *out = *v;
  };
  get_double("t1-max", 0.01, 0.9999, &o.t1_max);
  get_double("min-seeds", 0, 0.5, &o.min_seed_fraction);
  return o;
}

std::string ThresholdBoundNote(const StereoStats& s, const StereoOptions& o) {
  if (!s.t1_capped && !s.t1_lowered) return "";
  char line[320];
  int used = std::snprintf(line, sizeof line, "stereo: t1 bound applied: mean + sigma = %.3f",
                           s.t1_thesis);
  if (s.t1_capped && used > 0 && used < static_cast<int>(sizeof line))
    used += std::snprintf(line + used, sizeof line - static_cast<size_t>(used),
                          " > t1 max %.3f, capped", o.t1_max);
  if (s.t1_lowered && used > 0 && used < static_cast<int>(sizeof line))
    std::snprintf(line + used, sizeof line - static_cast<size_t>(used),
                  "; fewer than %.1f %% of the %lld candidates were seeds, t1 lowered to the "
                  "best-score quantile %.3f",
                  100 * o.min_seed_fraction, static_cast<long long>(s.candidates), s.t1);
  return line;
}

void AppendStereoFlags(std::vector<FlagSpec>* flags, bool face_steps) {
  flags->push_back({"guided", "R",
                    "dense search only +-R px around the coarse disparities (0 = full range)",
                    "0"});
  flags->push_back({"subpixel", "N", "sub-pixel parabola over 3 or 5 samples, 0 = off", "3"});
  flags->push_back(
      {"window", "W", "fixed window half-size instead of the adaptive window (Table 3.1)", ""});
  flags->push_back(
      {"no-consistency", "", "plain best match above t2 (no neighbourhood consistency)", ""});
  flags->push_back({"threads", "N", "worker threads", "2"});
  flags->push_back({"t1-max", "T", "cap on t1 = mean + sigma (NCC, < 1)", "0.99"});
  flags->push_back({"min-seeds", "F",
                    "lower t1 until this fraction of the candidates are seeds (0 = off)", "0.02"});
  flags->push_back({"silhouette", "on|off",
                    "face capture: silhouette filter (closing then erosion, eq. 3.10)",
                    face_steps ? "on" : "off"});
  flags->push_back({"largest-component", "on|off",
                    "face capture: keep only the largest connected disparity region",
                    face_steps ? "on" : "off"});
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
