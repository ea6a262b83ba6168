// facecast phonemes (timed phonemes and visemes of an audio file, thesis §6.1) and
// facecast eval phonemes (PocketSphinx against espeak-ng's own phoneme timing).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include "args.h"
#include "commands.h"
#include "facecast/capture/speech/audio.h"
#include "facecast/capture/speech/espeak.h"
#include "facecast/capture/speech/phonemes.h"
#include "facecast/capture/speech/viseme.h"

namespace facecast::tools {
namespace {

std::string PhonemesJson(const std::vector<TimedPhoneme>& phonemes) {
  std::vector<std::string> items;
  for (const auto& p : phonemes) {
    const Viseme v = VisemeForPhoneme(p.phoneme).value_or(Viseme::kSilence);
    items.push_back(JsonObject()
                        .Add("phoneme", p.phoneme)
                        .Add("start_s", p.start_s)
                        .Add("end_s", p.end_s)
                        .Add("confidence", p.confidence)
                        .Add("viseme", static_cast<int>(v))
                        .str());
  }
  return JsonArray(items);
}

std::string VisemesJson(const VisemeTimeline& visemes) {
  std::vector<std::string> items;
  for (const auto& v : visemes) {
    items.push_back(JsonObject()
                        .Add("viseme", static_cast<int>(v.viseme))
                        .Add("name", std::string(VisemeName(v.viseme)))
                        .Add("start_s", v.start_s)
                        .Add("end_s", v.end_s)
                        .str());
  }
  return JsonArray(items);
}

// ---- evaluation ---------------------------------------------------------------------------

// The thesis sentence and Harvard sentences (IEEE 1969 list 1), read by espeak-ng.
const char* const kEvalSentences[] = {
    "She put the red textbook on top of the cold bed and said with a loud voice, sir do not "
    "park that car in the gap and please give me a tip.",
    "The birch canoe slid on the smooth planks.",
    "Glue the sheet to the dark blue background.",
    "It's easy to tell the depth of a well.",
    "These days a chicken leg is a rare dish.",
    "Rice is often served in round bowls.",
};

std::vector<TimedPhoneme> Speech(const std::vector<TimedPhoneme>& phonemes) {
  std::vector<TimedPhoneme> out;
  for (const auto& p : phonemes)
    if (p.phoneme != "sil") out.push_back(p);
  return out;
}

// Pairs truth and hypothesis phonemes by a Levenshtein alignment of the label sequences
// (silence removed); substitutions pair too, so that a boundary is compared wherever the
// two sequences agree on there being a phoneme.
struct Pairing {
  std::vector<std::pair<int, int>> pairs;  // (truth index, hypothesis index)
  int edits = 0;                           // substitutions + insertions + deletions
};
Pairing PairPhonemes(const std::vector<TimedPhoneme>& truth, const std::vector<TimedPhoneme>& hyp) {
  const size_t n = truth.size(), m = hyp.size();
  std::vector<std::vector<int>> d(n + 1, std::vector<int>(m + 1, 0));
  for (size_t i = 0; i <= n; ++i) d[i][0] = static_cast<int>(i);
  for (size_t j = 0; j <= m; ++j) d[0][j] = static_cast<int>(j);
  for (size_t i = 1; i <= n; ++i)
    for (size_t j = 1; j <= m; ++j) {
      const int sub = truth[i - 1].phoneme == hyp[j - 1].phoneme ? 0 : 1;
      d[i][j] = std::min({d[i - 1][j - 1] + sub, d[i - 1][j] + 1, d[i][j - 1] + 1});
    }
  Pairing p;
  p.edits = d[n][m];
  for (size_t i = n, j = m; i > 0 && j > 0;) {
    const int sub = truth[i - 1].phoneme == hyp[j - 1].phoneme ? 0 : 1;
    if (d[i][j] == d[i - 1][j - 1] + sub) {
      p.pairs.emplace_back(static_cast<int>(i - 1), static_cast<int>(j - 1));
      --i, --j;
    } else if (d[i][j] == d[i - 1][j] + 1) {
      --i;
    } else {
      --j;
    }
  }
  std::reverse(p.pairs.begin(), p.pairs.end());
  return p;
}

Viseme VisemeAt(const std::vector<TimedPhoneme>& phonemes, double t, bool cmu_schwa) {
  auto it = std::upper_bound(phonemes.begin(), phonemes.end(), t,
                             [](double x, const TimedPhoneme& p) { return x < p.end_s; });
  if (it == phonemes.end()) return Viseme::kSilence;
  const std::string& name = cmu_schwa && it->phoneme == "ax" ? std::string("ah") : it->phoneme;
  return VisemeForPhoneme(name).value_or(Viseme::kSilence);
}

struct Score {
  std::vector<double> boundary_errors_ms;  // |start_hyp - start_truth| of paired phonemes
  double signed_sum_ms = 0;
  int truth_phonemes = 0, edits = 0;
  int frames = 0, viseme_matches = 0, viseme_matches_cmu = 0;
  double mean_confidence_sum = 0;
  int runs = 0, low_confidence_runs = 0, failures = 0;
  double cpu_seconds = 0, audio_seconds = 0;
};

void ScoreRun(const std::vector<TimedPhoneme>& truth, const PhonemeAnalysis& analysis,
              double duration, Score* score) {
  const auto t = Speech(truth), h = Speech(analysis.phonemes);
  const Pairing pairing = PairPhonemes(t, h);
  for (auto [i, j] : pairing.pairs) {
    const double e = 1000 * (h[j].start_s - t[i].start_s);
    score->boundary_errors_ms.push_back(std::abs(e));
    score->signed_sum_ms += e;
  }
  score->truth_phonemes += static_cast<int>(t.size());
  score->edits += pairing.edits;
  for (double time = 0.005; time < duration; time += 0.01) {
    ++score->frames;
    const Viseme truth_viseme = VisemeAt(truth, time, false);
    const Viseme hyp_viseme = VisemeAt(analysis.phonemes, time, false);
    if (truth_viseme == hyp_viseme) ++score->viseme_matches;
    if (VisemeAt(truth, time, true) == hyp_viseme) ++score->viseme_matches_cmu;
  }
  score->mean_confidence_sum += analysis.mean_confidence;
  ++score->runs;
  if (analysis.low_confidence) ++score->low_confidence_runs;
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t k = v.size() / 2;
  return v.size() % 2 ? v[k] : 0.5 * (v[k - 1] + v[k]);
}
double Mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return v.empty() ? 0 : s / v.size();
}
double Fraction(const std::vector<double>& v, double limit) {
  if (v.empty()) return 0;
  return static_cast<double>(
             std::count_if(v.begin(), v.end(), [&](double x) { return x <= limit; })) /
         v.size();
}

std::string ScoreJson(const Score& s) {
  return JsonObject()
      .Add("runs", s.runs)
      .Add("failures", s.failures)
      .Add("low_confidence_runs", s.low_confidence_runs)
      .Add("paired_phonemes", static_cast<int>(s.boundary_errors_ms.size()))
      .Add("truth_phonemes", s.truth_phonemes)
      .Add("phone_error_rate", s.truth_phonemes ? double(s.edits) / s.truth_phonemes : 0.0)
      .Add("mean_boundary_error_ms", Mean(s.boundary_errors_ms))
      .Add("median_boundary_error_ms", Median(s.boundary_errors_ms))
      .Add("mean_signed_boundary_error_ms",
           s.boundary_errors_ms.empty() ? 0.0 : s.signed_sum_ms / s.boundary_errors_ms.size())
      .Add("within_20ms", Fraction(s.boundary_errors_ms, 20))
      .Add("within_50ms", Fraction(s.boundary_errors_ms, 50))
      .Add("viseme_accuracy", s.frames ? double(s.viseme_matches) / s.frames : 0.0)
      .Add("viseme_accuracy_cmu_schwa", s.frames ? double(s.viseme_matches_cmu) / s.frames : 0.0)
      .Add("mean_confidence", s.runs ? s.mean_confidence_sum / s.runs : 0.0)
      .Add("cpu_seconds_per_audio_second",
           s.audio_seconds > 0 ? s.cpu_seconds / s.audio_seconds : 0.0)
      .str();
}

void PrintScore(const char* label, const Score& s) {
  std::printf("%-24s runs %d (failed %d, flagged low-confidence %d)\n", label, s.runs + s.failures,
              s.failures, s.low_confidence_runs);
  std::printf(
      "  boundary error: mean %.1f ms, median %.1f ms, signed mean %+.1f ms, "
      "<=20 ms %.0f %%, <=50 ms %.0f %% (%zu paired of %d phonemes)\n",
      Mean(s.boundary_errors_ms), Median(s.boundary_errors_ms),
      s.boundary_errors_ms.empty() ? 0.0 : s.signed_sum_ms / s.boundary_errors_ms.size(),
      100 * Fraction(s.boundary_errors_ms, 20), 100 * Fraction(s.boundary_errors_ms, 50),
      s.boundary_errors_ms.size(), s.truth_phonemes);
  std::printf(
      "  phone error rate %.1f %%, viseme accuracy %.1f %% of 10 ms frames "
      "(%.1f %% counting schwa as CMU AH), mean confidence %.2f, %.2f s CPU per s of audio\n",
      s.truth_phonemes ? 100.0 * s.edits / s.truth_phonemes : 0.0,
      s.frames ? 100.0 * s.viseme_matches / s.frames : 0.0,
      s.frames ? 100.0 * s.viseme_matches_cmu / s.frames : 0.0,
      s.runs ? s.mean_confidence_sum / s.runs : 0.0,
      s.audio_seconds > 0 ? s.cpu_seconds / s.audio_seconds : 0.0);
}

int EvalPhonemes(int argc, char** argv) {
  Args args("eval phonemes", "[--json] [options]",
            "Synthesises the thesis sentence (§6.1) and five Harvard sentences with espeak-ng,\n"
            "takes espeak's phoneme events as ground truth, and runs the PocketSphinx analysis\n"
            "with the transcript (forced alignment) and without (allphone recognition).\n"
            "Reports the absolute phoneme start-boundary error over phonemes paired by a\n"
            "Levenshtein alignment of the label sequences, the phone error rate, and the\n"
            "viseme accuracy over 10 ms frames. The thesis used HTK forced alignment and gives\n"
            "no figure for its accuracy.",
            {{"json", "", "print the figures as JSON", ""},
             {"sentences", "N", "how many sentences (1 = the thesis sentence only)", "6"},
             {"rate", "WPM", "espeak-ng speaking rate, words per minute", "175"},
             {"no-recognition", "", "skip the (slower) recognition without transcript", ""},
             {"save", "DIR",
              "also write sentenceN.wav, sentenceN.txt (text) and "
              "sentenceN.truth.tsv (espeak phonemes: start end phoneme) to DIR",
              ""}});
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  const int max_sentences = static_cast<int>(std::size(kEvalSentences));
  Result<int> count = args.GetInt("sentences", 1, max_sentences);
  if (!count.ok()) return Fail("eval phonemes", count.status());
  Result<int> rate = args.GetInt("rate", 80, 450);
  if (!rate.ok()) return Fail("eval phonemes", rate.status());
  EspeakOptions speak;
  speak.words_per_minute = *rate;
  const bool recognition = !args.Has("no-recognition");

  Score aligned, recognized;
  std::vector<std::string> per_sentence;
  for (int k = 0; k < *count; ++k) {
    Result<SpokenText> spoken = SpeakText(kEvalSentences[k], speak);
    if (!spoken.ok()) return Fail("eval phonemes", spoken.status());
    const double duration = spoken->audio.DurationSeconds();
    if (args.Has("save")) {
      const std::string stem = args.Get("save") + "/sentence" + std::to_string(k + 1);
      Status saved = WriteWav(stem + ".wav", spoken->audio);
      std::ofstream text(stem + ".txt"), truth(stem + ".truth.tsv");
      text << kEvalSentences[k] << "\n";
      for (const auto& p : spoken->phonemes)
        truth << p.start_s << "\t" << p.end_s << "\t" << p.phoneme << "\n";
      if (saved.ok() && (!text || !truth)) saved = IoError("cannot write to " + args.Get("save"));
      if (!saved.ok()) return Fail("eval phonemes", saved);
    }
    JsonObject row;
    row.Add("text", kEvalSentences[k]).Add("seconds", duration);
    for (int mode = 0; mode < (recognition ? 2 : 1); ++mode) {
      Score& score = mode == 0 ? aligned : recognized;
      const double start = ThreadCpuSeconds();
      Result<PhonemeAnalysis> analysis =
          AnalyzePhonemes(spoken->audio, mode == 0 ? kEvalSentences[k] : "");
      score.cpu_seconds += ThreadCpuSeconds() - start;
      score.audio_seconds += duration;
      if (!analysis.ok()) {
        ++score.failures;
        std::cerr << "facecast eval phonemes: sentence " << k + 1 << ": "
                  << analysis.status().message() << "\n";
        continue;
      }
      Score one;
      ScoreRun(spoken->phonemes, *analysis, duration, &one);
      ScoreRun(spoken->phonemes, *analysis, duration, &score);
      row.Add(mode == 0 ? "aligned_mean_boundary_error_ms" : "recognized_mean_boundary_error_ms",
              Mean(one.boundary_errors_ms));
      row.Add(mode == 0 ? "aligned_viseme_accuracy" : "recognized_viseme_accuracy",
              one.frames ? double(one.viseme_matches) / one.frames : 0.0);
    }
    per_sentence.push_back(row.str());
  }

  const char* thesis =
      "HTK forced alignment of the recorded speech (§6.1); the thesis gives no accuracy figure";
  if (args.Has("json")) {
    JsonObject out;
    out.Add("thesis", thesis)
        .Add("espeak_words_per_minute", *rate)
        .AddRaw("aligned", ScoreJson(aligned));
    if (recognition) out.AddRaw("recognized", ScoreJson(recognized));
    out.AddRaw("sentences", JsonArray(per_sentence));
    std::cout << out.str() << "\n";
  } else {
    std::printf(
        "Phoneme analysis (PocketSphinx en-us) against espeak-ng ground truth, %d "
        "sentence(s) at %d wpm\nthesis: %s\n\n",
        *count, *rate, thesis);
    PrintScore("with transcript (aligned)", aligned);
    if (recognition) PrintScore("without transcript", recognized);
  }
  return aligned.failures > 0 ? 1 : 0;
}

}  // namespace

int RunPhonemes(int argc, char** argv) {
  Args args("phonemes", "AUDIO [--transcript TEXT] [--json]",
            "Timed phonemes and visemes (thesis Table 6.1) of an audio file (WAV or anything\n"
            "FFmpeg reads; resampled to 16 kHz mono) with PocketSphinx's en-us model: forced\n"
            "alignment of --transcript, phone recognition without one. Each phoneme has a\n"
            "confidence in [0, 1]; a doubtful result (low confidence, clipped audio) is printed\n"
            "with a warning on stderr, and fails with exit 1 under --strict.",
            {{"transcript", "TEXT", "what the audio says (forced alignment)", ""},
             {"json", "", "print JSON", ""},
             {"strict", "", "exit 1 when the result is flagged low-confidence", ""},
             {"min-confidence", "C", "flag results whose mean confidence is below C", "0.46"}});
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  if (args.positionals().size() != 1) {
    std::cerr << "facecast phonemes: expected one audio file\n\n" << args.Help();
    return 2;
  }
  PhonemeOptions options;
  Result<double> min_confidence = args.GetDouble("min-confidence", 0, 1);
  if (!min_confidence.ok()) return Fail("phonemes", min_confidence.status());
  options.low_confidence = *min_confidence;
  Result<AudioClip> audio = ReadAudioFile(args.positionals()[0]);
  if (!audio.ok()) return Fail("phonemes", audio.status());
  Result<PhonemeAnalysis> analysis = AnalyzePhonemes(*audio, args.Get("transcript"), options);
  if (!analysis.ok()) return Fail("phonemes", analysis.status());
  const PhonemeAnalysis& a = *analysis;
  for (const auto& w : a.warnings) std::cerr << "facecast phonemes: warning: " << w << "\n";
  if (!a.oov_words.empty()) {
    std::string list;
    for (const auto& w : a.oov_words) list += (list.empty() ? "" : ", ") + w;
    std::cerr << "facecast phonemes: note: not in the dictionary, pronounced by espeak-ng "
                 "rules: "
              << list << "\n";
  }
  const char* mode = a.mode == PhonemeMode::kAligned ? "aligned" : "recognized";
  if (args.Has("json")) {
    std::vector<std::string> warnings, oov;
    for (const auto& w : a.warnings) warnings.push_back("\"" + JsonEscape(w) + "\"");
    for (const auto& w : a.oov_words) oov.push_back("\"" + JsonEscape(w) + "\"");
    std::cout << JsonObject()
                     .Add("file", args.positionals()[0])
                     .Add("mode", mode)
                     .Add("duration_s", audio->DurationSeconds())
                     .Add("mean_confidence", a.mean_confidence)
                     .Add("low_confidence", a.low_confidence)
                     .AddRaw("warnings", JsonArray(warnings))
                     .AddRaw("oov_words", JsonArray(oov))
                     .AddRaw("phonemes", PhonemesJson(a.phonemes))
                     .AddRaw("visemes", VisemesJson(a.visemes))
                     .str()
              << "\n";
  } else {
    std::printf("%s, %.2f s, %s, mean confidence %.2f%s\n\n", args.positionals()[0].c_str(),
                audio->DurationSeconds(), mode, a.mean_confidence,
                a.low_confidence ? " (LOW CONFIDENCE)" : "");
    std::printf("%8s %8s  %-4s %5s  %s\n", "start s", "end s", "phon", "conf", "viseme");
    for (const auto& p : a.phonemes) {
      const Viseme v = VisemeForPhoneme(p.phoneme).value_or(Viseme::kSilence);
      std::printf("%8.3f %8.3f  %-4s %5.2f  %2d %s\n", p.start_s, p.end_s, p.phoneme.c_str(),
                  p.confidence, static_cast<int>(v), std::string(VisemeName(v)).c_str());
    }
    std::printf("\nvisemes:\n");
    for (const auto& v : a.visemes) {
      std::printf("%8.3f %8.3f  %2d %s\n", v.start_s, v.end_s, static_cast<int>(v.viseme),
                  std::string(VisemeName(v.viseme)).c_str());
    }
  }
  return a.low_confidence && args.Has("strict") ? 1 : 0;
}

int RunEvalPhonemes(int argc, char** argv) { return EvalPhonemes(argc, argv); }

}  // namespace facecast::tools
