// Visual speech synthesis from a viseme timeline (thesis §6.2): the piecewise-linear weight
// W(t) of eq. 6.1, flow-aligned blending of eq. 6.2-6.4 between the library visemes V_j and
// V_k around each sample time, plain cross-fading as the baseline, and the compact
// "viseme mode" stream an endpoint sends instead of 3D video (beyond the thesis).
#pragma once

#include <cstdint>
#include <vector>

#include "facecast/capture/speech/viseme.h"
#include "facecast/capture/synthesis/viseme_library.h"
#include "facecast/model/geometry.h"
#include "facecast/model/maps.h"
#include "facecast/model/status.h"

namespace facecast {

/// Eq. 6.1: W(t) = (t - t_j) / (2 (t^s_k - t_j)) for t <= t^s_k, else
/// 0.5 + (t - t^s_k) / (2 (t_k - t^s_k)); clamped to [0, 1]. W = 0 at t_j (all V_j),
/// 0.5 at the start t^s_k of viseme k, 1 at its middle t_k (all V_k). Degenerate spans
/// (t^s_k <= t_j or t_k <= t^s_k) are treated as a step at t^s_k.
double VisemeWeight(double t, double t_j, double start_k, double t_k);

enum class BlendMode {
  kFlowAligned,  ///< eq. 6.2-6.4: warp V_j and V_k onto V_t, then blend
  kCrossFade,    ///< baseline: blend D and T without alignment
};

struct SynthesisOptions {
  double frame_rate = 25.0;  ///< output frames per second (thesis: 25)
  BlendMode mode = BlendMode::kFlowAligned;
  /// Fixed-point iterations that carry the neutral-frame flows to the pixels of V_t (see
  /// docs/synthesis.md); 0 evaluates them at the V_t pixel directly. Default 2.
  int inverse_iterations = 2;
  Status Validate() const;
};

/// Which library visemes and weight a sample time uses.
struct SynthesisSample {
  Viseme from = Viseme::kSilence;  ///< V_j
  Viseme to = Viseme::kSilence;    ///< V_k
  double weight = 0;               ///< W(t): 0 = all V_j, 1 = all V_k
};

/// Synthesises frames from a viseme library. Holds a copy of the library; thread-compatible.
class VisemeSynthesiser {
 public:
  static Result<VisemeSynthesiser> Create(VisemeLibrary library, const SynthesisOptions& options);

  const VisemeLibrary& library() const { return library_; }
  const SynthesisOptions& options() const { return options_; }

  /// Number of frames for a timeline: 25 x t^e_{n-1} at 25 fps (thesis §6.2), frame k at
  /// k / frame_rate s.
  int FrameCount(const VisemeTimeline& timeline) const;
  /// V_j, V_k and W at time t: between consecutive viseme middles t_j <= t <= t_k; before
  /// the first middle the first viseme, after the last middle the last one.
  SynthesisSample Sample(const VisemeTimeline& timeline, double t_s) const;
  /// Synthesises the maps at time `t_s` (s): D_t in mm (mask: valid in both sources) and
  /// T_t on the library's grids. Visemes missing from the library are replaced by V_0 and
  /// counted in fallbacks().
  Status Synthesise(const VisemeTimeline& timeline, double t_s, DisplacementMap* displacement,
                    TextureMap* texture);
  /// The same from an explicit sample.
  Status Synthesise(const SynthesisSample& sample, DisplacementMap* displacement,
                    TextureMap* texture);
  /// Frame `index` as an EllipsoidFrame (packed displacement, texture, the given ellipsoid
  /// and pose, timestamp index / frame_rate).
  Result<EllipsoidFrame> Frame(const VisemeTimeline& timeline, uint32_t index,
                               const Ellipsoid& ellipsoid, const Pose& pose);
  int fallbacks() const { return fallbacks_; }

 private:
  VisemeSynthesiser(VisemeLibrary library, const SynthesisOptions& options);
  const VisemeEntry& Entry(Viseme viseme);

  VisemeLibrary library_;
  SynthesisOptions options_;
  int fallbacks_ = 0;
  // Scratch: aligning fields on the texture grid.
  std::vector<float> align_j_x_, align_j_y_, align_k_x_, align_k_y_;
};

/// Viseme mode (beyond the thesis): what a publisher sends instead of 3D video once the
/// receiver holds its viseme library. Per 40 ms packet: the viseme events that start in it
/// (id, start and end in ms, varint-coded relative to the packet) and the head pose
/// quantised to 1e-4 rad and 0.05 mm, delta-coded against the previous packet (zig-zag
/// varints). Audio travels beside it (Opus); layout in docs/synthesis.md.
struct VisemeStreamPacket {
  int64_t time_ms = 0;              ///< packet start (ms); packets every 1000 / frame_rate ms
  std::vector<TimedViseme> events;  ///< visemes starting in this packet
  Pose pose;                        ///< head pose at time_ms
};

/// Encodes one packet; `previous_pose` is the pose of the previous packet (zero for the
/// first). Times are rounded to 1 ms.
std::vector<uint8_t> EncodeVisemePacket(const VisemeStreamPacket& packet,
                                        const Pose& previous_pose);
/// Decodes a packet; `previous_pose` as for the encoder. Rejects malformed bytes (more than
/// 64 events, varints past the end, times beyond 10^7 ms).
Result<VisemeStreamPacket> DecodeVisemePacket(const uint8_t* data, size_t size,
                                              const Pose& previous_pose);

}  // namespace facecast
