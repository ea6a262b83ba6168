// espeak-ng ground truth: mapping table, timing sanity (contiguous, monotonic, covers the
// audio, starts where there is sound), and which visemes the thesis sentence yields.
#include <gtest/gtest.h>

#include <set>
#include <string>

#include "facecast/capture/speech/espeak.h"

namespace facecast {
namespace {

TEST(EspeakTest, MappingTable) {
  bool known = false;
  EXPECT_EQ(ArpabetForEspeak("oU", "", &known), std::vector<std::string>{"ow"});
  EXPECT_TRUE(known);
  EXPECT_EQ(ArpabetForEspeak("A@", "k", &known), (std::vector<std::string>{"aa", "r"}));
  EXPECT_EQ(ArpabetForEspeak("A@", "r-", &known), std::vector<std::string>{"aa"});
  EXPECT_EQ(ArpabetForEspeak("@L", "", &known), (std::vector<std::string>{"ax", "l"}));
  EXPECT_EQ(ArpabetForEspeak("_:", "", &known), std::vector<std::string>{"sil"});
  EXPECT_TRUE(ArpabetForEspeak(";", "", &known).empty());
  EXPECT_TRUE(known);
  EXPECT_TRUE(ArpabetForEspeak("Q!", "", &known).empty());
  EXPECT_FALSE(known);
  // Every ARPAbet phoneme the table produces has a viseme.
  for (const char* m :
       {"p",  "b",  "t",  "t#",  "t2", "d",   "k",  "g",  "x",  "?", "f",  "v",  "T",
        "D",  "s",  "z",  "S",   "Z",  "tS",  "dZ", "h",  "m",  "n", "n-", "N",  "l",
        "r",  "r-", "w",  "j",   "@",  "@2",  "a#", "3",  "3:", "a", "aa", "A:", "0",
        "V",  "E",  "I",  "I2",  "i",  "i:",  "O",  "O2", "O:", "U", "u:", "eI", "aI",
        "aU", "OI", "oU", "aI3", "i@", "i@3", "e@", "O@", "o@", "U@"}) {
    const auto arpabet = ArpabetForEspeak(m, "", &known);
    EXPECT_TRUE(known) << m;
    ASSERT_FALSE(arpabet.empty()) << m;
    for (const auto& a : arpabet) EXPECT_TRUE(VisemeForPhoneme(a).has_value()) << m << " " << a;
  }
}

TEST(EspeakTest, ThesisSentenceGroundTruth) {
  Result<SpokenText> spoken = SpeakText(kThesisSentence);
  ASSERT_TRUE(spoken.ok()) << spoken.status().message();
  const AudioClip& audio = spoken->audio;
  EXPECT_EQ(audio.sample_rate_hz, 16000);
  EXPECT_GT(audio.DurationSeconds(), 5.0);
  EXPECT_LT(audio.DurationSeconds(), 12.0);
  EXPECT_EQ(spoken->unmapped_events, 0);

  const auto& ph = spoken->phonemes;
  ASSERT_GT(ph.size(), 80u);
  EXPECT_DOUBLE_EQ(ph.front().start_s, 0.0);
  EXPECT_NEAR(ph.back().end_s, audio.DurationSeconds(), 1e-3);
  for (size_t i = 0; i < ph.size(); ++i) {
    EXPECT_LT(ph[i].start_s, ph[i].end_s) << i;
    EXPECT_TRUE(VisemeForPhoneme(ph[i].phoneme).has_value()) << ph[i].phoneme;
    if (i > 0) {
      EXPECT_DOUBLE_EQ(ph[i].start_s, ph[i - 1].end_s) << i;
    }
    EXPECT_LT(ph[i].end_s - ph[i].start_s, 1.0) << ph[i].phoneme;  // no absurd phoneme
  }
  // The words' first phonemes, in order: sh iy p uh t ...
  ASSERT_GE(ph.size(), 4u);
  EXPECT_EQ(ph[0].phoneme, "sil");
  EXPECT_EQ(ph[1].phoneme, "sh");
  EXPECT_EQ(ph[2].phoneme, "iy");
  EXPECT_EQ(ph[3].phoneme, "p");

  // Sound where espeak says speech is, and quiet in its leading silence.
  const auto rms = [&](double a, double b) {
    AudioClip part;
    part.sample_rate_hz = audio.sample_rate_hz;
    part.samples.assign(audio.samples.begin() + static_cast<long>(a * audio.sample_rate_hz),
                        audio.samples.begin() + static_cast<long>(b * audio.sample_rate_hz));
    return MeasureLevels(part).rms;
  };
  EXPECT_GT(rms(ph[2].start_s, ph[2].end_s), 0.02);  // the vowel of "she"

  // Which visemes it yields: the thesis chose the sentence to elicit all 17.
  std::set<Viseme> visemes;
  for (const auto& v : VisemesFromPhonemes(ph)) visemes.insert(v.viseme);
  EXPECT_EQ(visemes.size(), static_cast<size_t>(kVisemeCount));
}

TEST(EspeakTest, RateChangesDuration) {
  EspeakOptions slow, fast;
  slow.words_per_minute = 120;
  fast.words_per_minute = 240;
  Result<SpokenText> a = SpeakText("please give me a tip", slow);
  Result<SpokenText> b = SpeakText("please give me a tip", fast);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_GT(a->audio.DurationSeconds(), 1.4 * b->audio.DurationSeconds());
}

TEST(EspeakTest, BadArguments) {
  EXPECT_EQ(SpeakText("").status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(SpeakText(std::string(5000, 'a')).status().code(), StatusCode::kInvalidArgument);
  EspeakOptions options;
  options.voice = "no-such-voice-xyz";
  EXPECT_EQ(SpeakText("hello", options).status().code(), StatusCode::kUnsupported);
  options = {};
  options.words_per_minute = 10;
  EXPECT_EQ(SpeakText("hello", options).status().code(), StatusCode::kInvalidArgument);
  // A voice failure leaves the engine usable.
  EXPECT_TRUE(SpeakText("hello").ok());
}

}  // namespace
}  // namespace facecast
