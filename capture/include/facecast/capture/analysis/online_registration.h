// Registration in the capture loop (thesis §5.1.3, Algorithm 3 run frame by frame), so that
// the stream carries the head pose and stabilised maps without resampling them afterwards.
//
// Use: reconstruct frame 0 and pass its map to SetReference; for every later frame t,
// reconstruct it on predicted() (the registered ellipsoid of frame t-1), pass that map to
// Register, which returns E_t = T_{0,t}^{-1}(E_0), and reconstruct frame t again on E_t: its
// map then lines up with frame 0's pixel by pixel on the rigid part, and its texture is
// integrated from the cameras straight onto E_t. Finally hand the map measured on E_t to
// Accept, which keeps it as the previous frame of the next step.
#pragma once

#include <Eigen/Geometry>

#include "facecast/capture/analysis/registration.h"
#include "facecast/model/geometry.h"
#include "facecast/model/maps.h"
#include "facecast/model/status.h"

namespace facecast {

class OnlineRegistration {
 public:
  /// `geometry` is the maps' (theta, phi) grid; `options` as for RegisterSequence (the
  /// frame-to-frame step ICP(D_{t-1}, D_t), then the direct ICP(D_0, D_t) from the product).
  OnlineRegistration(const MapGeometry& geometry, const SequenceRegistrationOptions& options = {});

  /// Frame 0: the reference map and the ellipsoid it is measured on (world frame).
  [[nodiscard]] Status SetReference(const DisplacementMap& map, const Ellipsoid& ellipsoid);
  bool has_reference() const { return has_reference_; }

  /// The ellipsoid to reconstruct the next frame on first: the last registered one.
  const Ellipsoid& predicted() const { return registered_; }

  /// Registers frame t, measured on `measured_on` (normally predicted()), to frame 0 and
  /// returns its registered ellipsoid E_t. Fails (the state stays that of frame t-1) when
  /// either ICP fails: too few measurements, lost overlap, an unobservable surface.
  [[nodiscard]] Result<Ellipsoid> Register(const DisplacementMap& map,
                                           const Ellipsoid& measured_on);

  /// Keeps frame t's map measured on its registered ellipsoid as the next step's previous
  /// frame (without it the map given to Register is kept).
  [[nodiscard]] Status Accept(const DisplacementMap& map_on_registered);

  /// T_{0,t}: world points of the last registered frame onto frame 0 (mm).
  const Eigen::Isometry3d& to_first() const { return to_first_; }
  /// The head pose of the last registered frame relative to frame 0, T_{0,t}^{-1}.
  Pose head_pose() const { return Pose::FromIsometry(to_first_.inverse()); }
  /// The last frame's step and direct registrations.
  const Registration& last_step() const { return last_step_; }
  const Registration& last_refinement() const { return last_refinement_; }

 private:
  MapGeometry geometry_;
  SequenceRegistrationOptions options_;
  MapRegistrar registrar_;
  bool has_reference_ = false;
  DisplacementMap reference_;
  Ellipsoid reference_ellipsoid_;
  DisplacementMap previous_;  ///< frame t-1 measured on previous_ellipsoid_
  Ellipsoid previous_ellipsoid_;
  Ellipsoid registered_;  ///< E_{t-1} until Register, then E_t
  Eigen::Isometry3d to_first_ = Eigen::Isometry3d::Identity();
  Registration last_step_, last_refinement_;
};

}  // namespace facecast
