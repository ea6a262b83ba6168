// The client library against an in-process server on an ephemeral loopback port.
#include "facecast/client/client.h"

#include <gtest/gtest.h>

#include <mutex>
#include <thread>

#include "facecast/server/server.h"
#include "test_support.h"

namespace facecast::client {
namespace {

using namespace facecast::server::testing;  // NOLINT
using server::Server;
using server::ServerOptions;

std::unique_ptr<Server> StartServer(ServerOptions o = TestOptions()) {
  auto s = Server::Create(o);
  if (!s.ok()) return nullptr;
  if (!(*s)->Start().ok()) return nullptr;
  return std::move(*s);
}

ClientOptions Options(const Server& server, const std::string& room, proto::Role role) {
  ClientOptions o;
  o.server = "127.0.0.1:" + std::to_string(server.port());
  o.room = room;
  o.token = Token(room, role);
  o.reconnect_initial_ms = 50;
  o.reconnect_max_ms = 200;
  return o;
}

proto::FramePacket Packet(uint32_t index, bool keyframe) {
  return FrameMessageFor(index, keyframe).frame();
}

/// Runs a Subscriber on its own thread and records what it delivers.
class Recorder {
 public:
  explicit Recorder(const ClientOptions& options) {
    SubscriberCallbacks cb;
    cb.on_header = [this](const proto::StreamHeader&) {
      std::lock_guard<std::mutex> lock(mutex_);
      events_.push_back(-1);
    };
    cb.on_frame = [this](proto::FramePacket& f) {
      std::lock_guard<std::mutex> lock(mutex_);
      events_.push_back(f.header().frame_index());
      keyframes_.push_back(f.header().keyframe());
    };
    subscriber_ = std::make_unique<Subscriber>(options, cb);
    thread_ = std::thread([this] { result_ = subscriber_->Run(); });
  }
  ~Recorder() { Stop(); }
  void Stop() {
    subscriber_->Stop();
    if (thread_.joinable()) thread_.join();
  }
  /// Header events are -1, frames their index.
  std::vector<int64_t> events() {
    std::lock_guard<std::mutex> lock(mutex_);
    return events_;
  }
  std::vector<bool> keyframes() {
    std::lock_guard<std::mutex> lock(mutex_);
    return keyframes_;
  }
  size_t count() { return events().size(); }
  Subscriber& subscriber() { return *subscriber_; }
  const Status& result() const { return result_; }

 private:
  std::mutex mutex_;
  std::vector<int64_t> events_;
  std::vector<bool> keyframes_;
  std::unique_ptr<Subscriber> subscriber_;
  std::thread thread_;
  Status result_;
};

TEST(Client, PublishesToSubscribers) {
  auto server = StartServer();
  ASSERT_TRUE(server);
  Recorder a(Options(*server, "c", proto::ROLE_SUBSCRIBE));
  Recorder b(Options(*server, "c", proto::ROLE_SUBSCRIBE));
  ASSERT_TRUE(
      WaitUntil([&] { return MetricValue(server->MetricsText(), "facecast_subscribers") == 2; }));
  auto publisher = Publisher::Connect(Options(*server, "c", proto::ROLE_PUBLISH));
  ASSERT_TRUE(publisher.ok()) << publisher.status().message();
  ASSERT_TRUE((*publisher)->SendHeader(HeaderMessage().stream_header()).ok());
  for (uint32_t i = 0; i < 30; ++i)
    ASSERT_TRUE((*publisher)->SendFramePacket(Packet(i, i % 10 == 0)).ok());
  for (Recorder* r : {&a, &b}) {
    ASSERT_TRUE(WaitUntil([&] { return r->count() == 31; })) << r->count();
    std::vector<int64_t> expected = {-1};
    for (int64_t i = 0; i < 30; ++i) expected.push_back(i);
    EXPECT_EQ(r->events(), expected);
    EXPECT_EQ(r->subscriber().stats().gaps.load(), 0u);
  }
  EXPECT_EQ((*publisher)->stats().frames_sent, 30u);
  a.Stop();
  EXPECT_TRUE(a.result().ok()) << a.result().message();
}

TEST(Client, RefusalsFailFastWithTheServersReason) {
  auto server = StartServer();
  ASSERT_TRUE(server);
  ClientOptions o = Options(*server, "r", proto::ROLE_PUBLISH);
  o.token = Token("r", proto::ROLE_PUBLISH, -5);
  auto publisher = Publisher::Connect(o);
  ASSERT_FALSE(publisher.ok());
  EXPECT_NE(publisher.status().message().find("CODE_TOKEN_EXPIRED"), std::string::npos)
      << publisher.status().message();

  ClientOptions s = Options(*server, "r", proto::ROLE_SUBSCRIBE);
  s.token = "forged.token";
  Subscriber subscriber(s, {});
  const Status status = subscriber.Run(std::chrono::steady_clock::now() + std::chrono::seconds(30));
  ASSERT_FALSE(status.ok());
  EXPECT_NE(status.message().find("CODE_UNAUTHORIZED"), std::string::npos) << status.message();
  EXPECT_EQ(subscriber.server_error().code, proto::Error::CODE_UNAUTHORIZED);

  ClientOptions nowhere = s;
  nowhere.server = "127.0.0.1:1";
  auto none = Publisher::Connect(nowhere);
  ASSERT_FALSE(none.ok());
  EXPECT_NE(none.status().message().find("cannot connect"), std::string::npos);
}

TEST(Client, GapTriggersKeyframeRequestAndSkipsToTheKeyframe) {
  auto server = StartServer();
  ASSERT_TRUE(server);
  RawClient publisher;
  ASSERT_TRUE(publisher.Connect(server->port()));
  proto::Envelope reply;
  ASSERT_EQ(
      Handshake(&publisher, Token("gap", proto::ROLE_PUBLISH), "gap", proto::ROLE_PUBLISH, &reply),
      ReadResult::kOk);
  Recorder r(Options(*server, "gap", proto::ROLE_SUBSCRIBE));
  ASSERT_TRUE(
      WaitUntil([&] { return MetricValue(server->MetricsText(), "facecast_subscribers") == 1; }));
  ASSERT_TRUE(publisher.Send(HeaderMessage()));
  for (uint32_t i : {0u, 1u, 2u, 5u}) ASSERT_TRUE(publisher.Send(FrameMessageFor(i, i == 0)));
  proto::Envelope e;
  ASSERT_EQ(publisher.Read(&e), ReadResult::kOk);
  ASSERT_TRUE(e.has_keyframe_request());
  EXPECT_EQ(e.keyframe_request().room(), "gap");
  ASSERT_TRUE(publisher.Send(FrameMessageFor(6, false)));  // still skipped
  ASSERT_TRUE(publisher.Send(FrameMessageFor(7, true)));
  ASSERT_TRUE(publisher.Send(FrameMessageFor(8, false)));
  ASSERT_TRUE(WaitUntil([&] { return r.count() == 6; })) << r.count();
  EXPECT_EQ(r.events(), (std::vector<int64_t>{-1, 0, 1, 2, 7, 8}));
  EXPECT_EQ(r.subscriber().stats().gaps.load(), 1u);
  EXPECT_EQ(r.subscriber().stats().skipped.load(), 2u);
  EXPECT_EQ(r.subscriber().stats().keyframe_requests.load(), 1u);
}

TEST(Client, PublisherSeesForwardedKeyframeRequests) {
  auto server = StartServer();
  ASSERT_TRUE(server);
  auto publisher = Publisher::Connect(Options(*server, "k", proto::ROLE_PUBLISH));
  ASSERT_TRUE(publisher.ok()) << publisher.status().message();
  ASSERT_TRUE((*publisher)->SendHeader(HeaderMessage().stream_header()).ok());
  RawClient subscriber;
  ASSERT_TRUE(subscriber.Connect(server->port()));
  proto::Envelope reply;
  ASSERT_EQ(
      Handshake(&subscriber, Token("k", proto::ROLE_SUBSCRIBE), "k", proto::ROLE_SUBSCRIBE, &reply),
      ReadResult::kOk);
  EXPECT_FALSE((*publisher)->TakeKeyframeRequest());
  proto::Envelope request;
  request.mutable_keyframe_request()->set_room("k");
  ASSERT_TRUE(subscriber.Send(request));
  EXPECT_TRUE(WaitUntil([&] {
    EXPECT_TRUE((*publisher)->Poll().ok());
    return (*publisher)->TakeKeyframeRequest();
  }));
  EXPECT_EQ((*publisher)->stats().keyframe_requests, 1u);
}

TEST(Client, BothSidesReconnectAfterAServerRestartAndResumeAtAKeyframe) {
  ServerOptions o = TestOptions();
  o.shutdown_grace_ms = 100;
  auto server = StartServer(o);
  ASSERT_TRUE(server);
  const uint16_t port = server->port();
  Recorder r(Options(*server, "re", proto::ROLE_SUBSCRIBE));
  auto publisher = Publisher::Connect(Options(*server, "re", proto::ROLE_PUBLISH));
  ASSERT_TRUE(publisher.ok());
  ASSERT_TRUE((*publisher)->SendHeader(HeaderMessage().stream_header()).ok());
  ASSERT_TRUE(
      WaitUntil([&] { return MetricValue(server->MetricsText(), "facecast_subscribers") == 1; }));
  for (uint32_t i = 0; i < 5; ++i)
    ASSERT_TRUE((*publisher)->SendFramePacket(Packet(i, i == 0)).ok());
  ASSERT_TRUE(WaitUntil([&] { return r.count() == 6; }));

  server->Stop();
  server.reset();
  o.listen = "127.0.0.1:" + std::to_string(port);
  server = StartServer(o);
  ASSERT_TRUE(server) << "could not rebind port " << port;

  // The publisher notices on its next sends, reconnects, re-sends the header and asks its
  // caller for a keyframe.
  uint32_t index = 5;
  ASSERT_TRUE(WaitUntil(
      [&] {
        const bool keyframe = (*publisher)->TakeKeyframeRequest();
        (void)(*publisher)->SendFramePacket(Packet(index++, keyframe));
        return r.subscriber().stats().reconnects.load() >= 1 &&
               MetricValue(server->MetricsText(), "facecast_subscribers") == 1 &&
               (*publisher)->stats().reconnects >= 1;
      },
      20000));
  const uint32_t keyframe_index = index;
  ASSERT_TRUE((*publisher)->SendFramePacket(Packet(index++, true)).ok());
  ASSERT_TRUE((*publisher)->SendFramePacket(Packet(index++, false)).ok());
  ASSERT_TRUE(WaitUntil([&] {
    const auto ev = r.events();
    return !ev.empty() && ev.back() == static_cast<int64_t>(index - 1);
  }));
  // After the first five frames: a new header, then frames from a keyframe on, no gaps.
  const std::vector<int64_t> ev = r.events();
  const std::vector<bool> kf = r.keyframes();
  ASSERT_GE(ev.size(), 9u);
  EXPECT_EQ(ev[6], -1) << "no header after the reconnect";
  EXPECT_TRUE(kf[5]) << "first frame after the reconnect is not a keyframe";
  EXPECT_LE(ev[7], static_cast<int64_t>(keyframe_index));
  EXPECT_GE(r.subscriber().stats().reconnects.load(), 1u);
}

}  // namespace
}  // namespace facecast::client
