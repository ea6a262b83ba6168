// facecast bench filter|alignment: frames per second of the adaptive filter and of the flow
// estimation (thesis §5.2-5.3).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <random>
#include <string>
#include <vector>

#include "analysis_tools.h"
#include "args.h"
#include "commands.h"
#include "facecast/capture/analysis/alignment.h"
#include "facecast/capture/analysis/filtering.h"
#include "facecast/capture/analysis/flow.h"
#include "facecast/capture/procedural_head.h"
#include "pipeline.h"

namespace facecast::tools {
namespace {

int BenchFilterAlign(int argc, char** argv) {
  const std::string which = argc >= 1 ? argv[0] : "";
  Args args("bench " + which, which + " [--json] [options]",
            "Throughput in frames per CPU-second of this process (one thread).\n"
            "filter: the adaptive 4x4x10 filter over a registered procedural-head sequence.\n"
            "alignment: flow estimation between consecutive procedural-head frames (512^2\n"
            "textures, +-20 px exhaustive search): the default options (block matching refined\n"
            "variationally), block matching alone and the thesis settings.",
            {{"json", "", "print JSON", ""},
             {"frames", "N", "frames", "20"},
             {"size", "N", "map size (filter) / texture size (alignment)", "0"}});
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  Result<int> frames = args.GetInt("frames", 2, 1000);
  Result<int> size = args.GetInt("size", 0, 1024);
  if (!frames.ok()) return Fail("bench", frames.status());
  if (!size.ok()) return Fail("bench", size.status());
  ProceduralHeadOptions o;
  if (which == "filter") {
    o.map.width = o.map.height = *size > 0 ? *size : 256;
    ProceduralHead head(o);
    std::vector<DisplacementMap> maps;
    std::mt19937 rng(1);
    for (int t = 0; t < *frames; ++t) {
      maps.push_back(head.GroundTruth(static_cast<uint32_t>(t)));
      AddNoise(&maps.back(), 1.0, 1.5, &rng);
    }
    const double start = ThreadCpuSeconds();
    Result<std::vector<DisplacementMap>> f = FilterSequence(maps, SpatioTemporalFilterOptions());
    const double seconds = ThreadCpuSeconds() - start;
    if (!f.ok()) return Fail("bench filter", f.status());
    const double fps = *frames / std::max(seconds, 1e-9);
    if (args.Has("json"))
      std::cout
          << JsonObject().Add("map_size", o.map.width).Add("frames", *frames).Add("fps", fps).str()
          << "\n";
    else
      std::printf("adaptive filter 4x4x10, %dx%d maps, %d frames: %.1f frames/s\n", o.map.width,
                  o.map.height, *frames, fps);
    return 0;
  }
  if (which != "alignment") return Fail("bench", InvalidArgument("expected filter or alignment"));
  o.texture_width = o.texture_height = *size > 0 ? *size : 512;
  o.map.width = o.map.height = o.texture_width / 2;
  ProceduralHead head(o);
  std::vector<TextureMap> textures;
  std::vector<DisplacementMap> maps;
  for (int t = 0; t < *frames; ++t) {
    DisplacementMap gt;
    EllipsoidFrame frame = head.Frame(static_cast<uint32_t>(t), &gt);
    textures.push_back(std::move(frame.texture));
    maps.push_back(std::move(gt));
  }
  AlignmentOptions thesis;
  thesis.subpixel = false;
  thesis.median_size = 0;
  thesis.refinement = FlowRefinement::kNone;
  AlignmentOptions plain;
  plain.refinement = FlowRefinement::kNone;
  struct Case {
    const char* name;
    AlignmentOptions options;
  };
  const Case cases[] = {{"default (block matching + variational)", AlignmentOptions()},
                        {"block matching + sub-pixel + median 5", plain},
                        {"thesis (integer block matching)", thesis}};
  std::vector<std::string> rows;
  for (const Case& c : cases) {
    const double start = ThreadCpuSeconds();
    for (int t = 1; t < *frames; ++t) {
      Result<FlowField> f =
          EstimateFlow(textures[t], maps[t], textures[t - 1], maps[t - 1], c.options);
      if (!f.ok()) return Fail("bench alignment", f.status());
    }
    const double fps = (*frames - 1) / std::max(ThreadCpuSeconds() - start, 1e-9);
    if (args.Has("json"))
      rows.push_back(JsonObject().Add("options", c.name).Add("flows_per_second", fps).str());
    else
      std::printf("flow estimation %dx%d, %s: %.2f frames/s\n", o.texture_width, o.texture_height,
                  c.name, fps);
  }
  if (args.Has("json"))
    std::cout << JsonObject().Add("texture", o.texture_width).AddRaw("rows", JsonArray(rows)).str()
              << "\n";
  return 0;
}

}  // namespace

int RunBenchFilterAlign(int argc, char** argv) { return BenchFilterAlign(argc, argv); }

}  // namespace facecast::tools
