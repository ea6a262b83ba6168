// The embedded default input: a talking head generated in code, with exact ground truth.
//
// The head is a star-shaped surface around its centre: a skull-like ellipsoid carrying nose,
// brows, eye sockets and eyes, cheeks, lips, chin and a jaw that opens the mouth. Because the
// map ellipsoid shares the head's centre and follows its pose exactly, every ray meets the
// surface once and the displacement it measures is known analytically.
#pragma once

#include <cstdint>
#include <vector>

#include "facecast/capture/speech/viseme.h"
#include "facecast/model/geometry.h"
#include "facecast/model/maps.h"
#include "facecast/model/status.h"

namespace facecast {

/// Articulation of the procedural head's mouth; every parameter is in [0, 1], 0 = neutral.
/// The default (all zero) is the closed, relaxed mouth of viseme 0.
struct MouthShape {
  double jaw = 0;         ///< jaw drop (1 = the default head's widest opening)
  double rounding = 0;    ///< lips narrowed towards a round opening
  double spreading = 0;   ///< mouth corners pulled sideways
  double protrusion = 0;  ///< lips pushed forward (up to about 5 mm)
  double closure = 0;     ///< lips pressed together: cancels the lip gap, thins the lips
  double teeth = 0;       ///< teeth visible in (and filling) the opening
  double tongue = 0;      ///< tongue tip visible in the opening
  double lip_tuck = 0;    ///< lower lip raised and drawn back under the upper teeth (f, v)

  /// The lip gap actually opened: jaw * (1 - closure).
  double Gap() const { return jaw * (1.0 - closure); }
};

/// The target mouth shape of each of the 17 visemes of Table 6.1 (documented in
/// docs/synthesis.md): distinct jaw, rounding, spreading, protrusion, closure and
/// teeth/tongue visibility.
MouthShape VisemeMouthShape(Viseme viseme);

/// The coarticulated mouth shape at time `t_s` (s) of a viseme timeline: a dominance model
/// (Cohen and Massaro 1993): each viseme i pulls every parameter towards its target with a
/// weight alpha_i exp(-((t - t_i) / tau_i)^2) around its middle t_i, tau_i = 30 ms + 0.3
/// of its duration; lip closure of p, b, m and the lip tuck of f, v dominate 8x so that the
/// lips do close. Before the first and after the last viseme the mouth rests (viseme 0).
MouthShape CoarticulatedMouthShape(const VisemeTimeline& timeline, double t_s);

struct ProceduralHeadOptions {
  MapGeometry map;           ///< displacement map geometry; default 256x256, alpha 1.5
  int texture_width = 512;   ///< px
  int texture_height = 512;  ///< px
  double frame_rate = 25.0;  ///< frames per second
  double range_mm = DisplacementQuantiser::kDefaultRangeMm;
  /// Largest rigid motion between consecutive frames (thesis §5.1.2: 5 deg and 15 mm).
  double max_step_rotation_deg = 5.0;
  double max_step_translation_mm = 15.0;
  /// Peak head rotation and translation of the slow rigid motion.
  double motion_rotation_deg = 8.0;
  double motion_translation_mm = 20.0;
  double syllable_rate_hz = 3.0;  ///< mouth open/close cycles per second
  uint32_t seed = 1;              ///< varies skin detail and motion phase
  /// Viseme drive (thesis ch. 6 ground truth). Empty (default): the mouth opens and closes
  /// at syllable_rate_hz, bit-identical to earlier versions. Otherwise frame k shows
  /// CoarticulatedMouthShape(visemes, k / frame_rate); times in seconds, sorted.
  VisemeTimeline visemes;

  Status Validate() const;
};

/// Generates frames of the procedural head.
class ProceduralHead {
 public:
  explicit ProceduralHead(const ProceduralHeadOptions& options);

  const ProceduralHeadOptions& options() const { return options_; }

  /// Mouth opening (lip gap) in [0, 1] and head pose at frame `index`.
  double MouthOpening(uint32_t index) const;
  /// Full mouth articulation at frame `index` (jaw only unless options().visemes is set).
  MouthShape Mouth(uint32_t index) const;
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
  double SurfaceRadius(const Eigen::Vector3d& direction, const MouthShape& mouth) const;
  /// Skin colour at a head-frame direction.
  void SurfaceColour(const Eigen::Vector3d& direction, double mouth_opening, uint8_t rgb[3]) const;
  void SurfaceColour(const Eigen::Vector3d& direction, const MouthShape& mouth,
                     uint8_t rgb[3]) const;

  /// The frame with an explicit mouth shape (pose and timestamp of frame `index`).
  EllipsoidFrame FrameWithMouth(uint32_t index, const MouthShape& mouth,
                                DisplacementMap* ground_truth) const;

  /// 1 for the pixels of a width x height grid over `geometry`'s angular domain that lie in
  /// the mouth region (lips, mouth corners, chin top: |longitude| < 0.45 rad, latitude in
  /// [-0.68, -0.28] rad); used to report errors "over the mouth".
  static std::vector<uint8_t> MouthRegion(const MapGeometry& geometry, int width, int height);

 private:
  ProceduralHeadOptions options_;
  Ellipsoid base_ellipsoid_;
  double phase_[4];
};

}  // namespace facecast
