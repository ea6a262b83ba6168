// The one triangle mesh type of facecast and its file readers. Every module that holds a
// surface as triangles uses it: the rig simulator's scenes, the stereo core's output, the
// shared face scans mapped onto ellipsoids, and the statistical face model's templates.
// (The codec's decoded Mesh, facecast/codec/mesh.h, is the decoder's output in the stream's
// own convention: per-vertex uv with v downwards and the frame's texture.)
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "facecast/model/status.h"

namespace facecast {

/// An indexed triangle mesh. Positions are in mm (float, as mesh files and decoded frames
/// store them). Colours, confidence and texture coordinates are optional; each is empty or
/// complete.
struct TriangleMesh {
  std::vector<Eigen::Vector3f> vertices;        ///< mm
  std::vector<std::array<uint32_t, 3>> faces;   ///< vertex indices
  std::vector<std::array<uint8_t, 3>> colours;  ///< empty or one RGB per vertex
  std::vector<float> confidence;                ///< empty or one per vertex, 0..1
  /// Texture coordinates in OBJ convention: u to the right, v upwards, (0, 0) at the
  /// bottom-left corner of the texture image. Empty for an untextured mesh.
  std::vector<Eigen::Vector2f> uvs;
  /// Empty, or one entry per face: indices into `uvs` of its three corners.
  std::vector<std::array<uint32_t, 3>> uv_faces;

  bool textured() const { return !uv_faces.empty(); }
  /// Checks there are vertices and faces, every index in range, finite coordinates and that
  /// each optional attribute is empty or complete.
  [[nodiscard]] Status Validate() const;
  /// Applies world = R * p + t to every vertex (R, t in double, stored in float).
  void Transform(const Eigen::Matrix3d& rotation, const Eigen::Vector3d& translation_mm);
};

/// Reads a PLY file (ASCII, binary little- or big-endian): vertex x, y, z of any numeric
/// type, optional red, green, blue (0..255), other properties skipped; faces as lists of
/// vertex indices (`vertex_indices` or `vertex_index`), polygons fanned into triangles.
/// Rejects files over 1 GiB, more than 50 million elements, polygons over 1000 corners,
/// truncated bodies, non-finite vertices and out-of-range indices; errors name the file.
[[nodiscard]] Result<TriangleMesh> LoadPly(const std::string& path);

/// Reads a Wavefront OBJ file: `v x y z` vertices, `vt u v` texture coordinates and `f`
/// faces whose corners are `v`, `v/vt`, `v/vt/vn` or `v//vn` (1-based, or negative =
/// relative to the end; polygons are fanned into triangles); other statements are ignored.
/// The mesh is textured when every face gives vt indices. Same limits as LoadPly; faces
/// that mix corners with and without vt are refused; errors name the line.
[[nodiscard]] Result<TriangleMesh> LoadObj(const std::string& path);

/// LoadPly or LoadObj by the file's extension (.ply / .obj, any case).
[[nodiscard]] Result<TriangleMesh> LoadMesh(const std::string& path);

}  // namespace facecast
