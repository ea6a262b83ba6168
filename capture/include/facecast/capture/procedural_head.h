// The embedded default input: a talking head generated in code, with exact ground truth.
//
// The head is a star-shaped surface around its centre: a skull-like ellipsoid carrying nose,
// brows, eye sockets and eyes, cheeks, lips, chin and a jaw that opens the mouth. Because the
// map ellipsoid shares the head's centre and follows its pose exactly, every ray meets the
// surface once and the displacement it measures is known analytically.
#pragma once

#include <cstdint>

#include "facecast/capture/geometry.h"
#include "facecast/capture/maps.h"
#include "facecast/capture/status.h"

namespace facecast {

struct ProceduralHeadOptions {
  MapGeometry map;                ///< displacement map geometry; default 256x256, alpha 1.5
  int texture_width = 512;        ///< px
  int texture_height = 512;       ///< px
  double frame_rate = 25.0;       ///< frames per second
  double range_mm = DisplacementQuantiser::kDefaultRangeMm;
  /// Largest rigid motion between consecutive frames (thesis §5.1.2: 5 deg and 15 mm).
  double max_step_rotation_deg = 5.0;
  double max_step_translation_mm = 15.0;
  /// Peak head rotation and translation of the slow rigid motion.
  double motion_rotation_deg = 8.0;
  double motion_translation_mm = 20.0;
  double syllable_rate_hz = 3.0;  ///< mouth open/close cycles per second
  uint32_t seed = 1;              ///< varies skin detail and motion phase

  Status Validate() const;
};

/// Generates frames of the procedural head.
class ProceduralHead {
 public:
  explicit ProceduralHead(const ProceduralHeadOptions& options);

  const ProceduralHeadOptions& options() const { return options_; }

  /// Mouth opening in [0, 1] and head pose at frame `index`.
  double MouthOpening(uint32_t index) const;
  Pose HeadPose(uint32_t index) const;
  /// The map ellipsoid at frame `index` (frame-0 ellipsoid moved by HeadPose).
  Ellipsoid FrameEllipsoid(uint32_t index) const;

  /// Exact displacement along every ray of the map (mm); no quantisation.
  DisplacementMap GroundTruth(uint32_t index) const;
  /// The frame as capture would emit it: packed displacement, texture, ellipsoid, pose.
  EllipsoidFrame Frame(uint32_t index) const;
  /// Both at once (shares the geometry evaluation).
  EllipsoidFrame Frame(uint32_t index, DisplacementMap* ground_truth) const;

  /// Radial distance (mm) of the head surface from its centre along the unit direction
  /// `direction` given in the head frame, for a mouth opening in [0, 1]. Returns a negative
  /// value where the head has no surface to measure (below the neck, behind the ears).
  double SurfaceRadius(const Eigen::Vector3d& direction, double mouth_opening) const;
  /// Skin colour at a head-frame direction.
  void SurfaceColour(const Eigen::Vector3d& direction, double mouth_opening,
                     uint8_t rgb[3]) const;

 private:
  ProceduralHeadOptions options_;
  Ellipsoid base_ellipsoid_;
  double phase_[4];
};

}  // namespace facecast
