#include "facecast/capture/reconstruction/reconstruction.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <thread>

#include <time.h>

#include <Eigen/Dense>

#include "parallel.h"

namespace facecast {
namespace {

constexpr double kPi = 3.14159265358979323846;

using parallel::ParallelFor;
using parallel::ProcessCpuMs;
using parallel::ThreadCpuMs;
double Ms(std::chrono::steady_clock::time_point since) { return parallel::ElapsedMs(since); }

// Bilinear sample of a map over the valid ones of the four neighbours (weights renormalised;
// indices clamped to the map); false when none of them is valid.
bool SampleValid(const DisplacementMap& map, double column, double row, double* value) {
  const int i0 = static_cast<int>(std::floor(column)), j0 = static_cast<int>(std::floor(row));
  const double fx = column - i0, fy = row - j0;
  double acc = 0, total = 0;
  for (int dj = 0; dj < 2; ++dj)
    for (int di = 0; di < 2; ++di) {
      const int i = i0 + di, j = j0 + dj;
      if (i < 0 || j < 0 || i >= map.width || j >= map.height) continue;
      const size_t k = map.Index(i, j);
      if (!map.mask[k]) continue;
      const double w = (di ? fx : 1 - fx) * (dj ? fy : 1 - fy);
      acc += w * map.distance_mm[k];
      total += w;
    }
  if (total <= 1e-9) return false;
  *value = acc / total;
  return true;
}

// Bilinear sample of a colour image; false outside it or where one of the four pixels is
// background (0, 0, 0: no surface there), which would darken the colour of a rim point.
bool SampleColour(const ImageRgb8& image, const Eigen::Vector2d& px, double rgb[3]) {
  const int x0 = static_cast<int>(std::floor(px.x())), y0 = static_cast<int>(std::floor(px.y()));
  if (x0 < 0 || y0 < 0 || x0 + 1 >= image.width || y0 + 1 >= image.height) return false;
  for (int dy = 0; dy < 2; ++dy)
    for (int dx = 0; dx < 2; ++dx) {
      const uint8_t* p = image.At(x0 + dx, y0 + dy);
      if (p[0] == 0 && p[1] == 0 && p[2] == 0) return false;
    }
  const double fx = px.x() - x0, fy = px.y() - y0;
  for (int c = 0; c < 3; ++c) {
    rgb[c] = (1 - fx) * (1 - fy) * image.At(x0, y0)[c] + fx * (1 - fy) * image.At(x0 + 1, y0)[c] +
             (1 - fx) * fy * image.At(x0, y0 + 1)[c] + fx * fy * image.At(x0 + 1, y0 + 1)[c];
  }
  return true;
}

}  // namespace

Eigen::Vector3d TriangulatePoint(const Eigen::Matrix<double, 3, 4>& pl,
                                 const Eigen::Matrix<double, 3, 4>& pr, const Eigen::Vector2d& ul,
                                 const Eigen::Vector2d& ur) {
  Eigen::Matrix4d ml = Eigen::Matrix4d::Identity(), mr = Eigen::Matrix4d::Identity();
  ml.topRows<3>() = pl;
  mr.topRows<3>() = pr;
  const Eigen::Matrix4d il = ml.inverse(), ir = mr.inverse();
  const Eigen::Vector4d p = il.leftCols<3>() * Eigen::Vector3d(ul.x(), ul.y(), 1.0);
  const Eigen::Vector4d q = ir.leftCols<3>() * Eigen::Vector3d(ur.x(), ur.y(), 1.0);
  Eigen::Matrix<double, 4, 2> a;
  a.col(0) = p;
  a.col(1) = -q;
  const Eigen::Vector2d ab = a.colPivHouseholderQr().solve(ir.col(3) - il.col(3));
  const Eigen::Vector4d xl = ab(0) * p + il.col(3), xr = ab(1) * q + ir.col(3);
  return 0.5 * (xl.head<3>() + xr.head<3>());
}

namespace {

// Eq. 3.11-3.13 for rectified pixels, with the inverses of M_l and M_r computed once.
struct RectifiedTriangulator {
  Eigen::Matrix4d il, ir;
  Eigen::Vector4d delta;
  explicit RectifiedTriangulator(const Rectification& rect) {
    Eigen::Matrix4d ml = Eigen::Matrix4d::Identity(), mr = Eigen::Matrix4d::Identity();
    ml.topRows<3>() = rect.left_projection;
    mr.topRows<3>() = rect.right_projection;
    il = ml.inverse();
    ir = mr.inverse();
    delta = ir.col(3) - il.col(3);
  }
  // World point of left pixel (x, y) with disparity d > 0; false when degenerate.
  bool Point(int x, int y, float d, Eigen::Vector3f* out) const {
    const Eigen::Vector4d p = il.leftCols<3>() * Eigen::Vector3d(x, y, 1.0);
    const Eigen::Vector4d q = ir.leftCols<3>() * Eigen::Vector3d(x - d, y, 1.0);
    // Normal equations of [p -q] (a b)^T = delta.
    const double pp = p.dot(p), pq = p.dot(q), qq = q.dot(q);
    const double det = pp * qq - pq * pq;
    if (std::abs(det) < 1e-18) return false;
    const double pd = p.dot(delta), qd = -q.dot(delta);
    const double a = (qq * pd + pq * qd) / det, b = (pq * pd + pp * qd) / det;
    const Eigen::Vector4d xl = a * p + il.col(3), xr = b * q + ir.col(3);
    *out = (0.5 * (xl.head<3>() + xr.head<3>())).cast<float>();
    return true;
  }
};

// Fig. 3.13 on a grid of vertex ids (-1 = no vertex): the faces MeshRangeImage makes.
void MeshGrid(const std::vector<int32_t>& id, int W, int H, double max_edge_mm,
              TriangleMesh* mesh) {
  const float max2 = static_cast<float>(max_edge_mm * max_edge_mm);
  const std::vector<Eigen::Vector3f>& v = mesh->vertices;
  auto ok = [&](int32_t a, int32_t b) { return (v[a] - v[b]).squaredNorm() < max2; };
  auto add = [&](int32_t a, int32_t b, int32_t c) {
    if (ok(a, b) && ok(b, c) && ok(a, c))
      mesh->faces.push_back(
          {static_cast<uint32_t>(a), static_cast<uint32_t>(b), static_cast<uint32_t>(c)});
  };
  for (int y = 0; y + 1 < H; ++y) {
    const int32_t* top = &id[static_cast<size_t>(y) * W];
    const int32_t* bottom = top + W;
    for (int x = 0; x + 1 < W; ++x) {
      const int32_t a = top[x], b = top[x + 1], c = bottom[x], d = bottom[x + 1];
      const int count = (a >= 0) + (b >= 0) + (c >= 0) + (d >= 0);
      if (count < 3) continue;
      if (count == 4) {
        if ((v[a] - v[d]).squaredNorm() <= (v[b] - v[c]).squaredNorm()) {
          add(a, c, d);
          add(a, d, b);
        } else {
          add(a, c, b);
          add(b, c, d);
        }
      } else if (a < 0) {
        add(b, c, d);
      } else if (b < 0) {
        add(a, c, d);
      } else if (c < 0) {
        add(a, d, b);
      } else {
        add(a, c, b);
      }
    }
  }
}

}  // namespace

Result<RangeImage> TriangulateDisparity(const FloatImage& disparity, const FloatImage& score,
                                        const Rectification& rect) {
  if (disparity.width != rect.width || disparity.height != rect.height)
    return InvalidArgument("triangulation: disparity size does not match the rectification");
  RangeImage range;
  range.width = disparity.width;
  range.height = disparity.height;
  const size_t n = disparity.values.size();
  range.points.assign(n, Eigen::Vector3f::Zero());
  range.score.assign(n, 0.0f);
  range.valid.assign(n, 0);
  const RectifiedTriangulator tri(rect);
  for (int y = 0; y < disparity.height; ++y)
    for (int x = 0; x < disparity.width; ++x) {
      const size_t k = static_cast<size_t>(y) * disparity.width + x;
      const float d = disparity.values[k];
      if (d <= 0 || !tri.Point(x, y, d, &range.points[k])) continue;
      range.score[k] = score.empty() ? 1.0f : std::max(1e-3f, score.values[k]);
      range.valid[k] = 1;
    }
  return range;
}

Result<TriangleMesh> TriangulateAndMesh(const FloatImage& disparity, const FloatImage& score,
                                        const Rectification& rect, const MeshingOptions& options,
                                        std::vector<int32_t>* ids) {
  if (disparity.width != rect.width || disparity.height != rect.height)
    return InvalidArgument("triangulation: disparity size does not match the rectification");
  const int W = disparity.width, H = disparity.height;
  const size_t n = disparity.values.size();
  std::vector<int32_t> local;
  std::vector<int32_t>& id = ids ? *ids : local;
  id.resize(n);
  size_t matched = 0;
  for (float d : disparity.values) matched += d > 0;
  TriangleMesh mesh;
  mesh.vertices.reserve(matched);
  mesh.confidence.reserve(matched);
  mesh.faces.reserve(2 * matched);
  const RectifiedTriangulator tri(rect);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      const size_t k = static_cast<size_t>(y) * W + x;
      id[k] = -1;
      const float d = disparity.values[k];
      Eigen::Vector3f point;
      if (d <= 0 || !tri.Point(x, y, d, &point)) continue;
      id[k] = static_cast<int32_t>(mesh.vertices.size());
      mesh.vertices.push_back(point);
      mesh.confidence.push_back(score.empty() ? 1.0f : std::max(1e-3f, score.values[k]));
    }
  MeshGrid(id, W, H, options.max_edge_mm, &mesh);
  return mesh;
}

Status MeshingOptions::Validate() const {
  if (!(max_edge_mm > 0 && max_edge_mm < 1000))
    return InvalidArgument("max edge outside (0, 1000) mm");
  return Status::Ok();
}

TriangleMesh MeshRangeImage(const RangeImage& range, const MeshingOptions& options) {
  TriangleMesh mesh;
  std::vector<int32_t> id(range.points.size(), -1);
  for (size_t k = 0; k < range.points.size(); ++k)
    if (range.valid[k]) {
      id[k] = static_cast<int32_t>(mesh.vertices.size());
      mesh.vertices.push_back(range.points[k]);
      mesh.confidence.push_back(range.score[k]);
    }
  MeshGrid(id, range.width, range.height, options.max_edge_mm, &mesh);
  return mesh;
}

Ellipsoid EllipsoidFromPoints(const std::vector<Eigen::Vector3f>& points, double alpha,
                              double radius) {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  if (!points.empty()) {
    double min_z = points[0].z();
    for (const auto& p : points) {
      centre.x() += p.x();
      centre.y() += p.y();
      min_z = std::min<double>(min_z, p.z());
    }
    centre.x() /= static_cast<double>(points.size());
    centre.y() /= static_cast<double>(points.size());
    centre.z() = min_z;
  }
  return Ellipsoid::AxisAligned(centre, radius, alpha);
}

ViewMap MapMeshToEllipsoid(const TriangleMesh& mesh, const Ellipsoid& ellipsoid,
                           const MapGeometry& geometry) {
  ViewMap view;
  view.map = DisplacementMap(geometry.width, geometry.height);
  view.weight.assign(static_cast<size_t>(geometry.width) * geometry.height, 0.0f);
  view.multiple.assign(view.weight.size(), 0);
  const double max_span = 0.25 * (geometry.theta_max - geometry.theta_min);
  const Eigen::Vector3d c = ellipsoid.centre;
  // Angles and map coordinates once per vertex (each is shared by about six faces).
  struct VertexAngles {
    double th, ph, col, row;
    bool ok;
  };
  std::vector<VertexAngles> angles(mesh.vertices.size());
  for (size_t v = 0; v < mesh.vertices.size(); ++v) {
    VertexAngles& a = angles[v];
    a.ok = ellipsoid.Angles(mesh.vertices[v].cast<double>(), &a.th, &a.ph);
    if (!a.ok) continue;
    a.col = geometry.Column(a.th);
    a.row = geometry.Row(a.ph);
  }
  for (const auto& f : mesh.faces) {
    double th[3], ph[3], col[3], row[3];
    bool ok = true;
    for (int k = 0; k < 3 && ok; ++k) {
      const VertexAngles& a = angles[f[k]];
      ok = a.ok;
      th[k] = a.th;
      ph[k] = a.ph;
      col[k] = a.col;
      row[k] = a.row;
    }
    if (!ok) continue;
    if (std::max({th[0], th[1], th[2]}) - std::min({th[0], th[1], th[2]}) > max_span)
      continue;  // wraps
    const int i0 = std::max(0, static_cast<int>(std::ceil(std::min({col[0], col[1], col[2]}))));
    const int i1 = std::min(geometry.width - 1,
                            static_cast<int>(std::floor(std::max({col[0], col[1], col[2]}))));
    const int j0 = std::max(0, static_cast<int>(std::ceil(std::min({row[0], row[1], row[2]}))));
    const int j1 = std::min(geometry.height - 1,
                            static_cast<int>(std::floor(std::max({row[0], row[1], row[2]}))));
    if (i0 > i1 || j0 > j1) continue;
    // Appendix D: b0 is twice the signed area in the (theta, phi) plane.
    const double b0 = (th[1] - th[0]) * (ph[2] - ph[0]) - (th[2] - th[0]) * (ph[1] - ph[0]);
    if (std::abs(b0) < 1e-18) continue;
    const Eigen::Vector3d v0 = mesh.vertices[f[0]].cast<double>();
    const Eigen::Vector3d normal =
        (mesh.vertices[f[1]].cast<double>() - v0).cross(mesh.vertices[f[2]].cast<double>() - v0);
    for (int j = j0; j <= j1; ++j) {
      const double p0 = geometry.Phi(j);
      for (int i = i0; i <= i1; ++i) {
        const double t0 = geometry.Theta(i);
        const double b1 = ((th[1] - t0) * (ph[2] - p0) - (th[2] - t0) * (ph[1] - p0)) / b0;
        const double b2 = ((th[2] - t0) * (ph[0] - p0) - (th[0] - t0) * (ph[2] - p0)) / b0;
        const double b3 = ((th[0] - t0) * (ph[1] - p0) - (th[1] - t0) * (ph[0] - p0)) / b0;
        if (b1 < 0 || b2 < 0 || b3 < 0) continue;  // table D.1 case d: outside
        const Eigen::Vector3d ray = ellipsoid.Ray(t0, p0);
        const double denominator = normal.dot(ray);
        if (std::abs(denominator) < 1e-12) continue;
        const double t = normal.dot(v0 - c) / denominator;
        if (!(t > 0)) continue;
        const size_t k = view.map.Index(i, j);
        if (view.map.mask[k]) {
          if (std::abs(view.map.distance_mm[k] - t) > 2.0 && !view.multiple[k]) {
            view.multiple[k] = 1;
            ++view.non_injective;
          }
          if (t >= view.map.distance_mm[k]) continue;  // closest intersection kept (§4.4)
        }
        view.map.distance_mm[k] = t;
        view.map.mask[k] = 1;
        float w = 1.0f;
        if (!mesh.confidence.empty())
          w = static_cast<float>(b1 * mesh.confidence[f[0]] + b2 * mesh.confidence[f[1]] +
                                 b3 * mesh.confidence[f[2]]);
        view.weight[k] = std::max(w, 1e-3f);
      }
    }
  }
  return view;
}

DisplacementMap FuseViews(const std::vector<ViewMap>& views) {
  if (views.empty()) return {};
  DisplacementMap fused(views[0].map.width, views[0].map.height);
  for (size_t k = 0; k < fused.distance_mm.size(); ++k) {
    double sw = 0, sd = 0;
    for (const ViewMap& v : views)
      if (v.map.mask[k]) {
        sw += v.weight[k];
        sd += v.weight[k] * v.map.distance_mm[k];
      }
    if (sw > 0) {
      fused.distance_mm[k] = sd / sw;
      fused.mask[k] = 1;
    }
  }
  return fused;
}

Status HoleFillingOptions::Validate() const {
  if (closing_size < 1 || closing_size > 63 || neighbourhood_size < 1 || neighbourhood_size > 63)
    return InvalidArgument("hole filling sizes outside 1..63");
  if (!(beta >= 0) || max_radius < 1 || max_radius > 64)
    return InvalidArgument("bad hole filling beta or radius");
  if (threads < 1 || threads > 64) return InvalidArgument("hole filling threads outside 1..64");
  return Status::Ok();
}

int64_t FillHoles(DisplacementMap* map, const HoleFillingOptions& options) {
  const int W = map->width, H = map->height;
  const std::vector<uint8_t>& m = map->mask;
  // Fig. 4.6: M -> closing Mc -> holes Mh = Mc - M -> neighbourhood Mn = dilate(Mh) AND M.
  const std::vector<uint8_t> mc =
      Erode(Dilate(m, W, H, options.closing_size), W, H, options.closing_size);
  std::vector<uint8_t> mh(m.size());
  for (size_t k = 0; k < m.size(); ++k) mh[k] = mc[k] && !m[k];
  std::vector<uint8_t> mn = Dilate(mh, W, H, options.neighbourhood_size);
  for (size_t k = 0; k < m.size(); ++k) mn[k] = mn[k] && m[k];
  std::vector<double> filled_value(m.size(), 0.0);
  std::vector<uint8_t> filled(m.size(), 0);
  const int r = options.max_radius, side = 2 * r + 1;
  // Eq. 4.11 weights per offset, computed once (the same expression as per sample).
  std::vector<double> weight(static_cast<size_t>(side) * side, 0.0);
  for (int dy = -r; dy <= r; ++dy)
    for (int dx = -r; dx <= r; ++dx) {
      const double d2 = dx * dx + dy * dy;
      weight[static_cast<size_t>(dy + r) * side + dx + r] = std::exp(-options.beta * d2) / d2;
    }
  // Rows of hole pixels in parallel: each pixel's fit reads only the input map.
  std::vector<int> rows;
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x)
      if (mh[map->Index(x, y)]) {
        rows.push_back(y);
        break;
      }
  ParallelFor(static_cast<int>(rows.size()), options.threads, [&](int row_index) {
    const int y = rows[row_index];
    for (int x = 0; x < W; ++x) {
      if (!mh[map->Index(x, y)]) continue;
      // Lower triangle of A^T W A (the part LDLT reads), accumulated as Eigen's outer product
      // would: entry (i, j) += a_j * (w a_i).
      Eigen::Matrix<double, 6, 6> ata = Eigen::Matrix<double, 6, 6>::Zero();
      Eigen::Matrix<double, 6, 1> atb = Eigen::Matrix<double, 6, 1>::Zero();
      int samples = 0;
      for (int dy = std::max(-r, -y); dy <= std::min(r, H - 1 - y); ++dy) {
        const uint8_t* mrow = &mn[map->Index(0, y + dy)];
        const double* drow = &map->distance_mm[map->Index(0, y + dy)];
        const double* wrow = &weight[static_cast<size_t>(dy + r) * side + r];
        for (int dx = std::max(-r, -x); dx <= std::min(r, W - 1 - x); ++dx) {
          if (!mrow[x + dx]) continue;
          const double w = wrow[dx];
          const double a[6] = {1.0,
                               static_cast<double>(dx),
                               static_cast<double>(dy),
                               static_cast<double>(dx * dx),
                               static_cast<double>(dy * dy),
                               static_cast<double>(dx * dy)};  // eq. 4.12
          for (int i = 0; i < 6; ++i) {
            const double wa = w * a[i];
            for (int j = 0; j <= i; ++j) ata(i, j) += a[j] * wa;
          }
          const double wd = w * drow[x + dx];
          for (int i = 0; i < 6; ++i) atb(i) += wd * a[i];
          ++samples;
        }
      }
      if (samples < 6) continue;
      const Eigen::Matrix<double, 6, 1> coefficients = ata.ldlt().solve(atb);
      if (!std::isfinite(coefficients(0)) || coefficients(0) <= 0) continue;
      filled_value[map->Index(x, y)] = coefficients(0);
      filled[map->Index(x, y)] = 1;
    }
  });
  int64_t count = 0;
  for (size_t k = 0; k < m.size(); ++k)
    if (filled[k]) {
      map->distance_mm[k] = filled_value[k];
      map->mask[k] = 1;
      ++count;
    }
  return count;
}

Status MaskStabilityOptions::Validate() const {
  if (opening_size < 1 || opening_size > 15)
    return InvalidArgument("mask opening size outside 1..15");
  if (persistence_frames < 1 || persistence_frames > 100)
    return InvalidArgument("mask persistence outside 1..100 frames");
  if (neighbour_support < 1 || neighbour_support > 9)
    return InvalidArgument("mask neighbour support outside 1..9");
  if (fill_radius < 1 || fill_radius > 16) return InvalidArgument("mask fill radius outside 1..16");
  return Status::Ok();
}

MaskHistory StabiliseMask(DisplacementMap* map, const MaskHistory& previous,
                          const MaskStabilityOptions& options, MaskStabilityStats* stats) {
  const int W = map->width, H = map->height;
  const size_t n = static_cast<size_t>(W) * H;
  MaskStabilityStats counts;
  // The frame's observation: its mask opened (isolated pixels and thin spurs removed).
  std::vector<uint8_t> observed = map->mask;
  if (options.opening_size > 1)
    observed = Dilate(Erode(observed, W, H, options.opening_size), W, H, options.opening_size);
  for (size_t k = 0; k < n; ++k) {
    observed[k] = observed[k] && map->mask[k];
    counts.opened += map->mask[k] && !observed[k];
  }
  MaskHistory next;
  next.pending.assign(n, 0);
  const bool first = previous.stable.size() != n || previous.pending.size() != n;
  if (first) {
    next.stable = observed;
  } else {
    next.stable = previous.stable;
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        const size_t k = map->Index(x, y);
        const uint8_t was = previous.stable[k], now = observed[k];
        counts.raw_flips += was != map->mask[k];
        if (now == was) continue;
        int support = 0;
        for (int dy = -1; dy <= 1; ++dy)
          for (int dx = -1; dx <= 1; ++dx) {
            if (dx == 0 && dy == 0) continue;
            const int xx = x + dx, yy = y + dy;
            const uint8_t s =
                xx >= 0 && yy >= 0 && xx < W && yy < H ? previous.stable[map->Index(xx, yy)] : 0;
            support += s == now;
          }
        const int seen = previous.pending[k] + 1;
        if (seen >= options.persistence_frames || support >= options.neighbour_support) {
          next.stable[k] = now;
        } else {
          next.pending[k] = static_cast<uint8_t>(std::min(seen, 255));
        }
      }
  }
  // Kept pixels without a measurement: a weighted least-squares plane d = a + b dx + c dy
  // through the measured pixels around them (w = 1 / (dx^2 + dy^2)); none nearby: dropped.
  const int r = options.fill_radius;
  std::vector<double> value(n, 0.0);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      const size_t k = map->Index(x, y);
      if (!next.stable[k] || observed[k]) continue;
      if (map->mask[k]) {  // measured, only removed by the opening: its own value
        value[k] = map->distance_mm[k];
        continue;
      }
      Eigen::Matrix3d ata = Eigen::Matrix3d::Zero();
      Eigen::Vector3d atb = Eigen::Vector3d::Zero();
      double sw = 0, swd = 0;
      int samples = 0;
      for (int dy = -r; dy <= r; ++dy)
        for (int dx = -r; dx <= r; ++dx) {
          const int xx = x + dx, yy = y + dy;
          if (xx < 0 || yy < 0 || xx >= W || yy >= H) continue;
          const size_t q = map->Index(xx, yy);
          if (!observed[q]) continue;
          const double w = 1.0 / (dx * dx + dy * dy);
          const Eigen::Vector3d a(1.0, dx, dy);
          ata += w * a * a.transpose();
          atb += w * map->distance_mm[q] * a;
          sw += w;
          swd += w * map->distance_mm[q];
          ++samples;
        }
      if (samples == 0) {
        next.stable[k] = 0;
        continue;
      }
      double d = swd / sw;
      if (samples >= 6) {
        Eigen::LDLT<Eigen::Matrix3d> ldlt(ata);
        const Eigen::Vector3d c = ldlt.solve(atb);
        if (ldlt.info() == Eigen::Success && std::isfinite(c(0)) && c(0) > 0) d = c(0);
      }
      value[k] = d;
    }
  for (size_t k = 0; k < n; ++k) {
    if (next.stable[k] && !observed[k]) {
      if (!map->mask[k]) ++counts.kept;
      map->distance_mm[k] = value[k];
    } else if (!next.stable[k] && map->mask[k]) {
      ++counts.dropped;
      map->distance_mm[k] = 0;
    }
    map->mask[k] = next.stable[k];
    if (!first) counts.flips += next.stable[k] != previous.stable[k];
  }
  if (stats) *stats = counts;
  return next;
}

Status TextureOptions::Validate() const {
  if (width < 2 || height < 2 || width > MapGeometry::kMaxDimension ||
      height > MapGeometry::kMaxDimension)
    return InvalidArgument("texture size outside 2..4096");
  if (band_pixels < 1 || band_pixels > 256 || !(zone_rad > 0 && zone_rad < kPi / 2))
    return InvalidArgument("bad texture blending band");
  if (threads < 1 || threads > 64) return InvalidArgument("texture threads outside 1..64");
  if (!(min_facing_cos >= -1 && min_facing_cos < 1))
    return InvalidArgument("texture min_facing_cos outside [-1, 1)");
  if (!(occlusion_tolerance_mm >= 0 && occlusion_tolerance_mm <= 1000))
    return InvalidArgument("texture occlusion tolerance outside 0..1000 mm");
  return Status::Ok();
}

void PushPullFill(ImageRgb8* image, const std::vector<uint8_t>& known,
                  const std::vector<uint8_t>& write) {
  const int W = image->width, H = image->height;
  const size_t n = static_cast<size_t>(W) * H;
  if (W <= 0 || H <= 0 || known.size() != n || (!write.empty() && write.size() != n)) return;
  // Level l: premultiplied colour (3 per px) and weight in [0, 1].
  struct Level {
    int w = 0, h = 0;
    std::vector<float> colour, weight;
  };
  std::vector<Level> levels(1);
  Level& base = levels[0];
  base.w = W;
  base.h = H;
  base.colour.assign(n * 3, 0.0f);
  base.weight.assign(n, 0.0f);
  bool any = false;
  for (size_t k = 0; k < n; ++k)
    if (known[k]) {
      any = true;
      base.weight[k] = 1.0f;
      for (int c = 0; c < 3; ++c) base.colour[k * 3 + c] = image->pixels[k * 3 + c];
    }
  if (!any) return;
  // Pull: 2x2 sums, weight capped at 1 (the colour rescaled with it).
  while (levels.back().w > 1 || levels.back().h > 1) {
    const Level& fine = levels.back();
    Level coarse;
    coarse.w = (fine.w + 1) / 2;
    coarse.h = (fine.h + 1) / 2;
    coarse.colour.assign(static_cast<size_t>(coarse.w) * coarse.h * 3, 0.0f);
    coarse.weight.assign(static_cast<size_t>(coarse.w) * coarse.h, 0.0f);
    for (int y = 0; y < coarse.h; ++y)
      for (int x = 0; x < coarse.w; ++x) {
        float sw = 0, sc[3] = {0, 0, 0};
        for (int dy = 0; dy < 2; ++dy)
          for (int dx = 0; dx < 2; ++dx) {
            const int fx = 2 * x + dx, fy = 2 * y + dy;
            if (fx >= fine.w || fy >= fine.h) continue;
            const size_t f = static_cast<size_t>(fy) * fine.w + fx;
            sw += fine.weight[f];
            for (int c = 0; c < 3; ++c) sc[c] += fine.colour[f * 3 + c];
          }
        const size_t k = static_cast<size_t>(y) * coarse.w + x;
        if (sw <= 0) continue;
        const float w = std::min(1.0f, sw);
        coarse.weight[k] = w;
        for (int c = 0; c < 3; ++c) coarse.colour[k * 3 + c] = sc[c] / sw * w;
      }
    levels.push_back(std::move(coarse));
  }
  // Push: from the top, each level's filled colour F = C + (1 - w) * bilinear(F_coarser).
  std::vector<float> filled(3, 0.0f);
  {
    const Level& top = levels.back();
    for (int c = 0; c < 3; ++c) filled[c] = top.weight[0] > 0 ? top.colour[c] / top.weight[0] : 0;
  }
  for (int l = static_cast<int>(levels.size()) - 2; l >= 0; --l) {
    const Level& fine = levels[l];
    const Level& coarse = levels[l + 1];
    std::vector<float> next(static_cast<size_t>(fine.w) * fine.h * 3);
    for (int y = 0; y < fine.h; ++y) {
      const double cy = std::clamp((y + 0.5) / 2 - 0.5, 0.0, coarse.h - 1.0);
      const int y0 = static_cast<int>(cy), y1 = std::min(y0 + 1, coarse.h - 1);
      const float fy = static_cast<float>(cy - y0);
      for (int x = 0; x < fine.w; ++x) {
        const double cx = std::clamp((x + 0.5) / 2 - 0.5, 0.0, coarse.w - 1.0);
        const int x0 = static_cast<int>(cx), x1 = std::min(x0 + 1, coarse.w - 1);
        const float fx = static_cast<float>(cx - x0);
        const size_t k = static_cast<size_t>(y) * fine.w + x;
        const float rest = 1.0f - fine.weight[k];
        for (int c = 0; c < 3; ++c) {
          auto at = [&](int xx, int yy) {
            return filled[(static_cast<size_t>(yy) * coarse.w + xx) * 3 + c];
          };
          const float up = (1 - fx) * (1 - fy) * at(x0, y0) + fx * (1 - fy) * at(x1, y0) +
                           (1 - fx) * fy * at(x0, y1) + fx * fy * at(x1, y1);
          next[k * 3 + c] = fine.colour[k * 3 + c] + rest * up;
        }
      }
    }
    filled = std::move(next);
  }
  for (size_t k = 0; k < n; ++k) {
    if (known[k] || (!write.empty() && !write[k])) continue;
    for (int c = 0; c < 3; ++c)
      image->pixels[k * 3 + c] =
          static_cast<uint8_t>(std::clamp(std::lround(filled[k * 3 + c]), 0L, 255L));
  }
}

TextureMap BlendTexture(const DisplacementMap& fused, const std::vector<ViewMap>& views,
                        const Ellipsoid& ellipsoid, const MapGeometry& geometry,
                        const std::vector<CameraModel>& cameras,
                        const std::vector<ImageRgb8>& images, int centre_view,
                        const TextureOptions& options, TextureStats* stats) {
  TextureMap texture(options.width, options.height);
  const int n_views = static_cast<int>(std::min({views.size(), cameras.size(), images.size()}));
  MapGeometry tex_geometry = geometry;
  tex_geometry.width = options.width;
  tex_geometry.height = options.height;
  // Camera side: theta of its centre seen from the ellipsoid.
  std::vector<double> camera_theta(n_views, 0.0);
  for (int v = 0; v < n_views; ++v) {
    double phi;
    if (!ellipsoid.Angles(cameras[v].Centre(), &camera_theta[v], &phi)) camera_theta[v] = 0;
  }
  const int MW = fused.width, MH = fused.height;
  const size_t map_pixels = static_cast<size_t>(MW) * MH;
  // The fused surface: a point and an outward normal per valid map pixel.
  std::vector<Eigen::Vector3d> surface(map_pixels, Eigen::Vector3d::Zero());
  std::vector<Eigen::Vector3d> normal(map_pixels, Eigen::Vector3d::Zero());
  for (int j = 0; j < MH; ++j)
    for (int i = 0; i < MW; ++i) {
      const size_t k = fused.Index(i, j);
      if (fused.mask[k])
        surface[k] = ellipsoid.centre +
                     fused.distance_mm[k] * ellipsoid.Ray(geometry.Theta(i), geometry.Phi(j));
    }
  auto valid = [&](int i, int j) {
    return i >= 0 && j >= 0 && i < MW && j < MH && fused.mask[fused.Index(i, j)];
  };
  ParallelFor(MH, options.threads, [&](int j) {
    for (int i = 0; i < MW; ++i) {
      const size_t k = fused.Index(i, j);
      if (!fused.mask[k]) continue;
      const Eigen::Vector3d& p = surface[k];
      // Central differences where both neighbours are valid, one-sided otherwise.
      const Eigen::Vector3d right = valid(i + 1, j) ? surface[fused.Index(i + 1, j)] : p;
      const Eigen::Vector3d left = valid(i - 1, j) ? surface[fused.Index(i - 1, j)] : p;
      const Eigen::Vector3d up = valid(i, j - 1) ? surface[fused.Index(i, j - 1)] : p;
      const Eigen::Vector3d down = valid(i, j + 1) ? surface[fused.Index(i, j + 1)] : p;
      Eigen::Vector3d nrm = (right - left).cross(up - down);
      const Eigen::Vector3d outward = p - ellipsoid.centre;
      if (nrm.squaredNorm() < 1e-12) nrm = outward;
      if (nrm.dot(outward) < 0) nrm = -nrm;
      normal[k] = nrm.normalized();
    }
  });
  // Each colour camera's depth buffer of the fused surface (two triangles per 2x2 block of
  // valid map pixels, depth interpolated linearly in the image), kept per thread between
  // frames like the sample buffers below.
  thread_local std::vector<std::vector<float>> tl_depth;
  std::vector<std::vector<float>>& depth_buffer = tl_depth;
  depth_buffer.resize(std::max<size_t>(depth_buffer.size(), static_cast<size_t>(n_views)));
  constexpr float kFar = std::numeric_limits<float>::infinity();
  ParallelFor(n_views, options.threads, [&](int v) {
    const CameraModel& cam = cameras[v];
    std::vector<float>& z = depth_buffer[v];
    z.assign(static_cast<size_t>(cam.width) * cam.height, kFar);
    std::vector<Eigen::Vector3d> projected(map_pixels, Eigen::Vector3d::Zero());  // u, v, depth
    std::vector<uint8_t> in_front(map_pixels, 0);
    for (size_t k = 0; k < map_pixels; ++k) {
      if (!fused.mask[k]) continue;
      Eigen::Vector2d px;
      double depth;
      if (!cam.Project(surface[k], &px, &depth)) continue;
      projected[k] = {px.x(), px.y(), depth};
      in_front[k] = 1;
    }
    auto raster = [&](size_t a, size_t b, size_t c) {
      if (!in_front[a] || !in_front[b] || !in_front[c]) return;
      const Eigen::Vector3d &pa = projected[a], &pb = projected[b], &pc = projected[c];
      const double area =
          (pb.x() - pa.x()) * (pc.y() - pa.y()) - (pc.x() - pa.x()) * (pb.y() - pa.y());
      if (std::abs(area) < 1e-12) return;
      const int x0 = std::max(0, static_cast<int>(std::ceil(std::min({pa.x(), pb.x(), pc.x()}))));
      const int x1 =
          std::min(cam.width - 1, static_cast<int>(std::floor(std::max({pa.x(), pb.x(), pc.x()}))));
      const int y0 = std::max(0, static_cast<int>(std::ceil(std::min({pa.y(), pb.y(), pc.y()}))));
      const int y1 = std::min(cam.height - 1,
                              static_cast<int>(std::floor(std::max({pa.y(), pb.y(), pc.y()}))));
      for (int y = y0; y <= y1; ++y)
        for (int x = x0; x <= x1; ++x) {
          const double wa = ((pb.x() - x) * (pc.y() - y) - (pc.x() - x) * (pb.y() - y)) / area;
          const double wb = ((pc.x() - x) * (pa.y() - y) - (pa.x() - x) * (pc.y() - y)) / area;
          const double wc = 1 - wa - wb;
          if (wa < -1e-9 || wb < -1e-9 || wc < -1e-9) continue;
          const float d = static_cast<float>(wa * pa.z() + wb * pb.z() + wc * pc.z());
          float& cell = z[static_cast<size_t>(y) * cam.width + x];
          cell = std::min(cell, d);
        }
    };
    for (int j = 0; j + 1 < MH; ++j)
      for (int i = 0; i + 1 < MW; ++i) {
        const size_t a = fused.Index(i, j), b = fused.Index(i + 1, j), c = fused.Index(i, j + 1),
                     d = fused.Index(i + 1, j + 1);
        const bool ha = fused.mask[a], hb = fused.mask[b], hc = fused.mask[c], hd = fused.mask[d];
        if (ha && hb && hc && hd) {
          raster(a, b, d);
          raster(a, d, c);
        } else if (ha && hb && hc) {
          raster(a, b, c);
        } else if (hb && hc && hd) {
          raster(b, d, c);
        } else if (ha && hb && hd) {
          raster(a, b, d);
        } else if (ha && hc && hd) {
          raster(a, d, c);
        }
      }
  });
  // Visible: the depth at the projection is at most the tolerance behind the largest depth
  // of the four surrounding buffer pixels (so that a surface seen obliquely is not taken for
  // its own occluder).
  auto visible = [&](int v, const Eigen::Vector2d& px, double depth) {
    const CameraModel& cam = cameras[v];
    const int x0 = static_cast<int>(std::floor(px.x())), y0 = static_cast<int>(std::floor(px.y()));
    float limit = -kFar;
    for (int dy = 0; dy < 2; ++dy)
      for (int dx = 0; dx < 2; ++dx) {
        const int x = std::clamp(x0 + dx, 0, cam.width - 1),
                  y = std::clamp(y0 + dy, 0, cam.height - 1);
        limit = std::max(limit, depth_buffer[v][static_cast<size_t>(y) * cam.width + x]);
      }
    return limit == kFar || depth <= limit + options.occlusion_tolerance_mm;
  };
  const size_t texels = static_cast<size_t>(options.width) * options.height;
  // Per-thread buffers kept between frames: fresh multi-MB allocations fault in new pages
  // every frame, which on this VM cost more than the sampling itself.
  // (Named through references: the worker threads below must use this thread's buffers.)
  thread_local std::vector<std::array<float, 3>> tl_samples;
  thread_local std::vector<uint8_t> tl_has;
  thread_local std::vector<float> tl_facing;
  thread_local std::vector<double> tl_texel_theta;
  thread_local std::vector<uint8_t> tl_inside;
  std::vector<std::array<float, 3>>& samples = tl_samples;
  std::vector<uint8_t>& has = tl_has;
  std::vector<float>& facing = tl_facing;
  std::vector<double>& texel_theta = tl_texel_theta;
  std::vector<uint8_t>& inside = tl_inside;
  samples.resize(texels * n_views);  // read only where `has` is set
  facing.resize(texels * n_views);
  has.assign(texels * n_views, 0);
  texel_theta.assign(texels, 0.0);
  inside.assign(texels, 0);
  // Ellipsoid::Ray(theta, phi) with its sines and cosines tabulated per column and row (the
  // same expression, so the same rays).
  std::vector<double> sin_theta(options.width), cos_theta(options.width), sin_phi(options.height),
      cos_phi(options.height);
  for (int x = 0; x < options.width; ++x) {
    sin_theta[x] = std::sin(tex_geometry.Theta(x));
    cos_theta[x] = std::cos(tex_geometry.Theta(x));
  }
  for (int y = 0; y < options.height; ++y) {
    sin_phi[y] = std::sin(tex_geometry.Phi(y));
    cos_phi[y] = std::cos(tex_geometry.Phi(y));
  }
  ParallelFor(options.height, options.threads, [&](int y) {
    const double phi = tex_geometry.Phi(y), cp = cos_phi[y];
    for (int x = 0; x < options.width; ++x) {
      const double theta = tex_geometry.Theta(x);
      const size_t t = static_cast<size_t>(y) * options.width + x;
      texel_theta[t] = theta;
      const double column = geometry.Column(theta), row = geometry.Row(phi);
      const int mi = std::clamp(static_cast<int>(std::lround(column)), 0, geometry.width - 1);
      const int mj = std::clamp(static_cast<int>(std::lround(row)), 0, geometry.height - 1);
      const size_t nearest = fused.Index(mi, mj);
      if (!fused.mask[nearest]) continue;  // no displacement along this texel's ray
      inside[t] = 1;
      double d;
      if (!SampleValid(fused, column, row, &d)) d = fused.distance_mm[nearest];
      const Eigen::Vector3d e = cp * sin_theta[x] * ellipsoid.axis1 + sin_phi[y] * ellipsoid.axis2 +
                                cp * cos_theta[x] * ellipsoid.axis3;
      const Eigen::Vector3d point = ellipsoid.centre + d * e.normalized();
      for (int v = 0; v < n_views; ++v) {
        const Eigen::Vector3d to_camera = (cameras[v].Centre() - point).normalized();
        const double cosine = normal[nearest].dot(to_camera);
        if (cosine < options.min_facing_cos) continue;  // faces away from this camera
        Eigen::Vector2d px;
        double depth;
        double rgb[3];
        if (!cameras[v].Project(point, &px, &depth) || !SampleColour(images[v], px, rgb)) continue;
        if (!visible(v, px, depth)) continue;         // occluded by the surface
        if (rgb[0] + rgb[1] + rgb[2] <= 0) continue;  // background
        samples[t * n_views + v] = {static_cast<float>(rgb[0]), static_cast<float>(rgb[1]),
                                    static_cast<float>(rgb[2])};
        facing[t * n_views + v] = static_cast<float>(cosine);
        has[t * n_views + v] = 1;
      }
    }
  });
  // Eq. 4.13: gain and offset of each side camera relative to the centre one.
  std::vector<std::array<double, 6>> correction(n_views, {1, 1, 1, 0, 0, 0});
  if (options.gain_correction && centre_view >= 0 && centre_view < n_views) {
    for (int v = 0; v < n_views; ++v) {
      if (v == centre_view) continue;
      for (int c = 0; c < 3; ++c) {
        double so = 0, sc = 0, soo = 0, soc = 0;
        int64_t n = 0;
        for (size_t t = 0; t < texels; ++t)
          if (has[t * n_views + v] && has[t * n_views + centre_view]) {
            const double o = samples[t * n_views + v][c],
                         cc = samples[t * n_views + centre_view][c];
            so += o;
            sc += cc;
            soo += o * o;
            soc += o * cc;
            ++n;
          }
        if (n < 50) continue;
        const double var = soo - so * so / n;
        if (var <= 1e-6) continue;
        const double gain = (soc - so * sc / n) / var;
        correction[v][c] = gain;
        correction[v][3 + c] = (sc - gain * so) / n;
      }
    }
  }
  const double width = options.band_pixels * kPi / options.width;  // theta_width = m pi / n_i
  thread_local std::vector<uint8_t> tl_known;
  std::vector<uint8_t>& known = tl_known;
  known.assign(texels, 0);
  ParallelFor(options.height, options.threads, [&](int row) {
    for (size_t t = static_cast<size_t>(row) * options.width;
         t < static_cast<size_t>(row + 1) * options.width; ++t) {
      if (!inside[t]) continue;
      double acc[3] = {0, 0, 0}, total = 0;
      const double theta = texel_theta[t];
      for (int v = 0; v < n_views; ++v) {
        if (!has[t * n_views + v]) continue;
        double w;
        if (v == centre_view || centre_view < 0 || centre_view >= n_views) {
          const double a = std::abs(theta);
          w = a <= options.zone_rad - width ? 1.0
              : a >= options.zone_rad + width
                  ? 0.0
                  : 0.5 * (1 + std::sin(0.5 * kPi * (options.zone_rad - a) / width));
        } else {
          // The side camera on this texel's side of the face.
          if ((camera_theta[v] < 0) != (theta < 0)) continue;
          const double a = std::abs(theta);
          w = a <= options.zone_rad - width ? 0.0
              : a >= options.zone_rad + width
                  ? 1.0
                  : 1 - 0.5 * (1 + std::sin(0.5 * kPi * (options.zone_rad - a) / width));
        }
        if (w <= 0) continue;
        for (int c = 0; c < 3; ++c)
          acc[c] += w * (correction[v][c] * samples[t * n_views + v][c] + correction[v][3 + c]);
        total += w;
      }
      if (total <= 0) {
        // The preferred cameras do not see it: the one that faces it most squarely.
        int best = -1;
        for (int v = 0; v < n_views; ++v)
          if (has[t * n_views + v] &&
              (best < 0 || facing[t * n_views + v] > facing[t * n_views + best]))
            best = v;
        if (best >= 0) {
          for (int c = 0; c < 3; ++c)
            acc[c] = correction[best][c] * samples[t * n_views + best][c] + correction[best][3 + c];
          total = 1;
        }
      }
      if (total <= 0) continue;
      known[t] = 1;
      for (int c = 0; c < 3; ++c)
        texture.pixels[t * 3 + c] =
            static_cast<uint8_t>(std::clamp(std::lround(acc[c] / total), 0L, 255L));
    }
  });
  TextureStats counts;
  for (size_t t = 0; t < texels; ++t) {
    counts.inside += inside[t];
    counts.from_camera += known[t];
  }
  if (options.inpaint || options.fill_outside) {
    // Inpainting inside the valid region and the smooth fill outside it: one push-pull from
    // the camera-coloured texels, written where the options ask for it.
    std::vector<uint8_t> write(texels, 0);
    for (size_t t = 0; t < texels; ++t)
      write[t] = !known[t] && (inside[t] ? options.inpaint : options.fill_outside);
    PushPullFill(&texture, known, write);
    if (counts.from_camera > 0)
      for (size_t t = 0; t < texels; ++t)
        if (write[t]) ++(inside[t] ? counts.inpainted : counts.outside_filled);
  }
  if (stats) *stats = counts;
  return texture;
}

Status ReconstructionOptions::Validate() const {
  FACECAST_RETURN_IF_ERROR(meshing.Validate());
  FACECAST_RETURN_IF_ERROR(map.Validate());
  FACECAST_RETURN_IF_ERROR(holes.Validate());
  FACECAST_RETURN_IF_ERROR(texture.Validate());
  FACECAST_RETURN_IF_ERROR(mask_stability.Validate());
  FACECAST_RETURN_IF_ERROR(DisplacementQuantiser(range_mm).Validate());
  if (!(near_mm > 10 && far_mm > near_mm && far_mm < 100000))
    return InvalidArgument("bad near/far capture distances");
  if (threads < 1 || threads > 64) return InvalidArgument("threads outside 1..64");
  return Status::Ok();
}

Result<std::unique_ptr<Reconstructor>> Reconstructor::Create(
    const std::vector<StereoCalibration>& pairs, const std::vector<CameraModel>& colour,
    const ReconstructionOptions& options) {
  FACECAST_RETURN_IF_ERROR(options.Validate());
  if (pairs.empty()) return InvalidArgument("reconstruction needs at least one calibrated pair");
  if (colour.size() != pairs.size())
    return InvalidArgument("one colour camera per stereo pair is needed");
  auto rec = std::unique_ptr<Reconstructor>(new Reconstructor());
  rec->pairs_ = pairs;
  rec->colour_ = colour;
  rec->options_ = options;
  for (const StereoCalibration& pair : pairs) {
    Result<Rectification> rect = ComputeRectification(pair);
    if (!rect.ok()) return rect.status();
    const int lo =
        std::max(1, static_cast<int>(std::floor(rect->DisparityAtDepth(options.far_mm))));
    const int hi = static_cast<int>(std::ceil(rect->DisparityAtDepth(options.near_mm)));
    if (hi < lo + 2) return InvalidArgument("capture volume gives an empty disparity range");
    rec->ranges_.emplace_back(lo, hi);
    rec->rectifications_.push_back(std::move(rect.value()));
  }
  return rec;
}

Result<Reconstruction> Reconstructor::Reconstruct(const RigFrame& images,
                                                  const Ellipsoid* ellipsoid, uint32_t index,
                                                  int64_t timestamp_us,
                                                  const MaskHistory* history) const {
  const auto start = std::chrono::steady_clock::now();
  const int units = static_cast<int>(pairs_.size());
  if (static_cast<int>(images.units.size()) != units)
    return InvalidArgument("reconstruction: " + std::to_string(images.units.size()) +
                           " units of images for " + std::to_string(units) + " calibrated pairs");
  for (int u = 0; u < units; ++u) {
    const RigUnitImages& im = images.units[u];
    if (im.left.empty() || im.right.empty())
      return InvalidArgument("unit " + std::to_string(u) + ": empty IR image");
    if (im.left.width != rectifications_[u].width || im.left.height != rectifications_[u].height ||
        im.right.width != im.left.width || im.right.height != im.left.height)
      return InvalidArgument("unit " + std::to_string(u) +
                             ": IR image size does not match its calibration");
  }
  Reconstruction out;
  out.meshes.resize(units);
  out.disparities.resize(units);
  std::vector<Status> status(units);
  std::vector<double> rectify_ms(units), stereo_ms(units), triangulate_ms(units);
  std::vector<double> rectify_cpu(units), stereo_cpu(units), triangulate_cpu(units);
  ParallelFor(units, options_.threads, [&](int u) {
    auto t0 = std::chrono::steady_clock::now();
    double c0 = ThreadCpuMs();
    const GrayImage l = rectifications_[u].RectifyLeft(images.units[u].left);
    const GrayImage r = rectifications_[u].RectifyRight(images.units[u].right);
    rectify_ms[u] = Ms(t0);
    rectify_cpu[u] = ThreadCpuMs() - c0;
    StereoOptions so = options_.stereo;
    so.min_disparity = ranges_[u].first;
    so.max_disparity = ranges_[u].second;
    // Sweeps on every thread too: a unit left alone in the last round (3 units, 2 threads)
    // still uses both cores; the sweep's output does not depend on its thread count.
    so.threads = std::max(options_.stereo.threads, options_.threads);
    t0 = std::chrono::steady_clock::now();
    c0 = ThreadCpuMs();
    Result<StereoResult> match = MatchStereo(l, r, so);
    stereo_ms[u] = Ms(t0);
    stereo_cpu[u] = ThreadCpuMs() - c0;
    if (!match.ok()) {
      status[u] = match.status().WithContext("unit " + std::to_string(u));
      return;
    }
    t0 = std::chrono::steady_clock::now();
    c0 = ThreadCpuMs();
    Result<TriangleMesh> mesh =
        TriangulateAndMesh(match->disparity, match->score, rectifications_[u], options_.meshing);
    if (!mesh.ok()) {
      status[u] = mesh.status();
      return;
    }
    out.meshes[u] = std::move(mesh.value());
    triangulate_ms[u] = Ms(t0);
    triangulate_cpu[u] = ThreadCpuMs() - c0;
    out.disparities[u] = std::move(match.value());
  });
  for (int u = 0; u < units; ++u) {
    FACECAST_RETURN_IF_ERROR(status[u]);
    out.stats.rectify_ms += rectify_ms[u];
    out.stats.stereo_ms += stereo_ms[u];
    out.stats.triangulate_ms += triangulate_ms[u];
    out.stats.rectify_cpu_ms += rectify_cpu[u];
    // The sweep helpers' CPU is reported by the matcher, not seen by this thread's clock.
    const StereoStats& st = out.disparities[u].stats;
    out.stats.stereo_cpu_ms +=
        std::max(stereo_cpu[u], st.coarse_cpu_ms + st.dense_cpu_ms + st.consistency_cpu_ms +
                                    st.post_cpu_ms + st.refine_cpu_ms);
    out.stats.triangulate_cpu_ms += triangulate_cpu[u];
    out.stats.stereo.push_back(out.disparities[u].stats);
  }
  Ellipsoid e;
  if (ellipsoid) {
    e = *ellipsoid;
  } else {
    std::vector<Eigen::Vector3f> points;
    for (const TriangleMesh& m : out.meshes)
      points.insert(points.end(), m.vertices.begin(), m.vertices.end());
    if (points.empty()) return InvalidData("reconstruction: no surface points were matched");
    e = EllipsoidFromPoints(points, options_.map.alpha);
  }
  MapOntoEllipsoid(images, e, index, timestamp_us, history, &out);
  out.stats.total_ms = Ms(start);
  return out;
}

Result<Reconstruction> Reconstructor::Remap(const RigFrame& images, Reconstruction measured,
                                            const Ellipsoid& ellipsoid, uint32_t index,
                                            int64_t timestamp_us,
                                            const MaskHistory* history) const {
  const auto start = std::chrono::steady_clock::now();
  const size_t units = pairs_.size();
  if (images.units.size() != units || measured.meshes.size() != units)
    return InvalidArgument("remap: " + std::to_string(images.units.size()) + " units of images, " +
                           std::to_string(measured.meshes.size()) + " measured meshes for " +
                           std::to_string(units) + " calibrated pairs");
  FACECAST_RETURN_IF_ERROR(ellipsoid.Validate().WithContext("remap"));
  ReconstructionStats& st = measured.stats;
  st.map_ms = st.fuse_ms = st.holes_ms = st.texture_ms = 0;
  st.map_cpu_ms = st.fuse_cpu_ms = st.holes_cpu_ms = st.texture_cpu_ms = 0;
  st.mapped = st.filled = st.non_injective = 0;
  const double measured_ms = st.total_ms;
  st.texture = {};
  st.mask = {};
  MapOntoEllipsoid(images, ellipsoid, index, timestamp_us, history, &measured);
  st.total_ms = measured_ms + Ms(start);
  return measured;
}

void Reconstructor::MapOntoEllipsoid(const RigFrame& images, const Ellipsoid& e, uint32_t index,
                                     int64_t timestamp_us, const MaskHistory* history,
                                     Reconstruction* out_ptr) const {
  Reconstruction& out = *out_ptr;
  const int units = static_cast<int>(pairs_.size());
  auto t0 = std::chrono::steady_clock::now();
  out.views.resize(units);
  out.stats.map_cpu_ms = ParallelFor(units, options_.threads, [&](int u) {
    out.views[u] = MapMeshToEllipsoid(out.meshes[u], e, options_.map);
  });
  out.stats.map_ms = Ms(t0);
  t0 = std::chrono::steady_clock::now();
  double c0 = ThreadCpuMs();
  out.fused = FuseViews(out.views);
  out.stats.fuse_ms = Ms(t0);
  out.stats.fuse_cpu_ms = ThreadCpuMs() - c0;
  out.stats.mapped = static_cast<int64_t>(out.fused.ValidCount());
  for (const ViewMap& v : out.views) out.stats.non_injective += v.non_injective;
  t0 = std::chrono::steady_clock::now();
  c0 = ProcessCpuMs();
  HoleFillingOptions holes = options_.holes;
  holes.threads = std::max(holes.threads, options_.threads);
  out.stats.filled = FillHoles(&out.fused, holes);
  out.stats.holes_ms = Ms(t0);
  if (history && options_.mask_stability.enabled)
    out.mask_history =
        StabiliseMask(&out.fused, *history, options_.mask_stability, &out.stats.mask);
  out.stats.holes_cpu_ms = ProcessCpuMs() - c0;
  t0 = std::chrono::steady_clock::now();
  c0 = ProcessCpuMs();
  std::vector<ImageRgb8> colour_images;
  for (const RigUnitImages& im : images.units) colour_images.push_back(im.colour);
  TextureOptions texture = options_.texture;
  texture.threads = std::max(texture.threads, options_.threads);
  out.frame.texture = BlendTexture(out.fused, out.views, e, options_.map, colour_, colour_images,
                                   units / 2, texture, &out.stats.texture);
  out.stats.texture_ms = Ms(t0);
  out.stats.texture_cpu_ms = ProcessCpuMs() - c0;
  out.frame.displacement = DisplacementQuantiser(options_.range_mm).Pack(out.fused);
  out.frame.ellipsoid = e;
  out.frame.index = index;
  out.frame.timestamp_us = timestamp_us;
}

}  // namespace facecast
