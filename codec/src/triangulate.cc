#include <cmath>

#include "facecast/codec/mesh.h"

namespace facecast {
namespace {

// Ray coefficients (cos(phi) sin(theta), sin(phi), cos(phi) cos(theta)) of every pixel;
// the ray of a frame is their combination with its ellipsoid's axes.
struct RayTable {
  MapGeometry geometry;
  std::vector<std::array<double, 3>> coefficients;
};

bool SameGeometry(const MapGeometry& a, const MapGeometry& b) {
  return a.width == b.width && a.height == b.height && a.theta_min == b.theta_min &&
         a.theta_max == b.theta_max && a.phi_min == b.phi_min && a.phi_max == b.phi_max;
}

const RayTable& RaysFor(const MapGeometry& geometry) {
  thread_local RayTable table;
  if (table.coefficients.empty() || !SameGeometry(table.geometry, geometry)) {
    table.geometry = geometry;
    table.coefficients.resize(static_cast<size_t>(geometry.width) * geometry.height);
    for (int j = 0; j < geometry.height; ++j) {
      const double phi = geometry.Phi(j);
      for (int i = 0; i < geometry.width; ++i) {
        const double theta = geometry.Theta(i);
        table.coefficients[static_cast<size_t>(j) * geometry.width + i] = {
            std::cos(phi) * std::sin(theta), std::sin(phi), std::cos(phi) * std::cos(theta)};
      }
    }
  }
  return table;
}

float SquaredDistance(const std::array<float, 3>& a, const std::array<float, 3>& b) {
  const float x = a[0] - b[0], y = a[1] - b[1], z = a[2] - b[2];
  return x * x + y * y + z * z;
}

}  // namespace

Status TriangulationOptions::Validate() const {
  if (!(max_edge_mm > 0 && max_edge_mm < 1000))
    return InvalidArgument("max edge must be in (0, 1000) mm");
  return Status::Ok();
}

Result<Mesh> TriangulateFrame(const EllipsoidFrame& frame, const MapGeometry& geometry,
                              const DisplacementQuantiser& quantiser,
                              const TriangulationOptions& options) {
  FACECAST_RETURN_IF_ERROR(options.Validate());
  FACECAST_RETURN_IF_ERROR(geometry.Validate());
  FACECAST_RETURN_IF_ERROR(frame.ellipsoid.Validate());
  const int w = geometry.width, h = geometry.height;
  if (frame.displacement.width != w || frame.displacement.height != h)
    return InvalidArgument("displacement map size differs from the map geometry");
  const RayTable& rays = RaysFor(geometry);
  const Eigen::Vector3d& c = frame.ellipsoid.centre;
  const Eigen::Vector3d &v1 = frame.ellipsoid.axis1, &v2 = frame.ellipsoid.axis2,
                        &v3 = frame.ellipsoid.axis3;
  const double step = quantiser.step_mm();

  Mesh mesh;
  constexpr uint32_t kNone = UINT32_MAX;
  std::vector<uint32_t> vertex_of(static_cast<size_t>(w) * h, kNone);
  mesh.positions.reserve(vertex_of.size());
  mesh.uvs.reserve(vertex_of.size());
  for (int j = 0; j < h; ++j) {
    for (int i = 0; i < w; ++i) {
      const size_t k = static_cast<size_t>(j) * w + i;
      const uint32_t code = PackedCode(frame.displacement.At(i, j));
      if (code == 0) continue;
      const auto& a = rays.coefficients[k];
      const Eigen::Vector3d direction = (a[0] * v1 + a[1] * v2 + a[2] * v3).normalized();
      const Eigen::Vector3d x = c + (code * step) * direction;  // eq. 4.9
      vertex_of[k] = static_cast<uint32_t>(mesh.positions.size());
      mesh.positions.push_back(
          {static_cast<float>(x.x()), static_cast<float>(x.y()), static_cast<float>(x.z())});
      mesh.uvs.push_back({(i + 0.5f) / w, (j + 0.5f) / h});
    }
  }

  const float max_edge2 = static_cast<float>(options.max_edge_mm * options.max_edge_mm);
  auto add = [&](uint32_t a, uint32_t b, uint32_t d) {
    if (a == kNone || b == kNone || d == kNone) return;
    const auto &pa = mesh.positions[a], &pb = mesh.positions[b], &pd = mesh.positions[d];
    if (SquaredDistance(pa, pb) < max_edge2 && SquaredDistance(pb, pd) < max_edge2 &&
        SquaredDistance(pd, pa) < max_edge2)
      mesh.faces.push_back({a, b, d});
  };
  mesh.faces.reserve(static_cast<size_t>(w) * h * 2);
  for (int j = 0; j + 1 < h; ++j) {
    for (int i = 0; i + 1 < w; ++i) {
      const size_t k = static_cast<size_t>(j) * w + i;
      // a = (i, j), b = (i, j+1), c = (i+1, j), d = (i+1, j+1); counter-clockwise as seen
      // from outside the head (i to the viewer's right, j downwards).
      const uint32_t a = vertex_of[k], b = vertex_of[k + w], cc = vertex_of[k + 1],
                     d = vertex_of[k + w + 1];
      const bool split_bc =
          a == kNone || d == kNone ||
          (b != kNone && cc != kNone &&
           SquaredDistance(mesh.positions[b], mesh.positions[cc]) <=
               SquaredDistance(mesh.positions[a], mesh.positions[d]));
      if (split_bc) {
        add(a, b, cc);
        add(cc, b, d);
      } else {
        add(a, b, d);
        add(a, d, cc);
      }
    }
  }
  mesh.texture = frame.texture;
  return mesh;
}

}  // namespace facecast
