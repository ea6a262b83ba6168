// espeak-ng synthesis with phoneme events (synchronous mode: the callback receives the audio
// and the events in order), mapped to ARPAbet ground truth.
#include "facecast/capture/speech/espeak.h"

#include <espeak-ng/speak_lib.h>

#include <algorithm>
#include <array>
#include <cstring>
#include <mutex>

namespace facecast {
namespace {

// espeak English mnemonic -> one or two ARPAbet phonemes. `r_coloured`: the second phoneme
// is an "r" that espeak spells separately ("r-") before a vowel or at a word end; it is
// dropped when the next event is that r.
struct EspeakEntry {
  std::string_view mnemonic;
  std::string_view first;
  std::string_view second;  // empty: a single phoneme
  bool r_coloured = false;
};

// Covers the phonemes of espeak-ng 1.51's en / en-us phoneme tables (ph_english,
// ph_english_us). docs/speech.md has the same table with IPA and examples.
constexpr EspeakEntry kEspeakTable[] = {
    // Consonants.
    {"p", "p", ""},
    {"b", "b", ""},
    {"t", "t", ""},
    {"t#", "t", ""},
    {"t2", "t", ""},
    {"d", "d", ""},
    {"d#", "d", ""},
    {"k", "k", ""},
    {"g", "g", ""},
    {"x", "k", ""},
    {"?", "t", ""},  // glottal stop in "button": CMU spells it T
    {"f", "f", ""},
    {"v", "v", ""},
    {"T", "th", ""},
    {"D", "dh", ""},
    {"s", "s", ""},
    {"z", "z", ""},
    {"S", "sh", ""},
    {"Z", "zh", ""},
    {"tS", "ch", ""},
    {"dZ", "jh", ""},
    {"h", "hh", ""},
    {"m", "m", ""},
    {"n", "n", ""},
    {"n-", "n", ""},
    {"N", "ng", ""},
    {"l", "l", ""},
    {"l/", "l", ""},
    {"l/2", "l", ""},
    {"r", "r", ""},
    {"r-", "r", ""},
    {"w", "w", ""},
    {"W", "w", ""},
    {"j", "y", ""},
    // Schwas and reduced vowels (Table 6.1: ax).
    {"@", "ax", ""},
    {"@2", "ax", ""},
    {"@5", "ax", ""},
    {"@-", "ax", ""},
    {"a#", "ax", ""},
    {"@L", "ax", "l"},
    {"3", "er", ""},
    {"3:", "er", ""},
    {"VR", "er", ""},
    // Monophthongs.
    {"a", "ae", ""},
    {"aa", "ae", ""},
    {"A:", "aa", ""},
    {"A", "aa", ""},
    {"0", "aa", ""},
    {"0#", "aa", ""},
    {"V", "ah", ""},
    {"E", "eh", ""},
    {"E2", "eh", ""},
    {"E#", "eh", ""},
    {"e", "eh", ""},
    {"I", "ih", ""},
    {"I#", "ih", ""},
    {"I2", "ih", ""},
    {"i", "iy", ""},
    {"i:", "iy", ""},
    {"O", "ao", ""},
    {"O2", "ao", ""},
    {"O:", "ao", ""},
    {"U", "uh", ""},
    {"u", "uw", ""},
    {"u:", "uw", ""},
    // Diphthongs.
    {"eI", "ey", ""},
    {"aI", "ay", ""},
    {"aU", "aw", ""},
    {"OI", "oy", ""},
    {"oU", "ow", ""},
    {"aI3", "ay", "er"},
    {"aI@", "ay", "er"},
    {"aU3", "aw", "er"},
    {"aU@", "aw", "er"},
    {"i@", "iy", "ax"},
    // r-coloured vowels.
    {"A@", "aa", "r", true},
    {"e@", "eh", "r", true},
    {"i@3", "ih", "r", true},
    {"O@", "ao", "r", true},
    {"o@", "ao", "r", true},
    {"U@", "uh", "r", true},
};

// Share of an event's duration given to the first of two phonemes.
constexpr double kFirstShare = 0.6;

bool IsPause(std::string_view m) { return !m.empty() && m[0] == '_'; }
bool IsSilentMarker(std::string_view m) {
  return m == ";" || m == "'" || m == "," || m == "=" || m == "|";
}

// espeak-ng is one global engine: one caller at a time, and the callback collects into the
// collector of the call in progress.
std::mutex g_espeak_mutex;
int g_espeak_rate = 0;  // 0: not initialised; -1: failed

struct Collector {
  std::vector<int16_t> pcm;
  std::vector<std::pair<std::string, int64_t>> events;  // mnemonic, sample at 22050 Hz
  size_t max_samples = 0;
  bool overflow = false;
};
Collector* g_collector = nullptr;

int SynthCallback(short* wav, int count, espeak_EVENT* events) {
  Collector* c = g_collector;
  if (c == nullptr) return 1;
  if (wav != nullptr && count > 0) {
    if (c->pcm.size() + static_cast<size_t>(count) > c->max_samples) {
      c->overflow = true;
      return 1;  // abort synthesis
    }
    c->pcm.insert(c->pcm.end(), wav, wav + count);
  }
  for (espeak_EVENT* e = events; e != nullptr && e->type != espeakEVENT_LIST_TERMINATED; ++e) {
    if (e->type != espeakEVENT_PHONEME) continue;
    char name[9] = {0};
    std::memcpy(name, e->id.string, 8);
    // `sample` is the exact position at the engine's rate; audio_position is whole ms.
    const int64_t at =
        e->sample > 0 ? e->sample : static_cast<int64_t>(e->audio_position) * g_espeak_rate / 1000;
    c->events.emplace_back(name, at);
  }
  return 0;
}

// Initialises the engine once and selects `voice`; the caller holds g_espeak_mutex.
Status InitialiseLocked(const std::string& voice) {
  if (g_espeak_rate == 0) {
    const int rate =
        espeak_Initialize(AUDIO_OUTPUT_SYNCHRONOUS, 0, nullptr,
                          espeakINITIALIZE_PHONEME_EVENTS | espeakINITIALIZE_DONT_EXIT);
    g_espeak_rate = rate > 0 ? rate : -1;
    if (rate > 0) espeak_SetSynthCallback(&SynthCallback);
  }
  if (g_espeak_rate < 0)
    return Internal("espeak-ng failed to initialise (espeak-ng-data missing?)");
  if (espeak_SetVoiceByName(voice.c_str()) != EE_OK) {
    return Unsupported("espeak-ng voice '" + voice + "' is not installed");
  }
  return Status::Ok();
}

}  // namespace

Result<std::vector<std::string>> EspeakPronunciation(std::string_view text,
                                                     const std::string& voice) {
  if (text.empty() || text.size() > 256) return InvalidArgument("text empty or over 256 bytes");
  if (text.find('\0') != std::string_view::npos) return InvalidArgument("text contains NUL");
  std::lock_guard<std::mutex> lock(g_espeak_mutex);
  FACECAST_RETURN_IF_ERROR(InitialiseLocked(voice));
  const std::string copy(text);
  std::vector<std::string> mnemonics;
  const void* cursor = copy.c_str();
  // Mnemonics separated by spaces (bits 8-23 of phonememode); one clause per call.
  for (int clauses = 0; cursor != nullptr && clauses < 256; ++clauses) {
    const char* phonemes = espeak_TextToPhonemes(&cursor, espeakCHARS_UTF8, ' ' << 8);
    if (phonemes == nullptr) break;
    std::string token;
    for (const char* c = phonemes;; ++c) {
      if (*c == ' ' || *c == '\0') {
        // Stress marks prefix the syllable's vowel.
        size_t skip = token.find_first_not_of("',%=");
        if (skip != std::string::npos) mnemonics.push_back(token.substr(skip));
        token.clear();
        if (*c == '\0') break;
      } else {
        token.push_back(*c);
      }
    }
  }
  std::vector<std::string> arpabet;
  for (size_t i = 0; i < mnemonics.size(); ++i) {
    bool known = true;
    const std::string next = i + 1 < mnemonics.size() ? mnemonics[i + 1] : "";
    for (auto& a : ArpabetForEspeak(mnemonics[i], next, &known)) {
      if (a != "sil") arpabet.push_back(a);
    }
  }
  return arpabet;
}

Status EspeakOptions::Validate() const {
  if (voice.empty() || voice.size() > 64) return InvalidArgument("voice name empty or too long");
  if (words_per_minute < 80 || words_per_minute > 450) {
    return InvalidArgument("words_per_minute must be in 80..450");
  }
  if (pitch < 0 || pitch > 100) return InvalidArgument("pitch must be in 0..100");
  if (output_rate_hz < 8000 || output_rate_hz > 48000) {
    return InvalidArgument("output_rate_hz must be in 8000..48000");
  }
  if (max_text_bytes == 0 || max_text_bytes > (1u << 20)) {
    return InvalidArgument("max_text_bytes must be in 1..1048576");
  }
  return Status::Ok();
}

std::vector<std::string> ArpabetForEspeak(std::string_view mnemonic, std::string_view next,
                                          bool* known) {
  *known = true;
  if (IsPause(mnemonic)) return {"sil"};
  if (IsSilentMarker(mnemonic)) return {};
  for (const auto& e : kEspeakTable) {
    if (e.mnemonic != mnemonic) continue;
    std::vector<std::string> out{std::string(e.first)};
    const bool drop_r = e.r_coloured && (next == "r" || next == "r-");
    if (!e.second.empty() && !drop_r) out.emplace_back(e.second);
    return out;
  }
  *known = false;
  return {};
}

Result<SpokenText> SpeakText(std::string_view text, const EspeakOptions& options) {
  FACECAST_RETURN_IF_ERROR(options.Validate());
  if (text.empty()) return InvalidArgument("empty text");
  if (text.size() > options.max_text_bytes) {
    return InvalidArgument("text longer than " + std::to_string(options.max_text_bytes) + " bytes");
  }
  if (text.find('\0') != std::string_view::npos) return InvalidArgument("text contains NUL");

  std::lock_guard<std::mutex> lock(g_espeak_mutex);
  FACECAST_RETURN_IF_ERROR(InitialiseLocked(options.voice));
  espeak_SetParameter(espeakRATE, options.words_per_minute, 0);
  espeak_SetParameter(espeakPITCH, options.pitch, 0);

  // A generous bound on the audio of a text: 1 s per 4 bytes plus 5 s, at the slowest rate.
  Collector collector;
  const double max_seconds = 5.0 + static_cast<double>(text.size()) / 4.0 * (450.0 / 80.0);
  collector.max_samples = static_cast<size_t>(max_seconds * g_espeak_rate);
  g_collector = &collector;
  const std::string copy(text);
  const espeak_ERROR err = espeak_Synth(copy.c_str(), copy.size() + 1, 0, POS_CHARACTER, 0,
                                        espeakCHARS_UTF8, nullptr, nullptr);
  espeak_Synchronize();
  g_collector = nullptr;
  if (err != EE_OK) return Internal("espeak_Synth failed");
  if (collector.overflow) return ResourceExhausted("espeak-ng produced implausibly long audio");
  if (collector.pcm.empty()) return InvalidArgument("espeak-ng produced no audio for the text");

  SpokenText spoken;
  AudioClip native;
  native.sample_rate_hz = g_espeak_rate;
  native.samples = std::move(collector.pcm);
  const double duration = native.DurationSeconds();
  Result<AudioClip> clip = ResampleAudio(native, options.output_rate_hz);
  if (!clip.ok()) return clip.status();
  spoken.audio = std::move(clip).value();

  // Phoneme i spans [event_i, event_{i+1}); the first phoneme is preceded by silence and the
  // last one ends at the end of the audio.
  std::vector<TimedPhoneme>& out = spoken.phonemes;
  auto append = [&](const std::string& phoneme, double start, double end) {
    if (end <= start) return;
    if (!out.empty() && out.back().phoneme == "sil" && phoneme == "sil") {
      out.back().end_s = end;
      return;
    }
    out.push_back({phoneme, start, end, 1.0});
  };
  const auto& events = collector.events;
  const double first =
      events.empty() ? duration : std::min(duration, events[0].second / double(g_espeak_rate));
  append("sil", 0.0, first);
  for (size_t i = 0; i < events.size(); ++i) {
    const double start = std::min(duration, events[i].second / double(g_espeak_rate));
    const double end = i + 1 < events.size()
                           ? std::min(duration, events[i + 1].second / double(g_espeak_rate))
                           : duration;
    spoken.events.push_back({events[i].first, start});
    // Both branches a string_view: a std::string/"" ternary would bind to a temporary.
    const std::string_view next =
        i + 1 < events.size() ? std::string_view(events[i + 1].first) : std::string_view();
    bool known = true;
    const std::vector<std::string> arpabet = ArpabetForEspeak(events[i].first, next, &known);
    if (!known) ++spoken.unmapped_events;
    if (arpabet.empty()) {
      // No sound of its own: its time belongs to the phoneme before.
      if (!out.empty())
        out.back().end_s = std::max(out.back().end_s, end);
      else
        append("sil", start, end);
      continue;
    }
    if (arpabet.size() == 1) {
      append(arpabet[0], start, end);
    } else {
      const double split = start + kFirstShare * (end - start);
      append(arpabet[0], start, split);
      append(arpabet[1], split, end);
    }
  }
  if (out.empty()) out.push_back({"sil", 0.0, duration, 1.0});
  // Keep the timeline contiguous over the whole clip (rounding of the resampled length).
  out.back().end_s = std::max(out.back().start_s + 1e-6, spoken.audio.DurationSeconds());
  return spoken;
}

}  // namespace facecast
