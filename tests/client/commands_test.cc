// The token, publish and subscribe subcommands, end to end through an in-process server.
#include "commands.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <thread>

#include "facecast/capture/procedural_head.h"
#include "facecast/codec/archive.h"
#include "facecast/codec/audio.h"
#include "facecast/codec/encoder.h"
#include "facecast/server/server.h"
#include "test_support.h"

namespace facecast::client {
namespace {

using namespace facecast::server::testing;  // NOLINT

TEST(TokenCommand, PrintsAVerifiableToken) {
  ::testing::internal::CaptureStdout();
  const int rc = Invoke(tools::RunToken, {"token", "--room", "demo", "--role", "subscribe", "--ttl",
                                          "60", "--secret", kSecret});
  std::string out = ::testing::internal::GetCapturedStdout();
  ASSERT_EQ(rc, 0);
  ASSERT_FALSE(out.empty());
  ASSERT_EQ(out.back(), '\n');
  out.pop_back();
  net::TokenCheck check = net::VerifyToken(out, kSecret, net::UnixNow());
  ASSERT_TRUE(check.ok()) << check.message;
  EXPECT_EQ(check.claims.room, "demo");
  EXPECT_EQ(check.claims.role, proto::ROLE_SUBSCRIBE);
  EXPECT_LE(check.claims.expiry_unix, net::UnixNow() + 60);
}

TEST(TokenCommand, UsageErrors) {
  ::testing::internal::CaptureStdout();
  EXPECT_EQ(Invoke(tools::RunToken, {"token", "--help"}), 0);
  EXPECT_NE(::testing::internal::GetCapturedStdout().find("usage: facecast token"),
            std::string::npos);
  EXPECT_EQ(Invoke(tools::RunToken,
                   {"token", "--room", "r", "--role", "admin", "--ttl", "5", "--secret", kSecret}),
            2);
  EXPECT_EQ(Invoke(tools::RunToken, {"token", "--room", "r", "--role", "publish", "--ttl", "-5",
                                     "--secret", kSecret}),
            2);
  EXPECT_EQ(Invoke(tools::RunToken, {"token", "--room", "r", "--role", "publish", "--ttl", "5",
                                     "--secret", "short"}),
            2);
  EXPECT_EQ(Invoke(tools::RunToken, {"token", "--bogus"}), 2);
  ::unsetenv("FACECAST_SECRET");
  EXPECT_EQ(Invoke(tools::RunToken, {"token", "--room", "r", "--role", "publish", "--ttl", "5"}),
            2);
}

TEST(PublishSubscribeCommands, HelpAndUsage) {
  ::testing::internal::CaptureStdout();
  EXPECT_EQ(Invoke(tools::RunPublish, {"publish", "--help"}), 0);
  EXPECT_EQ(Invoke(tools::RunSubscribe, {"subscribe", "--help"}), 0);
  const std::string out = ::testing::internal::GetCapturedStdout();
  EXPECT_NE(out.find("usage: facecast publish"), std::string::npos);
  EXPECT_NE(out.find("usage: facecast subscribe"), std::string::npos);
  EXPECT_EQ(Invoke(tools::RunPublish, {"publish", "--room", "r"}), 2);
  EXPECT_EQ(Invoke(tools::RunSubscribe, {"subscribe", "--server", "127.0.0.1:1", "--room", "r",
                                         "--token", "t", "--out", "a", "--stats"}),
            2);
}

class CommandsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto s = server::Server::Create(TestOptions());
    ASSERT_TRUE(s.ok());
    server_ = std::move(*s);
    ASSERT_TRUE(server_->Start().ok());
    address_ = "127.0.0.1:" + std::to_string(server_->port());
  }
  void TearDown() override { server_->Stop(); }
  std::unique_ptr<server::Server> server_;
  std::string address_;
};

TEST_F(CommandsTest, RefusedSubscribeExitsNonZero) {
  EXPECT_EQ(Invoke(tools::RunSubscribe, {"subscribe", "--server", address_, "--room", "x",
                                         "--token", "bad.token", "--seconds", "5"}),
            1);
  EXPECT_EQ(Invoke(tools::RunPublish,
                   {"publish", "--server", address_, "--room", "x", "--token",
                    Token("x", proto::ROLE_SUBSCRIBE), "--source", "synth", "--seconds", "1"}),
            1);
}

TEST_F(CommandsTest, SynthPublishDecodesIntoMeshesAndArchive) {
  const std::filesystem::path dir =
      std::filesystem::path(::testing::TempDir()) / "facecast_subscribe_out";
  std::filesystem::remove_all(dir);
  const std::string archive =
      (std::filesystem::path(::testing::TempDir()) / "facecast_live.mkv").string();
  std::filesystem::remove(archive);
  int out_rc = -1, archive_rc = -1;
  std::thread meshes([&] {
    out_rc = Invoke(tools::RunSubscribe, {"subscribe", "--server", address_, "--room", "live",
                                          "--token", Token("live", proto::ROLE_SUBSCRIBE),
                                          "--seconds", "30", "--until-end", "--out", dir.string()});
  });
  std::thread muxer([&] {
    archive_rc =
        Invoke(tools::RunSubscribe, {"subscribe", "--server", address_, "--room", "live", "--token",
                                     Token("live", proto::ROLE_SUBSCRIBE), "--seconds", "30",
                                     "--until-end", "--archive", archive});
  });
  ASSERT_TRUE(
      WaitUntil([&] { return MetricValue(server_->MetricsText(), "facecast_subscribers") == 2; }));
  const int publish_rc =
      Invoke(tools::RunPublish,
             {"publish", "--server", address_, "--room", "live", "--token",
              Token("live", proto::ROLE_PUBLISH), "--source", "synth", "--seconds", "1"});
  EXPECT_EQ(publish_rc, 0);
  // Wait until both subscribers have everything the server sent, then end them.
  const double frames = 25;  // 1 s at 25 fps
  EXPECT_TRUE(WaitUntil([&] {
    return MetricValue(server_->MetricsText(), "facecast_received_frames_total") == frames;
  }));
  EXPECT_TRUE(WaitUntil(
      [&] {
        return MetricValue(server_->MetricsText(), "facecast_sent_frames_total") == 2 * frames;
      },
      60000));
  // The publisher ends its stream; --until-end makes the subscribers exit then.
  meshes.join();
  muxer.join();
  EXPECT_EQ(out_rc, 0);
  EXPECT_EQ(archive_rc, 0);
  size_t plys = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir))
    if (entry.path().extension() == ".ply" && entry.file_size() > 1000) ++plys;
  EXPECT_EQ(plys, 25u);
  auto reader = ArchiveReader::Open(archive);
  ASSERT_TRUE(reader.ok()) << reader.status().message();
  EncodedFrame frame;
  int read = 0;
  while ((*reader)->Read(&frame).ok()) ++read;
  EXPECT_EQ(read, 25);
}

// The simulated rig live (--source capture) at the low-rate profile: the subscriber's archive
// holds a lossy stream (windowed displacement with its mask track) of every frame sent.
TEST_F(CommandsTest, LiveCapturePublishesTheLowRateProfile) {
  const std::string archive =
      (std::filesystem::path(::testing::TempDir()) / "facecast_live_capture.mkv").string();
  std::filesystem::remove(archive);
  int subscribe_rc = -1;
  std::thread subscriber([&] {
    subscribe_rc =
        Invoke(tools::RunSubscribe, {"subscribe", "--server", address_, "--room", "rig", "--token",
                                     Token("rig", proto::ROLE_SUBSCRIBE), "--archive", archive});
  });
  ASSERT_TRUE(
      WaitUntil([&] { return MetricValue(server_->MetricsText(), "facecast_subscribers") == 1; }));
  EXPECT_EQ(
      Invoke(tools::RunPublish, {"publish", "--server", address_, "--room", "rig", "--token",
                                 Token("rig", proto::ROLE_PUBLISH), "--source", "capture", "--map",
                                 "32", "--scale", "0.25", "--seconds", "0.4", "--bitrate", "120k"}),
      0);
  subscriber.join();
  EXPECT_EQ(subscribe_rc, 0);
  auto reader = ArchiveReader::Open(archive);
  ASSERT_TRUE(reader.ok()) << reader.status().message();
  const proto::StreamHeader& header = (*reader)->header();
  EXPECT_FALSE(header.displacement().lossless());
  EXPECT_TRUE(header.has_mask());
  EXPECT_EQ(header.map().width(), 32u);
  EXPECT_EQ(header.texture().width(), 64u);
  EncodedFrame frame;
  int read = 0;
  while ((*reader)->Read(&frame).ok()) ++read;
  EXPECT_EQ(read, 10);  // 0.4 s at 25 frames/s
}

TEST_F(CommandsTest, EncoderFlagsAreForLiveSourcesOnly) {
  const std::string token = Token("flags", proto::ROLE_PUBLISH);
  // Coder settings cannot apply to an archive (sent as it is) ...
  EXPECT_EQ(Invoke(tools::RunPublish, {"publish", "--server", address_, "--room", "flags",
                                       "--token", token, "--source", "x.mkv", "--bitrate", "300k"}),
            2);
  // ... the rig flags only to --source capture, and contradictions are refused.
  EXPECT_EQ(Invoke(tools::RunPublish, {"publish", "--server", address_, "--room", "flags",
                                       "--token", token, "--source", "synth", "--map", "64"}),
            2);
  EXPECT_EQ(
      Invoke(tools::RunPublish, {"publish", "--server", address_, "--room", "flags", "--token",
                                 token, "--source", "synth", "--lossless", "--bitrate", "300k"}),
      2);
}

// An archive with an Opus track, published as a file: the audio reaches the subscriber's
// re-muxed archive packet for packet, and the subscriber exits at the end of the stream.
TEST_F(CommandsTest, ArchiveAudioTravelsWithTheFramesAndTheStreamEnds) {
  const std::filesystem::path tmp(::testing::TempDir());
  const std::string source = (tmp / "facecast_audio_source.mkv").string();
  const std::string received = (tmp / "facecast_audio_received.mkv").string();
  std::filesystem::remove(received);
  ProceduralHeadOptions head;
  head.map.width = head.map.height = 32;
  head.texture_width = head.texture_height = 64;
  ASSERT_TRUE(head.Validate().ok());
  ProceduralHead generator(head);
  StreamParams params;
  params.map = head.map;
  params.range_mm = head.range_mm;
  params.texture_width = head.texture_width;
  params.texture_height = head.texture_height;
  auto encoder = FrameEncoder::Create(params, EncoderOptions());
  ASSERT_TRUE(encoder.ok()) << encoder.status().message();
  std::vector<EncodedFrame> frames;
  for (uint32_t i = 0; i <= 10; ++i) {
    EllipsoidFrame frame = generator.Frame(i);
    ASSERT_TRUE((*encoder)->SendFrame(i < 10 ? &frame : nullptr).ok());
    EncodedFrame coded;
    while ((*encoder)->ReceiveFrame(&coded).ok()) frames.push_back(std::move(coded));
  }
  ASSERT_EQ(frames.size(), 10u);
  std::vector<int16_t> pcm(16000 * 10 / 25);
  for (size_t n = 0; n < pcm.size(); ++n)
    pcm[n] = static_cast<int16_t>(((n * 7919) % 2000) * 4 - 4000);
  proto::StreamHeader header = (*encoder)->header();
  auto packets = EncodeAudioClip(pcm.data(), pcm.size(), 16000, 1, {}, header.mutable_audio());
  ASSERT_TRUE(packets.ok()) << packets.status().message();
  ASSERT_TRUE(AttachAudioToFrames(*packets, 25, 1, &frames).ok());
  {
    auto writer = ArchiveWriter::Open(source, header);
    ASSERT_TRUE(writer.ok()) << writer.status().message();
    for (const EncodedFrame& f : frames) ASSERT_TRUE((*writer)->Write(f).ok());
    ASSERT_TRUE((*writer)->Close().ok());
  }

  int subscribe_rc = -1;
  std::thread subscriber([&] {
    // No --seconds: it runs until the publisher ends the stream.
    subscribe_rc = Invoke(tools::RunSubscribe,
                          {"subscribe", "--server", address_, "--room", "audio", "--token",
                           Token("audio", proto::ROLE_SUBSCRIBE), "--archive", received});
  });
  ASSERT_TRUE(
      WaitUntil([&] { return MetricValue(server_->MetricsText(), "facecast_subscribers") == 1; }));
  EXPECT_EQ(
      Invoke(tools::RunPublish, {"publish", "--server", address_, "--room", "audio", "--token",
                                 Token("audio", proto::ROLE_PUBLISH), "--source", source}),
      0);
  subscriber.join();
  EXPECT_EQ(subscribe_rc, 0);
  auto reader = ArchiveReader::Open(received);
  ASSERT_TRUE(reader.ok()) << reader.status().message();
  ASSERT_TRUE((*reader)->header().has_audio());
  size_t index = 0;
  EncodedFrame frame;
  while ((*reader)->Read(&frame).ok()) {
    ASSERT_LT(index, frames.size());
    ASSERT_EQ(frame.audio.size(), frames[index].audio.size()) << "frame " << index;
    for (size_t k = 0; k < frame.audio.size(); ++k) {
      EXPECT_EQ(frame.audio[k].data, frames[index].audio[k].data);
      EXPECT_EQ(frame.audio[k].pts, frames[index].audio[k].pts);
    }
    ++index;
  }
  EXPECT_EQ(index, frames.size());
}

}  // namespace
}  // namespace facecast::client
