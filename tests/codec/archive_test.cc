// Archive tests: write -> read round trip (headers, bit-exact frames, statistics, seeking)
// and interrupted writes (a writer killed with SIGKILL, a file copied while still open).
#include <gtest/gtest.h>

#include <poll.h>
#include <signal.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstring>
#include <filesystem>
#include <thread>

#include "codec_test_util.h"
#include "facecast/codec/archive.h"

namespace facecast {
namespace {

using testing::Decode;
using testing::Encode;
using testing::HeadOptions;
using testing::MakeFrames;
using testing::ParamsFor;
using testing::ReadBytes;
using testing::SameFrame;
using testing::TempDir;
namespace fs = std::filesystem;

Status WriteArchive(const std::string& path, const proto::StreamHeader& header,
                    const std::vector<EncodedFrame>& frames) {
  Result<std::unique_ptr<ArchiveWriter>> writer = ArchiveWriter::Open(path, header);
  if (!writer.ok()) return writer.status();
  for (const EncodedFrame& frame : frames) FACECAST_RETURN_IF_ERROR((*writer)->Write(frame));
  return (*writer)->Close();
}

// Reads every frame; the last status is returned through `end`.
std::vector<EncodedFrame> ReadAll(ArchiveReader* reader, Status* end = nullptr) {
  std::vector<EncodedFrame> frames;
  for (int guard = 0; guard < 100000; ++guard) {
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

class CodecArchive : public ::testing::Test {
 protected:
  void SetUp() override {
    head_ = HeadOptions(64, 128);
    frames_ = MakeFrames(head_, 7);
    options_.displacement_codec = VideoCodec::kFfv1;
    options_.texture_codec = VideoCodec::kH264Rgb;
    options_.gop_size = 3;
    coded_ = Encode(ParamsFor(head_), options_, frames_, &header_);
    ASSERT_EQ(coded_.size(), frames_.size());
  }

  ProceduralHeadOptions head_;
  std::vector<EllipsoidFrame> frames_;
  EncoderOptions options_;
  proto::StreamHeader header_;
  std::vector<EncodedFrame> coded_;
  TempDir dir_;
};

TEST_F(CodecArchive, WriteReadRoundTrip) {
  const std::string path = dir_.File("a.mkv");
  ASSERT_TRUE(WriteArchive(path, header_, coded_).ok());
  Result<std::unique_ptr<ArchiveReader>> reader = ArchiveReader::Open(path);
  ASSERT_TRUE(reader.ok()) << reader.status().message();
  ArchiveReader& r = **reader;

  // The header comes back; only the H.264 track's extradata is the container's (avcC) record.
  proto::StreamHeader expected = header_, actual = r.header();
  EXPECT_EQ(actual.displacement().extradata(), expected.displacement().extradata());
  EXPECT_FALSE(actual.texture().extradata().empty());
  expected.mutable_texture()->clear_extradata();
  actual.mutable_texture()->clear_extradata();
  EXPECT_EQ(actual.SerializeAsString(), expected.SerializeAsString())
      << actual.DebugString() << "\nvs\n"
      << expected.DebugString();

  Status end;
  const std::vector<EncodedFrame> read = ReadAll(&r, &end);
  EXPECT_EQ(end.code(), StatusCode::kEndOfStream) << end.message();
  ASSERT_EQ(read.size(), coded_.size());
  int64_t displacement_bytes = 0, texture_bytes = 0;
  for (size_t k = 0; k < read.size(); ++k) {
    EXPECT_EQ(read[k].header.SerializeAsString(), coded_[k].header.SerializeAsString());
    EXPECT_EQ(read[k].displacement, coded_[k].displacement);  // FFV1 packets pass unchanged
    displacement_bytes += static_cast<int64_t>(read[k].displacement.size());
    texture_bytes += static_cast<int64_t>(read[k].texture.size());
  }
  const std::vector<EllipsoidFrame> decoded = Decode(r.header(), read);
  ASSERT_EQ(decoded.size(), frames_.size());
  for (size_t k = 0; k < frames_.size(); ++k) EXPECT_TRUE(SameFrame(frames_[k], decoded[k]));

  const ArchiveTrackStats d = r.displacement_stats(), t = r.texture_stats();
  EXPECT_EQ(d.packets, 7);
  EXPECT_EQ(t.packets, 7);
  EXPECT_EQ(d.keyframes, 3);  // frames 0, 3, 6
  EXPECT_EQ(t.keyframes, 3);
  EXPECT_EQ(d.bytes, displacement_bytes);
  EXPECT_EQ(t.bytes, texture_bytes);
  EXPECT_NEAR(r.duration_seconds(), 7 / 25.0, 1.0 / 25);
}

TEST_F(CodecArchive, OpenMemoryReadsTheSameFrames) {
  const std::string path = dir_.File("m.mkv");
  ASSERT_TRUE(WriteArchive(path, header_, coded_).ok());
  const std::vector<uint8_t> bytes = ReadBytes(path);
  Result<std::unique_ptr<ArchiveReader>> file = ArchiveReader::Open(path);
  Result<std::unique_ptr<ArchiveReader>> memory =
      ArchiveReader::OpenMemory(bytes.data(), bytes.size());
  ASSERT_TRUE(file.ok());
  ASSERT_TRUE(memory.ok()) << memory.status().message();
  EXPECT_EQ((*file)->header().SerializeAsString(), (*memory)->header().SerializeAsString());
  const std::vector<EncodedFrame> a = ReadAll(file->get()), b = ReadAll(memory->get());
  ASSERT_EQ(a.size(), b.size());
  for (size_t k = 0; k < a.size(); ++k) {
    EXPECT_EQ(a[k].displacement, b[k].displacement);
    EXPECT_EQ(a[k].texture, b[k].texture);
  }
}

TEST_F(CodecArchive, SeekThenDecode) {
  const std::string path = dir_.File("s.mkv");
  ASSERT_TRUE(WriteArchive(path, header_, coded_).ok());
  Result<std::unique_ptr<ArchiveReader>> reader = ArchiveReader::Open(path);
  ASSERT_TRUE(reader.ok());
  ArchiveReader& r = **reader;
  // Read a little, then seek around.
  EncodedFrame frame;
  ASSERT_TRUE(r.Read(&frame).ok());
  ASSERT_TRUE(r.Read(&frame).ok());
  for (const auto& [target, keyframe] :
       std::initializer_list<std::pair<int64_t, int64_t>>{{4, 3}, {6, 6}, {0, 0}, {5, 3}, {2, 0}}) {
    ASSERT_TRUE(r.Seek(target).ok()) << target;
    ASSERT_TRUE(r.Read(&frame).ok()) << target;
    EXPECT_EQ(frame.header.pts(), keyframe) << "seek to " << target;
    EXPECT_TRUE(frame.header.keyframe());
  }
  // From keyframe 3, a fresh decoder reproduces frames 3..6 exactly.
  ASSERT_TRUE(r.Seek(3).ok());
  const std::vector<EncodedFrame> tail = ReadAll(&r);
  ASSERT_EQ(tail.size(), 4u);
  const std::vector<EllipsoidFrame> decoded = Decode(r.header(), tail);
  ASSERT_EQ(decoded.size(), 4u);
  for (size_t k = 0; k < decoded.size(); ++k) EXPECT_TRUE(SameFrame(frames_[3 + k], decoded[k]));
}

TEST_F(CodecArchive, ClosedWriterRefusesFramesAndWriterValidates) {
  Result<std::unique_ptr<ArchiveWriter>> writer = ArchiveWriter::Open(dir_.File("c.mkv"), header_);
  ASSERT_TRUE(writer.ok());
  ASSERT_TRUE((*writer)->Write(coded_[0]).ok());
  EncodedFrame empty = coded_[1];
  empty.texture.clear();
  EXPECT_EQ((*writer)->Write(empty).code(), StatusCode::kInvalidArgument);
  ASSERT_TRUE((*writer)->Close().ok());
  EXPECT_TRUE((*writer)->Close().ok());  // idempotent
  EXPECT_FALSE((*writer)->Write(coded_[1]).ok());

  proto::StreamHeader bad = header_;
  bad.set_format_version(2);
  EXPECT_FALSE(ArchiveWriter::Open(dir_.File("bad.mkv"), bad).ok());
}

TEST_F(CodecArchive, OpenOnAnUnwritablePathFailsCleanly) {
  // Init fails at avio_open; the half-built writer must not write a trailer on destruction.
  const Result<std::unique_ptr<ArchiveWriter>> nowhere =
      ArchiveWriter::Open(dir_.File("missing-folder/x.mkv"), header_);
  ASSERT_FALSE(nowhere.ok());
  EXPECT_EQ(nowhere.status().code(), StatusCode::kIoError);
  EXPECT_NE(nowhere.status().message().find("missing-folder"), std::string::npos);
}

TEST_F(CodecArchive, FileCopiedWhileTheWriterIsOpenReadsEveryWrittenFrame) {
  const std::string path = dir_.File("open.mkv");
  Result<std::unique_ptr<ArchiveWriter>> writer = ArchiveWriter::Open(path, header_);
  ASSERT_TRUE(writer.ok());
  for (size_t n = 1; n <= coded_.size(); ++n) {
    ASSERT_TRUE((*writer)->Write(coded_[n - 1]).ok());
    // Snapshot the bytes as a crash at this moment would leave them.
    const std::vector<uint8_t> snapshot = ReadBytes(path);
    Result<std::unique_ptr<ArchiveReader>> reader =
        ArchiveReader::OpenMemory(snapshot.data(), snapshot.size());
    ASSERT_TRUE(reader.ok()) << reader.status().message();
    Status end;
    const std::vector<EncodedFrame> read = ReadAll(reader->get(), &end);
    EXPECT_EQ(end.code(), StatusCode::kEndOfStream) << end.message();
    ASSERT_EQ(read.size(), n) << "after writing " << n << " frames";
    const std::vector<EllipsoidFrame> decoded = Decode((*reader)->header(), read);
    ASSERT_EQ(decoded.size(), n);
    EXPECT_TRUE(SameFrame(frames_[n - 1], decoded.back()));
  }
}

// Writes `frames` in a child process that is killed with SIGKILL once `complete` frames are
// on disk (signalled through a pipe), before the writer is closed.
TEST_F(CodecArchive, WriterKilledWithSigkillLeavesAReadableFile) {
  const std::string path = dir_.File("killed.mkv");
  constexpr size_t kComplete = 5;
  int fds[2];
  ASSERT_EQ(pipe(fds), 0);
  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    close(fds[0]);
    Result<std::unique_ptr<ArchiveWriter>> writer = ArchiveWriter::Open(path, header_);
    if (!writer.ok()) _exit(2);
    for (size_t k = 0; k < kComplete; ++k)
      if (!(*writer)->Write(coded_[k]).ok()) _exit(3);
    const char done = 1;
    if (write(fds[1], &done, 1) != 1) _exit(4);
    for (;;) pause();  // wait for the kill, never closing the writer
  }
  close(fds[1]);
  pollfd ready{fds[0], POLLIN, 0};
  ASSERT_EQ(poll(&ready, 1, 30000), 1) << "child did not write its frames";
  char byte = 0;
  const ssize_t got = read(fds[0], &byte, 1);
  close(fds[0]);
  ASSERT_EQ(kill(child, SIGKILL), 0);
  int wstatus = 0;
  ASSERT_EQ(waitpid(child, &wstatus, 0), child);
  ASSERT_EQ(got, 1) << "child exited early with status " << wstatus;
  ASSERT_TRUE(WIFSIGNALED(wstatus));
  EXPECT_EQ(WTERMSIG(wstatus), SIGKILL);

  Result<std::unique_ptr<ArchiveReader>> reader = ArchiveReader::Open(path);
  ASSERT_TRUE(reader.ok()) << reader.status().message();
  Status end;
  const std::vector<EncodedFrame> read = ReadAll(reader->get(), &end);
  EXPECT_EQ(end.code(), StatusCode::kEndOfStream) << end.message();
  ASSERT_EQ(read.size(), kComplete);
  const std::vector<EllipsoidFrame> decoded = Decode((*reader)->header(), read);
  ASSERT_EQ(decoded.size(), kComplete);
  for (size_t k = 0; k < kComplete; ++k) EXPECT_TRUE(SameFrame(frames_[k], decoded[k]));
}

// A child writes intra frames as fast as it can and is killed at an arbitrary moment, most
// likely in the middle of a frame: everything before the cut must still read and decode.
TEST(CodecArchiveKill, WriterKilledMidStreamKeepsEveryCompleteFrame) {
  TempDir dir;
  const ProceduralHeadOptions head = HeadOptions(16, 32);
  const std::vector<EllipsoidFrame> frames = MakeFrames(head, 4);
  EncoderOptions options;
  options.displacement_codec = VideoCodec::kFfv1;
  options.texture_codec = VideoCodec::kFfv1;
  proto::StreamHeader header;
  const std::vector<EncodedFrame> coded = Encode(ParamsFor(head), options, frames, &header);
  ASSERT_EQ(coded.size(), 4u);
  // Bytes of a file holding only the header, and of one frame at most.
  const std::string empty_path = dir.File("empty.mkv");
  size_t header_bytes = 0, frame_bytes = 0;
  {
    Result<std::unique_ptr<ArchiveWriter>> w = ArchiveWriter::Open(empty_path, header);
    ASSERT_TRUE(w.ok());
    header_bytes = ReadBytes(empty_path).size();
    ASSERT_TRUE((*w)->Write(coded[0]).ok());
    frame_bytes = ReadBytes(empty_path).size() - header_bytes;
  }
  const std::string path = dir.File("killed.mkv");
  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    Result<std::unique_ptr<ArchiveWriter>> writer = ArchiveWriter::Open(path, header);
    if (!writer.ok()) _exit(2);
    for (int64_t pts = 0;; ++pts) {
      EncodedFrame frame = coded[static_cast<size_t>(pts % 4)];
      frame.header.set_pts(pts);
      if (!(*writer)->Write(frame).ok()) _exit(3);
    }
  }
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  std::error_code error;
  while (std::chrono::steady_clock::now() < deadline &&
         (!fs::exists(path) || fs::file_size(path, error) < header_bytes + 60 * frame_bytes))
    std::this_thread::sleep_for(std::chrono::microseconds(200));
  ASSERT_EQ(kill(child, SIGKILL), 0);
  int wstatus = 0;
  ASSERT_EQ(waitpid(child, &wstatus, 0), child);
  ASSERT_TRUE(WIFSIGNALED(wstatus)) << "child exited with " << wstatus;
  const size_t size = fs::file_size(path);
  Result<std::unique_ptr<ArchiveReader>> reader = ArchiveReader::Open(path);
  ASSERT_TRUE(reader.ok()) << reader.status().message();
  Status end;
  const std::vector<EncodedFrame> read = ReadAll(reader->get(), &end);
  EXPECT_EQ(end.code(), StatusCode::kEndOfStream) << end.message();
  // Every frame wholly on disk is recovered: at most the one being written is lost (frames
  // differ slightly in size, hence the slack of one more).
  const size_t complete = (size - header_bytes) / (frame_bytes + frame_bytes / 8);
  EXPECT_GE(read.size() + 2, complete) << size << " bytes";
  ASSERT_GE(read.size(), 50u);
  Result<std::unique_ptr<FrameDecoder>> decoder = FrameDecoder::Create((*reader)->header());
  ASSERT_TRUE(decoder.ok());
  for (size_t k = 0; k < read.size(); ++k) {
    ASSERT_EQ(read[k].header.pts(), static_cast<int64_t>(k));
    ASSERT_TRUE((*decoder)->SendFrame(read[k]).ok()) << k;
    EllipsoidFrame out;
    ASSERT_TRUE((*decoder)->ReceiveFrame(&out).ok()) << k;
    ASSERT_EQ(out.displacement.pixels, frames[k % 4].displacement.pixels) << k;
    ASSERT_EQ(out.texture.pixels, frames[k % 4].texture.pixels) << k;
  }
}

}  // namespace
}  // namespace facecast
