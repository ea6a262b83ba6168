// facecast stereo: NCC matching of one rectified pair (thesis §3.3.4-3.3.7).
#include <cstdio>
#include <string>
#include <vector>

#include "args.h"
#include "capture_tools.h"
#include "commands.h"
#include "facecast/capture/reconstruction/stereo.h"
#include "facecast/codec/sequence.h"
#include "pipeline.h"

namespace facecast::tools {

int RunStereo(int argc, char** argv) {
  std::vector<FlagSpec> flags = {
      {"min-disp", "A", "smallest disparity searched, px", "1"},
      {"max-disp", "B", "largest disparity searched, px", "64"},
      {"output", "OUT.pfm", "float disparities u_left - u_right, 0 = unknown (also -o)", ""},
      {"score", "FILE.pfm", "also write the NCC score of each match", ""},
  };
  AppendStereoFlags(&flags, /*face_steps=*/false);
  Args args("stereo", "LEFT.png RIGHT.png --min-disp A --max-disp B -o OUT.pfm [options]",
            "Matches a rectified stereo pair (rows are epipolar lines) with the NCC algorithm of\n"
            "thesis §3.3.4-3.3.7: adaptive window (w = 2..6 from the coarse disparity gradient),\n"
            "mutual, ordering and neighbourhood-consistency constraints (t1 = mean + sigma,\n"
            "t2 = mean - sigma of the best scores; t1 bounded below 1 and lowered when it leaves\n"
            "too few seeds, said in the log), sub-pixel parabola. The face-capture steps\n"
            "(silhouette filter, largest connected component) are off here, on in capture.",
            flags);
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  if (args.positionals().size() != 2)
    return Fail("stereo", InvalidArgument("expected LEFT and RIGHT image paths"));
  if (args.Get("output").empty()) return Fail("stereo", InvalidArgument("-o OUT.pfm is required"));
  Status status;
  StereoOptions options = StereoFromArgs(args, &status, /*face_steps=*/false);
  if (!status.ok()) return Fail("stereo", status);
  if (!args.Has("threads")) options.threads = 2;
  Result<GrayImage> left = ReadGray(args.positionals()[0]);
  if (!left.ok()) return Fail("stereo", left.status());
  Result<GrayImage> right = ReadGray(args.positionals()[1]);
  if (!right.ok()) return Fail("stereo", right.status());
  Result<StereoResult> result = MatchStereo(*left, *right, options);
  if (!result.ok()) return Fail("stereo", result.status());
  Status write = WritePfm(args.Get("output"), result->disparity.width, result->disparity.height,
                          result->disparity.values);
  if (!write.ok()) return Fail("stereo", write);
  if (!args.Get("score").empty()) {
    write = WritePfm(args.Get("score"), result->score.width, result->score.height,
                     result->score.values);
    if (!write.ok()) return Fail("stereo", write);
  }
  const StereoStats& s = result->stats;
  if (const std::string note = ThresholdBoundNote(s, options); !note.empty())
    std::printf("%s\n", note.c_str());
  std::printf(
      "stereo: %lld matched px of %dx%d, %.0f ms; best NCC mean %.3f sigma %.3f, t1 %.3f t2 %.3f; "
      "%lld seeds, %lld resolved in %d iterations\n",
      static_cast<long long>(s.valid), left->width, left->height, s.total_ms, s.mean_best,
      s.sigma_best, s.t1, s.t2, static_cast<long long>(s.seeds), static_cast<long long>(s.resolved),
      s.iterations);
  return 0;
}

}  // namespace facecast::tools
