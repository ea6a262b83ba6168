#include "facecast/capture/reconstruction/mesh_types.h"

#include <cmath>

namespace facecast {
namespace {

constexpr double kPi = 3.14159265358979323846;

}  // namespace

TriangleMesh MakePlane(const Eigen::Vector3d& centre, const Eigen::Vector3d& normal, double size,
                       int cells) {
  TriangleMesh mesh;
  const Eigen::Vector3d n = normal.normalized();
  Eigen::Vector3d a = n.cross(Eigen::Vector3d::UnitY());
  if (a.norm() < 1e-6) a = n.cross(Eigen::Vector3d::UnitX());
  a.normalize();
  const Eigen::Vector3d b = n.cross(a);
  for (int j = 0; j <= cells; ++j)
    for (int i = 0; i <= cells; ++i) {
      const double s = (static_cast<double>(i) / cells - 0.5) * size;
      const double t = (static_cast<double>(j) / cells - 0.5) * size;
      mesh.vertices.push_back((centre + s * a + t * b).cast<float>());
      const bool dark = ((i * 8 / cells) + (j * 8 / cells)) % 2;
      mesh.colours.push_back(dark ? std::array<uint8_t, 3>{90, 110, 160}
                                  : std::array<uint8_t, 3>{220, 200, 170});
    }
  const uint32_t row = static_cast<uint32_t>(cells + 1);
  for (int j = 0; j < cells; ++j)
    for (int i = 0; i < cells; ++i) {
      const uint32_t v = static_cast<uint32_t>(j) * row + static_cast<uint32_t>(i);
      mesh.faces.push_back({v, v + 1, v + row + 1});
      mesh.faces.push_back({v, v + row + 1, v + row});
    }
  return mesh;
}

TriangleMesh MakeSphere(const Eigen::Vector3d& centre, double radius, int rings) {
  TriangleMesh mesh;
  const int sectors = 2 * rings;
  for (int j = 0; j <= rings; ++j) {
    const double lat = kPi * j / rings - kPi / 2;
    for (int i = 0; i < sectors; ++i) {
      const double lon = 2 * kPi * i / sectors;
      const Eigen::Vector3d d(std::cos(lat) * std::sin(lon), std::sin(lat),
                              std::cos(lat) * std::cos(lon));
      mesh.vertices.push_back((centre + radius * d).cast<float>());
      const uint8_t shade =
          static_cast<uint8_t>(150 + 80 * (0.5 + 0.5 * std::sin(6 * lon) * std::cos(5 * lat)));
      mesh.colours.push_back(
          {shade, static_cast<uint8_t>(shade * 0.8), static_cast<uint8_t>(shade * 0.6)});
    }
  }
  for (int j = 0; j < rings; ++j)
    for (int i = 0; i < sectors; ++i) {
      const uint32_t a = static_cast<uint32_t>(j * sectors + i);
      const uint32_t b = static_cast<uint32_t>(j * sectors + (i + 1) % sectors);
      const uint32_t c = a + static_cast<uint32_t>(sectors), d = b + static_cast<uint32_t>(sectors);
      if (j > 0) mesh.faces.push_back({a, b, d});
      if (j < rings - 1) mesh.faces.push_back({a, d, c});
    }
  return mesh;
}

TriangleMesh MakeHeadMesh(const ProceduralHead& head, uint32_t index, int resolution) {
  TriangleMesh mesh;
  const Ellipsoid base =
      Ellipsoid::AxisAligned(Eigen::Vector3d::Zero(), 100.0, head.options().map.alpha);
  const double opening = head.MouthOpening(index);
  const Eigen::Isometry3d pose = head.HeadPose(index).ToIsometry();
  const int columns = resolution, rows = resolution;
  std::vector<int64_t> ids(static_cast<size_t>(columns) * (rows + 1), -1);
  for (int j = 0; j <= rows; ++j) {
    const double phi = kPi / 2 - kPi * j / rows;
    for (int i = 0; i < columns; ++i) {
      const double theta = -kPi + 2 * kPi * i / columns;
      const Eigen::Vector3d d = base.Ray(theta, phi);
      const double r = head.SurfaceRadius(d, opening);
      if (!(r > 0)) continue;
      ids[static_cast<size_t>(j) * columns + i] = static_cast<int64_t>(mesh.vertices.size());
      mesh.vertices.push_back((pose * (r * d)).cast<float>());
      uint8_t rgb[3];
      head.SurfaceColour(d, opening, rgb);
      mesh.colours.push_back({rgb[0], rgb[1], rgb[2]});
    }
  }
  auto id = [&](int i, int j) { return ids[static_cast<size_t>(j) * columns + (i % columns)]; };
  for (int j = 0; j < rows; ++j)
    for (int i = 0; i < columns; ++i) {
      const int64_t a = id(i, j), b = id(i + 1, j), c = id(i, j + 1), d = id(i + 1, j + 1);
      // Outward-facing order seen from outside (theta grows towards +x, rows go down).
      if (a >= 0 && c >= 0 && d >= 0)
        mesh.faces.push_back(
            {static_cast<uint32_t>(a), static_cast<uint32_t>(c), static_cast<uint32_t>(d)});
      if (a >= 0 && d >= 0 && b >= 0)
        mesh.faces.push_back(
            {static_cast<uint32_t>(a), static_cast<uint32_t>(d), static_cast<uint32_t>(b)});
    }
  return mesh;
}

void PaintSkin(TriangleMesh* mesh) {
  mesh->colours.resize(mesh->vertices.size());
  for (size_t k = 0; k < mesh->vertices.size(); ++k) {
    const Eigen::Vector3f& p = mesh->vertices[k];
    const double v = 0.5 + 0.25 * std::sin(p.x() * 0.21) * std::cos(p.y() * 0.17) +
                     0.25 * std::sin(p.z() * 0.05 + p.y() * 0.03);
    mesh->colours[k] = {static_cast<uint8_t>(170 + 60 * v), static_cast<uint8_t>(120 + 50 * v),
                        static_cast<uint8_t>(95 + 40 * v)};
  }
}

void CentreMesh(TriangleMesh* mesh, const Eigen::Vector3d& target) {
  if (mesh->vertices.empty()) return;
  Eigen::Vector3f lo = mesh->vertices[0], hi = lo;
  for (const auto& v : mesh->vertices) {
    lo = lo.cwiseMin(v);
    hi = hi.cwiseMax(v);
  }
  const Eigen::Vector3f shift = target.cast<float>() - 0.5f * (lo + hi);
  for (auto& v : mesh->vertices) v += shift;
}

}  // namespace facecast
