// facecast demo: the main job. Synthesises a talking head, encodes it to an archive,
// decodes the archive, writes a textured mesh per frame, a contact sheet and a report.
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
#include "head_options.h"
#include "pipeline.h"

namespace facecast::tools {
namespace {

// Renders `frames` (rows) from three viewpoints (columns) into one image.
ImageRgb8 ContactSheet(const std::vector<Mesh>& meshes, int tile) {
  const double yaws[3] = {-45, 0, 45};
  ImageRgb8 sheet(tile * 3, tile * static_cast<int>(meshes.size()));
  for (size_t row = 0; row < meshes.size(); ++row) {
    for (int column = 0; column < 3; ++column) {
      RenderView view;
      view.yaw_deg = yaws[column];
      view.pitch_deg = 5;
      view.distance_mm = 620;
      const ImageRgb8 image = RenderMesh(meshes[row], view, tile, tile);
      for (int y = 0; y < tile; ++y)
        std::memcpy(sheet.At(column * tile, static_cast<int>(row) * tile + y), image.At(0, y),
                    static_cast<size_t>(tile) * 3);
    }
  }
  return sheet;
}

}  // namespace

int RunDemo(int argc, char** argv) {
  std::vector<FlagSpec> flags = {
      {"out", "DIR", "output folder", "facecast-demo"},
      {"seconds", "S", "length of the synthesised performance", "4"},
      {"format", "FMT", "mesh format: obj (+mtl+png), ply or drc", "obj"},
      {"json", "", "print the report as JSON", ""}};
  AppendHeadFlags(&flags);
  AppendEncoderFlags(&flags);
  Args args("demo", "--out DIR [options]",
            "The main job on the embedded default input: synthesises a few seconds of the\n"
            "procedural talking head, encodes it into a Matroska archive, decodes the archive\n"
            "with the reference decoder, writes a textured mesh for every frame, a PNG sheet of\n"
            "decoded frames seen from three viewpoints, and a report (frames, bit rate,\n"
            "encode/decode fps, round-trip error against the exact geometry).",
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

  // 2. Encode into the archive.
  StreamParams params;
  params.map = head_options->map;
  params.range_mm = head_options->range_mm;
  params.texture_width = head_options->texture_width;
  params.texture_height = head_options->texture_height;
  params.frame_rate_num = static_cast<int>(head_options->frame_rate);
  const std::string archive = out + "/demo.mkv";
  EncodeStats encode;
  Status status = EncodeToArchive(
      params, *encoder_options, count, [&](int k) -> Result<EllipsoidFrame> { return frames[k]; },
      archive, &encode);
  if (!status.ok()) return Fail("demo", status);

  // 3. Decode, check, triangulate, write meshes.
  const DisplacementQuantiser quantiser(params.range_mm);
  MapError error_vs_truth, error_vs_input;
  double texture_squared_error = 0;
  int64_t texture_samples = 0;
  int64_t bit_mismatches = 0, vertices = 0, faces = 0;
  double triangulate_seconds = 0, decode_seconds = 0;
  int decoded = 0, written = 0;
  std::vector<int> sheet_rows = {0, count / 3, 2 * count / 3, count - 1};
  std::vector<Mesh> sheet_meshes;
  Progress decode_progress("decode", count);
  status = DecodeArchive(
      archive,
      [&](const proto::StreamHeader& header, EllipsoidFrame&& frame) -> Status {
        const int k = static_cast<int>(frame.index);
        if (k < 0 || k >= count) return InvalidData("decoded frame index out of range");
        bit_mismatches += frame.displacement.pixels != frames[k].displacement.pixels;
        bit_mismatches += frame.texture.pixels != frames[k].texture.pixels;
        const DisplacementMap decoded_map = quantiser.Unpack(frame.displacement);
        error_vs_truth.Accumulate(decoded_map, truth[k]);
        error_vs_input.Accumulate(decoded_map, quantiser.Unpack(frames[k].displacement));
        for (size_t n = 0; n < frame.texture.pixels.size(); ++n) {
          const double e =
              static_cast<double>(frame.texture.pixels[n]) - frames[k].texture.pixels[n];
          texture_squared_error += e * e;
        }
        texture_samples += static_cast<int64_t>(frame.texture.pixels.size());
        TriangulationOptions options;
        options.max_edge_mm = header.mesh().max_edge_mm();
        const double start = NowSeconds();
        Result<Mesh> mesh = TriangulateFrame(frame, params.map, quantiser, options);
        triangulate_seconds += NowSeconds() - start;
        if (!mesh.ok()) return mesh.status();
        vertices += static_cast<int64_t>(mesh->positions.size());
        faces += static_cast<int64_t>(mesh->faces.size());
        FACECAST_RETURN_IF_ERROR(WriteMesh(
            mesh_dir + "/" + FrameFileName("frame", k, MeshExtension(*format)), *format, *mesh));
        if (std::count(sheet_rows.begin(), sheet_rows.end(), k))
          sheet_meshes.push_back(std::move(*mesh));
        decode_progress.Update(++written);
        return Status::Ok();
      },
      &decoded, &decode_seconds);
  decode_progress.Finish();
  if (!status.ok()) return Fail("demo", status);
  error_vs_truth.Finish();
  error_vs_input.Finish();
  const double texture_mse = texture_squared_error / std::max<int64_t>(texture_samples, 1);
  const double texture_psnr = texture_mse > 0 ? 10 * std::log10(255.0 * 255.0 / texture_mse) : 999;

  // 4. Contact sheet and report.
  const std::string sheet_path = out + "/sheet.png";
  status = WritePng(sheet_path, ContactSheet(sheet_meshes, 320));
  if (!status.ok()) return Fail("demo", status);
  const double duration = count / head_options->frame_rate;
  const double kbps = (encode.displacement_bytes + encode.texture_bytes + encode.mask_bytes +
                       encode.metadata_bytes) *
                      8 / duration / 1000;
  const double encode_fps = encode.frames / std::max(encode.encode_seconds, 1e-9);
  const double decode_fps = decoded / std::max(decode_seconds + triangulate_seconds, 1e-9);
  const std::string json =
      JsonObject()
          .Add("frames", decoded)
          .Add("seconds", duration)
          .Add("map", std::to_string(params.map.width) + "x" + std::to_string(params.map.height))
          .Add("texture",
               std::to_string(params.texture_width) + "x" + std::to_string(params.texture_height))
          .Add("displacement_codec", VideoCodecName(encoder_options->displacement_codec))
          .Add("texture_codec", VideoCodecName(encoder_options->texture_codec))
          .Add("kbit_per_s", kbps)
          .Add("displacement_kbit_per_s", encode.displacement_bytes * 8 / duration / 1000)
          .Add("texture_kbit_per_s", encode.texture_bytes * 8 / duration / 1000)
          .Add("mask_kbit_per_s", encode.mask_bytes * 8 / duration / 1000)
          .Add("metadata_kbit_per_s", encode.metadata_bytes * 8 / duration / 1000)
          .Add("encode_fps", encode_fps)
          .Add("decode_triangulate_fps", decode_fps)
          .Add("lossless", encoder_options->lossless)
          .Add("bit_exact", bit_mismatches == 0)
          .Add("rms_error_vs_input_mm", error_vs_input.rms_mm)
          .Add("max_error_vs_input_mm", error_vs_input.max_mm)
          .Add("texture_psnr_db", texture_psnr)
          .Add("rms_error_mm", error_vs_truth.rms_mm)
          .Add("max_error_mm", error_vs_truth.max_mm)
          .Add("quantisation_step_mm", quantiser.step_mm())
          .Add("mask_mismatches", error_vs_truth.mask_mismatches)
          .Add("vertices_per_frame", static_cast<double>(vertices) / decoded)
          .Add("triangles_per_frame", static_cast<double>(faces) / decoded)
          .Add("archive", archive)
          .Add("meshes", mesh_dir)
          .Add("sheet", sheet_path)
          .Add("wall_seconds", NowSeconds() - wall_start)
          .str();
  char text[2048];
  std::snprintf(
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
      "  meshes              %.0f vertices, %.0f triangles per frame\n"
      "files:\n  archive  %s\n  meshes   %s/ (%d %s files)\n  sheet    %s\n  report   "
      "%s/report.txt, "
      "%s/report.json\n",
      decoded, duration, head_options->frame_rate, params.map.width, params.map.height,
      params.texture_width, params.texture_height,
      VideoCodecName(encoder_options->displacement_codec),
      VideoCodecName(encoder_options->texture_codec),
      encoder_options->lossless ? "lossless" : "lossy", kbps,
      encode.displacement_bytes * 8 / duration / 1000, encode.texture_bytes * 8 / duration / 1000,
      encode.mask_bytes * 8 / duration / 1000, encode.metadata_bytes * 8 / duration / 1000,
      encode_fps, decode_fps, bit_mismatches == 0 ? "bit-exact" : "NOT bit-exact",
      error_vs_truth.rms_mm, error_vs_truth.max_mm, quantiser.step_mm(),
      static_cast<long long>(error_vs_truth.mask_mismatches), error_vs_input.rms_mm,
      error_vs_input.max_mm, texture_psnr, static_cast<double>(vertices) / decoded,
      static_cast<double>(faces) / decoded, archive.c_str(), mesh_dir.c_str(), decoded,
      MeshExtension(*format), sheet_path.c_str(), out.c_str(), out.c_str());
  std::ofstream(out + "/report.txt") << text;
  std::ofstream(out + "/report.json") << json << "\n";
  if (args.Has("json"))
    std::cout << json << "\n";
  else
    std::cout << text;
  // Lossless must be bit-exact; every mode must keep the mask exact.
  const bool ok =
      error_vs_truth.mask_mismatches == 0 && (!encoder_options->lossless || bit_mismatches == 0);
  return ok ? 0 : 1;
}

}  // namespace facecast::tools
