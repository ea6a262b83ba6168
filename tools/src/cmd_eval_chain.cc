// facecast eval chain: the mission's data path on the simulated rig, capture -> lossy coding ->
// decoding -> mesh, every stage against the simulator's ground truth (facecast/eval/chain.h).
#include <cstdio>
#include <iostream>
#include <string>

#include "args.h"
#include "capture_tools.h"
#include "commands.h"
#include "encoder_flags.h"
#include "facecast/eval/chain.h"

namespace facecast::tools {

int RunEvalChain(int argc, char** argv) {
  const eval::ChainOptions defaults;
  std::vector<FlagSpec> flags = {
      {"source", "SCENE", "head (procedural, in motion), plane, sphere, or a PLY/OBJ face mesh",
       defaults.source},
      {"frames", "N", "frames to capture (1..250)", std::to_string(defaults.frames)},
      {"map", "N", "displacement map N x N (texture 2N x 2N)", std::to_string(defaults.map_size)},
      {"scale", "S", "rig image scale (1 = 768x576)", "1"},
      {"threads", "N", "reconstruction threads", std::to_string(defaults.threads)},
      {"bitrate", "RATE", "total target bit rate of the low-rate profile, e.g. 300k", "300k"},
      {"preset", "NAME", "x264 speed preset", defaults.encoder.preset},
      {"gop", "N", "frames from one keyframe to the next",
       std::to_string(defaults.encoder.gop_size)},
      {"dump", "DIR", "write frame 0's true, captured and decoded texture maps here (PNG)", ""},
      {"json", "", "print the figures as one JSON object", ""},
  };
  Args args("eval chain", "[--source head|FILE.ply] [--frames N] [--bitrate R] [--json]",
            "The whole chain on the simulated three-unit rig: the scene is filmed, reconstructed\n"
            "by a CaptureSession with the defaults `facecast capture` ships, coded with the\n"
            "low-rate profile (lossy x264, closed-loop rate control at --bitrate), decoded and\n"
            "triangulated. Both the lossless capture and the decoded stream are measured against\n"
            "the simulator's ground truth (the scene mesh the rig rendered): surface RMS of the\n"
            "mesh vertices, texture PSNR against the true surface colour on the same map pixels,\n"
            "dark holes in the texture inside the valid region, and the rate (total and worst\n"
            "2 s window). Targets (issue 15, 300k on 25 frames): rate <= 1.05 R; surface <=\n"
            "max(1.1 capture, capture + 0.05 mm) and <= 0.5 mm; PSNR within 1 dB of the\n"
            "capture's; holes <= 0.5 %. Exit status 0 when the chain ran (also when a target\n"
            "is missed: the report says PASS or FAIL per figure).",
            flags);
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  eval::ChainOptions options;
  options.source = args.Get("source");
  Result<int> frames = args.GetInt("frames", 1, 250);
  if (!frames.ok()) return Fail("eval chain", frames.status());
  Result<int> map = args.GetInt("map", 16, 1024);
  if (!map.ok()) return Fail("eval chain", map.status());
  Result<double> scale = args.GetDouble("scale", 0.1, 2);
  if (!scale.ok()) return Fail("eval chain", scale.status());
  Result<int> threads = args.GetInt("threads", 1, 64);
  if (!threads.ok()) return Fail("eval chain", threads.status());
  Result<int64_t> rate = ParseBitRate(args.Get("bitrate"));
  if (!rate.ok()) return Fail("eval chain", rate.status().WithContext("--bitrate"));
  Result<int> gop = args.GetInt("gop", 1, 10000);
  if (!gop.ok()) return Fail("eval chain", gop.status());
  options.frames = *frames;
  options.map_size = *map;
  options.rig_scale = *scale;
  options.threads = *threads;
  options.encoder = LowRateProfile(*rate);
  options.encoder.preset = args.Get("preset");
  options.encoder.gop_size = *gop;
  options.dump_dir = args.Get("dump");
  if (!options.dump_dir.empty()) {
    if (Status made = MakeDirectories(options.dump_dir); !made.ok())
      return Fail("eval chain", made);
  }
  if (Status valid = options.Validate(); !valid.ok()) return Fail("eval chain", valid);
  Progress progress("eval chain: capture", options.frames);
  Result<eval::Report> report = eval::EvaluateChain(options, [&](int k) { progress.Update(k); });
  progress.Finish();
  if (!report.ok()) return Fail("eval chain", report.status());
  if (args.Has("json"))
    std::cout << report->Json() << "\n";
  else
    std::cout << report->Text();
  return 0;
}

}  // namespace facecast::tools
