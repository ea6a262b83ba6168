// Audio I/O: WAV round trip, resampling to 16 kHz mono from other rates and channel counts,
// caps, and unreadable input.
#include <gtest/gtest.h>

#include <unistd.h>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "facecast/capture/speech/audio.h"

namespace facecast {
namespace {

constexpr double kPi = 3.14159265358979323846;

std::string TempPath(const std::string& name) {
  return (std::filesystem::temp_directory_path() /
          ("facecast_audio_test_" + std::to_string(::getpid()) + "_" + name))
      .string();
}

AudioClip Tone(int rate, double seconds, double hz, double amplitude) {
  AudioClip clip;
  clip.sample_rate_hz = rate;
  clip.samples.resize(static_cast<size_t>(rate * seconds));
  for (size_t i = 0; i < clip.samples.size(); ++i) {
    clip.samples[i] = static_cast<int16_t>(amplitude * 32767 * std::sin(2 * kPi * hz * i / rate));
  }
  return clip;
}

// A WAV header for arbitrary channel counts (the library writes mono only).
std::vector<uint8_t> StereoWav(const std::vector<int16_t>& left, const std::vector<int16_t>& right,
                               int rate) {
  AudioClip mono;
  mono.sample_rate_hz = rate;
  mono.samples.resize(left.size() * 2);
  for (size_t i = 0; i < left.size(); ++i) {
    mono.samples[2 * i] = left[i];
    mono.samples[2 * i + 1] = right[i];
  }
  std::vector<uint8_t> bytes = EncodeWav(mono);
  bytes[22] = 2;  // channels
  const uint32_t byte_rate = rate * 4;
  for (int i = 0; i < 4; ++i) bytes[28 + i] = static_cast<uint8_t>(byte_rate >> (8 * i));
  bytes[32] = 4;  // block align
  return bytes;
}

TEST(AudioTest, WavRoundTripAtSameRateIsExact) {
  const AudioClip tone = Tone(16000, 0.5, 440, 0.5);
  const std::string path = TempPath("same.wav");
  ASSERT_TRUE(WriteWav(path, tone).ok());
  Result<AudioClip> read = ReadAudioFile(path);
  ASSERT_TRUE(read.ok()) << read.status().message();
  EXPECT_EQ(read->sample_rate_hz, 16000);
  EXPECT_EQ(read->samples, tone.samples);
  std::filesystem::remove(path);
}

TEST(AudioTest, ResamplesToSixteenKilohertzKeepingDurationAndPitch) {
  const AudioClip tone = Tone(44100, 1.0, 440, 0.5);
  Result<AudioClip> read = ReadAudioMemory(EncodeWav(tone).data(), EncodeWav(tone).size());
  ASSERT_TRUE(read.ok()) << read.status().message();
  EXPECT_EQ(read->sample_rate_hz, 16000);
  EXPECT_NEAR(read->DurationSeconds(), 1.0, 0.01);
  // Zero crossings of a 440 Hz tone: 880 per second.
  int crossings = 0;
  for (size_t i = 1; i < read->samples.size(); ++i) {
    if ((read->samples[i - 1] < 0) != (read->samples[i] < 0)) ++crossings;
  }
  EXPECT_NEAR(crossings, 880, 10);
  EXPECT_NEAR(MeasureLevels(*read).rms, 0.5 / std::sqrt(2.0), 0.02);
}

TEST(AudioTest, StereoIsMixedDownToMono) {
  const AudioClip tone = Tone(22050, 0.5, 300, 0.4);
  std::vector<int16_t> silent(tone.samples.size(), 0);
  const std::vector<uint8_t> bytes = StereoWav(tone.samples, silent, 22050);
  Result<AudioClip> read = ReadAudioMemory(bytes.data(), bytes.size());
  ASSERT_TRUE(read.ok()) << read.status().message();
  EXPECT_NEAR(read->DurationSeconds(), 0.5, 0.01);
  const double rms = MeasureLevels(*read).rms;
  EXPECT_GT(rms, 0.05);  // the tone is there, attenuated by the down-mix
  EXPECT_LT(rms, 0.4 / std::sqrt(2.0));
}

TEST(AudioTest, DurationCapIsEnforced) {
  const AudioClip tone = Tone(16000, 3.0, 200, 0.3);
  const std::vector<uint8_t> bytes = EncodeWav(tone);
  AudioReadOptions options;
  options.max_duration_s = 1.0;
  Result<AudioClip> read = ReadAudioMemory(bytes.data(), bytes.size(), options);
  ASSERT_FALSE(read.ok());
  EXPECT_EQ(read.status().code(), StatusCode::kResourceExhausted);
}

TEST(AudioTest, OptionsAreValidated) {
  AudioReadOptions options;
  EXPECT_TRUE(options.Validate().ok());
  options.target_rate_hz = 0;
  EXPECT_FALSE(options.Validate().ok());
  options = {};
  options.max_duration_s = -1;
  EXPECT_FALSE(options.Validate().ok());
  options = {};
  options.format = "no-such-format";
  const std::vector<uint8_t> bytes = EncodeWav(Tone(16000, 0.1, 100, 0.1));
  EXPECT_EQ(ReadAudioMemory(bytes.data(), bytes.size(), options).status().code(),
            StatusCode::kInvalidArgument);
}

TEST(AudioTest, UnreadableInputFailsCleanly) {
  EXPECT_EQ(ReadAudioFile(TempPath("missing.wav")).status().code(), StatusCode::kIoError);
  const std::string empty = TempPath("empty.wav");
  { std::ofstream(empty, std::ios::binary); }
  EXPECT_EQ(ReadAudioFile(empty).status().code(), StatusCode::kInvalidData);
  std::filesystem::remove(empty);

  const std::string text = "this is not audio at all, just some words in a file\n";
  Result<AudioClip> r = ReadAudioMemory(reinterpret_cast<const uint8_t*>(text.data()), text.size());
  EXPECT_FALSE(r.ok());
  EXPECT_FALSE(r.status().message().empty());

  // A header without any samples, and a truncated header.
  std::vector<uint8_t> header_only = EncodeWav(AudioClip{{}, 16000});
  EXPECT_FALSE(ReadAudioMemory(header_only.data(), header_only.size()).ok());
  std::vector<uint8_t> bytes = EncodeWav(Tone(16000, 0.2, 100, 0.2));
  EXPECT_FALSE(ReadAudioMemory(bytes.data(), 20).ok());
  EXPECT_FALSE(ReadAudioMemory(nullptr, 0).ok());
}

TEST(AudioTest, TruncatedDataStillDecodesWhatIsThere) {
  const std::vector<uint8_t> bytes = EncodeWav(Tone(16000, 1.0, 100, 0.2));
  Result<AudioClip> r = ReadAudioMemory(bytes.data(), bytes.size() / 2);
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_NEAR(r->DurationSeconds(), 0.5, 0.02);
}

}  // namespace
}  // namespace facecast
