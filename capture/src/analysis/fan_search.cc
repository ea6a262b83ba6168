#include "fan_search.h"

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#endif

#include <algorithm>
#include <limits>

namespace facecast::analysis {

#if defined(__x86_64__) && defined(__GNUC__)
namespace {

// Every function below is AVX2 without FMA, so that no product and sum are fused (the scalar
// path's operations, in its order).
#define FACECAST_AVX2 [[gnu::target("avx2")]]

FACECAST_AVX2 inline __m256d Add(__m256d a, __m256d b) { return _mm256_add_pd(a, b); }
FACECAST_AVX2 inline __m256d Sub(__m256d a, __m256d b) { return _mm256_sub_pd(a, b); }
FACECAST_AVX2 inline __m256d Mul(__m256d a, __m256d b) { return _mm256_mul_pd(a, b); }
FACECAST_AVX2 inline __m256d Set(double v) { return _mm256_set1_pd(v); }
// b where mask, else a.
FACECAST_AVX2 inline __m256d Blend(__m256d a, __m256d b, __m256d mask) {
  return _mm256_blendv_pd(a, b, mask);
}
FACECAST_AVX2 inline __m256d And(__m256d a, __m256d b) { return _mm256_and_pd(a, b); }
FACECAST_AVX2 inline __m256d Le(__m256d a, __m256d b) { return _mm256_cmp_pd(a, b, _CMP_LE_OQ); }
FACECAST_AVX2 inline __m256d Ge(__m256d a, __m256d b) { return _mm256_cmp_pd(a, b, _CMP_GE_OQ); }
FACECAST_AVX2 inline __m256d Lt(__m256d a, __m256d b) { return _mm256_cmp_pd(a, b, _CMP_LT_OQ); }
FACECAST_AVX2 inline __m256d Gt(__m256d a, __m256d b) { return _mm256_cmp_pd(a, b, _CMP_GT_OQ); }
FACECAST_AVX2 inline __m256d Dot(__m256d ax, __m256d ay, __m256d az, __m256d bx, __m256d by,
                                 __m256d bz) {
  return Add(Add(Mul(ax, bx), Mul(ay, by)), Mul(az, bz));
}
// Lanes whose bit `bit` of the per-lane byte is set, as a blend mask.
FACECAST_AVX2 inline __m256d LaneBits(const uint8_t bits[4], int bit) {
  return _mm256_castsi256_pd(_mm256_set_epi64x(
      -static_cast<int64_t>((bits[3] >> bit) & 1), -static_cast<int64_t>((bits[2] >> bit) & 1),
      -static_cast<int64_t>((bits[1] >> bit) & 1), -static_cast<int64_t>((bits[0] >> bit) & 1)));
}

// FastAtan2 of map_rays.h, four lanes, the same operations.
FACECAST_AVX2 inline __m256d Atan2(__m256d y, __m256d x) {
  const __m256d zero = _mm256_setzero_pd(), sign = Set(-0.0);
  const __m256d ax = _mm256_andnot_pd(sign, x), ay = _mm256_andnot_pd(sign, y);
  const __m256d x_wins = Gt(ax, ay);
  const __m256d hi = Blend(ay, ax, x_wins), lo = Blend(ax, ay, x_wins);
  const __m256d a = _mm256_div_pd(lo, hi), s = Mul(a, a);
  __m256d r = Set(0.0028662257);
  r = Sub(Mul(r, s), Set(0.0161657367));
  r = Add(Mul(r, s), Set(0.0429096138));
  r = Sub(Mul(r, s), Set(0.0752896400));
  r = Add(Mul(r, s), Set(0.1065626393));
  r = Sub(Mul(r, s), Set(0.1420889944));
  r = Add(Mul(r, s), Set(0.1999355085));
  r = Sub(Mul(r, s), Set(0.3333314528));
  r = Add(a, Mul(Mul(a, s), r));
  r = Blend(r, Sub(Set(1.5707963267948966), r), Gt(ay, ax));
  r = Blend(r, Sub(Set(3.141592653589793), r), Lt(x, zero));
  r = Blend(r, _mm256_xor_pd(r, sign), Lt(y, zero));
  return _mm256_andnot_pd(_mm256_cmp_pd(hi, zero, _CMP_EQ_OQ), r);
}

}  // namespace

bool HaveFanSearchAvx2() {
  static const bool have = __builtin_cpu_supports("avx2");
  return have;
}

FACECAST_AVX2 void FanSearchAvx2(const FanSearchMap& map, const double rotation[9],
                                 const double translation[3], const double* px, const double* py,
                                 const double* pz, size_t n, double max_d2,
                                 const FanSearchPairs& out, FanSearchSums* sums,
                                 FanSearchPlane* plane) {
  const __m256d zero = _mm256_setzero_pd(), one = Set(1), two = Set(2), half = Set(0.5);
  const __m256d infinity = Set(std::numeric_limits<double>::infinity());
  __m256d rot[9];
  for (int k = 0; k < 9; ++k) rot[k] = Set(rotation[k]);
  const __m256d tx = Set(translation[0]), ty = Set(translation[1]), tz = Set(translation[2]);
  const __m256d width = Set(map.width), rows = Set(map.rigid_rows), bound = Set(max_d2);
  // Lane-wise sums: n, sx, sy, sxy (row-major), sxx, syy, residual, all_n, all_residual.
  __m256d acc[21], plane_acc[27];
  for (__m256d& a : acc) a = zero;
  for (__m256d& a : plane_acc) a = zero;
  const __m256d inverse_scale = Set(plane ? plane->inverse_scale : 1);
  for (size_t k0 = 0; k0 < n; k0 += 4) {
    const size_t lanes = std::min<size_t>(4, n - k0);
    __m256d x, y, z;
    if (lanes == 4) {
      x = _mm256_loadu_pd(px + k0), y = _mm256_loadu_pd(py + k0), z = _mm256_loadu_pd(pz + k0);
    } else {
      double bx[4], by[4], bz[4];
      for (size_t l = 0; l < 4; ++l) {
        const size_t k = k0 + std::min(l, lanes - 1);
        bx[l] = px[k], by[l] = py[k], bz[l] = pz[k];
      }
      x = _mm256_loadu_pd(bx), y = _mm256_loadu_pd(by), z = _mm256_loadu_pd(bz);
    }
    // z = R x + t (p-local), then PixelLocator::Locate.
    const __m256d qx = Add(Add(Add(Mul(rot[0], x), Mul(rot[1], y)), Mul(rot[2], z)), tx);
    const __m256d qy = Add(Add(Add(Mul(rot[3], x), Mul(rot[4], y)), Mul(rot[5], z)), ty);
    const __m256d qz = Add(Add(Add(Mul(rot[6], x), Mul(rot[7], y)), Mul(rot[8], z)), tz);
    const __m256d x1 = Mul(qx, Set(map.locate.inv_l1)), x2 = Mul(qy, Set(map.locate.inv_l2)),
                  x3 = Mul(qz, Set(map.locate.inv_l3));
    const __m256d r = _mm256_sqrt_pd(Add(Mul(x1, x1), Mul(x3, x3)));
    const __m256d at_centre =
        And(_mm256_cmp_pd(r, zero, _CMP_EQ_OQ), _mm256_cmp_pd(x2, zero, _CMP_EQ_OQ));
    const __m256d column =
        Add(Mul(Atan2(x1, x3), Set(map.locate.col_scale)), Set(map.locate.col_offset));
    const __m256d row =
        Add(Mul(Atan2(x2, r), Set(map.locate.row_scale)), Set(map.locate.row_offset));
    const __m256d ci = _mm256_floor_pd(Add(column, half)), cj = _mm256_floor_pd(Add(row, half));
    const __m256d inside = _mm256_andnot_pd(
        at_centre, And(And(Ge(ci, zero), Lt(ci, width)), And(Ge(cj, zero), Lt(cj, rows))));
    const __m128i centre = _mm256_cvttpd_epi32(_mm256_and_pd(inside, Add(Mul(cj, width), ci)));
    alignas(16) int32_t centres[4];
    _mm_store_si128(reinterpret_cast<__m128i*>(centres), centre);
    const int inside_bits = _mm256_movemask_pd(inside);
    uint8_t ring[4] = {0, 0, 0, 0}, needed[4] = {0, 0, 0, 0}, active[4] = {0, 0, 0, 0};
    for (size_t l = 0; l < lanes; ++l) {
      if (!((inside_bits >> l) & 1) || !map.valid[centres[l]]) continue;
      ring[l] = map.ring_valid[centres[l]];
      // Triangle t needs ring vertices t and t + 1.
      needed[l] = static_cast<uint8_t>(ring[l] | (ring[l] << 1) | (ring[l] >> 7));
      active[l] = ring[l] ? 1 : 0;
    }
    if (!(ring[0] | ring[1] | ring[2] | ring[3])) {
      for (size_t l = 0; l < lanes; ++l) out.key[k0 + l] = -1;
      continue;
    }
    const __m256d active_mask = LaneBits(active, 0);
    const __m256d ax = _mm256_mask_i32gather_pd(zero, map.x, centre, active_mask, 8);
    const __m256d ay = _mm256_mask_i32gather_pd(zero, map.y, centre, active_mask, 8);
    const __m256d az = _mm256_mask_i32gather_pd(zero, map.z, centre, active_mask, 8);
    const __m256d apx = Sub(qx, ax), apy = Sub(qy, ay), apz = Sub(qz, az);
    const __m256d ap2 = Dot(apx, apy, apz, apx, apy, apz);
    __m256d ex[8], ey[8], ez[8], dot[8], norm2[8];
    for (int v = 0; v < 8; ++v) {
      const __m256d mask = LaneBits(needed, v);
      const __m128i index = _mm_add_epi32(centre, _mm_set1_epi32(map.ring_offset[v]));
      ex[v] = Sub(_mm256_mask_i32gather_pd(zero, map.x, index, mask, 8), ax);
      ey[v] = Sub(_mm256_mask_i32gather_pd(zero, map.y, index, mask, 8), ay);
      ez[v] = Sub(_mm256_mask_i32gather_pd(zero, map.z, index, mask, 8), az);
      dot[v] = Dot(ex[v], ey[v], ez[v], apx, apy, apz);
      norm2[v] = Dot(ex[v], ey[v], ez[v], ex[v], ey[v], ez[v]);
    }
    __m256d best = infinity, best_triangle = Set(-1);
    __m256d cx = zero, cy = zero, cz = zero;
    for (int t = 0; t < 8; ++t) {
      const int c = (t + 1) & 7;
      const __m256d d1 = dot[t], d2 = dot[c], nb = norm2[t], nc = norm2[c];
      const __m256d bc = Dot(ex[t], ey[t], ez[t], ex[c], ey[c], ez[c]);
      const __m256d d3 = Sub(d1, nb), d4 = Sub(d2, bc), d5 = Sub(d1, bc), d6 = Sub(d2, nc);
      const __m256d vc = Sub(Mul(d1, d4), Mul(d3, d2)), vb = Sub(Mul(d5, d2), Mul(d1, d6)),
                    va = Sub(Mul(d3, d6), Mul(d5, d4));
      const __m256d e43 = Sub(d4, d3), e56 = Sub(d5, d6);
      // Ericson's regions in his order; the first that holds decides.
      const __m256d r1 = And(Le(d1, zero), Le(d2, zero));                       // vertex a
      const __m256d r2 = And(Ge(d3, zero), Le(d4, d3));                         // vertex b
      const __m256d r3 = And(And(Le(vc, zero), Ge(d1, zero)), Le(d3, zero));    // edge ab
      const __m256d r4 = And(Ge(d6, zero), Le(d5, d6));                         // vertex c
      const __m256d r5 = And(And(Le(vb, zero), Ge(d2, zero)), Le(d6, zero));    // edge ac
      const __m256d r6 = And(And(Le(va, zero), Ge(e43, zero)), Ge(e56, zero));  // edge bc
      // The edge quotient of the deciding edge region (regions 1, 2, 4 override below).
      __m256d numerator = e43, denominator = Add(e43, e56);
      numerator = Blend(numerator, d2, r5), denominator = Blend(denominator, Sub(d2, d6), r5);
      numerator = Blend(numerator, d1, r3), denominator = Blend(denominator, Sub(d1, d3), r3);
      const __m256d q = _mm256_div_pd(numerator, denominator);
      const __m256d inverse = _mm256_div_pd(one, Add(Add(va, vb), vc));
      __m256d v = Mul(vb, inverse), w = Mul(vc, inverse);  // interior
      v = Blend(v, Sub(one, q), r6), w = Blend(w, q, r6);
      v = Blend(v, zero, r5), w = Blend(w, q, r5);
      v = Blend(v, zero, r4), w = Blend(w, one, r4);
      v = Blend(v, q, r3), w = Blend(w, zero, r3);
      v = Blend(v, one, r2), w = Blend(w, zero, r2);
      v = Blend(v, zero, r1), w = Blend(w, zero, r1);
      const __m256d d2sum =
          Add(Add(Add(Sub(ap2, Mul(two, Add(Mul(v, d1), Mul(w, d2)))), Mul(Mul(v, v), nb)),
                  Mul(Mul(Mul(two, v), w), bc)),
              Mul(Mul(w, w), nc));
      const __m256d better = And(LaneBits(ring, t), Lt(d2sum, best));
      best = Blend(best, d2sum, better);
      best_triangle = Blend(best_triangle, Set(t), better);
      cx = Blend(cx, Add(Add(ax, Mul(v, ex[t])), Mul(w, ex[c])), better);
      cy = Blend(cy, Add(Add(ay, Mul(v, ey[t])), Mul(w, ey[c])), better);
      cz = Blend(cz, Add(Add(az, Mul(v, ez[t])), Mul(w, ez[c])), better);
    }
    best = _mm256_max_pd(best, zero);
    {
      const __m256d found = Ge(best_triangle, zero), fitted = And(found, Le(best, bound));
      const __m256d mx = And(fitted, x), my = And(fitted, y), mz = And(fitted, z);
      const __m256d nx = And(fitted, cx), ny = And(fitted, cy), nz = And(fitted, cz);
      const __m256d qv[3] = {mx, my, mz}, pv[3] = {nx, ny, nz};
      acc[0] = Add(acc[0], And(fitted, one));
      for (int i = 0; i < 3; ++i) {
        acc[1 + i] = Add(acc[1 + i], qv[i]);
        acc[4 + i] = Add(acc[4 + i], pv[i]);
        for (int j = 0; j < 3; ++j) acc[7 + 3 * i + j] = Add(acc[7 + 3 * i + j], Mul(qv[i], pv[j]));
      }
      acc[16] = Add(acc[16], Dot(mx, my, mz, mx, my, mz));
      acc[17] = Add(acc[17], Dot(nx, ny, nz, nx, ny, nz));
      acc[18] = Add(acc[18], And(fitted, best));
      acc[19] = Add(acc[19], And(found, one));
      acc[20] = Add(acc[20], And(found, best));
      if (plane && _mm256_movemask_pd(fitted)) {
        // Central-difference normal (e3 - e7) x (e5 - e1), or the best triangle's where a
        // cross neighbour's triangles are missing (a boundary pixel: rare, per lane).
        const __m256d ux = Sub(ex[3], ex[7]), uy = Sub(ey[3], ey[7]), uz = Sub(ez[3], ez[7]);
        const __m256d vx = Sub(ex[5], ex[1]), vy = Sub(ey[5], ey[1]), vz = Sub(ez[5], ez[1]);
        __m256d nx_ = Sub(Mul(uy, vz), Mul(uz, vy)), ny_ = Sub(Mul(uz, vx), Mul(ux, vz)),
                nz_ = Sub(Mul(ux, vy), Mul(uy, vx));
        alignas(32) double tri[4];
        _mm256_store_pd(tri, best_triangle);
        bool patched = false;
        alignas(32) double lx[4], ly[4], lz[4];
        for (size_t l = 0; l < lanes; ++l) {
          const uint8_t m = ring[l];
          if (!m || tri[l] < 0 || ((m & 0x0c) && (m & 0xc0) && (m & 0x30) && (m & 0x03))) continue;
          if (!patched) {
            _mm256_store_pd(lx, nx_), _mm256_store_pd(ly, ny_), _mm256_store_pd(lz, nz_);
            patched = true;
          }
          const int t = static_cast<int>(tri[l]), c = (t + 1) & 7;
          alignas(32) double e[6][4];
          _mm256_store_pd(e[0], ex[t]), _mm256_store_pd(e[1], ey[t]), _mm256_store_pd(e[2], ez[t]);
          _mm256_store_pd(e[3], ex[c]), _mm256_store_pd(e[4], ey[c]), _mm256_store_pd(e[5], ez[c]);
          lx[l] = e[1][l] * e[5][l] - e[2][l] * e[4][l];
          ly[l] = e[2][l] * e[3][l] - e[0][l] * e[5][l];
          lz[l] = e[0][l] * e[4][l] - e[1][l] * e[3][l];
        }
        if (patched) nx_ = _mm256_load_pd(lx), ny_ = _mm256_load_pd(ly), nz_ = _mm256_load_pd(lz);
        // Unit normal; lanes without a fitted pair are zeroed (their norm may be 0).
        const __m256d norm = _mm256_sqrt_pd(Dot(nx_, ny_, nz_, nx_, ny_, nz_));
        const __m256d usable = And(fitted, Gt(norm, zero));
        const __m256d safe = Blend(one, norm, usable);
        nx_ = And(usable, _mm256_div_pd(nx_, safe));
        ny_ = And(usable, _mm256_div_pd(ny_, safe));
        nz_ = And(usable, _mm256_div_pd(nz_, safe));
        const __m256d sx = Mul(cx, inverse_scale), sy = Mul(cy, inverse_scale),
                      sz = Mul(cz, inverse_scale);
        const __m256d plane_row[6] = {Sub(Mul(sy, nz_), Mul(sz, ny_)),
                                      Sub(Mul(sz, nx_), Mul(sx, nz_)),
                                      Sub(Mul(sx, ny_), Mul(sy, nx_)),
                                      nx_,
                                      ny_,
                                      nz_};
        const __m256d gap = Dot(Sub(qx, cx), Sub(qy, cy), Sub(qz, cz), nx_, ny_, nz_);
        int entry = 0;
        for (int i = 0; i < 6; ++i) {
          for (int j = i; j < 6; ++j, ++entry)
            plane_acc[entry] = Add(plane_acc[entry], Mul(plane_row[i], plane_row[j]));
          plane_acc[21 + i] = Add(plane_acc[21 + i], Mul(plane_row[i], gap));
        }
      }
    }
    alignas(32) double d2_lanes[4], triangle[4];
    _mm256_store_pd(d2_lanes, best);
    _mm256_store_pd(triangle, best_triangle);
    for (size_t l = 0; l < lanes; ++l) {
      const size_t k = k0 + l;
      if (!ring[l] || triangle[l] < 0) {
        out.key[k] = -1;
        continue;
      }
      out.key[k] = centres[l] * 8 + static_cast<int32_t>(triangle[l]);
      out.d2[k] = d2_lanes[l];
    }
  }
  double total[21];
  for (int a = 0; a < 21; ++a) {
    alignas(32) double lane[4];
    _mm256_store_pd(lane, acc[a]);
    total[a] = (lane[0] + lane[1]) + (lane[2] + lane[3]);
  }
  sums->n += total[0];
  for (int i = 0; i < 3; ++i) sums->sx[i] += total[1 + i], sums->sy[i] += total[4 + i];
  for (int i = 0; i < 9; ++i) sums->sxy[i] += total[7 + i];
  sums->sxx += total[16];
  sums->syy += total[17];
  sums->residual += total[18];
  sums->all_n += total[19];
  sums->all_residual += total[20];
  if (!plane) return;
  for (int a = 0; a < 27; ++a) {
    alignas(32) double lane[4];
    _mm256_store_pd(lane, plane_acc[a]);
    const double sum = (lane[0] + lane[1]) + (lane[2] + lane[3]);
    if (a < 21)
      plane->normal_matrix[a] += sum;
    else
      plane->rhs[a - 21] += sum;
  }
}

#undef FACECAST_AVX2

#else

bool HaveFanSearchAvx2() { return false; }
void FanSearchAvx2(const FanSearchMap&, const double*, const double*, const double*, const double*,
                   const double*, size_t, double, const FanSearchPairs&, FanSearchSums*,
                   FanSearchPlane*) {}

#endif

}  // namespace facecast::analysis
