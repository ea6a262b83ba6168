// facecast eval speech: synthesised against captured speech frames (thesis §6.3, fig. 6.6).
#include <unistd.h>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>

#include "args.h"
#include "commands.h"
#include "encoder_flags.h"
#include "facecast/capture/procedural_head.h"
#include "facecast/capture/speech/audio.h"
#include "facecast/capture/speech/espeak.h"
#include "facecast/capture/speech/phonemes.h"
#include "facecast/capture/synthesis/speech_synthesis.h"
#include "facecast/capture/synthesis/viseme_library.h"
#include "facecast/model/metrics.h"
#include "pipeline.h"
#include "speech_tools.h"

namespace facecast::tools {
namespace {

constexpr const char* kDefaultTestSentence =
    "Hello, would you like a cup of coffee before we go to the big meeting?";

Result<VisemeTimeline> SpeakTimeline(const std::string& text, AudioClip* audio) {
  Result<SpokenText> spoken = SpeakText(text);
  if (!spoken.ok()) return spoken.status().WithContext("espeak-ng");
  if (audio) *audio = spoken->audio;
  VisemeTimeline timeline = VisemesFromPhonemes(spoken->phonemes);
  if (timeline.empty()) return InvalidData("espeak-ng returned no phonemes");
  return timeline;
}

struct FrameError {
  double face_rms_mm = 0;
  double mouth_rms_mm = 0;
  double psnr_db = 0;
  double mouth_psnr_db = 0;
};

FrameError CompareFrame(const DisplacementMap& d, const TextureMap& t,
                        const DisplacementMap& truth_d, const TextureMap& truth_t,
                        const std::vector<uint8_t>& map_mouth,
                        const std::vector<uint8_t>& tex_mouth) {
  double face = 0, mouth = 0;
  int64_t nf = 0, nm = 0;
  for (size_t n = 0; n < d.mask.size(); ++n) {
    if (!d.mask[n] || !truth_d.mask[n]) continue;
    const double e = d.distance_mm[n] - truth_d.distance_mm[n];
    face += e * e;
    ++nf;
    if (map_mouth[n]) {
      mouth += e * e;
      ++nm;
    }
  }
  double tex = 0, tex_mouth_sum = 0;
  int64_t nt = 0, ntm = 0;
  for (size_t n = 0; n < tex_mouth.size(); ++n) {
    for (int c = 0; c < 3; ++c) {
      const double e = static_cast<double>(t.pixels[3 * n + c]) - truth_t.pixels[3 * n + c];
      tex += e * e;
      ++nt;
      if (tex_mouth[n]) {
        tex_mouth_sum += e * e;
        ++ntm;
      }
    }
  }
  return {std::sqrt(face / std::max<int64_t>(nf, 1)), std::sqrt(mouth / std::max<int64_t>(nm, 1)),
          PsnrDb(tex / std::max<int64_t>(nt, 1)),
          PsnrDb(tex_mouth_sum / std::max<int64_t>(ntm, 1))};
}

struct MethodResult {
  std::string name;
  std::vector<FrameError> frames;
  FrameError mean;
  int fallbacks = 0;
};

void Finish(MethodResult* r) {
  FrameError sum;
  for (const FrameError& e : r->frames) {
    sum.face_rms_mm += e.face_rms_mm;
    sum.mouth_rms_mm += e.mouth_rms_mm;
    sum.psnr_db += e.psnr_db;
    sum.mouth_psnr_db += e.mouth_psnr_db;
  }
  const double n = std::max<size_t>(r->frames.size(), 1);
  r->mean = {sum.face_rms_mm / n, sum.mouth_rms_mm / n, sum.psnr_db / n, sum.mouth_psnr_db / n};
}

std::string ErrorJson(const FrameError& e) {
  return JsonObject()
      .Add("face_rms_mm", e.face_rms_mm)
      .Add("mouth_rms_mm", e.mouth_rms_mm)
      .Add("texture_psnr_db", e.psnr_db)
      .Add("mouth_texture_psnr_db", e.mouth_psnr_db)
      .str();
}

// Viseme-mode packets of a performance: per frame k, the visemes that start in
// [k, k + 1) / fps and the head pose of frame k.
std::vector<VisemeStreamPacket> Packetise(const VisemeTimeline& timeline,
                                          const std::vector<Pose>& poses, double fps) {
  std::vector<VisemeStreamPacket> packets(poses.size());
  size_t next = 0;
  for (size_t k = 0; k < poses.size(); ++k) {
    VisemeStreamPacket& p = packets[k];
    p.time_ms = std::llround(k * 1000.0 / fps);
    const double end_s = (k + 1) / fps;
    while (next < timeline.size() && (timeline[next].start_s < end_s || k + 1 == poses.size()))
      p.events.push_back(timeline[next++]);
    p.pose = poses[k];
  }
  return packets;
}

}  // namespace

// ---------------------------------------------------------------------------------------
int RunEvalSpeech(int argc, char** argv) {
  std::vector<FlagSpec> flags = {
      {"text", "TEXT", "the new sentence to synthesise", kDefaultTestSentence},
      {"map-size", "N", "displacement map width and height, px", "128"},
      {"texture-size", "N", "texture width and height, px", "256"},
      {"save-library", "FILE", "also write the trained viseme library", ""},
      {"flow", "NAME", "estimator of F_i,0: dis (OpenCV DIS) or alignment (thesis 5.3)", "dis"},
      {"frames", "", "print the per-frame table (Fig. 6.6 style)", ""},
      {"audio-kbps", "K", "Opus bit rate of the viseme mode's audio, kbit/s", "16"},
      {"json", "", "print the figures as JSON", ""}};
  Args args("eval speech", "[--text TEXT] [--json]",
            "Thesis 6.3: trains a viseme library from the procedural head saying the thesis\n"
            "sentence (espeak-ng timing), synthesises a NEW sentence from its espeak-ng timing,\n"
            "and compares every synthesised frame with the head 'captured' saying it:\n"
            "geometric RMS (mm) over the face and the mouth, texture PSNR (dB), for\n"
            "flow-aligned blending (eq. 6.2-6.4), its literal reading without the inverse\n"
            "mapping, and plain cross-fading. The thesis shows this comparison only as images\n"
            "(Fig. 6.6) and gives no number. Then the viseme mode: the bit rate of library +\n"
            "viseme ids/times + head pose + audio, and the error of frames synthesised from the\n"
            "decoded packets against the full 3D video of the same performance.",
            flags);
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  for (const char* name : {"map-size", "texture-size"}) {
    Result<int> size = args.GetInt(name, 16, 1024);
    if (!size.ok()) return Fail("eval speech", size.status());
  }
  Result<double> audio_kbps = args.GetDouble("audio-kbps", 6, 510);
  if (!audio_kbps.ok()) return Fail("eval speech", audio_kbps.status());
  const double wall_start = NowSeconds();

  // 1. Training: the thesis sentence.
  Result<VisemeTimeline> training = SpeakTimeline(std::string(kThesisSentence), nullptr);
  if (!training.ok()) return Fail("eval speech", training.status());
  const ProceduralHeadOptions base = HeadFor(args, {});
  int training_frames = 0;
  const double train_start = NowSeconds();
  FlowEstimator estimator;
  if (args.Get("flow") == "alignment")
    estimator = AlignmentFlowEstimator(base.range_mm);
  else if (args.Get("flow") != "dis")
    return Fail("eval speech", InvalidArgument("--flow must be dis or alignment"));
  Result<VisemeLibrary> library = TrainLibrary(base, *training, &training_frames, estimator);
  if (!library.ok()) return Fail("eval speech", library.status());
  const double train_seconds = NowSeconds() - train_start;
  Result<std::vector<uint8_t>> library_bytes = EncodeVisemeLibrary(*library);
  if (!library_bytes.ok()) return Fail("eval speech", library_bytes.status());
  if (!args.Get("save-library").empty()) {
    Status saved = SaveVisemeLibrary(args.Get("save-library"), *library);
    if (!saved.ok()) return Fail("eval speech", saved);
  }
  const int library_visemes = static_cast<int>(library->entries.size());

  // 2. The new sentence, "captured" with exact ground truth.
  AudioClip test_audio;
  Result<VisemeTimeline> test = SpeakTimeline(args.Get("text"), &test_audio);
  if (!test.ok()) return Fail("eval speech", test.status());
  const ProceduralHeadOptions test_options = HeadFor(args, *test);
  const ProceduralHead head(test_options);
  const std::vector<uint8_t> map_mouth = ProceduralHead::MouthRegion(
      test_options.map, test_options.map.width, test_options.map.height);
  const std::vector<uint8_t> tex_mouth = ProceduralHead::MouthRegion(
      test_options.map, test_options.texture_width, test_options.texture_height);

  struct Method {
    const char* name;
    BlendMode mode;
    int iterations;
  };
  const Method methods[] = {{"flow-aligned (eq. 6.2-6.4)", BlendMode::kFlowAligned, 2},
                            {"flow-aligned, literal (no inverse)", BlendMode::kFlowAligned, 0},
                            {"cross-fade (no flow)", BlendMode::kCrossFade, 0}};
  std::vector<MethodResult> results;
  std::vector<VisemeSynthesiser> synthesisers;
  for (const Method& m : methods) {
    SynthesisOptions o;
    o.mode = m.mode;
    o.inverse_iterations = m.iterations;
    Result<VisemeSynthesiser> s = VisemeSynthesiser::Create(*library, o);
    if (!s.ok()) return Fail("eval speech", s.status());
    synthesisers.push_back(std::move(*s));
    results.push_back({m.name, {}, {}, 0});
  }
  const int count = synthesisers[0].FrameCount(*test);
  std::vector<Pose> poses;
  std::vector<DisplacementMap> truth_maps;
  std::vector<TextureMap> truth_textures;
  DisplacementMap d;
  TextureMap t;
  for (int k = 0; k < count; ++k) {
    DisplacementMap truth;
    EllipsoidFrame captured = head.Frame(static_cast<uint32_t>(k), &truth);
    poses.push_back(captured.pose);
    for (size_t m = 0; m < synthesisers.size(); ++m) {
      Status s = synthesisers[m].Synthesise(*test, k / 25.0, &d, &t);
      if (!s.ok()) return Fail("eval speech", s);
      results[m].frames.push_back(
          CompareFrame(d, t, truth, captured.texture, map_mouth, tex_mouth));
    }
    truth_maps.push_back(std::move(truth));
    truth_textures.push_back(std::move(captured.texture));
  }
  for (size_t m = 0; m < results.size(); ++m) {
    results[m].fallbacks = synthesisers[m].fallbacks();
    Finish(&results[m]);
  }

  // 3. Viseme mode: packets, their size, synthesis from the decoded packets.
  const std::vector<VisemeStreamPacket> packets = Packetise(*test, poses, 25.0);
  int64_t packet_bytes = 0;
  VisemeTimeline received;
  std::vector<Pose> received_poses;
  Pose previous_sent, previous_received;
  double pose_error_rad = 0, pose_error_mm = 0;
  for (const VisemeStreamPacket& p : packets) {
    const std::vector<uint8_t> bytes = EncodeVisemePacket(p, previous_sent);
    previous_sent = p.pose;
    packet_bytes += static_cast<int64_t>(bytes.size());
    Result<VisemeStreamPacket> back =
        DecodeVisemePacket(bytes.data(), bytes.size(), previous_received);
    if (!back.ok()) return Fail("eval speech", back.status());
    previous_received = back->pose;
    for (const TimedViseme& v : back->events) received.push_back(v);
    received_poses.push_back(back->pose);
    pose_error_rad =
        std::max(pose_error_rad, (back->pose.rotation - p.pose.rotation).cwiseAbs().maxCoeff());
    pose_error_mm = std::max(
        pose_error_mm, (back->pose.translation_mm - p.pose.translation_mm).cwiseAbs().maxCoeff());
  }
  MethodResult viseme_mode{"viseme mode (decoded packets)", {}, {}, 0};
  {
    Result<VisemeSynthesiser> s = VisemeSynthesiser::Create(*library, {});
    if (!s.ok()) return Fail("eval speech", s.status());
    for (int k = 0; k < count; ++k) {
      Status st = s->Synthesise(received, k / 25.0, &d, &t);
      if (!st.ok()) return Fail("eval speech", st);
      viseme_mode.frames.push_back(
          CompareFrame(d, t, truth_maps[k], truth_textures[k], map_mouth, tex_mouth));
    }
    Finish(&viseme_mode);
  }
  // The full 3D video of the same performance (lossless archive), for its bit rate.
  const std::string video_path = (std::filesystem::temp_directory_path() /
                                  ("facecast-eval-speech-" + std::to_string(::getpid()) + ".mkv"))
                                     .string();
  StreamParams params;
  params.map = test_options.map;
  params.range_mm = test_options.range_mm;
  params.texture_width = test_options.texture_width;
  params.texture_height = test_options.texture_height;
  params.frame_rate_num = 25;
  EncodeStats video;
  Status encoded = EncodeToArchive(
      params, EncoderOptions{}, count,
      [&](int k) -> Result<EllipsoidFrame> { return head.Frame(static_cast<uint32_t>(k)); },
      video_path, &video);
  std::error_code ignored;
  std::filesystem::remove(video_path, ignored);
  if (!encoded.ok()) return Fail("eval speech", encoded);
  const double seconds = count / 25.0;
  const double video_kbps =
      (video.displacement_bytes + video.texture_bytes + video.mask_bytes + video.metadata_bytes) *
      8 / seconds / 1000;
  const double visemes_kbps = packet_bytes * 8 / seconds / 1000;
  // The audio the publisher sends: the test sentence through the Opus encoder, measured.
  AudioEncoderOptions opus;
  opus.bitrate_bps = static_cast<int>(*audio_kbps * 1000);
  Result<std::vector<AudioPacket>> opus_packets =
      EncodeAudioClip(test_audio.samples.data(), test_audio.samples.size(),
                      test_audio.sample_rate_hz, 1, opus, nullptr);
  if (!opus_packets.ok()) return Fail("eval speech", opus_packets.status().WithContext("Opus"));
  double opus_bytes = 0;
  for (const AudioPacket& p : *opus_packets) opus_bytes += static_cast<double>(p.data.size());
  const double measured_audio_kbps = opus_bytes * 8 / test_audio.DurationSeconds() / 1000;
  const double total_kbps = visemes_kbps + measured_audio_kbps;

  if (args.Has("json")) {
    std::vector<std::string> rows;
    for (const MethodResult& r : results)
      rows.push_back(JsonObject()
                         .Add("method", r.name)
                         .AddRaw("mean", ErrorJson(r.mean))
                         .Add("fallbacks", r.fallbacks)
                         .str());
    JsonObject json;
    json.Add("training_sentence", std::string(kThesisSentence))
        .Add("training_visemes", static_cast<int64_t>(training->size()))
        .Add("training_frames", training_frames)
        .Add("library_visemes", library_visemes)
        .Add("flow_estimator", args.Get("flow"))
        .Add("library_bytes", static_cast<int64_t>(library_bytes->size()))
        .Add("test_sentence", args.Get("text"))
        .Add("test_visemes", static_cast<int64_t>(test->size()))
        .Add("frames", count)
        .Add("map",
             std::to_string(test_options.map.width) + "x" + std::to_string(test_options.map.height))
        .Add("texture", std::to_string(test_options.texture_width) + "x" +
                            std::to_string(test_options.texture_height))
        .AddRaw("methods", JsonArray(rows))
        .Add("thesis_figure", "none (Fig. 6.6 is a visual comparison)");
    if (args.Has("frames")) {
      std::vector<std::string> per_frame;
      for (int k = 0; k < count; ++k)
        per_frame.push_back(JsonObject()
                                .Add("frame", k)
                                .AddRaw("flow", ErrorJson(results[0].frames[k]))
                                .AddRaw("crossfade", ErrorJson(results[2].frames[k]))
                                .str());
      json.AddRaw("per_frame", JsonArray(per_frame));
    }
    json.AddRaw("viseme_mode",
                JsonObject()
                    .Add("library_bytes", static_cast<int64_t>(library_bytes->size()))
                    .Add("visemes_pose_kbit_per_s", visemes_kbps)
                    .Add("audio_kbit_per_s", measured_audio_kbps)
                    .Add("audio_target_kbit_per_s", *audio_kbps)
                    .Add("audio_measured", false)
                    .Add("total_kbit_per_s", total_kbps)
                    .Add("target_kbit_per_s", 32.0)
                    .Add("max_pose_error_rad", pose_error_rad)
                    .Add("max_pose_error_mm", pose_error_mm)
                    .AddRaw("error_vs_full_video", ErrorJson(viseme_mode.mean))
                    .Add("full_video_kbit_per_s", video_kbps)
                    .str())
        .Add("wall_seconds", NowSeconds() - wall_start);
    std::cout << json.str() << "\n";
    return 0;
  }
  std::printf("facecast eval speech (thesis 6.3)\n");
  std::printf(
      "  training: thesis sentence, %zu visemes (espeak-ng timing), %d frames, library of "
      "%d/17 visemes, flow %s, %.1f s\n",
      training->size(), training_frames, library_visemes, args.Get("flow").c_str(), train_seconds);
  std::printf("  test: \"%s\", %zu visemes, %d frames at 25 fps, map %dx%d, texture %dx%d\n",
              args.Get("text").c_str(), test->size(), count, test_options.map.width,
              test_options.map.height, test_options.texture_width, test_options.texture_height);
  std::printf("\n  %-36s %10s %10s %10s %10s\n", "method (mean over frames)", "face mm", "mouth mm",
              "PSNR dB", "mouth dB");
  for (const MethodResult& r : results)
    std::printf("  %-36s %10.3f %10.3f %10.2f %10.2f\n", r.name.c_str(), r.mean.face_rms_mm,
                r.mean.mouth_rms_mm, r.mean.psnr_db, r.mean.mouth_psnr_db);
  std::printf("  thesis (Fig. 6.6): a visual comparison only, no figure given\n");
  if (args.Has("frames")) {
    std::printf("\n  %5s  %-26s  %-26s\n", "frame", "flow: mouth mm / mouth dB",
                "cross-fade: mouth mm / dB");
    for (int k = 0; k < count; ++k) {
      const SynthesisSample s = synthesisers[0].Sample(*test, k / 25.0);
      std::printf("  %5d  %10.3f / %6.2f         %10.3f / %6.2f   %s->%s W=%.2f\n", k,
                  results[0].frames[k].mouth_rms_mm, results[0].frames[k].mouth_psnr_db,
                  results[2].frames[k].mouth_rms_mm, results[2].frames[k].mouth_psnr_db,
                  std::string(VisemeName(s.from)).c_str(), std::string(VisemeName(s.to)).c_str(),
                  s.weight);
    }
  }
  std::printf("\n  viseme mode (beyond the thesis)\n");
  std::printf("    library, sent once        %zu bytes (%.1f KiB)\n", library_bytes->size(),
              library_bytes->size() / 1024.0);
  std::printf("    viseme ids/times + pose   %.2f kbit/s (%lld bytes in %.2f s)\n", visemes_kbps,
              static_cast<long long>(packet_bytes), seconds);
  std::printf("    audio (Opus, measured)    %.1f kbit/s (target %.0f)\n", measured_audio_kbps,
              *audio_kbps);
  std::printf("    total                     %.2f kbit/s (target <= 32)\n", total_kbps);
  std::printf("    full 3D video (lossless)  %.0f kbit/s\n", video_kbps);
  std::printf(
      "    error vs full 3D video    face %.3f mm, mouth %.3f mm, PSNR %.2f dB (mouth %.2f dB)\n",
      viseme_mode.mean.face_rms_mm, viseme_mode.mean.mouth_rms_mm, viseme_mode.mean.psnr_db,
      viseme_mode.mean.mouth_psnr_db);
  std::printf("    pose quantisation         max %.1e rad, %.3f mm\n", pose_error_rad,
              pose_error_mm);
  return 0;
}

}  // namespace facecast::tools
