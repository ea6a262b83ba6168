// PocketSphinx (5prealpha) phoneme analysis.
//
// Forced alignment: every phone of the model becomes a one-phone "word" (ph_aa, ph_b, ...),
// and the transcript becomes a JSGF grammar that is the sequence of its words' dictionary
// pronunciations spelled in those phone words, with the pronunciation variants as
// alternatives and an optional silence word (ph_sil) between words only (the decoder's own
// filler insertion, which also puts silences inside words, is off: it turned stop closures
// into silences and cost 5 ms of mean boundary error). The FSG search then returns one
// segment per phone, so the decoder's own segmentation gives the phone boundaries. Recognition: the
// allphone search with the en-us phone trigram model.
#include "facecast/capture/speech/phonemes.h"

#include <pocketsphinx.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <set>
#include <sstream>

#include "facecast/capture/speech/espeak.h"

namespace facecast {
namespace {

constexpr double kFrameSeconds = 0.01;  // PocketSphinx: 100 frames per second
// Frame i analyses the 25.625 ms window starting at i * 10 ms (en-us feat.params -wlen), so
// it describes the sound around i * 10 ms + 12.8 ms: segment times are shifted by that.
constexpr double kWindowCentreSeconds = 0.025625 / 2;
// Confidence = exp(ascr per frame / kConfidenceScale). ascr is the segment's acoustic score
// relative to the best senone of each frame (PocketSphinx normalises per frame), in the
// decoder's integer log units; calibrated in docs/speech.md.
constexpr double kConfidenceScale = 60.0;
constexpr size_t kMaxDictionaryBytes = size_t{64} << 20;
constexpr size_t kMaxWords = 1000;
constexpr double kEndPaddingSeconds = 0.3;

// The CMU phone set of the en-us model (upper case, as in its mdef).
constexpr const char* kPhones[] = {"AA", "AE", "AH", "AO", "AW", "AY", "B",  "CH", "D",  "DH",
                                   "EH", "ER", "EY", "F",  "G",  "HH", "IH", "IY", "JH", "K",
                                   "L",  "M",  "N",  "NG", "OW", "OY", "P",  "R",  "S",  "SH",
                                   "T",  "TH", "UH", "UW", "V",  "W",  "Y",  "Z",  "ZH"};

struct DecoderDeleter {
  void operator()(ps_decoder_t* ps) const { ps_free(ps); }
};
struct ConfigDeleter {
  void operator()(cmd_ln_t* c) const { cmd_ln_free_r(c); }
};
using DecoderPtr = std::unique_ptr<ps_decoder_t, DecoderDeleter>;
using ConfigPtr = std::unique_ptr<cmd_ln_t, ConfigDeleter>;

std::string Number(double v) {
  char text[32];
  std::snprintf(text, sizeof(text), "%g", v);
  return text;
}

std::string Lower(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

// Reads the pronunciations of `words` from a CMU-format dictionary ("word P H ...",
// variants "word(2) ..."), scanning the file once.
Result<std::map<std::string, std::vector<std::vector<std::string>>>> LookUp(
    const std::string& path, const std::set<std::string>& words) {
  std::error_code ec;
  const auto bytes = std::filesystem::file_size(path, ec);
  if (ec) return IoError("cannot read the dictionary '" + path + "'");
  if (bytes > kMaxDictionaryBytes) return ResourceExhausted("dictionary larger than 64 MiB");
  std::ifstream file(path);
  if (!file) return IoError("cannot open the dictionary '" + path + "'");
  std::map<std::string, std::vector<std::vector<std::string>>> found;
  std::string line;
  while (std::getline(file, line)) {
    const size_t space = line.find_first_of(" \t");
    if (space == std::string::npos || space == 0) continue;
    std::string word = line.substr(0, space);
    const size_t paren = word.find('(');
    if (paren != std::string::npos) word.resize(paren);
    if (words.count(word) == 0) continue;
    std::istringstream phones(line.substr(space));
    std::vector<std::string> pron;
    for (std::string p; phones >> p;) pron.push_back(Lower(p));
    if (!pron.empty() && pron.size() < 64) found[word].push_back(std::move(pron));
  }
  return found;
}

bool IsModelPhone(const std::string& lower) {
  for (const char* p : kPhones) {
    if (Lower(p) == lower) return true;
  }
  return false;
}

// Decoder segments -> contiguous phonemes over [0, duration].
struct Segment {
  std::string phone;                   // lower case ARPAbet or "sil"
  int start_frame = 0, end_frame = 0;  // inclusive
  int ascr = 0;
};

std::string PhoneOfSegmentWord(const char* word) {
  const std::string w = word == nullptr ? "" : word;
  if (w == "ph_sil") return "sil";
  if (w.rfind("ph_", 0) == 0) return w.substr(3);
  // Fillers: <sil>, <s>, </s>, [NOISE], SIL, +NSN+, +SPN+, ...
  const std::string lower = Lower(w);
  if (IsModelPhone(lower)) return lower;
  return "sil";
}

std::vector<Segment> Segments(ps_decoder_t* ps) {
  std::vector<Segment> out;
  for (ps_seg_t* seg = ps_seg_iter(ps); seg != nullptr; seg = ps_seg_next(seg)) {
    Segment s;
    ps_seg_frames(seg, &s.start_frame, &s.end_frame);
    int32 ascr = 0, lscr = 0, lback = 0;
    (void)ps_seg_prob(seg, &ascr, &lscr, &lback);
    s.ascr = ascr;
    s.phone = PhoneOfSegmentWord(ps_seg_word(seg));
    if (s.end_frame < s.start_frame) continue;
    out.push_back(std::move(s));
  }
  return out;
}

void ToPhonemes(const std::vector<Segment>& segments, double duration, PhonemeAnalysis* out) {
  auto append = [&](const std::string& phone, double start, double end, double confidence) {
    start = std::min(start, duration);
    end = std::min(end, duration);
    if (!out->phonemes.empty()) start = out->phonemes.back().end_s;  // contiguous
    if (end <= start) return;
    if (!out->phonemes.empty() && phone == "sil" && out->phonemes.back().phoneme == "sil") {
      out->phonemes.back().end_s = end;
      return;
    }
    out->phonemes.push_back({phone, start, end, confidence});
  };
  double weighted = 0, speech_seconds = 0;
  for (const Segment& s : segments) {
    const double start = s.start_frame * kFrameSeconds + kWindowCentreSeconds;
    const double end = (s.end_frame + 1) * kFrameSeconds + kWindowCentreSeconds;
    if (out->phonemes.empty() && start > 0) append("sil", 0.0, start, 1.0);
    if (!out->phonemes.empty() && start > out->phonemes.back().end_s + 1e-9) {
      append("sil", out->phonemes.back().end_s, start, 1.0);
    }
    const int frames = s.end_frame - s.start_frame + 1;
    const double confidence =
        std::clamp(std::exp(static_cast<double>(s.ascr) / frames / kConfidenceScale), 0.0, 1.0);
    append(s.phone, start, end, confidence);
    if (s.phone != "sil") {
      weighted += confidence * (end - start);
      speech_seconds += end - start;
    }
  }
  if (out->phonemes.empty()) {
    out->phonemes.push_back({"sil", 0.0, duration, 1.0});
  } else if (out->phonemes.back().end_s < duration) {
    append("sil", out->phonemes.back().end_s, duration, 1.0);
  }
  out->mean_confidence = speech_seconds > 0 ? weighted / speech_seconds : 0.0;
}

// Fraction of the loud 10 ms frames (RMS above 1/10 of the loudest frame's) that lie in
// phonemes labelled silence.
double LoudFractionLabelledSilence(const AudioClip& audio, const std::vector<TimedPhoneme>& p) {
  const size_t frame = static_cast<size_t>(audio.sample_rate_hz * kFrameSeconds);
  std::vector<double> rms;
  for (size_t at = 0; at + frame <= audio.samples.size(); at += frame) {
    double sum = 0;
    for (size_t i = at; i < at + frame; ++i) sum += double(audio.samples[i]) * audio.samples[i];
    rms.push_back(std::sqrt(sum / frame));
  }
  if (rms.empty()) return 0;
  const double loud = 0.1 * *std::max_element(rms.begin(), rms.end());
  int loud_frames = 0, silent_loud = 0;
  size_t k = 0;
  for (size_t f = 0; f < rms.size(); ++f) {
    if (rms[f] <= loud) continue;
    ++loud_frames;
    const double t = (f + 0.5) * kFrameSeconds;
    while (k + 1 < p.size() && p[k].end_s <= t) ++k;
    if (p[k].phoneme == "sil") ++silent_loud;
  }
  return loud_frames ? static_cast<double>(silent_loud) / loud_frames : 0;
}

Result<DecoderPtr> MakeDecoder(const std::vector<std::string>& args) {
  std::vector<char*> argv;
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  ConfigPtr config(
      cmd_ln_parse_r(nullptr, ps_args(), static_cast<int32>(argv.size()), argv.data(), TRUE));
  if (!config) return Internal("PocketSphinx rejected its configuration");
  // ps_init takes its own reference to the configuration.
  DecoderPtr ps(ps_init(config.get()));
  if (!ps) return Internal("PocketSphinx failed to load the acoustic model");
  return ps;
}

Status Decode(ps_decoder_t* ps, const AudioClip& audio) {
  if (ps_start_utt(ps) < 0) return Internal("ps_start_utt failed");
  if (ps_process_raw(ps, audio.samples.data(), audio.samples.size(), FALSE, TRUE) < 0) {
    return Internal("ps_process_raw failed");
  }
  if (ps_end_utt(ps) < 0) return Internal("ps_end_utt failed");
  return Status::Ok();
}

}  // namespace

Status PhonemeOptions::Validate() const {
  auto beam_ok = [](double b) { return b > 0 && b < 1; };
  if (!beam_ok(align_beam) || !beam_ok(recognition_beam)) {
    return InvalidArgument("beams must be in (0, 1)");
  }
  if (!(recognition_lw > 0 && recognition_lw < 100)) {
    return InvalidArgument("recognition_lw must be in (0, 100)");
  }
  if (!(min_duration_s >= 0.05 && min_duration_s < 60)) {
    return InvalidArgument("min_duration_s must be in [0.05, 60)");
  }
  if (!(silence_rms >= 0 && silence_rms < 0.5)) {
    return InvalidArgument("silence_rms must be in [0, 0.5)");
  }
  if (!(max_loud_silence >= 0 && max_loud_silence <= 1)) {
    return InvalidArgument("max_loud_silence must be in [0, 1]");
  }
  if (!(low_confidence >= 0 && low_confidence <= 1)) {
    return InvalidArgument("low_confidence must be in [0, 1]");
  }
  if (max_transcript_bytes == 0 || max_transcript_bytes > (1u << 20)) {
    return InvalidArgument("max_transcript_bytes must be in 1..1048576");
  }
  return Status::Ok();
}

std::vector<std::string> TranscriptWords(std::string_view transcript) {
  std::vector<std::string> words;
  std::string word;
  auto flush = [&]() {
    // Leading/trailing apostrophes are quotation marks, not part of the word.
    const size_t a = word.find_first_not_of('\'');
    const size_t b = word.find_last_not_of('\'');
    if (a != std::string::npos) words.push_back(word.substr(a, b - a + 1));
    word.clear();
  };
  for (char c : transcript) {
    const auto u = static_cast<unsigned char>(c);
    if (std::isalnum(u) || c == '\'') {
      word.push_back(static_cast<char>(std::tolower(u)));
    } else {
      flush();
    }
  }
  flush();
  return words;
}

Result<PhonemeAnalysis> AnalyzePhonemes(const AudioClip& input, std::string_view transcript,
                                        const PhonemeOptions& options) {
  FACECAST_RETURN_IF_ERROR(options.Validate());
  if (input.sample_rate_hz <= 0) return InvalidArgument("audio without a sample rate");
  if (input.DurationSeconds() < options.min_duration_s) {
    return InvalidArgument("audio too short (" + Number(input.DurationSeconds()) + " s; at least " +
                           Number(options.min_duration_s) + " s needed)");
  }
  if (transcript.size() > options.max_transcript_bytes) {
    return InvalidArgument("transcript longer than " +
                           std::to_string(options.max_transcript_bytes) + " bytes");
  }
  Result<AudioClip> resampled = ResampleAudio(input, kSpeechSampleRateHz);
  if (!resampled.ok()) return resampled.status();
  const AudioClip& audio = *resampled;
  const double duration = audio.DurationSeconds();

  PhonemeAnalysis analysis;
  const AudioLevels levels = MeasureLevels(audio);
  if (levels.rms < options.silence_rms) {
    return InvalidData("the audio is silent (RMS " + Number(levels.rms) + " of full scale)");
  }
  if (levels.clipped_fraction > 0.01) {
    analysis.warnings.push_back("audio is clipped (" + Number(100 * levels.clipped_fraction) +
                                " % of samples at full scale)");
  }
  std::error_code ec;
  if (!std::filesystem::is_directory(options.acoustic_model_dir, ec)) {
    return IoError("acoustic model folder '" + options.acoustic_model_dir + "' not found");
  }

  // The decoder's log goes to /dev/null unless FACECAST_SPHINX_LOG names a file.
  const char* log = std::getenv("FACECAST_SPHINX_LOG");
  std::vector<std::string> args = {"-hmm", options.acoustic_model_dir, "-logfn",
                                   log != nullptr && *log != '\0' ? log : "/dev/null"};
  const std::vector<std::string> words = TranscriptWords(transcript);
  std::function<Result<DecoderPtr>(double)> make_decoder;
  std::vector<double> beams;
  std::string jsgf;
  if (!transcript.empty()) {
    if (words.empty()) return InvalidArgument("the transcript has no words");
    if (words.size() > kMaxWords) return InvalidArgument("transcript with over 1000 words");
    analysis.mode = PhonemeMode::kAligned;
    const std::set<std::string> wanted(words.begin(), words.end());
    auto dictionary = LookUp(options.dictionary_path, wanted);
    if (!dictionary.ok()) return dictionary.status();
    // The grammar: each word's pronunciations as alternatives, in transcript order.
    jsgf = "#JSGF V1.0;\ngrammar align;\npublic <utterance> = [ ph_sil ]";
    for (const std::string& word : words) {
      std::vector<std::vector<std::string>> prons;
      auto it = dictionary->find(word);
      if (it != dictionary->end()) prons = it->second;
      if (prons.empty()) {
        Result<std::vector<std::string>> guess = EspeakPronunciation(word);
        if (guess.ok() && !guess->empty()) prons.push_back(*guess);
        if (std::find(analysis.oov_words.begin(), analysis.oov_words.end(), word) ==
            analysis.oov_words.end()) {
          analysis.oov_words.push_back(word);
        }
      }
      if (prons.empty()) return InvalidArgument("cannot pronounce the word '" + word + "'");
      jsgf += " (";
      for (size_t i = 0; i < prons.size(); ++i) {
        if (i > 0) jsgf += " |";
        for (const std::string& phone : prons[i]) {
          if (!IsModelPhone(phone)) {
            return InvalidData("dictionary phone '" + phone + "' of '" + word +
                               "' is not in the acoustic model");
          }
          jsgf += " ph_" + phone;
        }
      }
      jsgf += " ) [ ph_sil ]";
    }
    jsgf += " ;\n";
    auto make_aligner = [&](double beam) -> Result<DecoderPtr> {
      std::vector<std::string> a = args;
      a.insert(a.end(), {"-beam", Number(beam), "-pbeam", Number(beam), "-wbeam", Number(beam),
                         "-fsgusefiller", "no"});
      Result<DecoderPtr> made = MakeDecoder(a);
      if (!made.ok()) return made.status();
      DecoderPtr decoder = std::move(made).value();
      for (const char* phone : kPhones) {
        const std::string word = "ph_" + Lower(phone);
        // update = TRUE on the last word rebuilds the decoder's phone tables once.
        const int update = phone == kPhones[std::size(kPhones) - 1] ? TRUE : FALSE;
        if (ps_add_word(decoder.get(), word.c_str(), phone, update) < 0) {
          return Internal("cannot add the phone word " + word);
        }
      }
      if (ps_add_word(decoder.get(), "ph_sil", "SIL", TRUE) < 0) {
        return Internal("cannot add the silence word");
      }
      if (ps_set_jsgf_string(decoder.get(), "align", jsgf.c_str()) < 0) {
        return Internal("PocketSphinx rejected the alignment grammar");
      }
      if (ps_set_search(decoder.get(), "align") < 0) return Internal("cannot select the grammar");
      return decoder;
    };
    make_decoder = make_aligner;
    beams = {options.align_beam, std::max(1e-300, options.align_beam * options.align_beam)};
  } else {
    analysis.mode = PhonemeMode::kRecognized;
    if (!std::filesystem::is_regular_file(options.phone_lm_path, ec)) {
      return IoError("phone language model '" + options.phone_lm_path + "' not found");
    }
    make_decoder = [&](double beam) -> Result<DecoderPtr> {
      std::vector<std::string> a = args;
      a.insert(a.end(), {"-allphone", options.phone_lm_path, "-beam", Number(beam), "-pbeam",
                         Number(beam), "-lw", Number(options.recognition_lw)});
      return MakeDecoder(a);
    };
    beams = {options.recognition_beam};
  }

  // Trailing silence lets the search finish the last phone of clips that end abruptly
  // (espeak stops ~70 ms after the last plosive; without the pad the grammar's final state
  // is not reached). Times beyond the clip are cut off below.
  AudioClip padded = audio;
  padded.samples.resize(
      audio.samples.size() + static_cast<size_t>(kEndPaddingSeconds * kSpeechSampleRateHz), 0);
  // A search whose beam loses every path through the grammar is repeated once with the
  // square of the beam (espeak's voice is far from the model's training speakers).
  DecoderPtr ps;
  const char* hypothesis = nullptr;
  for (double beam : beams) {
    Result<DecoderPtr> made = make_decoder(beam);
    if (!made.ok()) return made.status();
    ps = std::move(made).value();
    FACECAST_RETURN_IF_ERROR(Decode(ps.get(), padded));
    int32 score = 0;
    hypothesis = ps_get_hyp(ps.get(), &score);
    if (hypothesis != nullptr) break;
  }
  if (hypothesis == nullptr) {
    if (analysis.mode == PhonemeMode::kAligned) {
      return InvalidData(
          "the transcript cannot be aligned with the audio (no path through "
          "its pronunciations survives the search: wrong transcript, or not "
          "speech)");
    }
    return InvalidData("no phones recognised in the audio");
  }
  const std::vector<Segment> segments = Segments(ps.get());
  ToPhonemes(segments, duration, &analysis);
  analysis.visemes = VisemesFromPhonemes(analysis.phonemes);
  if (analysis.mode == PhonemeMode::kAligned) {
    // A transcript that does not match the audio leaves loud stretches aligned to silence.
    const double loud_silence = LoudFractionLabelledSilence(audio, analysis.phonemes);
    if (loud_silence > options.max_loud_silence) {
      analysis.warnings.push_back(
          Number(100 * loud_silence) +
          " % of the loud audio is aligned to silence: the transcript does not seem to match");
    }
  }
  if (analysis.mean_confidence < options.low_confidence) {
    analysis.warnings.push_back("low confidence (" + Number(analysis.mean_confidence) + " < " +
                                Number(options.low_confidence) +
                                "): not clear speech, or not what the transcript says");
  }
  analysis.low_confidence = !analysis.warnings.empty();
  return analysis;
}

}  // namespace facecast
