// facecast demo: the main job. Synthesises a talking head, encodes it to an archive,
// decodes the archive, writes a textured mesh per frame, a contact sheet and a report.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>

#include "args.h"
#include "commands.h"
#include "encoder_flags.h"
#include "facecast/capture/procedural_head.h"
#include "facecast/codec/options.h"
#include "facecast/codec/sequence.h"
#include "facecast/model/metrics.h"
#include "head_options.h"
#include "pipeline.h"

namespace facecast::tools {
namespace {

// Renders each row's meshes from three viewpoints (columns); `columns_of` sets of meshes side
// by side (the lossless and the low-rate decoding of the same frames).
ImageRgb8 ContactSheet(const std::vector<const std::vector<Mesh>*>& codings, int tile) {
  const double yaws[3] = {-45, 0, 45};
  const size_t rows = codings.empty() ? 0 : codings[0]->size();
  ImageRgb8 sheet(tile * 3 * static_cast<int>(codings.size()), tile * static_cast<int>(rows));
  for (size_t c = 0; c < codings.size(); ++c)
    for (size_t row = 0; row < rows && row < codings[c]->size(); ++row) {
      for (int column = 0; column < 3; ++column) {
        RenderView view;
        view.yaw_deg = yaws[column];
        view.pitch_deg = 5;
        view.distance_mm = 620;
        const ImageRgb8 image = RenderMesh((*codings[c])[row], view, tile, tile);
        const int x0 = (static_cast<int>(c) * 3 + column) * tile;
        for (int y = 0; y < tile; ++y)
          std::memcpy(sheet.At(x0, static_cast<int>(row) * tile + y), image.At(0, y),
                      static_cast<size_t>(tile) * 3);
      }
    }
  return sheet;
}

// One coding of the performance: its archive, rates and errors.
struct CodingRow {
  EncodeStats encode;
  MapError error_vs_truth, error_vs_input;
  double texture_psnr = 0;  // against the encoder's input, every pixel
  int64_t bit_mismatches = 0, vertices = 0, faces = 0;
  int decoded = 0;
  double decode_fps = 0;
  std::vector<Mesh> sheet_meshes;  // the frames of `sheet_rows`, in order
  double kbps(int64_t bytes, double duration) const { return bytes * 8 / duration / 1000; }
  double total_kbps(double duration) const {
    return kbps(encode.displacement_bytes + encode.texture_bytes + encode.mask_bytes +
                    encode.metadata_bytes,
                duration);
  }
};

// Encodes `frames` into `archive` with `options`, decodes it and measures; with `mesh_dir`
// (and `format`) every decoded frame is also written as a mesh file.
Status CodeAndMeasure(const std::vector<EllipsoidFrame>& frames,
                      const std::vector<DisplacementMap>& truth, const StreamParams& params,
                      const EncoderOptions& options, const std::string& archive,
                      const std::string& mesh_dir, MeshFormat format,
                      const std::vector<int>& sheet_rows, const char* label, CodingRow* row) {
  const int count = static_cast<int>(frames.size());
  FACECAST_RETURN_IF_ERROR(EncodeToArchive(
      params, options, count, [&](int k) -> Result<EllipsoidFrame> { return frames[k]; }, archive,
      &row->encode));
  const DisplacementQuantiser quantiser(params.range_mm);
  double texture_squared_error = 0, triangulate_seconds = 0, decode_seconds = 0;
  int64_t texture_samples = 0;
  int written = 0;
  Progress progress(label, count);
  Status status = DecodeArchive(
      archive,
      [&](const proto::StreamHeader& header, EllipsoidFrame&& frame) -> Status {
        const int k = static_cast<int>(frame.index);
        if (k < 0 || k >= count) return InvalidData("decoded frame index out of range");
        row->bit_mismatches += frame.displacement.pixels != frames[k].displacement.pixels;
        row->bit_mismatches += frame.texture.pixels != frames[k].texture.pixels;
        const DisplacementQuantiser decoded_quantiser(StreamParamsFromHeader(header).range_mm);
        const DisplacementMap decoded_map = decoded_quantiser.Unpack(frame.displacement);
        row->error_vs_truth.Accumulate(decoded_map, truth[k]);
        row->error_vs_input.Accumulate(decoded_map, quantiser.Unpack(frames[k].displacement));
        for (size_t n = 0; n < frame.texture.pixels.size(); ++n) {
          const double e =
              static_cast<double>(frame.texture.pixels[n]) - frames[k].texture.pixels[n];
          texture_squared_error += e * e;
        }
        texture_samples += static_cast<int64_t>(frame.texture.pixels.size());
        TriangulationOptions triangulation;
        triangulation.max_edge_mm = header.mesh().max_edge_mm();
        const double start = NowSeconds();
        Result<Mesh> mesh = TriangulateFrame(frame, params.map, decoded_quantiser, triangulation);
        triangulate_seconds += NowSeconds() - start;
        if (!mesh.ok()) return mesh.status();
        row->vertices += static_cast<int64_t>(mesh->positions.size());
        row->faces += static_cast<int64_t>(mesh->faces.size());
        if (!mesh_dir.empty())
          FACECAST_RETURN_IF_ERROR(WriteMesh(
              mesh_dir + "/" + FrameFileName("frame", k, MeshExtension(format)), format, *mesh));
        if (std::count(sheet_rows.begin(), sheet_rows.end(), k))
          row->sheet_meshes.push_back(std::move(*mesh));
        progress.Update(++written);
        return Status::Ok();
      },
      &row->decoded, &decode_seconds);
  progress.Finish();
  FACECAST_RETURN_IF_ERROR(status);
  row->error_vs_truth.Finish();
  row->error_vs_input.Finish();
  const double mse =
      texture_squared_error / static_cast<double>(std::max<int64_t>(texture_samples, 1));
  row->texture_psnr = mse > 0 ? PsnrDb(mse) : 999;
  row->decode_fps = row->decoded / std::max(decode_seconds + triangulate_seconds, 1e-9);
  return Status::Ok();
}

}  // namespace

int RunDemo(int argc, char** argv) {
  std::vector<FlagSpec> flags = {
      {"out", "DIR", "output folder", "facecast-demo"},
      {"seconds", "S", "length of the synthesised performance", "4"},
      {"format", "FMT", "mesh format: obj (+mtl+png), ply or drc", "obj"},
      {"low-rate", "RATE",
       "also code the performance with the low-rate profile at RATE (lossy x264, e.g. 300k) "
       "and report both side by side; 0 = skip. Only beside a lossless main coding",
       "300k"},
      {"json", "", "print the report as JSON", ""}};
  AppendHeadFlags(&flags);
  AppendEncoderFlags(&flags);
  Args args("demo", "--out DIR [options]",
            "The main job on the embedded default input: synthesises a few seconds of the\n"
            "procedural talking head, encodes it into a Matroska archive, decodes the archive\n"
            "with the reference decoder, writes a textured mesh for every frame, a PNG sheet of\n"
            "decoded frames seen from three viewpoints, and a report (frames, bit rate,\n"
            "encode/decode fps, round-trip error against the exact geometry). The same\n"
            "performance is also coded with the low-rate profile (--low-rate, default 300k):\n"
            "the report gives both rows side by side and the sheet shows both decodings.",
            flags);
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  Result<double> seconds = args.GetDouble("seconds", 0.04, 600);
  if (!seconds.ok()) return Fail("demo", seconds.status());
  Result<ProceduralHeadOptions> head_options = HeadOptionsFromArgs(args);
  if (!head_options.ok()) return Fail("demo", head_options.status());
  Result<EncoderOptions> encoder_options = EncoderOptionsFromArgs(args);
  if (!encoder_options.ok()) return Fail("demo", encoder_options.status());
  int64_t low_rate_bps = 0;
  if (args.Get("low-rate") != "0") {
    Result<int64_t> rate = ParseBitRate(args.Get("low-rate"));
    if (!rate.ok()) return Fail("demo", rate.status().WithContext("--low-rate"));
    low_rate_bps = *rate;
  }
  Result<MeshFormat> format = ParseMeshFormat(args.Get("format"));
  if (!format.ok()) return Fail("demo", format.status());
  const std::string out = args.Get("out");
  const std::string mesh_dir = out + "/meshes";
  std::error_code error;
  std::filesystem::create_directories(mesh_dir, error);
  if (error) return Fail("demo", IoError("cannot create " + mesh_dir + ": " + error.message()));
  const double wall_start = NowSeconds();

  // 1. Synthesise.
  ProceduralHead head(*head_options);
  const int count = std::max(1, static_cast<int>(*seconds * head_options->frame_rate + 0.5));
  std::vector<EllipsoidFrame> frames(static_cast<size_t>(count));
  std::vector<DisplacementMap> truth(static_cast<size_t>(count));
  Progress synth_progress("synthesise", count);
  for (int k = 0; k < count; ++k) {
    frames[k] = head.Frame(static_cast<uint32_t>(k), &truth[k]);
    synth_progress.Update(k + 1);
  }
  synth_progress.Finish();

  // 2. Encode into the archive, decode it, write the meshes; then the same performance at
  // the low-rate profile (its archive beside, no mesh files).
  StreamParams params;
  params.map = head_options->map;
  params.range_mm = head_options->range_mm;
  params.texture_width = head_options->texture_width;
  params.texture_height = head_options->texture_height;
  params.frame_rate_num = static_cast<int>(head_options->frame_rate);
  const std::vector<int> sheet_rows = {0, count / 3, 2 * count / 3, count - 1};
  const std::string archive = out + "/demo.mkv";
  CodingRow main_row;
  Status status = CodeAndMeasure(frames, truth, params, *encoder_options, archive, mesh_dir,
                                 *format, sheet_rows, "decode", &main_row);
  if (!status.ok()) return Fail("demo", status);
  const bool with_low_rate = low_rate_bps > 0 && encoder_options->lossless;
  const EncoderOptions low_rate_options = LowRateProfile(low_rate_bps);
  const std::string low_rate_archive = out + "/demo-low-rate.mkv";
  CodingRow low_row;
  if (with_low_rate) {
    status = CodeAndMeasure(frames, truth, params, low_rate_options, low_rate_archive, "", *format,
                            sheet_rows, "low-rate", &low_row);
    if (!status.ok()) return Fail("demo", status.WithContext("low-rate profile"));
  }

  // 3. Contact sheet and report.
  const std::string sheet_path = out + "/sheet.png";
  std::vector<const std::vector<Mesh>*> codings = {&main_row.sheet_meshes};
  if (with_low_rate) codings.push_back(&low_row.sheet_meshes);
  status = WritePng(sheet_path, ContactSheet(codings, with_low_rate ? 240 : 320));
  if (!status.ok()) return Fail("demo", status);
  const double duration = count / head_options->frame_rate;
  const EncodeStats& encode = main_row.encode;
  const double kbps = main_row.total_kbps(duration);
  const double encode_fps = encode.frames / std::max(encode.encode_seconds, 1e-9);
  const int decoded = main_row.decoded;
  const DisplacementQuantiser quantiser(params.range_mm);
  JsonObject report;
  report.Add("frames", decoded)
      .Add("seconds", duration)
      .Add("map", std::to_string(params.map.width) + "x" + std::to_string(params.map.height))
      .Add("texture",
           std::to_string(params.texture_width) + "x" + std::to_string(params.texture_height))
      .Add("displacement_codec", VideoCodecName(encoder_options->displacement_codec))
      .Add("texture_codec", VideoCodecName(encoder_options->texture_codec))
      .Add("kbit_per_s", kbps)
      .Add("displacement_kbit_per_s", main_row.kbps(encode.displacement_bytes, duration))
      .Add("texture_kbit_per_s", main_row.kbps(encode.texture_bytes, duration))
      .Add("mask_kbit_per_s", main_row.kbps(encode.mask_bytes, duration))
      .Add("metadata_kbit_per_s", main_row.kbps(encode.metadata_bytes, duration))
      .Add("encode_fps", encode_fps)
      .Add("decode_triangulate_fps", main_row.decode_fps)
      .Add("lossless", encoder_options->lossless)
      .Add("bit_exact", main_row.bit_mismatches == 0)
      .Add("rms_error_vs_input_mm", main_row.error_vs_input.rms_mm)
      .Add("max_error_vs_input_mm", main_row.error_vs_input.max_mm)
      .Add("texture_psnr_db", main_row.texture_psnr)
      .Add("rms_error_mm", main_row.error_vs_truth.rms_mm)
      .Add("max_error_mm", main_row.error_vs_truth.max_mm)
      .Add("quantisation_step_mm", quantiser.step_mm())
      .Add("mask_mismatches", main_row.error_vs_truth.mask_mismatches)
      .Add("vertices_per_frame", static_cast<double>(main_row.vertices) / decoded)
      .Add("triangles_per_frame", static_cast<double>(main_row.faces) / decoded)
      .Add("archive", archive)
      .Add("meshes", mesh_dir)
      .Add("sheet", sheet_path);
  if (with_low_rate) {
    report.Add("low_rate_target_kbit_per_s", low_rate_bps / 1000.0)
        .Add("low_rate_kbit_per_s", low_row.total_kbps(duration))
        .Add("low_rate_rms_error_mm", low_row.error_vs_truth.rms_mm)
        .Add("low_rate_max_error_mm", low_row.error_vs_truth.max_mm)
        .Add("low_rate_texture_psnr_db", low_row.texture_psnr)
        .Add("low_rate_mask_mismatches", low_row.error_vs_truth.mask_mismatches)
        .Add("low_rate_archive", low_rate_archive);
  }
  report.Add("wall_seconds", NowSeconds() - wall_start);
  const std::string json = report.str();
  char text[3072];
  int length = std::snprintf(
      text, sizeof(text),
      "facecast demo report\n"
      "  frames              %d (%.2f s at %.0f fps), map %dx%d, texture %dx%d\n"
      "  codecs              displacement %s, texture %s (%s)\n"
      "  bit rate            %.0f kbit/s (displacement %.0f, texture %.0f, mask %.1f, headers "
      "%.1f)\n"
      "  encode              %.1f fps\n"
      "  decode+triangulate  %.1f fps\n"
      "  round trip          %s; error vs exact geometry RMS %.2e mm, max %.2e mm "
      "(24-bit step %.2e mm), %lld mask mismatches\n"
      "                      vs encoder input RMS %.3g mm, max %.3g mm; texture PSNR %.1f dB\n"
      "  meshes              %.0f vertices, %.0f triangles per frame\n",
      decoded, duration, head_options->frame_rate, params.map.width, params.map.height,
      params.texture_width, params.texture_height,
      VideoCodecName(encoder_options->displacement_codec),
      VideoCodecName(encoder_options->texture_codec),
      encoder_options->lossless ? "lossless" : "lossy", kbps,
      main_row.kbps(encode.displacement_bytes, duration),
      main_row.kbps(encode.texture_bytes, duration), main_row.kbps(encode.mask_bytes, duration),
      main_row.kbps(encode.metadata_bytes, duration), encode_fps, main_row.decode_fps,
      main_row.bit_mismatches == 0 ? "bit-exact" : "NOT bit-exact", main_row.error_vs_truth.rms_mm,
      main_row.error_vs_truth.max_mm, quantiser.step_mm(),
      static_cast<long long>(main_row.error_vs_truth.mask_mismatches),
      main_row.error_vs_input.rms_mm, main_row.error_vs_input.max_mm, main_row.texture_psnr,
      static_cast<double>(main_row.vertices) / decoded,
      static_cast<double>(main_row.faces) / decoded);
  if (with_low_rate && length > 0 && static_cast<size_t>(length) < sizeof(text))
    length += std::snprintf(
        text + length, sizeof(text) - static_cast<size_t>(length),
        "side by side        %-22s %-22s\n"
        "  rate              %-9.0f kbit/s       %-9.0f kbit/s (target %.0f)\n"
        "  error vs truth    RMS %-8.3g mm       RMS %-8.3g mm (max %.2f mm)\n"
        "  texture PSNR      %-9.1f dB           %-9.1f dB (vs the encoder input)\n"
        "  mask              %lld mismatches         %lld mismatches\n",
        encoder_options->lossless ? "lossless" : "lossy", "low-rate profile", kbps,
        low_row.total_kbps(duration), low_rate_bps / 1000.0, main_row.error_vs_truth.rms_mm,
        low_row.error_vs_truth.rms_mm, low_row.error_vs_truth.max_mm, main_row.texture_psnr,
        low_row.texture_psnr, static_cast<long long>(main_row.error_vs_truth.mask_mismatches),
        static_cast<long long>(low_row.error_vs_truth.mask_mismatches));
  if (length > 0 && static_cast<size_t>(length) < sizeof(text))
    std::snprintf(text + length, sizeof(text) - static_cast<size_t>(length),
                  "files:\n  archive  %s%s%s\n  meshes   %s/ (%d %s files)\n  sheet    %s%s\n"
                  "  report   %s/report.txt, %s/report.json\n",
                  archive.c_str(), with_low_rate ? ", " : "",
                  with_low_rate ? low_rate_archive.c_str() : "", mesh_dir.c_str(), decoded,
                  MeshExtension(*format), sheet_path.c_str(),
                  with_low_rate ? " (left: lossless, right: low-rate profile)" : "", out.c_str(),
                  out.c_str());
  std::ofstream(out + "/report.txt") << text;
  std::ofstream(out + "/report.json") << json << "\n";
  if (args.Has("json"))
    std::cout << json << "\n";
  else
    std::cout << text;
  // Lossless must be bit-exact; every mode must keep the mask exact.
  const bool ok = main_row.error_vs_truth.mask_mismatches == 0 &&
                  (!encoder_options->lossless || main_row.bit_mismatches == 0) &&
                  (!with_low_rate || low_row.error_vs_truth.mask_mismatches == 0);
  return ok ? 0 : 1;
}

}  // namespace facecast::tools
