// facecast decode: the reference decoder, archive to meshes (and optionally maps).
#include <cstdio>
#include <filesystem>
#include <iostream>

#include "args.h"
#include "commands.h"
#include "facecast/capture/speech/audio.h"
#include "facecast/codec/options.h"
#include "facecast/codec/sequence.h"
#include "pipeline.h"

namespace facecast::tools {

int RunDecode(int argc, char** argv) {
  Args args("decode", "FILE.mkv --out DIR [--format ply|obj|drc] [options]",
            "Reference decoder: demuxes and decodes an archive to displacement and texture maps,\n"
            "triangulates every frame (x = c + D(i,j) v(i,j), step-discontinuity constraint from\n"
            "the stream header) and writes one mesh per frame. Output is deterministic.",
            {{"out", "DIR", "folder for the meshes", ""},
             {"format", "FMT", "mesh format: ply, obj (+mtl+png) or drc (Draco)", "ply"},
             {"maps", "", "also write the decoded displacement and texture maps as PNG", ""},
             {"max-edge", "MM", "override the stream's step-discontinuity threshold", ""},
             {"audio", "FILE.wav", "decode the Opus audio track (if any) to a 48 kHz WAV", ""},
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
  const std::string out = args.Get("out");
  std::error_code error;
  std::filesystem::create_directories(out, error);
  if (error) return Fail("decode", IoError("cannot create " + out + ": " + error.message()));
  int frames = 0;
  int64_t vertices = 0, faces = 0;
  std::vector<int16_t> audio_pcm;
  double decode_seconds = 0, mesh_seconds = 0;
  Status status = DecodeArchive(
      args.positionals()[0],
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
