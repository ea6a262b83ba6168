// facecast encode: a sequence folder to a Matroska archive.
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <optional>

#include "args.h"
#include "commands.h"
#include "encoder_flags.h"
#include "facecast/codec/encoder.h"
#include "facecast/codec/sequence.h"
#include "facecast/model/metrics.h"
#include "pipeline.h"

namespace facecast::tools {

int RunEncode(int argc, char** argv) {
  std::vector<FlagSpec> flags = {{"output", "FILE.mkv", "archive to write (also -o)", ""},
                                 {"audio", "FILE",
                                  "audio to mux as an Opus track (WAV or any format FFmpeg reads); "
                                  "default SEQ/audio.wav when present",
                                  ""},
                                 {"no-audio", "", "ignore SEQ/audio.wav", ""},
                                 {"audio-kbps", "N", "Opus bit rate, kbit/s", "16"},
                                 {"json", "", "print the figures as JSON", ""}};
  AppendEncoderFlags(&flags);
  Args args("encode", "SEQ -o FILE.mkv [--lossless] [options]",
            "Encodes a sequence folder (from facecast synth or capture) into a Matroska archive:\n"
            "a displacement track, a texture track, per-frame ellipsoid and pose.",
            flags);
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  if (args.positionals().size() != 1 || args.Get("output").empty())
    return Fail("encode", InvalidArgument("expected one sequence folder and -o FILE.mkv"));
  Result<EncoderOptions> options = EncoderOptionsFromArgs(args);
  if (!options.ok()) return Fail("encode", options.status());
  Result<SequenceReader> sequence = SequenceReader::Open(args.positionals()[0]);
  if (!sequence.ok()) return Fail("encode", sequence.status());
  const SequenceInfo& info = sequence->info();
  StreamParams params;
  params.map = info.map;
  params.range_mm = info.range_mm;
  params.texture_width = info.texture_width;
  params.texture_height = info.texture_height;
  params.frame_rate_num = info.frame_rate_num;
  params.frame_rate_den = info.frame_rate_den;
  if (sequence->frame_count() == 0) return Fail("encode", InvalidData("sequence has no frames"));
  std::string audio_path = args.Get("audio");
  const std::string default_audio = args.positionals()[0] + "/audio.wav";
  if (audio_path.empty() && !args.Has("no-audio") && std::filesystem::exists(default_audio))
    audio_path = default_audio;
  std::optional<AudioSource> audio;
  if (!audio_path.empty()) {
    AudioEncoderOptions audio_options;
    Result<int> kbps = args.GetInt("audio-kbps", 6, 510);
    if (!kbps.ok()) return Fail("encode", kbps.status());
    audio_options.bitrate_bps = *kbps * 1000;
    Result<AudioSource> coded = EncodeAudioFile(audio_path, audio_options);
    if (!coded.ok()) return Fail("encode", coded.status());
    audio = std::move(*coded);
  }
  EncodeStats stats;
  const double start = NowSeconds();
  Status status = EncodeToArchive(
      params, *options, sequence->frame_count(), [&](int k) { return sequence->ReadFrame(k); },
      args.Get("output"), &stats, audio ? &*audio : nullptr);
  if (!status.ok()) return Fail("encode", status);
  if (const std::string note =
          QualityShortfallNote(*options, stats.final,
                               params.frame_rate_num / static_cast<double>(params.frame_rate_den));
      !note.empty())
    std::fprintf(stderr, "facecast encode: %s\n", note.c_str());
  const double seconds =
      stats.frames * static_cast<double>(params.frame_rate_den) / params.frame_rate_num;
  const double kbps = (stats.displacement_bytes + stats.texture_bytes + stats.mask_bytes +
                       stats.metadata_bytes + stats.audio_bytes) *
                      8 / seconds / 1000;
  if (args.Has("json")) {
    std::cout << JsonObject()
                     .Add("output", args.Get("output"))
                     .Add("frames", stats.frames)
                     .Add("keyframes", stats.keyframes)
                     .Add("displacement_bytes", stats.displacement_bytes)
                     .Add("texture_bytes", stats.texture_bytes)
                     .Add("mask_bytes", stats.mask_bytes)
                     .Add("metadata_bytes", stats.metadata_bytes)
                     .Add("audio_bytes", stats.audio_bytes)
                     .Add("kbit_per_s", kbps)
                     .Add("max_2s_kbit_per_s",
                          MaxWindowBitRate(stats.frame_bits, stats.frames / seconds, 2) / 1000)
                     .Add("encode_fps", stats.frames / std::max(stats.encode_seconds, 1e-9))
                     .Add("wall_seconds", NowSeconds() - start)
                     .str()
              << "\n";
  } else {
    char audio_note[64] = "";
    if (stats.audio_bytes > 0)
      std::snprintf(audio_note, sizeof(audio_note), ", audio %.1f kbit/s",
                    stats.audio_bytes * 8 / seconds / 1000);
    std::printf(
        "wrote %s: %d frames, %.0f kbit/s (worst 2 s %.0f; displacement %.1f KiB/frame, "
        "texture %.1f KiB/frame%s), encoder %.1f fps\n",
        args.Get("output").c_str(), stats.frames, kbps,
        MaxWindowBitRate(stats.frame_bits, stats.frames / seconds, 2) / 1000,
        stats.displacement_bytes / 1024.0 / stats.frames,
        stats.texture_bytes / 1024.0 / stats.frames, audio_note,
        stats.frames / std::max(stats.encode_seconds, 1e-9));
  }
  return 0;
}

}  // namespace facecast::tools
