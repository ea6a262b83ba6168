// facecast bench rd: rate-distortion of the lossy modes on the procedural head and on the
// shared real faces (animated with a rigid motion and a moving jaw), side by side with Draco
// compressing the same meshes frame by frame, at matched geometric error.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <memory>
#include <opencv2/imgproc.hpp>
#include <unordered_map>

#include "args.h"
#include "commands.h"
#include "facecast/capture/analysis/mesh_mapping.h"
#include "facecast/capture/procedural_head.h"
#include "facecast/codec/decoder.h"
#include "facecast/codec/encoder.h"
#include "facecast/codec/experiments.h"
#include "facecast/codec/mesh.h"
#include "facecast/codec/sequence.h"
#include "facecast/model/metrics.h"
#include "head_options.h"
#include "pipeline.h"

namespace facecast::tools {
namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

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

// Distances from the points of a decoded map (centre + D ray, eq. 4.9, on the frame's own
// ellipsoid) to frame k's face surface.
void AccumulateSurfaceError(const Sequence& seq, size_t k, const DisplacementMap& map,
                            const Ellipsoid& ellipsoid, DistanceError* error) {
  const MapGeometry& g = seq.params.map;
  const Eigen::Isometry3d to_head = seq.poses[k].inverse();
  for (int j = 0; j < map.height; ++j)
    for (int i = 0; i < map.width; ++i) {
      const size_t n = map.Index(i, j);
      if (!map.mask[n]) continue;
      const Eigen::Vector3d world =
          ellipsoid.centre + map.distance_mm[n] * ellipsoid.Ray(g.Theta(i), g.Phi(j));
      error->Add(seq.surfaces[k]->Distance(to_head * world));
    }
}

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
                         const EncoderOptions& options, int repeat) {
  Result<std::unique_ptr<FrameEncoder>> encoder = FrameEncoder::Create(seq.params, options);
  if (!encoder.ok()) return encoder.status();
  std::vector<EncodedFrame> coded;
  double encode_seconds = 0, latency = 0;
  for (size_t k = 0; k <= seq.frames.size(); ++k) {
    const double start = ThreadCpuSeconds();
    FACECAST_RETURN_IF_ERROR(
        (*encoder)->SendFrame(k < seq.frames.size() ? &seq.frames[k] : nullptr));
    EncodedFrame out;
    while ((*encoder)->ReceiveFrame(&out).ok()) coded.push_back(std::move(out));
    const double elapsed = ThreadCpuSeconds() - start;
    encode_seconds += elapsed;
    if (k < seq.frames.size()) latency += elapsed;
  }
  if (coded.size() != seq.frames.size()) return Internal("encoder lost frames");
  RdRow row;
  row.source = seq.source;
  row.name = name;
  row.encode_fps = seq.frames.size() / encode_seconds;
  row.latency_ms = latency * 1000 / seq.frames.size();
  row.frames_over_bound = (*encoder)->stats().frames_over_bound;
  const double seconds = seq.frames.size() / seq.fps;
  int64_t d = 0, t = 0, m = 0, h = 0;
  for (const EncodedFrame& f : coded) {
    d += static_cast<int64_t>(f.displacement.size());
    t += static_cast<int64_t>(f.texture.size());
    m += static_cast<int64_t>(f.mask.size());
    h += static_cast<int64_t>(f.header.ByteSizeLong());
  }
  row.displacement_kbps = d * 8 / seconds / 1000;
  row.texture_kbps = t * 8 / seconds / 1000;
  row.mask_kbps = m * 8 / seconds / 1000;
  row.metadata_kbps = h * 8 / seconds / 1000;
  row.total_kbps = row.displacement_kbps + row.texture_kbps + row.mask_kbps + row.metadata_kbps;

  const DisplacementQuantiser quantiser(seq.params.range_mm);
  std::vector<EllipsoidFrame> decoded;
  for (int pass = 0; pass < repeat; ++pass) {
    Result<std::unique_ptr<FrameDecoder>> decoder = FrameDecoder::Create((*encoder)->header());
    if (!decoder.ok()) return decoder.status();
    Mesh mesh;
    EllipsoidFrame frame;
    double decode_seconds = 0;
    for (const EncodedFrame& f : coded) {
      const double start = ThreadCpuSeconds();
      FACECAST_RETURN_IF_ERROR((*decoder)->SendFrame(f));
      FACECAST_RETURN_IF_ERROR((*decoder)->ReceiveFrame(&frame));
      FACECAST_RETURN_IF_ERROR(
          TriangulateFrame(frame, seq.params.map, quantiser, TriangulationOptions{}, &mesh));
      decode_seconds += ThreadCpuSeconds() - start;
      if (pass == 0) decoded.push_back(frame);  // for the error figures, outside the timed region
    }
    row.decode_fps = std::max(row.decode_fps, coded.size() / decode_seconds);
  }
  MapError vs_input, vs_truth;
  DistanceError vs_surface;
  ImageError texture_error;
  double ssim = 0;
  int64_t ssim_frames = 0;
  for (size_t k = 0; k < decoded.size(); ++k) {
    const DisplacementMap map = quantiser.Unpack(decoded[k].displacement);
    vs_input.Accumulate(map, quantiser.Unpack(seq.frames[k].displacement));
    if (!seq.truth.empty()) vs_truth.Accumulate(map, seq.truth[k]);
    if (k < seq.surfaces.size() && seq.surfaces[k])
      AccumulateSurfaceError(seq, k, map, decoded[k].ellipsoid, &vs_surface);
    if (!seq.textured) continue;
    // Faces: only the pixels that see the face.
    const std::vector<uint8_t>* covered = k < seq.covered.size() ? &seq.covered[k] : nullptr;
    texture_error.Add(decoded[k].texture, seq.frames[k].texture,
                      covered ? *covered : std::vector<uint8_t>{});
    if (k % 10 == 0) {
      ssim += Ssim(decoded[k].texture, seq.frames[k].texture,
                   covered ? *covered : std::vector<uint8_t>{});
      ++ssim_frames;
    }
  }
  vs_input.Finish();
  vs_truth.Finish();
  row.rms_vs_input = vs_input.rms_mm;
  row.max_vs_input = vs_input.max_mm;
  if (!seq.truth.empty()) {
    row.rms_vs_truth = vs_truth.rms_mm;
    row.max_vs_truth = vs_truth.max_mm;
  } else {
    row.rms_vs_truth = vs_surface.rms();
    row.max_vs_truth = vs_surface.count ? vs_surface.max_mm : kNan;
  }
  row.mask_mismatches = vs_input.mask_mismatches;
  if (seq.textured && texture_error.samples() > 0) {
    row.psnr = texture_error.psnr_db();
    row.ssim = ssim / std::max<int64_t>(ssim_frames, 1);
  } else {
    row.psnr = row.ssim = kNan;
  }
  return row;
}

// RMS distance from each Draco vertex to the nearest input vertex, through a uniform grid.
double NearestRms(const Mesh& original, const Mesh& decoded) {
  const double cell = 2.0;
  auto key = [&](const std::array<float, 3>& p, int dx, int dy, int dz) {
    const int64_t x = static_cast<int64_t>(std::floor(p[0] / cell)) + dx;
    const int64_t y = static_cast<int64_t>(std::floor(p[1] / cell)) + dy;
    const int64_t z = static_cast<int64_t>(std::floor(p[2] / cell)) + dz;
    return (x * 73856093) ^ (y * 19349663) ^ (z * 83492791);
  };
  std::unordered_multimap<int64_t, uint32_t> grid;
  grid.reserve(original.positions.size());
  for (uint32_t k = 0; k < original.positions.size(); ++k)
    grid.emplace(key(original.positions[k], 0, 0, 0), k);
  double sum = 0;
  for (const auto& p : decoded.positions) {
    double best = 1e30;
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) {
          auto range = grid.equal_range(key(p, dx, dy, dz));
          for (auto it = range.first; it != range.second; ++it) {
            const auto& q = original.positions[it->second];
            const double e =
                std::pow(p[0] - q[0], 2) + std::pow(p[1] - q[1], 2) + std::pow(p[2] - q[2], 2);
            best = std::min(best, e);
          }
        }
    sum += std::min(best, cell * cell * 4);
  }
  return std::sqrt(sum / std::max<size_t>(decoded.positions.size(), 1));
}

struct DracoPoint {
  std::string source;
  int bits = 0;
  double kbps = 0, rms = 0;
};

// Draco's geometry rate at a given RMS, interpolated in log-rate between measured points.
double DracoRateAt(const std::vector<DracoPoint>& points, double rms) {
  for (size_t k = 0; k + 1 < points.size(); ++k) {
    const DracoPoint &a = points[k], &b = points[k + 1];  // increasing bits: rms falls
    if (rms <= a.rms && rms >= b.rms) {
      const double t = (std::log(a.rms) - std::log(rms)) / (std::log(a.rms) - std::log(b.rms));
      return std::exp(std::log(a.kbps) + t * (std::log(b.kbps) - std::log(a.kbps)));
    }
  }
  return NAN;
}

// Draco on the meshes triangulated from the first `count` uncompressed maps, geometry only,
// at several quantisation levels; RMS to the nearest input vertex.
Result<std::vector<DracoPoint>> MeasureDraco(const Sequence& seq, int count) {
  const DisplacementQuantiser quantiser(seq.params.range_mm);
  std::vector<Mesh> meshes;
  for (int k = 0; k < count && k < static_cast<int>(seq.frames.size()); ++k) {
    Result<Mesh> mesh =
        TriangulateFrame(seq.frames[k], seq.params.map, quantiser, TriangulationOptions{});
    if (!mesh.ok()) return mesh.status();
    mesh->uvs.clear();
    mesh->texture = TextureMap();
    meshes.push_back(std::move(*mesh));
  }
  if (meshes.empty()) return InvalidArgument("no frames for Draco");
  std::vector<DracoPoint> draco;
  for (int bits : {5, 6, 7, 8, 9, 10, 11, 12, 14, 16}) {
    DracoOptions options;
    options.position_bits = bits;
    double bytes = 0, rms = 0;
    for (const Mesh& mesh : meshes) {
      Result<std::vector<uint8_t>> buffer = EncodeDraco(mesh, options);
      if (!buffer.ok()) return buffer.status();
      Result<Mesh> back = DecodeDraco(buffer->data(), buffer->size());
      if (!back.ok()) return back.status();
      bytes += static_cast<double>(buffer->size());
      rms += std::pow(NearestRms(mesh, *back), 2);
    }
    draco.push_back({seq.source, bits, bytes / meshes.size() * 8 * seq.fps / 1000,
                     std::sqrt(rms / meshes.size())});
  }
  return draco;
}

// The face sources in `folder`: textured_face.obj (with textured_face.png) first, then the
// PLY meshes in name order; at most `limit` (-1 = all).
struct FaceSource {
  std::string name, mesh_path, texture_path;
};
std::vector<FaceSource> FaceSources(const std::string& folder, int limit) {
  std::vector<FaceSource> sources;
  std::error_code ec;
  if (!std::filesystem::is_directory(folder, ec)) return sources;
  const std::filesystem::path dir(folder);
  if (std::filesystem::exists(dir / "textured_face.obj", ec) &&
      std::filesystem::exists(dir / "textured_face.png", ec))
    sources.push_back({"textured_face", (dir / "textured_face.obj").string(),
                       (dir / "textured_face.png").string()});
  std::vector<std::string> plys;
  for (const auto& entry : std::filesystem::directory_iterator(dir, ec))
    if (entry.path().extension() == ".ply") plys.push_back(entry.path().string());
  std::sort(plys.begin(), plys.end());
  for (const std::string& path : plys)
    sources.push_back({std::filesystem::path(path).stem().string(), path, ""});
  if (limit >= 0 && static_cast<int>(sources.size()) > limit)
    sources.resize(static_cast<size_t>(limit));
  return sources;
}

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
                                   int surface_every, FaceInfo* info) {
  Result<FaceJaw> jaw = FitFaceJaw(mesh);
  if (!jaw.ok()) return jaw.status();
  FaceMotion motion;
  motion.fps = static_cast<double>(params.frame_rate_num) / params.frame_rate_den;
  FACECAST_RETURN_IF_ERROR(motion.Validate());
  const Ellipsoid rest = FaceEllipsoid(mesh, params.map.alpha);
  const DisplacementQuantiser quantiser(params.range_mm);
  Sequence seq;
  seq.source = name;
  seq.params = params;
  seq.fps = motion.fps;
  seq.textured = texture != nullptr && mesh.textured();
  const double start = ThreadCpuSeconds();
  double valid = 0;
  for (int k = 0; k < count; ++k) {
    const TriangleMesh moved = OpenJaw(mesh, *jaw, motion.JawAngle(k));
    const Eigen::Isometry3d pose = motion.Pose(k, rest.centre);
    const Ellipsoid ellipsoid = rest.Transformed(pose);
    Result<DisplacementMap> map = MapMesh(moved, pose, ellipsoid, params.map);
    if (!map.ok()) return map.status();
    valid += static_cast<double>(map->ValidCount()) / map->mask.size();
    EllipsoidFrame frame;
    frame.displacement = quantiser.Pack(*map);
    frame.ellipsoid = ellipsoid;
    frame.pose = Pose::FromIsometry(pose);
    frame.index = static_cast<uint32_t>(k);
    frame.timestamp_us = static_cast<int64_t>(std::llround(k * 1e6 / seq.fps));
    if (seq.textured) {
      std::vector<uint8_t> covered;
      Result<TextureMap> t = MapMeshTexture(moved, *texture, pose, ellipsoid, params.map,
                                            params.texture_width, params.texture_height, &covered);
      if (!t.ok()) return t.status();
      frame.texture = std::move(*t);
      seq.covered.push_back(std::move(covered));
    } else {
      frame.texture = TextureMap(params.texture_width, params.texture_height);
      std::fill(frame.texture.pixels.begin(), frame.texture.pixels.end(), uint8_t{128});
    }
    seq.frames.push_back(std::move(frame));
    seq.poses.push_back(pose);
    seq.surfaces.push_back(k % surface_every == 0 ? std::make_shared<const SurfaceDistance>(moved)
                                                  : nullptr);
  }
  info->source = name;
  info->frames = count;
  info->vertices = mesh.vertices.size();
  info->triangles = mesh.faces.size();
  info->mouth_y = jaw->mouth_y_mm;
  info->jaw_max_deg = motion.jaw_max_deg;
  info->valid_fraction = valid / count;
  info->map_seconds = ThreadCpuSeconds() - start;
  // The uncompressed maps against the surface: what the 24-bit packing alone leaves.
  DistanceError input;
  for (size_t k = 0; k < seq.frames.size(); ++k)
    if (seq.surfaces[k])
      AccumulateSurfaceError(seq, k, quantiser.Unpack(seq.frames[k].displacement),
                             seq.frames[k].ellipsoid, &input);
  info->input_rms_vs_surface = input.rms();
  info->input_max_vs_surface = input.max_mm;
  return seq;
}

cv::Scalar SourceColour(size_t index) {
  static const cv::Scalar kColours[] = {
      {200, 90, 20}, {40, 160, 40}, {180, 40, 160}, {20, 150, 200}, {120, 120, 0},
      {0, 90, 180},  {150, 60, 60}, {90, 90, 90},   {0, 160, 120},  {60, 60, 230}};
  return kColours[index % (sizeof(kColours) / sizeof(kColours[0]))];
}

// Geometry rate against RMS (vs the uncompressed maps), log-log: per source our x264 rate
// points joined (solid dots) and Draco's quantisation levels (open squares, thin line).
void Plot(const std::vector<RdRow>& rows, const std::vector<DracoPoint>& draco,
          const std::vector<std::string>& sources, const std::string& path) {
  const int w = 1000, h = 650, left = 90, bottom = 70, top = 40, right = 230;
  cv::Mat image(h, w, CV_8UC3, cv::Scalar(255, 255, 255));
  const double x0 = std::log10(10), x1 = std::log10(100000), y0 = std::log10(0.001),
               y1 = std::log10(5);
  auto px = [&](double kbps, double rms) {
    const double x = (std::log10(std::clamp(kbps, 10.0, 100000.0)) - x0) / (x1 - x0);
    const double y = (std::log10(std::clamp(rms, 0.001, 5.0)) - y0) / (y1 - y0);
    return cv::Point(left + static_cast<int>(x * (w - left - right)),
                     h - bottom - static_cast<int>(y * (h - top - bottom)));
  };
  cv::rectangle(image, cv::Point(left, top), cv::Point(w - right, h - bottom), cv::Scalar(0, 0, 0));
  for (double k : {10.0, 100.0, 1000.0, 10000.0, 100000.0}) {
    cv::line(image, px(k, 0.001), px(k, 5), cv::Scalar(220, 220, 220));
    cv::putText(image, std::to_string(static_cast<int>(k)), px(k, 0.001) + cv::Point(-20, 20),
                cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(0, 0, 0));
  }
  for (double r : {0.001, 0.01, 0.1, 1.0}) {
    cv::line(image, px(10, r), px(100000, r), cv::Scalar(220, 220, 220));
    char label[16];
    std::snprintf(label, sizeof(label), "%g", r);
    cv::putText(image, label, px(10, r) + cv::Point(-55, 5), cv::FONT_HERSHEY_SIMPLEX, 0.45,
                cv::Scalar(0, 0, 0));
  }
  cv::putText(image, "geometry kbit/s at 25 fps (displacement + mask; Draco: positions)",
              cv::Point(left + 40, h - 25), cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(0, 0, 0));
  cv::putText(image, "RMS mm vs uncompressed", cv::Point(10, top - 12), cv::FONT_HERSHEY_SIMPLEX,
              0.5, cv::Scalar(0, 0, 0));
  for (size_t s = 0; s < sources.size(); ++s) {
    const cv::Scalar colour = SourceColour(s);
    std::vector<DracoPoint> d;
    for (const DracoPoint& p : draco)
      if (p.source == sources[s]) d.push_back(p);
    for (size_t k = 0; k + 1 < d.size(); ++k)
      cv::line(image, px(d[k].kbps, d[k].rms), px(d[k + 1].kbps, d[k + 1].rms), colour, 1);
    for (const DracoPoint& p : d)
      cv::rectangle(image, px(p.kbps, p.rms) - cv::Point(4, 4), px(p.kbps, p.rms) + cv::Point(4, 4),
                    colour, 1);
    std::vector<cv::Point> curve;
    for (const RdRow& r : rows) {
      if (r.source != sources[s]) continue;
      const cv::Point p = px(r.displacement_kbps + r.mask_kbps, r.rms_vs_input);
      cv::circle(image, p, 5, colour, -1);
      if (r.name.rfind("x264 ", 0) == 0 && r.name.find("max-error") == std::string::npos)
        curve.push_back(p);
    }
    std::sort(curve.begin(), curve.end(),
              [](const cv::Point& a, const cv::Point& b) { return a.x < b.x; });
    for (size_t k = 0; k + 1 < curve.size(); ++k)
      cv::line(image, curve[k], curve[k + 1], colour, 2);
    const cv::Point legend(w - right + 15, top + 20 + static_cast<int>(s) * 24);
    cv::circle(image, legend, 5, colour, -1);
    cv::putText(image, sources[s], legend + cv::Point(12, 5), cv::FONT_HERSHEY_SIMPLEX, 0.5, colour,
                1);
  }
  const int y = top + 40 + static_cast<int>(sources.size()) * 24;
  cv::circle(image, cv::Point(w - right + 15, y), 5, cv::Scalar(0, 0, 0), -1);
  cv::putText(image, "facecast lossy", cv::Point(w - right + 27, y + 5), cv::FONT_HERSHEY_SIMPLEX,
              0.45, cv::Scalar(0, 0, 0));
  cv::rectangle(image, cv::Point(w - right + 11, y + 20), cv::Point(w - right + 19, y + 28),
                cv::Scalar(0, 0, 0), 1);
  cv::putText(image, "Draco per frame, qp 5..16", cv::Point(w - right + 27, y + 29),
              cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(0, 0, 0));
  ImageRgb8 rgb(w, h);
  for (int yy = 0; yy < h; ++yy)
    for (int x = 0; x < w; ++x) {
      const cv::Vec3b bgr = image.at<cv::Vec3b>(yy, x);
      uint8_t* p = rgb.At(x, yy);
      p[0] = bgr[2];
      p[1] = bgr[1];
      p[2] = bgr[0];
    }
  (void)WritePng(path, rgb);
}

std::string FacesFolderDefault() { return "../shared/data/faces"; }

}  // namespace

int RunBenchRd(int argc, char** argv) {
  std::vector<FlagSpec> flags = {
      {"out", "FILE.json", "write the table as JSON", ""},
      {"plot", "FILE.png", "write the rate-distortion plot", ""},
      {"frames", "N", "frames per setting (procedural head)", "100"},
      {"gop", "N", "keyframe interval of the lossy settings", "100"},
      {"preset", "NAME", "x264/x265 preset of the lossy settings", "veryfast"},
      {"faces", "DIR", "folder of the shared face meshes (textured_face.obj, *.ply)",
       FacesFolderDefault()},
      {"max-faces", "N", "how many face sources to use, textured_face first (-1 = all, 0 = none)",
       "3"},
      {"face-frames", "N", "frames per setting on each face", "25"},
      {"repeat", "N", "decode+triangulate passes per setting, fastest kept", "3"}};
  AppendHeadFlags(&flags);
  Args args(
      "bench", "rd --out FILE.json [--plot FILE.png] [options]",
      "Rate-distortion benchmark of the lossy modes on the procedural head and on the shared\n"
      "faces (animated with a rigid motion and a moving jaw): per setting kbit/s per track\n"
      "and in total, geometric RMS and max error in mm against the uncompressed maps and\n"
      "against the exact geometry (procedural: the exact maps; faces: distance from each\n"
      "decoded vertex to the animated mesh), texture PSNR and SSIM, encode and\n"
      "decode+triangulate fps (one thread; decoding is timed --repeat times, fastest\n"
      "pass kept); the naive 24-bit packing through lossy H.264;\n"
      "and Draco on the same meshes frame by frame, compared at matched RMS error.",
      flags);
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  Result<int> count = args.GetInt("frames", 2, 10000);
  if (!count.ok()) return Fail("bench", count.status());
  Result<int> gop = args.GetInt("gop", 1, 10000);
  if (!gop.ok()) return Fail("bench", gop.status());
  Result<int> max_faces = args.GetInt("max-faces", -1, 1000);
  if (!max_faces.ok()) return Fail("bench", max_faces.status());
  Result<int> face_frames = args.GetInt("face-frames", 2, 10000);
  if (!face_frames.ok()) return Fail("bench", face_frames.status());
  Result<int> repeat = args.GetInt("repeat", 1, 100);
  if (!repeat.ok()) return Fail("bench", repeat.status());
  Result<ProceduralHeadOptions> head_options = HeadOptionsFromArgs(args);
  if (!head_options.ok()) return Fail("bench", head_options.status());
  Sequence seq;
  ProceduralHead head(*head_options);
  for (int k = 0; k < *count; ++k) {
    DisplacementMap truth;
    seq.frames.push_back(head.Frame(static_cast<uint32_t>(k), &truth));
    seq.truth.push_back(std::move(truth));
  }
  seq.params.map = head_options->map;
  seq.params.range_mm = head_options->range_mm;
  seq.params.texture_width = head_options->texture_width;
  seq.params.texture_height = head_options->texture_height;
  seq.params.frame_rate_num = static_cast<int>(head_options->frame_rate);
  seq.fps = head_options->frame_rate;

  std::vector<std::pair<std::string, EncoderOptions>> settings, face_settings;
  auto lossy = [&](int64_t rate, VideoCodec codec, double bound) {
    EncoderOptions o;
    o.lossless = false;
    o.displacement_codec = o.texture_codec = codec;
    if (codec == VideoCodec::kHevc) o.displacement_bits = 12;
    o.bitrate_bps = rate;
    o.max_error_mm = bound;
    o.gop_size = *gop;
    o.preset = args.Get("preset");
    return o;
  };
  for (int64_t rate : {100000, 200000, 300000, 500000, 1000000}) {
    settings.emplace_back("x264 " + std::to_string(rate / 1000) + "k",
                          lossy(rate, VideoCodec::kH264, 0));
    face_settings.push_back(settings.back());
  }
  // The split: automatic (above) against fixed shares under the same closed loop.
  std::vector<std::pair<std::string, EncoderOptions>> share_settings;
  for (double share : {0.25, 0.5}) {
    EncoderOptions o = lossy(300000, VideoCodec::kH264, 0);
    o.displacement_share = share;
    share_settings.emplace_back("x264 300k share " + std::to_string(share).substr(0, 4), o);
    settings.push_back(share_settings.back());
  }
  settings.emplace_back("x265 300k", lossy(300000, VideoCodec::kHevc, 0));
  settings.emplace_back("x264 300k max-error 0.1", lossy(300000, VideoCodec::kH264, 0.1));
  settings.emplace_back("x264 300k max-error 0.05", lossy(300000, VideoCodec::kH264, 0.05));
  std::vector<RdRow> rows;
  for (const auto& [name, options] : settings) {
    std::fprintf(stderr, "bench rd: procedural, %s ...\n", name.c_str());
    Result<RdRow> row = RunSetting(seq, name, options, *repeat);
    if (!row.ok()) return Fail("bench", row.status().WithContext(name));
    rows.push_back(*row);
  }

  // The naive path: 24-bit packing straight through lossy H.264 RGB.
  std::vector<std::string> naive_json;
  std::printf(
      "naive 24-bit RGB packing through lossy H.264 (libx264rgb, 4:4:4), procedural head:\n");
  std::vector<ImageRgb8> packed;
  for (const EllipsoidFrame& f : seq.frames) packed.push_back(f.displacement);
  const DisplacementQuantiser quantiser(seq.params.range_mm);
  for (double crf : {0.0, 10.0, 20.0}) {
    int64_t bytes = 0;
    Result<std::vector<ImageRgb8>> decoded =
        CodeNaivePacked(packed, static_cast<int>(seq.fps), crf, &bytes);
    if (!decoded.ok()) return Fail("bench", decoded.status());
    MapError error;
    for (size_t k = 0; k < decoded->size(); ++k)
      error.Accumulate(quantiser.Unpack((*decoded)[k]), quantiser.Unpack(packed[k]));
    error.Finish();
    const double kbps = bytes * 8 * seq.fps / packed.size() / 1000;
    std::printf("  crf %4.0f: %8.0f kbit/s, RMS %9.3f mm, max %9.3f mm, %lld holes appear/vanish\n",
                crf, kbps, error.rms_mm, error.max_mm,
                static_cast<long long>(error.mask_mismatches));
    naive_json.push_back(JsonObject()
                             .Add("crf", crf)
                             .Add("kbit_per_s", kbps)
                             .Add("rms_mm", error.rms_mm)
                             .Add("max_mm", error.max_mm)
                             .Add("mask_mismatches", error.mask_mismatches)
                             .str());
  }

  // Draco on the uncompressed meshes, geometry only, per source.
  std::vector<DracoPoint> draco;
  std::vector<std::string> sources = {seq.source};
  {
    Result<std::vector<DracoPoint>> d = MeasureDraco(seq, std::min(*count, 10));
    if (!d.ok()) return Fail("bench", d.status());
    draco.insert(draco.end(), d->begin(), d->end());
  }

  // The shared faces, animated; the texture of textured_face also dresses the PLYs when they
  // share its template topology (identical triangle lists).
  std::vector<FaceInfo> faces;
  std::string faces_note;
  const std::string folder = args.Get("faces");
  const std::vector<FaceSource> face_sources =
      *max_faces == 0 ? std::vector<FaceSource>{} : FaceSources(folder, *max_faces);
  if (face_sources.empty() && *max_faces != 0) {
    faces_note = "no face meshes in " + folder + ": skipped the shared faces";
    std::fprintf(stderr, "bench rd: %s\n", faces_note.c_str());
  }
  std::shared_ptr<const TriangleMesh> template_mesh;
  ImageRgb8 template_texture;
  for (const FaceSource& source : face_sources) {
    Result<TriangleMesh> mesh =
        source.texture_path.empty() ? LoadPly(source.mesh_path) : LoadObj(source.mesh_path);
    if (!mesh.ok()) return Fail("bench", mesh.status());
    std::string texture_note = "none (texture metrics null)";
    const ImageRgb8* texture = nullptr;
    if (!source.texture_path.empty()) {
      Result<ImageRgb8> image = ReadPng(source.texture_path);
      if (!image.ok()) return Fail("bench", image.status());
      template_texture = std::move(*image);
      template_mesh = std::make_shared<const TriangleMesh>(*mesh);
      texture = &template_texture;
      texture_note = "own (OBJ vt + PNG)";
    } else if (template_mesh && !mesh->textured() && mesh->faces == template_mesh->faces &&
               mesh->vertices.size() == template_mesh->vertices.size()) {
      mesh->uvs = template_mesh->uvs;
      mesh->uv_faces = template_mesh->uv_faces;
      texture = &template_texture;
      texture_note = "textured_face's vt + PNG (same template topology)";
    }
    std::fprintf(stderr, "bench rd: %s: mapping %d frames ...\n", source.name.c_str(),
                 *face_frames);
    FaceInfo info;
    Result<Sequence> face =
        BuildFaceSequence(source.name, *mesh, texture, seq.params, *face_frames, 5, &info);
    if (!face.ok()) return Fail("bench", face.status().WithContext(source.name));
    info.texture = texture_note;
    faces.push_back(info);
    sources.push_back(source.name);
    std::vector<std::pair<std::string, EncoderOptions>> these = face_settings;
    if (faces.size() == 1) these.insert(these.end(), share_settings.begin(), share_settings.end());
    for (const auto& [name, options] : these) {
      std::fprintf(stderr, "bench rd: %s, %s ...\n", source.name.c_str(), name.c_str());
      Result<RdRow> row = RunSetting(*face, name, options, *repeat);
      if (!row.ok()) return Fail("bench", row.status().WithContext(source.name + ", " + name));
      rows.push_back(*row);
    }
    Result<std::vector<DracoPoint>> d = MeasureDraco(*face, std::min(*face_frames, 5));
    if (!d.ok()) return Fail("bench", d.status().WithContext(source.name));
    draco.insert(draco.end(), d->begin(), d->end());
  }

  std::printf("\n%-14s %-24s %6s %7s %5s %5s %6s %7s %7s %7s %7s %6s %6s %6s %6s %6s %8s\n",
              "source", "setting", "disp", "texture", "mask", "hdrs", "total", "RMS in", "max in",
              "RMS gt", "max gt", "PSNR", "SSIM", "enc/s", "dec/s", "lat ms", "Draco/us");
  std::vector<std::string> row_json;
  for (const RdRow& r : rows) {
    std::vector<DracoPoint> d;
    for (const DracoPoint& p : draco)
      if (p.source == r.source) d.push_back(p);
    const double geometry = r.displacement_kbps + r.mask_kbps;
    const double draco_rate = DracoRateAt(d, r.rms_vs_input);
    std::printf(
        "%-14s %-24s %6.0f %7.0f %5.1f %5.1f %6.0f %7.3f %7.2f %7.3f %7.2f %6.2f %6.3f %6.0f %6.0f "
        "%6.2f %8.1f\n",
        r.source.c_str(), r.name.c_str(), r.displacement_kbps, r.texture_kbps, r.mask_kbps,
        r.metadata_kbps, r.total_kbps, r.rms_vs_input, r.max_vs_input, r.rms_vs_truth,
        r.max_vs_truth, r.psnr, r.ssim, r.encode_fps, r.decode_fps, r.latency_ms,
        draco_rate / geometry);
    row_json.push_back(JsonObject()
                           .Add("source", r.source)
                           .Add("setting", r.name)
                           .Add("displacement_kbit_per_s", r.displacement_kbps)
                           .Add("texture_kbit_per_s", r.texture_kbps)
                           .Add("mask_kbit_per_s", r.mask_kbps)
                           .Add("metadata_kbit_per_s", r.metadata_kbps)
                           .Add("total_kbit_per_s", r.total_kbps)
                           .Add("rms_vs_input_mm", r.rms_vs_input)
                           .Add("max_vs_input_mm", r.max_vs_input)
                           .Add("rms_vs_truth_mm", r.rms_vs_truth)
                           .Add("max_vs_truth_mm", r.max_vs_truth)
                           .Add("mask_mismatches", r.mask_mismatches)
                           .Add("texture_psnr_db", r.psnr)
                           .Add("texture_ssim", r.ssim)
                           .Add("encode_fps", r.encode_fps)
                           .Add("decode_triangulate_fps", r.decode_fps)
                           .Add("encoder_latency_ms", r.latency_ms)
                           .Add("frames_over_error_bound", r.frames_over_bound)
                           .Add("draco_kbit_per_s_at_equal_rms", draco_rate)
                           .Add("draco_to_facecast_geometry_rate", draco_rate / geometry)
                           .str());
  }
  std::printf(
      "\nRMS/max in: against the uncompressed maps. RMS/max gt: procedural, against the exact "
      "maps;\n"
      "faces, distance from each decoded vertex to the animated mesh (every 5th frame).\n"
      "Faces: texture PSNR/SSIM over the texture pixels that see the face.\n");
  std::vector<std::string> face_json;
  if (!faces.empty())
    std::printf(
        "\nface sequences (rigid motion + jaw; uncompressed maps vs mesh = 24-bit packing "
        "only):\n");
  for (const FaceInfo& f : faces) {
    std::printf(
        "  %-14s %d frames, %zu vertices, %zu triangles, %.0f%% of the map valid, mouth line y "
        "%.1f mm,"
        " input vs mesh RMS %.5f max %.5f mm, mapping %.2f s; texture: %s\n",
        f.source.c_str(), f.frames, f.vertices, f.triangles, 100 * f.valid_fraction, f.mouth_y,
        f.input_rms_vs_surface, f.input_max_vs_surface, f.map_seconds, f.texture.c_str());
    face_json.push_back(JsonObject()
                            .Add("source", f.source)
                            .Add("frames", f.frames)
                            .Add("vertices", static_cast<int64_t>(f.vertices))
                            .Add("triangles", static_cast<int64_t>(f.triangles))
                            .Add("valid_fraction", f.valid_fraction)
                            .Add("mouth_line_y_mm", f.mouth_y)
                            .Add("jaw_max_deg", f.jaw_max_deg)
                            .Add("input_rms_vs_mesh_mm", f.input_rms_vs_surface)
                            .Add("input_max_vs_mesh_mm", f.input_max_vs_surface)
                            .Add("texture", f.texture)
                            .str());
  }
  std::printf("\nDraco, same meshes, geometry only (RMS to the nearest input vertex):\n");
  std::vector<std::string> draco_json;
  for (const DracoPoint& p : draco) {
    std::printf("  %-14s qp %2d: %9.0f kbit/s, RMS %.4f mm\n", p.source.c_str(), p.bits, p.kbps,
                p.rms);
    draco_json.push_back(JsonObject()
                             .Add("source", p.source)
                             .Add("position_bits", p.bits)
                             .Add("kbit_per_s", p.kbps)
                             .Add("rms_mm", p.rms)
                             .str());
  }
  if (!faces_note.empty()) std::printf("\nnote: %s\n", faces_note.c_str());
  std::printf(
      "targets: total <= 300 kbit/s with RMS <= 0.3 mm and PSNR >= 38 dB; geometry <= 1/20 of "
      "Draco's rate at equal RMS (Draco/us >= 20); encode >= 100 fps, decode+triangulate >= 200 "
      "fps\n");
  if (args.Has("out")) {
    std::ofstream out(args.Get("out"));
    JsonObject json;
    json.Add("benchmark", "rd")
        .Add("frames", *count)
        .Add("face_frames", *face_frames)
        .Add("map_size", seq.params.map.width)
        .Add("texture_size", seq.params.texture_width)
        .Add("fps", seq.fps)
        .Add("gop", *gop)
        .Add("preset", args.Get("preset"))
        .Add("decode_repeat", *repeat)
        .AddRaw("settings", JsonArray(row_json))
        .AddRaw("faces", JsonArray(face_json))
        .AddRaw("naive_packing", JsonArray(naive_json))
        .AddRaw("draco", JsonArray(draco_json));
    if (!faces_note.empty()) json.Add("note", faces_note);
    out << json.str() << "\n";
    if (!out) return Fail("bench", IoError("cannot write " + args.Get("out")));
  }
  if (args.Has("plot")) Plot(rows, draco, sources, args.Get("plot"));
  return 0;
}

}  // namespace facecast::tools
