// facecast bench rig|stereo: rig simulator and reconstruction speed, and the NCC matcher
// against OpenCV's on the simulated rig.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Dense>

#include "args.h"
#include "capture_tools.h"
#include "commands.h"
#include "facecast/capture/procedural_head.h"
#include "facecast/capture/reconstruction/calibration.h"
#include "facecast/capture/reconstruction/reconstruction.h"
#include "facecast/capture/reconstruction/rig.h"
#include "facecast/capture/reconstruction/stereo.h"
#include "facecast/codec/sequence.h"
#include "facecast/model/image_io.h"
#include "pipeline.h"

namespace facecast::tools {
namespace {

// CPU seconds of the whole process (all threads): benchmark figures on a shared machine.
double CpuSeconds() {
  timespec t;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return t.tv_sec + 1e-9 * t.tv_nsec;
}

// Bad-pixel rate (|error| > 1 px), RMS of the inliers and coverage against ground truth.
struct DisparityScore {
  double coverage = 0, bad = 0, rms = 0;
};
DisparityScore ScoreDisparity(const FloatImage& d, const FloatImage& gt_depth,
                              const Rectification& rect) {
  int64_t truth = 0, matched = 0, bad = 0;
  double s = 0;
  for (size_t k = 0; k < d.values.size(); ++k) {
    if (gt_depth.values[k] <= 0) continue;
    ++truth;
    if (d.values[k] <= 0) continue;
    ++matched;
    const double e = d.values[k] - rect.DisparityAtDepth(gt_depth.values[k]);
    if (std::abs(e) > 1)
      ++bad;
    else
      s += e * e;
  }
  DisparityScore score;
  score.coverage = truth ? 100.0 * matched / truth : 0;
  score.bad = matched ? 100.0 * bad / matched : 0;
  score.rms = matched > bad ? std::sqrt(s / (matched - bad)) : 0;
  return score;
}

// A ground-truth disparity map: PFM in px (0 or infinite = unknown) or a grey PNG whose value
// divided by `scale` is the disparity (0 = unknown, the Middlebury convention).
Result<FloatImage> ReadTruth(const std::string& path, double scale) {
  const bool pfm = path.size() > 4 && (path.substr(path.size() - 4) == ".pfm" ||
                                       path.substr(path.size() - 4) == ".PFM");
  if (pfm) {
    int w = 0, h = 0;
    Result<std::vector<float>> values = ReadPfm(path, &w, &h);
    if (!values.ok()) return values.status();
    FloatImage truth(w, h);
    truth.values = std::move(*values);
    for (float& v : truth.values)
      if (!std::isfinite(v) || v < 0) v = 0;
    return truth;
  }
  Result<GrayImage> grey = ReadGray(path);
  if (!grey.ok()) return grey.status();
  FloatImage truth(grey->width, grey->height);
  for (size_t k = 0; k < truth.values.size(); ++k)
    truth.values[k] = static_cast<float>(grey->pixels[k] / scale);
  return truth;
}

// bench stereo --left L --right R: ours against StereoSGBM on any rectified pair.
int BenchStereoPair(const Args& args) {
  Result<GrayImage> l = ReadGray(args.Get("left"));
  if (!l.ok()) return Fail("bench", l.status());
  Result<GrayImage> r = ReadGray(args.Get("right"));
  if (!r.ok()) return Fail("bench", r.status());
  if (l->width != r->width || l->height != r->height)
    return Fail("bench", InvalidArgument("left and right images differ in size"));
  FloatImage truth;
  if (!args.Get("truth").empty()) {
    Result<double> scale = args.GetDouble("truth-scale", 1e-3, 1e3);
    if (!scale.ok()) return Fail("bench", scale.status());
    Result<FloatImage> t = ReadTruth(args.Get("truth"), *scale);
    if (!t.ok()) return Fail("bench", t.status());
    if (t->width != l->width || t->height != l->height)
      return Fail("bench", InvalidArgument("truth and images differ in size"));
    truth = std::move(*t);
  }
  Result<int> factor = args.GetInt("downscale", 1, 16);
  if (!factor.ok()) return Fail("bench", factor.status());
  if (*factor > 1) {
    *l = DownscaleImage(*l, *factor);
    *r = DownscaleImage(*r, *factor);
    if (!truth.values.empty()) truth = DownscaleDisparity(truth, *factor);
  }
  Status status;
  StereoOptions o = StereoFromArgs(args, &status, /*face_steps=*/false);
  if (!status.ok()) return Fail("bench", status);
  Result<int> lo = args.GetInt("min-disparity", 0, 4000);
  if (!lo.ok()) return Fail("bench", lo.status());
  Result<int> hi = args.GetInt("max-disparity", *lo + 2, 4000);
  if (!hi.ok()) return Fail("bench", hi.status());
  o.min_disparity = std::max(1, *lo);
  o.max_disparity = *hi;
  if (!args.Has("threads")) o.threads = 1;
  if (Status v = o.Validate(); !v.ok()) return Fail("bench", v);
  Result<int> repeat = args.GetInt("repeat", 1, 100);
  if (!repeat.ok()) return Fail("bench", repeat.status());
  std::printf("bench stereo: %s | %s, %dx%d, disparities %d..%d, %d thread(s)%s\n",
              args.Get("left").c_str(), args.Get("right").c_str(), l->width, l->height,
              o.min_disparity, o.max_disparity, o.threads,
              truth.values.empty() ? ", no truth" : "");
  std::printf("%-26s %9s %9s %8s %8s %8s %8s %8s\n", "matcher", "CPU ms", "density%", "bad1%",
              "bad2%", "bad4%", "bad2m%", "rms px");
  std::vector<std::string> rows;
  auto report = [&](const std::string& name, double ms, const FloatImage& d) {
    const DisparityComparison c = CompareDisparities(d, truth);
    if (truth.values.empty()) {
      std::printf("%-26s %9.1f %9.1f\n", name.c_str(), ms, c.density_percent);
    } else {
      std::printf("%-26s %9.1f %9.1f %8.2f %8.2f %8.2f %8.2f %8.3f\n", name.c_str(), ms,
                  c.density_percent, c.bad_percent[0], c.bad_percent[1], c.bad_percent[2],
                  c.bad_matched_percent[1], c.rms_px);
    }
    JsonObject row;
    row.Add("matcher", name).Add("ms", ms).Add("density_percent", c.density_percent);
    if (!truth.values.empty())
      row.Add("bad1_percent", c.bad_percent[0])
          .Add("bad2_percent", c.bad_percent[1])
          .Add("bad4_percent", c.bad_percent[2])
          .Add("bad2_matched_percent", c.bad_matched_percent[1])
          .Add("rms_px", c.rms_px);
    rows.push_back(row.str());
  };
  double best_ms = 1e30;
  Result<StereoResult> res = InvalidArgument("not run");
  for (int k = 0; k < *repeat; ++k) {
    const double t0 = CpuSeconds();
    res = MatchStereo(*l, *r, o);
    if (!res.ok()) return Fail("bench", res.status());
    best_ms = std::min(best_ms, 1000 * (CpuSeconds() - t0));
  }
  report("ncc (facecast stereo)", best_ms, res->disparity);
  const StereoStats& st = res->stats;
  std::printf("  best NCC mean %.3f sigma %.3f, t1 %.3f t2 %.3f, %lld seeds of %lld candidates\n",
              st.mean_best, st.sigma_best, st.t1, st.t2, static_cast<long long>(st.seeds),
              static_cast<long long>(st.candidates));
  std::printf(
      "  thesis Table 3.2 (its rig, a face, w = 1..7): best NCC mean 0.549-0.822, t1 "
      "0.882-0.983\n");
  if (const std::string note = ThresholdBoundNote(st, o); !note.empty())
    std::printf("  %s\n", note.c_str());
  if (!args.Get("output").empty()) {
    if (Status w = WritePfm(args.Get("output"), res->disparity.width, res->disparity.height,
                            res->disparity.values);
        !w.ok())
      return Fail("bench", w);
  }
  best_ms = 1e30;
  Result<FloatImage> sgbm = InvalidArgument("not run");
  for (int k = 0; k < *repeat; ++k) {
    const double t0 = CpuSeconds();
    sgbm = MatchStereoOpenCv(*l, *r, o.min_disparity, o.max_disparity, OpenCvStereo::kSgbm, 5);
    if (!sgbm.ok()) return Fail("bench", sgbm.status());
    best_ms = std::min(best_ms, 1000 * (CpuSeconds() - t0));
  }
  report("opencv StereoSGBM (5x5)", best_ms, *sgbm);
  if (!truth.values.empty())
    std::printf(
        "  bad N%%: truth pixels off by > N px, unmatched counted as bad; bad2m%%: among "
        "the matched ones\n");
  if (args.Has("json")) std::cout << JsonObject().AddRaw("matchers", JsonArray(rows)).str() << "\n";
  return 0;
}

int BenchStereo(int argc, char** argv) {
  std::vector<FlagSpec> flags = {
      {"left", "L.png", "a rectified left image (any pair; instead of the simulated rig)", ""},
      {"right", "R.png", "its right image", ""},
      {"truth", "T.pfm|T.png",
       "ground-truth disparity of the left image (PFM px, or PNG value / --truth-scale; 0 = "
       "unknown)",
       ""},
      {"truth-scale", "S", "PNG truth: disparity = value / S", "1"},
      {"min-disparity", "A", "--left/--right: smallest disparity searched, px", "1"},
      {"max-disparity", "N", "--left/--right: largest disparity searched, px", "64"},
      {"output", "OUT.pfm", "--left/--right: write our disparity map", ""},
      {"downscale", "F",
       "--left/--right: box-downscale the pair and the truth by F first (disparities / F)", "1"},
      {"scale", "S", "rig image scale (1 = 768x576)", "1"},
      {"source", "SCENE", "head, plane, sphere or a PLY mesh", "head"},
      {"dump", "DIR",
       "also write the rectified pair (left.png, right.png) and the ground-truth disparity "
       "(truth.pfm)",
       ""},
      {"repeat", "N", "time every matcher as the fastest of N runs", "3"},
      {"json", "", "print JSON", ""},
  };
  AppendStereoFlags(&flags);
  Args args(
      "bench stereo", "[options]",
      "On the rectified IR pairs of the simulated rig (middle unit), the NCC matcher (full\n"
      "range and guided) against OpenCV StereoBM and StereoSGBM on the same pair and range:\n"
      "milliseconds, coverage of the ground-truth pixels, bad-pixel rate (> 1 px) and RMS of\n"
      "the remaining pixels. With --left/--right [--truth]: any rectified pair, ours\n"
      "(face-capture steps off) against StereoSGBM: density, bad > 1/2/4 px, CPU time.",
      flags);
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  if (args.Has("left") != args.Has("right"))
    return Fail("bench", InvalidArgument("--left and --right go together"));
  if (args.Has("left")) return BenchStereoPair(args);
  Result<double> scale = args.GetDouble("scale", 0.1, 2);
  if (!scale.ok()) return Fail("bench", scale.status());
  RigOptions rig_options;
  rig_options.scale = *scale;
  Result<Scene> scene = MakeScene(rig_options, ReconstructionOptions());
  if (!scene.ok()) return Fail("bench", scene.status());
  ProceduralHead head{ProceduralHeadOptions()};
  Result<TriangleMesh> mesh = SceneMesh(args.Get("source"), head, 0);
  if (!mesh.ok()) return Fail("bench", mesh.status());
  Result<RigFrame> images = scene->rig->Render(*mesh);
  if (!images.ok()) return Fail("bench", images.status());
  const int u = static_cast<int>(images->units.size()) / 2;
  const Rectification& rect = scene->reconstructor->rectifications()[u];
  const GrayImage l = rect.RectifyLeft(images->units[u].left),
                  r = rect.RectifyRight(images->units[u].right);
  Result<FloatImage> gt = scene->rig->RenderDepth(*mesh, rect.rectified_left);
  if (!gt.ok()) return Fail("bench", gt.status());
  const int lo = std::max(1, static_cast<int>(std::floor(rect.DisparityAtDepth(950))));
  const int hi = static_cast<int>(std::ceil(rect.DisparityAtDepth(450)));
  Status status;
  StereoOptions base = StereoFromArgs(args, &status);
  if (!status.ok()) return Fail("bench", status);
  base.min_disparity = lo;
  base.max_disparity = hi;
  if (!args.Has("threads")) base.threads = 1;
  if (!args.Get("dump").empty()) {
    const std::string dir = args.Get("dump");
    if (Status s = MakeDirectories(dir); !s.ok()) return Fail("bench", s);
    std::vector<float> truth(gt->values.size(), 0.0f);
    for (size_t k = 0; k < truth.size(); ++k)
      if (gt->values[k] > 0) truth[k] = static_cast<float>(rect.DisparityAtDepth(gt->values[k]));
    Status s = WriteGray(dir + "/left.png", l);
    if (s.ok()) s = WriteGray(dir + "/right.png", r);
    if (s.ok()) s = WritePfm(dir + "/truth.pfm", l.width, l.height, truth);
    if (!s.ok()) return Fail("bench", s);
  }
  std::vector<std::string> rows;
  std::printf("bench stereo: %dx%d rectified pair, disparities %d..%d, %d thread(s)\n", l.width,
              l.height, lo, hi, base.threads);
  std::printf("%-28s %9s %9s %8s %9s\n", "matcher", "CPU ms", "cover %", "bad %", "rms px");
  auto report = [&](const std::string& name, double ms, const FloatImage& d) {
    const DisparityScore s = ScoreDisparity(d, *gt, rect);
    std::printf("%-28s %9.1f %9.1f %8.2f %9.3f\n", name.c_str(), ms, s.coverage, s.bad, s.rms);
    rows.push_back(JsonObject()
                       .Add("matcher", name)
                       .Add("ms", ms)
                       .Add("coverage_percent", s.coverage)
                       .Add("bad_percent", s.bad)
                       .Add("rms_px", s.rms)
                       .str());
  };
  Result<int> repeat = args.GetInt("repeat", 1, 100);
  if (!repeat.ok()) return Fail("bench", repeat.status());
  for (int guided : {0, 6}) {
    StereoOptions o = base;
    if (!args.Has("guided"))
      o.guided_radius = guided;
    else if (guided)
      continue;
    double best_ms = 1e30;
    Result<StereoResult> res = InvalidArgument("not run");
    for (int k = 0; k < *repeat; ++k) {
      const double t0 = CpuSeconds();
      res = MatchStereo(l, r, o);
      if (!res.ok()) return Fail("bench", res.status());
      best_ms = std::min(best_ms, 1000 * (CpuSeconds() - t0));
    }
    report(o.guided_radius ? "ncc (guided +-" + std::to_string(o.guided_radius) + ")"
                           : "ncc (full range, thesis)",
           best_ms, res->disparity);
    const StereoStats& st = res->stats;
    std::printf("  stages ms: coarse %.1f, dense %.1f, consistency %.1f, post %.1f\n", st.coarse_ms,
                st.dense_ms, st.consistency_ms, st.post_ms);
    std::printf(
        "  best NCC mean %.3f sigma %.3f, t1 %.3f t2 %.3f, %lld seeds of %lld candidates%s\n",
        st.mean_best, st.sigma_best, st.t1, st.t2, static_cast<long long>(st.seeds),
        static_cast<long long>(st.candidates),
        st.t1_capped || st.t1_lowered ? "" : " (no t1 bound applied)");
    if (const std::string note = ThresholdBoundNote(st, o); !note.empty())
      std::printf("  %s\n", note.c_str());
  }
  for (int kind = 0; kind < 2; ++kind) {
    double best_ms = 1e30;
    Result<FloatImage> d = InvalidArgument("not run");
    for (int k = 0; k < *repeat; ++k) {
      const double t0 = CpuSeconds();
      d = MatchStereoOpenCv(l, r, lo, hi, kind ? OpenCvStereo::kSgbm : OpenCvStereo::kBlockMatching,
                            kind ? 5 : 11);
      if (!d.ok()) return Fail("bench", d.status());
      best_ms = std::min(best_ms, 1000 * (CpuSeconds() - t0));
    }
    report(kind ? "opencv StereoSGBM (5x5)" : "opencv StereoBM (11x11)", best_ms, *d);
  }
  if (args.Has("json")) std::cout << JsonObject().AddRaw("matchers", JsonArray(rows)).str() << "\n";
  return 0;
}

// Per-stage CPU ms of one frame (summed over units and threads).
struct StageCpu {
  double rectify = 0, stereo = 0, coarse = 0, dense = 0, consistency = 0, post = 0, refine = 0,
         triangulate = 0, map = 0, fuse = 0, holes = 0, texture = 0;
  void Add(const ReconstructionStats& s) {
    rectify += s.rectify_cpu_ms;
    stereo += s.stereo_cpu_ms;
    for (const StereoStats& st : s.stereo) {
      coarse += st.coarse_cpu_ms;
      dense += st.dense_cpu_ms;
      consistency += st.consistency_cpu_ms;
      post += st.post_cpu_ms;
      refine += st.refine_cpu_ms;
    }
    triangulate += s.triangulate_cpu_ms;
    map += s.map_cpu_ms;
    fuse += s.fuse_cpu_ms;
    holes += s.holes_cpu_ms;
    texture += s.texture_cpu_ms;
  }
};

int BenchRig(int argc, char** argv) {
  std::vector<FlagSpec> flags = {
      {"scale", "S", "rig image scale (1 = 768x576)", "1"},
      {"frames", "N", "frames to time (rendered once, reconstructed per pass)", "3"},
      {"threads", "LIST",
       "thread counts to time, comma separated (units, mapping, hole filling and texture "
       "run on a pool of this size)",
       "1,2"},
      {"repeat", "N", "passes over the frames per thread count; the fastest pass is reported", "3"},
      {"guided", "R", "stereo dense search +-R px around the coarse pass (0 = full range, thesis)",
       "6"},
      {"skip-eval", "",
       "accepted for compatibility; the evaluations are in `facecast eval capture`", ""},
      {"json", "", "print JSON", ""},
  };
  AppendRefinementFlags(&flags);
  Args args(
      "bench rig", "[options]",
      "Rig simulator speed (images/s) and reconstruction speed for frames of three units of the\n"
      "procedural head: CPU ms per frame per stage (rendering excluded), frames per CPU-second "
      "and\n"
      "wall-clock frames/s per thread count (fastest of --repeat passes). The thesis's accuracy\n"
      "evaluations are run by `facecast eval capture`.",
      flags);
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  if (args.Has("left") != args.Has("right"))
    return Fail("bench", InvalidArgument("--left and --right go together"));
  if (args.Has("left")) return BenchStereoPair(args);
  Result<double> scale = args.GetDouble("scale", 0.1, 2);
  Result<int> frames = args.GetInt("frames", 1, 100);
  Result<int> repeat = args.GetInt("repeat", 1, 100);
  Result<int> guided = args.GetInt("guided", 0, 1000);
  for (const Status& s : {scale.status(), frames.status(), repeat.status(), guided.status()})
    if (!s.ok()) return Fail("bench", s);
  std::vector<int> thread_counts;
  {
    std::string list = args.Get("threads");
    size_t at = 0;
    while (at <= list.size()) {
      const size_t comma = std::min(list.find(',', at), list.size());
      const std::string item = list.substr(at, comma - at);
      char* end = nullptr;
      const long v = std::strtol(item.c_str(), &end, 10);
      if (item.empty() || *end != 0 || v < 1 || v > 64)
        return Fail("bench", InvalidArgument("--threads: expected a comma list of 1..64, got '" +
                                             list + "'"));
      thread_counts.push_back(static_cast<int>(v));
      if (thread_counts.size() > 8)
        return Fail("bench", InvalidArgument("--threads: at most 8 counts"));
      at = comma + 1;
    }
  }
  RigOptions rig_options;
  rig_options.scale = *scale;
  ReconstructionOptions rec_options;
  rec_options.stereo.guided_radius = *guided;
  if (Status s = RefinementFromArgs(args, &rec_options.stereo); !s.ok()) return Fail("bench", s);
  Result<Scene> scene = MakeScene(rig_options, rec_options);
  if (!scene.ok()) return Fail("bench", scene.status());
  ProceduralHeadOptions head_options;
  ProceduralHead head(head_options);
  // Render every frame once: the reconstruction passes below time reconstruction only.
  std::vector<RigFrame> rendered;
  std::vector<Ellipsoid> ellipsoids;
  double render_s = 0;
  for (int k = 0; k < *frames; ++k) {
    TriangleMesh mesh = MakeHeadMesh(head, static_cast<uint32_t>(k), 400);
    const double t0 = NowSeconds();
    Result<RigFrame> images = scene->rig->Render(mesh);
    render_s += NowSeconds() - t0;
    if (!images.ok()) return Fail("bench", images.status());
    rendered.push_back(std::move(images.value()));
    ellipsoids.push_back(head.FrameEllipsoid(static_cast<uint32_t>(k)));
  }
  const double n = *frames;
  const int images_per_frame = 3 * static_cast<int>(scene->rig->units().size());
  std::printf(
      "rig simulator: %dx%d, %d units, supersample %d: %.2f images/s (%.2f s per frame of %d "
      "images)\n",
      rig_options.ScaledWidth(), rig_options.ScaledHeight(), rig_options.units,
      rig_options.supersample, images_per_frame * n / render_s, render_s / n, images_per_frame);
  JsonObject json;
  json.Add("images_per_second", images_per_frame * n / render_s)
      .Add("frames", static_cast<int64_t>(*frames));
  std::vector<std::string> rows;
  for (int threads : thread_counts) {
    ReconstructionOptions o = rec_options;
    o.threads = threads;
    std::vector<StereoCalibration> pairs;
    std::vector<CameraModel> colour;
    for (const RigUnit& unit : scene->rig->units()) {
      pairs.push_back(CalibrationFromRig(unit));
      colour.push_back(unit.colour);
    }
    Result<std::unique_ptr<Reconstructor>> rec = Reconstructor::Create(pairs, colour, o);
    if (!rec.ok()) return Fail("bench", rec.status());
    double best_wall = 1e30, best_cpu = 1e30;
    StageCpu best_stages;
    for (int pass = 0; pass < *repeat; ++pass) {
      double wall = 0, cpu = 0;
      StageCpu stages;
      for (int k = 0; k < *frames; ++k) {
        const double t0 = NowSeconds(), c0 = CpuSeconds();
        Result<Reconstruction> r =
            (*rec)->Reconstruct(rendered[k], &ellipsoids[k], static_cast<uint32_t>(k), 0);
        wall += NowSeconds() - t0;
        cpu += CpuSeconds() - c0;
        if (!r.ok()) return Fail("bench", r.status());
        stages.Add(r->stats);
      }
      best_wall = std::min(best_wall, wall);
      if (cpu < best_cpu) {
        best_cpu = cpu;
        best_stages = stages;
      }
    }
    const StageCpu& b = best_stages;
    std::printf(
        "reconstruction, %d thread(s), guided %d, fastest of %d passes over %d frames:\n"
        "  %.2f frames/s wall clock [target >= 5 frames/s]; %.2f frames per CPU-second (%.1f CPU "
        "ms per frame)\n",
        threads, *guided, *repeat, *frames, n / best_wall, n / best_cpu, 1000 * best_cpu / n);
    std::printf(
        "  CPU ms per frame, summed over units: rectify %.1f | stereo %.1f (coarse %.1f, dense "
        "%.1f, "
        "consistency %.1f, post %.1f, refine %.1f)\n  triangulate+mesh %.1f | ellipsoidal mapping "
        "%.1f | fusion %.1f | "
        "hole filling %.1f | texture %.1f\n",
        b.rectify / n, b.stereo / n, b.coarse / n, b.dense / n, b.consistency / n, b.post / n,
        b.refine / n, b.triangulate / n, b.map / n, b.fuse / n, b.holes / n, b.texture / n);
    rows.push_back(JsonObject()
                       .Add("threads", static_cast<int64_t>(threads))
                       .Add("frames_per_second", n / best_wall)
                       .Add("frames_per_cpu_second", n / best_cpu)
                       .Add("cpu_ms_per_frame", 1000 * best_cpu / n)
                       .Add("rectify_cpu_ms", b.rectify / n)
                       .Add("stereo_cpu_ms", b.stereo / n)
                       .Add("coarse_cpu_ms", b.coarse / n)
                       .Add("dense_cpu_ms", b.dense / n)
                       .Add("consistency_cpu_ms", b.consistency / n)
                       .Add("post_cpu_ms", b.post / n)
                       .Add("refine_cpu_ms", b.refine / n)
                       .Add("triangulate_cpu_ms", b.triangulate / n)
                       .Add("map_cpu_ms", b.map / n)
                       .Add("fuse_cpu_ms", b.fuse / n)
                       .Add("holes_cpu_ms", b.holes / n)
                       .Add("texture_cpu_ms", b.texture / n)
                       .str());
  }
  json.AddRaw("reconstruction", JsonArray(rows)).Add("target_frames_per_second", 5.0);
  if (args.Has("json")) std::cout << json.str() << "\n";
  return 0;
}

}  // namespace

int RunBenchCapture(int argc, char** argv) {
  if (argc >= 1 && std::string(argv[0]) == "stereo") return BenchStereo(argc, argv);
  return BenchRig(argc, argv);
}

}  // namespace facecast::tools
