// facecast capture: the simulated rig's frames reconstructed into an archive.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "args.h"
#include "capture_tools.h"
#include "commands.h"
#include "facecast/capture/calibration.h"
#include "facecast/capture/online_registration.h"
#include "facecast/capture/procedural_head.h"
#include "facecast/capture/reconstruction.h"
#include "facecast/capture/rig.h"
#include "facecast/capture/sequence.h"
#include "facecast/codec/encoder.h"
#include "pipeline.h"

namespace facecast::tools {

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
          FACECAST_RETURN_IF_ERROR(MakeDirectories(dir));
          {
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

}  // namespace facecast::tools
