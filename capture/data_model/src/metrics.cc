#include "facecast/model/metrics.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <opencv2/imgproc.hpp>

#include <Eigen/Dense>

namespace facecast {
namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

}  // namespace

double PsnrDb(double mse) {
  if (std::isnan(mse)) return kNan;
  return mse > 0 ? 10 * std::log10(255.0 * 255.0 / mse) : 99;
}

void ImageError::Add(const ImageRgb8& a, const ImageRgb8& b, const std::vector<uint8_t>& mask) {
  const size_t pixels = std::min(a.pixels.size(), b.pixels.size()) / 3;
  const bool masked = mask.size() == pixels && a.pixels.size() == b.pixels.size();
  for (size_t n = 0; n < pixels; ++n) {
    if (masked && !mask[n]) continue;
    for (size_t c = 0; c < 3; ++c) {
      const int e = static_cast<int>(a.pixels[3 * n + c]) - b.pixels[3 * n + c];
      sum_squares_ += e * e;
    }
    samples_ += 3;
  }
}

double ImageError::mse() const {
  return samples_ ? static_cast<double>(sum_squares_) / static_cast<double>(samples_) : kNan;
}

double ImageError::psnr_db() const { return PsnrDb(mse()); }

// SSIM of the luma (BT.601) of two RGB images, Gaussian 11x11 window, sigma 1.5; the mean
// over the pixels `covered` marks (all when empty).
double Ssim(const ImageRgb8& a, const ImageRgb8& b, const std::vector<uint8_t>& covered) {
  auto luma = [](const ImageRgb8& image) {
    cv::Mat y(image.height, image.width, CV_64F);
    for (int r = 0; r < image.height; ++r)
      for (int c = 0; c < image.width; ++c) {
        const uint8_t* p = image.At(c, r);
        y.at<double>(r, c) = 0.299 * p[0] + 0.587 * p[1] + 0.114 * p[2];
      }
    return y;
  };
  const cv::Mat x = luma(a), y = luma(b);
  const double c1 = 6.5025, c2 = 58.5225;
  cv::Mat mx, my, sxx, syy, sxy;
  const cv::Size window(11, 11);
  cv::GaussianBlur(x, mx, window, 1.5);
  cv::GaussianBlur(y, my, window, 1.5);
  cv::GaussianBlur(x.mul(x), sxx, window, 1.5);
  cv::GaussianBlur(y.mul(y), syy, window, 1.5);
  cv::GaussianBlur(x.mul(y), sxy, window, 1.5);
  sxx -= mx.mul(mx);
  syy -= my.mul(my);
  sxy -= mx.mul(my);
  cv::Mat numerator = (2 * mx.mul(my) + c1).mul(2 * sxy + c2);
  cv::Mat denominator = (mx.mul(mx) + my.mul(my) + c1).mul(sxx + syy + c2);
  cv::Mat map;
  cv::divide(numerator, denominator, map);
  if (covered.size() != static_cast<size_t>(a.width) * a.height) return cv::mean(map)[0];
  const cv::Mat mask(a.height, a.width, CV_8U, const_cast<uint8_t*>(covered.data()));
  return cv::mean(map, mask)[0];
}

void MapError::Accumulate(const DisplacementMap& decoded, const DisplacementMap& reference) {
  for (size_t k = 0; k < decoded.mask.size() && k < reference.mask.size(); ++k) {
    if (decoded.mask[k] != reference.mask[k]) {
      ++mask_mismatches;
      continue;
    }
    if (!decoded.mask[k]) continue;
    const double e = std::abs(decoded.distance_mm[k] - reference.distance_mm[k]);
    sum_squares_ += e * e;
    max_mm = std::max(max_mm, e);
    ++compared;
  }
  if (decoded.mask.size() != reference.mask.size())
    mask_mismatches += static_cast<int64_t>(std::max(decoded.mask.size(), reference.mask.size()) -
                                            std::min(decoded.mask.size(), reference.mask.size()));
}

void MapError::Finish() { rms_mm = compared ? std::sqrt(sum_squares_ / compared) : 0; }

void DistanceError::Add(double d) {
  sum_squares += d * d;
  max_mm = std::max(max_mm, d);
  ++count;
}

double MaxWindowBitRate(const std::vector<double>& frame_bits, double fps, double window_s) {
  if (frame_bits.empty() || !(fps > 0) || !(window_s > 0)) return 0;
  const auto wanted = static_cast<size_t>(std::max(1.0, std::round(window_s * fps)));
  const size_t window = std::min(frame_bits.size(), wanted);
  double sum = 0, worst = 0;
  for (size_t k = 0; k < frame_bits.size(); ++k) {
    sum += frame_bits[k];
    if (k >= window) sum -= frame_bits[k - window];
    if (k + 1 >= window) worst = std::max(worst, sum);
  }
  return worst * fps / static_cast<double>(window);
}

double DistanceError::rms() const { return count ? std::sqrt(sum_squares / count) : kNan; }

// Closest distance from a point to a triangle mesh through a uniform grid of triangle
// references (each triangle listed in every cell its bounding box touches); the search grows
// ring by ring until no unvisited cell can hold anything closer.
class SurfaceGridImpl {
 public:
  explicit SurfaceGridImpl(const TriangleMesh& mesh) : faces_(mesh.faces) {
    vertices_.reserve(mesh.vertices.size());
    for (const Eigen::Vector3f& v : mesh.vertices) vertices_.push_back(v.cast<double>());
    lo_ = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
    Eigen::Vector3d hi = -lo_;
    for (const Eigen::Vector3d& v : vertices_) {
      lo_ = lo_.cwiseMin(v);
      hi = hi.cwiseMax(v);
    }
    for (int a = 0; a < 3; ++a)
      size_[a] = std::max(1, static_cast<int>(std::ceil((hi[a] - lo_[a]) / kCell)) + 1);
    const size_t cells = static_cast<size_t>(size_[0]) * size_[1] * size_[2];
    start_.assign(cells + 1, 0);
    // Two passes: count, then fill (CSR layout).
    for (int pass = 0; pass < 2; ++pass) {
      std::vector<uint32_t> fill;
      if (pass == 1) {
        for (size_t c = 0; c < cells; ++c) start_[c + 1] += start_[c];
        items_.resize(start_[cells]);
        fill.assign(start_.begin(), start_.end() - 1);
      }
      for (uint32_t t = 0; t < faces_.size(); ++t) {
        std::array<int, 3> a, b;
        Box(t, &a, &b);
        for (int z = a[2]; z <= b[2]; ++z)
          for (int y = a[1]; y <= b[1]; ++y)
            for (int x = a[0]; x <= b[0]; ++x) {
              const size_t c = Cell(x, y, z);
              if (pass == 0)
                ++start_[c + 1];
              else
                items_[fill[c]++] = t;
            }
      }
    }
  }

  /// Distance in mm from `p` to the surface (capped at 100 mm).
  double Distance(const Eigen::Vector3d& p) const {
    std::array<int, 3> centre;
    double outside = 0;  // how far p lies outside the grid's box
    for (int a = 0; a < 3; ++a) {
      const double g = std::clamp((p[a] - lo_[a]) / kCell, -1e6, 1e6);  // cast stays in range
      centre[a] = std::clamp(static_cast<int>(std::floor(g)), 0, size_[a] - 1);
      outside = std::max(outside, std::max(-g, g - size_[a]) * kCell);
    }
    double best = kCap * kCap;
    const int rings = std::max({size_[0], size_[1], size_[2]});
    for (int r = 0; r < rings; ++r) {
      for (int z = centre[2] - r; z <= centre[2] + r; ++z)
        for (int y = centre[1] - r; y <= centre[1] + r; ++y)
          for (int x = centre[0] - r; x <= centre[0] + r; ++x) {
            if (std::max({std::abs(x - centre[0]), std::abs(y - centre[1]),
                          std::abs(z - centre[2])}) != r)
              continue;  // inner cells were searched in earlier rings
            if (x < 0 || y < 0 || z < 0 || x >= size_[0] || y >= size_[1] || z >= size_[2])
              continue;
            const size_t c = Cell(x, y, z);
            for (uint32_t k = start_[c]; k < start_[c + 1]; ++k)
              best = std::min(best, SquaredDistance(p, items_[k]));
          }
      // Every cell within ring r is searched: anything unseen lies farther than r cells.
      const double reach = std::max(0.0, r * kCell - outside);
      if (best <= reach * reach || reach > kCap) break;
    }
    return std::sqrt(best);
  }

 private:
  static constexpr double kCell = 3.0;  // mm
  static constexpr double kCap = 100.0;

  size_t Cell(int x, int y, int z) const {
    return (static_cast<size_t>(z) * size_[1] + y) * size_[0] + x;
  }
  void Box(uint32_t t, std::array<int, 3>* a, std::array<int, 3>* b) const {
    const auto& tri = faces_[t];
    for (int axis = 0; axis < 3; ++axis) {
      double lo = vertices_[tri[0]][axis], hi = lo;
      for (int k = 1; k < 3; ++k) {
        lo = std::min(lo, vertices_[tri[k]][axis]);
        hi = std::max(hi, vertices_[tri[k]][axis]);
      }
      (*a)[axis] =
          std::clamp(static_cast<int>(std::floor((lo - lo_[axis]) / kCell)), 0, size_[axis] - 1);
      (*b)[axis] =
          std::clamp(static_cast<int>(std::floor((hi - lo_[axis]) / kCell)), 0, size_[axis] - 1);
    }
  }
  // Squared distance from p to triangle t (closest point by Voronoi regions).
  double SquaredDistance(const Eigen::Vector3d& p, uint32_t t) const {
    const auto& tri = faces_[t];
    const Eigen::Vector3d& a = vertices_[tri[0]];
    const Eigen::Vector3d& b = vertices_[tri[1]];
    const Eigen::Vector3d& c = vertices_[tri[2]];
    const Eigen::Vector3d ab = b - a, ac = c - a, ap = p - a;
    const double d1 = ab.dot(ap), d2 = ac.dot(ap);
    if (d1 <= 0 && d2 <= 0) return ap.squaredNorm();
    const Eigen::Vector3d bp = p - b;
    const double d3 = ab.dot(bp), d4 = ac.dot(bp);
    if (d3 >= 0 && d4 <= d3) return bp.squaredNorm();
    const double vc = d1 * d4 - d3 * d2;
    if (vc <= 0 && d1 >= 0 && d3 <= 0) return (p - (a + d1 / (d1 - d3) * ab)).squaredNorm();
    const Eigen::Vector3d cp = p - c;
    const double d5 = ab.dot(cp), d6 = ac.dot(cp);
    if (d6 >= 0 && d5 <= d6) return cp.squaredNorm();
    const double vb = d5 * d2 - d1 * d6;
    if (vb <= 0 && d2 >= 0 && d6 <= 0) return (p - (a + d2 / (d2 - d6) * ac)).squaredNorm();
    const double va = d3 * d6 - d5 * d4;
    if (va <= 0 && d4 - d3 >= 0 && d5 - d6 >= 0)
      return (p - (b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b))).squaredNorm();
    const double denom = 1 / (va + vb + vc);
    return (p - (a + ab * (vb * denom) + ac * (vc * denom))).squaredNorm();
  }

  std::vector<Eigen::Vector3d> vertices_;  // mm, the mesh's in double
  std::vector<std::array<uint32_t, 3>> faces_;
  Eigen::Vector3d lo_;
  int size_[3] = {1, 1, 1};
  std::vector<uint32_t> start_, items_;
};

SurfaceDistance::SurfaceDistance(const TriangleMesh& mesh)
    : impl_(std::make_shared<const SurfaceGridImpl>(mesh)) {}

double SurfaceDistance::Distance(const Eigen::Vector3d& p) const { return impl_->Distance(p); }

SphereFit FitSphere(const std::vector<Eigen::Vector3d>& points) {
  SphereFit out;
  if (points.size() < 4) return out;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : points) mean += p;
  mean /= static_cast<double>(points.size());
  Eigen::Matrix4d ata = Eigen::Matrix4d::Zero();
  Eigen::Vector4d atb = Eigen::Vector4d::Zero();
  for (const auto& p0 : points) {
    const Eigen::Vector3d p = p0 - mean;
    const Eigen::Vector4d row(p.x(), p.y(), p.z(), 1.0);
    ata += row * row.transpose();
    atb += row * (-p.squaredNorm());
  }
  const Eigen::Vector4d x = ata.ldlt().solve(atb);
  const Eigen::Vector3d centre = -0.5 * x.head<3>();  // about the mean
  const double radius = std::sqrt(std::max(centre.squaredNorm() - x(3), 0.0));
  double sum = 0;
  for (const auto& p0 : points) {
    const double r = std::abs((p0 - mean - centre).norm() - radius);
    sum += r * r;
    out.max_mm = std::max(out.max_mm, r);
  }
  out.centre = mean + centre;
  out.radius_mm = radius;
  out.points = static_cast<int64_t>(points.size());
  out.rms_mm = std::sqrt(sum / points.size());
  return out;
}

PlaneFit FitPlane(const std::vector<Eigen::Vector3d>& points) {
  PlaneFit out;
  if (points.size() < 3) return out;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : points) mean += p;
  mean /= static_cast<double>(points.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& p : points) cov += (p - mean) * (p - mean).transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver(cov);
  const Eigen::Vector3d n = solver.eigenvectors().col(0);
  double s = 0;
  for (const auto& p : points) {
    const double d = std::abs(n.dot(p - mean));
    s += d * d;
    out.max_mm = std::max(out.max_mm, d);
  }
  out.point = mean;
  out.normal = n;
  out.points = static_cast<int64_t>(points.size());
  out.rms_mm = std::sqrt(s / points.size());
  return out;
}

}  // namespace facecast
