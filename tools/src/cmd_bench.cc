// facecast bench codec: speed and size of the lossless codec against Draco, measured side by
// side on the procedural head (256x256 displacement + 512x512 texture at 25 fps).
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iostream>

#include "args.h"
#include "commands.h"
#include "facecast/capture/procedural_head.h"
#include "facecast/codec/decoder.h"
#include "facecast/codec/encoder.h"
#include "facecast/codec/mesh.h"
#include "head_options.h"

namespace facecast::tools {
namespace {

struct CodecRow {
  std::string displacement_codec, texture_codec;
  double encode_fps = 0, decode_fps = 0, decode_triangulate_fps = 0;
  double triangulate_ms = 0;  ///< CPU time of TriangulateFrame alone, per frame
  double displacement_kbps = 0, texture_kbps = 0;
  bool bit_exact = true;
};

Result<CodecRow> MeasureCodec(const std::vector<EllipsoidFrame>& frames, const StreamParams& params,
                              VideoCodec displacement, VideoCodec texture, double fps, int repeat) {
  EncoderOptions options;
  options.displacement_codec = displacement;
  options.texture_codec = texture;
  Result<std::unique_ptr<FrameEncoder>> encoder = FrameEncoder::Create(params, options);
  if (!encoder.ok()) return encoder.status();
  std::vector<EncodedFrame> coded;
  coded.reserve(frames.size());
  const double encode_start = ThreadCpuSeconds();
  for (size_t k = 0; k <= frames.size(); ++k) {
    FACECAST_RETURN_IF_ERROR((*encoder)->SendFrame(k < frames.size() ? &frames[k] : nullptr));
    for (;;) {
      EncodedFrame out;
      Status status = (*encoder)->ReceiveFrame(&out);
      if (!status.ok()) break;
      coded.push_back(std::move(out));
    }
  }
  const double encode_seconds = ThreadCpuSeconds() - encode_start;
  if (coded.size() != frames.size()) return Internal("encoder lost frames");

  CodecRow row;
  row.displacement_codec = VideoCodecName(displacement);
  row.texture_codec = VideoCodecName(texture);
  row.encode_fps = frames.size() / encode_seconds;
  int64_t dbytes = 0, tbytes = 0;
  for (const EncodedFrame& f : coded) {
    dbytes += static_cast<int64_t>(f.displacement.size());
    tbytes += static_cast<int64_t>(f.texture.size());
  }
  const double seconds = frames.size() / fps;
  row.displacement_kbps = dbytes * 8 / seconds / 1000;
  row.texture_kbps = tbytes * 8 / seconds / 1000;

  // Decode alone, then decode + triangulate, each over the whole sequence; each pass is run
  // `repeat` times and the fastest kept (other processes on the machine only slow a run).
  const DisplacementQuantiser quantiser(params.range_mm);
  TriangulationOptions triangulation;
  triangulation.max_edge_mm = options.mesh_max_edge_mm;
  Mesh mesh;
  for (int pass = 0; pass < 2 * repeat; ++pass) {
    const bool triangulate = pass % 2 == 1;
    Result<std::unique_ptr<FrameDecoder>> decoder = FrameDecoder::Create((*encoder)->header());
    if (!decoder.ok()) return decoder.status();
    const double start = ThreadCpuSeconds();
    double triangulate_seconds = 0;
    EllipsoidFrame frame;
    for (size_t k = 0; k < coded.size(); ++k) {
      FACECAST_RETURN_IF_ERROR((*decoder)->SendFrame(coded[k]));
      FACECAST_RETURN_IF_ERROR((*decoder)->ReceiveFrame(&frame));
      if (triangulate) {
        const double t0 = ThreadCpuSeconds();
        FACECAST_RETURN_IF_ERROR(
            TriangulateFrame(frame, params.map, quantiser, triangulation, &mesh));
        triangulate_seconds += ThreadCpuSeconds() - t0;
      } else if (frame.displacement.pixels != frames[k].displacement.pixels ||
                 frame.texture.pixels != frames[k].texture.pixels) {
        row.bit_exact = false;
      }
    }
    const double pass_fps = coded.size() / (ThreadCpuSeconds() - start);
    double& best = triangulate ? row.decode_triangulate_fps : row.decode_fps;
    if (pass_fps > best) {
      best = pass_fps;
      if (triangulate) row.triangulate_ms = triangulate_seconds * 1000 / coded.size();
    }
  }
  return row;
}

struct DracoRow {
  int position_bits = 0;
  double bytes_per_frame = 0, encode_ms = 0, decode_ms = 0, kbps = 0;
};

}  // namespace

int RunBenchSeek(int argc, char** argv);  // cmd_bench_seek.cc

int RunBench(int argc, char** argv) {
  std::vector<FlagSpec> flags = {{"out", "FILE.json", "write the results as JSON here", ""},
                                 {"frames", "N", "frames to code", "100"},
                                 {"draco-frames", "N", "frames to compress with Draco", "25"},
                                 {"repeat", "N", "decode passes per codec, fastest kept", "3"}};
  AppendHeadFlags(&flags);
  Args args("bench", "codec --out FILE.json [options]",
            "Benchmarks the lossless codec on the procedural head: encode fps, decode fps,\n"
            "decode+triangulate fps and kbit/s per track for each candidate codec, side by side\n"
            "with Draco compressing the same meshes frame by frame (qp 11 and 14). One thread,\n"
            "so figures are per core (CPU time of this process); decoding is timed --repeat\n"
            "times and the fastest pass kept. Prints a table; --out writes JSON.",
            flags);
  // Other benchmarks live beside the code they measure.
  if (argc >= 2 && (!std::strcmp(argv[1], "rig") || !std::strcmp(argv[1], "stereo")))
    return RunBenchCapture(argc - 1, argv + 1);
  if (argc >= 2 && !std::strcmp(argv[1], "registration"))
    return RunBenchAnalysis(argc - 1, argv + 1);
  if (argc >= 2 && !std::strcmp(argv[1], "rd")) return RunBenchRd(argc - 1, argv + 1);
  if (argc >= 2 && (!std::strcmp(argv[1], "filter") || !std::strcmp(argv[1], "alignment")))
    return RunBenchFilterAlign(argc - 1, argv + 1);
  if (argc >= 2 && !std::strcmp(argv[1], "speak")) return RunBenchSpeak(argc - 1, argv + 1);
  if (argc >= 2 && !std::strcmp(argv[1], "seek")) return RunBenchSeek(argc - 1, argv + 1);
  if (argc >= 2 && !std::strcmp(argv[1], "mask")) return RunBenchMask(argc - 1, argv + 1);
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  if (args.positionals().size() != 1 || args.positionals()[0] != "codec")
    return Fail("bench", InvalidArgument("expected the benchmark name: codec, rd, rig, stereo "
                                         "or registration"));
  Result<int> count = args.GetInt("frames", 2, 10000);
  if (!count.ok()) return Fail("bench", count.status());
  Result<int> draco_count = args.GetInt("draco-frames", 1, 10000);
  if (!draco_count.ok()) return Fail("bench", draco_count.status());
  Result<int> repeat = args.GetInt("repeat", 1, 100);
  if (!repeat.ok()) return Fail("bench", repeat.status());
  Result<ProceduralHeadOptions> head_options = HeadOptionsFromArgs(args);
  if (!head_options.ok()) return Fail("bench", head_options.status());

  ProceduralHead head(*head_options);
  std::vector<EllipsoidFrame> frames;
  for (int k = 0; k < *count; ++k) frames.push_back(head.Frame(static_cast<uint32_t>(k)));
  StreamParams params;
  params.map = head_options->map;
  params.range_mm = head_options->range_mm;
  params.texture_width = head_options->texture_width;
  params.texture_height = head_options->texture_height;
  params.frame_rate_num = static_cast<int>(head_options->frame_rate);
  const double fps = head_options->frame_rate;

  const std::pair<VideoCodec, VideoCodec> candidates[] = {
      {VideoCodec::kH264Rgb, VideoCodec::kH264Rgb},
      {VideoCodec::kFfv1, VideoCodec::kFfv1},
      {VideoCodec::kHevc, VideoCodec::kHevc},
      {VideoCodec::kFfv1, VideoCodec::kH264Rgb}};
  std::vector<CodecRow> rows;
  for (const auto& [d, t] : candidates) {
    std::fprintf(stderr, "bench: %s + %s ...\n", VideoCodecName(d), VideoCodecName(t));
    Result<CodecRow> row = MeasureCodec(frames, params, d, t, fps, *repeat);
    if (!row.ok()) return Fail("bench", row.status());
    rows.push_back(*row);
  }

  // Draco on the meshes of the same frames.
  std::vector<DracoRow> draco_rows;
  std::vector<Mesh> meshes;
  const DisplacementQuantiser quantiser(params.range_mm);
  for (int k = 0; k < std::min(*draco_count, *count); ++k) {
    Result<Mesh> mesh = TriangulateFrame(frames[k], params.map, quantiser, TriangulationOptions{});
    if (!mesh.ok()) return Fail("bench", mesh.status());
    mesh->texture = TextureMap();
    mesh->uvs.clear();  // geometry only, as the displacement track
    meshes.push_back(std::move(*mesh));
  }
  double vertices = 0;
  for (const Mesh& m : meshes) vertices += static_cast<double>(m.positions.size());
  vertices /= meshes.size();
  for (int bits : {11, 14}) {
    std::fprintf(stderr, "bench: draco qp %d ...\n", bits);
    DracoOptions options;
    options.position_bits = bits;
    DracoRow row;
    row.position_bits = bits;
    double bytes = 0, encode = 0, decode = 0;
    for (const Mesh& mesh : meshes) {
      const double start = ThreadCpuSeconds();
      Result<std::vector<uint8_t>> buffer = EncodeDraco(mesh, options);
      const double middle = ThreadCpuSeconds();
      if (!buffer.ok()) return Fail("bench", buffer.status());
      Result<Mesh> decoded = DecodeDraco(buffer->data(), buffer->size());
      decode += ThreadCpuSeconds() - middle;
      encode += middle - start;
      if (!decoded.ok()) return Fail("bench", decoded.status());
      bytes += static_cast<double>(buffer->size());
    }
    row.bytes_per_frame = bytes / meshes.size();
    row.encode_ms = encode * 1000 / meshes.size();
    row.decode_ms = decode * 1000 / meshes.size();
    row.kbps = row.bytes_per_frame * 8 * fps / 1000;
    draco_rows.push_back(row);
  }

  std::printf("facecast bench codec: %d frames, map %dx%d, texture %dx%d, %.0f fps, 1 thread\n",
              *count, params.map.width, params.map.height, params.texture_width,
              params.texture_height, fps);
  std::printf("%-9s %-9s %10s %10s %12s %8s %11s %11s %10s %9s\n", "disp", "texture", "enc fps",
              "dec fps", "dec+tri fps", "tri ms", "disp kbit/s", "tex kbit/s", "total kb/s",
              "exact");
  std::vector<std::string> row_json;
  for (const CodecRow& r : rows) {
    std::printf("%-9s %-9s %10.1f %10.1f %12.1f %8.2f %11.0f %11.0f %10.0f %9s\n",
                r.displacement_codec.c_str(), r.texture_codec.c_str(), r.encode_fps, r.decode_fps,
                r.decode_triangulate_fps, r.triangulate_ms, r.displacement_kbps, r.texture_kbps,
                r.displacement_kbps + r.texture_kbps, r.bit_exact ? "yes" : "NO");
    row_json.push_back(JsonObject()
                           .Add("displacement_codec", r.displacement_codec)
                           .Add("texture_codec", r.texture_codec)
                           .Add("encode_fps", r.encode_fps)
                           .Add("decode_fps", r.decode_fps)
                           .Add("decode_triangulate_fps", r.decode_triangulate_fps)
                           .Add("triangulate_ms", r.triangulate_ms)
                           .Add("displacement_kbit_per_s", r.displacement_kbps)
                           .Add("texture_kbit_per_s", r.texture_kbps)
                           .Add("total_kbit_per_s", r.displacement_kbps + r.texture_kbps)
                           .Add("bit_exact", r.bit_exact)
                           .str());
  }
  std::printf("\nDraco, same meshes (%.0f vertices), geometry only, frame by frame:\n", vertices);
  std::printf("%-8s %14s %12s %12s %10s\n", "qp", "bytes/frame", "encode ms", "decode ms",
              "kbit/s");
  std::vector<std::string> draco_json;
  for (const DracoRow& r : draco_rows) {
    std::printf("%-8d %14.0f %12.2f %12.2f %10.0f\n", r.position_bits, r.bytes_per_frame,
                r.encode_ms, r.decode_ms, r.kbps);
    draco_json.push_back(JsonObject()
                             .Add("position_bits", r.position_bits)
                             .Add("bytes_per_frame", r.bytes_per_frame)
                             .Add("encode_ms", r.encode_ms)
                             .Add("decode_ms", r.decode_ms)
                             .Add("kbit_per_s", r.kbps)
                             .str());
  }
  const CodecRow& best = rows.front();
  std::printf(
      "\ndefault (%s + %s): encode %.0f fps (target >= 100), decode+triangulate %.0f fps "
      "(target >= 200); displacement %.0f kbit/s lossless vs Draco qp 11 %.0f kbit/s\n",
      best.displacement_codec.c_str(), best.texture_codec.c_str(), best.encode_fps,
      best.decode_triangulate_fps, best.displacement_kbps, draco_rows[0].kbps);
  if (args.Has("out")) {
    std::ofstream out(args.Get("out"));
    out << JsonObject()
               .Add("benchmark", "codec")
               .Add("frames", *count)
               .Add("map_size", params.map.width)
               .Add("texture_size", params.texture_width)
               .Add("fps", fps)
               .Add("threads", 1)
               .Add("vertices_per_frame", vertices)
               .AddRaw("codecs", JsonArray(row_json))
               .AddRaw("draco", JsonArray(draco_json))
               .str()
        << "\n";
    if (!out) return Fail("bench", IoError("cannot write " + args.Get("out")));
    std::printf("wrote %s\n", args.Get("out").c_str());
  }
  return 0;
}

}  // namespace facecast::tools
