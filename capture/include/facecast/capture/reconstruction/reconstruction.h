// From rectified disparities to EllipsoidFrames (thesis §3.3.8 and §4.1-4.3): triangulation
// from the two projection matrices (eq. 3.11-3.13), step-discontinuity meshing (fig. 3.13),
// ellipsoidal mapping per view (eq. 4.3-4.7, Appendix D), correlation-weighted fusion
// (eq. 4.8), moving-least-squares hole filling (§4.2.1, eq. 4.10-4.12) and texture blending
// with gain/offset correction (§4.3, eq. 4.13-4.16).
#pragma once

#include <memory>
#include <vector>

#include <Eigen/Core>

#include "facecast/capture/reconstruction/calibration.h"
#include "facecast/capture/reconstruction/mesh_types.h"
#include "facecast/capture/reconstruction/rig.h"
#include "facecast/capture/reconstruction/stereo.h"
#include "facecast/model/geometry.h"
#include "facecast/model/maps.h"
#include "facecast/model/status.h"

namespace facecast {

/// 3D points per rectified-left pixel (world frame, mm) with their NCC scores.
struct RangeImage {
  int width = 0, height = 0;
  std::vector<Eigen::Vector3f> points;
  std::vector<float> score;  ///< 0 where invalid
  std::vector<uint8_t> valid;
};

/// Eq. 3.11-3.13: with M = [P; 0 0 0 1], solves M_l^-1 (a u_l, a v_l, a, 1) =
/// M_r^-1 (b u_r, b v_r, b, 1) for a, b in the least-squares sense and returns the mean of
/// the two resulting world points.
Eigen::Vector3d TriangulatePoint(const Eigen::Matrix<double, 3, 4>& left_projection,
                                 const Eigen::Matrix<double, 3, 4>& right_projection,
                                 const Eigen::Vector2d& left_px, const Eigen::Vector2d& right_px);

/// Triangulates every non-zero disparity (right pixel = (u - d, v)).
Result<RangeImage> TriangulateDisparity(const FloatImage& disparity, const FloatImage& score,
                                        const Rectification& rectification);

struct MeshingOptions {
  /// Step-discontinuity constraint (§3.3.8): triangles only where every edge is shorter
  /// than this, mm.
  double max_edge_mm = 4.0;
  Status Validate() const;
};
/// Fig. 3.13: each 2x2 group of range pixels gives two triangles (4 valid, split along the
/// shorter diagonal) or one (3 valid); vertex confidence = NCC score.
TriangleMesh MeshRangeImage(const RangeImage& range, const MeshingOptions& options);

/// MeshRangeImage(TriangulateDisparity(...)) in one pass, without the full-frame range
/// image: the same vertices (raster order of the matched pixels), confidences and faces.
/// `ids` (optional, caller-owned) is a reusable per-pixel vertex-id buffer.
Result<TriangleMesh> TriangulateAndMesh(const FloatImage& disparity, const FloatImage& score,
                                        const Rectification& rectification,
                                        const MeshingOptions& options,
                                        std::vector<int32_t>* ids = nullptr);

/// Eq. 4.3-4.4: centre (mean x, mean y, min z) of the points, axes along the world axes,
/// |v1| = |v2| = radius, |v3| = alpha * radius.
Ellipsoid EllipsoidFromPoints(const std::vector<Eigen::Vector3f>& points, double alpha,
                              double radius_mm = 100.0);

/// One view's displacement map with its per-pixel fusion weight.
struct ViewMap {
  DisplacementMap map;
  std::vector<float> weight;      ///< interpolated NCC confidence, 0 where invalid
  std::vector<uint8_t> multiple;  ///< 1 where the ray met surfaces > 2 mm apart (non-injective)
  int64_t non_injective = 0;
};
/// Projects every triangle into the (theta, phi) domain, tests pixel centres with the
/// barycentric point-in-triangle test of Appendix D and intersects the ray of eq. 4.5 with
/// the triangle's plane; where several triangles cover a pixel the closest is kept (§4.4).
ViewMap MapMeshToEllipsoid(const TriangleMesh& mesh, const Ellipsoid& ellipsoid,
                           const MapGeometry& geometry);

/// Eq. 4.8: D = sum_p w_p D_p with w_p proportional to the correlation score, sum w_p = 1.
DisplacementMap FuseViews(const std::vector<ViewMap>& views);

struct HoleFillingOptions {
  int closing_size = 9;        ///< px; holes are what a closing of the mask adds (fig. 4.6)
  int neighbourhood_size = 5;  ///< px; dilation of the hole mask giving its support M_n
  double beta = 0.05;          ///< 1/px^2, the vicinity parameter of eq. 4.11
  int max_radius = 12;         ///< px; support samples considered around each hole pixel
  int threads = 1;  ///< rows of hole pixels fitted in parallel (same result for any count)
  Status Validate() const;
};
/// §4.2.1: fills the identified holes with a moving-least-squares quadratic (eq. 4.10-4.12)
/// per hole pixel, over the valid samples of the hole neighbourhood. Returns pixels filled.
int64_t FillHoles(DisplacementMap* map, const HoleFillingOptions& options);

struct TextureOptions {
  int width = 512;  ///< texture map px
  int height = 512;
  double zone_rad = 3.14159265358979323846 / 8;  ///< theta of the blending bands (eq. 4.15)
  int band_pixels = 9;                           ///< m of theta_width = m pi / n_i
  bool gain_correction = true;                   ///< eq. 4.13 per side camera and channel
  /// Visibility of a texel's surface point in a colour camera: the fused surface must face
  /// the camera (cosine of the angle between its normal and the direction to the camera at
  /// least this) ...
  double min_facing_cos = 0.1;
  /// ... and the point may lie at most this far (mm) behind the fused surface rendered into
  /// the camera's depth buffer (occlusion, e.g. the cheek behind the nose in a side camera).
  double occlusion_tolerance_mm = 3.0;
  /// Texels whose ray has a valid displacement but that no camera sees are inpainted from
  /// their coloured neighbours over the map domain (push-pull, restricted to them).
  bool inpaint = true;
  /// Texels outside the valid region (nearest displacement map pixel invalid) are filled
  /// smoothly from the region (the same push-pull), so a lossy codec spends almost nothing
  /// there and a renderer's bilinear lookups at the rim see skin, not black. The decoder's
  /// mesh takes only texels of valid map pixels. Off: those texels stay black (0, 0, 0).
  bool fill_outside = true;
  int threads = 1;  ///< texel rows sampled in parallel (same result for any count)
  Status Validate() const;
};

/// What BlendTexture did, in texels.
struct TextureStats {
  int64_t inside = 0;          ///< texels whose ray has a valid displacement (nearest map pixel)
  int64_t from_camera = 0;     ///< of those, coloured from at least one colour camera
  int64_t inpainted = 0;       ///< of those, inpainted from neighbours (no camera saw them)
  int64_t outside_filled = 0;  ///< texels outside the valid region filled from it
};

/// §4.3: the texture map over the same angular domain. Each texel whose nearest fused map
/// pixel is valid gets its surface point from the fused map (bilinear over the valid
/// neighbours) and is projected into the colour cameras; camera p is used where it sees the
/// point (the surface faces it and is not occluded in its depth buffer of the fused surface,
/// TextureOptions::min_facing_cos, occlusion_tolerance_mm). Side cameras are gain/offset
/// corrected to the centre one (eq. 4.13) and blended with half-sine weights in bands at
/// +-zone_rad (eq. 4.14-4.16); where the preferred camera does not see the point, the camera
/// facing it most squarely that does. Texels no camera sees are inpainted, and the outside
/// filled, as TextureOptions says. `stats` (optional) receives the counts.
TextureMap BlendTexture(const DisplacementMap& fused, const std::vector<ViewMap>& views,
                        const Ellipsoid& ellipsoid, const MapGeometry& geometry,
                        const std::vector<CameraModel>& colour_cameras,
                        const std::vector<ImageRgb8>& colour_images, int centre_view,
                        const TextureOptions& options, TextureStats* stats = nullptr);

/// Push-pull fill (Gortler et al. 1996) of an RGB image: every pixel whose `known` byte is 0
/// gets a smooth interpolation of the known pixels around it (a pyramid of weighted 2x2
/// averages, then bilinear upsampling blended in where the finer level has no data); known
/// pixels are unchanged. Only pixels with a non-zero `write` byte are written (all unknown
/// pixels when `write` is empty). Nothing is written when no pixel is known.
void PushPullFill(ImageRgb8* image, const std::vector<uint8_t>& known,
                  const std::vector<uint8_t>& write = {});

/// Temporal stability of the validity mask (what CaptureSession applies, since it sees
/// consecutive frames): the rim of the measured region flickers from frame to frame with the
/// stereo noise, which is capture noise, not signal. Each frame's mask (after hole filling) is
/// opened, then a pixel changes its validity against the previous frame's stable mask only
/// when the new state persists or is supported by its neighbours; a pixel kept although this
/// frame did not measure it gets its displacement from its measured neighbours (a weighted
/// least-squares plane), a pixel not yet admitted is dropped.
struct MaskStabilityOptions {
  bool enabled = true;  ///< CaptureSession stabilises the mask (off: the masks as measured)
  /// px; a morphological opening of the frame's mask first removes isolated pixels and spurs
  /// thinner than this (1 = none).
  int opening_size = 3;
  /// A pixel takes a new validity after observing it in this many consecutive frames ...
  int persistence_frames = 2;
  /// ... or at once when at least this many of its 8 neighbours have that validity in the
  /// previous stable mask (9 = never at once).
  int neighbour_support = 5;
  /// px; radius of the neighbourhood whose measured pixels give a kept pixel's displacement
  /// (1: its 8 neighbours; larger radii extrapolate the plane further and measured worse on
  /// the head's rim: surface RMS 1.80 mm at 3 against 1.46 mm unstabilised).
  int fill_radius = 1;
  Status Validate() const;
};

/// What StabiliseMask carries from one frame to the next (empty before the first frame).
struct MaskHistory {
  std::vector<uint8_t> stable;   ///< the previous frame's stabilised mask
  std::vector<uint8_t> pending;  ///< consecutive frames each pixel observed the other state
  bool empty() const { return stable.empty(); }
};

/// Counts of one StabiliseMask call, in map pixels.
struct MaskStabilityStats {
  int64_t opened = 0;     ///< removed by the opening
  int64_t kept = 0;       ///< valid in the stable mask without a measurement, filled
  int64_t dropped = 0;    ///< measured but not (yet) admitted to the stable mask
  int64_t flips = 0;      ///< stable mask pixels that differ from the previous stable mask
  int64_t raw_flips = 0;  ///< measured-mask pixels that differ from the previous stable mask
};

/// Stabilises `map`'s mask against `previous` (empty: the first frame, only the opening) and
/// returns the history for the next frame. `stats` (optional) receives the counts.
MaskHistory StabiliseMask(DisplacementMap* map, const MaskHistory& previous,
                          const MaskStabilityOptions& options, MaskStabilityStats* stats = nullptr);

struct ReconstructionOptions {
  StereoOptions stereo;    ///< disparity range is set from near/far per unit
  double near_mm = 450.0;  ///< capture volume, distance from each unit (fig. 3.16)
  double far_mm = 950.0;
  MeshingOptions meshing;
  MapGeometry map;  ///< 256x256, alpha 1.5 by default
  HoleFillingOptions holes;
  TextureOptions texture;
  /// Applied only when Reconstruct / Remap get a mask history (CaptureSession passes one).
  MaskStabilityOptions mask_stability;
  double range_mm = DisplacementQuantiser::kDefaultRangeMm;
  /// Units (rectify, stereo, triangulation), views (mapping), hole pixels and texels are
  /// processed on this many threads; the output does not depend on it. It overrides the
  /// stereo, hole filling and texture thread counts when larger.
  int threads = 2;
  Status Validate() const;
};

struct ReconstructionStats {
  /// Wall-clock ms; the per-unit stages (rectify, stereo, triangulate) are summed over units.
  double rectify_ms = 0, stereo_ms = 0, triangulate_ms = 0, map_ms = 0, fuse_ms = 0, holes_ms = 0,
         texture_ms = 0, total_ms = 0;
  /// CPU ms of the same stages, summed over every thread that worked on them (hole filling
  /// and texture: the process's CPU while they ran).
  double rectify_cpu_ms = 0, stereo_cpu_ms = 0, triangulate_cpu_ms = 0, map_cpu_ms = 0,
         fuse_cpu_ms = 0, holes_cpu_ms = 0, texture_cpu_ms = 0;
  std::vector<StereoStats> stereo;
  int64_t mapped = 0, filled = 0, non_injective = 0;
  TextureStats texture;
  MaskStabilityStats mask;  ///< zero unless the mask was stabilised
};

/// Everything one frame's reconstruction produced (the frame plus intermediates).
struct Reconstruction {
  EllipsoidFrame frame;
  DisplacementMap fused;  ///< after hole filling, unquantised
  std::vector<ViewMap> views;
  std::vector<TriangleMesh> meshes;  ///< per unit, world frame
  std::vector<StereoResult> disparities;
  ReconstructionStats stats;
  /// With a mask history given to Reconstruct / Remap: the history after this frame.
  MaskHistory mask_history;
};

/// The per-frame pipeline for a calibrated rig.
class Reconstructor {
 public:
  /// `pairs[k]` calibrates unit k's IR pair, `colour[k]` its colour camera.
  static Result<std::unique_ptr<Reconstructor>> Create(const std::vector<StereoCalibration>& pairs,
                                                       const std::vector<CameraModel>& colour,
                                                       const ReconstructionOptions& options);
  const std::vector<Rectification>& rectifications() const { return rectifications_; }
  const ReconstructionOptions& options() const { return options_; }

  /// Reconstructs one frame. `ellipsoid` null: the frame's own (eq. 4.3, for frame 0).
  /// `history` (optional): the previous frames' mask history; the fused map's mask is then
  /// stabilised (options().mask_stability, StabiliseMask) before texturing and the new
  /// history returned in Reconstruction::mask_history.
  Result<Reconstruction> Reconstruct(const RigFrame& images, const Ellipsoid* ellipsoid,
                                     uint32_t index, int64_t timestamp_us,
                                     const MaskHistory* history = nullptr) const;

  /// Maps a frame already measured by Reconstruct (`measured`: its per-unit meshes and
  /// disparities are kept, rectification, stereo and triangulation are not run again) onto
  /// `ellipsoid` (world frame, mm): the views, fused map, texture and frame are computed
  /// anew, bit-identical to Reconstruct(images, &ellipsoid, index, timestamp_us). `images`
  /// are the frame's own (their colour images give the texture). The stats keep the
  /// measurement's stages and take this mapping's; total_ms is the sum of both calls.
  Result<Reconstruction> Remap(const RigFrame& images, Reconstruction measured,
                               const Ellipsoid& ellipsoid, uint32_t index, int64_t timestamp_us,
                               const MaskHistory* history = nullptr) const;

 private:
  /// The ellipsoid-dependent stages (mapping, fusion, hole filling, texture, packing) of
  /// `out`'s meshes onto `e`; adds their times to out->stats.
  void MapOntoEllipsoid(const RigFrame& images, const Ellipsoid& e, uint32_t index,
                        int64_t timestamp_us, const MaskHistory* history,
                        Reconstruction* out) const;

  std::vector<StereoCalibration> pairs_;
  std::vector<CameraModel> colour_;
  std::vector<Rectification> rectifications_;
  std::vector<std::pair<int, int>> ranges_;
  ReconstructionOptions options_;
};

}  // namespace facecast
