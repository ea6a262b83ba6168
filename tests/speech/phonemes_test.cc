// PocketSphinx analysis on espeak-ng speech with known phoneme timing: forced-alignment
// accuracy bounds (measured with `facecast eval phonemes`, docs/speech.md, with margin),
// recognition sanity, and bad input: silent, too short, clipped, noise, mismatched
// transcript, out-of-vocabulary words.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>

#include "facecast/capture/speech/espeak.h"
#include "facecast/capture/speech/phonemes.h"

namespace facecast {
namespace {

// Mean absolute start-time difference over phonemes with the same label at the same rank
// among the non-silence phonemes (both sequences come from the same words, so they agree
// almost everywhere; mismatched labels are skipped).
double MeanStartErrorMs(const std::vector<TimedPhoneme>& truth,
                        const std::vector<TimedPhoneme>& hyp, int* compared) {
  std::vector<TimedPhoneme> t, h;
  for (const auto& p : truth)
    if (p.phoneme != "sil") t.push_back(p);
  for (const auto& p : hyp)
    if (p.phoneme != "sil") h.push_back(p);
  double sum = 0;
  *compared = 0;
  for (size_t i = 0; i < std::min(t.size(), h.size()); ++i) {
    if (t[i].phoneme != h[i].phoneme) continue;
    sum += std::abs(t[i].start_s - h[i].start_s);
    ++*compared;
  }
  return *compared ? 1000 * sum / *compared : 1e9;
}

double VisemeAccuracy(const std::vector<TimedPhoneme>& truth, const std::vector<TimedPhoneme>& hyp,
                      double duration) {
  auto at = [](const std::vector<TimedPhoneme>& p, double t) {
    for (const auto& x : p)
      if (t < x.end_s) return VisemeForPhoneme(x.phoneme).value_or(Viseme::kSilence);
    return Viseme::kSilence;
  };
  int match = 0, frames = 0;
  for (double t = 0.005; t < duration; t += 0.01, ++frames) match += at(truth, t) == at(hyp, t);
  return static_cast<double>(match) / frames;
}

void ExpectContiguous(const PhonemeAnalysis& a, double duration) {
  ASSERT_FALSE(a.phonemes.empty());
  EXPECT_DOUBLE_EQ(a.phonemes.front().start_s, 0.0);
  EXPECT_NEAR(a.phonemes.back().end_s, duration, 1e-6);
  for (size_t i = 0; i < a.phonemes.size(); ++i) {
    EXPECT_LT(a.phonemes[i].start_s, a.phonemes[i].end_s);
    EXPECT_GE(a.phonemes[i].confidence, 0.0);
    EXPECT_LE(a.phonemes[i].confidence, 1.0);
    if (i > 0) {
      EXPECT_DOUBLE_EQ(a.phonemes[i].start_s, a.phonemes[i - 1].end_s);
    }
  }
}

TEST(PhonemesTest, TranscriptWords) {
  EXPECT_EQ(TranscriptWords("She put, the 'red' textbook! It's"),
            (std::vector<std::string>{"she", "put", "the", "red", "textbook", "it's"}));
  EXPECT_TRUE(TranscriptWords(" ,.;! ").empty());
}

TEST(PhonemesTest, ForcedAlignmentOfTheThesisSentence) {
  Result<SpokenText> spoken = SpeakText(kThesisSentence);
  ASSERT_TRUE(spoken.ok()) << spoken.status().message();
  Result<PhonemeAnalysis> a = AnalyzePhonemes(spoken->audio, kThesisSentence);
  ASSERT_TRUE(a.ok()) << a.status().message();
  EXPECT_EQ(a->mode, PhonemeMode::kAligned);
  EXPECT_TRUE(a->oov_words.empty());
  ExpectContiguous(*a, spoken->audio.DurationSeconds());
  int compared = 0;
  const double error_ms = MeanStartErrorMs(spoken->phonemes, a->phonemes, &compared);
  const double accuracy =
      VisemeAccuracy(spoken->phonemes, a->phonemes, spoken->audio.DurationSeconds());
  RecordProperty("mean_start_error_ms", std::to_string(error_ms));
  RecordProperty("viseme_accuracy", std::to_string(accuracy));
  EXPECT_GT(compared, 60);
  EXPECT_LT(error_ms, ALIGN_ERROR_BOUND_MS);
  EXPECT_GT(accuracy, ALIGN_VISEME_BOUND);
  EXPECT_FALSE(a->low_confidence) << a->mean_confidence;
  EXPECT_EQ(a->visemes.size(), VisemesFromPhonemes(a->phonemes).size());
}

TEST(PhonemesTest, RecognitionWithoutTranscript) {
  Result<SpokenText> spoken = SpeakText("Please give me a tip.");
  ASSERT_TRUE(spoken.ok());
  Result<PhonemeAnalysis> a = AnalyzePhonemes(spoken->audio, "");
  ASSERT_TRUE(a.ok()) << a.status().message();
  EXPECT_EQ(a->mode, PhonemeMode::kRecognized);
  ExpectContiguous(*a, spoken->audio.DurationSeconds());
  const double accuracy =
      VisemeAccuracy(spoken->phonemes, a->phonemes, spoken->audio.DurationSeconds());
  RecordProperty("viseme_accuracy", std::to_string(accuracy));
  EXPECT_GT(accuracy, RECOGNITION_VISEME_BOUND);
}

TEST(PhonemesTest, SilentAudioIsRefused) {
  AudioClip silent;
  silent.samples.assign(16000, 0);
  Result<PhonemeAnalysis> a = AnalyzePhonemes(silent, "");
  ASSERT_FALSE(a.ok());
  EXPECT_EQ(a.status().code(), StatusCode::kInvalidData);
  EXPECT_NE(a.status().message().find("silent"), std::string::npos);
}

TEST(PhonemesTest, TooShortAudioIsRefused) {
  AudioClip clip;
  clip.samples.assign(1600, 1000);  // 0.1 s
  Result<PhonemeAnalysis> a = AnalyzePhonemes(clip, "hello");
  ASSERT_FALSE(a.ok());
  EXPECT_EQ(a.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(a.status().message().find("too short"), std::string::npos);
  EXPECT_FALSE(AnalyzePhonemes(AudioClip{}, "").ok());
}

TEST(PhonemesTest, NoiseIsFlaggedOrRefused) {
  AudioClip noise;
  noise.samples.resize(32000);
  std::mt19937 rng(7);
  std::normal_distribution<double> n(0, 3000);
  for (auto& s : noise.samples) s = static_cast<int16_t>(std::clamp(n(rng), -32000.0, 32000.0));
  Result<PhonemeAnalysis> recognized = AnalyzePhonemes(noise, "");
  if (recognized.ok()) {
    EXPECT_TRUE(recognized->low_confidence) << recognized->mean_confidence;
  }
  Result<PhonemeAnalysis> aligned = AnalyzePhonemes(noise, "please give me a tip");
  if (aligned.ok()) {
    EXPECT_TRUE(aligned->low_confidence) << aligned->mean_confidence;
  } else {
    EXPECT_EQ(aligned.status().code(), StatusCode::kInvalidData);
  }
}

TEST(PhonemesTest, ClippedAudioIsFlagged) {
  Result<SpokenText> spoken = SpeakText("Please give me a tip.");
  ASSERT_TRUE(spoken.ok());
  AudioClip clipped = spoken->audio;
  for (auto& s : clipped.samples) s = static_cast<int16_t>(std::clamp(s * 20, -32767, 32767));
  Result<PhonemeAnalysis> a = AnalyzePhonemes(clipped, "please give me a tip");
  ASSERT_TRUE(a.ok()) << a.status().message();
  EXPECT_TRUE(a->low_confidence);
  ASSERT_FALSE(a->warnings.empty());
  EXPECT_NE(a->warnings[0].find("clipped"), std::string::npos);
}

TEST(PhonemesTest, MismatchedTranscriptIsFlaggedOrRefused) {
  Result<SpokenText> spoken = SpeakText("Please give me a tip.");
  ASSERT_TRUE(spoken.ok());
  const char* wrong = "the birch canoe slid on the smooth planks";
  Result<PhonemeAnalysis> a = AnalyzePhonemes(spoken->audio, wrong);
  if (a.ok()) {
    EXPECT_TRUE(a->low_confidence) << a->mean_confidence;
  } else {
    EXPECT_EQ(a.status().code(), StatusCode::kInvalidData);
    EXPECT_NE(a.status().message().find("transcript"), std::string::npos);
  }
}

// A short wrong transcript on a long sentence: the search finds a path (with confidence
// 0.47, above the threshold), but most of the speech ends up aligned to silence.
TEST(PhonemesTest, ShortWrongTranscriptOnLongSpeechIsFlagged) {
  Result<SpokenText> spoken = SpeakText(kThesisSentence);
  ASSERT_TRUE(spoken.ok());
  Result<PhonemeAnalysis> a =
      AnalyzePhonemes(spoken->audio, "Rice is often served in round bowls.");
  ASSERT_TRUE(a.ok()) << a.status().message();
  EXPECT_TRUE(a->low_confidence);
  ASSERT_FALSE(a->warnings.empty());
  EXPECT_NE(a->warnings[0].find("does not seem to match"), std::string::npos) << a->warnings[0];
}

TEST(PhonemesTest, OutOfVocabularyWordsArePronouncedByEspeak) {
  Result<SpokenText> spoken = SpeakText("Ypsilos gave me a tip.");
  ASSERT_TRUE(spoken.ok());
  Result<PhonemeAnalysis> a = AnalyzePhonemes(spoken->audio, "Ypsilos gave me a tip.");
  ASSERT_TRUE(a.ok()) << a.status().message();
  EXPECT_EQ(a->oov_words, std::vector<std::string>{"ypsilos"});
  ExpectContiguous(*a, spoken->audio.DurationSeconds());
}

TEST(PhonemesTest, BadOptionsAndTranscripts) {
  AudioClip clip;
  clip.samples.assign(16000, 500);
  PhonemeOptions options;
  options.align_beam = 2;
  EXPECT_EQ(AnalyzePhonemes(clip, "", options).status().code(), StatusCode::kInvalidArgument);
  options = {};
  options.acoustic_model_dir = "/nonexistent/model";
  EXPECT_EQ(AnalyzePhonemes(clip, "", options).status().code(), StatusCode::kIoError);
  EXPECT_EQ(AnalyzePhonemes(clip, " ... ").status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(AnalyzePhonemes(clip, std::string(5000, 'a')).status().code(),
            StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace facecast
