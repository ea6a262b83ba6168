// facecast bench speak: throughput of the visual speech synthesis (thesis §6.2).
#include <algorithm>
#include <cmath>
#include <cstdio>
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
#include "pipeline.h"
#include "speech_tools.h"

namespace facecast::tools {

// ---------------------------------------------------------------------------------------
int RunBenchSpeak(int argc, char** argv) {
  std::vector<FlagSpec> flags = {{"map-size", "N", "displacement map width and height, px", "256"},
                                 {"texture-size", "N", "texture width and height, px", "512"},
                                 {"frames", "N", "frames to synthesise per method", "100"},
                                 {"json", "", "print the figures as JSON", ""}};
  Args args("bench speak", "[--frames N] [--json]",
            "Synthesised frames per second on one core (CPU time of this single-threaded\n"
            "process): flow-aligned blending (eq. 6.2-6.4) against plain cross-fading, with a\n"
            "library trained on a hand-made timeline of all 17 visemes (no espeak-ng needed).\n"
            "Target >= 25 fps; the thesis reports about 1 s per frame (Pentium III 900 MHz).",
            flags);
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  Result<int> map_size = args.GetInt("map-size", 16, 1024);
  Result<int> texture_size = args.GetInt("texture-size", 16, 1024);
  Result<int> frames = args.GetInt("frames", 1, 100000);
  if (!map_size.ok()) return Fail("bench speak", map_size.status());
  if (!texture_size.ok()) return Fail("bench speak", texture_size.status());
  if (!frames.ok()) return Fail("bench speak", frames.status());
  VisemeTimeline training;
  double t = 0;
  training.push_back({Viseme::kSilence, 0, 0.3});
  t = 0.3;
  for (int v = 1; v < kVisemeCount; ++v, t += 0.15)
    training.push_back({static_cast<Viseme>(v), t, t + 0.15});
  training.push_back({Viseme::kSilence, t, t + 0.3});
  const ProceduralHeadOptions base = HeadFor(args, {});
  Result<VisemeLibrary> library = TrainLibrary(base, training, nullptr);
  if (!library.ok()) return Fail("bench speak", library.status());
  // A new timeline: the visemes in another order, 90 ms each.
  VisemeTimeline test;
  for (int k = 0; k < 64; ++k) {
    const auto v = static_cast<Viseme>((k * 7 + 3) % kVisemeCount);
    test.push_back({v, k * 0.09, (k + 1) * 0.09});
  }
  struct Row {
    std::string name;
    double fps;
  };
  std::vector<Row> rows;
  const struct {
    const char* name;
    BlendMode mode;
    int iterations;
  } methods[] = {{"flow-aligned", BlendMode::kFlowAligned, 2},
                 {"flow-aligned literal", BlendMode::kFlowAligned, 0},
                 {"cross-fade", BlendMode::kCrossFade, 0}};
  DisplacementMap d;
  TextureMap tex;
  for (const auto& m : methods) {
    SynthesisOptions o;
    o.mode = m.mode;
    o.inverse_iterations = m.iterations;
    Result<VisemeSynthesiser> s = VisemeSynthesiser::Create(*library, o);
    if (!s.ok()) return Fail("bench speak", s.status());
    const double cpu = ThreadCpuSeconds();
    for (int k = 0; k < *frames; ++k) {
      Status st = s->Synthesise(test, std::fmod(k / 25.0, test.back().end_s), &d, &tex);
      if (!st.ok()) return Fail("bench speak", st);
    }
    rows.push_back({m.name, *frames / std::max(ThreadCpuSeconds() - cpu, 1e-9)});
  }
  if (args.Has("json")) {
    std::vector<std::string> items;
    for (const Row& r : rows)
      items.push_back(JsonObject().Add("method", r.name).Add("fps", r.fps).str());
    std::cout << JsonObject()
                     .Add("map", std::to_string(*map_size))
                     .Add("texture", std::to_string(*texture_size))
                     .Add("frames", *frames)
                     .AddRaw("methods", JsonArray(items))
                     .Add("target_fps", 25.0)
                     .Add("thesis_fps", 1.0)
                     .str()
              << "\n";
    return 0;
  }
  std::printf("facecast bench speak: map %dx%d, texture %dx%d, %d frames, one core (CPU time)\n",
              *map_size, *map_size, *texture_size, *texture_size, *frames);
  for (const Row& r : rows)
    std::printf("  %-22s %8.1f fps (%.1f ms/frame)\n", r.name.c_str(), r.fps, 1000 / r.fps);
  std::printf("  target >= 25 fps; thesis about 1 fps (1 s per frame, Pentium III 900 MHz)\n");
  return 0;
}

}  // namespace facecast::tools
