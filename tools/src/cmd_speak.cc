// facecast speak: visual speech synthesis (thesis §6.2-6.3) and
// the viseme mode for endpoints.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

#include "args.h"
#include "commands.h"
#include "encoder_flags.h"
#include "facecast/capture/procedural_head.h"
#include "facecast/capture/speech/audio.h"
#include "facecast/capture/speech/espeak.h"
#include "facecast/capture/speech/phonemes.h"
#include "facecast/capture/synthesis/speech_synthesis.h"
#include "facecast/capture/synthesis/viseme_library.h"
#include "pipeline.h"

namespace facecast::tools {
namespace {

// ---------------------------------------------------------------------------------------
// Viseme timelines.

// One viseme token: an id 0..16, a Table 6.1 name ("p,b,m") or a phoneme ("aa").
std::optional<Viseme> ParseViseme(const std::string& token) {
  if (!token.empty() && std::all_of(token.begin(), token.end(), ::isdigit)) {
    const int id = token.size() <= 2 ? std::stoi(token) : 99;
    if (id < kVisemeCount) return static_cast<Viseme>(id);
    return std::nullopt;
  }
  for (int id = 0; id < kVisemeCount; ++id)
    if (VisemeName(static_cast<Viseme>(id)) == token) return static_cast<Viseme>(id);
  return VisemeForPhoneme(token);
}

// "start end viseme" per line (seconds), '#' starts a comment.
Result<VisemeTimeline> ReadVisemeFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) return IoError("cannot open " + path);
  VisemeTimeline timeline;
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (number > 200000) return ResourceExhausted(path + ": more than 200000 lines");
    if (line.size() > 4096)
      return InvalidData(path + ":" + std::to_string(number) + ": line too long");
    const size_t hash = line.find('#');
    if (hash != std::string::npos) line.resize(hash);
    std::istringstream fields(line);
    double start = 0, end = 0;
    std::string token;
    if (!(fields >> start)) continue;  // blank line
    if (!(fields >> end >> token))
      return InvalidData(path + ":" + std::to_string(number) + ": expected 'start end viseme'");
    const std::optional<Viseme> viseme = ParseViseme(token);
    if (!viseme)
      return InvalidData(path + ":" + std::to_string(number) + ": unknown viseme '" + token + "'");
    if (!timeline.empty() && timeline.back().viseme == *viseme &&
        std::abs(timeline.back().end_s - start) < 1e-9) {
      timeline.back().end_s = end;  // merge neighbours of one viseme
      continue;
    }
    timeline.push_back({*viseme, start, end});
  }
  if (timeline.empty()) return InvalidData(path + ": no visemes");
  ProceduralHeadOptions check;
  check.visemes = timeline;
  Status valid = check.Validate();
  if (!valid.ok()) return InvalidData(path + ": " + valid.message());
  return timeline;
}

}  // namespace

// ---------------------------------------------------------------------------------------
int RunSpeak(int argc, char** argv) {
  std::vector<FlagSpec> flags = {
      {"library", "LIB", "viseme library (from facecast eval speech --save-library)", ""},
      {"output", "OUT.mkv", "archive to write (also -o)", ""},
      {"visemes", "FILE",
       "viseme timing: 'start end viseme' per line (s; id 0-16, Table 6.1 "
       "name or phoneme)",
       ""},
      {"transcript", "TEXT", "what the audio says (for forced alignment)", ""},
      {"meshes", "DIR", "also write one mesh per frame into DIR", ""},
      {"format", "FMT", "mesh format with --meshes: ply, obj or drc", "ply"},
      {"crossfade", "", "plain cross-fade instead of flow-aligned blending (baseline)", ""},
      {"audio-kbps", "N", "Opus bit rate of the archive's audio track, kbit/s", "16"},
      {"json", "", "print the figures as JSON", ""}};
  AppendEncoderFlags(&flags);
  Args args("speak", "WAV --library LIB -o OUT.mkv [--visemes FILE] [--meshes DIR]",
            "Synthesises a talking 3D face from speech (thesis 6.2): the viseme timing of the\n"
            "audio drives piecewise-linear weights W(t) (eq. 6.1) between the library's static\n"
            "visemes, blended after flow alignment (eq. 6.2-6.4), 25 frames per second over the\n"
            "audio. The frames go through the codec into OUT.mkv with the audio as its Opus\n"
            "track (--audio-kbps, default 16), in sync; the audio is also written beside it as\n"
            "OUT.wav (16 kHz mono PCM).\n"
            "Viseme timing comes from --visemes FILE, or else from PocketSphinx on the WAV\n"
            "(forced alignment of --transcript TEXT, phone recognition without it; a\n"
            "low-confidence result is reported with its warnings). Exit 1 on bad input\n"
            "(unreadable WAV or library, silent or mismatched audio, timing that does not fit\n"
            "the audio), 2 on usage errors.",
            flags);
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  if (args.positionals().size() != 1 || args.Get("library").empty() || args.Get("output").empty()) {
    std::cerr << "facecast speak: error: expected WAV, --library LIB and -o OUT.mkv (see --help)\n";
    return 2;  // usage error
  }
  Result<EncoderOptions> encoder_options = EncoderOptionsFromArgs(args);
  if (!encoder_options.ok()) return Fail("speak", encoder_options.status());
  std::string wav = args.Get("output");
  if (wav.size() > 4 && wav.substr(wav.size() - 4) == ".mkv") wav.resize(wav.size() - 4);
  wav += ".wav";
  std::error_code same_error;
  if (std::filesystem::exists(wav) &&
      std::filesystem::equivalent(wav, args.positionals()[0], same_error))
    return Fail("speak", InvalidArgument("the audio would be written over the input " + wav +
                                         ": choose another -o name"));
  Result<AudioClip> audio = ReadAudioFile(args.positionals()[0]);
  if (!audio.ok()) return Fail("speak", audio.status().WithContext(args.positionals()[0]));
  if (audio->samples.empty()) return Fail("speak", InvalidData("the audio has no samples"));
  Result<VisemeTimeline> timeline = InvalidArgument("no timing");
  bool low_confidence = false;
  if (!args.Get("visemes").empty()) {
    timeline = ReadVisemeFile(args.Get("visemes"));
  } else {
    Result<PhonemeAnalysis> analysis = AnalyzePhonemes(*audio, args.Get("transcript"));
    if (!analysis.ok()) return Fail("speak", analysis.status().WithContext("phoneme analysis"));
    low_confidence = analysis->low_confidence;
    for (const std::string& w : analysis->warnings)
      std::cerr << "facecast speak: warning: " << w << "\n";
    if (analysis->visemes.empty())
      return Fail("speak", InvalidData("no phonemes found in the audio"));
    timeline = analysis->visemes;
  }
  if (!timeline.ok()) return Fail("speak", timeline.status());
  const double audio_s = audio->DurationSeconds();
  if (timeline->back().end_s > audio_s + 0.5)
    return Fail("speak",
                InvalidData("the viseme timing ends at " + std::to_string(timeline->back().end_s) +
                            " s, after the audio (" + std::to_string(audio_s) +
                            " s): timing and audio do not match"));
  Result<VisemeLibrary> library = LoadVisemeLibrary(args.Get("library"));
  if (!library.ok()) return Fail("speak", library.status());
  SynthesisOptions synthesis_options;
  if (args.Has("crossfade")) synthesis_options.mode = BlendMode::kCrossFade;
  const MapGeometry map = library->map;
  const double range_mm = library->range_mm;
  const Ellipsoid ellipsoid = library->ellipsoid;
  const int texture_width = library->texture_width, texture_height = library->texture_height;
  Result<VisemeSynthesiser> synthesiser =
      VisemeSynthesiser::Create(std::move(*library), synthesis_options);
  if (!synthesiser.ok()) return Fail("speak", synthesiser.status());
  const int count = synthesiser->FrameCount(*timeline);
  Result<MeshFormat> format = ParseMeshFormat(args.Get("format"));
  if (!format.ok()) return Fail("speak", format.status());
  const std::string mesh_dir = args.Get("meshes");
  if (!mesh_dir.empty()) {
    std::error_code error;
    std::filesystem::create_directories(mesh_dir, error);
    if (error) return Fail("speak", IoError("cannot create " + mesh_dir + ": " + error.message()));
  }

  StreamParams params;
  params.map = map;
  params.range_mm = range_mm;
  params.texture_width = texture_width;
  params.texture_height = texture_height;
  params.frame_rate_num = 25;
  // The audio track: the clip up to half a second past the last frame (the frames span the
  // viseme middles t_0..t_{n-1}; what lies beyond is trailing silence).
  AudioEncoderOptions audio_options;
  Result<int> audio_kbps = args.GetInt("audio-kbps", 6, 510);
  if (!audio_kbps.ok()) return Fail("speak", audio_kbps.status());
  audio_options.bitrate_bps = *audio_kbps * 1000;
  const size_t audio_samples = std::min(
      audio->samples.size(), static_cast<size_t>((count / 25.0 + 0.5) * audio->sample_rate_hz));
  AudioSource audio_track;
  Result<std::vector<AudioPacket>> audio_packets =
      EncodeAudioClip(audio->samples.data(), audio_samples, audio->sample_rate_hz, 1, audio_options,
                      &audio_track.track);
  if (!audio_packets.ok()) return Fail("speak", audio_packets.status().WithContext("audio track"));
  audio_track.packets = std::move(*audio_packets);
  EncodeStats stats;
  const double start = NowSeconds();
  double synth_cpu = 0;
  const DisplacementQuantiser quantiser(range_mm);
  int meshes = 0;
  Progress progress("speak", count);
  Status status = EncodeToArchive(
      params, *encoder_options, count,
      [&](int k) -> Result<EllipsoidFrame> {
        const double cpu = ThreadCpuSeconds();
        Result<EllipsoidFrame> frame =
            synthesiser->Frame(*timeline, static_cast<uint32_t>(k), ellipsoid, Pose{});
        synth_cpu += ThreadCpuSeconds() - cpu;
        if (!frame.ok()) return frame.status();
        if (!mesh_dir.empty()) {
          Result<Mesh> mesh = TriangulateFrame(*frame, map, quantiser, TriangulationOptions{});
          if (!mesh.ok()) return mesh.status();
          FACECAST_RETURN_IF_ERROR(WriteMesh(
              mesh_dir + "/" + FrameFileName("frame", k, MeshExtension(*format)), *format, *mesh));
          ++meshes;
        }
        progress.Update(k + 1);
        return frame;
      },
      args.Get("output"), &stats, &audio_track);
  progress.Finish();
  if (!status.ok()) return Fail("speak", status);
  Result<AudioClip> speech = ResampleAudio(*audio, kSpeechSampleRateHz);
  if (!speech.ok()) return Fail("speak", speech.status());
  status = WriteWav(wav, *speech);
  if (!status.ok()) return Fail("speak", status);
  const double seconds = count / 25.0;
  const double kbps = (stats.displacement_bytes + stats.texture_bytes + stats.mask_bytes +
                       stats.metadata_bytes + stats.audio_bytes) *
                      8 / seconds / 1000;
  if (args.Has("json")) {
    std::cout << JsonObject()
                     .Add("output", args.Get("output"))
                     .Add("audio", wav)
                     .Add("audio_kbit_per_s", stats.audio_bytes * 8 / seconds / 1000)
                     .Add("frames", count)
                     .Add("visemes", static_cast<int64_t>(timeline->size()))
                     .Add("audio_seconds", audio_s)
                     .Add("kbit_per_s", kbps)
                     .Add("synthesis_fps", count / std::max(synth_cpu, 1e-9))
                     .Add("library_fallbacks", synthesiser->fallbacks())
                     .Add("timing", args.Get("visemes").empty() ? "pocketsphinx" : "file")
                     .Add("low_confidence", low_confidence)
                     .Add("meshes", meshes)
                     .Add("wall_seconds", NowSeconds() - start)
                     .str()
              << "\n";
  } else {
    std::printf(
        "wrote %s (%d frames, %.0f kbit/s) and %s; %zu visemes, synthesis %.1f fps%s\n",
        args.Get("output").c_str(), count, kbps, wav.c_str(), timeline->size(),
        count / std::max(synth_cpu, 1e-9),
        synthesiser->fallbacks() ? " (some visemes missing from the library: V_0 used)" : "");
    if (meshes) std::printf("wrote %d meshes to %s\n", meshes, mesh_dir.c_str());
    if (low_confidence) std::printf("warning: the phoneme timing is low-confidence\n");
  }
  return 0;
}

}  // namespace facecast::tools
