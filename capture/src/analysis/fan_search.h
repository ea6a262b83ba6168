// Private to the displacement-map ICP: the lookup and closest-point search of one ICP pass
// (thesis Algorithm 2 line 5, fig. 5.2) for four q points at a time with AVX2, selected at
// run time. The scalar reference is MapRegistrar::Impl::Correspond in registration.cc; this
// kernel performs the same tests (Ericson's closest point on a triangle, the same region
// order, the same quotients) without branches, so it pairs every point with the same fan
// triangle and the same closest point up to the last bit of a dot product.
#pragma once

#include <cstddef>
#include <cstdint>

#include "map_rays.h"

namespace facecast::analysis {

/// Map p as the kernel reads it (all pointers borrowed for the call).
struct FanSearchMap {
  /// p-local vertices of the rigid rows and the ring row below them, zero where invalid
  /// (mm); index j * width + i.
  const double* x = nullptr;
  const double* y = nullptr;
  const double* z = nullptr;
  /// Per rigid-row pixel: 1 where measured.
  const uint8_t* valid = nullptr;
  /// Per rigid-row pixel: bit t set when fan triangle t (centre, ring t, ring t + 1) has
  /// three measured vertices.
  const uint8_t* ring_valid = nullptr;
  int width = 0, rigid_rows = 0;
  int ring_offset[8] = {0, 0, 0, 0, 0, 0, 0, 0};  ///< index offsets of the 8 ring pixels
  PixelLocator locate;  ///< p's ellipsoid: p-local point to continuous pixel coordinates
};

/// Per q point: key = p pixel * 8 + fan triangle, or -1 when the point has no partner, and
/// the squared distance to the closest point (mm^2).
struct FanSearchPairs {
  int32_t* key = nullptr;
  double* d2 = nullptr;
};

/// Procrustes sums of the pairs closer than the bound (see MapRegistrar), accumulated four
/// lanes at a time (so in another order than the scalar code: equal up to rounding).
struct FanSearchSums {
  double n = 0, sx[3] = {0, 0, 0}, sy[3] = {0, 0, 0}, sxy[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};
  double sxx = 0, syy = 0, residual = 0;
  double all_n = 0, all_residual = 0;  ///< every pair found, the bound ignored
};

/// Point-to-plane rows of the pairs closer than the bound (Chen & Medioni, as
/// MapRegistrar's coarse levels): per pair the unit normal n of p at the closest point c
/// (central difference of the 3x3 neighbourhood where all four cross neighbours' triangles
/// exist, else the fan triangle's), the row r = ((c * inverse_scale) x n, n), and the sums
/// of r r^T (upper triangle, row-major: 21 entries) and r ((z - c) . n).
struct FanSearchPlane {
  double inverse_scale = 1;
  double normal_matrix[21] = {};
  double rhs[6] = {};
};

/// True when this CPU runs the AVX2 kernel.
bool HaveFanSearchAvx2();

/// Moves the `n` q points (x, y, z, relative to the q centroid, mm) by the rotation
/// (row-major 3x3) and translation into p-local coordinates, looks each up in p and finds
/// the closest point on the valid triangles of the fan around the pixel hit; pairs with a
/// squared distance up to max_d2 (mm^2) go into `sums` (sxy row-major: sum x_i y_j, x the q
/// point, y its closest point), and into `plane` when it is not null. Requires
/// HaveFanSearchAvx2().
void FanSearchAvx2(const FanSearchMap& map, const double rotation[9], const double translation[3],
                   const double* x, const double* y, const double* z, size_t n, double max_d2,
                   const FanSearchPairs& out, FanSearchSums* sums, FanSearchPlane* plane);

}  // namespace facecast::analysis
