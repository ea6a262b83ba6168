// Phonemes and visemes (thesis §6.1, Table 6.1): the 17 visemes, the phoneme-to-viseme
// mapping, and the timed phoneme/viseme sequences that speech analysis produces and visual
// speech synthesis consumes. Times are seconds from the start of the audio.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace facecast {

/// The 17 visemes of Table 6.1, numbered as in the thesis (0 = silence / neutral mouth).
enum class Viseme : uint8_t {
  kSilence = 0,  ///< # / sil: neutral, closed relaxed mouth
  kPBM = 1,      ///< p, b, m: lips pressed together
  kFV = 2,       ///< f, v: lower lip tucked under the upper teeth
  kTh = 3,       ///< th, dh: tongue between the teeth
  kTD = 4,       ///< t, d
  kKG = 5,       ///< k, g
  kChJhSh = 6,   ///< ch, jh, sh: protruded, rounded-open lips
  kSZ = 7,       ///< s, z: spread lips, teeth together
  kNL = 8,       ///< n, l
  kR = 9,        ///< r
  kA = 10,       ///< aa, ae, ah: wide open jaw
  kE = 11,       ///< eh, ax
  kI = 12,       ///< ih, iy: spread lips
  kU = 13,       ///< aw, uh, uw: rounded lips
  kEr = 14,      ///< er
  kW = 15,       ///< w: tightly rounded lips
  kO = 16,       ///< oh, ow, oy: rounded open lips
};
inline constexpr int kVisemeCount = 17;

/// Short name of a viseme as in Table 6.1 ("sil", "p,b,m", ...).
std::string_view VisemeName(Viseme viseme);

/// Maps a phoneme to its viseme. Accepts the ARPAbet symbols of the CMU dictionary used by
/// PocketSphinx's en-us model (case-insensitive, stress digits ignored: "AA1" == "aa") and
/// the BEEP symbols of Table 6.1. ARPAbet symbols the table does not list are mapped to the
/// nearest mouth shape (ao→O, ay→A, ey→E, hh→E, ng→kKG, y→kI, zh→kChJhSh),
/// documented in docs/speech.md. Returns nullopt for an unknown symbol.
std::optional<Viseme> VisemeForPhoneme(std::string_view phoneme);

/// One phoneme with its time span in the audio.
struct TimedPhoneme {
  std::string phoneme;      ///< ARPAbet symbol, lower case, no stress digit ("sil" = pause)
  double start_s = 0.0;     ///< start time, seconds
  double end_s = 0.0;       ///< end time, seconds (> start_s)
  double confidence = 1.0;  ///< posterior-like score in [0, 1]; 1 for ground truth
};

/// One viseme with its time span; consecutive phonemes of one viseme are merged.
struct TimedViseme {
  Viseme viseme = Viseme::kSilence;
  double start_s = 0.0;  ///< t^s_i, seconds
  double end_s = 0.0;    ///< t^e_i, seconds
  /// The static viseme instant t_i = (t^s_i + t^e_i) / 2 of §6.2.
  double Middle() const { return 0.5 * (start_s + end_s); }
};

using VisemeTimeline = std::vector<TimedViseme>;

/// Maps phonemes to visemes and merges neighbours with the same viseme. Unknown phonemes
/// are treated as silence.
VisemeTimeline VisemesFromPhonemes(const std::vector<TimedPhoneme>& phonemes);

/// The thesis sentence that elicits all 17 visemes (§6.1).
inline constexpr std::string_view kThesisSentence =
    "She put the red textbook on top of the cold bed and said with a loud voice, sir do not "
    "park that car in the gap and please give me a tip.";

}  // namespace facecast
