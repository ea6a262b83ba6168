// Dense 2D flow fields over map pixels and the warps that apply them (thesis §5.3).
//
// Convention (eq. 5.6): a flow F_{p,q} is indexed by the pixels x of frame p and points to
// where that pixel's content lies in frame q, in px of the flow's own resolution:
//   I_p(x) ≈ I_q(x + F_{p,q}(x)).
// Pixel (i, j) is column i, row j, with its centre at the integer coordinates (i, j), as in
// DisplacementMap::Index and ImageRgb8::At. OpenCV's dense optical flow of (prev, next) has
// the same convention with p = prev, q = next.
//
// Two warps follow from it:
//  - BackwardWarp(I_q, F_{p,q}) pulls q's content into p's pixel grid: out(x) = I_q(x + F(x)),
//    bilinear sampling, no gaps (what you want when the flow is indexed by the output).
//  - ForwardWarp(I_p, F_{p,q}) pushes p's content into q's pixel grid (eq. 5.13, §5.3.2):
//    pixel x of p lands at x + F(x). The gaps a forward warp of points leaves (fig. 5.23a)
//    are filled by interpolating between the landed pixels (fig. 5.23b), done exactly: the
//    pixel grid is warped as a mesh of triangles (two per pixel quad) and every output pixel
//    a landed triangle covers gets the linear interpolation of its three corners. This
//    aligns D_p, T_p to q.
#pragma once

#include <cstdint>
#include <vector>

#include "facecast/model/maps.h"
#include "facecast/model/status.h"

namespace facecast {

/// A dense 2D vector field over a width x height pixel grid, px. Owns its samples.
struct FlowField {
  int width = 0;
  int height = 0;
  std::vector<float> dx;  ///< horizontal component (towards larger columns), px, row-major
  std::vector<float> dy;  ///< vertical component (towards larger rows, i.e. down), px

  FlowField() = default;
  /// A zero (identity) flow of the given size.
  FlowField(int w, int h)
      : width(w),
        height(h),
        dx(static_cast<size_t>(w) * h, 0.f),
        dy(static_cast<size_t>(w) * h, 0.f) {}
  size_t Index(int i, int j) const { return static_cast<size_t>(j) * width + i; }
  bool empty() const { return dx.empty(); }

  /// Checks positive dimensions up to MapGeometry::kMaxDimension, matching sample counts and
  /// finite components.
  Status Validate() const;

  /// Bilinear sample at continuous pixel coordinates (x, y), clamped to the grid (px).
  void Sample(double x, double y, double* u, double* v) const;
};

/// The flow of the same motion on a grid of another resolution over the same domain (for
/// example a 512^2 texture flow applied to a 256^2 displacement map): bilinear resampling with
/// the pixel-centre rule x' = (x + 0.5) * w'/w - 0.5, vectors scaled by w'/w and h'/h.
[[nodiscard]] Result<FlowField> ResizeFlow(const FlowField& flow, int width, int height);

/// Concatenation: F_{a,c}(x) = F_{a,b}(x) + F_{b,c}(x + F_{a,b}(x)), F_{b,c} sampled
/// bilinearly (how §5.3.3 joins F_{t,t-1} ... F_{1,0} into F_{t,0}). Same sizes required.
[[nodiscard]] Result<FlowField> ComposeFlows(const FlowField& a_to_b, const FlowField& b_to_c);

/// s * F (s = 0 identity, s = 1 unchanged): the partial deformations of ch. 6 (eq. 6.2-6.3).
FlowField ScaleFlow(const FlowField& flow, double s);

/// out(x) = image(x + F(x)), bilinear, coordinates clamped to the image. `flow` must have the
/// image's size.
[[nodiscard]] Result<ImageRgb8> BackwardWarp(const ImageRgb8& image, const FlowField& flow);

/// out(x) = map(x + F(x)), bilinear over the valid samples of the 2x2 neighbourhood with the
/// weights renormalised; a pixel is valid when valid neighbours carry at least half of the
/// bilinear weight (so the mask's edge moves with the flow and nothing is invented beyond it).
[[nodiscard]] Result<DisplacementMap> BackwardWarp(const DisplacementMap& map,
                                                   const FlowField& flow);

/// Options of the forward warp.
struct ForwardWarpOptions {
  /// A grid triangle whose landed edges are longer than this (px) is a tear of the flow and
  /// is not filled: the interpolation bridges gaps of a few pixels only, as §5.3.2 intends.
  /// [1, 256], default 8.
  double max_edge_px = 8;

  Status Validate() const;
};

/// Forward warp of a texture (eq. 5.13): pixel x of `image` moves to x + F(x). Output pixels
/// that no landed triangle covers keep `image`'s own pixel at that position (zero motion
/// there), so the result is always a complete image of the same size.
[[nodiscard]] Result<ImageRgb8> ForwardWarp(const ImageRgb8& image, const FlowField& flow,
                                            const ForwardWarpOptions& options = {});

/// Forward warp of a displacement map (eq. 5.13) respecting its mask: only grid triangles
/// whose three corners are measured are filled (nothing is extrapolated past the edge of the
/// measured surface, a hole stays a hole), and output pixels that stay empty have mask 0.
[[nodiscard]] Result<DisplacementMap> ForwardWarp(const DisplacementMap& map, const FlowField& flow,
                                                  const ForwardWarpOptions& options = {});

}  // namespace facecast
