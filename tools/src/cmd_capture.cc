// facecast capture: the simulated rig's frames through a CaptureSession (the capture loop of
// the library, capture_session.h) into an archive; this file only parses flags, renders the
// scene and prints.
#include <algorithm>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "args.h"
#include "capture_tools.h"
#include "commands.h"
#include "encoder_flags.h"
#include "facecast/capture/analysis/registration.h"
#include "facecast/capture/procedural_head.h"
#include "facecast/capture/reconstruction/calibration.h"
#include "facecast/capture/reconstruction/capture_session.h"
#include "facecast/capture/reconstruction/rig.h"
#include "facecast/codec/encoder.h"
#include "facecast/codec/sequence.h"
#include "facecast/model/metrics.h"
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
       "each frame is measured on the last registered ellipsoid, registered, and mapped again "
       "onto its own E_t, so the stream carries the estimated head pose and stabilised maps and "
       "textures (stereo runs once a frame; mapping, fusion, hole filling and texture twice)",
       ""},
      {"no-stable-mask", "",
       "keep every frame's validity mask as measured (default: stabilised over time, "
       "MaskStabilityOptions)",
       ""},
      {"no-texture-fill", "",
       "leave texels no camera sees black, inside and outside the valid region (default: "
       "inpainted inside, filled smoothly outside)",
       ""},
  };
  {
    // The encoder flags of `encode` (lossless by default; --bitrate R codes the low-rate
    // stream directly); --threads stays the reconstruction's.
    std::vector<FlagSpec> encoder_flags;
    AppendEncoderFlags(&encoder_flags);
    for (FlagSpec& flag : encoder_flags)
      if (flag.name != "threads") flags.push_back(std::move(flag));
  }
  Args args(
      "capture", "[--source head|plane|sphere|FILE.ply] --frames N -o ARCHIVE [coder options]",
      "Simulates the three-unit IR stereo rig on a scene, reconstructs every frame (rectify,\n"
      "NCC stereo, triangulate, ellipsoidal mapping per view, fusion, hole filling, texture\n"
      "blending) and encodes the EllipsoidFrames into an archive: lossless by default, or\n"
      "with the encoder flags of `facecast encode` (e.g. --bitrate 300k for the low-rate\n"
      "stream).",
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
  Result<EncoderOptions> encoder = EncoderOptionsFromArgs(args);
  if (!encoder.ok()) return Fail("capture", encoder.status());
  encoder->threads = 1;  // --threads is the reconstruction's; one encoder thread per track
  RigOptions rig_options;
  rig_options.scale = *scale;
  CaptureSessionOptions options;
  ReconstructionOptions& rec_options = options.reconstruction;
  rec_options.map.width = rec_options.map.height = *map;
  rec_options.texture.width = rec_options.texture.height = 2 * *map;
  rec_options.stereo.guided_radius = *guided;
  rec_options.threads = *threads;
  options.register_frames = args.Has("register");
  rec_options.mask_stability.enabled = !args.Has("no-stable-mask");
  rec_options.texture.inpaint = rec_options.texture.fill_outside = !args.Has("no-texture-fill");
  Result<std::unique_ptr<RigSimulator>> rig = RigSimulator::Create(rig_options);
  if (!rig.ok()) return Fail("capture", rig.status());
  const std::vector<RigUnit>& units = (*rig)->units();
  Result<CaptureSession> session = InvalidArgument("no session");
  if (args.Get("calibration").empty()) {
    session = CaptureSession::CreateForRig(units, options);
  } else {
    Result<std::vector<StereoCalibration>> pairs = LoadCalibration(args.Get("calibration"));
    if (!pairs.ok()) return Fail("capture", pairs.status());
    if (pairs->size() != units.size())
      return Fail("capture",
                  InvalidData(args.Get("calibration") + ": " + std::to_string(pairs->size()) +
                              " calibrated pair(s) for a rig of " + std::to_string(units.size()) +
                              " units"));
    std::vector<CameraModel> colour;
    for (size_t u = 0; u < pairs->size(); ++u) {
      const CameraModel& l = (*pairs)[u].left;
      if (l.width != rig_options.ScaledWidth() || l.height != rig_options.ScaledHeight())
        return Fail("capture", InvalidData(args.Get("calibration") + ": pair " + std::to_string(u) +
                                           " is calibrated for " + std::to_string(l.width) + "x" +
                                           std::to_string(l.height) + " images, the rig renders " +
                                           std::to_string(rig_options.ScaledWidth()) + "x" +
                                           std::to_string(rig_options.ScaledHeight())));
      colour.push_back(units[u].colour);
    }
    session = CaptureSession::Create(*pairs, colour, options);
  }
  if (!session.ok()) return Fail("capture", session.status());
  ProceduralHeadOptions head_options;
  head_options.map = rec_options.map;
  ProceduralHead head(head_options);
  const std::string source = args.Get("source");
  StreamParams params;
  params.map = rec_options.map;
  params.range_mm = rec_options.range_mm;
  params.texture_width = rec_options.texture.width;
  params.texture_height = rec_options.texture.height;
  double reconstruct_seconds = 0;
  double pose_rotation_error_deg = 0, pose_translation_error_mm = 0;  // procedural head only
  // Figures of the frames as emitted: texels inside the valid region (nearest map pixel valid)
  // left black, the validity mask's change from frame to frame, and (procedural head) the
  // fused surface against the exact ground truth.
  double worst_black = 0, sum_black = 0, sum_inpainted = 0;
  int64_t flips = 0;
  std::vector<uint8_t> last_mask;
  MapError truth_error;
  EncodeStats stats;
  Progress progress("capture", *frames);
  Status status = EncodeToArchive(
      params, *encoder, *frames,
      [&](int k) -> Result<EllipsoidFrame> {
        const uint32_t index = static_cast<uint32_t>(k);
        Result<TriangleMesh> mesh = SceneMesh(source, head, index);
        if (!mesh.ok()) return mesh.status();
        Result<RigFrame> images = (*rig)->Render(*mesh);
        if (!images.ok()) return images.status();
        // The procedural head's exactly known pose stands in for ch. 5 registration (with
        // --register: for frame 0 only, the reference); other scenes are measured on frame 0's
        // own ellipsoid (eq. 4.3), with --register later frames on the last registered one.
        const Ellipsoid known = head.FrameEllipsoid(index);
        const bool use_known = source == "head" && (!options.register_frames || k == 0);
        const double t0 = NowSeconds();
        Result<Reconstruction> rec =
            session->ProcessReconstruction(*images, use_known ? &known : nullptr);
        if (!rec.ok()) return rec.status();
        reconstruct_seconds += NowSeconds() - t0;
        if (options.register_frames && source == "head") {
          const Eigen::Isometry3d truth = head.HeadPose(index).ToIsometry();
          const Eigen::Isometry3d estimate = rec->frame.pose.ToIsometry();
          pose_rotation_error_deg += RotationError(estimate, truth) * 180 / 3.14159265358979323846;
          pose_translation_error_mm +=
              TranslationError(estimate, truth, session->first_ellipsoid().centre);
        } else if (source == "head") {
          rec->frame.pose = head.HeadPose(index);
        }
        if (k == 0 && !args.Get("dump").empty()) {
          const std::string dir = args.Get("dump");
          FACECAST_RETURN_IF_ERROR(MakeDirectories(dir));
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
        {
          const EllipsoidFrame& f = rec->frame;
          const DisplacementMap unpacked =
              DisplacementQuantiser(rec_options.range_mm).Unpack(f.displacement);
          MapGeometry tex = rec_options.map;
          tex.width = f.texture.width;
          tex.height = f.texture.height;
          int64_t inside = 0, black = 0;
          for (int y = 0; y < f.texture.height; ++y)
            for (int x = 0; x < f.texture.width; ++x) {
              const int i =
                  std::clamp(static_cast<int>(std::lround(rec_options.map.Column(tex.Theta(x)))), 0,
                             unpacked.width - 1);
              const int j =
                  std::clamp(static_cast<int>(std::lround(rec_options.map.Row(tex.Phi(y)))), 0,
                             unpacked.height - 1);
              if (!unpacked.mask[unpacked.Index(i, j)]) continue;
              ++inside;
              const uint8_t* p = f.texture.At(x, y);
              black += p[0] == 0 && p[1] == 0 && p[2] == 0;
            }
          const double fraction = inside ? static_cast<double>(black) / inside : 0;
          worst_black = std::max(worst_black, fraction);
          sum_black += fraction;
          const TextureStats& ts = rec->stats.texture;
          sum_inpainted += ts.inside ? static_cast<double>(ts.inpainted) / ts.inside : 0;
          if (!last_mask.empty())
            for (size_t q = 0; q < last_mask.size(); ++q) flips += last_mask[q] != unpacked.mask[q];
          last_mask = unpacked.mask;
          if (source == "head") truth_error.Accumulate(rec->fused, head.GroundTruth(index));
        }
        progress.Update(k + 1);
        return std::move(rec->frame);
      },
      args.Get("output"), &stats);
  progress.Finish();
  if (!status.ok()) return Fail("capture", status);
  if (const std::string note = QualityShortfallNote(*encoder, stats.final, options.frame_rate_hz);
      !note.empty())
    std::fprintf(stderr, "facecast capture: %s\n", note.c_str());
  std::printf("capture: %d frames of '%s' -> %s; reconstruction %.2f frames/s (%d threads)\n",
              stats.frames, source.c_str(), args.Get("output").c_str(),
              stats.frames / std::max(reconstruct_seconds, 1e-9), *threads);
  if (!encoder->lossless && stats.frames > 0) {
    const double seconds = stats.frames / options.frame_rate_hz;
    auto kbps = [seconds](int64_t bytes) {
      return static_cast<double>(bytes) * 8 / seconds / 1000;
    };
    std::printf(
        "kbit/s: displacement %.1f, mask %.1f, texture %.1f, headers %.1f, total %.1f (worst 2 s "
        "window %.1f)\n",
        kbps(stats.displacement_bytes), kbps(stats.mask_bytes), kbps(stats.texture_bytes),
        kbps(stats.metadata_bytes),
        kbps(stats.displacement_bytes + stats.mask_bytes + stats.texture_bytes +
             stats.metadata_bytes),
        MaxWindowBitRate(stats.frame_bits, options.frame_rate_hz, 2) / 1000);
  }
  if (stats.frames > 0) {
    std::printf(
        "texture: black inside the valid region %.3f %% of its texels (mean), %.3f %% (worst "
        "frame); inpainted %.3f %% (mean)\n",
        100 * sum_black / stats.frames, 100 * worst_black, 100 * sum_inpainted / stats.frames);
    std::printf("mask: %.1f pixels change validity per frame (mean over %d frame pairs; %s)\n",
                stats.frames > 1 ? static_cast<double>(flips) / (stats.frames - 1) : 0.0,
                stats.frames - 1,
                rec_options.mask_stability.enabled ? "stabilised" : "as measured");
  }
  if (source == "head" && truth_error.compared > 0) {
    truth_error.Finish();
    std::printf(
        "surface vs ground truth: RMS %.4f mm, max %.3f mm over %.0f pixels per frame (valid in "
        "both)\n",
        truth_error.rms_mm, truth_error.max_mm,
        static_cast<double>(truth_error.compared) / std::max(stats.frames, 1));
  }
  if (options.register_frames && source == "head" && stats.frames > 1)
    std::printf(
        "registration in the loop: mean head-pose error %.4f deg, %.4f mm (against the procedural "
        "head's true pose)\n",
        pose_rotation_error_deg / (stats.frames - 1),
        pose_translation_error_mm / (stats.frames - 1));
  return 0;
}

}  // namespace facecast::tools
