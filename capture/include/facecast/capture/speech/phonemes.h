// Phoneme analysis of speech audio with PocketSphinx (thesis §6.1, where HTK did the job):
// forced alignment of a transcript, or phone recognition when there is none, giving timed
// ARPAbet phonemes with confidences and the Table 6.1 viseme timeline.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "facecast/capture/speech/audio.h"
#include "facecast/capture/speech/viseme.h"
#include "facecast/model/status.h"

namespace facecast {

/// How AnalyzePhonemes runs the decoder. Paths default to Debian's pocketsphinx-en-us.
struct PhonemeOptions {
  /// Folder of the en-us acoustic model (mdef, means, ...). Default: the package's.
  std::string acoustic_model_dir = "/usr/share/pocketsphinx/model/en-us/en-us";
  /// CMU pronouncing dictionary ("word PH PH ..."; variants "word(2)"). Default: the package's.
  std::string dictionary_path = "/usr/share/pocketsphinx/model/en-us/cmudict-en-us.dict";
  /// Phone n-gram model for recognition without a transcript (allphone search).
  std::string phone_lm_path = "/usr/share/pocketsphinx/model/en-us/en-us-phone.lm.bin";
  /// Beam of the alignment search (ratio to the best path, smaller = wider). Default 1e-80;
  /// when no path through the grammar survives it, the search is repeated once with the
  /// square of the beam (espeak's synthetic voice is far from the model's training speech).
  double align_beam = 1e-80;
  /// Beam of the allphone recognition search. Default 1e-10 (1e-20 costs 4x the CPU time
  /// for similar phones; see docs/speech.md).
  double recognition_beam = 1e-10;
  /// Language weight of the allphone search. Default 2.0.
  double recognition_lw = 2.0;
  /// Clips shorter than this are refused, seconds. Default 0.3.
  double min_duration_s = 0.3;
  /// Clips whose RMS is below this (full scale 1) are refused as silent. Default 1e-4 (-80 dBFS).
  double silence_rms = 1e-4;
  /// A result whose mean phoneme confidence is below this is flagged low-confidence.
  /// Default 0.46, measured in docs/speech.md on 7 espeak sentences: force-aligned with
  /// their own transcript they scored 0.479-0.610, with another sentence's transcript
  /// 0.359-0.440 (3 of 7; the other 4 found no path and were refused); recognition scored
  /// 0.57-0.69 on speech and 0.0 on white noise.
  double low_confidence = 0.46;
  /// An alignment that puts more than this fraction of the loud 10 ms frames (RMS above a
  /// tenth of the loudest frame's) into silence is flagged: the transcript does not match.
  /// Default 0.15 (docs/speech.md has the measured fractions).
  double max_loud_silence = 0.15;
  /// Longest transcript accepted, bytes. Default 4096.
  size_t max_transcript_bytes = 4096;

  Status Validate() const;
};

/// How the phonemes were found.
enum class PhonemeMode {
  kAligned,     ///< forced alignment of the transcript
  kRecognized,  ///< phone recognition (no transcript)
};

/// The result of AnalyzePhonemes.
struct PhonemeAnalysis {
  PhonemeMode mode = PhonemeMode::kRecognized;
  /// Contiguous from 0 to the clip's duration, "sil" for pauses, lower-case ARPAbet.
  /// confidence in [0, 1]: exp(mean per-frame acoustic score / scale), i.e. how close the
  /// chosen phone's senones are to the best-scoring senones of each 10 ms frame.
  std::vector<TimedPhoneme> phonemes;
  VisemeTimeline visemes;        ///< VisemesFromPhonemes(phonemes)
  double mean_confidence = 0.0;  ///< duration-weighted over non-silence phonemes
  bool low_confidence = false;   ///< mean_confidence < options.low_confidence or a warning below
  /// Why the result is doubtful ("audio is clipped (3.1 % of samples)", ...). Empty if fine.
  std::vector<std::string> warnings;
  /// Transcript words not in the dictionary, pronounced by espeak-ng's rules instead.
  std::vector<std::string> oov_words;
};

/// Finds the timed phonemes of `audio` (any rate; resampled to 16 kHz). With a non-empty
/// `transcript` the transcript's dictionary pronunciations (all variants) are force-aligned;
/// otherwise phones are recognised. Errors: kInvalidArgument (too short, bad options, a
/// transcript without words), kInvalidData (silent audio, or a transcript the audio cannot
/// be aligned with), kIoError (model files missing), kInternal (decoder failure).
/// Doubtful results are returned with low_confidence set.
Result<PhonemeAnalysis> AnalyzePhonemes(const AudioClip& audio, std::string_view transcript,
                                        const PhonemeOptions& options = {});

/// The words of a transcript as the dictionary spells them: lower case, letters, digits and
/// apostrophes; everything else separates words.
std::vector<std::string> TranscriptWords(std::string_view transcript);

}  // namespace facecast
