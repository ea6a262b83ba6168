// Audio track tests: Opus round trip (level, alignment, duration), bad options and tracks,
// and audio travelling with the frames through the archive and the live framing.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numeric>

#include "codec_test_util.h"
#include "facecast/codec/archive.h"
#include "facecast/codec/audio.h"
#include "facecast/codec/framing.h"

namespace facecast {
namespace {

using testing::Encode;
using testing::HeadOptions;
using testing::MakeFrames;
using testing::ParamsFor;
using testing::TempDir;

// A speech-band test signal without periodicity (so alignment is unambiguous): low-passed
// pseudo-random noise under a 3 Hz syllable-like envelope. (Pure tones and chirps make
// libopus 1.3 ring far above the input level, with the ffmpeg CLI too.)
std::vector<int16_t> TestSignal(int rate, double seconds) {
  std::vector<int16_t> pcm(static_cast<size_t>(rate * seconds));
  uint32_t state = 12345;
  double lowpassed = 0;
  for (size_t n = 0; n < pcm.size(); ++n) {
    state = state * 1103515245u + 12345u;
    const double white = static_cast<double>(state >> 8) / (1u << 24) * 2 - 1;
    lowpassed = 0.8 * lowpassed + 0.2 * white;
    const double envelope = 0.6 + 0.4 * std::sin(2 * M_PI * 3 * n / rate);
    pcm[n] = static_cast<int16_t>(std::clamp(30000 * envelope * lowpassed, -32768.0, 32767.0));
  }
  return pcm;
}

// Lag (samples) in [-max_lag, max_lag] maximising the correlation of `decoded` with
// `reference`: decoded[n + lag] ~ reference[n].
int BestLag(const std::vector<double>& reference, const std::vector<double>& decoded, int max_lag) {
  double best = -1e300;
  int best_lag = 0;
  for (int l = -max_lag; l <= max_lag; ++l) {
    double dot = 0;
    for (size_t n = 2000; n + 2000 < reference.size(); ++n) {
      const long m = static_cast<long>(n) + l;
      if (m >= 0 && static_cast<size_t>(m) < decoded.size()) dot += reference[n] * decoded[m];
    }
    if (dot > best) best = dot, best_lag = l;
  }
  return best_lag;
}

// RMS per 10 ms block (480 samples at 48 kHz), from `offset`.
std::vector<double> Envelope(const std::vector<double>& x, size_t offset, size_t blocks) {
  std::vector<double> env(blocks, 0.0);
  for (size_t b = 0; b < blocks; ++b) {
    double sum = 0;
    for (size_t n = 0; n < 480 && offset + b * 480 + n < x.size(); ++n)
      sum += x[offset + b * 480 + n] * x[offset + b * 480 + n];
    env[b] = std::sqrt(sum / 480);
  }
  return env;
}

double Correlation(const std::vector<double>& a, const std::vector<double>& b) {
  const double ma = std::accumulate(a.begin(), a.end(), 0.0) / a.size();
  const double mb = std::accumulate(b.begin(), b.end(), 0.0) / b.size();
  double ab = 0, aa = 0, bb = 0;
  for (size_t k = 0; k < a.size(); ++k) {
    ab += (a[k] - ma) * (b[k] - mb), aa += (a[k] - ma) * (a[k] - ma),
        bb += (b[k] - mb) * (b[k] - mb);
  }
  return ab / std::sqrt(std::max(aa * bb, 1e-12));
}

TEST(CodecAudio, OpusRoundTripKeepsLevelTimingAndDuration) {
  const int rate = 16000;
  const std::vector<int16_t> input = TestSignal(rate, 1.0);
  proto::AudioTrack track;
  AudioEncoderOptions options;
  options.bitrate_bps = 32000;
  Result<std::vector<AudioPacket>> packets =
      EncodeAudioClip(input.data(), input.size(), rate, 1, options, &track);
  ASSERT_TRUE(packets.ok()) << packets.status().message();
  ASSERT_TRUE(ValidateAudioTrack(track).ok());
  EXPECT_EQ(track.frame_samples(), 960u);
  EXPECT_GE(track.extradata().size(), 19u);  // OpusHead
  for (size_t k = 0; k < packets->size(); ++k) EXPECT_EQ((*packets)[k].pts, int64_t(k) * 960);

  Result<std::unique_ptr<AudioDecoder>> decoder = AudioDecoder::Create(track);
  ASSERT_TRUE(decoder.ok()) << decoder.status().message();
  std::vector<int16_t> output;
  for (const AudioPacket& p : *packets) ASSERT_TRUE((*decoder)->Decode(p.data, &output).ok());
  // 48 kHz out, pre-skip dropped: at least the input's duration, less than one packet more.
  EXPECT_GE(output.size(), input.size() * 3);
  EXPECT_LT(output.size(), input.size() * 3 + 2 * 960);
  // Compare at 48 kHz: upsample the reference by linear interpolation.
  std::vector<double> reference(input.size() * 3), decoded(output.begin(), output.end());
  for (size_t n = 0; n < reference.size(); ++n) {
    const double x = n / 3.0;
    const size_t i = std::min(static_cast<size_t>(x), input.size() - 2);
    reference[n] = input[i] + (x - i) * (input[i + 1] - input[i]);
  }
  // The pre-skip is compensated: decoded audio lines up with the input within 1 ms.
  const int lag = BestLag(reference, decoded, 960);
  EXPECT_LE(std::abs(lag), 48);
  // Opus is perceptual, so compare loudness over time rather than waveforms: the 10 ms RMS
  // envelope follows the input's and the level is kept within 3 dB.
  const size_t blocks = reference.size() / 480 - 2;
  const std::vector<double> in = Envelope(reference, 0, blocks);
  const std::vector<double> out = Envelope(decoded, static_cast<size_t>(std::max(lag, 0)), blocks);
  EXPECT_GT(Correlation(in, out), 0.9);
  const double level =
      std::accumulate(out.begin(), out.end(), 0.0) / std::accumulate(in.begin(), in.end(), 0.0);
  EXPECT_GT(level, 0.6);
  EXPECT_LT(level, 1.25);
}

TEST(CodecAudio, RefusesBadOptionsAndTracks) {
  AudioEncoderOptions options;
  options.bitrate_bps = 100;
  EXPECT_FALSE(options.Validate().ok());
  options = {};
  options.frame_ms = 7;
  EXPECT_FALSE(options.Validate().ok());
  EXPECT_FALSE(AudioEncoder::Create(1000, 1).ok());
  EXPECT_FALSE(AudioEncoder::Create(16000, 6).ok());

  proto::AudioTrack track;
  std::vector<int16_t> pcm = TestSignal(48000, 0.1);
  ASSERT_TRUE(EncodeAudioClip(pcm.data(), pcm.size(), 48000, 1, {}, &track).ok());
  proto::AudioTrack bad = track;
  bad.set_sample_rate(44100);
  EXPECT_FALSE(AudioDecoder::Create(bad).ok());
  bad = track;
  bad.set_channels(9);
  EXPECT_FALSE(AudioDecoder::Create(bad).ok());
  bad = track;
  bad.set_frame_samples(7);
  EXPECT_FALSE(ValidateAudioTrack(bad).ok());
  bad = track;
  bad.set_extradata(std::string(4096, 'x'));
  EXPECT_FALSE(ValidateAudioTrack(bad).ok());

  Result<std::unique_ptr<AudioDecoder>> decoder = AudioDecoder::Create(track);
  ASSERT_TRUE(decoder.ok());
  std::vector<int16_t> out;
  EXPECT_FALSE((*decoder)->Decode({}, &out).ok());
  EXPECT_FALSE((*decoder)->Decode(std::vector<uint8_t>(70000, 0xff), &out).ok());
}

// Frames with audio attached, as a capture or `facecast encode --audio` produces them.
struct AudioStream {
  proto::StreamHeader header;
  std::vector<EncodedFrame> frames;
  std::vector<AudioPacket> packets;
};

AudioStream MakeAudioStream(int frame_count) {
  AudioStream stream;
  const ProceduralHeadOptions head = HeadOptions(32, 64);
  const StreamParams params = ParamsFor(head);
  stream.frames = Encode(params, {}, MakeFrames(head, frame_count), &stream.header);
  const std::vector<int16_t> pcm = TestSignal(16000, frame_count / 25.0);
  proto::AudioTrack track;
  stream.packets = EncodeAudioClip(pcm.data(), pcm.size(), 16000, 1, {}, &track).value();
  *stream.header.mutable_audio() = track;
  EXPECT_TRUE(AttachAudioToFrames(stream.packets, params.frame_rate_num, params.frame_rate_den,
                                  &stream.frames)
                  .ok());
  return stream;
}

TEST(CodecAudio, AttachesPacketsToTheFrameTheyStartIn) {
  const AudioStream stream = MakeAudioStream(10);
  size_t total = 0;
  for (const EncodedFrame& frame : stream.frames) {
    for (size_t k = 0; k < frame.audio.size(); ++k) {
      EXPECT_EQ(frame.audio[k].pts, frame.header.audio_pts() + int64_t(k) * 960);
      if (&frame != &stream.frames.back()) {
        EXPECT_EQ(VideoFrameOfAudioPts(frame.audio[k].pts, 25, 1), frame.header.pts());
      }
    }
    total += frame.audio.size();
  }
  EXPECT_EQ(total, stream.packets.size());
  EXPECT_EQ(stream.frames[0].audio.size(), 2u);  // 40 ms frames, 20 ms packets
}

TEST(CodecAudio, ArchiveKeepsAudioWithItsFrames) {
  const AudioStream stream = MakeAudioStream(12);
  const TempDir dir;
  const std::string path = dir.File("audio.mkv");
  {
    auto writer = ArchiveWriter::Open(path, stream.header);
    ASSERT_TRUE(writer.ok()) << writer.status().message();
    for (const EncodedFrame& frame : stream.frames) ASSERT_TRUE((*writer)->Write(frame).ok());
    ASSERT_TRUE((*writer)->Close().ok());
  }
  auto reader = ArchiveReader::Open(path);
  ASSERT_TRUE(reader.ok()) << reader.status().message();
  ASSERT_TRUE((*reader)->header().has_audio());
  EXPECT_EQ((*reader)->header().audio().frame_samples(), 960u);
  for (const EncodedFrame& expected : stream.frames) {
    EncodedFrame frame;
    ASSERT_TRUE((*reader)->Read(&frame).ok());
    ASSERT_EQ(frame.audio.size(), expected.audio.size()) << "frame " << expected.header.pts();
    for (size_t k = 0; k < frame.audio.size(); ++k) {
      EXPECT_EQ(frame.audio[k].data, expected.audio[k].data);
      EXPECT_EQ(frame.audio[k].pts, expected.audio[k].pts);
    }
    if (!expected.audio.empty()) {
      EXPECT_EQ(frame.header.audio_pts(), expected.header.audio_pts());
    }
  }
  EXPECT_EQ((*reader)->audio_stats().packets, static_cast<int64_t>(stream.packets.size()));
  // A frame with audio cannot go into an archive whose header has no audio track.
  proto::StreamHeader silent = stream.header;
  silent.clear_audio();
  auto writer = ArchiveWriter::Open(dir.File("silent.mkv"), silent);
  ASSERT_TRUE(writer.ok());
  EXPECT_FALSE((*writer)->Write(stream.frames[0]).ok());
}

TEST(CodecAudio, LiveFramingCarriesAudio) {
  const AudioStream stream = MakeAudioStream(4);
  for (const EncodedFrame& frame : stream.frames) {
    proto::Envelope envelope = MakeFrameEnvelope(frame);
    const EncodedFrame back =
        TakeEncodedFrame(envelope.mutable_frame(), stream.header.audio().frame_samples());
    ASSERT_EQ(back.audio.size(), frame.audio.size());
    for (size_t k = 0; k < back.audio.size(); ++k) {
      EXPECT_EQ(back.audio[k].data, frame.audio[k].data);
      EXPECT_EQ(back.audio[k].pts, frame.audio[k].pts);
    }
  }
}

}  // namespace
}  // namespace facecast
