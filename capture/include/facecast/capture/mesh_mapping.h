// Ellipsoidal mapping of surfaces that are not already maps: binary PLY triangle meshes (the
// shared face scans) and the procedural head placed anywhere in the world. Used to build
// registration inputs with a known rigid motion (thesis §5.1.2).
#pragma once

#include <array>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "facecast/capture/geometry.h"
#include "facecast/capture/maps.h"
#include "facecast/capture/procedural_head.h"
#include "facecast/capture/status.h"

namespace facecast {

/// An indexed triangle mesh, vertices in mm.
struct TriangleMesh {
  std::vector<Eigen::Vector3d> vertices;
  std::vector<std::array<int, 3>> triangles;
};

/// Reads a PLY file (binary little/big endian or ASCII) with float/double x, y, z vertex
/// properties (others skipped) and faces given as lists of vertex indices (polygons are
/// fanned into triangles). Rejects truncated files, bad indices and more than 50 million
/// elements.
[[nodiscard]] Result<TriangleMesh> ReadPly(const std::string& path);

/// Maps `mesh`, moved into the world by `placement`, onto the rays of `ellipsoid` (world):
/// each triangle is projected into the (theta, phi) domain and the rays of the pixels it
/// covers are intersected with it exactly (Moeller-Trumbore); the farthest hit along a ray
/// is kept (the outer surface). Rays without a hit get no measurement.
[[nodiscard]] Result<DisplacementMap> MapMesh(const TriangleMesh& mesh,
                                              const Eigen::Isometry3d& placement,
                                              const Ellipsoid& ellipsoid,
                                              const MapGeometry& geometry);

/// An ellipsoid suited to a face mesh looking along +z: centred on the bounding box,
/// |v1| = |v2| = half the box width, |v3| = alpha |v1|.
Ellipsoid FaceEllipsoid(const TriangleMesh& mesh, double alpha);

/// Maps the procedural head with mouth `opening`, moved into the world by `placement`
/// (head frame -> world), onto the rays of `ellipsoid` (world). Exact up to 1e-6 mm: each
/// ray is intersected with the star-shaped head surface by a bracketed secant search,
/// keeping the outermost crossing. ProceduralHead::GroundTruth is the special case where
/// the ellipsoid is the head's own.
[[nodiscard]] Result<DisplacementMap> MapProceduralHead(const ProceduralHead& head, double opening,
                                                        const Eigen::Isometry3d& placement,
                                                        const Ellipsoid& ellipsoid,
                                                        const MapGeometry& geometry);

}  // namespace facecast
