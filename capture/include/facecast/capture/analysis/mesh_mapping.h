// Ellipsoidal mapping of surfaces that are not already maps: PLY and OBJ triangle meshes (the
// shared face scans, one of them textured) and the procedural head placed anywhere in the
// world. Used to build registration inputs with a known rigid motion (thesis §5.1.2) and the
// animated real-face sequences of the rate-distortion benchmark (a rigid motion and a moving
// jaw, FaceJaw/FaceMotion).
#pragma once

#include <array>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "facecast/capture/procedural_head.h"
#include "facecast/model/geometry.h"
#include "facecast/model/maps.h"
#include "facecast/model/mesh.h"
#include "facecast/model/status.h"

namespace facecast {

/// Maps `mesh`, moved into the world by `placement`, onto the rays of `ellipsoid` (world):
/// each triangle is projected into the (theta, phi) domain and the rays of the pixels it
/// covers are intersected with it exactly (Moeller-Trumbore); the farthest hit along a ray
/// is kept (the outer surface). Rays without a hit get no measurement.
[[nodiscard]] Result<DisplacementMap> MapMesh(const TriangleMesh& mesh,
                                              const Eigen::Isometry3d& placement,
                                              const Ellipsoid& ellipsoid,
                                              const MapGeometry& geometry);

/// Where a map pixel's ray hits a mesh: the triangle (index into TriangleMesh::faces,
/// -1 for no hit) and the barycentric weights b1, b2 of its second and third corners (the
/// first corner weighs 1 - b1 - b2).
struct MeshHit {
  int triangle = -1;
  float b1 = 0;
  float b2 = 0;
};

/// MapMesh that also reports, for every pixel (row-major, geometry.width * geometry.height
/// entries written to `hits`), the triangle and barycentrics of the kept (outermost) hit.
[[nodiscard]] Result<DisplacementMap> MapMesh(const TriangleMesh& mesh,
                                              const Eigen::Isometry3d& placement,
                                              const Ellipsoid& ellipsoid,
                                              const MapGeometry& geometry,
                                              std::vector<MeshHit>* hits);

/// The texture map of a textured mesh (docs/format.md §4): `geometry`'s (theta, phi) domain
/// sampled at `width` x `height` px, each pixel's ray intersected with the mesh (placed and
/// mapped as in MapMesh) and the mesh's `texture` read at the hit's interpolated uv,
/// bilinearly, clamped to the image's edges. Pixels without a hit get the mean colour of
/// the pixels with one (a neutral fill that costs the codec little); `covered`, when not
/// null, receives 1 for pixels with a hit and 0 elsewhere. Fails for an untextured mesh,
/// an empty texture or a size outside 1 .. MapGeometry::kMaxDimension.
[[nodiscard]] Result<TextureMap> MapMeshTexture(const TriangleMesh& mesh, const ImageRgb8& texture,
                                                const Eigen::Isometry3d& placement,
                                                const Ellipsoid& ellipsoid,
                                                const MapGeometry& geometry, int width, int height,
                                                std::vector<uint8_t>* covered = nullptr);

/// An ellipsoid suited to a face mesh looking along +z: centred on the bounding box,
/// |v1| = |v2| = half the box width, |v3| = alpha |v1|.
Ellipsoid FaceEllipsoid(const TriangleMesh& mesh, double alpha);

/// Maps the procedural head with mouth `opening`, moved into the world by `placement`
/// (head frame -> world), onto the rays of `ellipsoid` (world). Exact up to 1e-6 mm: each
/// ray is intersected with the star-shaped head surface by a bracketed secant search,
/// keeping the outermost crossing. ProceduralHead::GroundTruth is the special case where
/// the ellipsoid is the head's own.
[[nodiscard]] Result<DisplacementMap> MapProceduralHead(const ProceduralHead& head, double opening,
                                                        const Eigen::Isometry3d& placement,
                                                        const Ellipsoid& ellipsoid,
                                                        const MapGeometry& geometry);

// ---- animated faces (capture/src/analysis/face_animation.cc) ----

/// How FitFaceJaw places the mouth line, the jaw axis and the blend band on a face mesh
/// looking along +z (x across, y up, mm).
struct FaceJawOptions {
  /// The mouth line runs through the stomion, found as the deepest dip of the mid-line
  /// profile between these fractions of the way from the nose tip down to the chin
  /// (menton); on the shared faces it lies at 0.43 .. 0.49. Defaults 0.35 and 0.55. A mesh
  /// without a dip there gets the middle of the window.
  double mouth_search_from = 0.35;
  double mouth_search_to = 0.55;
  /// The jaw axis (parallel to x, through the ears) sits at the nose tip's height and this
  /// fraction of the way from the nose tip back to the mesh's rearmost point. Default 0.7.
  double axis_depth_fraction = 0.7;
  /// Width of the smooth blend across the mouth line, mm. Default 20 mm: the lips stretch
  /// over it as the mouth opens (the mesh stays connected; no hole opens).
  double mouth_band_mm = 20;
  /// Width of the smooth blend across the vertical plane through the axis, mm. Default 50 mm,
  /// wide because points there lie far below the axis and would shear over a narrow band.
  double axis_band_mm = 50;
  Status Validate() const;
};

/// A jaw rig fitted to one mesh: vertex k turns about the axis by weight[k] times the
/// opening angle.
struct FaceJaw {
  Eigen::Vector3d pivot = Eigen::Vector3d::Zero();     ///< a point of the jaw axis, mm
  Eigen::Vector3d axis = Eigen::Vector3d::UnitX();     ///< unit axis; + angle opens the mouth
  double mouth_y_mm = 0;                               ///< height of the mouth line, mm
  Eigen::Vector3d nose_tip = Eigen::Vector3d::Zero();  ///< frontmost mid-line vertex, mm
  double chin_y_mm = 0;                                ///< height of the menton, mm
  std::vector<double> weight;                          ///< per vertex, in [0, 1]
};

/// Fits the jaw rig: nose tip = the frontmost vertex within 10 mm of the mid-line (x of the
/// bounding-box centre); menton = the lowest mid-line vertex less than 45 mm behind the nose
/// tip; stomion = the deepest dip (below the highest points within 6 mm above and below) of
/// the profile of the vertices within 3 mm of the mid-line (frontmost z per 2 mm); weight =
/// smoothstep across the mouth line (1 below, over `mouth_band_mm`) times smoothstep across the
/// vertical plane through the axis (1 in front, over `axis_band_mm`). The motion is therefore
/// smooth: after opening by `a` rad an edge of length l is at most l (1 + a + a r g) long, r the
/// largest distance from the axis and g the weight's largest gradient (1.5 / band per factor).
/// Fails on an empty mesh or a mesh without mid-line vertices below its nose tip.
[[nodiscard]] Result<FaceJaw> FitFaceJaw(const TriangleMesh& mesh,
                                         const FaceJawOptions& options = {});

/// `mesh` with its jaw opened by `angle_rad` (vertices turned about the jaw axis by
/// weight * angle; triangles and uvs unchanged, so the surface stays connected).
TriangleMesh OpenJaw(const TriangleMesh& mesh, const FaceJaw& jaw, double angle_rad);

/// Smooth synthetic face motion of the rate-distortion benchmark: sinusoids of incommensurate
/// periods (2.9 .. 5.3 s), at most `rotation_deg` about each axis (through `centre`) and
/// `translation_mm` along each axis from frame 0's pose, and a jaw opening 0 .. `jaw_max_deg`
/// with period `jaw_period_s`. Defaults 8 deg, 12 mm, 12 deg, 1.2 s: at 25 fps at most
/// 0.65 deg about and 1.05 mm along each axis per frame, well inside thesis §5.1.2's 5 deg
/// and 15 mm per frame.
struct FaceMotion {
  double rotation_deg = 8;     ///< amplitude about each axis, deg
  double translation_mm = 12;  ///< amplitude along each axis, mm
  double jaw_max_deg = 12;     ///< widest jaw opening, deg
  double jaw_period_s = 1.2;   ///< one open-close cycle, s
  double fps = 25;             ///< frames per second of the frame indices
  Status Validate() const;
  /// Head frame -> world at frame `index` (identity at frame 0).
  Eigen::Isometry3d Pose(int index, const Eigen::Vector3d& centre) const;
  /// Jaw opening at frame `index`, rad (0 at frame 0).
  double JawAngle(int index) const;
};

}  // namespace facecast
