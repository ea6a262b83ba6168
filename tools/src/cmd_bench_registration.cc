// facecast bench registration: registrations per second of the displacement-map ICP
// (thesis §5.1) against a k-d tree ICP.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "args.h"
#include "commands.h"
#include "facecast/capture/analysis/kdtree_icp.h"
#include "facecast/capture/analysis/mesh_mapping.h"
#include "facecast/capture/analysis/registration.h"
#include "facecast/capture/procedural_head.h"
#include "registration_tools.h"

namespace facecast::tools {
namespace {

int BenchRegistration(int argc, char** argv) {
  Args args("bench registration", "[--json] [options]",
            "Registrations per second of the displacement-map ICP (Algorithm 2) against a k-d\n"
            "tree point-to-point ICP (OpenCV FLANN) on the same rigid-part points, one thread.\n"
            "Pairs are consecutive frames of the moving procedural head mapped on a fixed\n"
            "ellipsoid (the frame-to-frame case) and random 5 deg / 15 mm motions (the thesis's\n"
            "largest inter-frame motion). Accuracy of both against the known motion is printed\n"
            "beside the speed. Times are CPU time of the registering thread.\n"
            "With both methods, a third row per case times the displacement-map ICP at the\n"
            "k-d tree's accuracy: the smallest iteration cap per level whose mean rotation and\n"
            "translation errors are both at most the k-d tree's (time to equal accuracy).",
            {{"json", "", "print JSON instead of a table", ""},
             {"size", "N", "map width and height (px)", "200"},
             {"pairs", "N", "map pairs per case", "10"},
             {"repeat", "N", "registrations of every pair", "3"},
             {"methods", "LIST", "map, kdtree or map,kdtree", "map,kdtree"},
             {"scalar", "",
              "displacement-map ICP: the scalar lookup and fan search instead of "
              "the AVX2 one (RegistrationOptions::vectorised off)",
              ""},
             {"stop-standard-errors", "X",
              "displacement-map ICP: a level ends when its step is within X standard errors of "
              "the pose (RegistrationOptions::stop_standard_errors; 0 = off)",
              "2"}});
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  Result<double> stop_standard_errors = args.GetDouble("stop-standard-errors", 0, 100);
  if (!stop_standard_errors.ok()) return Fail("bench", stop_standard_errors.status());
  Result<int> size = args.GetInt("size", 32, 1024);
  Result<int> pairs = args.GetInt("pairs", 1, 1000);
  Result<int> repeat = args.GetInt("repeat", 1, 1000);
  for (const Status& s : {size.status(), pairs.status(), repeat.status()})
    if (!s.ok()) return Fail("bench", s);
  const std::string methods = args.Get("methods");
  const bool run_map = methods == "map" || methods == "map,kdtree";
  const bool run_kdtree = methods == "kdtree" || methods == "map,kdtree";
  if (!run_map && !run_kdtree)
    return Fail("bench", InvalidArgument("--methods must be map, kdtree or map,kdtree"));
  MapGeometry geometry;
  geometry.width = geometry.height = *size;
  ProceduralHeadOptions options;
  options.map = geometry;
  ProceduralHead head(options);
  const Ellipsoid world = Ellipsoid::AxisAligned(Eigen::Vector3d::Zero(), 100.0, geometry.alpha);
  struct Pair {
    DisplacementMap p, q;
    Eigen::Isometry3d truth;  // T_{p,q}
  };
  struct Case {
    std::string name;
    std::vector<Pair> pairs;
  };
  std::vector<Case> cases(2);
  cases[0].name = "consecutive frames";
  cases[1].name = "random 5 deg, 15 mm";
  std::mt19937 rng(5);
  Result<DisplacementMap> reference =
      MapProceduralHead(head, 0, Eigen::Isometry3d::Identity(), world, geometry);
  if (!reference.ok()) return Fail("bench", reference.status());
  std::uniform_real_distribution<double> angle(0, 5), shift(0, 15);
  for (int k = 0; k < *pairs; ++k) {
    const uint32_t t = static_cast<uint32_t>(3 * k);
    const Eigen::Isometry3d a = head.HeadPose(t).ToIsometry(),
                            b = head.HeadPose(t + 1).ToIsometry();
    Result<DisplacementMap> p = MapProceduralHead(head, head.MouthOpening(t), a, world, geometry);
    Result<DisplacementMap> q =
        MapProceduralHead(head, head.MouthOpening(t + 1), b, world, geometry);
    if (!p.ok() || !q.ok()) return Fail("bench", Internal("mapping failed"));
    cases[0].pairs.push_back({std::move(*p), std::move(*q), a * b.inverse()});
    const Eigen::Isometry3d m = RandomMotion(Eigen::Vector3d::Zero(), angle(rng), shift(rng), &rng);
    Result<DisplacementMap> moved = MapProceduralHead(head, 0, m, world, geometry);
    if (!moved.ok()) return Fail("bench", moved.status());
    cases[1].pairs.push_back({*reference, std::move(*moved), m.inverse()});
  }
  struct Row {
    std::string method, case_name;
    double per_second = 0, rotation_deg = 0, translation_mm = 0, iterations = 0;
    int failures = 0;
    int iteration_cap = 0;         // displacement-map ICP's max_iterations; 0 = default / k-d tree
    double speedup_vs_kdtree = 0;  // this row's rate over the k-d tree's in its case; 0 = none
  };
  std::vector<Row> rows;
  // One method on every pair of a case, `repeats` times each; accuracy from the first run.
  auto measure = [&](const Case& c, const std::string& method, int iteration_cap, int repeats) {
    RegistrationOptions icp;
    icp.stop_standard_errors = *stop_standard_errors;
    icp.vectorised = !args.Has("scalar");
    if (iteration_cap > 0) icp.max_iterations = iteration_cap;
    MapRegistrar registrar(geometry, icp);
    const bool kdtree = method != "displacement-map ICP";
    Row row;
    row.method = method;
    row.case_name = c.name;
    row.iteration_cap = iteration_cap;
    double seconds = 0;
    int n = 0;
    for (const Pair& pair : c.pairs)
      for (int r = 0; r < repeats; ++r) {
        const double start = CpuSeconds();
        Result<Registration> result =
            kdtree ? RegisterKdTreeIcp(pair.p, world, pair.q, world, geometry)
                   : registrar.Register(pair.p, world, pair.q, world);
        seconds += CpuSeconds() - start;
        ++n;
        if (!result.ok()) {
          ++row.failures;
          continue;
        }
        if (r == 0) {
          row.rotation_deg += RotationError(result->transform, pair.truth) / kDeg;
          row.translation_mm += TranslationError(result->transform, pair.truth,
                                                 pair.truth.inverse() * Eigen::Vector3d::Zero());
          row.iterations += result->iterations;
        }
      }
    row.per_second = n / seconds;
    row.rotation_deg /= c.pairs.size();
    row.translation_mm /= c.pairs.size();
    row.iterations /= c.pairs.size();
    return row;
  };
  for (const Case& c : cases) {
    if (run_map) rows.push_back(measure(c, "displacement-map ICP", 0, *repeat));
    if (!run_kdtree) continue;
    const Row kd = measure(c, "k-d tree ICP (FLANN)", 0, *repeat);
    rows.push_back(kd);
    if (!run_map) continue;
    rows[rows.size() - 2].speedup_vs_kdtree = rows[rows.size() - 2].per_second / kd.per_second;
    // Time to equal accuracy: the smallest cap whose errors are both within the k-d tree's.
    for (int cap = 1; cap <= RegistrationOptions{}.max_iterations;
         cap = cap < 8 ? cap + 1 : cap * 2) {
      const Row probe = measure(c, "displacement-map ICP", cap, 1);
      if (probe.failures || probe.rotation_deg > kd.rotation_deg ||
          probe.translation_mm > kd.translation_mm)
        continue;
      Row row = measure(c, "displacement-map ICP", cap, *repeat);
      row.method = "map ICP, " + std::to_string(cap) + " it/level";
      row.speedup_vs_kdtree = row.per_second / kd.per_second;
      rows.push_back(row);
      break;
    }
  }
  if (args.Has("json")) {
    std::vector<std::string> items;
    for (const Row& r : rows)
      items.push_back(JsonObject()
                          .Add("method", r.method)
                          .Add("case", r.case_name)
                          .Add("registrations_per_second", r.per_second)
                          .Add("mean_rotation_error_deg", r.rotation_deg)
                          .Add("mean_translation_error_mm", r.translation_mm)
                          .Add("mean_iterations", r.iterations)
                          .Add("failures", r.failures)
                          .Add("speedup_vs_kdtree", r.speedup_vs_kdtree)
                          .Add("max_iterations_per_level", r.iteration_cap)
                          .str());
    std::cout << JsonObject().Add("map_size", *size).AddRaw("rows", JsonArray(items)).str() << "\n";
    return 0;
  }
  std::printf(
      "Registration speed, %dx%d maps, one thread (thesis: about 1 minute per frame on "
      "a 1 GHz Pentium III)\n\n",
      *size, *size);
  std::printf("%-22s %-22s %10s %12s %12s %8s %6s\n", "case", "method", "reg/s", "rot err deg",
              "trans err mm", "iters", "fails");
  for (const Row& r : rows)
    std::printf("%-22s %-22s %10.1f %12.4f %12.4f %8.1f %6d\n", r.case_name.c_str(),
                r.method.c_str(), r.per_second, r.rotation_deg, r.translation_mm, r.iterations,
                r.failures);
  for (const Row& r : rows) {
    if (r.speedup_vs_kdtree <= 0) continue;
    if (r.iteration_cap == 0)
      std::printf("speed-up on %s (defaults; ours more accurate): %.1fx\n", r.case_name.c_str(),
                  r.speedup_vs_kdtree);
    else
      std::printf("speed-up on %s at the k-d tree's accuracy (%d iterations per level): %.1fx\n",
                  r.case_name.c_str(), r.iteration_cap, r.speedup_vs_kdtree);
  }
  return 0;
}

}  // namespace

int RunBenchAnalysis(int argc, char** argv) { return BenchRegistration(argc, argv); }

}  // namespace facecast::tools
