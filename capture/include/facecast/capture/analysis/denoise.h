// Denoising before lossy coding (issue 15): the motion-adaptive spatio-temporal filter of the
// displacement (filtering.h, thesis §5.2 made motion-adaptive) and a temporal texture filter
// along the registered frames, offline (DenoiseSequence) or streaming (Denoiser) for live
// capture.
//
// Both work on registered frames: a pixel shows the same point of the head in every frame
// (RegisterSequence + RemapDisplacementMap, OnlineRegistration, or maps whose ellipsoid
// follows the head). A sample is averaged in only where it agrees with the pixel being
// filtered to within a few noise sigmas, so moving regions (the mouth) fall back to their own
// frame instead of being averaged across real motion.
#pragma once

#include <array>
#include <deque>
#include <vector>

#include "facecast/capture/analysis/filtering.h"
#include "facecast/model/maps.h"
#include "facecast/model/status.h"

namespace facecast {

/// Options of the temporal texture filter.
struct TextureFilterOptions {
  /// Temporal window g: frames t - g/2 .. t + g/2 (shifted inside the sequence at its ends
  /// when full_window_at_ends); 0 = no filtering. 0..64.
  int temporal_size = 10;
  double sigma_temporal_frames = 5.0;  ///< Gaussian weight over the frame offset (frames)
  /// A frame tau is kept for pixel x with weight exp(-dG^2 / 2 (k sigma_dG)^2): dG the
  /// largest difference over R, G, B of the guide (each channel's (2 guide_radius + 1)^2 box
  /// mean) between frames tau and t at x, sigma_dG its noise level, k = range_sigmas;
  /// 0.5..20.
  double range_sigmas = 2.0;
  int guide_radius = 1;  ///< px; 0..4
  /// Noise of the guide's frame differences (grey levels RMS); 0 = estimated per sequence
  /// (RobustNoiseSigma of the channels' differences over up to 16 frame pairs).
  double guide_noise = 0.0;
  bool full_window_at_ends = true;

  Status Validate() const;
};

/// Filters a registered texture sequence (all frames one size) along time; frame t of the
/// result is the agreement-weighted mean of the frames of its window, per RGB channel,
/// rounded. Fails on an empty sequence, mismatched sizes or invalid options.
[[nodiscard]] Result<std::vector<TextureMap>> FilterTextureSequence(
    const std::vector<TextureMap>& registered, const TextureFilterOptions& options);

/// The per-channel box means of one texture that the texture filter compares (internal; the
/// Denoiser keeps them for its buffered frames).
using TextureGuide = std::array<std::vector<float>, 3>;

/// One registered frame to denoise: a displacement map (mm) and/or its texture (either may
/// be empty, consistently over a sequence).
struct DenoiseFrame {
  DisplacementMap map;
  TextureMap texture;
};

/// Options of the denoising step.
struct DenoiseOptions {
  /// The displacement filter: the thesis's n, m = 4, g = 10, sigma_s = sigma_t = 5, made
  /// motion-adaptive (motion_adaptive = true, full_window_at_ends = true).
  SpatioTemporalFilterOptions shape = MotionAdaptiveShape();
  TextureFilterOptions texture;
  /// Frames after frame t that the streaming Denoiser waits for before emitting it (its
  /// latency, frames): the window of frame t is the g + 1 frames ending at t + lookahead.
  /// 0 = causal (no delay, only past frames). 0..shape.temporal_size / 2.
  int lookahead_frames = 0;

  static SpatioTemporalFilterOptions MotionAdaptiveShape() {
    SpatioTemporalFilterOptions o;
    o.motion_adaptive = true;
    o.full_window_at_ends = true;
    return o;
  }
  Status Validate() const;
};

/// Denoises a whole registered sequence (offline: each frame's window centred on it, shifted
/// inside the sequence at its ends).
[[nodiscard]] Result<std::vector<DenoiseFrame>> DenoiseSequence(
    const std::vector<DenoiseFrame>& frames, const DenoiseOptions& options);

/// Streaming denoiser for live capture: keeps the last g + 1 frames (g = the larger temporal
/// size of shape and texture), emits frame t once frame t + lookahead_frames has been pushed
/// (latency = lookahead_frames frames; 0 = causal), filtered over the window of frames
/// ending at t + lookahead. Flush emits the last lookahead_frames frames at the end.
/// Cost per pushed frame: one motion-adaptive filter run over the buffer (the spatial pass
/// is recomputed for every buffered frame).
class Denoiser {
 public:
  explicit Denoiser(const DenoiseOptions& options = {});

  /// Checks the options; call once before Push.
  [[nodiscard]] Status Init();
  /// Adds the next registered frame; every frame must match the first one's sizes. Returns
  /// the frames that became ready (none during the first lookahead_frames pushes).
  [[nodiscard]] Result<std::vector<DenoiseFrame>> Push(DenoiseFrame frame);
  /// End of stream: the frames still held back.
  [[nodiscard]] Result<std::vector<DenoiseFrame>> Flush();
  int latency_frames() const { return options_.lookahead_frames; }

 private:
  /// Filters buffered frame `index` over the buffer.
  [[nodiscard]] Result<DenoiseFrame> Emit(size_t index) const;

  DenoiseOptions options_;
  bool initialised_ = false;
  size_t capacity_ = 1;
  size_t pending_ = 0;  ///< pushed frames not yet emitted
  std::deque<DenoiseFrame> buffer_;
  std::deque<TextureGuide> guides_;  ///< of buffer_'s textures
};

}  // namespace facecast
