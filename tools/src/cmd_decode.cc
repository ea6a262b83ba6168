// facecast decode: the reference decoder, archive to meshes (and optionally maps).
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iostream>

#include "args.h"
#include "commands.h"
#include "decode_range.h"
#include "facecast/capture/speech/audio.h"
#include "facecast/codec/options.h"
#include "facecast/codec/sequence.h"
#include "pipeline.h"

namespace facecast::tools {
namespace {

// A time for --start/--duration: seconds ("90", "12.5") or [HH:]MM:SS[.s] ("1:30",
// "00:01:30.5"). Negative, empty or malformed values are refused.
Result<double> ParseTime(const std::string& flag, const std::string& text) {
  const Status bad = InvalidArgument("--" + flag + " '" + text +
                                     "' is not a time (seconds, or [HH:]MM:SS[.s]) >= 0");
  if (text.empty() || text.size() > 32) return bad;
  double total = 0;
  size_t begin = 0;
  int fields = 0;
  for (;;) {
    const size_t colon = text.find(':', begin);
    const std::string field =
        text.substr(begin, colon == std::string::npos ? colon : colon - begin);
    const bool last = colon == std::string::npos;
    // Digits only (a fraction in the last field): no sign, exponent, inf or nan.
    if (field.empty() ||
        field.find_first_not_of(last ? "0123456789." : "0123456789") != std::string::npos ||
        field.find('.') != field.rfind('.') || field == ".")
      return bad;
    const double value = std::strtod(field.c_str(), nullptr);
    if (fields > 0 && value >= 60) return bad;  // MM and SS after a colon stay below 60
    total = total * 60 + value;
    if (++fields > 3) return bad;
    if (last) break;
    begin = colon + 1;
  }
  return total;
}

}  // namespace

int RunDecode(int argc, char** argv) {
  Args args("decode", "FILE.mkv --out DIR [--format ply|obj|drc] [options]",
            "Reference decoder: demuxes and decodes an archive to displacement and texture maps,\n"
            "triangulates every frame (x = c + D(i,j) v(i,j), step-discontinuity constraint from\n"
            "the stream header) and writes one mesh per frame. Output is deterministic.\n"
            "--start S seeks through the archive's Matroska Cues to the keyframe at or before\n"
            "S, decodes from there and writes the frames from S on (a file without Cues, e.g.\n"
            "an interrupted recording, is scanned from its start instead: same output, slower);\n"
            "--duration D stops after the frames shown in [S, S + D). Times are seconds\n"
            "(fractions allowed) or [HH:]MM:SS[.s]; meshes keep their frame numbers.",
            {{"out", "DIR", "folder for the meshes", ""},
             {"format", "FMT", "mesh format: ply, obj (+mtl+png) or drc (Draco)", "ply"},
             {"maps", "", "also write the decoded displacement and texture maps as PNG", ""},
             {"max-edge", "MM", "override the stream's step-discontinuity threshold", ""},
             {"audio", "FILE.wav", "decode the Opus audio track (if any) to a 48 kHz WAV", ""},
             {"start", "S", "first frame shown: the one at S seconds (or [HH:]MM:SS[.s])", "0"},
             {"duration", "D", "decode only D seconds from the start (default: to the end)", ""},
             {"json", "", "print the figures as JSON", ""}});
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  if (args.positionals().size() != 1 || args.Get("out").empty())
    return Fail("decode", InvalidArgument("expected one archive and --out DIR"));
  Result<MeshFormat> format = ParseMeshFormat(args.Get("format"));
  if (!format.ok()) return Fail("decode", format.status());
  double max_edge_override = 0;
  if (args.Has("max-edge")) {
    Result<double> value = args.GetDouble("max-edge", 0.001, 999);
    if (!value.ok()) return Fail("decode", value.status());
    max_edge_override = *value;
  }
  DecodeRange range;
  if (args.Has("start")) {
    Result<double> start = ParseTime("start", args.Get("start"));
    if (!start.ok()) return Fail("decode", start.status());
    range.start_s = *start;
  }
  if (args.Has("duration")) {
    Result<double> duration = ParseTime("duration", args.Get("duration"));
    if (!duration.ok()) return Fail("decode", duration.status());
    if (*duration <= 0) return Fail("decode", InvalidArgument("--duration must be > 0"));
    range.duration_s = *duration;
  }
  const std::string out = args.Get("out");
  std::error_code error;
  std::filesystem::create_directories(out, error);
  if (error) return Fail("decode", IoError("cannot create " + out + ": " + error.message()));
  int frames = 0;
  int64_t vertices = 0, faces = 0;
  std::vector<int16_t> audio_pcm;
  double decode_seconds = 0, mesh_seconds = 0;
  Status status = DecodeArchiveRange(
      args.positionals()[0], range,
      [&](const proto::StreamHeader& header, EllipsoidFrame&& frame) -> Status {
        const StreamParams params = StreamParamsFromHeader(header);
        TriangulationOptions options;
        options.max_edge_mm =
            max_edge_override > 0 ? max_edge_override : header.mesh().max_edge_mm();
        const double start = NowSeconds();
        Result<Mesh> mesh =
            TriangulateFrame(frame, params.map, DisplacementQuantiser(params.range_mm), options);
        mesh_seconds += NowSeconds() - start;
        if (!mesh.ok()) return mesh.status();
        vertices += static_cast<int64_t>(mesh->positions.size());
        faces += static_cast<int64_t>(mesh->faces.size());
        const int index = static_cast<int>(frame.index);
        FACECAST_RETURN_IF_ERROR(WriteMesh(
            out + "/" + FrameFileName("frame", index, MeshExtension(*format)), *format, *mesh));
        if (args.Has("maps")) {
          FACECAST_RETURN_IF_ERROR(WritePng(out + "/" + FrameFileName("displacement", index, "png"),
                                            frame.displacement));
          FACECAST_RETURN_IF_ERROR(
              WritePng(out + "/" + FrameFileName("texture", index, "png"), frame.texture));
        }
        return Status::Ok();
      },
      &frames, &decode_seconds, args.Has("audio") ? &audio_pcm : nullptr);
  if (!status.ok()) return Fail("decode", status);
  if (args.Has("audio")) {
    if (audio_pcm.empty())
      return Fail("decode", InvalidData(args.positionals()[0] + " has no audio track"));
    AudioClip clip;
    clip.samples = std::move(audio_pcm);
    clip.sample_rate_hz = kAudioSampleRateHz;
    if (Status s = WriteWav(args.Get("audio"), clip); !s.ok()) return Fail("decode", s);
  }
  const double fps = frames / std::max(decode_seconds + mesh_seconds, 1e-9);
  if (args.Has("json")) {
    std::cout << JsonObject()
                     .Add("frames", frames)
                     .Add("vertices_per_frame", static_cast<double>(vertices) / frames)
                     .Add("faces_per_frame", static_cast<double>(faces) / frames)
                     .Add("decode_triangulate_fps", fps)
                     .Add("out", out)
                     .str()
              << "\n";
  } else {
    std::printf(
        "decoded %d frames (%.0f vertices, %.0f triangles per frame) at %.1f fps "
        "(decode + triangulate); meshes in %s\n",
        frames, static_cast<double>(vertices) / frames, static_cast<double>(faces) / frames, fps,
        out.c_str());
  }
  return 0;
}

}  // namespace facecast::tools
