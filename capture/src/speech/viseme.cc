#include "facecast/capture/speech/viseme.h"

#include <array>
#include <cctype>

namespace facecast {
namespace {

struct PhonemeViseme {
  std::string_view phoneme;
  Viseme viseme;
};

// Table 6.1 in ARPAbet/BEEP spelling, then the ARPAbet symbols the table omits.
constexpr std::array<PhonemeViseme, 44> kPhonemeVisemes = {{
    {"sil", Viseme::kSilence},
    {"#", Viseme::kSilence},
    {"sp", Viseme::kSilence},
    {"p", Viseme::kPBM},
    {"b", Viseme::kPBM},
    {"m", Viseme::kPBM},
    {"f", Viseme::kFV},
    {"v", Viseme::kFV},
    {"th", Viseme::kTh},
    {"dh", Viseme::kTh},
    {"t", Viseme::kTD},
    {"d", Viseme::kTD},
    {"k", Viseme::kKG},
    {"g", Viseme::kKG},
    {"ch", Viseme::kChJhSh},
    {"jh", Viseme::kChJhSh},
    {"sh", Viseme::kChJhSh},
    {"s", Viseme::kSZ},
    {"z", Viseme::kSZ},
    {"n", Viseme::kNL},
    {"l", Viseme::kNL},
    {"r", Viseme::kR},
    {"aa", Viseme::kA},
    {"ae", Viseme::kA},
    {"ah", Viseme::kA},
    {"eh", Viseme::kE},
    {"ax", Viseme::kE},
    {"ih", Viseme::kI},
    {"iy", Viseme::kI},
    {"aw", Viseme::kU},
    {"uh", Viseme::kU},
    {"uw", Viseme::kU},
    {"er", Viseme::kEr},
    {"w", Viseme::kW},
    {"oh", Viseme::kO},
    {"ow", Viseme::kO},
    {"oy", Viseme::kO},
    // Not in Table 6.1: nearest mouth shape.
    {"ao", Viseme::kO},
    {"ay", Viseme::kA},
    {"ey", Viseme::kE},
    {"hh", Viseme::kE},
    {"ng", Viseme::kKG},
    {"y", Viseme::kI},
    {"zh", Viseme::kChJhSh},
}};

constexpr std::array<std::string_view, kVisemeCount> kVisemeNames = {
    "sil", "p,b,m",    "f,v",   "th,dh", "t,d",      "k,g", "ch,jh,sh", "s,z",     "n,l",
    "r",   "aa,ae,ah", "eh,ax", "ih,iy", "aw,uh,uw", "er",  "w",        "oh,ow,oy"};

}  // namespace

std::string_view VisemeName(Viseme viseme) {
  const auto index = static_cast<size_t>(viseme);
  return index < kVisemeNames.size() ? kVisemeNames[index] : std::string_view("?");
}

std::optional<Viseme> VisemeForPhoneme(std::string_view phoneme) {
  std::string key;
  for (char c : phoneme) {
    if (std::isdigit(static_cast<unsigned char>(c))) continue;  // ARPAbet stress marker
    key.push_back(static_cast<char>(std::tolower(static_cast<unsigned char>(c))));
  }
  for (const auto& entry : kPhonemeVisemes) {
    if (entry.phoneme == key) return entry.viseme;
  }
  return std::nullopt;
}

VisemeTimeline VisemesFromPhonemes(const std::vector<TimedPhoneme>& phonemes) {
  VisemeTimeline timeline;
  for (const auto& phoneme : phonemes) {
    const Viseme viseme = VisemeForPhoneme(phoneme.phoneme).value_or(Viseme::kSilence);
    if (!timeline.empty() && timeline.back().viseme == viseme) {
      timeline.back().end_s = phoneme.end_s;
      continue;
    }
    timeline.push_back({viseme, phoneme.start_s, phoneme.end_s});
  }
  return timeline;
}

}  // namespace facecast
