// The archive-to-archive analysis commands (thesis ch. 5): `facecast register|filter|align
// IN.mkv -o OUT.mkv`.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Dense>

#include "args.h"
#include "commands.h"
#include "encoder_flags.h"
#include "facecast/capture/analysis/alignment.h"
#include "facecast/capture/analysis/filtering.h"
#include "facecast/capture/analysis/flow.h"
#include "facecast/capture/analysis/registration.h"
#include "facecast/codec/archive.h"
#include "facecast/codec/options.h"
#include "pipeline.h"

namespace facecast::tools {
namespace {

constexpr int kMaxArchiveFrames = 3000;  // frames held in memory by one command

struct DecodedSequence {
  proto::StreamHeader header;
  StreamParams params;
  std::vector<EllipsoidFrame> frames;
  std::vector<DisplacementMap> maps;  // unpacked displacement, mm
};

Result<DecodedSequence> ReadSequence(const std::string& path) {
  DecodedSequence seq;
  int count = 0;
  Status status = DecodeArchive(
      path,
      [&](const proto::StreamHeader& header, EllipsoidFrame&& frame) -> Status {
        if (seq.frames.empty()) {
          seq.header = header;
          seq.params = StreamParamsFromHeader(header);
        }
        if (seq.frames.size() >= static_cast<size_t>(kMaxArchiveFrames))
          return ResourceExhausted("archive has more than " + std::to_string(kMaxArchiveFrames) +
                                   " frames; split it first");
        seq.maps.push_back(DisplacementQuantiser(seq.params.range_mm).Unpack(frame.displacement));
        seq.frames.push_back(std::move(frame));
        return Status::Ok();
      },
      &count, nullptr);
  if (!status.ok()) return status;
  if (seq.frames.size() < 2)
    return InvalidData("archive holds " + std::to_string(seq.frames.size()) +
                       " frame(s); the analysis needs a sequence of 2+");
  return seq;
}

Status WriteSequence(const DecodedSequence& seq, const Args& args, const std::string& path,
                     EncodeStats* stats) {
  Result<EncoderOptions> options = EncoderOptionsFromArgs(args);
  if (!options.ok()) return options.status();
  const DisplacementQuantiser quantiser(seq.params.range_mm);
  return EncodeToArchive(
      seq.params, *options, static_cast<int>(seq.frames.size()),
      [&](int k) -> Result<EllipsoidFrame> {
        EllipsoidFrame frame = seq.frames[k];
        frame.displacement = quantiser.Pack(seq.maps[k]);
        return frame;
      },
      path, stats);
}

std::vector<FlagSpec> ArchiveFlags(std::vector<FlagSpec> own) {
  own.push_back({"output", "ARCHIVE", "archive to write (also -o)", ""});
  own.push_back({"json", "", "print the figures as JSON", ""});
  AppendEncoderFlags(&own);
  return own;
}

int ParseArchiveCommand(Args* args, int argc, char** argv, const char* name, bool* done) {
  const int code = ParseOrExit(args, argc, argv, done);
  if (*done) return code;
  if (args->positionals().size() != 1 || args->Get("output").empty()) {
    *done = true;
    return Fail(name, InvalidArgument("expected one input archive and -o OUT.mkv"));
  }
  return 0;
}

/// The texture of a frame resampled onto another ellipsoid: each texture pixel's ray of `to`
/// meets the (already remapped) surface `map_to`; the point is looked up in the texture of
/// `from`. Pixels whose ray has no surface keep the texture at the same angles.
TextureMap RemapTexture(const TextureMap& texture, const Ellipsoid& from, const Ellipsoid& to,
                        const DisplacementMap& map_to, const MapGeometry& map_geometry) {
  MapGeometry tg = map_geometry;
  tg.width = texture.width;
  tg.height = texture.height;
  TextureMap out = texture;
  for (int j = 0; j < texture.height; ++j) {
    for (int i = 0; i < texture.width; ++i) {
      // The displacement along this ray, bilinear over the valid map samples.
      const double mx = (i + 0.5) * map_to.width / texture.width - 0.5;
      const double my = (j + 0.5) * map_to.height / texture.height - 0.5;
      const int x0 = std::clamp(static_cast<int>(std::floor(mx)), 0, map_to.width - 1);
      const int y0 = std::clamp(static_cast<int>(std::floor(my)), 0, map_to.height - 1);
      const int x1 = std::min(x0 + 1, map_to.width - 1), y1 = std::min(y0 + 1, map_to.height - 1);
      const double fx = std::clamp(mx - x0, 0.0, 1.0), fy = std::clamp(my - y0, 0.0, 1.0);
      double sum = 0, total = 0;
      const int xs[4] = {x0, x1, x0, x1}, ys[4] = {y0, y0, y1, y1};
      const double ws[4] = {(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy};
      for (int t = 0; t < 4; ++t) {
        const size_t k = map_to.Index(xs[t], ys[t]);
        if (map_to.mask[k]) {
          sum += ws[t] * map_to.distance_mm[k];
          total += ws[t];
        }
      }
      if (total < 0.5) continue;
      const Eigen::Vector3d point = to.centre + (sum / total) * to.Ray(tg.Theta(i), tg.Phi(j));
      double theta = 0, phi = 0;
      if (!from.Angles(point, &theta, &phi)) continue;
      const double sx = std::clamp(tg.Column(theta), 0.0, texture.width - 1.0);
      const double sy = std::clamp(tg.Row(phi), 0.0, texture.height - 1.0);
      const int a0 = std::min(static_cast<int>(sx), texture.width - 1),
                b0 = std::min(static_cast<int>(sy), texture.height - 1);
      const int a1 = std::min(a0 + 1, texture.width - 1), b1 = std::min(b0 + 1, texture.height - 1);
      const double gx = sx - a0, gy = sy - b0;
      uint8_t* o = out.At(i, j);
      for (int c = 0; c < 3; ++c) {
        const double top = texture.At(a0, b0)[c] * (1 - gx) + texture.At(a1, b0)[c] * gx;
        const double bottom = texture.At(a0, b1)[c] * (1 - gx) + texture.At(a1, b1)[c] * gx;
        o[c] =
            static_cast<uint8_t>(std::clamp(std::lround(top * (1 - gy) + bottom * gy), 0L, 255L));
      }
    }
  }
  return out;
}

int64_t ArchiveBytes(const std::string& path) {
  Result<std::unique_ptr<ArchiveReader>> reader = ArchiveReader::Open(path);
  if (!reader.ok()) return -1;
  EncodedFrame frame;
  while ((*reader)->Read(&frame).ok()) {
  }
  return (*reader)->displacement_stats().bytes + (*reader)->texture_stats().bytes;
}

/// RMS over every frame's pixels measured both in the decoded archive and in `reference` of
/// the displacement difference (mm): the coding error of a lossy archive, 0 for lossless.
Result<double> CodingRms(const std::string& path, const std::vector<DisplacementMap>& reference) {
  Result<DecodedSequence> decoded = ReadSequence(path);
  if (!decoded.ok()) return decoded.status();
  if (decoded->maps.size() != reference.size())
    return Internal("the archive holds " + std::to_string(decoded->maps.size()) + " frames, not " +
                    std::to_string(reference.size()));
  double sum = 0;
  size_t n = 0;
  for (size_t t = 0; t < reference.size(); ++t) {
    const DisplacementMap& a = decoded->maps[t];
    const DisplacementMap& b = reference[t];
    if (a.mask.size() != b.mask.size()) return Internal("map size changed in coding");
    for (size_t k = 0; k < a.mask.size(); ++k) {
      if (!a.mask[k] || !b.mask[k]) continue;
      const double d = a.distance_mm[k] - b.distance_mm[k];
      sum += d * d;
      ++n;
    }
  }
  if (n == 0) return InvalidData("no pixel is measured in both");
  return std::sqrt(sum / n);
}

}  // namespace

int RunRegister(int argc, char** argv) {
  Args args("register", "IN.mkv -o OUT.mkv [options]",
            "Rigid registration of an archive's frames (thesis §5.1, Algorithm 3): every frame\n"
            "is registered to frame 0 (frame to frame, then a direct refinement), its map and\n"
            "texture are resampled onto the registered ellipsoid E_t = T_{0,t}^-1(E_0) and the\n"
            "stream carries E_t and the head pose T_{0,t}^-1. Prints the pose per frame and the\n"
            "coded size of the maps before and after (same encoder settings). With --baseline\n"
            "the unregistered frames are also coded with the same settings, and the rates per\n"
            "track and the RMS coding error of both archives are printed side by side.",
            ArchiveFlags({{"baseline", "ARCHIVE",
                           "also code the unregistered frames here with the same settings", ""}}));
  bool done = false;
  const int code = ParseArchiveCommand(&args, argc, argv, "register", &done);
  if (done) return code;
  const std::string in = args.positionals()[0], out = args.Get("output");
  Result<DecodedSequence> seq = ReadSequence(in);
  if (!seq.ok()) return Fail("register", seq.status());
  const std::string baseline = args.Get("baseline");
  std::optional<DecodedSequence> original;
  if (!baseline.empty()) original = *seq;  // the unregistered frames, coded as they are
  std::vector<Ellipsoid> ellipsoids;
  for (const auto& f : seq->frames) ellipsoids.push_back(f.ellipsoid);
  Result<SequenceRegistration> reg = RegisterSequence(seq->maps, ellipsoids, seq->params.map);
  if (!reg.ok()) return Fail("register", reg.status());
  for (size_t t = 1; t < seq->frames.size(); ++t) {
    Result<DisplacementMap> remapped =
        RemapDisplacementMap(seq->maps[t], ellipsoids[t], reg->ellipsoids[t], seq->params.map);
    if (!remapped.ok())
      return Fail("register", remapped.status().WithContext("frame " + std::to_string(t)));
    seq->frames[t].texture = RemapTexture(seq->frames[t].texture, ellipsoids[t], reg->ellipsoids[t],
                                          *remapped, seq->params.map);
    seq->maps[t] = std::move(*remapped);
    seq->frames[t].ellipsoid = reg->ellipsoids[t];
    seq->frames[t].pose = Pose::FromIsometry(reg->to_first[t].inverse());
  }
  EncodeStats stats;
  Status written = WriteSequence(*seq, args, out, &stats);
  if (!written.ok()) return Fail("register", written);
  const int64_t before = ArchiveBytes(in);
  const int64_t after = stats.displacement_bytes + stats.texture_bytes;
  const double seconds = seq->frames.size() / (seq->params.frame_rate_num /
                                               static_cast<double>(seq->params.frame_rate_den));
  auto kbps = [seconds](int64_t bytes) { return bytes * 8 / seconds / 1000; };
  // Bit rate with and without registration at the same encoder settings (issue 6).
  EncodeStats base_stats;
  double base_rms = 0, registered_rms = 0;
  if (original) {
    Status coded = WriteSequence(*original, args, baseline, &base_stats);
    if (!coded.ok()) return Fail("register", coded.WithContext("baseline"));
    Result<double> b = CodingRms(baseline, original->maps);
    Result<double> r = CodingRms(out, seq->maps);
    if (!b.ok()) return Fail("register", b.status().WithContext("baseline"));
    if (!r.ok()) return Fail("register", r.status());
    base_rms = *b;
    registered_rms = *r;
  }
  if (args.Has("json")) {
    std::vector<std::string> poses;
    for (size_t t = 0; t < reg->to_first.size(); ++t) {
      const Pose p = Pose::FromIsometry(reg->to_first[t].inverse());
      poses.push_back(JsonObject()
                          .Add("frame", static_cast<int>(t))
                          .Add("rotation_deg", p.rotation.norm() * 180 / 3.14159265358979323846)
                          .Add("translation_mm", p.translation_mm.norm())
                          .Add("rms_mm", t ? reg->refinements[t].rms_mm : 0.0)
                          .str());
    }
    JsonObject json;
    json.Add("frames", static_cast<int>(seq->frames.size()))
        .Add("input_map_kbps", before * 8 / seconds / 1000)
        .Add("output_map_kbps", after * 8 / seconds / 1000)
        .AddRaw("poses", JsonArray(poses));
    if (original) {
      auto rates = [&](const EncodeStats& st, double rms) {
        return JsonObject()
            .Add("displacement_kbps", kbps(st.displacement_bytes))
            .Add("mask_kbps", kbps(st.mask_bytes))
            .Add("texture_kbps", kbps(st.texture_bytes))
            .Add("coding_rms_mm", rms)
            .str();
      };
      json.AddRaw("unregistered", rates(base_stats, base_rms))
          .AddRaw("registered", rates(stats, registered_rms));
    }
    std::cout << json.str() << "\n";
    return 0;
  }
  for (size_t t = 0; t < reg->to_first.size(); ++t) {
    const Pose p = Pose::FromIsometry(reg->to_first[t].inverse());
    std::printf("frame %3zu: head rotation %7.3f deg, translation %8.3f mm, ICP RMS %.3f mm\n", t,
                p.rotation.norm() * 180 / 3.14159265358979323846, p.translation_mm.norm(),
                t ? reg->refinements[t].rms_mm : 0.0);
  }
  std::printf(
      "register: %zu frames -> %s; displacement+texture %.1f kbit/s before, %.1f kbit/s after\n",
      seq->frames.size(), out.c_str(), before * 8 / seconds / 1000, after * 8 / seconds / 1000);
  if (original) {
    std::printf("%-14s %18s %10s %13s %15s\n", "same settings", "displacement kb/s", "mask kb/s",
                "texture kb/s", "coding RMS mm");
    std::printf("%-14s %18.1f %10.1f %13.1f %15.4f\n", "unregistered",
                kbps(base_stats.displacement_bytes), kbps(base_stats.mask_bytes),
                kbps(base_stats.texture_bytes), base_rms);
    std::printf("%-14s %18.1f %10.1f %13.1f %15.4f\n", "registered", kbps(stats.displacement_bytes),
                kbps(stats.mask_bytes), kbps(stats.texture_bytes), registered_rms);
  }
  return 0;
}

int RunFilter(int argc, char** argv) {
  Args args("filter", "IN.mkv -o OUT.mkv [options]",
            "Adaptive spatio-temporal filtering of a registered archive (thesis §5.2): n x m x g\n"
            "Gaussian smoothing (eq. 5.3-5.4) with g per pixel from the cumulative histogram of\n"
            "the registration error (eq. 5.5). Run `facecast register` first on archives whose\n"
            "ellipsoid does not follow the head. Textures pass through unchanged.",
            ArchiveFlags({{"spatial", "N", "spatial window n = m", "4"},
                          {"temporal", "N", "temporal window g (gmax when adaptive)", "10"},
                          {"fixed", "", "use a fixed g instead of the adaptive one", ""}}));
  bool done = false;
  const int code = ParseArchiveCommand(&args, argc, argv, "filter", &done);
  if (done) return code;
  Result<int> spatial = args.GetInt("spatial", 0, 32);
  Result<int> temporal = args.GetInt("temporal", 0, 64);
  if (!spatial.ok()) return Fail("filter", spatial.status());
  if (!temporal.ok()) return Fail("filter", temporal.status());
  Result<DecodedSequence> seq = ReadSequence(args.positionals()[0]);
  if (!seq.ok()) return Fail("filter", seq.status());
  SpatioTemporalFilterOptions options;
  options.spatial_size = *spatial;
  options.temporal_size = *temporal;
  options.adaptive = !args.Has("fixed");
  const double start = ThreadCpuSeconds();
  Result<std::vector<DisplacementMap>> filtered = FilterSequence(seq->maps, options);
  const double seconds = ThreadCpuSeconds() - start;
  if (!filtered.ok()) return Fail("filter", filtered.status());
  seq->maps = std::move(*filtered);
  EncodeStats stats;
  Status written = WriteSequence(*seq, args, args.Get("output"), &stats);
  if (!written.ok()) return Fail("filter", written);
  const double fps = seq->frames.size() / std::max(seconds, 1e-9);
  if (args.Has("json"))
    std::cout << JsonObject()
                     .Add("frames", static_cast<int>(seq->frames.size()))
                     .Add("filter_fps", fps)
                     .str()
              << "\n";
  else
    std::printf("filter: %zu frames -> %s (%.1f frames/s filtering)\n", seq->frames.size(),
                args.Get("output").c_str(), fps);
  return 0;
}

int RunAlign(int argc, char** argv) {
  Args args("align", "IN.mkv -o OUT.mkv [--flows DIR] [options]",
            "Non-rigid alignment of a registered archive to its first frame (thesis §5.3): flow\n"
            "fields F(t,0) by combined texture/shape block matching refined by a coarse-to-fine\n"
            "variational flow, recursive with a final direct pass; the aligned maps and textures\n"
            "are written to OUT.mkv and, with --flows, every F(t,0) as a Middlebury .flo file\n"
            "(float32 u, v per texture pixel).",
            ArchiveFlags({{"flows", "DIR", "folder for the flow fields (flow_NNNNN.flo)", ""},
                          {"thesis", "",
                           "thesis block matching alone (integer, no median or refinement)", ""}}));
  bool done = false;
  const int code = ParseArchiveCommand(&args, argc, argv, "align", &done);
  if (done) return code;
  Result<DecodedSequence> seq = ReadSequence(args.positionals()[0]);
  if (!seq.ok()) return Fail("align", seq.status());
  std::vector<TextureMap> textures;
  for (const auto& f : seq->frames) textures.push_back(f.texture);
  SequenceAlignmentOptions options;
  if (args.Has("thesis")) {
    options.flow.subpixel = false;
    options.flow.median_size = 0;
    options.flow.refinement = FlowRefinement::kNone;
  }
  Progress progress("align", static_cast<int>(textures.size()));
  const double start = ThreadCpuSeconds();
  Result<SequenceAlignment> aligned = AlignSequence(textures, seq->maps, options);
  const double seconds = ThreadCpuSeconds() - start;
  progress.Finish();
  if (!aligned.ok()) return Fail("align", aligned.status());
  for (size_t t = 0; t < seq->frames.size(); ++t) {
    seq->frames[t].texture = aligned->textures[t];
    seq->maps[t] = aligned->displacements[t];
  }
  const std::string flows = args.Get("flows");
  if (!flows.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(flows, ec);
    if (ec) return Fail("align", IoError("cannot create " + flows));
    for (size_t t = 0; t < aligned->to_first.size(); ++t) {
      const FlowField& f = aligned->to_first[t];
      const std::string path = flows + "/" + FrameFileName("flow", static_cast<int>(t), "flo");
      std::FILE* file = std::fopen(path.c_str(), "wb");
      if (!file) return Fail("align", IoError("cannot write " + path));
      const float magic = 202021.25f;
      const int32_t size[2] = {f.width, f.height};
      bool ok = std::fwrite(&magic, 4, 1, file) == 1 && std::fwrite(size, 4, 2, file) == 2;
      for (size_t k = 0; ok && k < f.dx.size(); ++k) {
        const float uv[2] = {f.dx[k], f.dy[k]};
        ok = std::fwrite(uv, 4, 2, file) == 2;
      }
      if (std::fclose(file) != 0 || !ok) return Fail("align", IoError("cannot write " + path));
    }
  }
  EncodeStats stats;
  Status written = WriteSequence(*seq, args, args.Get("output"), &stats);
  if (!written.ok()) return Fail("align", written);
  const double fps = (seq->frames.size() - 1) / std::max(seconds, 1e-9);
  if (args.Has("json"))
    std::cout << JsonObject()
                     .Add("frames", static_cast<int>(seq->frames.size()))
                     .Add("align_fps", fps)
                     .str()
              << "\n";
  else
    std::printf("align: %zu frames -> %s (%.2f frames/s alignment)\n", seq->frames.size(),
                args.Get("output").c_str(), fps);
  return 0;
}

}  // namespace facecast::tools
