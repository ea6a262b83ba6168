// The sequences and measurements of `facecast bench rd` (rd_sequences.h).
#include "rd_sequences.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <limits>
#include <memory>
#include <opencv2/imgproc.hpp>
#include <unordered_map>

#include "args.h"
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

namespace facecast::tools::rd {
namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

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

cv::Scalar SourceColour(size_t index) {
  static const cv::Scalar kColours[] = {
      {200, 90, 20}, {40, 160, 40}, {180, 40, 160}, {20, 150, 200}, {120, 120, 0},
      {0, 90, 180},  {150, 60, 60}, {90, 90, 90},   {0, 160, 120},  {60, 60, 230}};
  return kColours[index % (sizeof(kColours) / sizeof(kColours[0]))];
}

}  // namespace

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

}  // namespace facecast::tools::rd
