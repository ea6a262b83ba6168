// facecast bench rd: rate-distortion of the lossy modes on the procedural head and on the
// shared real faces (animated with a rigid motion and a moving jaw), side by side with Draco
// compressing the same meshes frame by frame, at matched geometric error.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>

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
#include "rd_sequences.h"

namespace facecast::tools {

using namespace rd;  // NOLINT(google-build-using-namespace): the bench rd helpers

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
