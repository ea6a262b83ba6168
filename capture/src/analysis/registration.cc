// Displacement-map ICP (thesis Algorithm 2 and 3, fig. 5.1-5.2, appendix A).
//
// Frames used below. Map p's points are kept in p's ellipsoid frame ("p-local": origin at the
// centre, axes the unit ellipsoid axes). The estimate is held as S, the rigid map from q's
// world frame into p-local; S^-1 is p's ellipsoid placed in q's frame, i.e. p's ellipsoid
// moved by T^-1 (fig. 5.1b). Looking a q point up through it gives the pixel of p whose ray
// passes through it: no vertex of either map is ever transformed or resampled.
// T = [Frame(p) | c_p] * S at the end.
#include "facecast/capture/analysis/registration.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <string>

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>

#include "fan_search.h"
#include "map_rays.h"

namespace facecast {
namespace {

using analysis::AxisLengths;
using analysis::Frame;
using analysis::PixelLocator;
using analysis::RayTable;

// The 8-neighbour ring of fig. 5.2 in order around the centre; triangle k of the fan is
// (centre, ring[k], ring[k + 1]).
constexpr int kRing[8][2] = {{-1, -1}, {0, -1}, {1, -1}, {1, 0}, {1, 1}, {0, 1}, {-1, 1}, {-1, 0}};

// Sums for Procrustes, accumulated in one pass (points relative to fixed references).
struct PairSums {
  double n = 0;
  Eigen::Vector3d sx = Eigen::Vector3d::Zero(), sy = Eigen::Vector3d::Zero();
  Eigen::Matrix3d sxy = Eigen::Matrix3d::Zero();
  double sxx = 0, syy = 0, residual = 0;
  // Every pair found, including those left out of the fit by a distance bound.
  double all_n = 0, all_residual = 0;
};

// Registration parameters: rotation vector (rad) and translation (mm) of S about the q
// centroid.
struct State {
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
};

using Vector6 = Eigen::Matrix<double, 6, 1>;

// Parameters of s relative to a reference state: rotation vector of R R_ref^T times `scale`
// (so that both halves are in mm) and the translation change.
Vector6 Parameters(const State& s, const State& reference, double scale) {
  Vector6 v;
  const Eigen::AngleAxisd aa(s.rotation * reference.rotation.transpose());
  v.head<3>() = aa.axis() * aa.angle() * scale;
  v.tail<3>() = s.translation - reference.translation;
  return v;
}

State FromParameters(const Vector6& v, const State& reference, double scale) {
  State s;
  const Eigen::Vector3d r = v.head<3>() / scale;
  const double angle = r.norm();
  s.rotation = (angle > 0 ? Eigen::AngleAxisd(angle, r / angle).toRotationMatrix()
                          : Eigen::Matrix3d::Identity()) *
               reference.rotation;
  s.translation = reference.translation + v.tail<3>();
  return s;
}

// Anderson acceleration (type II, Walker & Ni 2011) of the fixed-point iteration
// theta <- G(theta) that one ICP iteration is; AA-ICP (Pavlov et al. 2018).
class Anderson {
 public:
  explicit Anderson(int depth) : depth_(depth) {}
  void Reset() {
    g_.clear();
    f_.clear();
  }
  Vector6 Step(const Vector6& theta, const Vector6& g) {
    g_.push_back(g);
    f_.push_back(g - theta);
    if (static_cast<int>(g_.size()) > depth_ + 1) {
      g_.erase(g_.begin());
      f_.erase(f_.begin());
    }
    const int n = static_cast<int>(g_.size()) - 1;
    if (n < 1) return g;
    Eigen::Matrix<double, 6, Eigen::Dynamic> df(6, n), dg(6, n);
    for (int k = 0; k < n; ++k) {
      df.col(k) = f_[k + 1] - f_[k];
      dg.col(k) = g_[k + 1] - g_[k];
    }
    const Eigen::VectorXd gamma = df.colPivHouseholderQr().solve(f_.back());
    if (!gamma.allFinite()) return g;
    return g - dg * gamma;
  }

 private:
  int depth_;
  std::vector<Vector6> g_, f_;
};

// Appendix A: the rotation and translation minimising sum |R x + t - y|^2, with the reflection
// guard (det = +1) the appendix leaves implicit. Also returns the mean squared residual.
State Procrustes(const PairSums& s, double* mse) {
  const Eigen::Vector3d mx = s.sx / s.n, my = s.sy / s.n;
  const Eigen::Matrix3d h = s.sxy - s.n * mx * my.transpose();  // sum (x - mx)(y - my)^T
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(h, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
  const double sign = (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0 ? -1.0 : 1.0;
  d(2, 2) = sign;
  State out;
  out.rotation = svd.matrixV() * d * svd.matrixU().transpose();
  out.translation = my - out.rotation * mx;
  const Eigen::Vector3d sv = svd.singularValues();
  const double cx = s.sxx - s.n * mx.squaredNorm(), cy = s.syy - s.n * my.squaredNorm();
  *mse = std::max(0.0, (cx + cy - 2 * (sv(0) + sv(1) + sign * sv(2))) / s.n);
  return out;
}

// Size of an ICP step in standard errors of the pose: the Mahalanobis norm of the step under
// the covariance sigma^2 H^-1 of the point-to-plane model, with H the normal matrix of the
// pairs and sigma^2 their mean squared distance (mm^2). `step` is in the Parameters() form
// (rotation vector times `scale` about the point `pivot`, mm; translation, mm); H's rows are
// about the p-local origin, hence the change of pivot.
double StepInStandardErrors(const Vector6& step, const Eigen::Vector3d& pivot, double scale,
                            const Eigen::Matrix<double, 6, 6>& normal_matrix, double mse) {
  Vector6 u;
  u.head<3>() = step.head<3>();
  u.tail<3>() = step.tail<3>() - (step.head<3>() / scale).cross(pivot);
  return std::sqrt(std::max(0.0, u.dot(normal_matrix * u)) / std::max(mse, 1e-12));
}

}  // namespace

Status RegistrationOptions::Validate() const {
  if (!(rigid_fraction > 0 && rigid_fraction <= 1))
    return InvalidArgument("rigid fraction must be in (0, 1]");
  if (max_iterations < 1 || max_iterations > 100000)
    return InvalidArgument("max iterations must be in 1..100000");
  if (acceleration_depth < 1 || acceleration_depth > 20)
    return InvalidArgument("acceleration depth must be in 1..20");
  if (coarse_levels < 0 || coarse_levels > 4) return InvalidArgument("coarse levels must be 0..4");
  if (!(max_pair_distance_mm >= 0)) return InvalidArgument("max pair distance must be >= 0 mm");
  if (!(trim_standard_deviations == 0 || trim_standard_deviations >= 1))
    return InvalidArgument("trim standard deviations must be 0 (off) or >= 1");
  if (!(max_changed_fraction >= 0 && max_changed_fraction < 1))
    return InvalidArgument("max changed fraction must be in [0, 1)");
  if (!(min_rotation_step_rad > 0) || !(min_translation_step_mm > 0) ||
      !(coarse_tolerance_factor >= 1))
    return InvalidArgument("convergence steps must be positive");
  if (!(stall_fraction >= 0 && stall_fraction < 1) || stall_iterations < 2)
    return InvalidArgument("stall fraction must be in [0, 1) and stall iterations >= 2");
  if (min_correspondences < 6) return InvalidArgument("min correspondences must be >= 6");
  if (!(min_observability >= 0 && min_observability < 1))
    return InvalidArgument("min observability must be in [0, 1)");
  if (!(restart_rms_mm >= 0)) return InvalidArgument("restart RMS must be >= 0 mm");
  if (!(stop_standard_errors >= 0)) return InvalidArgument("stop standard errors must be >= 0");
  return Status::Ok();
}

struct MapRegistrar::Impl {
  MapGeometry geometry;
  RegistrationOptions options;
  RayTable rays_p, rays_q;
  // p-local points of p's rigid rows and the ring row below them (zero where invalid).
  std::vector<Eigen::Vector3d> zp;
  std::vector<uint8_t> valid_p, padded_valid;
  // Bit t set: fan triangle t of fig. 5.2 around the pixel has all three vertices measured.
  std::vector<uint8_t> ring_valid;
  int ring_offset[8] = {0, 0, 0, 0, 0, 0, 0, 0};
  std::vector<Eigen::Vector3d> xq;  // q world points of the rigid part, minus their centroid
  // Per q point: the coarsest level whose grid holds it (trailing zero bits of i | j, <= 7).
  std::vector<uint8_t> q_level;
  std::vector<int32_t> keys, previous_keys;
  // The q points of the level being run (indices into xq); with the vectorised search also
  // as three coordinate arrays.
  std::vector<int> level_points;
  std::vector<double> level_x, level_y, level_z;
  // Exact shortcut of the fan search between passes: the fan triangle closest to a point
  // stays the closest while the point moves less than half the margin between the best and
  // the second-best triangle distance (point-to-set distances are 1-Lipschitz). Indexed by
  // q point; `centre` -1 = nothing cached.
  struct Cached {
    Eigen::Vector3d z = Eigen::Vector3d::Zero();  // p-local position at the full fan test
    double margin2 = 0;                           // (second - best distance)^2 / 4, mm^2
    int centre = -1;
    int triangle = -1;
  };
  std::vector<Cached> cache;
  // The vectorised search (options.vectorised on a CPU with AVX2): p's vertices as three
  // arrays, and what the kernel found per point.
  bool vectorised = false;
  std::vector<double> zp_x, zp_y, zp_z, found_d2;
  std::vector<int32_t> found_key;
  analysis::FanSearchMap fan_map;
  // Squared closest-point distances of the last pass's pairs (for the robust scale).
  std::vector<double> pair_d2;

  // Robust variance of the last pass's pair distances: median(d^2) / 0.4549, the median of
  // chi-square with one degree of freedom (the distances are along the surface normal).
  double RobustVariance() {
    if (pair_d2.empty()) return std::numeric_limits<double>::infinity();
    auto middle = pair_d2.begin() + static_cast<ptrdiff_t>(pair_d2.size() / 2);
    std::nth_element(pair_d2.begin(), middle, pair_d2.end());
    return *middle / 0.45494;
  }

  // The q points on level `level`'s grid (every 2^level-th pixel in both directions).
  void SelectLevel(int level) {
    level_points.clear();
    for (size_t k = 0; k < xq.size(); ++k)
      if (q_level[k] >= level) level_points.push_back(static_cast<int>(k));
    if (!vectorised) return;
    const size_t n = level_points.size();
    level_x.resize(n), level_y.resize(n), level_z.resize(n);
    for (size_t k = 0; k < n; ++k) {
      const Eigen::Vector3d& x = xq[level_points[k]];
      level_x[k] = x.x(), level_y[k] = x.y(), level_z[k] = x.z();
    }
  }

  // One lookup-and-closest-point pass (Algorithm 2 line 5) over the level's points at state
  // s; pairs farther apart than sqrt(trim_d2) mm (and max_pair_distance_mm) stay out of the
  // sums. keys[k] = p pixel * 8 + fan triangle, or -1 when level point k has no partner.
  void Correspond(const State& s, PairSums* sums, Eigen::Matrix<double, 6, 6>* constraints,
                  double scale, Vector6* plane_rhs = nullptr,
                  double trim_d2 = std::numeric_limits<double>::infinity()) {
    const std::vector<int>& points = level_points;
    const int w = geometry.width;
    const int rigid_rows = std::max(1, static_cast<int>(options.rigid_fraction * geometry.height));
    const PixelLocator locate(geometry, rays_p.lengths);
    const double max_d2 =
        std::min(trim_d2, options.max_pair_distance_mm > 0
                              ? options.max_pair_distance_mm * options.max_pair_distance_mm
                              : std::numeric_limits<double>::infinity());
    if (vectorised) return CorrespondVectorised(s, sums, constraints, scale, plane_rhs, max_d2);
    const double inverse_scale = 1 / scale;
    keys.assign(points.size(), -1);
    pair_d2.clear();
    for (size_t k = 0; k < points.size(); ++k) {
      const Eigen::Vector3d& x = xq[points[k]];
      const Eigen::Vector3d z = s.rotation * x + s.translation;
      double column, row;
      if (!locate.Locate(z, &column, &row)) continue;
      const long ci = static_cast<long>(std::floor(column + 0.5));
      const long cj = static_cast<long>(std::floor(row + 0.5));
      if (ci < 0 || ci >= w || cj < 0 || cj >= rigid_rows) continue;
      const int centre = static_cast<int>(cj) * w + static_cast<int>(ci);
      if (!valid_p[centre]) continue;
      const uint8_t ring_mask = ring_valid[centre];
      if (!ring_mask) continue;
      // The fan of fig. 5.2 shares the centre vertex a: with e_r = ring_r - a and
      // ap = z - a every dot product Ericson's closest-point test needs is one of
      // e_r . ap, |e_r|^2 and e_r . e_{r+1}, computed once per point.
      const Eigen::Vector3d& a = zp[centre];
      const Eigen::Vector3d ap = z - a;
      const double ap2 = ap.squaredNorm();
      Eigen::Vector3d e[8];
      double dot[8], norm2[8];
      Cached* cached = constraints || !options.fan_shortcut ? nullptr : &cache[points[k]];
      const bool reuse =
          cached && cached->centre == centre && (z - cached->z).squaredNorm() < cached->margin2;
      const uint8_t search_mask = reuse ? static_cast<uint8_t>(1u << cached->triangle) : ring_mask;
      const uint8_t ring_needed =
          reuse ? static_cast<uint8_t>((1u << cached->triangle) |
                                       (1u << ((cached->triangle + 1) & 7)))
                : static_cast<uint8_t>(ring_mask | (ring_mask << 1) | (ring_mask >> 7));
      for (int r = 0; r < 8; ++r) {
        if (!(ring_needed & (1u << r))) continue;
        e[r] = zp[centre + ring_offset[r]] - a;
        dot[r] = e[r].dot(ap);
        norm2[r] = e[r].squaredNorm();
      }
      double best = std::numeric_limits<double>::infinity(), best_v = 0, best_w = 0;
      double second = std::numeric_limits<double>::infinity();
      int best_triangle = -1;
      for (int t = 0; t < 8; ++t) {
        if (!(search_mask & (1u << t))) continue;  // triangle t needs ring t and t + 1
        const int c = (t + 1) & 7;
        const double d1 = dot[t], d2 = dot[c], nb = norm2[t], nc = norm2[c];
        const double bc = e[t].dot(e[c]);
        double v, wt;
        const double d3 = d1 - nb, d4 = d2 - bc, d5 = d1 - bc, d6 = d2 - nc;
        const double vc = d1 * d4 - d3 * d2, vb = d5 * d2 - d1 * d6, va = d3 * d6 - d5 * d4;
        if (d1 <= 0 && d2 <= 0) {
          v = 0, wt = 0;
        } else if (d3 >= 0 && d4 <= d3) {
          v = 1, wt = 0;
        } else if (vc <= 0 && d1 >= 0 && d3 <= 0) {
          v = d1 / (d1 - d3), wt = 0;
        } else if (d6 >= 0 && d5 <= d6) {
          v = 0, wt = 1;
        } else if (vb <= 0 && d2 >= 0 && d6 <= 0) {
          v = 0, wt = d2 / (d2 - d6);
        } else if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
          wt = (d4 - d3) / ((d4 - d3) + (d5 - d6));
          v = 1 - wt;
        } else {
          const double denom = 1.0 / (va + vb + vc);
          v = vb * denom, wt = vc * denom;
        }
        const double d2sum =
            ap2 - 2 * (v * d1 + wt * d2) + v * v * nb + 2 * v * wt * bc + wt * wt * nc;
        if (d2sum < best) {
          second = best;
          best = d2sum;
          best_v = v;
          best_w = wt;
          best_triangle = t;
        } else if (d2sum < second) {
          second = d2sum;
        }
      }
      best = std::max(best, 0.0);
      if (best_triangle < 0) continue;
      if (cached && !reuse) {
        // Half the margin between the best and second-best triangle, squared: how far the
        // point may move before another triangle of this fan could be the closest.
        const double margin = 0.5 * (std::sqrt(std::max(second, 0.0)) - std::sqrt(best));
        cached->z = z;
        cached->centre = centre;
        cached->triangle = best_triangle;
        cached->margin2 = std::isfinite(margin) && margin > 0 ? margin * margin : 0;
      }
      const Eigen::Vector3d closest =
          a + best_v * e[best_triangle] + best_w * e[(best_triangle + 1) & 7];
      if (AddPair(x, z, closest, best, centre * 8 + best_triangle, max_d2, sums, constraints,
                  inverse_scale, plane_rhs))
        keys[k] = centre * 8 + best_triangle;
    }
  }

  // The same pass four points at a time (fan_search.h): lookup and fan search vectorised,
  // then the sums in point order.
  void CorrespondVectorised(const State& s, PairSums* sums,
                            Eigen::Matrix<double, 6, 6>* constraints, double scale,
                            Vector6* plane_rhs, double max_d2) {
    const size_t n = level_points.size();
    found_d2.resize(n);
    found_key.resize(n);
    double rotation[9], translation[3];
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) rotation[r * 3 + c] = s.rotation(r, c);
      translation[r] = s.translation(r);
    }
    analysis::FanSearchSums found;
    analysis::FanSearchPlane plane;
    plane.inverse_scale = 1 / scale;
    analysis::FanSearchAvx2(fan_map, rotation, translation, level_x.data(), level_y.data(),
                            level_z.data(), n, max_d2, {found_key.data(), found_d2.data()}, &found,
                            constraints ? &plane : nullptr);
    if (constraints) {
      int entry = 0;
      for (int i = 0; i < 6; ++i)
        for (int j = i; j < 6; ++j, ++entry) {
          (*constraints)(i, j) += plane.normal_matrix[entry];
          if (j != i) (*constraints)(j, i) += plane.normal_matrix[entry];
        }
      if (plane_rhs)
        for (int i = 0; i < 6; ++i) (*plane_rhs)(i) += plane.rhs[i];
    }
    sums->n += found.n;
    for (int i = 0; i < 3; ++i) {
      sums->sx(i) += found.sx[i];
      sums->sy(i) += found.sy[i];
      for (int j = 0; j < 3; ++j) sums->sxy(i, j) += found.sxy[3 * i + j];
    }
    sums->sxx += found.sxx;
    sums->syy += found.syy;
    sums->residual += found.residual;
    sums->all_n += found.all_n;
    sums->all_residual += found.all_residual;
    keys.assign(n, -1);
    pair_d2.clear();
    for (size_t k = 0; k < n; ++k) {
      if (found_key[k] < 0) continue;
      pair_d2.push_back(found_d2[k]);
      if (found_d2[k] <= max_d2) keys[k] = found_key[k];
    }
  }

  // Adds the pair (q point x, at z p-local; its closest point on fan triangle `key` & 7 of
  // p pixel `key` >> 3, squared distance d2) to the sums unless it is farther than max_d2;
  // true when it was fitted.
  bool AddPair(const Eigen::Vector3d& x, const Eigen::Vector3d& z, const Eigen::Vector3d& closest,
               double d2, int key, double max_d2, PairSums* sums,
               Eigen::Matrix<double, 6, 6>* constraints, double inverse_scale, Vector6* plane_rhs) {
    pair_d2.push_back(d2);
    sums->all_n += 1;
    sums->all_residual += d2;
    if (d2 > max_d2) return false;
    sums->n += 1;
    sums->sx += x;
    sums->sy += closest;
    sums->sxy.noalias() += x * closest.transpose();
    sums->sxx += x.squaredNorm();
    sums->syy += closest.squaredNorm();
    sums->residual += d2;
    if (constraints) AddConstraint(z, closest, key, inverse_scale, constraints, plane_rhs);
    return true;
  }

  // The point-to-plane row of a fitted pair (z p-local, its closest point on fan triangle
  // `key` & 7 of p pixel `key` >> 3): the normal matrix and, when asked, the right-hand side.
  void AddConstraint(const Eigen::Vector3d& z, const Eigen::Vector3d& closest, int key,
                     double inverse_scale, Eigen::Matrix<double, 6, 6>* constraints,
                     Vector6* plane_rhs) const {
    // Central-difference normal of the 3x3 neighbourhood where it exists (smoother than one
    // triangle's under fine skin relief), else the triangle's.
    const int centre = key >> 3, triangle = key & 7;
    const uint8_t ring_mask = ring_valid[centre];
    const Eigen::Vector3d& a = zp[centre];
    auto edge = [&](int r) -> Eigen::Vector3d { return zp[centre + ring_offset[r]] - a; };
    Eigen::Vector3d normal;
    if ((ring_mask & 0x0c) && (ring_mask & 0xc0) && (ring_mask & 0x30) && (ring_mask & 0x03))
      normal = (edge(3) - edge(7)).cross(edge(5) - edge(1));
    else
      normal = edge(triangle).cross(edge((triangle + 1) & 7));
    normal.normalize();
    Eigen::Matrix<double, 6, 1> row6;
    row6.head<3>() = (closest * inverse_scale).cross(normal);
    row6.tail<3>() = normal;
    constraints->noalias() += row6 * row6.transpose();
    if (plane_rhs) plane_rhs->noalias() += row6 * (z - closest).dot(normal);
  }
};

MapRegistrar::MapRegistrar(const MapGeometry& geometry, const RegistrationOptions& options)
    : impl_(std::make_unique<Impl>()) {
  impl_->geometry = geometry;
  impl_->options = options;
}
MapRegistrar::~MapRegistrar() = default;
MapRegistrar::MapRegistrar(MapRegistrar&&) noexcept = default;
MapRegistrar& MapRegistrar::operator=(MapRegistrar&&) noexcept = default;
const MapGeometry& MapRegistrar::geometry() const { return impl_->geometry; }
const RegistrationOptions& MapRegistrar::options() const { return impl_->options; }

Result<Registration> MapRegistrar::Register(const DisplacementMap& p, const Ellipsoid& ellipsoid_p,
                                            const DisplacementMap& q, const Ellipsoid& ellipsoid_q,
                                            const Eigen::Isometry3d& initial) {
  Impl& m = *impl_;
  const RegistrationOptions& o = m.options;
  FACECAST_RETURN_IF_ERROR(o.Validate());
  FACECAST_RETURN_IF_ERROR(m.geometry.Validate());
  FACECAST_RETURN_IF_ERROR(ellipsoid_p.Validate().WithContext("ellipsoid of p"));
  FACECAST_RETURN_IF_ERROR(ellipsoid_q.Validate().WithContext("ellipsoid of q"));
  const int w = m.geometry.width, h = m.geometry.height;
  const size_t pixels = static_cast<size_t>(w) * h;
  for (const DisplacementMap* map : {&p, &q})
    if (map->width != w || map->height != h || map->distance_mm.size() != pixels ||
        map->mask.size() != pixels)
      return InvalidArgument("displacement map size differs from the map geometry");
  if (!initial.matrix().allFinite()) return InvalidArgument("initial transform is not finite");

  // Map p in its own ellipsoid frame.
  m.rays_p.Build(m.geometry, AxisLengths(ellipsoid_p));
  m.rays_q.Build(m.geometry, AxisLengths(ellipsoid_q));
  // Only the rigid rows of p (and the ring row below them) are ever looked at.
  const int rigid_rows = std::max(1, static_cast<int>(o.rigid_fraction * h));
  const int p_rows = std::min(h, rigid_rows + 1);
  const size_t p_pixels = static_cast<size_t>(p_rows) * w;
  m.zp.resize(p_pixels);  // every entry is written below
  m.valid_p.resize(p_pixels);
  for (size_t k = 0; k < p_pixels; ++k) {
    const bool valid = p.mask[k] && std::isfinite(p.distance_mm[k]) && p.distance_mm[k] > 0;
    m.valid_p[k] = valid;
    m.zp[k] =
        valid ? Eigen::Vector3d(m.rays_p.local[k] * p.distance_mm[k]) : Eigen::Vector3d::Zero();
  }
  // Fan triangles with three measured vertices, from p's validity in a frame one pixel wider
  // on every side (zeros outside the map), so that no neighbour needs a bounds check.
  const int pw = w + 2;
  m.padded_valid.assign(static_cast<size_t>(p_rows + 2) * pw, 0);
  for (int j = 0; j < p_rows; ++j)
    std::copy_n(m.valid_p.begin() + static_cast<ptrdiff_t>(j) * w, w,
                m.padded_valid.begin() + static_cast<ptrdiff_t>(j + 1) * pw + 1);
  int padded_offset[8];
  for (int r = 0; r < 8; ++r) {
    m.ring_offset[r] = kRing[r][1] * w + kRing[r][0];
    padded_offset[r] = kRing[r][1] * pw + kRing[r][0];
  }
  m.ring_valid.assign(static_cast<size_t>(rigid_rows) * w, 0);
  for (int j = 0; j < rigid_rows; ++j)
    for (int i = 0; i < w; ++i) {
      const size_t k = static_cast<size_t>(j) * w + i;
      if (!m.valid_p[k]) continue;
      const uint8_t* centre = &m.padded_valid[static_cast<size_t>(j + 1) * pw + i + 1];
      unsigned ring = 0;
      for (int r = 0; r < 8; ++r) ring |= static_cast<unsigned>(centre[padded_offset[r]]) << r;
      // Triangle t needs ring vertices t and t + 1.
      m.ring_valid[k] = static_cast<uint8_t>(ring & ((ring >> 1) | (ring << 7)));
    }
  m.vectorised = o.vectorised && analysis::HaveFanSearchAvx2();
  if (m.vectorised) {
    m.zp_x.resize(p_pixels);
    m.zp_y.resize(p_pixels);
    m.zp_z.resize(p_pixels);
    for (size_t k = 0; k < p_pixels; ++k)
      m.zp_x[k] = m.zp[k].x(), m.zp_y[k] = m.zp[k].y(), m.zp_z[k] = m.zp[k].z();
    analysis::FanSearchMap& f = m.fan_map;
    f.x = m.zp_x.data(), f.y = m.zp_y.data(), f.z = m.zp_z.data();
    f.valid = m.valid_p.data(), f.ring_valid = m.ring_valid.data();
    f.width = w, f.rigid_rows = rigid_rows;
    std::copy_n(m.ring_offset, 8, f.ring_offset);
    f.locate = PixelLocator(m.geometry, m.rays_p.lengths);
  }
  // The rigid part of q in world coordinates, relative to its centroid: rows [0, q_rows).
  const Eigen::Matrix3d frame_q = Frame(ellipsoid_q);
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  double scale = 1;
  auto build_q = [&](int q_rows) {
    m.xq.clear();
    m.q_level.clear();
    for (int j = 0; j < q_rows; ++j)
      for (int i = 0; i < w; ++i) {
        const size_t k = static_cast<size_t>(j) * w + i;
        if (!q.mask[k] || !std::isfinite(q.distance_mm[k]) || !(q.distance_mm[k] > 0)) continue;
        m.xq.push_back(ellipsoid_q.centre + frame_q * (m.rays_q.local[k] * q.distance_mm[k]));
        m.q_level.push_back(
            static_cast<uint8_t>(__builtin_ctz(static_cast<unsigned>(i | j | 128))));
      }
    if (m.xq.empty()) return;
    centroid = Eigen::Vector3d::Zero();
    for (const Eigen::Vector3d& x : m.xq) centroid += x;
    centroid /= static_cast<double>(m.xq.size());
    scale = 0;
    for (Eigen::Vector3d& x : m.xq) {
      x -= centroid;
      scale += x.squaredNorm();
    }
    scale = std::max(1.0, std::sqrt(scale / m.xq.size()));
  };
  build_q(rigid_rows);
  if (m.xq.size() < static_cast<size_t>(o.min_correspondences))
    return InvalidData("too few measurements in the rigid part of q (" +
                       std::to_string(m.xq.size()) + ")");
  size_t valid_p_rigid = 0;
  for (size_t k = 0; k < static_cast<size_t>(rigid_rows) * w; ++k) valid_p_rigid += m.valid_p[k];
  if (valid_p_rigid < static_cast<size_t>(o.min_correspondences))
    return InvalidData("too few measurements in the rigid part of p (" +
                       std::to_string(valid_p_rigid) + ")");

  const Eigen::Matrix3d frame_p = Frame(ellipsoid_p);
  auto solve = [&](const Eigen::Isometry3d& start) -> Result<Registration> {
    m.cache.assign(m.xq.size(), Impl::Cached{});
    // S = p-local <- q world, held about the q centroid: z = R (x - centroid) + t.
    State state;
    state.rotation = frame_p.transpose() * start.linear();
    state.translation = frame_p.transpose() * (start * centroid - ellipsoid_p.centre);

    Registration out;
    PairSums final_sums;  // the last full-resolution iteration
    // Point-to-plane normal matrix of the last linearised step and its pair count: the
    // information of the pose estimate (covariance sigma^2 H^-1) for the noise stop, and its
    // observability.
    Eigen::Matrix<double, 6, 6> information = Eigen::Matrix<double, 6, 6>::Zero();
    double information_pairs = 0;
    // Trimming starts with the level after the first one run (whose untrimmed pairs keep
    // the basin of convergence of large motions; trimming there cost the procedural head 15
    // degrees of it). Each level's bound comes from the previous level's last pass and stays
    // fixed, so that the level minimises one objective (the truncated squared distance).
    bool first_level = true;
    for (int level = o.coarse_levels; level >= 0; --level) {
      m.SelectLevel(level);
      if (level > 0 && m.level_points.size() < static_cast<size_t>(o.min_correspondences) * 2)
        continue;  // too sparse to be worth a coarse level
      m.previous_keys.clear();
      const bool trim_level = !first_level && o.trim_standard_deviations > 0;
      first_level = false;
      const double trim_d2 =
          trim_level ? o.trim_standard_deviations * o.trim_standard_deviations * m.RobustVariance()
                     : std::numeric_limits<double>::infinity();
      // theta: parameters relative to the state this level starts from.
      const State reference = state;
      Anderson anderson(o.acceleration_depth);
      Vector6 theta = Vector6::Zero(), plain = Vector6::Zero();
      double accepted_energy = std::numeric_limits<double>::infinity();
      bool accelerated = false, level_converged = false, level_stalled = false,
           level_within_noise = false;
      double best_energy = std::numeric_limits<double>::infinity();
      int best_iteration = 0;
      for (int iteration = 0; iteration < o.max_iterations; ++iteration) {
        state = FromParameters(theta, reference, scale);
        PairSums sums;
        const bool plane = level > 0 && o.coarse_point_to_plane;
        Eigen::Matrix<double, 6, 6> normal_matrix = Eigen::Matrix<double, 6, 6>::Zero();
        Vector6 rhs = Vector6::Zero();
        m.Correspond(state, &sums, plane ? &normal_matrix : nullptr, scale, plane ? &rhs : nullptr,
                     trim_d2);
        ++out.iterations;
        if (sums.n < o.min_correspondences)
          return InvalidData("registration lost the overlap: " +
                             std::to_string(static_cast<int>(sums.n)) + " correspondences");
        const double energy = sums.residual / sums.n;
        // The level's objective: mean squared distance, truncated at the trimming bound.
        const double objective =
            trim_level ? (sums.residual + (sums.all_n - sums.n) * trim_d2) / sums.all_n : energy;
        if (level == 0) final_sums = sums;
        if (accelerated && objective > accepted_energy) {
          // The extrapolated estimate did worse than plain ICP would have: fall back to it.
          anderson.Reset();
          accelerated = false;
          theta = plain;
          continue;
        }
        accepted_energy = objective;
        // Stall: at the noise floor the discrete triangle choices make the estimate cycle with
        // a tiny amplitude instead of settling; stop when the best energy has not dropped by
        // stall_fraction over stall_iterations iterations.
        if (objective < best_energy * (1 - o.stall_fraction)) {
          best_energy = objective;
          best_iteration = iteration;
        } else if (iteration - best_iteration >= o.stall_iterations) {
          level_stalled = true;
          break;
        }
        double mse = 0;
        State fitted;
        if (plane) {
          // Linearised point-to-plane step (Chen & Medioni) on the same pairs.
          const Vector6 u = normal_matrix.ldlt().solve(-rhs);
          if (!u.allFinite())
            return InvalidData("the rigid part of the surface does not determine a pose");
          const Eigen::Vector3d omega = u.head<3>() / scale;
          const double angle = omega.norm();
          const Eigen::Matrix3d turn =
              angle > 0 ? Eigen::AngleAxisd(angle, omega / angle).toRotationMatrix()
                        : Eigen::Matrix3d::Identity();
          fitted.rotation = turn * state.rotation;
          fitted.translation = turn * state.translation + u.tail<3>();
        } else {
          fitted = Procrustes(sums, &mse);
        }
        if (plane) {
          information = normal_matrix;
          information_pairs = sums.n;
        }
        const Vector6 g = Parameters(fitted, reference, scale);
        const Vector6 step = g - theta;
        size_t changed = 0;
        if (m.previous_keys.size() == m.keys.size()) {
          for (size_t k = 0; k < m.keys.size(); ++k) changed += m.keys[k] != m.previous_keys[k];
        } else {
          changed = m.keys.size();
        }
        std::swap(m.previous_keys, m.keys);
        const bool same_set = changed <= o.max_changed_fraction * m.previous_keys.size();
        const double loosen = level > 0 ? o.coarse_tolerance_factor : 1.0;
        const bool small_step = step.head<3>().norm() / scale < o.min_rotation_step_rad * loosen &&
                                step.tail<3>().norm() < o.min_translation_step_mm * loosen;
        if (same_set && small_step) {
          state = FromParameters(g, reference, scale);
          level_converged = true;
          break;
        }
        if (o.stop_standard_errors > 0 && information_pairs > 0 &&
            StepInStandardErrors(step, state.translation, scale,
                                 information * (sums.n / information_pairs),
                                 energy) < o.stop_standard_errors) {
          state = FromParameters(g, reference, scale);
          level_within_noise = true;
          break;
        }
        plain = g;
        theta = o.accelerate ? anderson.Step(theta, g) : g;
        accelerated = theta != g;
      }
      // At the iteration cap the last plain fit is the estimate (it was computed but, with no
      // pass left to evaluate it, not yet taken).
      if (!level_converged && !level_stalled && !level_within_noise)
        state = FromParameters(plain, reference, scale);
      if (level == 0) {
        out.set_unchanged = level_converged;
        out.converged = level_converged || level_stalled || level_within_noise;
      }
    }

    if (final_sums.n < o.min_correspondences)
      return InvalidData("registration ended with " +
                         std::to_string(static_cast<int>(final_sums.n)) + " correspondences");
    out.correspondences = static_cast<size_t>(final_sums.n);
    out.rms_mm = std::sqrt(final_sums.all_residual / final_sums.all_n);
    // Observability: from the last linearised step's normal matrix where the coarse levels
    // left one (at most a few standard errors from the final pose), else from a pass at the
    // estimate over every other pixel (a quarter of the work; the matrix is an average).
    Eigen::Matrix<double, 6, 6> constraints = information;
    double constraint_pairs = information_pairs;
    if (constraint_pairs <= 0) {
      PairSums sums;
      constraints.setZero();
      m.SelectLevel(1);
      if (m.level_points.size() < static_cast<size_t>(o.min_correspondences)) m.SelectLevel(0);
      m.Correspond(state, &sums, &constraints, scale);
      if (sums.n < o.min_correspondences / 4.0)
        return InvalidData("registration ended with " + std::to_string(static_cast<int>(sums.n)) +
                           " correspondences in its final pass");
      constraint_pairs = sums.n;
    }
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> eigen(constraints /
                                                                           constraint_pairs);
    const double largest = eigen.eigenvalues()(5);
    out.observability = largest > 0 ? std::max(0.0, eigen.eigenvalues()(0)) / largest : 0;
    if (!(out.observability >= o.min_observability))
      return InvalidData(
          "the rigid part of the surface does not determine a pose (planar or "
          "spherical; observability " +
          std::to_string(out.observability) + ")");
    // T = [frame_p | c_p] * S * translate(-centroid).
    Eigen::Isometry3d s = Eigen::Isometry3d::Identity();
    s.linear() = state.rotation;
    s.translation() = state.translation - state.rotation * centroid;
    Eigen::Isometry3d to_world = Eigen::Isometry3d::Identity();
    to_world.linear() = frame_p;
    to_world.translation() = ellipsoid_p.centre;
    out.transform = to_world * s;
    if (!out.transform.matrix().allFinite())
      return Internal("registration produced a non-finite pose");
    return out;
  };

  Result<Registration> first = solve(initial);
  if (o.restart_rms_mm <= 0 || (first.ok() && first->rms_mm <= o.restart_rms_mm)) return first;
  // Further starts (beyond the thesis), for large translations: a translation moves part of
  // p's rigid region into other rows of q (the maps see a front-only face from a displaced
  // centre), and ICP from the given start can settle on a shifted pose (an RMS of mm instead
  // of the noise floor) or lose the overlap. Tried: the same rotation translated so that the
  // centroids of the two rigid parts coincide; then every row of q (still paired only with
  // p's rigid part, so q's mouth and jaw find no partner at the right pose) from the given
  // start and from the centroid start; then half and 1.5 times the centroid translation; then
  // the centroid start shifted by 20 mm along each axis.
  // Each start is tried only while no result is below restart_rms_mm; the lowest RMS is kept.
  Eigen::Vector3d centroid_p = Eigen::Vector3d::Zero();
  double count_p = 0;
  for (size_t k = 0; k < static_cast<size_t>(rigid_rows) * w; ++k)
    if (m.valid_p[k]) {
      centroid_p += m.zp[k];
      count_p += 1;
    }
  centroid_p = ellipsoid_p.centre + frame_p * (centroid_p / count_p);
  Eigen::Isometry3d centred = initial;
  centred.translation() += centroid_p - initial * centroid;
  int iterations = first.ok() ? first->iterations : 0, starts = 1;
  Result<Registration> best = std::move(first);
  auto consider = [&](const Eigen::Isometry3d& start) {
    Result<Registration> r = solve(start);
    ++starts;
    if (!r.ok()) return;
    iterations += r->iterations;
    if (!best.ok() || r->rms_mm < best->rms_mm) best = std::move(r);
  };
  consider(centred);
  if (!(best.ok() && best->rms_mm <= o.restart_rms_mm)) {
    build_q(h);
    if (m.xq.size() >= static_cast<size_t>(o.min_correspondences)) {
      consider(initial);
      if (!(best.ok() && best->rms_mm <= o.restart_rms_mm)) consider(centred);
    }
  }
  for (double f : {0.5, 1.5}) {
    if (best.ok() && best->rms_mm <= o.restart_rms_mm) break;
    Eigen::Isometry3d partial = initial;
    partial.translation() += f * (centred.translation() - initial.translation());
    consider(partial);
  }
  // Last, the centroid start moved 20 mm either way along each world axis: the centroid
  // shift is biased by the partial overlap, and on the shared faces some 50 mm trials lie
  // outside the basin of every start above.
  constexpr double kStartOffsetMm = 20;
  for (int axis = 0; axis < 6; ++axis) {
    if (best.ok() && best->rms_mm <= o.restart_rms_mm) break;
    Eigen::Isometry3d shifted = centred;
    shifted.translation()(axis / 2) += axis % 2 ? -kStartOffsetMm : kStartOffsetMm;
    consider(shifted);
  }
  if (best.ok()) {
    best->iterations = iterations;
    best->starts = starts;
  }
  return best;
}

Result<Registration> RegisterMaps(const DisplacementMap& p, const Ellipsoid& ellipsoid_p,
                                  const DisplacementMap& q, const Ellipsoid& ellipsoid_q,
                                  const MapGeometry& geometry, const RegistrationOptions& options,
                                  const Eigen::Isometry3d& initial) {
  MapRegistrar registrar(geometry, options);
  return registrar.Register(p, ellipsoid_p, q, ellipsoid_q, initial);
}

Result<DisplacementMap> RemapDisplacementMap(const DisplacementMap& source, const Ellipsoid& from,
                                             const Ellipsoid& to, const MapGeometry& geometry) {
  FACECAST_RETURN_IF_ERROR(geometry.Validate());
  FACECAST_RETURN_IF_ERROR(from.Validate());
  FACECAST_RETURN_IF_ERROR(to.Validate());
  const int w = geometry.width, h = geometry.height;
  const size_t pixels = static_cast<size_t>(w) * h;
  if (source.width != w || source.height != h || source.distance_mm.size() != pixels ||
      source.mask.size() != pixels)
    return InvalidArgument("displacement map size differs from the map geometry");
  RayTable rays_to;
  rays_to.Build(geometry, AxisLengths(to));
  const PixelLocator locate(geometry, AxisLengths(from));
  const Eigen::Matrix3d frame_from_t = Frame(from).transpose();
  const Eigen::Matrix3d frame_to = Frame(to);
  // Source surface radius along the ray through local point z (bilinear in the map).
  auto surface = [&](const Eigen::Vector3d& z, double* radius) {
    double column, row;
    if (!locate.Locate(z, &column, &row)) return false;
    const double fi = std::floor(column), fj = std::floor(row);
    const int i0 = static_cast<int>(fi), j0 = static_cast<int>(fj);
    if (i0 < 0 || j0 < 0 || i0 + 1 >= w || j0 + 1 >= h) return false;
    const size_t k = static_cast<size_t>(j0) * w + i0;
    if (!source.mask[k] || !source.mask[k + 1] || !source.mask[k + w] || !source.mask[k + w + 1])
      return false;
    const double a = column - fi, b = row - fj;
    *radius = (1 - b) * ((1 - a) * source.distance_mm[k] + a * source.distance_mm[k + 1]) +
              b * ((1 - a) * source.distance_mm[k + w] + a * source.distance_mm[k + w + 1]);
    return true;
  };
  // The source map's radius is measured along its own (non-radial for alpha != 1) rays, so
  // the signed gap is taken along them: |z| in source rays equals D at the located pixel.
  DisplacementMap out(w, h);
  const Eigen::Vector3d offset = frame_from_t * (to.centre - from.centre);
  for (size_t k = 0; k < pixels; ++k) {
    const Eigen::Vector3d u = frame_from_t * (frame_to * rays_to.local[k]);
    auto gap = [&](double s, double* g) {
      const Eigen::Vector3d z = offset + s * u;
      double radius;
      if (!surface(z, &radius)) return false;
      *g = z.norm() - radius;
      return true;
    };
    double r0;
    if (!surface(u, &r0)) continue;
    double s0 = std::max(1.0, r0 - offset.dot(u)), g0;
    if (!gap(s0, &g0)) continue;
    double s1 = s0 + 1.0, g1;
    if (!gap(s1, &g1)) continue;
    bool found = false;
    for (int iteration = 0; iteration < 20; ++iteration) {
      if (std::abs(g1) < 1e-7) {
        found = true;
        break;
      }
      const double slope = (g1 - g0) / (s1 - s0);
      if (!(std::abs(slope) > 1e-9)) break;
      const double s2 = std::clamp(s1 - g1 / slope, s1 - 50.0, s1 + 50.0);
      if (!(s2 > 0)) break;
      s0 = s1;
      g0 = g1;
      s1 = s2;
      if (!gap(s1, &g1)) break;
    }
    if (!found) continue;
    out.distance_mm[k] = s1;
    out.mask[k] = 1;
  }
  return out;
}

Result<double> MapRmsDistance(const DisplacementMap& a, const Ellipsoid& ellipsoid_a,
                              const DisplacementMap& b, const Ellipsoid& ellipsoid_b,
                              const MapGeometry& geometry, int rows) {
  FACECAST_RETURN_IF_ERROR(geometry.Validate());
  const int w = geometry.width, h = geometry.height;
  const size_t pixels = static_cast<size_t>(w) * h;
  if (a.mask.size() != pixels || b.mask.size() != pixels || a.distance_mm.size() != pixels ||
      b.distance_mm.size() != pixels)
    return InvalidArgument("displacement map size differs from the map geometry");
  RayTable rays_a, rays_b;
  rays_a.Build(geometry, AxisLengths(ellipsoid_a));
  rays_b.Build(geometry, AxisLengths(ellipsoid_b));
  const int last = rows > 0 ? std::min(rows, h) : h;
  double sum = 0;
  size_t n = 0;
  for (int j = 0; j < last; ++j)
    for (int i = 0; i < w; ++i) {
      const size_t k = static_cast<size_t>(j) * w + i;
      if (!a.mask[k] || !b.mask[k]) continue;
      sum +=
          (rays_a.local[k] * a.distance_mm[k] - rays_b.local[k] * b.distance_mm[k]).squaredNorm();
      ++n;
    }
  if (n == 0) return InvalidData("the maps have no pixel in common");
  return std::sqrt(sum / n);
}

double RotationError(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return Eigen::AngleAxisd(a.linear() * b.linear().transpose()).angle();
}

double TranslationError(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b,
                        const Eigen::Vector3d& centre) {
  return (a * centre - b * centre).norm();
}

}  // namespace facecast
