// Seeking in archives (ArchiveReader::Seek): through the Cues of a closed file and by the
// linear fallback in a file whose writer was interrupted; lossless and lossy streams, both
// with audio. The reference is always a full decode from frame 0.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "codec_test_util.h"
#include "facecast/codec/archive.h"
#include "facecast/codec/audio.h"

namespace facecast {
namespace {

using testing::HeadOptions;
using testing::MakeFrames;
using testing::ParamsFor;
using testing::ReadBytes;
using testing::SameFrame;
using testing::TempDir;
using testing::WriteBytes;

constexpr int kGop = 4;
constexpr int kFrames = 4 * kGop;  // four GOPs: keyframes 0, 4, 8, 12

std::vector<EncodedFrame> ReadAll(ArchiveReader* reader, Status* end = nullptr) {
  std::vector<EncodedFrame> frames;
  for (int guard = 0; guard < 10000; ++guard) {
    EncodedFrame frame;
    Status s = reader->Read(&frame);
    if (!s.ok()) {
      if (end) *end = s;
      return frames;
    }
    frames.push_back(std::move(frame));
  }
  ADD_FAILURE() << "reader never ended";
  return frames;
}

// Decodes `coded` with a fresh decoder, keeping the frames with pts >= `first`.
std::vector<EllipsoidFrame> DecodeFrom(const proto::StreamHeader& header,
                                       const std::vector<EncodedFrame>& coded, int64_t first) {
  std::vector<EllipsoidFrame> out;
  for (EllipsoidFrame& frame : testing::Decode(header, coded))
    if (static_cast<int64_t>(frame.index) >= first) out.push_back(std::move(frame));
  return out;
}

// Pseudo-random speech-band noise (as in audio_test.cc).
std::vector<int16_t> Noise(int rate, double seconds) {
  std::vector<int16_t> pcm(static_cast<size_t>(rate * seconds));
  uint32_t state = 777;
  double lowpassed = 0;
  for (int16_t& sample : pcm) {
    state = state * 1103515245u + 12345u;
    lowpassed = 0.8 * lowpassed + 0.2 * (static_cast<double>(state >> 8) / (1u << 24) * 2 - 1);
    sample = static_cast<int16_t>(std::lround(lowpassed * 12000));
  }
  return pcm;
}

class ArchiveSeeking : public ::testing::TestWithParam<bool> {  // param: lossless
 protected:
  void SetUp() override {
    const ProceduralHeadOptions head = HeadOptions(32, 64);
    frames_ = MakeFrames(head, kFrames);
    EncoderOptions options;
    options.gop_size = kGop;
    if (GetParam()) {
      options.displacement_codec = VideoCodec::kFfv1;
      options.texture_codec = VideoCodec::kH264Rgb;
    } else {
      options.lossless = false;
      options.displacement_codec = options.texture_codec = VideoCodec::kH264;
    }
    // The header is taken after coding: a lossy encoder sets its window from the first frame.
    Result<std::unique_ptr<FrameEncoder>> encoder = FrameEncoder::Create(ParamsFor(head), options);
    ASSERT_TRUE(encoder.ok()) << encoder.status().message();
    coded_ = testing::EncodeAll(encoder->get(), frames_);
    header_ = (*encoder)->header();
    ASSERT_EQ(coded_.size(), static_cast<size_t>(kFrames));
    const std::vector<int16_t> pcm = Noise(16000, kFrames / 25.0);
    proto::AudioTrack track;
    Result<std::vector<AudioPacket>> audio =
        EncodeAudioClip(pcm.data(), pcm.size(), 16000, 1, {}, &track);
    ASSERT_TRUE(audio.ok()) << audio.status().message();
    *header_.mutable_audio() = track;
    ASSERT_TRUE(AttachAudioToFrames(std::move(*audio), 25, 1, &coded_).ok());
    ASSERT_EQ(header_.has_mask(), !GetParam());
  }

  // Writes frames [0, count) and closes the file (count < 0: all).
  std::string Write(const std::string& name, int count = -1, bool close = true) {
    const std::string path = dir_.File(name);
    Result<std::unique_ptr<ArchiveWriter>> writer = ArchiveWriter::Open(path, header_);
    EXPECT_TRUE(writer.ok()) << writer.status().message();
    if (!writer.ok()) return path;
    const size_t n = count < 0 ? coded_.size() : static_cast<size_t>(count);
    for (size_t k = 0; k < n; ++k) EXPECT_TRUE((*writer)->Write(coded_[k]).ok());
    if (close) {
      EXPECT_TRUE((*writer)->Close().ok());
    } else {
      snapshot_ = ReadBytes(path);  // as a crash at this moment leaves the file
    }
    return path;
  }

  // Seeks `reader` to `target`, reads to the end and checks every frame against the full
  // decode: the coded frames (with their audio) are those written from the keyframe on, and
  // the decoded frames from `target` on are exactly those of the full decode.
  void ExpectSeekMatches(ArchiveReader* reader, int64_t target, int64_t keyframe, bool cues,
                         int64_t last) {
    SCOPED_TRACE("seek to frame " + std::to_string(target));
    Result<ArchiveSeek> seek = reader->Seek(target);
    ASSERT_TRUE(seek.ok()) << seek.status().message();
    EXPECT_EQ(seek->target_pts, target);
    EXPECT_EQ(seek->keyframe_pts, keyframe);
    EXPECT_EQ(seek->first_pts, target);
    EXPECT_EQ(seek->used_cues, cues);
    const std::vector<EncodedFrame> tail = ReadAll(reader);
    ASSERT_EQ(tail.size(), static_cast<size_t>(last - keyframe + 1));
    for (size_t k = 0; k < tail.size(); ++k) {
      const EncodedFrame& expected = read_[static_cast<size_t>(keyframe) + k];
      ASSERT_EQ(tail[k].header.pts(), expected.header.pts());
      EXPECT_EQ(tail[k].displacement, expected.displacement);
      EXPECT_EQ(tail[k].texture, expected.texture);
      EXPECT_EQ(tail[k].mask, expected.mask);
      ASSERT_EQ(tail[k].audio.size(), expected.audio.size()) << "frame " << k;
      for (size_t a = 0; a < tail[k].audio.size(); ++a) {
        EXPECT_EQ(tail[k].audio[a].pts, expected.audio[a].pts);
        EXPECT_EQ(tail[k].audio[a].data, expected.audio[a].data);
      }
    }
    const std::vector<EllipsoidFrame> decoded = DecodeFrom(reader->header(), tail, target);
    ASSERT_EQ(decoded.size(), static_cast<size_t>(last - target + 1));
    EXPECT_EQ(static_cast<int64_t>(decoded.front().index), target);
    for (size_t k = 0; k < decoded.size(); ++k)
      EXPECT_TRUE(SameFrame(reference_[static_cast<size_t>(target) + k], decoded[k]));
  }

  // The full decode from frame 0 of the archive at `path`.
  void DecodeReference(ArchiveReader* reader) {
    read_ = ReadAll(reader);
    ASSERT_EQ(read_.size(), coded_.size());
    for (size_t k = 0; k < read_.size(); ++k) {  // what was written comes back
      EXPECT_EQ(read_[k].header.SerializeAsString(), coded_[k].header.SerializeAsString());
      ASSERT_EQ(read_[k].audio.size(), coded_[k].audio.size());
      for (size_t a = 0; a < read_[k].audio.size(); ++a) {
        EXPECT_EQ(read_[k].audio[a].pts, coded_[k].audio[a].pts);
        EXPECT_EQ(read_[k].audio[a].data, coded_[k].audio[a].data);
      }
    }
    reference_ = DecodeFrom(reader->header(), read_, 0);
    if (GetParam()) {  // lossless: the reference is the input itself
      ASSERT_EQ(reference_.size(), frames_.size());
      for (size_t k = 0; k < frames_.size(); ++k) EXPECT_TRUE(SameFrame(frames_[k], reference_[k]));
    } else {
      ASSERT_EQ(reference_.size(), frames_.size());
    }
  }

  std::vector<EllipsoidFrame> frames_, reference_;
  proto::StreamHeader header_;
  std::vector<EncodedFrame> coded_, read_;  // as written, and as a full read returns them
  std::vector<uint8_t> snapshot_;
  TempDir dir_;
};

TEST_P(ArchiveSeeking, ThroughCuesGivesTheFramesOfAFullDecode) {
  const std::string path = Write("closed.mkv");
  Result<std::unique_ptr<ArchiveReader>> reader = ArchiveReader::Open(path);
  ASSERT_TRUE(reader.ok()) << reader.status().message();
  ArchiveReader& r = **reader;
  DecodeReference(&r);
  ASSERT_EQ(reference_.size(), static_cast<size_t>(kFrames));
  constexpr int64_t kLast = kFrames - 1;
  ExpectSeekMatches(&r, 9, 8, true, kLast);  // inside GOP 3 (frames 8..11)
  ExpectSeekMatches(&r, 0, 0, true, kLast);
  ExpectSeekMatches(&r, 8, 8, true, kLast);  // on a keyframe
  ExpectSeekMatches(&r, 7, 4, true, kLast);  // last frame of GOP 2
  ExpectSeekMatches(&r, kLast, 12, true, kLast);
  // Seconds: frame floor(S * 25); 9 / 25 s is frame 9 despite rounding.
  Result<ArchiveSeek> by_time = r.SeekSeconds(9 / 25.0);
  ASSERT_TRUE(by_time.ok()) << by_time.status().message();
  EXPECT_EQ(by_time->first_pts, 9);
  EXPECT_EQ(by_time->keyframe_pts, 8);
  EncodedFrame frame;
  ASSERT_TRUE(r.Read(&frame).ok());
  EXPECT_EQ(frame.header.pts(), 8);
  ASSERT_TRUE(r.SeekSeconds(0.39).ok());  // still frame 9 (shown 0.36 .. 0.40 s)
  ASSERT_TRUE(r.Read(&frame).ok());
  EXPECT_EQ(frame.header.pts(), 8);
  // Past the end and before the start are refused with a message naming the last frame.
  Result<ArchiveSeek> past = r.Seek(kFrames);
  ASSERT_FALSE(past.ok());
  EXPECT_EQ(past.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(past.status().message().find("past the end"), std::string::npos);
  EXPECT_NE(past.status().message().find("last complete frame 15"), std::string::npos)
      << past.status().message();
  EXPECT_FALSE(r.SeekSeconds(kFrames / 25.0).ok());
  EXPECT_FALSE(r.SeekSeconds(3600).ok());
  EXPECT_EQ(r.Seek(-1).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(r.SeekSeconds(-0.5).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(r.SeekSeconds(std::nan("")).status().code(), StatusCode::kInvalidArgument);
  // After a refused seek the next one works.
  ExpectSeekMatches(&r, 5, 4, true, kLast);

  // The Cues take a fresh reader straight to the last GOP: it demuxes the frames 12 and 13
  // only (a linear scan reads all 14; see the test below).
  Result<std::unique_ptr<ArchiveReader>> fresh = ArchiveReader::Open(path);
  ASSERT_TRUE(fresh.ok());
  ASSERT_TRUE((*fresh)->Seek(13).ok());
  EXPECT_EQ((*fresh)->displacement_stats().packets, 2);
}

TEST_P(ArchiveSeeking, FileWithoutCuesFallsBackToALinearScan) {
  // 14 frames written, the writer never closed (no Cues), and the file cut in the middle of
  // frame 14's blocks, as an interrupted write leaves it.
  Write("open.mkv", 14, false);
  const std::vector<uint8_t> full = snapshot_;
  Write("open15.mkv", 15, false);
  ASSERT_GT(snapshot_.size(), full.size());
  std::vector<uint8_t> cut(
      snapshot_.begin(),
      snapshot_.begin() +
          static_cast<std::ptrdiff_t>(full.size() + (snapshot_.size() - full.size()) / 2));
  const std::string path = dir_.File("cut.mkv");
  WriteBytes(path, cut);
  // The reference: a full decode of the closed file.
  {
    Result<std::unique_ptr<ArchiveReader>> closed = ArchiveReader::Open(Write("closed.mkv"));
    ASSERT_TRUE(closed.ok());
    DecodeReference(closed->get());
  }
  constexpr int64_t kLast = 13;  // the last complete frame
  for (const bool memory : {false, true}) {
    SCOPED_TRACE(memory ? "memory" : "file");
    Result<std::unique_ptr<ArchiveReader>> reader =
        memory ? ArchiveReader::OpenMemory(cut.data(), cut.size()) : ArchiveReader::Open(path);
    ASSERT_TRUE(reader.ok()) << reader.status().message();
    ArchiveReader& r = **reader;
    ExpectSeekMatches(&r, 9, 8, false, kLast);
    ExpectSeekMatches(&r, 2, 0, false, kLast);
    ExpectSeekMatches(&r, kLast, 12, false, kLast);
    Result<ArchiveSeek> past = r.Seek(kLast + 1);
    ASSERT_FALSE(past.ok());
    EXPECT_EQ(past.status().code(), StatusCode::kInvalidArgument);
    EXPECT_NE(past.status().message().find("last complete frame 13"), std::string::npos)
        << past.status().message();
    ExpectSeekMatches(&r, 4, 4, false, kLast);
  }
  // Without Cues a fresh reader demuxes every frame up to the target.
  Result<std::unique_ptr<ArchiveReader>> fresh = ArchiveReader::Open(path);
  ASSERT_TRUE(fresh.ok());
  ASSERT_TRUE((*fresh)->Seek(13).ok());
  EXPECT_EQ((*fresh)->displacement_stats().packets, 14);
}

INSTANTIATE_TEST_SUITE_P(Modes, ArchiveSeeking, ::testing::Values(true, false),
                         [](const ::testing::TestParamInfo<bool>& mode) {
                           return mode.param ? "Lossless" : "Lossy";
                         });

}  // namespace
}  // namespace facecast
