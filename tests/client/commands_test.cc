// The token, publish and subscribe subcommands, end to end through an in-process server.
#include "facecast/client/commands.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <thread>

#include "facecast/codec/archive.h"
#include "facecast/server/server.h"
#include "test_support.h"

namespace facecast::client {
namespace {

using namespace facecast::server::testing;  // NOLINT

int Invoke(int (*command)(int, char**), std::vector<std::string> args) {
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  return command(static_cast<int>(args.size()), argv.data());
}

TEST(TokenCommand, PrintsAVerifiableToken) {
  ::testing::internal::CaptureStdout();
  const int rc = Invoke(RunTokenCommand, {"token", "--room", "demo", "--role", "subscribe", "--ttl",
                                       "60", "--secret", kSecret});
  std::string out = ::testing::internal::GetCapturedStdout();
  ASSERT_EQ(rc, 0);
  ASSERT_FALSE(out.empty());
  ASSERT_EQ(out.back(), '\n');
  out.pop_back();
  server::TokenCheck check = server::VerifyToken(out, kSecret, server::UnixNow());
  ASSERT_TRUE(check.ok()) << check.message;
  EXPECT_EQ(check.claims.room, "demo");
  EXPECT_EQ(check.claims.role, proto::ROLE_SUBSCRIBE);
  EXPECT_LE(check.claims.expiry_unix, server::UnixNow() + 60);
}

TEST(TokenCommand, UsageErrors) {
  ::testing::internal::CaptureStdout();
  EXPECT_EQ(Invoke(RunTokenCommand, {"token", "--help"}), 0);
  EXPECT_NE(::testing::internal::GetCapturedStdout().find("usage: facecast token"), std::string::npos);
  EXPECT_EQ(Invoke(RunTokenCommand, {"token", "--room", "r", "--role", "admin", "--ttl", "5",
                                  "--secret", kSecret}), 2);
  EXPECT_EQ(Invoke(RunTokenCommand, {"token", "--room", "r", "--role", "publish", "--ttl", "-5",
                                  "--secret", kSecret}), 2);
  EXPECT_EQ(Invoke(RunTokenCommand, {"token", "--room", "r", "--role", "publish", "--ttl", "5",
                                  "--secret", "short"}), 2);
  EXPECT_EQ(Invoke(RunTokenCommand, {"token", "--bogus"}), 2);
  ::unsetenv("FACECAST_SECRET");
  EXPECT_EQ(Invoke(RunTokenCommand, {"token", "--room", "r", "--role", "publish", "--ttl", "5"}), 2);
}

TEST(PublishSubscribeCommands, HelpAndUsage) {
  ::testing::internal::CaptureStdout();
  EXPECT_EQ(Invoke(RunPublishCommand, {"publish", "--help"}), 0);
  EXPECT_EQ(Invoke(RunSubscribeCommand, {"subscribe", "--help"}), 0);
  const std::string out = ::testing::internal::GetCapturedStdout();
  EXPECT_NE(out.find("usage: facecast publish"), std::string::npos);
  EXPECT_NE(out.find("usage: facecast subscribe"), std::string::npos);
  EXPECT_EQ(Invoke(RunPublishCommand, {"publish", "--room", "r"}), 2);
  EXPECT_EQ(Invoke(RunSubscribeCommand, {"subscribe", "--server", "127.0.0.1:1", "--room", "r",
                                      "--token", "t", "--out", "a", "--stats"}), 2);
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
  EXPECT_EQ(Invoke(RunSubscribeCommand, {"subscribe", "--server", address_, "--room", "x", "--token",
                                      "bad.token", "--seconds", "5"}),
            1);
  EXPECT_EQ(Invoke(RunPublishCommand, {"publish", "--server", address_, "--room", "x", "--token",
                                    Token("x", proto::ROLE_SUBSCRIBE), "--source", "synth",
                                    "--seconds", "1"}),
            1);
}

TEST_F(CommandsTest, SynthPublishDecodesIntoMeshesAndArchive) {
  const std::filesystem::path dir =
      std::filesystem::path(::testing::TempDir()) / "facecast_subscribe_out";
  std::filesystem::remove_all(dir);
  const std::string archive = (std::filesystem::path(::testing::TempDir()) / "facecast_live.mkv").string();
  std::filesystem::remove(archive);
  int out_rc = -1, archive_rc = -1;
  std::thread meshes([&] {
    out_rc = Invoke(RunSubscribeCommand, {"subscribe", "--server", address_, "--room", "live",
                                       "--token", Token("live", proto::ROLE_SUBSCRIBE),
                                       "--seconds", "15", "--out", dir.string()});
  });
  std::thread muxer([&] {
    archive_rc = Invoke(RunSubscribeCommand, {"subscribe", "--server", address_, "--room", "live",
                                           "--token", Token("live", proto::ROLE_SUBSCRIBE),
                                           "--seconds", "15", "--archive", archive});
  });
  ASSERT_TRUE(WaitUntil([&] {
    return MetricValue(server_->MetricsText(), "facecast_subscribers") == 2;
  }));
  const int publish_rc = Invoke(RunPublishCommand, {"publish", "--server", address_, "--room", "live",
                                                 "--token", Token("live", proto::ROLE_PUBLISH),
                                                 "--source", "synth", "--seconds", "1"});
  EXPECT_EQ(publish_rc, 0);
  // Wait until both subscribers have everything the server sent, then end them.
  const double frames = 25;  // 1 s at 25 fps
  EXPECT_TRUE(WaitUntil([&] {
    return MetricValue(server_->MetricsText(), "facecast_received_frames_total") == frames;
  }));
  EXPECT_TRUE(WaitUntil([&] {
    return MetricValue(server_->MetricsText(), "facecast_sent_frames_total") == 2 * frames;
  }, 60000));
  // The stream has no end message: the subscribers run until --seconds.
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

}  // namespace
}  // namespace facecast::client
