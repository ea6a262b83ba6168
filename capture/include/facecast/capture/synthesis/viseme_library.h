// The viseme library of thesis §6.2: for each of the 17 visemes of Table 6.1 one static
// frame V_i = {D_i, T_i, F_i,0} picked from a captured (or simulated) sequence of the thesis
// sentence at the middle t_i = (t^s_i + t^e_i) / 2 of the viseme, with F_i,0 the vector
// field deforming V_i to the neutral viseme V_0. Also its file format (docs/synthesis.md).
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "facecast/capture/analysis/flow.h"
#include "facecast/capture/speech/viseme.h"
#include "facecast/model/geometry.h"
#include "facecast/model/maps.h"
#include "facecast/model/status.h"

namespace facecast {

/// F_i,0 of §6.2 on the texture-map grid of a library, in the analysis convention of
/// flow.h (eq. 5.6) with p = V_0 and q = V_i: the surface point at pixel x of the neutral
/// viseme lies at x + F(x) in viseme V_i, so sampling V_i at x + F(x) deforms it onto V_0
/// (the thesis's "vector field deforming V_i to the neutral viseme").
using VisemeFlow = FlowField;

/// Estimates F_i,0 between two frames of the same map geometry: returns the flow on the
/// texture grid from `neutral` (V_0) to `viseme` (V_i) as defined for VisemeFlow.
using FlowEstimator =
    std::function<Result<VisemeFlow>(const EllipsoidFrame& neutral, const EllipsoidFrame& viseme)>;

/// OpenCV's DIS optical flow (fast preset) on the texture luminance, smoothed with a
/// Gaussian of sigma = 6 px per 256 px of texture width (the setting eval speech measured
/// best, docs/synthesis.md).
FlowEstimator DisFlowEstimator();

/// The thesis's own non-rigid alignment (§5.3, alignment.h: eq. 5.8 block matching of
/// texture and shape with the eq. 5.9-5.12 weights) from V_0 to V_i, default options;
/// `range_mm` is the packing range of the frames' displacement.
FlowEstimator AlignmentFlowEstimator(double range_mm);

/// One static viseme frame.
struct VisemeEntry {
  Viseme viseme = Viseme::kSilence;
  double source_time_s = 0;      ///< t_i in the training sequence, s
  DisplacementMap displacement;  ///< D_i, mm, on the library's map grid
  TextureMap texture;            ///< T_i on the library's texture grid
  VisemeFlow flow_to_neutral;    ///< F_i,0 on the texture grid (zero for V_0)
};

struct VisemeLibrary {
  MapGeometry map;                                           ///< geometry of the displacement maps
  double range_mm = DisplacementQuantiser::kDefaultRangeMm;  ///< packing range of frames
  int texture_width = 0;                                     ///< px
  int texture_height = 0;                                    ///< px
  /// The map ellipsoid in the head frame (the training frame's ellipsoid with its head pose
  /// removed); a synthesised frame's ellipsoid is this moved by the frame's pose.
  Ellipsoid ellipsoid;
  std::vector<VisemeEntry> entries;  ///< at most one per viseme, sorted by viseme id

  /// The entry of `viseme`, or nullptr when the training sequence did not contain it.
  const VisemeEntry* Find(Viseme viseme) const;
  /// Checks sizes of every entry against the library's grids, the presence of V_0, unique
  /// ids and finite values.
  Status Validate() const;
};

struct VisemeLibraryOptions {
  /// Frame rate of the training sequence (frame k at k / frame_rate s). Default 25.
  double frame_rate = 25.0;
  /// Estimator of F_i,0; empty selects DisFlowEstimator().
  FlowEstimator flow;
  Status Validate() const;
};

/// Builds the library from a training sequence and its viseme timing. For a viseme that
/// occurs several times the longest occurrence is used (the most static mouth shape);
/// V_0 is taken from the longest silence. Visemes that do not occur are left out (the
/// synthesiser then falls back to V_0 and counts the fallbacks). Fails without silence.
Result<VisemeLibrary> BuildVisemeLibrary(const std::vector<EllipsoidFrame>& frames,
                                         const VisemeTimeline& timeline, double range_mm,
                                         const MapGeometry& map,
                                         const VisemeLibraryOptions& options = {});

/// Caps applied when reading a library (external input).
struct VisemeLibraryLimits {
  static constexpr int kMaxDimension = 1024;             ///< map / texture width and height
  static constexpr uint64_t kMaxFileBytes = 256u << 20;  ///< whole file
};

/// Serialises a library: magic "FCVL", version 2, geometry, then (V_0 first, the others as
/// byte differences from it) per entry a zlib-
/// compressed block of packed 24-bit displacement codes, RGB texture and flow in 1/32 px
/// (int16); little-endian; layout in docs/synthesis.md.
Result<std::vector<uint8_t>> EncodeVisemeLibrary(const VisemeLibrary& library);
/// Parses bytes from EncodeVisemeLibrary; malformed, truncated or oversized input gives
/// kInvalidData / kUnsupported, never a crash or an allocation beyond the caps.
Result<VisemeLibrary> DecodeVisemeLibrary(const uint8_t* data, size_t size);
Status SaveVisemeLibrary(const std::string& path, const VisemeLibrary& library);
Result<VisemeLibrary> LoadVisemeLibrary(const std::string& path);

}  // namespace facecast
