// Reference mesh reconstruction of a decoded frame (thesis eq. 4.9 and §3.3.8) and the mesh
// file writers (PLY, OBJ + MTL + PNG, Draco .drc) and preview renderer.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "facecast/model/maps.h"
#include "facecast/model/status.h"

namespace facecast {

/// An indexed triangle mesh with per-vertex texture coordinates. Positions are in mm in the
/// world frame; uv in [0, 1] with v = 0 at the top row of the texture (image convention).
struct Mesh {
  std::vector<std::array<float, 3>> positions;
  std::vector<std::array<float, 2>> uvs;       ///< one per position
  std::vector<std::array<uint32_t, 3>> faces;  ///< counter-clockwise seen from outside
  TextureMap texture;                          ///< may be empty

  /// Checks that uvs are empty or one per position, that there are fewer than 2^32
  /// positions and that every face index is in range (the writers' precondition).
  [[nodiscard]] Status Validate() const;
};

struct TriangulationOptions {
  /// Step-discontinuity threshold (thesis §3.3.8): a triangle is made only when all three
  /// of its edges are shorter than this, in mm. Default 10 mm.
  double max_edge_mm = 10.0;
  Status Validate() const;
};

/// Triangulates a packed displacement map: vertex (i, j) = c + D(i, j) v(i, j) (eq. 4.9) for
/// every valid pixel, uv = ((i + 0.5) / width, (j + 0.5) / height); each 2x2 block of pixels
/// gives up to two triangles split along the shorter diagonal, kept only when the
/// step-discontinuity constraint holds. Deterministic: equal input gives an equal mesh.
Result<Mesh> TriangulateFrame(const EllipsoidFrame& frame, const MapGeometry& geometry,
                              const DisplacementQuantiser& quantiser,
                              const TriangulationOptions& options);
/// Same, into `mesh`, reusing its buffers (for decoding loops). The texture is copied.
Status TriangulateFrame(const EllipsoidFrame& frame, const MapGeometry& geometry,
                        const DisplacementQuantiser& quantiser, const TriangulationOptions& options,
                        Mesh* mesh);

/// Binary little-endian PLY with float x y z, float u v (texture_u/texture_v) and faces.
/// EncodePly returns the file's bytes (used for conformance md5s).
Result<std::string> EncodePly(const Mesh& mesh);
Status WritePly(const std::string& path, const Mesh& mesh);
/// Wavefront OBJ with `stem.mtl` and `stem.png` (the texture) beside it.
Status WriteObj(const std::string& path, const Mesh& mesh);
/// Draco mesh with positions (14-bit) and texture coordinates (12-bit) by default.
struct DracoOptions {
  int position_bits = 14;  ///< quantisation of positions, 1..30
  int uv_bits = 12;        ///< quantisation of texture coordinates, 1..30
  int speed = 5;           ///< Draco encode/decode speed, 0 (best) .. 10 (fastest)
  Status Validate() const;
};
Result<std::vector<uint8_t>> EncodeDraco(const Mesh& mesh, const DracoOptions& options);
Status WriteDrc(const std::string& path, const Mesh& mesh, const DracoOptions& options);
/// Decodes a Draco buffer to a mesh (positions, uvs, faces); used by tests and benchmarks.
Result<Mesh> DecodeDraco(const uint8_t* data, size_t size);

/// A view for the preview renderer: the camera looks at `target` from `yaw_deg` around the
/// vertical axis (0 = from the front, +z) and `pitch_deg` above, at `distance_mm`.
struct RenderView {
  double yaw_deg = 0;
  double pitch_deg = 0;
  double distance_mm = 700;
};

/// Renders the textured mesh with a z-buffer and simple Lambert shading into an RGB image
/// of `width` x `height` px (grey background). Used for the demo's contact sheet.
ImageRgb8 RenderMesh(const Mesh& mesh, const RenderView& view, int width, int height);

}  // namespace facecast
