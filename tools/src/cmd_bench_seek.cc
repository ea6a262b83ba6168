// facecast bench seek: time to the first mesh of `decode --start S` through the archive's
// Cues, against a linear scan (decode from frame 0 and drop the frames before S).
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "args.h"
#include "commands.h"
#include "decode_range.h"
#include "encoder_flags.h"
#include "facecast/capture/procedural_head.h"
#include "facecast/codec/options.h"
#include "head_options.h"
#include "pipeline.h"

namespace facecast::tools {
namespace {

struct FirstMesh {
  double wall_s = 0;  ///< open to first mesh, wall clock
  double cpu_s = 0;   ///< the same, CPU time of this process
  int64_t vertices = 0;
  std::vector<uint8_t> displacement;  ///< the first shown frame's map, to compare the modes
};

// Opens the archive, positions on `start_s` (seeking or not) and triangulates the first
// frame shown: what `facecast decode --start` does before writing its first mesh.
Result<FirstMesh> TimeFirstMesh(const std::string& archive, double start_s, bool seek) {
  DecodeRange range;
  range.start_s = start_s;
  range.seek = seek;
  FirstMesh result;
  const double wall = NowSeconds(), cpu = ThreadCpuSeconds();
  Status status = DecodeArchiveRange(
      archive, range,
      [&](const proto::StreamHeader& header, EllipsoidFrame&& frame) -> Status {
        const StreamParams params = StreamParamsFromHeader(header);
        TriangulationOptions options;
        options.max_edge_mm = header.mesh().max_edge_mm();
        Result<Mesh> mesh =
            TriangulateFrame(frame, params.map, DisplacementQuantiser(params.range_mm), options);
        if (!mesh.ok()) return mesh.status();
        result.wall_s = NowSeconds() - wall;
        result.cpu_s = ThreadCpuSeconds() - cpu;
        result.vertices = static_cast<int64_t>(mesh->positions.size());
        result.displacement = frame.displacement.pixels;
        return EndOfStream();  // stop after the first mesh
      },
      nullptr, nullptr);
  if (status.code() != StatusCode::kEndOfStream)
    return status.ok() ? Internal("no frame decoded") : status;
  return result;
}

Result<std::vector<double>> ParseList(const std::string& text) {
  std::vector<double> values;
  std::stringstream stream(text);
  std::string item;
  while (std::getline(stream, item, ',')) {
    char* end = nullptr;
    const double value = std::strtod(item.c_str(), &end);
    if (item.empty() || *end != '\0' || !(value >= 0) || value > 1e6)
      return InvalidArgument("--starts: '" + item + "' is not a time >= 0 s");
    values.push_back(value);
  }
  if (values.empty() || values.size() > 32) return InvalidArgument("--starts: 1 to 32 times");
  return values;
}

}  // namespace

int RunBenchSeek(int argc, char** argv) {
  std::vector<FlagSpec> flags = {
      {"archive", "FILE.mkv", "archive to measure; written first when it does not exist", ""},
      {"minutes", "M", "length of the archive to write (procedural head)", "10"},
      {"gop", "N", "GOP of the archive to write (frames)", "25"},
      {"starts", "S,S,...", "start times to measure (s)", "0,60,300,540"},
      {"repeat", "N", "runs per start and mode, fastest kept", "3"},
      {"json", "", "print the figures as JSON", ""}};
  AppendHeadFlags(&flags);
  for (FlagSpec& flag : flags) {  // a small head keeps a 10-minute archive quick to write
    if (flag.name == "map-size") flag.default_value = "32";
    if (flag.name == "texture-size") flag.default_value = "64";
  }
  Args args("bench seek", "--archive FILE.mkv [--minutes M] [--starts 0,60,300,540] [options]",
            "Time to the first mesh of `facecast decode --start S` (open, position, decode,\n"
            "triangulate the frame at S) with seeking through the Matroska Cues against a\n"
            "linear scan that decodes from frame 0 and drops the frames before S. Wall clock\n"
            "and CPU time of this process; each figure is the fastest of --repeat runs. A\n"
            "missing --archive is written first: --minutes of the procedural head, lossless\n"
            "x264rgb, GOP --gop, small maps by default.",
            flags);
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  if (!args.positionals().empty() || args.Get("archive").empty())
    return Fail("bench seek", InvalidArgument("expected --archive FILE.mkv"));
  const std::string archive = args.Get("archive");
  Result<std::vector<double>> starts = ParseList(args.Get("starts"));
  if (!starts.ok()) return Fail("bench seek", starts.status());
  Result<int> repeat = args.GetInt("repeat", 1, 100);
  if (!repeat.ok()) return Fail("bench seek", repeat.status());

  if (!std::filesystem::exists(archive)) {
    Result<double> minutes = args.GetDouble("minutes", 0.01, 120);
    if (!minutes.ok()) return Fail("bench seek", minutes.status());
    Result<int> gop = args.GetInt("gop", 1, 1000);
    if (!gop.ok()) return Fail("bench seek", gop.status());
    Result<ProceduralHeadOptions> head_options = HeadOptionsFromArgs(args);
    if (!head_options.ok()) return Fail("bench seek", head_options.status());
    StreamParams params;
    params.map = head_options->map;
    params.range_mm = head_options->range_mm;
    params.texture_width = head_options->texture_width;
    params.texture_height = head_options->texture_height;
    params.frame_rate_num = static_cast<int>(head_options->frame_rate);
    EncoderOptions options;
    options.gop_size = *gop;
    const ProceduralHead head(*head_options);
    const int count = static_cast<int>(*minutes * 60 * head_options->frame_rate + 0.5);
    EncodeStats stats;
    const double start = NowSeconds();
    Status status = EncodeToArchive(
        params, options, count,
        [&](int k) -> Result<EllipsoidFrame> { return head.Frame(static_cast<uint32_t>(k)); },
        archive, &stats);
    if (!status.ok()) return Fail("bench seek", status);
    std::printf("wrote %s: %d frames (%.1f min) in %.0f s\n", archive.c_str(), stats.frames,
                *minutes, NowSeconds() - start);
  }
  std::error_code size_error;
  const auto bytes = std::filesystem::file_size(archive, size_error);

  struct Row {
    double start_s;
    int64_t keyframe = -1, first = -1;
    bool used_cues = false, same = false;
    FirstMesh seek, linear;
  };
  std::vector<Row> rows;
  for (const double start_s : *starts) {
    Row row;
    row.start_s = start_s;
    {  // where the seek lands (reported alongside the times)
      Result<std::unique_ptr<ArchiveReader>> reader = ArchiveReader::Open(archive);
      if (!reader.ok()) return Fail("bench seek", reader.status());
      Result<ArchiveSeek> seek = (*reader)->SeekSeconds(start_s);
      if (!seek.ok()) return Fail("bench seek", seek.status());
      row.keyframe = seek->keyframe_pts;
      row.first = seek->first_pts;
      row.used_cues = seek->used_cues;
    }
    for (int run = 0; run < 2 * *repeat; ++run) {
      const bool seek = run % 2 == 0;  // interleaved, so that load changes hit both modes
      Result<FirstMesh> measured = TimeFirstMesh(archive, start_s, seek);
      if (!measured.ok()) return Fail("bench seek", measured.status());
      FirstMesh& best = seek ? row.seek : row.linear;
      if (run < 2 || measured->wall_s < best.wall_s) {
        const double cpu = run < 2 ? measured->cpu_s : std::min(best.cpu_s, measured->cpu_s);
        best = std::move(*measured);
        best.cpu_s = cpu;
      } else {
        best.cpu_s = std::min(best.cpu_s, measured->cpu_s);
      }
    }
    row.same = row.seek.displacement == row.linear.displacement &&
               row.seek.vertices == row.linear.vertices;
    rows.push_back(std::move(row));
  }

  if (args.Has("json")) {
    std::vector<std::string> items;
    for (const Row& r : rows)
      items.push_back(JsonObject()
                          .Add("start_s", r.start_s)
                          .Add("keyframe", r.keyframe)
                          .Add("first_frame", r.first)
                          .Add("used_cues", r.used_cues)
                          .Add("seek_wall_ms", r.seek.wall_s * 1000)
                          .Add("seek_cpu_ms", r.seek.cpu_s * 1000)
                          .Add("linear_wall_ms", r.linear.wall_s * 1000)
                          .Add("linear_cpu_ms", r.linear.cpu_s * 1000)
                          .Add("same_first_mesh", r.same)
                          .str());
    std::printf("%s\n", JsonObject()
                            .Add("benchmark", "seek")
                            .Add("archive", archive)
                            .Add("bytes", static_cast<int64_t>(bytes))
                            .Add("repeat", *repeat)
                            .AddRaw("starts", JsonArray(items))
                            .str()
                            .c_str());
  } else {
    std::printf("facecast bench seek: %s (%.1f MB), time to the first mesh, fastest of %d\n",
                archive.c_str(), static_cast<double>(bytes) / 1e6, *repeat);
    std::printf("%8s %9s %7s %5s | %13s %12s | %13s %12s | %s\n", "start s", "keyframe", "frame",
                "cues", "seek wall ms", "seek cpu ms", "linear wall", "linear cpu", "same mesh");
    for (const Row& r : rows)
      std::printf("%8.2f %9lld %7lld %5s | %13.1f %12.1f | %13.1f %12.1f | %s\n", r.start_s,
                  static_cast<long long>(r.keyframe), static_cast<long long>(r.first),
                  r.used_cues ? "yes" : "no", r.seek.wall_s * 1000, r.seek.cpu_s * 1000,
                  r.linear.wall_s * 1000, r.linear.cpu_s * 1000, r.same ? "yes" : "NO");
  }
  for (const Row& r : rows)
    if (!r.same) return Fail("bench seek", Internal("seek and linear scan disagree"));
  return 0;
}

}  // namespace facecast::tools
