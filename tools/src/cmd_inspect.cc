// facecast inspect: stream header and per-track statistics of an archive.
#include <google/protobuf/text_format.h>

#include <cstdio>
#include <iostream>

#include "args.h"
#include "commands.h"
#include "facecast/codec/archive.h"
#include "facecast/codec/options.h"

namespace facecast::tools {
namespace {

std::string TrackJson(const proto::VideoTrack& track, const ArchiveTrackStats& stats,
                      double seconds) {
  Result<VideoCodec> codec = FromProtoCodec(track.codec());
  return JsonObject()
      .Add("codec", codec.ok() ? VideoCodecName(*codec) : "?")
      .Add("width", static_cast<int>(track.width()))
      .Add("height", static_cast<int>(track.height()))
      .Add("pixel_format", track.pixel_format())
      .Add("lossless", track.lossless())
      .Add("packets", stats.packets)
      .Add("keyframes", stats.keyframes)
      .Add("bytes", stats.bytes)
      .Add("kbit_per_s", seconds > 0 ? stats.bytes * 8 / seconds / 1000 : 0.0)
      .str();
}

}  // namespace

int RunInspect(int argc, char** argv) {
  Args args("inspect", "FILE.mkv [--json]",
            "Prints an archive's stream header (format version, map geometry, quantisation,\n"
            "codecs) and per-track statistics (packets, keyframes, bytes, bit rate).",
            {{"json", "", "print as JSON", ""}});
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  if (args.positionals().size() != 1)
    return Fail("inspect", InvalidArgument("expected one archive"));
  Result<std::unique_ptr<ArchiveReader>> reader = ArchiveReader::Open(args.positionals()[0]);
  if (!reader.ok()) return Fail("inspect", reader.status());
  int frames = 0;
  int keyframes = 0;
  for (;;) {
    EncodedFrame frame;
    Status status = (*reader)->Read(&frame);
    if (status.code() == StatusCode::kEndOfStream) break;
    if (!status.ok()) return Fail("inspect", status);
    ++frames;
    keyframes += frame.header.keyframe() ? 1 : 0;
  }
  const proto::StreamHeader& header = (*reader)->header();
  const double seconds =
      frames * static_cast<double>(header.frame_rate().den()) / header.frame_rate().num();
  const ArchiveTrackStats d = (*reader)->displacement_stats(), t = (*reader)->texture_stats();
  const ArchiveTrackStats m = (*reader)->mask_stats(), a = (*reader)->audio_stats();
  if (args.Has("json")) {
    const proto::MapGeometry& map = header.map();
    std::cout
        << JsonObject()
               .Add("format_version", static_cast<int>(header.format_version()))
               .Add("encoder", header.encoder())
               .Add("frames", frames)
               .Add("keyframes", keyframes)
               .Add("seconds", seconds)
               .Add("fps",
                    static_cast<double>(header.frame_rate().num()) / header.frame_rate().den())
               .AddRaw("map", JsonObject()
                                  .Add("width", static_cast<int>(map.width()))
                                  .Add("height", static_cast<int>(map.height()))
                                  .Add("theta_min_rad", map.theta_min_rad())
                                  .Add("theta_max_rad", map.theta_max_rad())
                                  .Add("phi_min_rad", map.phi_min_rad())
                                  .Add("phi_max_rad", map.phi_max_rad())
                                  .Add("alpha", map.alpha())
                                  .str())
               .Add("range_mm", header.quantisation().range_mm())
               .AddRaw("displacement", TrackJson(header.displacement(), d, seconds))
               .AddRaw("texture", TrackJson(header.texture(), t, seconds))
               .Add("mask_codec",
                    std::string(header.has_mask() ? MaskCodecName(header.mask().codec()) : "none"))
               .Add("mask_kbit_per_s", seconds > 0 ? m.bytes * 8 / seconds / 1000 : 0)
               .Add("audio_packets", a.packets)
               .Add("audio_kbit_per_s", seconds > 0 ? a.bytes * 8 / seconds / 1000 : 0)
               .Add("kbit_per_s",
                    seconds > 0 ? (d.bytes + t.bytes + m.bytes + a.bytes) * 8 / seconds / 1000 : 0)
               .str()
        << "\n";
    return 0;
  }
  proto::StreamHeader printable = header;
  printable.mutable_displacement()->set_extradata(
      "<" + std::to_string(header.displacement().extradata().size()) + " bytes>");
  printable.mutable_texture()->set_extradata(
      "<" + std::to_string(header.texture().extradata().size()) + " bytes>");
  if (header.has_audio())
    printable.mutable_audio()->set_extradata(
        "<" + std::to_string(header.audio().extradata().size()) + " bytes>");
  std::string text;
  google::protobuf::TextFormat::PrintToString(printable, &text);
  std::cout << "stream header:\n" << text;
  std::printf("frames: %d (%d keyframes), %.2f s\n", frames, keyframes, seconds);
  auto line = [&](const char* name, const ArchiveTrackStats& s) {
    std::printf("%-13s %6lld packets %5lld keyframes %10lld bytes %9.1f kbit/s\n", name,
                static_cast<long long>(s.packets), static_cast<long long>(s.keyframes),
                static_cast<long long>(s.bytes), seconds > 0 ? s.bytes * 8 / seconds / 1000 : 0);
  };
  line("displacement", d);
  line("texture", t);
  if (header.has_mask()) {
    line("mask", m);
    std::printf("mask codec    %s%s\n", MaskCodecName(header.mask().codec()),
                header.mask().codec() == proto::CODEC_BILEVEL_MASK
                    ? " (bi-level context coder, packets in the texture blocks' BlockAdditional)"
                    : " (lossless gray video track)");
  }
  if (header.has_audio()) line("audio (Opus)", a);
  std::printf("total         %.1f kbit/s (container overhead excluded)\n",
              seconds > 0 ? (d.bytes + t.bytes + m.bytes + a.bytes) * 8 / seconds / 1000 : 0);
  return 0;
}

}  // namespace facecast::tools
