// facecast eval registration: Monte-Carlo evaluation of the rigid registration (thesis §5.1),
// printing the thesis's figures beside the measured ones.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <iostream>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "args.h"
#include "commands.h"
#include "facecast/capture/analysis/mesh_mapping.h"
#include "facecast/capture/analysis/registration.h"
#include "facecast/capture/procedural_head.h"
#include "registration_tools.h"

namespace facecast::tools {
namespace {

// A surface with a known shape that can be placed anywhere and mapped onto the fixed world
// ellipsoid, as §5.1.2 does with a face and known rigid transformations.
struct Subject {
  std::string name;
  Ellipsoid ellipsoid;     // world capture ellipsoid, also the reference frame's
  Eigen::Vector3d centre;  // the head centre in the reference placement (rotations about it)
  std::function<Result<DisplacementMap>(const Eigen::Isometry3d&)> map;
};

struct Trial {
  bool ok = false;
  double rotation_deg = 0, translation_mm = 0, seconds = 0;
  int iterations = 0;
};

// Registers the reference map p with the map of the head moved by m; the right answer is
// T_{p,q} = m^-1.
Trial RunTrial(const Subject& s, const DisplacementMap& p, MapRegistrar* registrar,
               const Eigen::Isometry3d& m) {
  Trial trial;
  Result<DisplacementMap> q = s.map(m);
  if (!q.ok()) return trial;
  const double start = CpuSeconds();
  Result<Registration> r = registrar->Register(p, s.ellipsoid, *q, s.ellipsoid);
  trial.seconds = CpuSeconds() - start;
  if (!r.ok()) return trial;
  const Eigen::Isometry3d truth = m.inverse();
  trial.ok = true;
  trial.rotation_deg = RotationError(r->transform, truth) / kDeg;
  trial.translation_mm = TranslationError(r->transform, truth, m * s.centre);
  trial.iterations = r->iterations;
  return trial;
}

struct Stats {
  double mean = 0, min = 0, max = 0, sd = 0;
  int n = 0;
};
Stats Summarise(const std::vector<double>& v) {
  Stats s;
  s.n = static_cast<int>(v.size());
  if (v.empty()) return s;
  s.min = *std::min_element(v.begin(), v.end());
  s.max = *std::max_element(v.begin(), v.end());
  for (double x : v) s.mean += x;
  s.mean /= v.size();
  for (double x : v) s.sd += (x - s.mean) * (x - s.mean);
  s.sd = std::sqrt(s.sd / v.size());
  return s;
}
std::string StatsJson(const Stats& s) {
  return JsonObject()
      .Add("mean", s.mean)
      .Add("min", s.min)
      .Add("max", s.max)
      .Add("sd", s.sd)
      .Add("n", s.n)
      .str();
}

struct SubjectReport {
  std::string name;
  std::vector<std::pair<double, Stats>> rotation_sweep;     // degrees -> rotation error
  std::vector<std::pair<double, Stats>> translation_sweep;  // mm -> translation error
  double largest_converging_deg = 0;
  Stats at5_rotation, upto50_translation, expected_rotation, expected_translation;
  Stats combined_rotation, combined_translation;
  int failures = 0;
  double mean_seconds = 0;
};

struct EvalSettings {
  int trials = 3;          // per sweep point
  int step_deg = 5;        // rotation sweep step
  int random_trials = 20;  // at 5 deg and within 5 deg / 15 mm
  double converged_deg = 1.0;
};

SubjectReport EvaluateSubject(const Subject& s, const MapGeometry& geometry,
                              const EvalSettings& settings, uint32_t seed) {
  SubjectReport report;
  report.name = s.name;
  std::mt19937 rng(seed);
  Result<DisplacementMap> p = s.map(Eigen::Isometry3d::Identity());
  if (!p.ok()) {
    report.failures = -1;
    return report;
  }
  MapRegistrar registrar(geometry, RegistrationOptions{});
  double seconds = 0;
  int registrations = 0;
  auto run = [&](const Eigen::Isometry3d& m) {
    Trial t = RunTrial(s, *p, &registrar, m);
    seconds += t.seconds;
    ++registrations;
    if (!t.ok) ++report.failures;
    return t;
  };
  // Rotations only, 0..70 degrees (fig. 5.3); the largest angle below which every trial
  // converged to within converged_deg.
  bool all_converged = true;
  for (int degrees = 0; degrees <= 70; degrees += settings.step_deg) {
    std::vector<double> errors;
    bool converged = true;
    for (int k = 0; k < settings.trials; ++k) {
      const Trial t = run(RandomMotion(s.centre, degrees, 0, &rng));
      const double e = t.ok ? t.rotation_deg : 180.0;
      errors.push_back(e);
      converged = converged && e < settings.converged_deg;
    }
    report.rotation_sweep.emplace_back(degrees, Summarise(errors));
    all_converged = all_converged && converged;
    if (all_converged) report.largest_converging_deg = degrees;
  }
  // Fig. 5.5: random axes at exactly 5 degrees.
  {
    std::vector<double> errors;
    for (int k = 0; k < settings.random_trials; ++k) {
      const Trial t = run(RandomMotion(s.centre, 5, 0, &rng));
      if (t.ok) errors.push_back(t.rotation_deg);
    }
    report.at5_rotation = Summarise(errors);
  }
  // Fig. 5.6: translations 0..100 mm.
  {
    std::vector<double> upto50;
    for (int mm = 0; mm <= 100; mm += 10) {
      std::vector<double> errors;
      for (int k = 0; k < settings.trials; ++k) {
        const Trial t = run(RandomMotion(s.centre, 0, mm, &rng));
        const double e = t.ok ? t.translation_mm : 1000.0;
        errors.push_back(e);
        if (mm <= 50) upto50.push_back(e);
      }
      report.translation_sweep.emplace_back(mm, Summarise(errors));
    }
    report.upto50_translation = Summarise(upto50);
  }
  // Fig. 5.7-5.8: 25 random combinations within 30 deg and 50 mm, and the expected space
  // between frames (5 deg, 15 mm).
  {
    std::uniform_real_distribution<double> angle(0, 30), shift(0, 50);
    std::vector<double> r, t;
    for (int k = 0; k < 25; ++k) {
      const Trial trial = run(RandomMotion(s.centre, angle(rng), shift(rng), &rng));
      r.push_back(trial.ok ? trial.rotation_deg : 180.0);
      t.push_back(trial.ok ? trial.translation_mm : 1000.0);
    }
    report.combined_rotation = Summarise(r);
    report.combined_translation = Summarise(t);
    std::uniform_real_distribution<double> small_angle(0, 5), small_shift(0, 15);
    r.clear();
    t.clear();
    for (int k = 0; k < settings.random_trials; ++k) {
      const Trial trial = run(RandomMotion(s.centre, small_angle(rng), small_shift(rng), &rng));
      r.push_back(trial.ok ? trial.rotation_deg : 180.0);
      t.push_back(trial.ok ? trial.translation_mm : 1000.0);
    }
    report.expected_rotation = Summarise(r);
    report.expected_translation = Summarise(t);
  }
  report.mean_seconds = registrations ? seconds / registrations : 0;
  return report;
}

Subject ProceduralSubject(const MapGeometry& geometry) {
  ProceduralHeadOptions options;
  options.map = geometry;
  auto head = std::make_shared<ProceduralHead>(options);
  Subject s;
  s.name = "procedural head";
  s.ellipsoid = Ellipsoid::AxisAligned(Eigen::Vector3d::Zero(), 100.0, geometry.alpha);
  s.centre = Eigen::Vector3d::Zero();
  const Ellipsoid e = s.ellipsoid;
  s.map = [head, e, geometry](const Eigen::Isometry3d& m) {
    return MapProceduralHead(*head, 0.0, m, e, geometry);
  };
  return s;
}

Result<Subject> MeshSubject(const std::string& path, const MapGeometry& geometry) {
  Result<TriangleMesh> mesh = LoadPly(path);
  if (!mesh.ok()) return mesh.status();
  auto shared = std::make_shared<TriangleMesh>(std::move(*mesh));
  Subject s;
  s.name = std::filesystem::path(path).filename().string();
  s.ellipsoid = FaceEllipsoid(*shared, geometry.alpha);
  s.centre = s.ellipsoid.centre;
  const Ellipsoid e = s.ellipsoid;
  s.map = [shared, e, geometry](const Eigen::Isometry3d& m) {
    return MapMesh(*shared, m, e, geometry);
  };
  return s;
}

// Fig. 5.11: a talking, moving procedural head captured on a fixed world ellipsoid,
// registered by Algorithm 3; RMS to frame 0 before and after, whole map and rigid part.
struct SequenceReport {
  int frames = 0;
  double before_mm = 0, after_mm = 0, after_rigid_mm = 0, direct_after_mm = 0;
  double pose_rotation_deg = 0, pose_translation_mm = 0;
  bool ok = false;
  std::string error;
};

SequenceReport EvaluateSequence(const MapGeometry& geometry, int frames) {
  SequenceReport report;
  report.frames = frames;
  ProceduralHeadOptions options;
  options.map = geometry;
  ProceduralHead head(options);
  const Ellipsoid world = Ellipsoid::AxisAligned(Eigen::Vector3d::Zero(), 100.0, geometry.alpha);
  std::vector<DisplacementMap> maps;
  std::vector<Ellipsoid> ellipsoids;
  std::vector<Eigen::Isometry3d> truth;
  for (int t = 0; t < frames; ++t) {
    const Eigen::Isometry3d pose = head.HeadPose(static_cast<uint32_t>(t)).ToIsometry();
    Result<DisplacementMap> map =
        MapProceduralHead(head, head.MouthOpening(static_cast<uint32_t>(t)), pose, world, geometry);
    if (!map.ok()) {
      report.error = map.status().message();
      return report;
    }
    maps.push_back(std::move(*map));
    ellipsoids.push_back(world);
    truth.push_back(pose.inverse());  // T_{0,t}: frame-t world points back to frame 0
  }
  SequenceRegistrationOptions seq;
  Result<SequenceRegistration> registered = RegisterSequence(maps, ellipsoids, geometry, seq);
  if (!registered.ok()) {
    report.error = registered.status().message();
    return report;
  }
  SequenceRegistrationOptions direct_only = seq;
  double before = 0, after = 0, rigid = 0, rotation = 0, translation = 0, direct = 0;
  MapRegistrar registrar(geometry, seq.icp);
  const int rigid_rows = static_cast<int>(seq.icp.rigid_fraction * geometry.height);
  for (int t = 1; t < frames; ++t) {
    Result<double> b = MapRmsDistance(maps[t], world, maps[0], world, geometry);
    Result<DisplacementMap> remapped =
        RemapDisplacementMap(maps[t], world, registered->ellipsoids[t], geometry);
    if (!b.ok() || !remapped.ok()) {
      report.error = "remapping failed";
      return report;
    }
    Result<double> a =
        MapRmsDistance(*remapped, registered->ellipsoids[t], maps[0], world, geometry);
    Result<double> ar =
        MapRmsDistance(*remapped, registered->ellipsoids[t], maps[0], world, geometry, rigid_rows);
    if (!a.ok() || !ar.ok()) {
      report.error = "no overlap after registration";
      return report;
    }
    before += *b;
    after += *a;
    rigid += *ar;
    rotation += RotationError(registered->to_first[t], truth[t]) / kDeg;
    translation += TranslationError(registered->to_first[t], truth[t],
                                    truth[t].inverse() * Eigen::Vector3d::Zero());
    // Direct registration to frame 0 only (fig. 5.15).
    Result<Registration> d = registrar.Register(maps[0], world, maps[t], world);
    if (d.ok()) {
      Result<DisplacementMap> rd =
          RemapDisplacementMap(maps[t], world, world.Transformed(d->transform.inverse()), geometry);
      if (rd.ok()) {
        Result<double> e = MapRmsDistance(*rd, world.Transformed(d->transform.inverse()), maps[0],
                                          world, geometry);
        if (e.ok()) direct += *e;
      }
    }
  }
  const double n = frames - 1;
  report.before_mm = before / n;
  report.after_mm = after / n;
  report.after_rigid_mm = rigid / n;
  report.direct_after_mm = direct / n;
  report.pose_rotation_deg = rotation / n;
  report.pose_translation_mm = translation / n;
  report.ok = true;
  (void)direct_only;
  return report;
}

std::vector<std::string> FaceFiles(const std::string& folder, int limit) {
  std::vector<std::string> files;
  std::error_code ec;
  if (!std::filesystem::is_directory(folder, ec)) return files;
  for (const auto& entry : std::filesystem::directory_iterator(folder, ec))
    if (entry.path().extension() == ".ply") files.push_back(entry.path().string());
  std::sort(files.begin(), files.end());
  if (limit >= 0 && static_cast<int>(files.size()) > limit) files.resize(limit);
  return files;
}

std::string DefaultFacesFolder() {
#ifdef FACECAST_DEFAULT_FACES
  return FACECAST_DEFAULT_FACES;
#else
  return "../shared/data/faces";
#endif
}

int EvalRegistration(int argc, char** argv) {
  Args args("eval registration", "[--json] [options]",
            "Monte-Carlo evaluation of the displacement-map ICP as thesis §5.1.2: known random\n"
            "rigid motions of the procedural head and of the shared face meshes, mapped onto a\n"
            "fixed ellipsoid and registered back (rotations 0-70 deg, translations 0-100 mm,\n"
            "random combinations), plus Algorithm 3 on a talking-head sequence (fig. 5.11).\n"
            "Rotation error is the geodesic angle of R_est R_true^T (an upper bound of the\n"
            "thesis's eq. 5.2); translation error is how far the head centre is misplaced.",
            {{"json", "", "print JSON instead of tables", ""},
             {"size", "N", "map width and height (px)", "200"},
             {"trials", "N", "trials per sweep point", "3"},
             {"random-trials", "N", "trials at 5 deg and within 5 deg / 15 mm", "20"},
             {"step", "DEG", "rotation sweep step (deg)", "5"},
             {"faces", "DIR", "folder of face meshes (*.ply)", DefaultFacesFolder()},
             {"max-faces", "N", "how many face meshes to use (-1 = all)", "2"},
             {"sequence", "N", "frames of the registered sequence (0 = skip)", "25"},
             {"seed", "N", "random seed", "1"}});
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  Result<int> size = args.GetInt("size", 32, 1024);
  Result<int> trials = args.GetInt("trials", 1, 1000);
  Result<int> random_trials = args.GetInt("random-trials", 1, 10000);
  Result<int> step = args.GetInt("step", 1, 70);
  Result<int> max_faces = args.GetInt("max-faces", -1, 1000);
  Result<int> frames = args.GetInt("sequence", 0, 1000);
  Result<int> seed = args.GetInt("seed", 0, 1 << 30);
  for (const Status& s : {size.status(), trials.status(), random_trials.status(), step.status(),
                          max_faces.status(), frames.status(), seed.status()})
    if (!s.ok()) return Fail("eval", s);
  if (frames.ok() && *frames == 1)
    return Fail("eval", InvalidArgument("a sequence needs 2+ frames"));
  MapGeometry geometry;
  geometry.width = geometry.height = *size;
  EvalSettings settings;
  settings.trials = *trials;
  settings.random_trials = *random_trials;
  settings.step_deg = *step;
  const bool json = args.Has("json");

  std::vector<Subject> subjects = {ProceduralSubject(geometry)};
  const std::string folder = args.Get("faces");
  const std::vector<std::string> files = FaceFiles(folder, *max_faces);
  std::string faces_note;
  if (files.empty()) {
    faces_note = "no face meshes in " + folder + ": skipped the shared faces";
    if (!json) std::cerr << "eval registration: " << faces_note << "\n";
  }
  for (const std::string& f : files) {
    Result<Subject> s = MeshSubject(f, geometry);
    if (!s.ok()) return Fail("eval", s.status());
    subjects.push_back(std::move(*s));
  }
  std::vector<SubjectReport> reports;
  for (size_t k = 0; k < subjects.size(); ++k) {
    if (!json) std::cerr << "eval registration: " << subjects[k].name << " ...\n";
    reports.push_back(EvaluateSubject(subjects[k], geometry, settings, *seed + 17 * k));
    if (reports.back().failures < 0)
      return Fail("eval", Internal("could not map " + subjects[k].name));
  }
  SequenceReport sequence;
  if (*frames >= 2) sequence = EvaluateSequence(geometry, *frames);

  if (json) {
    std::vector<std::string> items;
    for (const SubjectReport& r : reports) {
      std::vector<std::string> sweep, tsweep;
      for (const auto& [deg, s] : r.rotation_sweep)
        sweep.push_back(JsonObject().Add("deg", deg).AddRaw("error_deg", StatsJson(s)).str());
      for (const auto& [mm, s] : r.translation_sweep)
        tsweep.push_back(JsonObject().Add("mm", mm).AddRaw("error_mm", StatsJson(s)).str());
      items.push_back(
          JsonObject()
              .Add("subject", r.name)
              .AddRaw("rotation_sweep", JsonArray(sweep))
              .AddRaw("translation_sweep", JsonArray(tsweep))
              .Add("largest_converging_deg", r.largest_converging_deg)
              .AddRaw("at_5deg_rotation_error_deg", StatsJson(r.at5_rotation))
              .AddRaw("upto_50mm_translation_error_mm", StatsJson(r.upto50_translation))
              .AddRaw("within_5deg_15mm_rotation_error_deg", StatsJson(r.expected_rotation))
              .AddRaw("within_5deg_15mm_translation_error_mm", StatsJson(r.expected_translation))
              .AddRaw("within_30deg_50mm_rotation_error_deg", StatsJson(r.combined_rotation))
              .AddRaw("within_30deg_50mm_translation_error_mm", StatsJson(r.combined_translation))
              .Add("failures", r.failures)
              .Add("mean_registration_ms", r.mean_seconds * 1e3)
              .str());
    }
    JsonObject out;
    out.Add("map_size", *size).AddRaw("subjects", JsonArray(items));
    if (!faces_note.empty()) out.Add("note", faces_note);
    if (sequence.ok)
      out.AddRaw("sequence", JsonObject()
                                 .Add("frames", sequence.frames)
                                 .Add("rms_before_mm", sequence.before_mm)
                                 .Add("rms_after_mm", sequence.after_mm)
                                 .Add("rms_after_rigid_mm", sequence.after_rigid_mm)
                                 .Add("rms_after_direct_only_mm", sequence.direct_after_mm)
                                 .Add("pose_rotation_error_deg", sequence.pose_rotation_deg)
                                 .Add("pose_translation_error_mm", sequence.pose_translation_mm)
                                 .str());
    out.AddRaw("thesis", JsonObject()
                             .Add("at_5deg_rotation_error_deg", 0.0737)
                             .Add("upto_50mm_translation_error_mm", 0.014)
                             .Add("within_5deg_15mm_rotation_error_deg", 0.18)
                             .Add("within_5deg_15mm_translation_error_mm", 2.07)
                             .Add("largest_converging_deg", 30.0)
                             .Add("sequence_rms_before_mm", 4.01)
                             .Add("sequence_rms_after_mm", 0.57)
                             .Add("sequence_rms_after_rigid_mm", 0.12)
                             .str());
    std::cout << out.str() << "\n";
    return 0;
  }
  std::printf(
      "Rigid registration, Monte-Carlo as thesis §5.1.2 (%dx%d maps, %d trials per "
      "sweep point, %d random trials)\n\n",
      *size, *size, *trials, *random_trials);
  std::printf("%-34s %10s", "measure", "thesis");
  for (const SubjectReport& r : reports) std::printf(" %16s", r.name.c_str());
  std::printf("\n");
  auto row = [&](const char* label, const char* thesis, auto value) {
    std::printf("%-34s %10s", label, thesis);
    for (const SubjectReport& r : reports) std::printf(" %16.4f", value(r));
    std::printf("\n");
  };
  row("mean rot. error at 5 deg (deg)", "0.0737",
      [](const SubjectReport& r) { return r.at5_rotation.mean; });
  row("  max at 5 deg (deg)", "0.0812", [](const SubjectReport& r) { return r.at5_rotation.max; });
  row("mean trans. error <= 50 mm (mm)", "0.014",
      [](const SubjectReport& r) { return r.upto50_translation.mean; });
  row("<=5deg,<=15mm rot. error (deg)", "0.18",
      [](const SubjectReport& r) { return r.expected_rotation.mean; });
  row("<=5deg,<=15mm trans. error (mm)", "2.07",
      [](const SubjectReport& r) { return r.expected_translation.mean; });
  row("<=30deg,<=50mm max rot. err (deg)", "8.63",
      [](const SubjectReport& r) { return r.combined_rotation.max; });
  row("<=30deg,<=50mm max trans. err (mm)", "29.32",
      [](const SubjectReport& r) { return r.combined_translation.max; });
  row("largest converging rotation (deg)", "30",
      [](const SubjectReport& r) { return r.largest_converging_deg; });
  row("failed registrations", "-",
      [](const SubjectReport& r) { return static_cast<double>(r.failures); });
  row("mean CPU time per registration ms", "~60000",
      [](const SubjectReport& r) { return r.mean_seconds * 1e3; });
  std::printf("\nRotation sweep (fig. 5.3): mean orientation error (deg)\n%8s", "deg");
  for (const SubjectReport& r : reports) std::printf(" %16s", r.name.c_str());
  std::printf("\n");
  for (size_t k = 0; k < reports[0].rotation_sweep.size(); ++k) {
    std::printf("%8.0f", reports[0].rotation_sweep[k].first);
    for (const SubjectReport& r : reports) std::printf(" %16.4f", r.rotation_sweep[k].second.mean);
    std::printf("\n");
  }
  std::printf("\nTranslation sweep (fig. 5.6): mean translation error (mm)\n%8s", "mm");
  for (const SubjectReport& r : reports) std::printf(" %16s", r.name.c_str());
  std::printf("\n");
  for (size_t k = 0; k < reports[0].translation_sweep.size(); ++k) {
    std::printf("%8.0f", reports[0].translation_sweep[k].first);
    for (const SubjectReport& r : reports)
      std::printf(" %16.4f", r.translation_sweep[k].second.mean);
    std::printf("\n");
  }
  if (!faces_note.empty()) std::printf("\nnote: %s\n", faces_note.c_str());
  if (*frames >= 2) {
    if (!sequence.ok) return Fail("eval", Internal("sequence registration: " + sequence.error));
    std::printf(
        "\nRecursive registration (Algorithm 3) of a %d-frame talking-head sequence "
        "(fig. 5.11, 5.15)\n",
        sequence.frames);
    std::printf("%-40s %10s %10s\n", "measure", "thesis", "measured");
    std::printf("%-40s %10s %10.3f\n", "mean RMS to frame 0 before (mm)", "4.01",
                sequence.before_mm);
    std::printf("%-40s %10s %10.3f\n", "mean RMS to frame 0 after (mm)", "0.57", sequence.after_mm);
    std::printf("%-40s %10s %10.3f\n", "  rigid (upper) part after (mm)", "0.12",
                sequence.after_rigid_mm);
    std::printf("%-40s %10s %10.3f\n", "  direct registration only (mm)", "0.69",
                sequence.direct_after_mm);
    std::printf("%-40s %10s %10.4f\n", "mean pose rotation error (deg)", "-",
                sequence.pose_rotation_deg);
    std::printf("%-40s %10s %10.4f\n", "mean pose translation error (mm)", "-",
                sequence.pose_translation_mm);
  }
  return 0;
}

}  // namespace

int RunEvalRegistration(int argc, char** argv) { return EvalRegistration(argc, argv); }

}  // namespace facecast::tools
