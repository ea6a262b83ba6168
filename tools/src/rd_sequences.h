// The sequences and measurements of `facecast bench rd` (cmd_bench_rd.cc): the procedural
// head and the shared real faces as coded sequences, one encoder setting's rate and errors,
// Draco on the same meshes, and the rate-distortion plot.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "facecast/codec/encoder.h"
#include "facecast/codec/options.h"
#include "facecast/model/maps.h"
#include "facecast/model/mesh.h"
#include "facecast/model/metrics.h"
#include "facecast/model/status.h"

namespace facecast::tools::rd {

struct Sequence {
  std::string source = "procedural";
  std::vector<EllipsoidFrame> frames;
  std::vector<DisplacementMap> truth;  // procedural head: the exact maps
  // Real faces: frame k shows `surfaces[k]` (head frame; null where not evaluated) moved into
  // the world by poses[k]; `covered[k]` marks the texture pixels that see the face.
  std::vector<Eigen::Isometry3d> poses;
  std::vector<std::shared_ptr<const SurfaceDistance>> surfaces;
  std::vector<std::vector<uint8_t>> covered;
  bool textured = true;
  StreamParams params;
  double fps = 25;
};

struct RdRow {
  std::string source;
  std::string name;
  double displacement_kbps = 0, texture_kbps = 0, mask_kbps = 0, metadata_kbps = 0;
  double total_kbps = 0;
  double rms_vs_input = 0, max_vs_input = 0, rms_vs_truth = 0, max_vs_truth = 0;
  double psnr = 0, ssim = 0, encode_fps = 0, decode_fps = 0, latency_ms = 0;
  int64_t mask_mismatches = 0;
  double frames_over_bound = 0;
};

// Encodes the sequence once (timed: encode fps, latency) and decodes + triangulates it
// `repeat` times, each pass with a fresh decoder, keeping the fastest (other processes on the
// shared machine only ever slow a pass down); the first pass's frames give the error figures.
Result<RdRow> RunSetting(const Sequence& seq, const std::string& name,
                         const EncoderOptions& options, int repeat);

struct DracoPoint {
  std::string source;
  int bits = 0;
  double kbps = 0, rms = 0;
};

// Draco's geometry rate at a given RMS, interpolated in log-rate between measured points.
double DracoRateAt(const std::vector<DracoPoint>& points, double rms);

// Draco on the meshes triangulated from the first `count` uncompressed maps, geometry only,
// at several quantisation levels; RMS to the nearest input vertex.
Result<std::vector<DracoPoint>> MeasureDraco(const Sequence& seq, int count);

// The face sources in `folder`: textured_face.obj (with textured_face.png) first, then the
// PLY meshes in name order; at most `limit` (-1 = all).
struct FaceSource {
  std::string name, mesh_path, texture_path;
};
std::vector<FaceSource> FaceSources(const std::string& folder, int limit);

// What a face sequence reports beside its rows.
struct FaceInfo {
  std::string source, texture;
  int frames = 0;
  size_t vertices = 0, triangles = 0;
  double mouth_y = 0, jaw_max_deg = 0, input_rms_vs_surface = 0, input_max_vs_surface = 0;
  double valid_fraction = 0, map_seconds = 0;
};

// An animated face: per frame the jaw opens by motion.JawAngle(k), the head moves by
// motion.Pose(k) and the ellipsoid follows (as registration would give), so the maps differ
// by the jaw only; the texture map samples the mesh's texture through its uvs.
Result<Sequence> BuildFaceSequence(const std::string& name, const TriangleMesh& mesh,
                                   const ImageRgb8* texture, const StreamParams& params, int count,
                                   int surface_every, FaceInfo* info);

// Geometry rate against RMS (vs the uncompressed maps), log-log: per source our x264 rate
// points joined (solid dots) and Draco's quantisation levels (open squares, thin line).
void Plot(const std::vector<RdRow>& rows, const std::vector<DracoPoint>& draco,
          const std::vector<std::string>& sources, const std::string& path);

/// The default --faces folder.
std::string FacesFolderDefault();

}  // namespace facecast::tools::rd
