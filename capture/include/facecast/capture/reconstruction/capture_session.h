// The capture loop as a library (thesis ch. 3-5): one calibrated rig, one frame of images
// after another in, one EllipsoidFrame after another out. Each frame is reconstructed
// (rectify, NCC stereo, triangulate, ellipsoidal mapping per view, fusion, hole filling,
// texture blending; see reconstruction.h) and, as an option, registered to frame 0 in the
// loop (§5.1.3, Algorithm 3 frame by frame; see online_registration.h) so that the frames
// carry the estimated head pose and maps and textures measured on the registered ellipsoid.
//
// Use:
//   Result<CaptureSession> session = CaptureSession::Create(pairs, colour, options);
//   for (each synchronised RigFrame images) {
//     Result<EllipsoidFrame> frame = session->Process(images);
//     ...
//   }
// No exception crosses this interface; errors come back as Status.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "facecast/capture/analysis/registration.h"
#include "facecast/capture/reconstruction/calibration.h"
#include "facecast/capture/reconstruction/reconstruction.h"
#include "facecast/capture/reconstruction/rig.h"
#include "facecast/model/geometry.h"
#include "facecast/model/maps.h"
#include "facecast/model/status.h"

namespace facecast {

/// The registration settings of the capture loop: SequenceRegistrationOptions with
/// `icp.restart_rms_mm = 0`. Consecutive frames start close to the answer, so the further
/// starts for large motions (RegistrationOptions::restart_rms_mm) would only add cost on
/// noisy reconstructed maps.
SequenceRegistrationOptions CaptureLoopRegistrationOptions();

/// Settings of a CaptureSession. Defaults: ReconstructionOptions' (256 x 256 map, 512 x 512
/// texture, capture volume 450..950 mm from each unit, 2 threads, the validity mask
/// stabilised over time: `reconstruction.mask_stability`), no registration, 25 frames/s.
struct CaptureSessionOptions {
  /// The per-frame reconstruction; `reconstruction.map` is also the grid registration runs on.
  /// With `reconstruction.mask_stability.enabled` (default) each frame's validity mask is
  /// stabilised against the previous frames' (StabiliseMask) before its texture is made.
  ReconstructionOptions reconstruction;
  /// Register every frame to frame 0 in the loop (what `facecast capture --register` does).
  /// Frame t > 0 is measured on the last registered ellipsoid E_{t-1}, registered, and its
  /// views, fused map and texture are mapped again onto its own E_t; the frame's pose is the
  /// estimated head pose relative to frame 0.
  bool register_frames = false;
  /// ICP settings of the loop (used only with `register_frames`).
  SequenceRegistrationOptions registration = CaptureLoopRegistrationOptions();
  /// Frames per second, Hz: frame k is stamped round(k * 1e6 / frame_rate_hz) us.
  double frame_rate_hz = 25.0;

  /// Checks every field (the reconstruction's and registration's own Validate included);
  /// kInvalidArgument names the first bad one.
  [[nodiscard]] Status Validate() const;
};

/// One capture: a calibrated rig's frames in order, reconstructed (and registered) into
/// EllipsoidFrames. Movable, not copyable; one thread at a time (Process changes the state).
/// The session owns copies of everything given to Create; it keeps no reference to the
/// caller's objects, and nothing it returns refers into it. A moved-from session may only be
/// assigned to or destroyed.
class CaptureSession {
 public:
  /// `pairs[k]` calibrates unit k's IR pair (intrinsics in px, extrinsics in the world frame,
  /// mm), `colour[k]` is unit k's colour camera. Fails with kInvalidArgument on bad options
  /// (the message names the field), no pairs, a colour camera count that differs from the
  /// pair count, or a capture volume that gives an empty disparity range.
  [[nodiscard]] static Result<CaptureSession> Create(const std::vector<StereoCalibration>& pairs,
                                                     const std::vector<CameraModel>& colour,
                                                     const CaptureSessionOptions& options);
  /// Create with the exact calibration of a simulated rig's units (CalibrationFromRig).
  [[nodiscard]] static Result<CaptureSession> CreateForRig(const std::vector<RigUnit>& units,
                                                           const CaptureSessionOptions& options);

  CaptureSession(CaptureSession&&) noexcept;
  CaptureSession& operator=(CaptureSession&&) noexcept;
  ~CaptureSession();

  /// Reconstructs the next frame of the sequence (index frames_processed(), timestamp from
  /// frame_rate_hz) from one synchronised set of images, one RigUnitImages per calibrated
  /// pair, IR images of the calibrated size (px).
  ///
  /// The ellipsoid the rays start from (world frame, mm): `ellipsoid` when given (e.g. a
  /// known head pose; with registration, frame t > 0 is then registered from it); otherwise,
  /// with registration, the last registered one (frame 0: its own, eq. 4.3-4.4); without,
  /// frame 0's own for every frame. Without registration the frame's pose is the identity
  /// (a caller that knows the head pose sets it).
  ///
  /// Fails with kInvalidArgument for images that do not fit the calibration, kInvalidData when
  /// nothing was matched, or the registration's error ("registering frame N: ..."); a failed
  /// call leaves the session as it was, so the next call gets the same frame index.
  [[nodiscard]] Result<EllipsoidFrame> Process(const RigFrame& images,
                                               const Ellipsoid* ellipsoid = nullptr);
  /// Process with every intermediate of the frame's reconstruction (per-unit disparities and
  /// meshes, per-view maps, the unquantised fused map, stage timings): the caller owns it.
  [[nodiscard]] Result<Reconstruction> ProcessReconstruction(const RigFrame& images,
                                                             const Ellipsoid* ellipsoid = nullptr);

  const CaptureSessionOptions& options() const;
  /// Per-unit rectifications of the calibrated pairs (for ground truth and diagnostics).
  const std::vector<Rectification>& rectifications() const;
  /// Frames processed successfully so far (the next frame's index).
  uint32_t frames_processed() const;
  /// Frame 0's ellipsoid (world frame, mm); meaningful once a frame was processed.
  const Ellipsoid& first_ellipsoid() const;
  /// With registration: T_{0,t}^{-1} of the last frame (rotation rad, translation mm), and
  /// its frame-to-frame step and direct refinement ICP figures.
  Pose head_pose() const;
  const Registration& last_step() const;
  const Registration& last_refinement() const;

 private:
  struct State;
  explicit CaptureSession(std::unique_ptr<State> state);
  std::unique_ptr<State> state_;
};

}  // namespace facecast
