#include "facecast/capture/reconstruction/capture_session.h"

#include <cmath>
#include <string>
#include <utility>

#include "facecast/capture/analysis/online_registration.h"

namespace facecast {

SequenceRegistrationOptions CaptureLoopRegistrationOptions() {
  SequenceRegistrationOptions options;
  options.icp.restart_rms_mm = 0;
  return options;
}

Status CaptureSessionOptions::Validate() const {
  FACECAST_RETURN_IF_ERROR(reconstruction.Validate().WithContext("reconstruction options"));
  if (register_frames)
    FACECAST_RETURN_IF_ERROR(registration.Validate().WithContext("registration options"));
  if (!std::isfinite(frame_rate_hz) || frame_rate_hz <= 0 || frame_rate_hz > 10000)
    return InvalidArgument("frame_rate_hz must be in (0, 10000] Hz, got " +
                           std::to_string(frame_rate_hz));
  return Status::Ok();
}

struct CaptureSession::State {
  State(const CaptureSessionOptions& o, std::unique_ptr<Reconstructor> r)
      : options(o), reconstructor(std::move(r)), online(o.reconstruction.map, o.registration) {}

  CaptureSessionOptions options;
  std::unique_ptr<Reconstructor> reconstructor;
  OnlineRegistration online;
  uint32_t frames = 0;
  Ellipsoid first;
  MaskHistory mask_history;  // the stable mask of the frames so far
};

CaptureSession::CaptureSession(std::unique_ptr<State> state) : state_(std::move(state)) {}
CaptureSession::CaptureSession(CaptureSession&&) noexcept = default;
CaptureSession& CaptureSession::operator=(CaptureSession&&) noexcept = default;
CaptureSession::~CaptureSession() = default;

Result<CaptureSession> CaptureSession::Create(const std::vector<StereoCalibration>& pairs,
                                              const std::vector<CameraModel>& colour,
                                              const CaptureSessionOptions& options) {
  FACECAST_RETURN_IF_ERROR(options.Validate());
  Result<std::unique_ptr<Reconstructor>> rec =
      Reconstructor::Create(pairs, colour, options.reconstruction);
  if (!rec.ok()) return rec.status();
  return CaptureSession(std::make_unique<State>(options, std::move(rec.value())));
}

Result<CaptureSession> CaptureSession::CreateForRig(const std::vector<RigUnit>& units,
                                                    const CaptureSessionOptions& options) {
  std::vector<StereoCalibration> pairs;
  std::vector<CameraModel> colour;
  for (const RigUnit& unit : units) {
    pairs.push_back(CalibrationFromRig(unit));
    colour.push_back(unit.colour);
  }
  return Create(pairs, colour, options);
}

Result<EllipsoidFrame> CaptureSession::Process(const RigFrame& images, const Ellipsoid* ellipsoid) {
  Result<Reconstruction> rec = ProcessReconstruction(images, ellipsoid);
  if (!rec.ok()) return rec.status();
  return std::move(rec->frame);
}

Result<Reconstruction> CaptureSession::ProcessReconstruction(const RigFrame& images,
                                                             const Ellipsoid* ellipsoid) {
  State& s = *state_;
  const uint32_t index = s.frames;
  const int64_t timestamp_us = std::llround(index * 1e6 / s.options.frame_rate_hz);
  const bool registering = s.options.register_frames && s.online.has_reference();
  // The ellipsoid this frame is measured on (null: its own, eq. 4.3, for frame 0).
  const Ellipsoid* on = ellipsoid      ? ellipsoid
                        : registering  ? &s.online.predicted()
                        : s.frames > 0 ? &s.first
                                       : nullptr;
  // The mask is stabilised against the previous frames' (in the map domain, before texturing).
  const MaskHistory* history =
      s.options.reconstruction.mask_stability.enabled ? &s.mask_history : nullptr;
  Result<Reconstruction> rec =
      s.reconstructor->Reconstruct(images, on, index, timestamp_us, history);
  if (!rec.ok()) return rec.status();
  if (s.options.register_frames && !registering) {
    FACECAST_RETURN_IF_ERROR(s.online.SetReference(rec->fused, rec->frame.ellipsoid));
  } else if (registering) {
    // Measured on E_{t-1} (or the caller's ellipsoid), registered to frame 0, then mapped
    // again onto E_t: the map and texture come straight from the cameras' measurement
    // (the same meshes) onto E_t. Only the ellipsoid-dependent stages run twice; the
    // stereo and triangulation of the frame are reused (Reconstructor::Remap), with output
    // bit-identical to reconstructing the frame again on E_t.
    Result<Ellipsoid> registered = s.online.Register(rec->fused, rec->frame.ellipsoid);
    if (!registered.ok())
      return registered.status().WithContext("registering frame " + std::to_string(index));
    rec = s.reconstructor->Remap(images, std::move(rec.value()), *registered, index, timestamp_us,
                                 history);
    if (!rec.ok()) return rec.status();
    FACECAST_RETURN_IF_ERROR(s.online.Accept(rec->fused));
  }
  if (s.options.register_frames) rec->frame.pose = s.online.head_pose();
  if (s.frames == 0) s.first = rec->frame.ellipsoid;
  if (history) s.mask_history = rec->mask_history;
  ++s.frames;
  return rec;
}

const CaptureSessionOptions& CaptureSession::options() const { return state_->options; }
const std::vector<Rectification>& CaptureSession::rectifications() const {
  return state_->reconstructor->rectifications();
}
uint32_t CaptureSession::frames_processed() const { return state_->frames; }
const Ellipsoid& CaptureSession::first_ellipsoid() const { return state_->first; }
Pose CaptureSession::head_pose() const { return state_->online.head_pose(); }
const Registration& CaptureSession::last_step() const { return state_->online.last_step(); }
const Registration& CaptureSession::last_refinement() const {
  return state_->online.last_refinement();
}

}  // namespace facecast
