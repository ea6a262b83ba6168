// Animated real faces for the rate-distortion benchmark: a jaw rig fitted to a face mesh by its
// geometry (nose tip, chin, mouth line, an axis through the ears) and a smooth rigid motion.
#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "facecast/capture/analysis/mesh_mapping.h"

namespace facecast {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180;

// 0 below -1/2, 1 above +1/2, C1-smooth in between.
double SmoothStep(double x) {
  const double t = std::clamp(x + 0.5, 0.0, 1.0);
  return t * t * (3 - 2 * t);
}

}  // namespace

Status FaceJawOptions::Validate() const {
  if (!(mouth_search_from > 0 && mouth_search_from < mouth_search_to && mouth_search_to < 1))
    return InvalidArgument("mouth search window not within (0, 1) in increasing order");
  if (!(axis_depth_fraction > 0 && axis_depth_fraction <= 1))
    return InvalidArgument("axis_depth_fraction outside (0, 1]");
  if (!(mouth_band_mm > 0 && mouth_band_mm < 200))
    return InvalidArgument("mouth_band_mm outside (0, 200)");
  if (!(axis_band_mm > 0 && axis_band_mm < 500))
    return InvalidArgument("axis_band_mm outside (0, 500)");
  return Status::Ok();
}

Result<FaceJaw> FitFaceJaw(const TriangleMesh& mesh, const FaceJawOptions& options) {
  FACECAST_RETURN_IF_ERROR(options.Validate());
  if (mesh.vertices.empty()) return InvalidArgument("empty mesh");
  std::vector<Eigen::Vector3d> vertices(mesh.vertices.size());
  for (size_t k = 0; k < vertices.size(); ++k) vertices[k] = mesh.vertices[k].cast<double>();
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d hi = -lo;
  for (const Eigen::Vector3d& v : vertices) {
    lo = lo.cwiseMin(v);
    hi = hi.cwiseMax(v);
  }
  const double mid_x = 0.5 * (lo.x() + hi.x());
  constexpr double kMidLine = 10;  // mm either side of the mid-line
  FaceJaw jaw;
  bool found = false;
  for (const Eigen::Vector3d& v : vertices)
    if (std::abs(v.x() - mid_x) <= kMidLine && (!found || v.z() > jaw.nose_tip.z())) {
      jaw.nose_tip = v;
      found = true;
    }
  if (!found) return InvalidArgument("no vertices near the mesh's mid-line");
  // The menton: the lowest mid-line point still facing forwards (less than 45 mm behind the
  // nose tip), so the neck and the underside of the chin do not count.
  jaw.chin_y_mm = jaw.nose_tip.y();
  for (const Eigen::Vector3d& v : vertices)
    if (std::abs(v.x() - mid_x) <= kMidLine && v.z() > jaw.nose_tip.z() - 45)
      jaw.chin_y_mm = std::min(jaw.chin_y_mm, v.y());
  if (jaw.nose_tip.y() - jaw.chin_y_mm < options.mouth_band_mm)
    return InvalidArgument("no chin below the nose tip (is the face looking along +z, y up?)");
  // The stomion: the deepest dip of the mid-line profile (frontmost z per 2 mm of height)
  // inside the search window, a dip's depth being how far it lies behind the highest points
  // within 6 mm above and below it, so a chin that recedes steadily does not count.
  const double span = jaw.nose_tip.y() - jaw.chin_y_mm;
  const double top = jaw.nose_tip.y() - options.mouth_search_from * span;
  const double bottom = jaw.nose_tip.y() - options.mouth_search_to * span;
  constexpr double kBin = 2;  // mm
  constexpr int kReach = 3;   // bins either side
  const double profile_top = top + kReach * kBin;
  const int bins = static_cast<int>(std::ceil((top - bottom) / kBin)) + 2 * kReach + 1;
  std::vector<double> front(static_cast<size_t>(bins), -std::numeric_limits<double>::infinity());
  for (const Eigen::Vector3d& v : vertices)
    if (std::abs(v.x() - mid_x) <= 3 && v.y() <= profile_top) {
      const int bin = static_cast<int>((profile_top - v.y()) / kBin);
      if (bin < bins)
        front[static_cast<size_t>(bin)] = std::max(front[static_cast<size_t>(bin)], v.z());
    }
  double best_depth = 0;
  jaw.mouth_y_mm = 0.5 * (top + bottom);  // no dip found: the middle of the window
  for (int b = kReach; b < bins - kReach; ++b) {
    if (!std::isfinite(front[static_cast<size_t>(b)])) continue;
    double above = -std::numeric_limits<double>::infinity(), below = above;
    for (int k = 1; k <= kReach; ++k) {
      above = std::max(above, front[static_cast<size_t>(b - k)]);
      below = std::max(below, front[static_cast<size_t>(b + k)]);
    }
    const double depth = std::min(above, below) - front[static_cast<size_t>(b)];
    if (depth > best_depth) {
      best_depth = depth;
      jaw.mouth_y_mm = profile_top - (b + 0.5) * kBin;
    }
  }
  jaw.pivot =
      Eigen::Vector3d(mid_x, jaw.nose_tip.y(),
                      jaw.nose_tip.z() - options.axis_depth_fraction * (jaw.nose_tip.z() - lo.z()));
  jaw.axis = Eigen::Vector3d::UnitX();
  jaw.weight.resize(mesh.vertices.size());
  for (size_t k = 0; k < mesh.vertices.size(); ++k) {
    const Eigen::Vector3d& v = vertices[k];
    jaw.weight[k] = SmoothStep((jaw.mouth_y_mm - v.y()) / options.mouth_band_mm) *
                    SmoothStep((v.z() - jaw.pivot.z()) / options.axis_band_mm);
  }
  return jaw;
}

TriangleMesh OpenJaw(const TriangleMesh& mesh, const FaceJaw& jaw, double angle_rad) {
  TriangleMesh out = mesh;
  if (jaw.weight.size() != mesh.vertices.size()) return out;
  for (size_t k = 0; k < out.vertices.size(); ++k) {
    const double w = jaw.weight[k];
    if (w <= 0 || angle_rad == 0) continue;  // unmoved vertices stay bit-exact
    const Eigen::AngleAxisd turn(w * angle_rad, jaw.axis);
    out.vertices[k] =
        (jaw.pivot + turn * (mesh.vertices[k].cast<double>() - jaw.pivot)).cast<float>();
  }
  return out;
}

Status FaceMotion::Validate() const {
  if (!(rotation_deg >= 0 && rotation_deg <= 45))
    return InvalidArgument("rotation_deg outside [0, 45]");
  if (!(translation_mm >= 0 && translation_mm <= 200))
    return InvalidArgument("translation_mm outside [0, 200]");
  if (!(jaw_max_deg >= 0 && jaw_max_deg <= 30))
    return InvalidArgument("jaw_max_deg outside [0, 30]");
  if (!(jaw_period_s > 0.1 && jaw_period_s < 100))
    return InvalidArgument("jaw_period_s outside (0.1, 100)");
  if (!(fps > 0 && fps <= 1000)) return InvalidArgument("fps outside (0, 1000]");
  return Status::Ok();
}

Eigen::Isometry3d FaceMotion::Pose(int index, const Eigen::Vector3d& centre) const {
  const double t = index / fps;
  auto wave = [t](double period_s) { return std::sin(2 * kPi * t / period_s); };
  // Pitch (x), yaw (y), roll (z) about the centre, then a shift.
  const Eigen::Matrix3d r =
      (Eigen::AngleAxisd(rotation_deg * kDeg * wave(4.3), Eigen::Vector3d::UnitY()) *
       Eigen::AngleAxisd(rotation_deg * kDeg * wave(3.1), Eigen::Vector3d::UnitX()) *
       Eigen::AngleAxisd(rotation_deg * kDeg * wave(5.3), Eigen::Vector3d::UnitZ()))
          .toRotationMatrix();
  const Eigen::Vector3d shift = translation_mm * Eigen::Vector3d(wave(3.7), wave(4.7), wave(2.9));
  Eigen::Isometry3d m = Eigen::Isometry3d::Identity();
  m.linear() = r;
  m.translation() = centre - r * centre + shift;
  return m;
}

double FaceMotion::JawAngle(int index) const {
  const double t = index / fps;
  return 0.5 * jaw_max_deg * kDeg * (1 - std::cos(2 * kPi * t / jaw_period_s));
}

}  // namespace facecast
