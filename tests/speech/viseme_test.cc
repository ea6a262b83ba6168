// Table 6.1: every phoneme of every row maps to its viseme; timelines merge neighbours.
#include <gtest/gtest.h>

#include <set>
#include <utility>
#include <vector>

#include "facecast/capture/speech/viseme.h"

namespace facecast {
namespace {

TEST(VisemeTest, EveryRowOfTable61) {
  const std::vector<std::pair<std::vector<const char*>, Viseme>> table = {
      {{"sil", "#"}, Viseme::kSilence},
      {{"p", "b", "m"}, Viseme::kPBM},
      {{"f", "v"}, Viseme::kFV},
      {{"th", "dh"}, Viseme::kTh},
      {{"t", "d"}, Viseme::kTD},
      {{"k", "g"}, Viseme::kKG},
      {{"ch", "jh", "sh"}, Viseme::kChJhSh},
      {{"s", "z"}, Viseme::kSZ},
      {{"n", "l"}, Viseme::kNL},
      {{"r"}, Viseme::kR},
      {{"aa", "ae", "ah"}, Viseme::kA},
      {{"eh", "ax"}, Viseme::kE},
      {{"ih", "iy"}, Viseme::kI},
      {{"aw", "uh", "uw"}, Viseme::kU},
      {{"er"}, Viseme::kEr},
      {{"w"}, Viseme::kW},
      {{"oh", "ow", "oy"}, Viseme::kO},
  };
  std::set<Viseme> seen;
  for (const auto& [phonemes, viseme] : table) {
    for (const char* p : phonemes) {
      ASSERT_TRUE(VisemeForPhoneme(p).has_value()) << p;
      EXPECT_EQ(*VisemeForPhoneme(p), viseme) << p;
    }
    seen.insert(viseme);
    EXPECT_NE(VisemeName(viseme), "?");
  }
  EXPECT_EQ(seen.size(), static_cast<size_t>(kVisemeCount));
}

TEST(VisemeTest, ArpabetCaseAndStressAndExtras) {
  EXPECT_EQ(VisemeForPhoneme("AA1"), Viseme::kA);
  EXPECT_EQ(VisemeForPhoneme("IY0"), Viseme::kI);
  EXPECT_EQ(VisemeForPhoneme("SIL"), Viseme::kSilence);
  EXPECT_EQ(VisemeForPhoneme("ao"), Viseme::kO);
  EXPECT_EQ(VisemeForPhoneme("ay"), Viseme::kA);
  EXPECT_EQ(VisemeForPhoneme("ey"), Viseme::kE);
  EXPECT_EQ(VisemeForPhoneme("hh"), Viseme::kE);
  EXPECT_EQ(VisemeForPhoneme("ng"), Viseme::kKG);
  EXPECT_EQ(VisemeForPhoneme("y"), Viseme::kI);
  EXPECT_EQ(VisemeForPhoneme("zh"), Viseme::kChJhSh);
  EXPECT_FALSE(VisemeForPhoneme("qq").has_value());
  EXPECT_FALSE(VisemeForPhoneme("").has_value());
}

TEST(VisemeTest, TimelineMergesNeighbours) {
  const std::vector<TimedPhoneme> phonemes = {
      {"sil", 0.0, 0.1}, {"p", 0.1, 0.2}, {"b", 0.2, 0.3}, {"aa", 0.3, 0.5}, {"xx", 0.5, 0.6}};
  const VisemeTimeline t = VisemesFromPhonemes(phonemes);
  ASSERT_EQ(t.size(), 4u);
  EXPECT_EQ(t[1].viseme, Viseme::kPBM);
  EXPECT_DOUBLE_EQ(t[1].start_s, 0.1);
  EXPECT_DOUBLE_EQ(t[1].end_s, 0.3);
  EXPECT_DOUBLE_EQ(t[1].Middle(), 0.2);
  EXPECT_EQ(t[3].viseme, Viseme::kSilence);  // unknown -> silence
}

}  // namespace
}  // namespace facecast
