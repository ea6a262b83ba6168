// Rigid registration of displacement maps (thesis §5.1): ICP whose closest points come from a
// lookup in the maps (Algorithm 2, fig. 5.2), recursive registration of sequences with a final
// direct refinement (Algorithm 3), and the registered per-frame ellipsoids.
//
// Convention: a registration T_{p,q} maps world points of map q onto map p, x_p ≈ T x_q (mm).
// A map's world points are x(i, j) = c + D(i, j) * Ray(theta_i, phi_j) of its ellipsoid.
#pragma once

#include <cstddef>
#include <memory>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "facecast/model/geometry.h"
#include "facecast/model/maps.h"
#include "facecast/model/status.h"

namespace facecast {

/// Options of the displacement-map ICP (Algorithm 2).
struct RegistrationOptions {
  /// The rigid part of the map used for correspondences: rows [0, rigid_fraction * height)
  /// of both maps, i.e. the upper half by default (thesis §5.1.1: from the nose tip up).
  double rigid_fraction = 0.5;
  /// Iteration cap per resolution level; hitting it ends with converged = false.
  int max_iterations = 200;
  /// Extra coarse levels run before the full point set: level l uses every 2^l-th pixel of
  /// q in both directions (the p surface is always the full-resolution one). 0 = thesis
  /// (all points in every iteration); 2 (strides 4, 2, 1) by default, for speed.
  int coarse_levels = 2;
  /// The coarse levels take linearised point-to-plane steps (Chen & Medioni) on the same
  /// map-lookup pairs, which converge in a few iterations; the full-resolution level is always
  /// Algorithm 2 with Procrustes and decides the result. Off = Procrustes on every level.
  bool coarse_point_to_plane = true;
  /// Anderson acceleration of the ICP fixed-point iteration (AA-ICP, Pavlov et al. 2018) on
  /// the six pose parameters, on every level, with an energy safeguard: an extrapolated pose
  /// whose mean squared closest-point distance is higher than the last accepted one is
  /// replaced by the plain (Procrustes or point-to-plane) step. Off = plain Algorithm 2 (the
  /// same fixed point, more iterations).
  bool accelerate = true;
  int acceleration_depth = 5;  ///< Anderson history length, 1..20
  /// Pairs farther apart than this are left out of the Procrustes fit; 0 keeps every pair as
  /// the thesis does (mm).
  double max_pair_distance_mm = 0;
  /// Trimming (beyond the thesis): on every level after the first one run, pairs farther
  /// apart than this many robust standard deviations of the previous level's last pass
  /// (sigma^2 = median(d^2) / 0.455, the distances lying along the surface normal) are left
  /// out of the fit, and the level's energy is the squared distance truncated there. Under
  /// partial overlap the q points whose surface p did not see still find a closest point on
  /// the edge of p's data or behind an occluding ridge; those pairs, far outside the noise,
  /// bias the fit. The first level is never trimmed (it keeps the basin of convergence of
  /// large motions), so plain Algorithm 2 (coarse_levels 0) keeps every pair. 0 = off.
  double trim_standard_deviations = 3;
  /// Convergence (thesis: the correspondence set C stays the same for two consecutive
  /// iterations). C is the set of (q pixel, p pixel, fan triangle) triples. With sub-pixel
  /// closest points a few q points that sit on a pixel or triangle boundary flip between
  /// neighbours forever, so C counts as unchanged when at most this fraction of its entries
  /// changed; the Procrustes step must also be below the two bounds below (the pose still
  /// slides inside unchanged triangles). 0 = exactly the same set.
  double max_changed_fraction = 0.001;
  double min_rotation_step_rad = 2e-6;    ///< rad (0.0001 deg)
  double min_translation_step_mm = 2e-4;  ///< mm
  /// Coarse levels stop at these bounds times this factor (the next level refines).
  double coarse_tolerance_factor = 20;
  /// A level also ends when the mean squared pair distance has not dropped by this fraction
  /// over stall_iterations iterations: at the noise floor the discrete triangle choices make
  /// the estimate cycle with a tiny amplitude instead of settling.
  double stall_fraction = 1e-3;
  int stall_iterations = 3;
  /// A level also ends when its step is smaller than this many standard errors of the pose
  /// estimate: the Mahalanobis norm of the step under the covariance sigma^2 H^-1 of the
  /// point-to-plane model (H the normal matrix of the last linearised step, scaled to the
  /// level's pair count; sigma^2 the mean squared pair distance, mm^2). Further iterations
  /// would only move the estimate inside its own uncertainty (at the noise floor the
  /// correspondence set keeps flickering, so the thesis criterion rarely ends the full level).
  /// Needs a linearised step before it (coarse levels with coarse_point_to_plane), so it never
  /// applies to plain Algorithm 2; 0 = off. 2 by default: the full level's first step is
  /// itself about two standard errors (the two sampling grids' fixed points differ by the
  /// noise), and stopping there instead of at 1 costs no accuracy in `facecast eval
  /// registration` and a fifth of the iterations.
  double stop_standard_errors = 2.0;
  /// Exact shortcut of the scalar fan search (vectorised off or no AVX2) in the
  /// full-resolution Procrustes passes: a q point that
  /// looks up the same p pixel as in its last full fan test and has moved less than half the
  /// margin between that test's best and second-best triangle distance keeps its triangle
  /// (point-to-triangle distances are 1-Lipschitz), so only that triangle is evaluated. Same
  /// pairs, same result as off; off = every fan searched in every pass.
  bool fan_shortcut = true;
  /// Run each pass's lookup and fan search four q points at a time with AVX2 where the CPU
  /// has it (chosen at run time): the scalar code's operations without branches, so the same
  /// pairs and closest points up to the last bit of a dot product; every fan is searched, so
  /// fan_shortcut does not apply. Off = the scalar code.
  bool vectorised = true;
  /// Second start (beyond the thesis, for large translations): when the registration from
  /// the given initial estimate fails or ends with an RMS closest-point distance above this,
  /// it is run again, while no result is below this bound, from the same rotation translated
  /// so that the centroids of the two rigid parts coincide, with every row of q (paired with
  /// p's rigid part only) from the given and the centroid start, and from half and 1.5 times
  /// the centroid translation, and from the centroid start shifted 20 mm either way along each
  /// world axis (at most 12 starts); the lowest RMS is kept. Correct poses of
  /// the evaluation's maps end at 0.02-0.15 mm, the wrong ones at 1-4 mm. Noisy captures
  /// whose noise floor is above the bound pay for every start. 0 = one start only (mm).
  double restart_rms_mm = 0.5;
  /// Fewer correspondences than this in the rigid part is a failure, not a pose.
  int min_correspondences = 200;
  /// The pose must be observable: the smallest eigenvalue of the normalised point-to-plane
  /// constraint matrix over the largest must exceed this (planes and spheres fail it).
  double min_observability = 1e-4;

  Status Validate() const;
};

/// Outcome of one registration.
struct Registration {
  Eigen::Isometry3d transform = Eigen::Isometry3d::Identity();  ///< T_{p,q}, mm
  int iterations = 0;          ///< all levels (and starts that returned a pose) together
  size_t correspondences = 0;  ///< pairs fitted in the final iteration (after trimming)
  /// RMS closest-point distance of every pair of the final iteration (trimmed ones too), mm
  double rms_mm = 0;
  double observability = 0;  ///< see RegistrationOptions::min_observability
  /// C stopped changing, the energy stalled or the step fell within stop_standard_errors,
  /// before max_iterations.
  bool converged = false;
  bool set_unchanged = false;  ///< the thesis criterion itself ended the last level
  int starts = 1;              ///< initial estimates tried (RegistrationOptions::restart_rms_mm)
};

/// Displacement-map ICP with reusable ray tables and buffers (one per thread).
class MapRegistrar {
 public:
  MapRegistrar(const MapGeometry& geometry, const RegistrationOptions& options);
  ~MapRegistrar();
  MapRegistrar(MapRegistrar&&) noexcept;
  MapRegistrar& operator=(MapRegistrar&&) noexcept;

  const MapGeometry& geometry() const;
  const RegistrationOptions& options() const;

  /// Algorithm 2: ICP(D_p, D_q) -> T_{p,q}, starting from `initial`. Each iteration moves the
  /// ellipsoid of p into q's frame by the inverse of the current estimate (fig. 5.1b) and looks
  /// every rigid-part point of q up in p through it; the pair is the sub-pixel closest point on
  /// the 8 triangles around the pixel hit (fig. 5.2), the fit Procrustes (appendix A).
  /// Fails on mismatched sizes, invalid ellipsoids, too few measurements and unobservable
  /// (planar, spherical) surfaces.
  [[nodiscard]] Result<Registration> Register(
      const DisplacementMap& p, const Ellipsoid& ellipsoid_p, const DisplacementMap& q,
      const Ellipsoid& ellipsoid_q,
      const Eigen::Isometry3d& initial = Eigen::Isometry3d::Identity());

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// One-shot Algorithm 2 (builds a MapRegistrar).
[[nodiscard]] Result<Registration> RegisterMaps(
    const DisplacementMap& p, const Ellipsoid& ellipsoid_p, const DisplacementMap& q,
    const Ellipsoid& ellipsoid_q, const MapGeometry& geometry,
    const RegistrationOptions& options = {},
    const Eigen::Isometry3d& initial = Eigen::Isometry3d::Identity());

/// Options of the recursive registration (Algorithm 3).
struct SequenceRegistrationOptions {
  RegistrationOptions icp;
  /// Final direct ICP(D_0, T_{0,t}(D_t)) after the recursive product (Algorithm 3 line 5).
  bool direct_refinement = true;
  Status Validate() const { return icp.Validate(); }
};

/// Registration of a whole sequence to its first frame.
struct SequenceRegistration {
  std::vector<Eigen::Isometry3d> to_first;  ///< T_{0,t}; to_first[0] = identity
  std::vector<Registration> steps;          ///< ICP(D_{t-1}, D_t); steps[0] is empty
  std::vector<Registration> refinements;    ///< the direct refinements (or the steps' copies)
  /// Registered ellipsoids: the capture ellipsoid of frame t carried with the head,
  /// E_t = T_{0,t}^{-1}(E_0) so that D_t remapped onto E_t lines up with D_0 pixel by pixel.
  std::vector<Ellipsoid> ellipsoids;
};

/// Algorithm 3 over `maps[t]` measured on `ellipsoids[t]` (world frame). At least two frames.
[[nodiscard]] Result<SequenceRegistration> RegisterSequence(
    const std::vector<DisplacementMap>& maps, const std::vector<Ellipsoid>& ellipsoids,
    const MapGeometry& geometry, const SequenceRegistrationOptions& options = {});

/// Resamples the surface of `source` (measured on `from`) along the rays of `to`: the
/// registered displacement image of §5.1.1. Each ray is intersected with the bilinear surface
/// of the source map by a secant search; rays that miss it are left without a measurement.
[[nodiscard]] Result<DisplacementMap> RemapDisplacementMap(const DisplacementMap& source,
                                                           const Ellipsoid& from,
                                                           const Ellipsoid& to,
                                                           const MapGeometry& geometry);

/// RMS over the pixels valid in both maps (and with row < rows, all rows when rows <= 0) of
/// the distance between corresponding 3D points (fig. 5.11), each point expressed in its own
/// ellipsoid's frame: for two maps on one ellipsoid that is the world distance, for a map
/// remapped onto its registered ellipsoid it is the distance after registration. mm; fails
/// with no common pixel.
[[nodiscard]] Result<double> MapRmsDistance(const DisplacementMap& a, const Ellipsoid& ellipsoid_a,
                                            const DisplacementMap& b, const Ellipsoid& ellipsoid_b,
                                            const MapGeometry& geometry, int rows = 0);

/// Geodesic angle of R_a R_b^T (rad) and distance the point `centre` is moved apart by the two
/// transforms, |a(centre) - b(centre)| (mm): the rotational and translational pose errors.
double RotationError(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b);
double TranslationError(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b,
                        const Eigen::Vector3d& centre);

}  // namespace facecast
