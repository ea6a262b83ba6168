#include <cmath>

#include "facecast/codec/mesh.h"

namespace facecast {
namespace {

// Unit ray directions of every pixel in the ellipsoid's own orthonormal frame
// (u1, u2, u3) = (v1, v2, v3) normalised: normalize(cos(phi) sin(theta) |v1|,
// sin(phi) |v2|, cos(phi) cos(theta) |v3|). They depend on the map geometry and the axis
// lengths only, so a rigidly moving ellipsoid reuses them; the world ray is their
// combination with the frame's unit axes.
//
// Two caches: the trigonometric factors depend on the geometry alone; the normalised rays
// also on the axis lengths, which a rotating ellipsoid changes in their last bits from frame
// to frame (|R v| != |v| in floating point), so only the cheap normalisation is redone then.
// Both compute exactly what a direct evaluation would, so the output never depends on which
// frames were triangulated before.
struct TrigTable {
  MapGeometry geometry;
  std::vector<std::array<double, 3>> factors;  // cos(phi) sin(theta), sin(phi), cos(phi) cos(theta)
};

struct RayTable {
  MapGeometry geometry;
  double lengths[3] = {0, 0, 0};
  std::vector<std::array<double, 3>> local;
};

bool SameGeometry(const MapGeometry& a, const MapGeometry& b) {
  return a.width == b.width && a.height == b.height && a.theta_min == b.theta_min &&
         a.theta_max == b.theta_max && a.phi_min == b.phi_min && a.phi_max == b.phi_max;
}

const TrigTable& TrigFor(const MapGeometry& geometry) {
  thread_local TrigTable table;
  if (table.factors.empty() || !SameGeometry(table.geometry, geometry)) {
    table.geometry = geometry;
    table.factors.resize(static_cast<size_t>(geometry.width) * geometry.height);
    for (int j = 0; j < geometry.height; ++j) {
      const double phi = geometry.Phi(j);
      for (int i = 0; i < geometry.width; ++i) {
        const double theta = geometry.Theta(i);
        table.factors[static_cast<size_t>(j) * geometry.width + i] = {
            std::cos(phi) * std::sin(theta), std::sin(phi), std::cos(phi) * std::cos(theta)};
      }
    }
  }
  return table;
}

const RayTable& RaysFor(const MapGeometry& geometry, const double lengths[3]) {
  thread_local RayTable table;
  if (table.local.empty() || !SameGeometry(table.geometry, geometry) ||
      table.lengths[0] != lengths[0] || table.lengths[1] != lengths[1] ||
      table.lengths[2] != lengths[2]) {
    const TrigTable& trig = TrigFor(geometry);
    table.geometry = geometry;
    std::copy(lengths, lengths + 3, table.lengths);
    table.local.resize(trig.factors.size());
    const double l0 = lengths[0], l1 = lengths[1], l2 = lengths[2];
    for (size_t k = 0; k < trig.factors.size(); ++k) {
      const auto& f = trig.factors[k];
      const double e[3] = {f[0] * l0, f[1] * l1, f[2] * l2};
      const double norm = std::sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
      table.local[k] = {e[0] / norm, e[1] / norm, e[2] / norm};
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
  Mesh mesh;
  FACECAST_RETURN_IF_ERROR(TriangulateFrame(frame, geometry, quantiser, options, &mesh));
  return mesh;
}

Status TriangulateFrame(const EllipsoidFrame& frame, const MapGeometry& geometry,
                        const DisplacementQuantiser& quantiser,
                        const TriangulationOptions& options, Mesh* mesh) {
  FACECAST_RETURN_IF_ERROR(options.Validate());
  FACECAST_RETURN_IF_ERROR(geometry.Validate());
  FACECAST_RETURN_IF_ERROR(frame.ellipsoid.Validate());
  const int w = geometry.width, h = geometry.height;
  if (frame.displacement.width != w || frame.displacement.height != h ||
      frame.displacement.pixels.size() != static_cast<size_t>(w) * h * 3)
    return InvalidArgument("displacement map size differs from the map geometry");
  const Ellipsoid& e = frame.ellipsoid;
  const double lengths[3] = {e.axis1.norm(), e.axis2.norm(), e.axis3.norm()};
  const RayTable& rays = RaysFor(geometry, lengths);
  const Eigen::Vector3d u1 = e.axis1 / lengths[0], u2 = e.axis2 / lengths[1],
                        u3 = e.axis3 / lengths[2];
  const double step = quantiser.step_mm();

  constexpr uint32_t kNone = UINT32_MAX;
  const size_t pixels = static_cast<size_t>(w) * h;
  thread_local std::vector<uint32_t> vertex_of;
  thread_local std::vector<uint8_t> right_ok, down_ok;
  vertex_of.resize(pixels);
  // Reserved for the worst case (capacity survives between frames), so appending never
  // reallocates and nothing is zero-filled first.
  mesh->positions.clear();
  mesh->uvs.clear();
  mesh->positions.reserve(pixels);
  mesh->uvs.reserve(pixels);
  uint32_t vertices = 0;
  const uint8_t* code_bytes = frame.displacement.pixels.data();
  const float inv_w = 1.0f / w, inv_h = 1.0f / h;
  for (int j = 0; j < h; ++j) {
    for (int i = 0; i < w; ++i) {
      const size_t k = static_cast<size_t>(j) * w + i;
      const uint32_t code = PackedCode(code_bytes + 3 * k);
      if (code == 0) {
        vertex_of[k] = kNone;
        continue;
      }
      const auto& l = rays.local[k];
      const double d = code * step;  // eq. 4.9: x = c + D(i, j) v(i, j)
      vertex_of[k] = vertices;
      mesh->positions.push_back({
          static_cast<float>(e.centre.x() + d * (l[0] * u1.x() + l[1] * u2.x() + l[2] * u3.x())),
          static_cast<float>(e.centre.y() + d * (l[0] * u1.y() + l[1] * u2.y() + l[2] * u3.y())),
          static_cast<float>(e.centre.z() + d * (l[0] * u1.z() + l[1] * u2.z() + l[2] * u3.z()))});
      mesh->uvs.push_back({(i + 0.5f) * inv_w, (j + 0.5f) * inv_h});
      ++vertices;
    }
  }
  // Step-discontinuity constraint on every grid edge, evaluated once per edge.
  const float max_edge2 = static_cast<float>(options.max_edge_mm * options.max_edge_mm);
  const std::array<float, 3>* p = mesh->positions.data();
  auto close = [&](uint32_t a, uint32_t b) {
    return a != kNone && b != kNone && SquaredDistance(p[a], p[b]) < max_edge2;
  };
  right_ok.resize(pixels);
  down_ok.resize(pixels);
  for (int j = 0; j < h; ++j) {
    for (int i = 0; i < w; ++i) {
      const size_t k = static_cast<size_t>(j) * w + i;
      right_ok[k] = i + 1 < w && close(vertex_of[k], vertex_of[k + 1]);
      down_ok[k] = j + 1 < h && close(vertex_of[k], vertex_of[k + w]);
    }
  }
  mesh->faces.clear();
  mesh->faces.reserve(pixels * 2);
  auto& faces = mesh->faces;
  for (int j = 0; j + 1 < h; ++j) {
    for (int i = 0; i + 1 < w; ++i) {
      const size_t k = static_cast<size_t>(j) * w + i;
      // a = (i, j), b = (i, j+1), c = (i+1, j), d = (i+1, j+1); counter-clockwise as seen
      // from outside the head (i to the viewer's right, j downwards). The block is split
      // along its shorter diagonal; with a corner missing, along the diagonal avoiding it.
      const uint32_t a = vertex_of[k], b = vertex_of[k + w], c = vertex_of[k + 1],
                     d = vertex_of[k + w + 1];
      const bool ab = down_ok[k], ac = right_ok[k], bd = right_ok[k + w], cd = down_ok[k + 1];
      if (!((ab && ac) || (bd && cd) || (ab && bd) || (cd && ac))) continue;
      const bool split_bc = a == kNone || d == kNone ||
                            (b != kNone && c != kNone &&
                             SquaredDistance(p[b], p[c]) <= SquaredDistance(p[a], p[d]));
      if (split_bc) {
        if (!close(b, c)) continue;
        if (ab && ac) faces.push_back({a, b, c});
        if (bd && cd) faces.push_back({c, b, d});
      } else {
        if (!close(a, d)) continue;
        if (ab && bd) faces.push_back({a, b, d});
        if (cd && ac) faces.push_back({a, d, c});
      }
    }
  }
  mesh->texture = frame.texture;
  return Status::Ok();
}

}  // namespace facecast
