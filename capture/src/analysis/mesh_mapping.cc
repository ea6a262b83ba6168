#include "facecast/capture/analysis/mesh_mapping.h"

#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>

#include "map_rays.h"

namespace facecast {
namespace {

using analysis::AxisLengths;
using analysis::Frame;
using analysis::PixelLocator;
using analysis::RayTable;

// Moeller-Trumbore ray (origin 0, direction d) against triangle abc; distance or -1.
double RayTriangle(const Eigen::Vector3d& d, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                   const Eigen::Vector3d& c, double* bary_b = nullptr, double* bary_c = nullptr) {
  const Eigen::Vector3d e1 = b - a, e2 = c - a;
  const Eigen::Vector3d pv = d.cross(e2);
  const double det = e1.dot(pv);
  if (std::abs(det) < 1e-14) return -1;
  const double inv = 1.0 / det;
  const Eigen::Vector3d tv = -a;
  const double u = tv.dot(pv) * inv;
  if (u < -1e-12 || u > 1 + 1e-12) return -1;
  const Eigen::Vector3d qv = tv.cross(e1);
  const double v = d.dot(qv) * inv;
  if (v < -1e-12 || u + v > 1 + 1e-12) return -1;
  const double t = e2.dot(qv) * inv;
  if (bary_b) *bary_b = u;
  if (bary_c) *bary_c = v;
  return t > 0 ? t : -1;
}

}  // namespace

Ellipsoid FaceEllipsoid(const TriangleMesh& mesh, double alpha) {
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d hi = -lo;
  for (const Eigen::Vector3f& vf : mesh.vertices) {
    const Eigen::Vector3d v = vf.cast<double>();
    lo = lo.cwiseMin(v);
    hi = hi.cwiseMax(v);
  }
  return Ellipsoid::AxisAligned(0.5 * (lo + hi), 0.5 * (hi.x() - lo.x()), alpha);
}

Result<DisplacementMap> MapMesh(const TriangleMesh& mesh, const Eigen::Isometry3d& placement,
                                const Ellipsoid& ellipsoid, const MapGeometry& geometry) {
  return MapMesh(mesh, placement, ellipsoid, geometry, nullptr);
}

Result<DisplacementMap> MapMesh(const TriangleMesh& mesh, const Eigen::Isometry3d& placement,
                                const Ellipsoid& ellipsoid, const MapGeometry& geometry,
                                std::vector<MeshHit>* hits) {
  FACECAST_RETURN_IF_ERROR(geometry.Validate());
  FACECAST_RETURN_IF_ERROR(ellipsoid.Validate());
  if (mesh.vertices.empty() || mesh.faces.empty()) return InvalidArgument("empty mesh");
  const int w = geometry.width, h = geometry.height;
  RayTable rays;
  rays.Build(geometry, AxisLengths(ellipsoid));
  const PixelLocator locate(geometry, rays.lengths);
  const Eigen::Matrix3d to_local = Frame(ellipsoid).transpose();
  std::vector<Eigen::Vector3d> local(mesh.vertices.size());
  std::vector<Eigen::Vector2d> pixel(mesh.vertices.size());
  std::vector<uint8_t> located(mesh.vertices.size());
  for (size_t k = 0; k < local.size(); ++k) {
    local[k] = to_local * (placement * mesh.vertices[k].cast<double>() - ellipsoid.centre);
    located[k] = locate.Locate(local[k], &pixel[k].x(), &pixel[k].y());
  }
  DisplacementMap map(w, h);
  if (hits) hits->assign(map.mask.size(), MeshHit{});
  for (size_t n = 0; n < mesh.faces.size(); ++n) {
    const auto& t = mesh.faces[n];
    if (static_cast<size_t>(std::max({t[0], t[1], t[2]})) >= local.size())
      return InvalidArgument("mesh face index out of range");
    if (!located[t[0]] || !located[t[1]] || !located[t[2]]) continue;
    const Eigen::Vector2d lo = pixel[t[0]].cwiseMin(pixel[t[1]]).cwiseMin(pixel[t[2]]);
    const Eigen::Vector2d hi = pixel[t[0]].cwiseMax(pixel[t[1]]).cwiseMax(pixel[t[2]]);
    if (hi.x() - lo.x() > w / 2.0 || hi.y() - lo.y() > h / 2.0) continue;  // wraps or huge
    const int i0 = std::max(0, static_cast<int>(std::ceil(lo.x())) - 1);
    const int i1 = std::min(w - 1, static_cast<int>(std::floor(hi.x())) + 1);
    const int j0 = std::max(0, static_cast<int>(std::ceil(lo.y())) - 1);
    const int j1 = std::min(h - 1, static_cast<int>(std::floor(hi.y())) + 1);
    for (int j = j0; j <= j1; ++j)
      for (int i = i0; i <= i1; ++i) {
        const size_t k = static_cast<size_t>(j) * w + i;
        double b1 = 0, b2 = 0;
        const double s =
            RayTriangle(rays.local[k], local[t[0]], local[t[1]], local[t[2]], &b1, &b2);
        if (s > 0 && (!map.mask[k] || s > map.distance_mm[k])) {
          map.distance_mm[k] = s;
          map.mask[k] = 1;
          if (hits)
            (*hits)[k] = {static_cast<int>(n), static_cast<float>(b1), static_cast<float>(b2)};
        }
      }
  }
  return map;
}

Result<TextureMap> MapMeshTexture(const TriangleMesh& mesh, const ImageRgb8& texture,
                                  const Eigen::Isometry3d& placement, const Ellipsoid& ellipsoid,
                                  const MapGeometry& geometry, int width, int height,
                                  std::vector<uint8_t>* covered) {
  if (!mesh.textured()) return InvalidArgument("the mesh has no texture coordinates");
  if (texture.empty() || texture.width <= 0 || texture.height <= 0 ||
      texture.pixels.size() != static_cast<size_t>(texture.width) * texture.height * 3)
    return InvalidArgument("empty or malformed texture image");
  if (width < 1 || height < 1 || width > MapGeometry::kMaxDimension ||
      height > MapGeometry::kMaxDimension)
    return InvalidArgument("texture map size outside 1 .. 4096");
  if (mesh.uv_faces.size() != mesh.faces.size())
    return InvalidArgument("texture corners for some faces only");
  // The texture's rays: the map's (theta, phi) domain at the texture's own size (format §4).
  MapGeometry g = geometry;
  g.width = width;
  g.height = height;
  std::vector<MeshHit> hits;
  Result<DisplacementMap> map = MapMesh(mesh, placement, ellipsoid, g, &hits);
  if (!map.ok()) return map.status();
  TextureMap out(width, height);
  if (covered) covered->assign(hits.size(), 0);
  // Bilinear read at continuous pixel coordinates, clamped to the edges.
  auto sample = [&](double x, double y, int channel) {
    x = std::clamp(x, 0.0, texture.width - 1.0);
    y = std::clamp(y, 0.0, texture.height - 1.0);
    const int x0 = static_cast<int>(x), y0 = static_cast<int>(y);
    const int x1 = std::min(x0 + 1, texture.width - 1), y1 = std::min(y0 + 1, texture.height - 1);
    const double fx = x - x0, fy = y - y0;
    const double top = (1 - fx) * texture.At(x0, y0)[channel] + fx * texture.At(x1, y0)[channel];
    const double bottom = (1 - fx) * texture.At(x0, y1)[channel] + fx * texture.At(x1, y1)[channel];
    return (1 - fy) * top + fy * bottom;
  };
  double sum[3] = {0, 0, 0};
  size_t hit_count = 0;
  for (size_t k = 0; k < hits.size(); ++k) {
    const MeshHit& hit = hits[k];
    if (hit.triangle < 0) continue;
    const auto& corners = mesh.uv_faces[static_cast<size_t>(hit.triangle)];
    for (uint32_t index : corners)
      if (index >= mesh.uvs.size()) return InvalidArgument("texture coordinate index out of range");
    const Eigen::Vector2d uv = (1.0 - hit.b1 - hit.b2) * mesh.uvs[corners[0]].cast<double>() +
                               hit.b1 * mesh.uvs[corners[1]].cast<double>() +
                               hit.b2 * mesh.uvs[corners[2]].cast<double>();
    // OBJ uv (v up, origin bottom-left) to continuous pixel coordinates (row 0 at the top).
    const double x = uv.x() * texture.width - 0.5;
    const double y = (1.0 - uv.y()) * texture.height - 0.5;
    uint8_t* p = &out.pixels[k * 3];
    for (int c = 0; c < 3; ++c) {
      p[c] = static_cast<uint8_t>(std::clamp(std::lround(sample(x, y, c)), 0L, 255L));
      sum[c] += p[c];
    }
    ++hit_count;
    if (covered) (*covered)[k] = 1;
  }
  if (hit_count > 0) {
    uint8_t fill[3];
    for (int c = 0; c < 3; ++c) fill[c] = static_cast<uint8_t>(std::lround(sum[c] / hit_count));
    for (size_t k = 0; k < hits.size(); ++k)
      if (hits[k].triangle < 0) std::memcpy(&out.pixels[k * 3], fill, 3);
  }
  return out;
}

Result<DisplacementMap> MapProceduralHead(const ProceduralHead& head, double opening,
                                          const Eigen::Isometry3d& placement,
                                          const Ellipsoid& ellipsoid, const MapGeometry& geometry) {
  FACECAST_RETURN_IF_ERROR(geometry.Validate());
  FACECAST_RETURN_IF_ERROR(ellipsoid.Validate());
  if (!(opening >= 0 && opening <= 1)) return InvalidArgument("mouth opening outside [0, 1]");
  const int w = geometry.width, h = geometry.height;
  RayTable rays;
  rays.Build(geometry, AxisLengths(ellipsoid));
  const Eigen::Isometry3d to_head = placement.inverse();
  const Eigen::Vector3d origin = to_head * ellipsoid.centre;
  const Eigen::Matrix3d to_head_dir = to_head.linear() * Frame(ellipsoid);
  DisplacementMap map(w, h);
  for (size_t k = 0; k < map.distance_mm.size(); ++k) {
    const Eigen::Vector3d u = to_head_dir * rays.local[k];
    // Signed gap |y| - R(y / |y|) at y = origin + s u (negative inside); false where the
    // head has no measurable surface in that direction.
    auto gap = [&](double s, double* g) {
      const Eigen::Vector3d y = origin + s * u;
      const double n = y.norm();
      if (n < 1e-9) {
        *g = -1;
        return true;
      }
      const double radius = head.SurfaceRadius(y / n, opening);
      if (radius <= 0) return false;
      *g = n - radius;
      return true;
    };
    // Start on the sphere of the radius seen along u from the head centre.
    const double r0 = head.SurfaceRadius(u, opening);
    const double b = origin.dot(u);
    const double disc = b * b - origin.squaredNorm() + std::pow(r0 > 0 ? r0 : 100.0, 2);
    if (disc < 0) continue;
    double s1 = -b + std::sqrt(disc), g1;
    if (!(s1 > 0) || !gap(s1, &g1)) continue;
    // Walk outwards from inside (inwards from outside) until the sign changes.
    double inside = s1, outside = s1;
    bool bracketed = false;
    double step = g1 < 0 ? 2.0 : -2.0, sa = s1, ga = g1;
    for (int n = 0; n < 60 && !bracketed; ++n) {
      const double sb = sa + step;
      double gb;
      if (!(sb > 0) || !gap(sb, &gb)) break;
      if ((gb < 0) != (ga < 0)) {
        inside = ga < 0 ? sa : sb;
        outside = ga < 0 ? sb : sa;
        bracketed = true;
      }
      sa = sb;
      ga = gb;
      step = std::clamp(step * 1.5, -10.0, 10.0);
    }
    if (!bracketed) continue;
    double g_in, g_out;
    if (!gap(inside, &g_in) || !gap(outside, &g_out)) continue;
    bool ok = false;
    double s = outside;
    for (int iteration = 0; iteration < 60; ++iteration) {
      s = inside - g_in * (outside - inside) / (g_out - g_in);
      if (!(s > std::min(inside, outside) && s < std::max(inside, outside)) || iteration % 4 == 3)
        s = 0.5 * (inside + outside);
      double g;
      if (!gap(s, &g)) break;
      if (std::abs(g) < 1e-7 || std::abs(outside - inside) < 1e-7) {
        ok = true;
        break;
      }
      if (g < 0) {
        inside = s;
        g_in = g;
      } else {
        outside = s;
        g_out = g;
      }
    }
    if (!ok) continue;
    // Keep the outermost crossing: no surface again within 30 mm beyond.
    bool outer = true;
    for (double beyond : {1.5, 4.0, 10.0, 20.0, 30.0}) {
      double g;
      if (gap(s + beyond, &g) && g < 0) outer = false;
    }
    if (!outer) continue;
    map.distance_mm[k] = s;
    map.mask[k] = 1;
  }
  return map;
}

}  // namespace facecast
