#include <algorithm>
#include <cmath>

#if defined(__SSE2__) || (defined(__x86_64__) && defined(__GNUC__))
#include <immintrin.h>
#endif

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
  // cos(phi) sin(theta), sin(phi), cos(phi) cos(theta) per pixel, one array per factor.
  std::vector<double> factors[3];
};

struct RayTable {
  MapGeometry geometry;
  double lengths[3] = {0, 0, 0};
  std::vector<double> local[3];  // components of the unit ray per pixel
};

bool SameGeometry(const MapGeometry& a, const MapGeometry& b) {
  return a.width == b.width && a.height == b.height && a.theta_min == b.theta_min &&
         a.theta_max == b.theta_max && a.phi_min == b.phi_min && a.phi_max == b.phi_max;
}

const TrigTable& TrigFor(const MapGeometry& geometry) {
  thread_local TrigTable table;
  if (table.factors[0].empty() || !SameGeometry(table.geometry, geometry)) {
    table.geometry = geometry;
    const size_t pixels = static_cast<size_t>(geometry.width) * geometry.height;
    for (auto& f : table.factors) f.resize(pixels);
    for (int j = 0; j < geometry.height; ++j) {
      const double phi = geometry.Phi(j);
      for (int i = 0; i < geometry.width; ++i) {
        const double theta = geometry.Theta(i);
        const size_t k = static_cast<size_t>(j) * geometry.width + i;
        table.factors[0][k] = std::cos(phi) * std::sin(theta);
        table.factors[1][k] = std::sin(phi);
        table.factors[2][k] = std::cos(phi) * std::cos(theta);
      }
    }
  }
  return table;
}

// local[k] = e / |e| with e = (f0 l0, f1 l1, f2 l2) for `n` pixels. Every variant performs
// the same IEEE operations in the same order (products, (x² + y²) + z², sqrt, quotients; no
// fused multiply-add), so all give bit-identical rays.
void NormaliseScalar(const double* const f[3], const double lengths[3], size_t begin, size_t n,
                     double* const out[3]) {
  for (size_t k = begin; k < n; ++k) {
    const double e0 = f[0][k] * lengths[0], e1 = f[1][k] * lengths[1], e2 = f[2][k] * lengths[2];
    const double norm = std::sqrt(e0 * e0 + e1 * e1 + e2 * e2);
    out[0][k] = e0 / norm;
    out[1][k] = e1 / norm;
    out[2][k] = e2 / norm;
  }
}

#if defined(__x86_64__) && defined(__GNUC__)
// Four pixels per step with 256-bit AVX (division and square root dominate).
[[gnu::target("avx")]] void NormaliseAvx(const double* const f[3], const double lengths[3],
                                         size_t n, double* const out[3]) {
  const __m256d l0 = _mm256_set1_pd(lengths[0]), l1 = _mm256_set1_pd(lengths[1]),
                l2 = _mm256_set1_pd(lengths[2]);
  size_t k = 0;
  for (; k + 4 <= n; k += 4) {
    const __m256d e0 = _mm256_mul_pd(_mm256_loadu_pd(f[0] + k), l0);
    const __m256d e1 = _mm256_mul_pd(_mm256_loadu_pd(f[1] + k), l1);
    const __m256d e2 = _mm256_mul_pd(_mm256_loadu_pd(f[2] + k), l2);
    const __m256d norm = _mm256_sqrt_pd(_mm256_add_pd(
        _mm256_add_pd(_mm256_mul_pd(e0, e0), _mm256_mul_pd(e1, e1)), _mm256_mul_pd(e2, e2)));
    _mm256_storeu_pd(out[0] + k, _mm256_div_pd(e0, norm));
    _mm256_storeu_pd(out[1] + k, _mm256_div_pd(e1, norm));
    _mm256_storeu_pd(out[2] + k, _mm256_div_pd(e2, norm));
  }
  NormaliseScalar(f, lengths, k, n, out);
}

bool HaveAvx() {
  static const bool have = __builtin_cpu_supports("avx");
  return have;
}
#endif

void Normalise(const double* const f[3], const double lengths[3], size_t n, double* const out[3]) {
#if defined(__x86_64__) && defined(__GNUC__)
  if (HaveAvx()) return NormaliseAvx(f, lengths, n, out);
#endif
  NormaliseScalar(f, lengths, 0, n, out);
}

const RayTable& RaysFor(const MapGeometry& geometry, const double lengths[3]) {
  thread_local RayTable table;
  if (table.local[0].empty() || !SameGeometry(table.geometry, geometry) ||
      table.lengths[0] != lengths[0] || table.lengths[1] != lengths[1] ||
      table.lengths[2] != lengths[2]) {
    const TrigTable& trig = TrigFor(geometry);
    table.geometry = geometry;
    std::copy(lengths, lengths + 3, table.lengths);
    const size_t n = trig.factors[0].size();
    for (auto& l : table.local) l.resize(n);
    const double* const f[3] = {trig.factors[0].data(), trig.factors[1].data(),
                                trig.factors[2].data()};
    double* const out[3] = {table.local[0].data(), table.local[1].data(), table.local[2].data()};
    Normalise(f, lengths, n, out);
  }
  return table;
}

// Squared lengths |a_i - b_i|^2 of `n` segments between points given as coordinate arrays
// (x[i], y[i], z[i]), in float as (dx dx + dy dy) + dz dz; the SSE path computes exactly the
// same IEEE single-precision values four at a time.
struct PointRow {
  const float* x;
  const float* y;
  const float* z;
  PointRow Offset(ptrdiff_t k) const { return {x + k, y + k, z + k}; }
};

void SquaredDistances(PointRow a, PointRow b, int n, float* out) {
  int i = 0;
#if defined(__SSE2__)
  for (; i + 4 <= n; i += 4) {
    const __m128 dx = _mm_sub_ps(_mm_loadu_ps(a.x + i), _mm_loadu_ps(b.x + i));
    const __m128 dy = _mm_sub_ps(_mm_loadu_ps(a.y + i), _mm_loadu_ps(b.y + i));
    const __m128 dz = _mm_sub_ps(_mm_loadu_ps(a.z + i), _mm_loadu_ps(b.z + i));
    _mm_storeu_ps(out + i, _mm_add_ps(_mm_add_ps(_mm_mul_ps(dx, dx), _mm_mul_ps(dy, dy)),
                                      _mm_mul_ps(dz, dz)));
  }
#endif
  for (; i < n; ++i) {
    const float dx = a.x[i] - b.x[i], dy = a.y[i] - b.y[i], dz = a.z[i] - b.z[i];
    out[i] = dx * dx + dy * dy + dz * dz;
  }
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
                        const DisplacementQuantiser& quantiser, const TriangulationOptions& options,
                        Mesh* mesh) {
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
  // Per-pixel scratch, reused between frames: the vertex index of every pixel and its
  // position on the pixel grid (stale where the pixel is invalid; never read there).
  thread_local std::vector<uint32_t> vertex_of;
  thread_local std::vector<float> grid[3];
  vertex_of.resize(pixels);
  for (auto& g : grid) g.resize(pixels);
  // Reserved for the worst case (capacity survives between frames), so appending never
  // reallocates and nothing is zero-filled first.
  mesh->positions.clear();
  mesh->uvs.clear();
  mesh->positions.reserve(pixels);
  mesh->uvs.reserve(pixels);
  uint32_t vertices = 0;
  const uint8_t* code_bytes = frame.displacement.pixels.data();
  const float inv_w = 1.0f / w, inv_h = 1.0f / h;
  const double* local[3] = {rays.local[0].data(), rays.local[1].data(), rays.local[2].data()};
  for (int j = 0; j < h; ++j) {
    for (int i = 0; i < w; ++i) {
      const size_t k = static_cast<size_t>(j) * w + i;
      const uint32_t code = PackedCode(code_bytes + 3 * k);
      if (code == 0) {
        vertex_of[k] = kNone;
        continue;
      }
      const double l[3] = {local[0][k], local[1][k], local[2][k]};
      const double d = code * step;  // eq. 4.9: x = c + D(i, j) v(i, j)
      const std::array<float, 3> x = {
          static_cast<float>(e.centre.x() + d * (l[0] * u1.x() + l[1] * u2.x() + l[2] * u3.x())),
          static_cast<float>(e.centre.y() + d * (l[0] * u1.y() + l[1] * u2.y() + l[2] * u3.y())),
          static_cast<float>(e.centre.z() + d * (l[0] * u1.z() + l[1] * u2.z() + l[2] * u3.z()))};
      vertex_of[k] = vertices++;
      grid[0][k] = x[0];
      grid[1][k] = x[1];
      grid[2][k] = x[2];
      mesh->positions.push_back(x);
      mesh->uvs.push_back({(i + 0.5f) * inv_w, (j + 0.5f) * inv_h});
    }
  }
  // Step-discontinuity constraint (squared edge lengths in float) on the grid edges and
  // both diagonals of every 2x2 block, one block row at a time: `top`/`bottom` hold the
  // horizontal edges of rows j and j + 1, `down` the vertical ones between them, `ad` and
  // `bc` the diagonals (i, j)-(i+1, j+1) and (i, j+1)-(i+1, j).
  const float max_edge2 = static_cast<float>(options.max_edge_mm * options.max_edge_mm);
  thread_local std::vector<float> rows;
  rows.resize(static_cast<size_t>(w) * 5);
  float* top = rows.data();
  float* bottom = top + w;
  float* down = bottom + w;
  float* ad = down + w;
  float* bc = ad + w;
  const PointRow points{grid[0].data(), grid[1].data(), grid[2].data()};
  SquaredDistances(points, points.Offset(1), w - 1, top);
  mesh->faces.clear();
  mesh->faces.reserve(pixels * 2);
  auto& faces = mesh->faces;
  for (int j = 0; j + 1 < h; ++j) {
    const ptrdiff_t row = static_cast<ptrdiff_t>(j) * w;
    const PointRow upper = points.Offset(row), lower = points.Offset(row + w);
    SquaredDistances(lower, lower.Offset(1), w - 1, bottom);
    SquaredDistances(upper, lower, w, down);
    SquaredDistances(upper, lower.Offset(1), w - 1, ad);
    SquaredDistances(lower, upper.Offset(1), w - 1, bc);
    const uint32_t* above = vertex_of.data() + row;
    const uint32_t* below = above + w;
    for (int i = 0; i + 1 < w; ++i) {
      // a = (i, j), b = (i, j+1), c = (i+1, j), d = (i+1, j+1); counter-clockwise as seen
      // from outside the head (i to the viewer's right, j downwards). The block is split
      // along its shorter diagonal; with a corner missing, along the diagonal avoiding it.
      const uint32_t a = above[i], b = below[i], c = above[i + 1], d = below[i + 1];
      const bool has_a = a != kNone, has_b = b != kNone, has_c = c != kNone, has_d = d != kNone;
      const bool ab = has_a && has_b && down[i] < max_edge2;
      const bool ac = has_a && has_c && top[i] < max_edge2;
      const bool bd = has_b && has_d && bottom[i] < max_edge2;
      const bool cd = has_c && has_d && down[i + 1] < max_edge2;
      if (!((ab && ac) || (bd && cd) || (ab && bd) || (cd && ac))) continue;
      const bool split_bc = !has_a || !has_d || (has_b && has_c && bc[i] <= ad[i]);
      if (split_bc) {
        if (!(has_b && has_c && bc[i] < max_edge2)) continue;
        if (ab && ac) faces.push_back({a, b, c});
        if (bd && cd) faces.push_back({c, b, d});
      } else {
        if (!(ad[i] < max_edge2)) continue;  // a and d are both valid here
        if (ab && bd) faces.push_back({a, b, d});
        if (cd && ac) faces.push_back({a, d, c});
      }
    }
    std::swap(top, bottom);
  }
  mesh->texture = frame.texture;
  return Status::Ok();
}

}  // namespace facecast
