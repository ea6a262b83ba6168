// Small image types of the reconstruction core (thesis ch. 3-4), 8-bit grey and float
// images, and the scenes the rig simulator renders, as facecast::TriangleMesh
// (facecast/model/mesh.h, the one mesh type).
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "facecast/capture/procedural_head.h"
#include "facecast/model/mesh.h"
#include "facecast/model/status.h"

namespace facecast {

/// An 8-bit single-channel image, rows top to bottom.
struct GrayImage {
  int width = 0;
  int height = 0;
  std::vector<uint8_t> pixels;  ///< width * height

  GrayImage() = default;
  GrayImage(int w, int h) : width(w), height(h), pixels(static_cast<size_t>(w) * h, 0) {}
  uint8_t& At(int x, int y) { return pixels[static_cast<size_t>(y) * width + x]; }
  uint8_t At(int x, int y) const { return pixels[static_cast<size_t>(y) * width + x]; }
  bool empty() const { return pixels.empty(); }
};

/// A float single-channel image (depth in mm, disparity in px, scores), rows top to bottom.
struct FloatImage {
  int width = 0;
  int height = 0;
  std::vector<float> values;  ///< width * height

  FloatImage() = default;
  FloatImage(int w, int h, float fill = 0.0f)
      : width(w), height(h), values(static_cast<size_t>(w) * h, fill) {}
  float& At(int x, int y) { return values[static_cast<size_t>(y) * width + x]; }
  float At(int x, int y) const { return values[static_cast<size_t>(y) * width + x]; }
  bool empty() const { return values.empty(); }
};

/// A square plane of side `size_mm` centred at `centre`, facing `normal`, with
/// `cells` x `cells` quads; coloured with a soft checker so colour images show structure.
TriangleMesh MakePlane(const Eigen::Vector3d& centre, const Eigen::Vector3d& normal, double size_mm,
                       int cells);
/// A UV sphere of `radius_mm` with `rings` latitude bands and 2 * rings longitude sectors.
TriangleMesh MakeSphere(const Eigen::Vector3d& centre, double radius_mm, int rings);

/// The procedural head at frame `index` as a mesh in the world frame: its SurfaceRadius
/// sampled along the frame-0 rays of a `resolution` x `resolution` grid over theta in
/// [-pi, pi) and phi in [-pi/2, pi/2] (closed around the back where measurable), moved by
/// the frame's pose, coloured by SurfaceColour.
TriangleMesh MakeHeadMesh(const ProceduralHead& head, uint32_t index, int resolution);

/// Assigns a skin-like colour that varies smoothly with position (for meshes with none).
void PaintSkin(TriangleMesh* mesh);

/// Centres a mesh: the bounding-box centre moves to `target`.
void CentreMesh(TriangleMesh* mesh, const Eigen::Vector3d& target);

}  // namespace facecast
