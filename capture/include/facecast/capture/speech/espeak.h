// Synthetic speech with known phoneme timing (ground truth for thesis §6.1): espeak-ng speaks
// a text and reports a phoneme event at the sample where each phoneme starts. The events are
// mapped from espeak's English phoneme mnemonics to the ARPAbet symbols of the CMU dictionary
// (table in docs/speech.md), so that VisemesFromPhonemes applies directly.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "facecast/capture/speech/audio.h"
#include "facecast/capture/speech/viseme.h"
#include "facecast/model/status.h"

namespace facecast {

/// How SpeakText synthesises.
struct EspeakOptions {
  /// espeak-ng voice name. Default "en-us" (matches PocketSphinx's en-us model).
  std::string voice = "en-us";
  /// Speaking rate, words per minute, 80..450. Default 175 (espeak's own default).
  int words_per_minute = 175;
  /// Base pitch, 0..100. Default 50 (espeak's default).
  int pitch = 50;
  /// Rate of the returned clip, Hz (espeak renders at 22050 Hz and the clip is resampled).
  /// Default 16000 (PocketSphinx).
  int output_rate_hz = kSpeechSampleRateHz;
  /// Longest text accepted, bytes. Default 4096.
  size_t max_text_bytes = 4096;

  Status Validate() const;
};

/// One espeak phoneme event as espeak reported it (before mapping), for inspection.
struct EspeakPhoneme {
  std::string mnemonic;  ///< espeak's name, e.g. "oU", "A@", "_:"
  double start_s = 0.0;  ///< seconds from the start of the clip
};

/// The speech of one text and its ground-truth phoneme timeline.
struct SpokenText {
  AudioClip audio;  ///< mono, EspeakOptions::output_rate_hz
  /// ARPAbet phonemes ("sil" for pauses and the leading/trailing silence), contiguous:
  /// phonemes[0].start_s == 0, each end equals the next start, the last ends at the
  /// clip's duration. confidence = 1.
  std::vector<TimedPhoneme> phonemes;
  std::vector<EspeakPhoneme> events;  ///< espeak's raw phoneme events, in order
  int unmapped_events =
      0;  ///< events whose mnemonic has no ARPAbet entry (merged into the previous phoneme)
};

/// Speaks `text` with espeak-ng. Thread-safe (espeak-ng is global state; calls are
/// serialised). Errors: kInvalidArgument (empty or over-long text, bad options),
/// kUnsupported (voice not installed), kInternal (espeak-ng failed to initialise).
Result<SpokenText> SpeakText(std::string_view text, const EspeakOptions& options = {});

/// The ARPAbet phonemes (lower case) one espeak English mnemonic stands for: usually one,
/// two for r-coloured vowels and syllabic l ("A@" -> aa r, "@L" -> ax l), none for markers
/// that carry no sound of their own (";", "'"), {"sil"} for pauses ("_", "_:", "_!").
/// `next` is the following mnemonic ("A@" before "r-" is just aa). Empty + *known = false
/// for a mnemonic the table does not list.
std::vector<std::string> ArpabetForEspeak(std::string_view mnemonic, std::string_view next,
                                          bool* known);

/// The ARPAbet pronunciation of `text` by espeak-ng's letter-to-sound rules (for words a
/// dictionary lacks), lower case, without pauses. Thread-safe. kInvalidArgument for empty or
/// over-long (> 256 bytes) text, kUnsupported for a voice that is not installed.
Result<std::vector<std::string>> EspeakPronunciation(std::string_view text,
                                                     const std::string& voice = "en-us");

}  // namespace facecast
