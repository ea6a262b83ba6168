// The whole chain on the simulated rig (the mission's data path): a scene filmed by the
// three-unit rig -> reconstruction (CaptureSession, defaults as `facecast capture` ships them)
// -> lossy encoding -> decoding -> triangulated mesh, every stage measured against the
// simulator's ground truth (the scene mesh the rig rendered), not against the stage before.
#pragma once

#include <cstdint>
#include <functional>
#include <string>

#include "facecast/codec/options.h"
#include "facecast/eval/report.h"
#include "facecast/model/status.h"

namespace facecast::eval {

struct ChainOptions {
  /// Scene: "head" (procedural, in motion; default), "plane", "sphere", or a .ply/.obj mesh
  /// swaying rigidly (RigScene).
  std::string source = "head";
  /// Frames to capture, 1..250 (default 25 = 1 s at 25 frames/s).
  int frames = 25;
  /// Displacement map N x N px, 16..1024 (default 256); the texture is 2N x 2N, as `capture`.
  int map_size = 256;
  /// Rig image scale, 0.1..2 (1 = 768 x 576, the thesis's cameras; default 1).
  double rig_scale = 1.0;
  /// Reconstruction threads (default 2; the output does not depend on it).
  int threads = 2;
  /// The encoder of the distributed stream; default LowRateProfile(300000). Must be lossy.
  EncoderOptions encoder = LowRateProfile();
  /// When set, an existing folder that receives frame 0's texture maps as PNG: the truth
  /// (truth_texture.png), the capture's and the decoded one. Default: none.
  std::string dump_dir;
  /// The targets the report checks: total rate per 2 s window <= bitrate * (1 + this).
  double rate_tolerance = 0.05;

  [[nodiscard]] Status Validate() const;
};

/// Runs the chain and reports (keys, beside others):
///   total_kbit_per_s        all coded bytes (tracks + frame headers) over the duration
///   max_2s_kbit_per_s       the most over any 2 s window (the whole run when shorter)
///   surface_rms_mm          decoded mesh vertices to the true surface (RMS, mm)
///   capture_surface_rms_mm  the same for the lossless capture (before coding)
///   texture_psnr_db         decoded texture against the true surface colour at the same map
///                           pixels (RGB, the pixels whose ray hits the scene and whose
///                           decoded displacement is valid)
///   capture_texture_psnr_db the same for the lossless capture
///   texture_hole_fraction   dark pixels (max channel <= 8 where the truth is >= 40) among the
///                           decoded texture's valid pixels, worst frame
/// `progress`, when set, is called with the number of frames captured so far.
[[nodiscard]] Result<Report> EvaluateChain(const ChainOptions& options,
                                           const std::function<void(int)>& progress = {});

}  // namespace facecast::eval
