#include "facecast/capture/reconstruction.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <thread>

#include <Eigen/Dense>

namespace facecast {
namespace {

constexpr double kPi = 3.14159265358979323846;

double Ms(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - since).count();
}

template <typename Body>
void ParallelFor(int count, int threads, const Body& body) {
  std::atomic<int> next{0};
  auto worker = [&] {
    for (int k = next++; k < count; k = next++) body(k);
  };
  std::vector<std::thread> pool;
  for (int k = 1; k < std::min(std::max(1, threads), count); ++k) pool.emplace_back(worker);
  worker();
  for (auto& t : pool) t.join();
}

// Bilinear sample of a map; false unless all four neighbours are valid.
bool SampleMap(const DisplacementMap& map, double column, double row, double* value) {
  const int i0 = static_cast<int>(std::floor(column)), j0 = static_cast<int>(std::floor(row));
  if (i0 < 0 || j0 < 0 || i0 + 1 >= map.width || j0 + 1 >= map.height) return false;
  const double fx = column - i0, fy = row - j0;
  double acc = 0;
  for (int dj = 0; dj < 2; ++dj)
    for (int di = 0; di < 2; ++di) {
      const size_t k = map.Index(i0 + di, j0 + dj);
      if (!map.mask[k]) return false;
      acc += (di ? fx : 1 - fx) * (dj ? fy : 1 - fy) * map.distance_mm[k];
    }
  *value = acc;
  return true;
}

bool SampleColour(const ImageRgb8& image, const Eigen::Vector2d& px, double rgb[3]) {
  const int x0 = static_cast<int>(std::floor(px.x())), y0 = static_cast<int>(std::floor(px.y()));
  if (x0 < 0 || y0 < 0 || x0 + 1 >= image.width || y0 + 1 >= image.height) return false;
  const double fx = px.x() - x0, fy = px.y() - y0;
  for (int c = 0; c < 3; ++c) {
    rgb[c] = (1 - fx) * (1 - fy) * image.At(x0, y0)[c] + fx * (1 - fy) * image.At(x0 + 1, y0)[c] +
             (1 - fx) * fy * image.At(x0, y0 + 1)[c] + fx * fy * image.At(x0 + 1, y0 + 1)[c];
  }
  return true;
}

}  // namespace

Eigen::Vector3d TriangulatePoint(const Eigen::Matrix<double, 3, 4>& pl, const Eigen::Matrix<double, 3, 4>& pr,
                                 const Eigen::Vector2d& ul, const Eigen::Vector2d& ur) {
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
  // Precompute the inverses once (eq. 3.13 is linear in a and b).
  Eigen::Matrix4d ml = Eigen::Matrix4d::Identity(), mr = Eigen::Matrix4d::Identity();
  ml.topRows<3>() = rect.left_projection;
  mr.topRows<3>() = rect.right_projection;
  const Eigen::Matrix4d il = ml.inverse(), ir = mr.inverse();
  const Eigen::Vector4d delta = ir.col(3) - il.col(3);
  for (int y = 0; y < disparity.height; ++y)
    for (int x = 0; x < disparity.width; ++x) {
      const size_t k = static_cast<size_t>(y) * disparity.width + x;
      const float d = disparity.values[k];
      if (d <= 0) continue;
      const Eigen::Vector4d p = il.leftCols<3>() * Eigen::Vector3d(x, y, 1.0);
      const Eigen::Vector4d q = ir.leftCols<3>() * Eigen::Vector3d(x - d, y, 1.0);
      // Normal equations of [p -q] (a b)^T = delta.
      const double pp = p.dot(p), pq = p.dot(q), qq = q.dot(q);
      const double det = pp * qq - pq * pq;
      if (std::abs(det) < 1e-18) continue;
      const double pd = p.dot(delta), qd = -q.dot(delta);
      const double a = (qq * pd + pq * qd) / det, b = (pq * pd + pp * qd) / det;
      const Eigen::Vector4d xl = a * p + il.col(3), xr = b * q + ir.col(3);
      range.points[k] = (0.5 * (xl.head<3>() + xr.head<3>())).cast<float>();
      range.score[k] = score.empty() ? 1.0f : std::max(1e-3f, score.values[k]);
      range.valid[k] = 1;
    }
  return range;
}

Status MeshingOptions::Validate() const {
  if (!(max_edge_mm > 0 && max_edge_mm < 1000)) return InvalidArgument("max edge outside (0, 1000) mm");
  return Status::Ok();
}

TriangleMesh MeshRangeImage(const RangeImage& range, const MeshingOptions& options) {
  TriangleMesh mesh;
  std::vector<int64_t> id(range.points.size(), -1);
  for (size_t k = 0; k < range.points.size(); ++k)
    if (range.valid[k]) {
      id[k] = static_cast<int64_t>(mesh.vertices.size());
      mesh.vertices.push_back(range.points[k]);
      mesh.confidence.push_back(range.score[k]);
    }
  const float max2 = static_cast<float>(options.max_edge_mm * options.max_edge_mm);
  auto ok = [&](int64_t a, int64_t b) { return (mesh.vertices[a] - mesh.vertices[b]).squaredNorm() < max2; };
  auto add = [&](int64_t a, int64_t b, int64_t c) {
    if (ok(a, b) && ok(b, c) && ok(a, c))
      mesh.faces.push_back({static_cast<uint32_t>(a), static_cast<uint32_t>(b), static_cast<uint32_t>(c)});
  };
  const int W = range.width;
  for (int y = 0; y + 1 < range.height; ++y)
    for (int x = 0; x + 1 < W; ++x) {
      const size_t k = static_cast<size_t>(y) * W + x;
      const int64_t a = id[k], b = id[k + 1], c = id[k + W], d = id[k + W + 1];
      const int count = (a >= 0) + (b >= 0) + (c >= 0) + (d >= 0);
      if (count == 4) {
        if ((mesh.vertices[a] - mesh.vertices[d]).squaredNorm() <= (mesh.vertices[b] - mesh.vertices[c]).squaredNorm()) {
          add(a, c, d);
          add(a, d, b);
        } else {
          add(a, c, b);
          add(b, c, d);
        }
      } else if (count == 3) {
        if (a < 0) add(b, c, d);
        else if (b < 0) add(a, c, d);
        else if (c < 0) add(a, d, b);
        else add(a, c, b);
      }
    }
  return mesh;
}

Ellipsoid EllipsoidFromPoints(const std::vector<Eigen::Vector3f>& points, double alpha, double radius) {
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

ViewMap MapMeshToEllipsoid(const TriangleMesh& mesh, const Ellipsoid& ellipsoid, const MapGeometry& geometry) {
  ViewMap view;
  view.map = DisplacementMap(geometry.width, geometry.height);
  view.weight.assign(static_cast<size_t>(geometry.width) * geometry.height, 0.0f);
  view.multiple.assign(view.weight.size(), 0);
  const double max_span = 0.25 * (geometry.theta_max - geometry.theta_min);
  const Eigen::Vector3d c = ellipsoid.centre;
  for (const auto& f : mesh.faces) {
    double th[3], ph[3], col[3], row[3];
    bool ok = true;
    for (int k = 0; k < 3 && ok; ++k) {
      ok = ellipsoid.Angles(mesh.vertices[f[k]].cast<double>(), &th[k], &ph[k]);
      col[k] = geometry.Column(th[k]);
      row[k] = geometry.Row(ph[k]);
    }
    if (!ok) continue;
    if (std::max({th[0], th[1], th[2]}) - std::min({th[0], th[1], th[2]}) > max_span) continue;  // wraps
    const int i0 = std::max(0, static_cast<int>(std::ceil(std::min({col[0], col[1], col[2]}))));
    const int i1 = std::min(geometry.width - 1, static_cast<int>(std::floor(std::max({col[0], col[1], col[2]}))));
    const int j0 = std::max(0, static_cast<int>(std::ceil(std::min({row[0], row[1], row[2]}))));
    const int j1 = std::min(geometry.height - 1, static_cast<int>(std::floor(std::max({row[0], row[1], row[2]}))));
    if (i0 > i1 || j0 > j1) continue;
    // Appendix D: b0 is twice the signed area in the (theta, phi) plane.
    const double b0 = (th[1] - th[0]) * (ph[2] - ph[0]) - (th[2] - th[0]) * (ph[1] - ph[0]);
    if (std::abs(b0) < 1e-18) continue;
    const Eigen::Vector3d v0 = mesh.vertices[f[0]].cast<double>();
    const Eigen::Vector3d normal = (mesh.vertices[f[1]].cast<double>() - v0).cross(mesh.vertices[f[2]].cast<double>() - v0);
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
          w = static_cast<float>(b1 * mesh.confidence[f[0]] + b2 * mesh.confidence[f[1]] + b3 * mesh.confidence[f[2]]);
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
  if (!(beta >= 0) || max_radius < 1 || max_radius > 64) return InvalidArgument("bad hole filling beta or radius");
  return Status::Ok();
}

int64_t FillHoles(DisplacementMap* map, const HoleFillingOptions& options) {
  const int W = map->width, H = map->height;
  const std::vector<uint8_t>& m = map->mask;
  // Fig. 4.6: M -> closing Mc -> holes Mh = Mc - M -> neighbourhood Mn = dilate(Mh) AND M.
  const std::vector<uint8_t> mc = Erode(Dilate(m, W, H, options.closing_size), W, H, options.closing_size);
  std::vector<uint8_t> mh(m.size());
  for (size_t k = 0; k < m.size(); ++k) mh[k] = mc[k] && !m[k];
  std::vector<uint8_t> mn = Dilate(mh, W, H, options.neighbourhood_size);
  for (size_t k = 0; k < m.size(); ++k) mn[k] = mn[k] && m[k];
  std::vector<double> filled_value(m.size(), 0.0);
  std::vector<uint8_t> filled(m.size(), 0);
  int64_t count = 0;
  const int r = options.max_radius;
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      if (!mh[map->Index(x, y)]) continue;
      Eigen::Matrix<double, 6, 6> ata = Eigen::Matrix<double, 6, 6>::Zero();
      Eigen::Matrix<double, 6, 1> atb = Eigen::Matrix<double, 6, 1>::Zero();
      int samples = 0;
      for (int dy = -r; dy <= r; ++dy)
        for (int dx = -r; dx <= r; ++dx) {
          const int sx = x + dx, sy = y + dy;
          if (sx < 0 || sy < 0 || sx >= W || sy >= H || !mn[map->Index(sx, sy)]) continue;
          const double d2 = dx * dx + dy * dy;
          const double w = std::exp(-options.beta * d2) / d2;  // eq. 4.11
          Eigen::Matrix<double, 6, 1> a;
          a << 1, dx, dy, dx * dx, dy * dy, dx * dy;  // eq. 4.12
          ata += w * a * a.transpose();
          atb += w * map->distance_mm[map->Index(sx, sy)] * a;
          ++samples;
        }
      if (samples < 6) continue;
      const Eigen::Matrix<double, 6, 1> coefficients = ata.ldlt().solve(atb);
      if (!std::isfinite(coefficients(0)) || coefficients(0) <= 0) continue;
      filled_value[map->Index(x, y)] = coefficients(0);
      filled[map->Index(x, y)] = 1;
      ++count;
    }
  for (size_t k = 0; k < m.size(); ++k)
    if (filled[k]) {
      map->distance_mm[k] = filled_value[k];
      map->mask[k] = 1;
    }
  return count;
}

Status TextureOptions::Validate() const {
  if (width < 2 || height < 2 || width > MapGeometry::kMaxDimension || height > MapGeometry::kMaxDimension)
    return InvalidArgument("texture size outside 2..4096");
  if (band_pixels < 1 || band_pixels > 256 || !(zone_rad > 0 && zone_rad < kPi / 2))
    return InvalidArgument("bad texture blending band");
  return Status::Ok();
}

TextureMap BlendTexture(const DisplacementMap& fused, const std::vector<ViewMap>& views, const Ellipsoid& ellipsoid,
                        const MapGeometry& geometry, const std::vector<CameraModel>& cameras,
                        const std::vector<ImageRgb8>& images, int centre_view, const TextureOptions& options) {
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
  const size_t texels = static_cast<size_t>(options.width) * options.height;
  std::vector<std::array<float, 3>> samples(texels * n_views);
  std::vector<uint8_t> has(texels * n_views, 0);
  std::vector<double> texel_theta(texels, 0.0);
  for (int y = 0; y < options.height; ++y)
    for (int x = 0; x < options.width; ++x) {
      const double theta = tex_geometry.Theta(x), phi = tex_geometry.Phi(y);
      const size_t t = static_cast<size_t>(y) * options.width + x;
      texel_theta[t] = theta;
      double d;
      if (!SampleMap(fused, geometry.Column(theta), geometry.Row(phi), &d)) continue;
      const Eigen::Vector3d point = ellipsoid.centre + d * ellipsoid.Ray(theta, phi);
      const int mi = std::clamp(static_cast<int>(std::lround(geometry.Column(theta))), 0, geometry.width - 1);
      const int mj = std::clamp(static_cast<int>(std::lround(geometry.Row(phi))), 0, geometry.height - 1);
      for (int v = 0; v < n_views; ++v) {
        if (!views[v].map.mask[views[v].map.Index(mi, mj)]) continue;  // not seen by this unit
        Eigen::Vector2d px;
        double depth;
        double rgb[3];
        if (!cameras[v].Project(point, &px, &depth) || !SampleColour(images[v], px, rgb)) continue;
        if (rgb[0] + rgb[1] + rgb[2] <= 0) continue;  // background
        samples[t * n_views + v] = {static_cast<float>(rgb[0]), static_cast<float>(rgb[1]), static_cast<float>(rgb[2])};
        has[t * n_views + v] = 1;
      }
    }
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
            const double o = samples[t * n_views + v][c], cc = samples[t * n_views + centre_view][c];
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
  for (size_t t = 0; t < texels; ++t) {
    double acc[3] = {0, 0, 0}, total = 0;
    const double theta = texel_theta[t];
    for (int v = 0; v < n_views; ++v) {
      if (!has[t * n_views + v]) continue;
      double w;
      if (v == centre_view || centre_view < 0 || centre_view >= n_views) {
        const double a = std::abs(theta);
        w = a <= options.zone_rad - width ? 1.0
            : a >= options.zone_rad + width ? 0.0
                                            : 0.5 * (1 + std::sin(0.5 * kPi * (options.zone_rad - a) / width));
      } else {
        // The side camera on this texel's side of the face.
        if ((camera_theta[v] < 0) != (theta < 0)) continue;
        const double a = std::abs(theta);
        w = a <= options.zone_rad - width ? 0.0
            : a >= options.zone_rad + width ? 1.0
                                            : 1 - 0.5 * (1 + std::sin(0.5 * kPi * (options.zone_rad - a) / width));
      }
      if (w <= 0) continue;
      for (int c = 0; c < 3; ++c) acc[c] += w * (correction[v][c] * samples[t * n_views + v][c] + correction[v][3 + c]);
      total += w;
    }
    if (total <= 0) {  // the preferred camera did not see it: any camera that did
      for (int v = 0; v < n_views; ++v)
        if (has[t * n_views + v]) {
          for (int c = 0; c < 3; ++c) acc[c] += correction[v][c] * samples[t * n_views + v][c] + correction[v][3 + c];
          total += 1;
        }
    }
    if (total <= 0) continue;
    for (int c = 0; c < 3; ++c)
      texture.pixels[t * 3 + c] = static_cast<uint8_t>(std::clamp(std::lround(acc[c] / total), 0L, 255L));
  }
  return texture;
}

Status ReconstructionOptions::Validate() const {
  FACECAST_RETURN_IF_ERROR(meshing.Validate());
  FACECAST_RETURN_IF_ERROR(map.Validate());
  FACECAST_RETURN_IF_ERROR(holes.Validate());
  FACECAST_RETURN_IF_ERROR(texture.Validate());
  FACECAST_RETURN_IF_ERROR(DisplacementQuantiser(range_mm).Validate());
  if (!(near_mm > 10 && far_mm > near_mm && far_mm < 100000)) return InvalidArgument("bad near/far capture distances");
  if (threads < 1 || threads > 64) return InvalidArgument("threads outside 1..64");
  return Status::Ok();
}

Result<std::unique_ptr<Reconstructor>> Reconstructor::Create(const std::vector<StereoCalibration>& pairs,
                                                             const std::vector<CameraModel>& colour,
                                                             const ReconstructionOptions& options) {
  FACECAST_RETURN_IF_ERROR(options.Validate());
  if (pairs.empty()) return InvalidArgument("reconstruction needs at least one calibrated pair");
  if (colour.size() != pairs.size()) return InvalidArgument("one colour camera per stereo pair is needed");
  auto rec = std::unique_ptr<Reconstructor>(new Reconstructor());
  rec->pairs_ = pairs;
  rec->colour_ = colour;
  rec->options_ = options;
  for (const StereoCalibration& pair : pairs) {
    Result<Rectification> rect = ComputeRectification(pair);
    if (!rect.ok()) return rect.status();
    const int lo = std::max(1, static_cast<int>(std::floor(rect->DisparityAtDepth(options.far_mm))));
    const int hi = static_cast<int>(std::ceil(rect->DisparityAtDepth(options.near_mm)));
    if (hi < lo + 2) return InvalidArgument("capture volume gives an empty disparity range");
    rec->ranges_.emplace_back(lo, hi);
    rec->rectifications_.push_back(std::move(rect.value()));
  }
  return rec;
}

Result<Reconstruction> Reconstructor::Reconstruct(const RigFrame& images, const Ellipsoid* ellipsoid, uint32_t index,
                                                  int64_t timestamp_us) const {
  const auto start = std::chrono::steady_clock::now();
  const int units = static_cast<int>(pairs_.size());
  if (static_cast<int>(images.units.size()) != units)
    return InvalidArgument("reconstruction: " + std::to_string(images.units.size()) + " units of images for " +
                           std::to_string(units) + " calibrated pairs");
  for (int u = 0; u < units; ++u) {
    const RigUnitImages& im = images.units[u];
    if (im.left.empty() || im.right.empty()) return InvalidArgument("unit " + std::to_string(u) + ": empty IR image");
    if (im.left.width != rectifications_[u].width || im.left.height != rectifications_[u].height ||
        im.right.width != im.left.width || im.right.height != im.left.height)
      return InvalidArgument("unit " + std::to_string(u) + ": IR image size does not match its calibration");
  }
  Reconstruction out;
  out.meshes.resize(units);
  out.disparities.resize(units);
  std::vector<RangeImage> ranges(units);
  std::vector<Status> status(units);
  std::vector<double> rectify_ms(units), stereo_ms(units), triangulate_ms(units);
  ParallelFor(units, options_.threads, [&](int u) {
    auto t0 = std::chrono::steady_clock::now();
    const GrayImage l = rectifications_[u].RectifyLeft(images.units[u].left);
    const GrayImage r = rectifications_[u].RectifyRight(images.units[u].right);
    rectify_ms[u] = Ms(t0);
    StereoOptions so = options_.stereo;
    so.min_disparity = ranges_[u].first;
    so.max_disparity = ranges_[u].second;
    so.threads = std::max(1, options_.stereo.threads);
    t0 = std::chrono::steady_clock::now();
    Result<StereoResult> match = MatchStereo(l, r, so);
    stereo_ms[u] = Ms(t0);
    if (!match.ok()) {
      status[u] = match.status().WithContext("unit " + std::to_string(u));
      return;
    }
    t0 = std::chrono::steady_clock::now();
    Result<RangeImage> range = TriangulateDisparity(match->disparity, match->score, rectifications_[u]);
    if (!range.ok()) {
      status[u] = range.status();
      return;
    }
    out.meshes[u] = MeshRangeImage(*range, options_.meshing);
    triangulate_ms[u] = Ms(t0);
    ranges[u] = std::move(range.value());
    out.disparities[u] = std::move(match.value());
  });
  for (int u = 0; u < units; ++u) {
    FACECAST_RETURN_IF_ERROR(status[u]);
    out.stats.rectify_ms += rectify_ms[u];
    out.stats.stereo_ms += stereo_ms[u];
    out.stats.triangulate_ms += triangulate_ms[u];
    out.stats.stereo.push_back(out.disparities[u].stats);
  }
  Ellipsoid e;
  if (ellipsoid) {
    e = *ellipsoid;
  } else {
    std::vector<Eigen::Vector3f> points;
    for (const TriangleMesh& m : out.meshes) points.insert(points.end(), m.vertices.begin(), m.vertices.end());
    if (points.empty()) return InvalidData("reconstruction: no surface points were matched");
    e = EllipsoidFromPoints(points, options_.map.alpha);
  }
  auto t0 = std::chrono::steady_clock::now();
  out.views.resize(units);
  ParallelFor(units, options_.threads, [&](int u) { out.views[u] = MapMeshToEllipsoid(out.meshes[u], e, options_.map); });
  out.stats.map_ms = Ms(t0);
  t0 = std::chrono::steady_clock::now();
  out.fused = FuseViews(out.views);
  out.stats.fuse_ms = Ms(t0);
  out.stats.mapped = static_cast<int64_t>(out.fused.ValidCount());
  for (const ViewMap& v : out.views) out.stats.non_injective += v.non_injective;
  t0 = std::chrono::steady_clock::now();
  out.stats.filled = FillHoles(&out.fused, options_.holes);
  out.stats.holes_ms = Ms(t0);
  t0 = std::chrono::steady_clock::now();
  std::vector<ImageRgb8> colour_images;
  for (const RigUnitImages& im : images.units) colour_images.push_back(im.colour);
  out.frame.texture = BlendTexture(out.fused, out.views, e, options_.map, colour_, colour_images, units / 2, options_.texture);
  out.stats.texture_ms = Ms(t0);
  out.frame.displacement = DisplacementQuantiser(options_.range_mm).Pack(out.fused);
  out.frame.ellipsoid = e;
  out.frame.index = index;
  out.frame.timestamp_us = timestamp_us;
  out.stats.total_ms = Ms(start);
  return out;
}

}  // namespace facecast
