// Non-rigid alignment of registered face frames (thesis §5.3): dense flow fields estimated by
// block matching on texture and shape together (eq. 5.8) with gradient / grey-scale
// eccentricity weights (eq. 5.9-5.12), the forward warp that aligns a frame to another
// (§5.3.2, flow.h) and the recursive alignment of sequences with a final direct pass (§5.3.3).
//
// Flows follow flow.h: F_{p,q} is indexed by frame p's texture pixels and points into frame q.
// They are estimated on the texture grid (512^2 in the thesis); the displacement map, usually
// coarser, is resampled onto that grid for matching and the flow is resized for warping it.
#pragma once

#include <vector>

#include "facecast/capture/analysis/flow.h"
#include "facecast/model/maps.h"
#include "facecast/model/status.h"

namespace facecast {

/// Beyond the thesis: what follows the block matching of eq. 5.8.
enum class FlowRefinement {
  kNone,         ///< eq. 5.8 block matching only (the thesis)
  kVariational,  ///< then the variational refinement of VariationalOptions
};

/// Beyond the thesis: a coarse-to-fine variational refinement of the block-matching flow.
/// It minimises over the lower-face window
///   sum_x psi(T_q(x + F) - T_p(x)) + shape_weight * psi(S_q(x + F) - S_p(x))
///         + smoothness * psi_s(|grad F_x|^2 + |grad F_y|^2)
/// with texture T and shape S in the grey levels of eq. 5.8 and the Charbonnier penalties
/// psi(r) = sqrt(r^2 + 1) and psi_s(g) = sqrt(g + 0.01^2) (robust to the mouth's occlusions,
/// edge preserving). Solved on a factor-2 pyramid, starting at the coarsest level from the
/// block-matching flow, by warping, lagged diffusivity and SOR sweeps. The smoothness term fills
/// in the along-edge component that block matching leaves undetermined on a straight edge (the
/// aperture problem of §5.3.1: the lip line), from the corners and texture around it.
struct VariationalOptions {
  double smoothness = 15;  ///< alpha: grey levels per unit of flow gradient; (0, 1000]
  /// Weight of the shape term relative to texture; [0, 100]. Default 0 (texture only),
  /// chosen by measurement: a point's displacement is not conserved when the jaw moves it
  /// (its radius changes with its direction), and with weight 1 the lip-feature error of
  /// `facecast eval alignment` was 1.94 px against 0.11 px without (docs/analysis.md).
  double shape_weight = 0;
  int levels = 4;       ///< pyramid levels (1 = full resolution only); 1..8
  int warps = 5;        ///< warping iterations per level; 1..50
  int irls = 3;         ///< lagged-diffusivity iterations per warp; 1..20
  int sor = 10;         ///< SOR sweeps per lagged-diffusivity iteration; 1..200
  int median_size = 5;  ///< median of the flow after every warp (0 = off, odd 3..15)
  bool init_from_block_matching = true;  ///< false: start from zero flow (ablation)

  Status Validate() const;
};

/// Options of the flow estimation (§5.3.1). Defaults are the thesis's unless noted.
struct AlignmentOptions {
  int texture_block = 5;  ///< |B_t| side, px of the texture grid (thesis 5x5); odd, 1..31
  int shape_block = 25;   ///< |B_s| side (thesis 25x25); odd, 1..63
  /// Exhaustive search over v in [-r, r]^2 (thesis: +-20 px on 512^2 textures). Given in px of
  /// a 512-wide texture and scaled with the texture width. 1..64.
  int search_radius = 20;
  /// The matched window (§5.3: only the lower face needs alignment), as fractions of the
  /// texture size: columns [region_left, region_right) x rows [region_top, region_bottom).
  /// Outside it the flow is zero.
  double region_left = 0.2, region_right = 0.8, region_top = 0.5, region_bottom = 0.95;
  /// Beyond the thesis: parabolic sub-pixel refinement of the minimum of E along each axis
  /// (the thesis's search is integer). Off = integer vectors. Ignored with the variational
  /// refinement, which makes the vectors sub-pixel itself.
  bool subpixel = true;
  /// Beyond the thesis: side of a median filter applied to each flow component (removes
  /// isolated mismatches); 0 = off (thesis), odd 3..15 otherwise. Default 5.
  int median_size = 5;
  /// Weights of eq. 5.8 from eq. 5.9-5.12 (false: wt = ws = 1, plain sum of both terms).
  bool use_weights = true;
  /// Use texture / shape at all (false drops the term: "texture only" / "shape only" of
  /// fig. 5.21 and 5.24).
  bool use_texture = true;
  bool use_shape = true;
  /// Beyond the thesis: refinement of the block-matching flow. Default kVariational (chosen
  /// by measurement, docs/analysis.md); kNone with subpixel = false and median_size = 0 is
  /// the thesis's method exactly.
  FlowRefinement refinement = FlowRefinement::kVariational;
  VariationalOptions variational;

  Status Validate() const;
};

/// Per-pixel weights w_t, w_s of eq. 5.8 on the texture grid (0 outside the region): eq. 5.9
/// W = sum |grad f| / eta over the block window, eta the grey-scale eccentricity of eq. 5.10
/// from the |grad f|-weighted central moments of the window (eq. 5.11-5.12), each map scaled
/// to mean 1 over the region.
struct AlignmentWeights {
  int width = 0, height = 0;
  std::vector<float> texture;  ///< w_t
  std::vector<float> shape;    ///< w_s
};

/// Computes the weights of frame p (the frame whose blocks are matched).
[[nodiscard]] Result<AlignmentWeights> ComputeAlignmentWeights(const TextureMap& texture,
                                                               const DisplacementMap& displacement,
                                                               const AlignmentOptions& options);

/// Eq. 5.8 minimised by exhaustive search: F_{p,q} on p's texture grid such that block B
/// around x in (T_p, D_p) matches (T_q, D_q) at x + F(x). Texture is compared as grey level
/// (0..255); shape in mm scaled to grey levels by the ratio of the mean gradient magnitudes of
/// p's texture (at least 1 grey level per px) and displacement over the region. Textures of one
/// size, displacement maps of one size (any, resampled onto the texture grid); invalid displacement
/// samples compare as the region's mean displacement.
[[nodiscard]] Result<FlowField> EstimateFlow(const TextureMap& texture_p,
                                             const DisplacementMap& displacement_p,
                                             const TextureMap& texture_q,
                                             const DisplacementMap& displacement_q,
                                             const AlignmentOptions& options = {});

/// Options of the sequence alignment (§5.3.3).
struct SequenceAlignmentOptions {
  AlignmentOptions flow;
  /// Recursive: F_{t,0} = F_{t,t-1} joined with F_{t-1,0} (ComposeFlows); false = direct
  /// F_{t,0} = EstimateFlow(t, 0) only (the "direct alignment" of fig. 5.26).
  bool recursive = true;
  /// Final direct pass: frame t is aligned to frame 0 once more and the residual joined in
  /// (removes the drift of the chain). Done against frame 0 backward-warped onto frame t's
  /// grid by the chained flow, which is equivalent to matching the aligned frame against
  /// frame 0 but free of the gaps and fold-overs (the opening mouth) of a forward warp.
  bool final_direct_pass = true;
  /// Search radius of the final pass (512-px units like search_radius): it corrects the small
  /// drift of the chain only. 1..64, default 3.
  int final_search_radius = 3;

  Status Validate() const;
};

/// The aligned sequence: every frame warped onto frame 0.
struct SequenceAlignment {
  std::vector<FlowField> to_first;             ///< F_{t,0} on the texture grid; [0] = zero
  std::vector<TextureMap> textures;            ///< forward-warped T_t (aligned to T_0)
  std::vector<DisplacementMap> displacements;  ///< forward-warped D_t (aligned to D_0)
};

/// Aligns frames 1..n-1 to frame 0. Needs at least two frames, textures of one size and
/// displacement maps of one size.
[[nodiscard]] Result<SequenceAlignment> AlignSequence(
    const std::vector<TextureMap>& textures, const std::vector<DisplacementMap>& displacements,
    const SequenceAlignmentOptions& options = {});

}  // namespace facecast
