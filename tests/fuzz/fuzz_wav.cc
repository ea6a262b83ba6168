// libFuzzer target: the audio reader (libavformat demuxing of a memory buffer, decoding,
// libswresample conversion to 16 kHz mono). The first byte picks whether the WAV demuxer is
// forced or the format is probed; the duration cap is small so that hostile headers that
// claim hours of audio are refused without a big allocation. A clip that decodes must be
// consistent and survive a write/read round trip unchanged.
#include <cstddef>
#include <cstdint>
#include <cstdlib>

#include "facecast/capture/speech/audio.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace facecast;
  if (size < 1) return 0;
  AudioReadOptions options;
  options.max_duration_s = 30.0;
  options.max_input_bytes = 8 << 20;
  if (data[0] & 1) options.format = "wav";
  Result<AudioClip> clip = ReadAudioMemory(data + 1, size - 1, options);
  if (!clip.ok()) {
    if (clip.status().message().empty()) std::abort();  // every error explains itself
    return 0;
  }
  if (clip->sample_rate_hz != kSpeechSampleRateHz || clip->samples.empty() ||
      clip->DurationSeconds() > options.max_duration_s + 1.0) {
    std::abort();
  }
  const std::vector<uint8_t> wav = EncodeWav(*clip);
  Result<AudioClip> again = ReadAudioMemory(wav.data(), wav.size());
  if (!again.ok() || again->samples != clip->samples) std::abort();
  return 0;
}
