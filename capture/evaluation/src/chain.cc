#include "facecast/eval/chain.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <utility>
#include <vector>

#include <Eigen/Geometry>

#include "facecast/capture/analysis/mesh_mapping.h"
#include "facecast/capture/reconstruction/capture_session.h"
#include "facecast/capture/reconstruction/rig.h"
#include "facecast/capture/reconstruction/rig_scene.h"
#include "facecast/codec/decoder.h"
#include "facecast/codec/encoder.h"
#include "facecast/codec/mesh.h"
#include "facecast/model/image_io.h"
#include "facecast/model/metrics.h"

namespace facecast::eval {
namespace {

// Frames x map pixels held in memory: 250 frames at 256 x 256 (about 1 MB a frame with its
// 512 x 512 texture).
constexpr int64_t kMaxFramePixels = 250LL * 256 * 256;
// A texture pixel is a hole when it is this dark while the true colour is not.
constexpr int kHoleMaxChannel = 8;
constexpr int kTruthMinChannel = 40;
// `capture`'s default stereo search radius around the coarse pass (px).
constexpr int kCaptureGuidedRadius = 6;

// The simulator's ground truth of one frame, on the frame's own ellipsoid.
struct FrameTruth {
  std::unique_ptr<SurfaceDistance> surface;
  ImageRgb8 texture;             // true surface colour at every texture pixel's ray
  std::vector<uint8_t> covered;  // 1 where the ray hits the scene
};

Result<FrameTruth> Truth(const TriangleMesh& mesh, const Ellipsoid& ellipsoid,
                         const MapGeometry& map, int texture_width, int texture_height) {
  FrameTruth truth;
  truth.surface = std::make_unique<SurfaceDistance>(mesh);
  MapGeometry texels = map;
  texels.width = texture_width;
  texels.height = texture_height;
  std::vector<MeshHit> hits;
  Result<DisplacementMap> mapped =
      MapMesh(mesh, Eigen::Isometry3d::Identity(), ellipsoid, texels, &hits);
  if (!mapped.ok()) return mapped.status().WithContext("ground-truth texture");
  truth.texture = ImageRgb8(texture_width, texture_height);
  truth.covered.assign(hits.size(), 0);
  for (size_t p = 0; p < hits.size(); ++p) {
    const MeshHit& hit = hits[p];
    if (hit.triangle < 0 || mesh.colours.empty()) continue;
    const auto& face = mesh.faces[static_cast<size_t>(hit.triangle)];
    const float w[3] = {1 - hit.b1 - hit.b2, hit.b1, hit.b2};
    for (int c = 0; c < 3; ++c) {
      float v = 0;
      for (int corner = 0; corner < 3; ++corner) v += w[corner] * mesh.colours[face[corner]][c];
      truth.texture.pixels[3 * p + static_cast<size_t>(c)] =
          static_cast<uint8_t>(std::clamp(std::lround(v), 0L, 255L));
    }
    truth.covered[p] = 1;
  }
  return truth;
}

// Figures of one row (the capture, or the decoded stream) accumulated over frames.
struct RowFigures {
  DistanceError surface;
  ImageError texture;
  double worst_hole_fraction = 0;
};

Status Measure(const EllipsoidFrame& frame, const FrameTruth& truth, const MapGeometry& map,
               const DisplacementQuantiser& quantiser, double max_edge_mm, RowFigures* row) {
  TriangulationOptions triangulation;
  triangulation.max_edge_mm = max_edge_mm;
  Result<Mesh> mesh = TriangulateFrame(frame, map, quantiser, triangulation);
  if (!mesh.ok()) return mesh.status();
  for (const auto& p : mesh->positions)
    row->surface.Add(truth.surface->Distance(Eigen::Vector3d(p[0], p[1], p[2])));
  // Texture pixels compared: the ray hits the scene and the displacement sample is valid.
  const ImageRgb8& texture = frame.texture;
  const ImageRgb8& packed = frame.displacement;
  std::vector<uint8_t> compared(static_cast<size_t>(texture.width) * texture.height, 0);
  int64_t valid = 0, holes = 0;
  for (int y = 0; y < texture.height; ++y) {
    const int my = static_cast<int>(static_cast<int64_t>(y) * packed.height / texture.height);
    for (int x = 0; x < texture.width; ++x) {
      const int mx = static_cast<int>(static_cast<int64_t>(x) * packed.width / texture.width);
      const size_t p = static_cast<size_t>(y) * texture.width + x;
      if (!truth.covered[p] || !PackedCode(packed.At(mx, my))) continue;
      compared[p] = 1;
      const uint8_t* t = truth.texture.At(x, y);
      const uint8_t* c = texture.At(x, y);
      if (std::max({t[0], t[1], t[2]}) < kTruthMinChannel) continue;
      ++valid;
      if (std::max({c[0], c[1], c[2]}) <= kHoleMaxChannel) ++holes;
    }
  }
  row->texture.Add(texture, truth.texture, compared);
  if (valid > 0)
    row->worst_hole_fraction =
        std::max(row->worst_hole_fraction, static_cast<double>(holes) / static_cast<double>(valid));
  return Status::Ok();
}

// Drains every coded frame the encoder has ready.
Status DrainEncoder(FrameEncoder* encoder, std::vector<EncodedFrame>* out) {
  for (;;) {
    EncodedFrame coded;
    const Status s = encoder->ReceiveFrame(&coded);
    if (s.code() == StatusCode::kNeedMoreInput || s.code() == StatusCode::kEndOfStream)
      return Status::Ok();
    if (!s.ok()) return s;
    out->push_back(std::move(coded));
  }
}

}  // namespace

Status ChainOptions::Validate() const {
  if (source.empty()) return InvalidArgument("source: empty (head, plane, sphere or a mesh file)");
  if (frames < 1 || frames > 250) return InvalidArgument("frames: must be 1..250");
  if (map_size < 16 || map_size > 1024) return InvalidArgument("map_size: must be 16..1024");
  if (static_cast<int64_t>(frames) * map_size * map_size > kMaxFramePixels)
    return InvalidArgument(
        "frames x map_size^2: at most 250 frames at 256 x 256 (fewer frames "
        "for larger maps)");
  if (!(rig_scale >= 0.1 && rig_scale <= 2)) return InvalidArgument("rig_scale: must be 0.1..2");
  if (threads < 1 || threads > 64) return InvalidArgument("threads: must be 1..64");
  if (encoder.lossless) return InvalidArgument("encoder: the chain measures a lossy stream");
  if (!(rate_tolerance >= 0 && rate_tolerance < 1))
    return InvalidArgument("rate_tolerance: must be in [0, 1)");
  return encoder.Validate().WithContext("encoder");
}

Result<Report> EvaluateChain(const ChainOptions& options,
                             const std::function<void(int)>& progress) {
  FACECAST_RETURN_IF_ERROR(options.Validate());
  CaptureSessionOptions session_options;
  ReconstructionOptions& rec = session_options.reconstruction;
  rec.map.width = rec.map.height = options.map_size;
  rec.texture.width = rec.texture.height = 2 * options.map_size;
  rec.stereo.guided_radius = kCaptureGuidedRadius;
  rec.threads = options.threads;
  RigOptions rig_options;
  rig_options.scale = options.rig_scale;
  Result<std::unique_ptr<RigSimulator>> rig = RigSimulator::Create(rig_options);
  if (!rig.ok()) return rig.status();
  Result<CaptureSession> session = CaptureSession::CreateForRig((*rig)->units(), session_options);
  if (!session.ok()) return session.status();
  ProceduralHeadOptions head_options;
  head_options.map = rec.map;
  Result<RigScene> scene = RigScene::Create(options.source, head_options);
  if (!scene.ok()) return scene.status();

  StreamParams params;
  params.map = rec.map;
  params.range_mm = rec.range_mm;
  params.texture_width = rec.texture.width;
  params.texture_height = rec.texture.height;
  Result<std::unique_ptr<FrameEncoder>> encoder = FrameEncoder::Create(params, options.encoder);
  if (!encoder.ok()) return encoder.status();

  // Capture every frame (as `facecast capture` does: the procedural head's known pose stands
  // in for registration) and encode it as it comes.
  std::vector<EllipsoidFrame> captured;
  std::vector<EncodedFrame> coded;
  for (int k = 0; k < options.frames; ++k) {
    const auto index = static_cast<uint32_t>(k);
    Result<TriangleMesh> mesh = scene->Frame(index);
    if (!mesh.ok()) return mesh.status();
    Result<RigFrame> images = (*rig)->Render(*mesh);
    if (!images.ok()) return images.status();
    const Ellipsoid known = scene->head().FrameEllipsoid(index);
    Result<EllipsoidFrame> frame =
        session->Process(*images, scene->is_procedural_head() ? &known : nullptr);
    if (!frame.ok()) return frame.status().WithContext("capturing frame " + std::to_string(k));
    if (scene->is_procedural_head()) frame->pose = scene->head().HeadPose(index);
    FACECAST_RETURN_IF_ERROR((*encoder)->SendFrame(&*frame));
    FACECAST_RETURN_IF_ERROR(DrainEncoder(encoder->get(), &coded));
    captured.push_back(std::move(*frame));
    if (progress) progress(k + 1);
  }
  FACECAST_RETURN_IF_ERROR((*encoder)->SendFrame(nullptr));
  FACECAST_RETURN_IF_ERROR(DrainEncoder(encoder->get(), &coded));
  if (coded.size() != captured.size())
    return Internal("the encoder gave " + std::to_string(coded.size()) + " frames for " +
                    std::to_string(captured.size()));
  const proto::StreamHeader header = (*encoder)->header();

  // Rates: every coded byte, the frame headers included; the worst 2 s window.
  const double fps = params.frame_rate_num / static_cast<double>(params.frame_rate_den);
  std::vector<double> frame_bits;
  double displacement_bits = 0, texture_bits = 0, mask_bits = 0, header_bits = 0;
  for (const EncodedFrame& f : coded) {
    const double d = 8.0 * static_cast<double>(f.displacement.size());
    const double t = 8.0 * static_cast<double>(f.texture.size());
    const double m = 8.0 * static_cast<double>(f.mask.size());
    const double h = 8.0 * static_cast<double>(f.header.ByteSizeLong());
    displacement_bits += d;
    texture_bits += t;
    mask_bits += m;
    header_bits += h;
    frame_bits.push_back(d + t + m + h);
  }
  const double seconds = static_cast<double>(coded.size()) / fps;
  const double worst_window_bps = MaxWindowBitRate(frame_bits, fps, 2.0);

  // Decode and measure both rows against the truth of each frame.
  Result<std::unique_ptr<FrameDecoder>> decoder = FrameDecoder::Create(header);
  if (!decoder.ok()) return decoder.status();
  const DisplacementQuantiser capture_quantiser(params.range_mm);
  const StreamParams decoded_params = StreamParamsFromHeader(header);
  const DisplacementQuantiser decoded_quantiser(decoded_params.range_mm);
  RowFigures capture_row, decoded_row;
  size_t next = 0;
  auto measure_decoded = [&](bool flushing) -> Status {
    for (;;) {
      EllipsoidFrame decoded;
      const Status s = (*decoder)->ReceiveFrame(&decoded);
      if (s.code() == StatusCode::kNeedMoreInput || s.code() == StatusCode::kEndOfStream)
        return Status::Ok();
      if (!s.ok()) return s;
      if (next >= captured.size()) return Internal("the decoder gave more frames than coded");
      const EllipsoidFrame& source = captured[next++];
      Result<TriangleMesh> mesh = scene->Frame(source.index);
      if (!mesh.ok()) return mesh.status();
      Result<FrameTruth> truth =
          Truth(*mesh, source.ellipsoid, params.map, params.texture_width, params.texture_height);
      if (!truth.ok()) return truth.status();
      if (!options.dump_dir.empty() && next == 1) {
        FACECAST_RETURN_IF_ERROR(WritePng(options.dump_dir + "/truth_texture.png", truth->texture));
        FACECAST_RETURN_IF_ERROR(
            WritePng(options.dump_dir + "/capture_texture.png", source.texture));
        FACECAST_RETURN_IF_ERROR(
            WritePng(options.dump_dir + "/decoded_texture.png", decoded.texture));
      }
      FACECAST_RETURN_IF_ERROR(Measure(source, *truth, params.map, capture_quantiser,
                                       options.encoder.mesh_max_edge_mm, &capture_row));
      FACECAST_RETURN_IF_ERROR(Measure(decoded, *truth, decoded_params.map, decoded_quantiser,
                                       options.encoder.mesh_max_edge_mm, &decoded_row));
      (void)flushing;
    }
  };
  for (const EncodedFrame& f : coded) {
    FACECAST_RETURN_IF_ERROR((*decoder)->SendFrame(f));
    FACECAST_RETURN_IF_ERROR(measure_decoded(false));
  }
  if (next != captured.size())
    return Internal("decoded " + std::to_string(next) + " of " + std::to_string(captured.size()) +
                    " frames");

  const double rate_kbps = static_cast<double>(options.encoder.bitrate_bps) / 1000;
  const double capture_surface = capture_row.surface.rms();
  const double capture_psnr = capture_row.texture.psnr_db();
  Report report("eval chain: " + options.source + ", " + std::to_string(options.frames) +
                " frames, map " + std::to_string(options.map_size) + "^2, capture -> " +
                (rate_kbps > 0 ? std::to_string(static_cast<int>(rate_kbps)) + " kbit/s"
                               : std::string("constant quality")) +
                " -> decoder");
  report.Add("frames", static_cast<double>(captured.size()), "", "frames");
  if (options.encoder.bitrate_bps > 0) {
    report.AddAtMost("total_kbit_per_s",
                     (displacement_bits + texture_bits + mask_bits + header_bits) / seconds / 1000,
                     rate_kbps * (1 + options.rate_tolerance), "kbit/s", "total rate");
    report.AddAtMost("max_2s_kbit_per_s", worst_window_bps / 1000,
                     rate_kbps * (1 + options.rate_tolerance), "kbit/s",
                     "worst 2 s window (whole run when shorter)");
  } else {
    report.Add("total_kbit_per_s",
               (displacement_bits + texture_bits + mask_bits + header_bits) / seconds / 1000,
               "kbit/s", "total rate");
    report.Add("max_2s_kbit_per_s", worst_window_bps / 1000, "kbit/s",
               "worst 2 s window (whole run when shorter)");
  }
  report.Add("displacement_kbit_per_s", displacement_bits / seconds / 1000, "kbit/s",
             "  displacement track");
  report.Add("mask_kbit_per_s", mask_bits / seconds / 1000, "kbit/s", "  mask track");
  report.Add("texture_kbit_per_s", texture_bits / seconds / 1000, "kbit/s", "  texture track");
  report.Add("header_kbit_per_s", header_bits / seconds / 1000, "kbit/s", "  frame headers");
  report.Add("capture_surface_rms_mm", capture_surface, "mm",
             "capture: mesh vertices to the true surface, RMS");
  report.AddAtMost("surface_rms_mm", decoded_row.surface.rms(),
                   std::min(0.5, std::max(1.1 * capture_surface, capture_surface + 0.05)), "mm",
                   "decoded: mesh vertices to the true surface, RMS");
  report.Add("capture_texture_psnr_db", capture_psnr, "dB",
             "capture: texture vs true surface colour");
  report.AddAtLeast("texture_psnr_db", decoded_row.texture.psnr_db(), capture_psnr - 1, "dB",
                    "decoded: texture vs true surface colour");
  report.Add("capture_texture_hole_fraction", capture_row.worst_hole_fraction, "",
             "capture: dark texture pixels inside the valid region, worst frame");
  report.AddAtMost("texture_hole_fraction", decoded_row.worst_hole_fraction, 0.005, "",
                   "decoded: dark texture pixels inside the valid region, worst frame");
  report.Note(
      "truth = the scene mesh the simulated rig rendered (vertex colours under white "
      "light); targets from issue 15 at 300 kbit/s on 25 frames");
  return report;
}

}  // namespace facecast::eval
