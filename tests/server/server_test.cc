// Integration tests of the fan-out server over real loopback sockets (in-process server on
// ephemeral ports). No test asserts a speed; timeouts only bound the waiting.
#include "facecast/server/server.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>
#include <random>

#include "test_support.h"

namespace facecast::server {
namespace {

using namespace facecast::server::testing;  // NOLINT

class ServerTest : public ::testing::Test {
 protected:
  void StartServer(const ServerOptions& options) {
    auto server = Server::Create(options);
    ASSERT_TRUE(server.ok()) << server.status().message();
    server_ = std::move(*server);
    Status s = server_->Start();
    ASSERT_TRUE(s.ok()) << s.message();
    ASSERT_NE(server_->port(), 0);
  }
  void TearDown() override {
    if (server_) server_->Stop();
  }

  void Join(RawClient* c, const std::string& room, proto::Role role, int receive_buffer = 0) {
    ASSERT_TRUE(c->Connect(server_->port(), receive_buffer));
    proto::Envelope reply;
    ASSERT_EQ(Handshake(c, Token(room, role), room, role, &reply), ReadResult::kOk);
    ASSERT_TRUE(reply.has_joined()) << reply.DebugString();
    EXPECT_EQ(reply.joined().room(), room);
    EXPECT_EQ(reply.joined().role(), role);
    EXPECT_FALSE(reply.joined().session_id().empty());
  }

  /// Expects an Error with `code` and then the close of the connection.
  void ExpectError(RawClient* c, proto::Error::Code code, const std::string& fragment = "") {
    proto::Envelope e;
    ASSERT_EQ(c->Read(&e), ReadResult::kOk);
    ASSERT_TRUE(e.has_error()) << e.DebugString();
    EXPECT_EQ(e.error().code(), code) << e.error().message();
    EXPECT_FALSE(e.error().message().empty());
    if (!fragment.empty()) {
      EXPECT_NE(e.error().message().find(fragment), std::string::npos) << e.error().message();
    }
    EXPECT_TRUE(c->WaitClosed());
  }

  double Metric(const std::string& series) { return MetricValue(server_->MetricsText(), series); }

  std::unique_ptr<Server> server_;
};

TEST_F(ServerTest, FanOutIsByteIdenticalForEverySubscriber) {
  ASSERT_NO_FATAL_FAILURE(StartServer(TestOptions()));
  RawClient publisher;
  ASSERT_NO_FATAL_FAILURE(Join(&publisher, "room1", proto::ROLE_PUBLISH));
  std::vector<RawClient> subscribers(3);
  for (RawClient& s : subscribers)
    ASSERT_NO_FATAL_FAILURE(Join(&s, "room1", proto::ROLE_SUBSCRIBE));

  std::vector<std::vector<uint8_t>> sent;
  sent.push_back(FrameMessage(HeaderMessage()));
  for (uint32_t i = 0; i < 40; ++i)
    sent.push_back(FrameMessage(FrameMessageFor(i, i % 10 == 0, 1000 + i)));
  for (const auto& bytes : sent) ASSERT_TRUE(publisher.SendBytes(bytes));

  for (RawClient& s : subscribers) {
    for (size_t i = 0; i < sent.size(); ++i) {
      proto::Envelope e;
      std::vector<uint8_t> raw;
      ASSERT_EQ(s.Read(&e, 10000, &raw), ReadResult::kOk) << "message " << i;
      EXPECT_EQ(raw, sent[i]) << "message " << i << " differs";
    }
  }
  EXPECT_TRUE(WaitUntil([&] { return Metric("facecast_sent_frames_total") == 120; }));
  EXPECT_EQ(Metric("facecast_received_frames_total"), 40);
  EXPECT_EQ(Metric("facecast_dropped_frames_total"), 0);
  EXPECT_EQ(Metric("facecast_subscribers"), 3);
  EXPECT_EQ(Metric("facecast_rooms"), 1);
}

TEST_F(ServerTest, LateJoinerStartsAtTheCachedKeyframe) {
  ASSERT_NO_FATAL_FAILURE(StartServer(TestOptions()));
  RawClient publisher;
  ASSERT_NO_FATAL_FAILURE(Join(&publisher, "late", proto::ROLE_PUBLISH));
  ASSERT_TRUE(publisher.Send(HeaderMessage()));
  for (uint32_t i = 0; i < 14; ++i) ASSERT_TRUE(publisher.Send(FrameMessageFor(i, i % 10 == 0)));
  ASSERT_TRUE(WaitUntil([&] { return Metric("facecast_received_frames_total") == 14; }));

  RawClient late;
  ASSERT_NO_FATAL_FAILURE(Join(&late, "late", proto::ROLE_SUBSCRIBE));
  proto::Envelope e;
  ASSERT_EQ(late.Read(&e), ReadResult::kOk);
  ASSERT_TRUE(e.has_stream_header());
  for (uint32_t i = 10; i < 14; ++i) {
    ASSERT_EQ(late.Read(&e), ReadResult::kOk);
    ASSERT_TRUE(e.has_frame());
    EXPECT_EQ(e.frame().header().frame_index(), i);
    EXPECT_EQ(e.frame().header().keyframe(), i == 10);
  }
  ASSERT_TRUE(publisher.Send(FrameMessageFor(14, false)));
  ASSERT_EQ(late.Read(&e), ReadResult::kOk);
  EXPECT_EQ(e.frame().header().frame_index(), 14u);
}

TEST_F(ServerTest, JoinerBeforeAnyKeyframeWaitsForOne) {
  ASSERT_NO_FATAL_FAILURE(StartServer(TestOptions()));
  RawClient publisher, subscriber;
  ASSERT_NO_FATAL_FAILURE(Join(&publisher, "wait", proto::ROLE_PUBLISH));
  ASSERT_NO_FATAL_FAILURE(Join(&subscriber, "wait", proto::ROLE_SUBSCRIBE));
  ASSERT_TRUE(publisher.Send(HeaderMessage()));
  for (uint32_t i = 5; i < 8; ++i) ASSERT_TRUE(publisher.Send(FrameMessageFor(i, i == 7)));
  proto::Envelope e;
  ASSERT_EQ(subscriber.Read(&e), ReadResult::kOk);
  EXPECT_TRUE(e.has_stream_header());
  ASSERT_EQ(subscriber.Read(&e), ReadResult::kOk);
  ASSERT_TRUE(e.has_frame());
  EXPECT_EQ(e.frame().header().frame_index(), 7u);
  EXPECT_TRUE(e.frame().header().keyframe());
}

TEST_F(ServerTest, StalledSubscriberIsCutWhileFastOneGetsEveryFrame) {
  ServerOptions o = TestOptions();
  // A deep queue lets the fast reader survive being descheduled on a loaded machine; the
  // stalled one is cut by its lag, not by the depth.
  o.subscriber_queue_frames = 1024;
  o.subscriber_queue_bytes = 64u << 20;
  o.max_lag_ms = 500;
  o.socket_send_buffer_bytes = 8192;
  ASSERT_NO_FATAL_FAILURE(StartServer(o));
  RawClient publisher, fast, stalled;
  ASSERT_NO_FATAL_FAILURE(Join(&publisher, "slow", proto::ROLE_PUBLISH));
  ASSERT_NO_FATAL_FAILURE(Join(&fast, "slow", proto::ROLE_SUBSCRIBE));
  ASSERT_NO_FATAL_FAILURE(Join(&stalled, "slow", proto::ROLE_SUBSCRIBE, /*receive_buffer=*/4096));

  constexpr uint32_t kFrames = 300;
  std::vector<std::vector<uint8_t>> frames;
  for (uint32_t i = 0; i < kFrames; ++i)
    frames.push_back(FrameMessage(FrameMessageFor(i, i % 10 == 0, 16 * 1024)));

  std::vector<std::vector<uint8_t>> received;
  std::thread reader([&] {
    proto::Envelope e;
    std::vector<uint8_t> raw;
    while (received.size() < kFrames && fast.Read(&e, 10000, &raw) == ReadResult::kOk)
      if (e.has_frame()) received.push_back(raw);
  });
  bool all_sent = publisher.Send(HeaderMessage());
  for (uint32_t i = 0; i < kFrames && all_sent; ++i) {
    all_sent = publisher.SendBytes(frames[i], 10000);
    std::this_thread::sleep_for(std::chrono::milliseconds(4));
  }
  reader.join();
  EXPECT_TRUE(all_sent) << "the publisher was blocked";
  ASSERT_EQ(received.size(), kFrames);
  for (uint32_t i = 0; i < kFrames; ++i) EXPECT_EQ(received[i], frames[i]) << "frame " << i;

  // The stalled one is disconnected as too slow; everyone else is unaffected.
  EXPECT_TRUE(
      WaitUntil([&] { return Metric("facecast_errors_sent_total{code=\"too_slow\"}") == 1; }));
  EXPECT_TRUE(stalled.WaitClosed());
  EXPECT_EQ(Metric("facecast_subscribers"), 1);
  ASSERT_TRUE(publisher.Send(FrameMessageFor(kFrames, true)));
  proto::Envelope e;
  ASSERT_EQ(fast.Read(&e), ReadResult::kOk);
  EXPECT_EQ(e.frame().header().frame_index(), kFrames);
}

TEST_F(ServerTest, SlowReaderSkipsToTheNextKeyframe) {
  ServerOptions o = TestOptions();
  o.subscriber_queue_frames = 4;
  o.socket_send_buffer_bytes = 8192;
  o.max_lag_ms = 60000;
  ASSERT_NO_FATAL_FAILURE(StartServer(o));
  RawClient publisher, slow;
  ASSERT_NO_FATAL_FAILURE(Join(&publisher, "skip", proto::ROLE_PUBLISH));
  ASSERT_NO_FATAL_FAILURE(Join(&slow, "skip", proto::ROLE_SUBSCRIBE, 4096));
  ASSERT_TRUE(publisher.Send(HeaderMessage()));
  constexpr uint32_t kFrames = 100;
  for (uint32_t i = 0; i < kFrames; ++i)
    ASSERT_TRUE(publisher.Send(FrameMessageFor(i, i % 20 == 0, 16 * 1024)));
  ASSERT_TRUE(WaitUntil([&] { return Metric("facecast_dropped_frames_total") > 0; }));
  // Now read everything: after a gap the stream resumes only at a keyframe.
  proto::Envelope e;
  ASSERT_EQ(slow.Read(&e), ReadResult::kOk);
  ASSERT_TRUE(e.has_stream_header());
  int64_t previous = -1;
  int gaps = 0;
  int finals = 0;
  while (previous != kFrames) {
    const ReadResult r = slow.Read(&e, 1000);
    if (r == ReadResult::kTimeout) {
      // Drained: a final keyframe must get through.
      ASSERT_LT(++finals, 5);
      ASSERT_TRUE(publisher.Send(FrameMessageFor(kFrames, true)));
      continue;
    }
    ASSERT_EQ(r, ReadResult::kOk) << "after frame " << previous;
    ASSERT_TRUE(e.has_frame());
    const int64_t index = e.frame().header().frame_index();
    if (index != previous + 1) {
      ++gaps;
      EXPECT_TRUE(e.frame().header().keyframe()) << "resumed at non-key frame " << index;
    }
    previous = index;
  }
  EXPECT_GT(gaps, 0);
}

TEST_F(ServerTest, KeyframeRequestsAreForwardedAndThrottled) {
  ServerOptions o = TestOptions();
  o.keyframe_request_interval_ms = 60000;
  ASSERT_NO_FATAL_FAILURE(StartServer(o));
  RawClient publisher, subscriber;
  ASSERT_NO_FATAL_FAILURE(Join(&publisher, "kf", proto::ROLE_PUBLISH));
  ASSERT_NO_FATAL_FAILURE(Join(&subscriber, "kf", proto::ROLE_SUBSCRIBE));
  proto::Envelope request;
  request.mutable_keyframe_request()->set_room("kf");
  request.mutable_keyframe_request()->set_reason("gap");
  for (int i = 0; i < 5; ++i) ASSERT_TRUE(subscriber.Send(request));

  proto::Envelope e;
  ASSERT_EQ(publisher.Read(&e), ReadResult::kOk);
  ASSERT_TRUE(e.has_keyframe_request());
  EXPECT_EQ(e.keyframe_request().room(), "kf");
  EXPECT_EQ(e.keyframe_request().reason(), "gap");
  EXPECT_TRUE(WaitUntil(
      [&] { return Metric("facecast_keyframe_requests_total{outcome=\"throttled\"}") == 4; }));
  EXPECT_EQ(Metric("facecast_keyframe_requests_total{outcome=\"forwarded\"}"), 1);
  EXPECT_EQ(publisher.Read(&e, 200), ReadResult::kTimeout);
}

TEST_F(ServerTest, KeyframeRequestsPassAgainAfterTheInterval) {
  ServerOptions o = TestOptions();
  o.keyframe_request_interval_ms = 100;
  ASSERT_NO_FATAL_FAILURE(StartServer(o));
  RawClient publisher, subscriber;
  ASSERT_NO_FATAL_FAILURE(Join(&publisher, "kf2", proto::ROLE_PUBLISH));
  ASSERT_NO_FATAL_FAILURE(Join(&subscriber, "kf2", proto::ROLE_SUBSCRIBE));
  proto::Envelope request;
  request.mutable_keyframe_request()->set_room("kf2");
  proto::Envelope e;
  for (int round = 0; round < 2; ++round) {
    ASSERT_TRUE(subscriber.Send(request));
    ASSERT_EQ(publisher.Read(&e), ReadResult::kOk) << "round " << round;
    EXPECT_TRUE(e.has_keyframe_request());
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
  }
  EXPECT_EQ(Metric("facecast_keyframe_requests_total{outcome=\"forwarded\"}"), 2);
}

TEST_F(ServerTest, BadTokensAreRefused) {
  ASSERT_NO_FATAL_FAILURE(StartServer(TestOptions()));
  struct Case {
    const char* name;
    std::string token;
    proto::Error::Code code;
    const char* fragment;
  };
  const std::vector<Case> cases = {
      {"missing", "", proto::Error::CODE_UNAUTHORIZED, "no token"},
      {"garbage", "not-a-token", proto::Error::CODE_UNAUTHORIZED, "payload.signature"},
      {"forged", Token("auth", proto::ROLE_SUBSCRIBE, 3600, "another-secret-0123456789"),
       proto::Error::CODE_UNAUTHORIZED, "signature"},
      {"expired", Token("auth", proto::ROLE_SUBSCRIBE, -10), proto::Error::CODE_TOKEN_EXPIRED,
       "expired"},
      {"other room", Token("elsewhere", proto::ROLE_SUBSCRIBE), proto::Error::CODE_UNAUTHORIZED,
       "room"},
      {"other role", Token("auth", proto::ROLE_PUBLISH), proto::Error::CODE_UNAUTHORIZED,
       "grants publish"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    RawClient client;
    ASSERT_TRUE(client.Connect(server_->port()));
    proto::Envelope reply;
    ASSERT_TRUE(client.Send(HelloMessage(c.token)));
    ASSERT_TRUE(client.Send(JoinMessage("auth", proto::ROLE_SUBSCRIBE)));
    ExpectError(&client, c.code, c.fragment);
  }
  // A forged token: payload of a publish token with the signature of a subscribe token.
  const std::string pub = Token("auth", proto::ROLE_PUBLISH);
  const std::string sub = Token("auth", proto::ROLE_SUBSCRIBE);
  RawClient client;
  ASSERT_TRUE(client.Connect(server_->port()));
  ASSERT_TRUE(client.Send(HelloMessage(pub.substr(0, pub.find('.')) + sub.substr(sub.find('.')))));
  ASSERT_TRUE(client.Send(JoinMessage("auth", proto::ROLE_PUBLISH)));
  ExpectError(&client, proto::Error::CODE_UNAUTHORIZED, "signature");
  EXPECT_EQ(Metric("facecast_auth_failures_total"), 7);
  EXPECT_EQ(Metric("facecast_rooms"), 0);
}

TEST_F(ServerTest, OversizedLengthPrefixIsRefusedBeforeAllocating) {
  ASSERT_NO_FATAL_FAILURE(StartServer(TestOptions()));
  RawClient client;
  ASSERT_TRUE(client.Connect(server_->port()));
  const uint8_t huge[4] = {0xff, 0xff, 0xff, 0xf0};
  ASSERT_TRUE(client.SendBytes(huge, sizeof(huge)));
  ExpectError(&client, proto::Error::CODE_LIMIT, "limit");

  // The same after Join, against max_message_bytes.
  RawClient publisher;
  ASSERT_NO_FATAL_FAILURE(Join(&publisher, "big", proto::ROLE_PUBLISH));
  const uint8_t big[4] = {0x10, 0x00, 0x00, 0x01};  // 256 MiB + 1
  ASSERT_TRUE(publisher.SendBytes(big, sizeof(big)));
  ExpectError(&publisher, proto::Error::CODE_LIMIT, "16777216");

  RawClient after;  // the server still serves
  ASSERT_NO_FATAL_FAILURE(Join(&after, "big", proto::ROLE_PUBLISH));
}

TEST_F(ServerTest, GarbageBytesEndOnlyThatConnection) {
  ServerOptions o = TestOptions();
  o.handshake_timeout_ms = 1000;
  ASSERT_NO_FATAL_FAILURE(StartServer(o));
  RawClient subscriber, publisher;
  ASSERT_NO_FATAL_FAILURE(Join(&subscriber, "g", proto::ROLE_SUBSCRIBE));
  ASSERT_NO_FATAL_FAILURE(Join(&publisher, "g", proto::ROLE_PUBLISH));
  std::mt19937 rng(42);
  for (int round = 0; round < 20; ++round) {
    SCOPED_TRACE(round);
    RawClient bad;
    ASSERT_TRUE(bad.Connect(server_->port()));
    std::vector<uint8_t> garbage(1 + rng() % 300);
    for (uint8_t& b : garbage) b = static_cast<uint8_t>(rng());
    if (round % 2 == 0) {  // a plausible length with a garbage body
      const uint32_t n = static_cast<uint32_t>(garbage.size() - 1);
      garbage.insert(garbage.begin(),
                     {0, 0, static_cast<uint8_t>(n >> 8), static_cast<uint8_t>(n)});
      garbage.resize(4 + n);
    }
    ASSERT_TRUE(bad.SendBytes(garbage));
    proto::Envelope e;
    const ReadResult r = bad.Read(&e, 10000);
    // A short garbage prefix waits for more bytes until the handshake timeout.
    ASSERT_EQ(r, ReadResult::kOk);
    ASSERT_TRUE(e.has_error());
    EXPECT_NE(e.error().code(), proto::Error::CODE_UNSPECIFIED);
    EXPECT_TRUE(bad.WaitClosed());
  }
  // A valid Envelope of the wrong kind, and a body that is not protobuf.
  {
    RawClient bad;
    ASSERT_TRUE(bad.Connect(server_->port()));
    ASSERT_TRUE(bad.Send(JoinMessage("g", proto::ROLE_SUBSCRIBE)));
    ExpectError(&bad, proto::Error::CODE_BAD_MESSAGE, "Hello");
  }
  {
    RawClient bad;
    ASSERT_TRUE(bad.Connect(server_->port()));
    const uint8_t body[] = {0, 0, 0, 3, 0xff, 0xff, 0xff};
    ASSERT_TRUE(bad.SendBytes(body, sizeof(body)));
    ExpectError(&bad, proto::Error::CODE_BAD_MESSAGE, "Envelope");
  }
  // The room is unaffected.
  ASSERT_TRUE(publisher.Send(HeaderMessage()));
  ASSERT_TRUE(publisher.Send(FrameMessageFor(0, true)));
  proto::Envelope e;
  ASSERT_EQ(subscriber.Read(&e), ReadResult::kOk);
  EXPECT_TRUE(e.has_stream_header());
  ASSERT_EQ(subscriber.Read(&e), ReadResult::kOk);
  EXPECT_TRUE(e.has_frame());
}

TEST_F(ServerTest, ProtocolErrorsGetClearMessages) {
  ServerOptions o = TestOptions();
  o.max_subscribers_per_room = 1;
  o.handshake_timeout_ms = 200;
  ASSERT_NO_FATAL_FAILURE(StartServer(o));
  RawClient publisher;
  ASSERT_NO_FATAL_FAILURE(Join(&publisher, "p", proto::ROLE_PUBLISH));
  {
    RawClient second;
    ASSERT_TRUE(second.Connect(server_->port()));
    proto::Envelope reply;
    ASSERT_TRUE(second.Send(HelloMessage(Token("p", proto::ROLE_PUBLISH))));
    ASSERT_TRUE(second.Send(JoinMessage("p", proto::ROLE_PUBLISH)));
    ExpectError(&second, proto::Error::CODE_ROOM_BUSY, "already has a publisher");
  }
  RawClient subscriber;
  ASSERT_NO_FATAL_FAILURE(Join(&subscriber, "p", proto::ROLE_SUBSCRIBE));
  {
    RawClient second;
    ASSERT_TRUE(second.Connect(server_->port()));
    ASSERT_TRUE(second.Send(HelloMessage(Token("p", proto::ROLE_SUBSCRIBE))));
    ASSERT_TRUE(second.Send(JoinMessage("p", proto::ROLE_SUBSCRIBE)));
    ExpectError(&second, proto::Error::CODE_ROOM_FULL, "maximum");
  }
  {
    RawClient silent;
    ASSERT_TRUE(silent.Connect(server_->port()));
    ExpectError(&silent, proto::Error::CODE_LIMIT, "within 200 ms");
  }
  {
    RawClient old;
    ASSERT_TRUE(old.Connect(server_->port()));
    proto::Envelope hello = HelloMessage("");
    hello.mutable_hello()->set_protocol_version(7);
    ASSERT_TRUE(old.Send(hello));
    ExpectError(&old, proto::Error::CODE_VERSION, "version 7");
  }
  {
    RawClient bad_room;
    ASSERT_TRUE(bad_room.Connect(server_->port()));
    ASSERT_TRUE(bad_room.Send(HelloMessage("")));
    ASSERT_TRUE(bad_room.Send(JoinMessage("no spaces", proto::ROLE_SUBSCRIBE)));
    ExpectError(&bad_room, proto::Error::CODE_BAD_MESSAGE, "room name");
  }
  // A frame before the header ends the publisher.
  ASSERT_TRUE(publisher.Send(FrameMessageFor(0, true)));
  ExpectError(&publisher, proto::Error::CODE_BAD_MESSAGE, "before StreamHeader");
}

TEST_F(ServerTest, PublisherVanishingMidFrameLeavesTheRoomUsable) {
  ASSERT_NO_FATAL_FAILURE(StartServer(TestOptions()));
  RawClient subscriber;
  ASSERT_NO_FATAL_FAILURE(Join(&subscriber, "v", proto::ROLE_SUBSCRIBE));
  {
    RawClient publisher;
    ASSERT_NO_FATAL_FAILURE(Join(&publisher, "v", proto::ROLE_PUBLISH));
    ASSERT_TRUE(publisher.Send(HeaderMessage()));
    ASSERT_TRUE(publisher.Send(FrameMessageFor(0, true)));
    std::vector<uint8_t> cut = FrameMessage(FrameMessageFor(1, false, 5000));
    cut.resize(cut.size() / 2);
    ASSERT_TRUE(publisher.SendBytes(cut));
  }  // closed mid-frame
  proto::Envelope e;
  ASSERT_EQ(subscriber.Read(&e), ReadResult::kOk);
  EXPECT_TRUE(e.has_stream_header());
  ASSERT_EQ(subscriber.Read(&e), ReadResult::kOk);
  EXPECT_EQ(e.frame().header().frame_index(), 0u);
  ASSERT_TRUE(WaitUntil([&] { return Metric("facecast_publishers") == 0; }));
  // The open stream ends with the reason, not in silence.
  ASSERT_EQ(subscriber.Read(&e), ReadResult::kOk);
  ASSERT_TRUE(e.has_end_of_stream()) << e.DebugString();
  EXPECT_EQ(e.end_of_stream().reason(), "publisher disconnected");

  RawClient again;  // the room takes a new publisher (reconnect) and the subscriber resumes
  ASSERT_NO_FATAL_FAILURE(Join(&again, "v", proto::ROLE_PUBLISH));
  ASSERT_TRUE(again.Send(HeaderMessage()));
  ASSERT_TRUE(again.Send(FrameMessageFor(50, true)));
  ASSERT_EQ(subscriber.Read(&e), ReadResult::kOk);
  EXPECT_TRUE(e.has_stream_header());
  ASSERT_EQ(subscriber.Read(&e), ReadResult::kOk);
  EXPECT_EQ(e.frame().header().frame_index(), 50u);
}

TEST_F(ServerTest, EndOfStreamReachesEverySubscriberAfterItsFrames) {
  ASSERT_NO_FATAL_FAILURE(StartServer(TestOptions()));
  RawClient publisher;
  ASSERT_NO_FATAL_FAILURE(Join(&publisher, "eos", proto::ROLE_PUBLISH));
  std::vector<RawClient> subscribers(2);
  for (RawClient& c : subscribers) ASSERT_NO_FATAL_FAILURE(Join(&c, "eos", proto::ROLE_SUBSCRIBE));
  ASSERT_TRUE(publisher.Send(HeaderMessage()));
  for (uint32_t i = 0; i < 5; ++i) ASSERT_TRUE(publisher.Send(FrameMessageFor(i, i == 0)));
  proto::Envelope end;
  end.mutable_end_of_stream()->set_reason("source finished" + std::string(500, '!'));
  end.mutable_end_of_stream()->set_last_pts(4);
  ASSERT_TRUE(publisher.Send(end));
  for (RawClient& c : subscribers) {
    proto::Envelope e;
    ASSERT_EQ(c.Read(&e), ReadResult::kOk);
    ASSERT_TRUE(e.has_stream_header());
    for (uint32_t i = 0; i < 5; ++i) {
      ASSERT_EQ(c.Read(&e), ReadResult::kOk);
      ASSERT_TRUE(e.has_frame()) << e.DebugString();
      EXPECT_EQ(e.frame().header().frame_index(), i);
    }
    ASSERT_EQ(c.Read(&e), ReadResult::kOk);
    ASSERT_TRUE(e.has_end_of_stream()) << e.DebugString();
    EXPECT_EQ(e.end_of_stream().last_pts(), 4);
    EXPECT_EQ(e.end_of_stream().reason().size(), 128u);  // capped by the server
    EXPECT_EQ(e.end_of_stream().reason().rfind("source finished", 0), 0u);
  }
  // A late joiner gets no frames of the ended stream, and a frame without a new header is
  // refused.
  RawClient late;
  ASSERT_NO_FATAL_FAILURE(Join(&late, "eos", proto::ROLE_SUBSCRIBE));
  proto::Envelope e;
  EXPECT_EQ(late.Read(&e, 300), ReadResult::kTimeout);
  ASSERT_TRUE(publisher.Send(FrameMessageFor(5, true)));
  ExpectError(&publisher, proto::Error::CODE_BAD_MESSAGE, "before StreamHeader");
}

TEST_F(ServerTest, MetricsEndpointServesPrometheusText) {
  ASSERT_NO_FATAL_FAILURE(StartServer(TestOptions()));
  ASSERT_NE(server_->metrics_port(), 0);
  RawClient publisher, subscriber;
  ASSERT_NO_FATAL_FAILURE(Join(&publisher, "m", proto::ROLE_PUBLISH));
  ASSERT_NO_FATAL_FAILURE(Join(&subscriber, "m", proto::ROLE_SUBSCRIBE));
  ASSERT_TRUE(publisher.Send(HeaderMessage()));
  for (uint32_t i = 0; i < 5; ++i) ASSERT_TRUE(publisher.Send(FrameMessageFor(i, i == 0)));
  proto::Envelope e;
  for (int i = 0; i < 6; ++i) ASSERT_EQ(subscriber.Read(&e), ReadResult::kOk);
  ASSERT_TRUE(WaitUntil([&] { return Metric("facecast_fanout_latency_seconds_count") == 5; }));

  const std::string response = HttpGet(server_->metrics_port(), "/metrics");
  ASSERT_EQ(response.rfind("HTTP/1.1 200", 0), 0u) << response;
  EXPECT_NE(response.find("text/plain; version=0.0.4"), std::string::npos);
  const std::string body = HttpBody(response);
  for (const char* series :
       {"facecast_connections", "facecast_rooms", "facecast_received_frames_total",
        "facecast_received_bytes_total", "facecast_sent_frames_total", "facecast_sent_bytes_total",
        "facecast_dropped_frames_total", "facecast_subscriber_queue_frames",
        "facecast_fanout_latency_seconds_count"}) {
    EXPECT_GE(MetricValue(body, series), 0) << series;
  }
  EXPECT_EQ(MetricValue(body, "facecast_connections"), 2);
  EXPECT_EQ(MetricValue(body, "facecast_rooms"), 1);
  EXPECT_EQ(MetricValue(body, "facecast_received_frames_total"), 5);
  EXPECT_EQ(MetricValue(body, "facecast_sent_frames_total"), 5);
  EXPECT_EQ(MetricValue(body, "facecast_fanout_latency_seconds_bucket{le=\"+Inf\"}"), 5);
  EXPECT_EQ(HttpGet(server_->metrics_port(), "/nope").rfind("HTTP/1.1 404", 0), 0u);

  // promtool (Debian package prometheus) validates the exposition format when installed.
  if (std::system("command -v promtool >/dev/null 2>&1") != 0) {
    GTEST_SKIP() << "promtool not installed (apt-get install prometheus); format not linted";
  }
  const std::string path = ::testing::TempDir() + "/facecast_metrics.txt";
  {
    std::ofstream out(path, std::ios::binary);
    out << body;
  }
  const std::string command = "promtool check metrics < " + path + " 2>&1";
  FILE* pipe = popen(command.c_str(), "r");
  ASSERT_NE(pipe, nullptr);
  std::string output;
  char buffer[512];
  while (fgets(buffer, sizeof(buffer), pipe)) output += buffer;
  const int status = pclose(pipe);
  EXPECT_EQ(status, 0) << output;
  EXPECT_EQ(output, "") << output;
}

TEST_F(ServerTest, StopSendsShutdownAndClosesEveryConnection) {
  ASSERT_NO_FATAL_FAILURE(StartServer(TestOptions()));
  RawClient publisher, subscriber;
  ASSERT_NO_FATAL_FAILURE(Join(&publisher, "s", proto::ROLE_PUBLISH));
  ASSERT_NO_FATAL_FAILURE(Join(&subscriber, "s", proto::ROLE_SUBSCRIBE));
  std::thread stopper([&] { server_->Stop(); });
  ExpectError(&subscriber, proto::Error::CODE_SHUTDOWN, "shutting down");
  ExpectError(&publisher, proto::Error::CODE_SHUTDOWN, "shutting down");
  stopper.join();
  RawClient late;
  EXPECT_FALSE(late.Connect(server_->port())) << "listener still open after Stop()";
}

TEST_F(ServerTest, AnonymousModeNeedsNoToken) {
  ServerOptions o = TestOptions();
  o.secret.clear();
  o.allow_anonymous = true;
  ASSERT_NO_FATAL_FAILURE(StartServer(o));
  RawClient c;
  ASSERT_TRUE(c.Connect(server_->port()));
  proto::Envelope reply;
  ASSERT_EQ(Handshake(&c, "", "anon", proto::ROLE_SUBSCRIBE, &reply), ReadResult::kOk);
  EXPECT_TRUE(reply.has_joined());
}

TEST(ServerCreate, RefusesInvalidOptions) {
  ServerOptions o = TestOptions();
  o.secret.clear();
  auto server = Server::Create(o);
  ASSERT_FALSE(server.ok());
  EXPECT_NE(server.status().message().find("FACECAST_SECRET"), std::string::npos);
  o = TestOptions();
  o.listen = "256.1.1.1:0";
  auto unbindable = Server::Create(o);
  ASSERT_TRUE(unbindable.ok());
  EXPECT_FALSE((*unbindable)->Start().ok());
}

}  // namespace
}  // namespace facecast::server
