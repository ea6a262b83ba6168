// facecast synth: writes a procedural talking-head sequence with ground truth.
#include <iostream>

#include "args.h"
#include "commands.h"
#include "facecast/capture/procedural_head.h"
#include "facecast/codec/sequence.h"
#include "head_options.h"

namespace facecast::tools {

int RunSynth(int argc, char** argv) {
  std::vector<FlagSpec> flags = {
      {"frames", "N", "number of frames", "100"},
      {"output", "SEQ", "sequence folder to create (also -o)", ""},
  };
  AppendHeadFlags(&flags);
  Args args("synth", "--frames N -o SEQ [options]",
            "Synthesises the procedural talking head (thesis-style rigid motion of at most 5 deg\n"
            "and 15 mm per frame, mouth opening and closing) as a sequence folder: packed\n"
            "24-bit displacement PNGs, texture PNGs, exact ground-truth maps (PFM, mm) and a\n"
            "manifest (sequence.txt).",
            flags);
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  if (args.Get("output").empty()) return Fail("synth", InvalidArgument("-o SEQ is required"));
  Result<int> frames = args.GetInt("frames", 1, 100000);
  if (!frames.ok()) return Fail("synth", frames.status());
  Result<ProceduralHeadOptions> options = HeadOptionsFromArgs(args);
  if (!options.ok()) return Fail("synth", options.status());
  ProceduralHead head(*options);
  SequenceInfo info;
  info.map = options->map;
  info.range_mm = options->range_mm;
  info.texture_width = options->texture_width;
  info.texture_height = options->texture_height;
  info.frame_rate_num = static_cast<int>(options->frame_rate);
  info.source = "procedural head, seed " + std::to_string(options->seed);
  Result<SequenceWriter> writer = SequenceWriter::Create(args.Get("output"), info);
  if (!writer.ok()) return Fail("synth", writer.status());
  Progress progress("synth", *frames);
  for (int k = 0; k < *frames; ++k) {
    DisplacementMap truth;
    EllipsoidFrame frame = head.Frame(static_cast<uint32_t>(k), &truth);
    Status status = writer->Append(frame, &truth);
    if (!status.ok()) return Fail("synth", status);
    progress.Update(k + 1);
  }
  progress.Finish();
  Status status = writer->Finish();
  if (!status.ok()) return Fail("synth", status);
  std::cout << "wrote " << *frames << " frames to " << args.Get("output") << "\n";
  return 0;
}

}  // namespace facecast::tools
