// The client's transports (ws://, tls://, wss://) against an in-process server on ephemeral
// loopback ports, with a self-signed certificate made at test time by the openssl tool (as
// tests/server/transport_test.cc does); server URLs refused by ClientOptions::Validate().
#include <gtest/gtest.h>

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core/flat_buffer.hpp>
#include <boost/beast/websocket.hpp>

#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <mutex>
#include <thread>

#include "commands.h"
#include "facecast/client/client.h"
#include "facecast/server/server.h"
#include "test_support.h"

namespace facecast::client {
namespace {

using namespace facecast::server::testing;  // NOLINT
using server::Server;
using server::ServerOptions;

const TestCertificate& Certificate() { return SelfSignedCertificate(); }

#define REQUIRE_CERTIFICATE() \
  if (!Certificate().ok) GTEST_SKIP() << "openssl command-line tool missing or failed"

/// A server with a stream and a WebSocket listener, with TLS on both when `tls`.
std::unique_ptr<Server> StartServer(bool tls) {
  ServerOptions o = TestOptions();
  o.ws_listen = "127.0.0.1:0";
  if (tls) {
    o.tls_cert_file = Certificate().cert;
    o.tls_key_file = Certificate().key;
  }
  auto s = Server::Create(o);
  if (!s.ok()) return nullptr;
  if (!(*s)->Start().ok()) return nullptr;
  return std::move(*s);
}

ClientOptions Options(const std::string& server, const std::string& room, proto::Role role) {
  ClientOptions o;
  o.server = server;
  o.room = room;
  o.token = Token(room, role);
  o.connect_timeout_ms = 5000;
  o.reconnect_initial_ms = 50;
  o.reconnect_max_ms = 200;
  return o;
}

std::string Url(const char* scheme, uint16_t port, const std::string& host = "127.0.0.1") {
  return std::string(scheme) + "://" + host + ":" + std::to_string(port);
}

/// Runs a Subscriber on its own thread and keeps every frame it delivers.
class Recorder {
 public:
  explicit Recorder(const ClientOptions& options) {
    SubscriberCallbacks cb;
    cb.on_header = [this](const proto::StreamHeader& h) {
      std::lock_guard<std::mutex> lock(mutex_);
      headers_.push_back(h.SerializeAsString());
    };
    cb.on_frame = [this](proto::FramePacket& f) {
      std::lock_guard<std::mutex> lock(mutex_);
      frames_.push_back(f.SerializeAsString());
    };
    subscriber_ = std::make_unique<Subscriber>(options, cb);
    thread_ = std::thread([this] { result_ = subscriber_->Run(); });
  }
  ~Recorder() { Stop(); }
  void Stop() {
    subscriber_->Stop();
    if (thread_.joinable()) thread_.join();
  }
  std::vector<std::string> frames() {
    std::lock_guard<std::mutex> lock(mutex_);
    return frames_;
  }
  std::vector<std::string> headers() {
    std::lock_guard<std::mutex> lock(mutex_);
    return headers_;
  }
  Subscriber& subscriber() { return *subscriber_; }
  const Status& result() const { return result_; }

 private:
  std::mutex mutex_;
  std::vector<std::string> headers_, frames_;
  std::unique_ptr<Subscriber> subscriber_;
  std::thread thread_;
  Status result_;
};

/// Publishes a header and 12 frames (one GOP, so a late joiner gets them all from the cache)
/// through `publish_url` and checks that a subscriber on `subscribe_url` receives every one
/// byte for byte; then a gap makes the subscriber ask for a keyframe, which must reach the
/// publisher over the same transport.
void RoundTrip(const Server& server, const std::string& room, const std::string& publish_url,
               const std::string& subscribe_url, const std::string& ca_file) {
  ClientOptions pub_options = Options(publish_url, room, proto::ROLE_PUBLISH);
  pub_options.tls_ca_file = ca_file;
  auto publisher = Publisher::Connect(pub_options);
  ASSERT_TRUE(publisher.ok()) << publisher.status().message();
  const proto::StreamHeader header = HeaderMessage().stream_header();
  ASSERT_TRUE((*publisher)->SendHeader(header).ok());
  std::vector<std::string> sent;
  for (uint32_t i = 0; i < 12; ++i) {
    const proto::FramePacket frame = FrameMessageFor(i, i == 0, 3000 + 100 * i).frame();
    ASSERT_TRUE((*publisher)->SendFramePacket(frame).ok());
    sent.push_back(frame.SerializeAsString());
  }

  ClientOptions sub_options = Options(subscribe_url, room, proto::ROLE_SUBSCRIBE);
  sub_options.tls_ca_file = ca_file;
  Recorder recorder(sub_options);
  ASSERT_TRUE(WaitUntil([&] { return recorder.frames().size() >= sent.size(); }))
      << recorder.result().message();
  EXPECT_EQ(recorder.frames(), sent);
  ASSERT_EQ(recorder.headers().size(), 1u);
  EXPECT_EQ(recorder.headers()[0], header.SerializeAsString());

  // Frame 12 is skipped: frame 13 (not a keyframe) is a gap for the subscriber.
  ASSERT_TRUE((*publisher)->SendFramePacket(FrameMessageFor(13, false).frame()).ok());
  ASSERT_TRUE(
      WaitUntil([&] { return recorder.subscriber().stats().keyframe_requests.load() == 1; }));
  EXPECT_TRUE(WaitUntil([&] {
    if (!(*publisher)->Poll().ok()) return false;
    return (*publisher)->stats().keyframe_requests == 1;
  }));
  EXPECT_TRUE((*publisher)->TakeKeyframeRequest());
  ASSERT_TRUE((*publisher)->SendFramePacket(FrameMessageFor(14, true).frame()).ok());
  EXPECT_TRUE(WaitUntil([&] { return recorder.frames().size() == sent.size() + 1; }));
  recorder.Stop();
  EXPECT_TRUE(recorder.result().ok()) << recorder.result().message();
  EXPECT_EQ(recorder.subscriber().stats().reconnects.load(), 0u);
  (*publisher)->Close();
  // Both ends closed cleanly: the server forgets them.
  EXPECT_TRUE(WaitUntil([&] {
    const std::string metrics = server.MetricsText();
    return MetricValue(metrics, "facecast_publishers") == 0 &&
           MetricValue(metrics, "facecast_subscribers") == 0;
  }));
}

// ---- URLs ----

TEST(ServerUrls, EveryFormParses) {
  ClientOptions o;
  o.room = "r";
  for (const char* good :
       {"127.0.0.1:7700", "tcp://127.0.0.1:1", "tls://example.org:443", "ws://h:80",
        "wss://h:65535/live/room?x=1", "WS://h:8080/", "[::1]:7700", "wss://[::1]:9000/a"}) {
    o.server = good;
    EXPECT_TRUE(o.Validate().ok()) << good << ": " << o.Validate().message();
  }
}

TEST(ServerUrls, BadFormsAreRefusedWithTheReason) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"http://h:80", "unknown scheme 'http://'"},
      {"udp://h:80", "unknown scheme"},
      {"h", "no port"},
      {"ws://h", "no port"},
      {"tls://h:", "no port"},
      {"tls://h:0", "1..65535"},
      {"tls://h:65536", "1..65535"},
      {"tcp://h:12a", "1..65535"},
      {"tcp://h:99999999999", "1..65535"},
      {"tcp://h:1/path", "only allowed with ws:// and wss://"},
      {"ws://h:1/a b", "space"},
      {"ws://h:1/a\r\nX: y", "control"},
      {"::1:80", "brackets"},
      {"ws://:80", "no host"},
      {"", "no HOST:PORT"},
      {"wss://", "no HOST:PORT"},
      {"[::1:80", "without ']'"},
      {"user@h:80", "not allowed"},
  };
  for (const auto& [url, reason] : cases) {
    ClientOptions o;
    o.room = "r";
    o.server = url;
    const Status s = o.Validate();
    EXPECT_EQ(s.code(), StatusCode::kInvalidArgument) << url;
    EXPECT_NE(s.message().find(reason), std::string::npos) << url << ": " << s.message();
  }
  ClientOptions both;
  both.room = "r";
  both.server = "tls://h:1";
  both.tls_ca_file = "ca.pem";
  both.tls_insecure = true;
  EXPECT_EQ(both.Validate().code(), StatusCode::kInvalidArgument);
}

// ---- transports ----

TEST(ClientTransports, WebSocketCarriesTheStream) {
  std::unique_ptr<Server> server = StartServer(false);
  ASSERT_TRUE(server);
  ASSERT_NO_FATAL_FAILURE(RoundTrip(*server, "ws", Url("ws", server->ws_port()) + "/facecast",
                                    Url("ws", server->ws_port()), ""));
  // The two transports share rooms: a ws publisher reaches a plain TCP subscriber.
  ASSERT_NO_FATAL_FAILURE(
      RoundTrip(*server, "ws-tcp", Url("ws", server->ws_port()), Url("tcp", server->port()), ""));
  server->Stop();
}

TEST(ClientTransports, TlsCarriesTheStream) {
  REQUIRE_CERTIFICATE();
  std::unique_ptr<Server> server = StartServer(true);
  ASSERT_TRUE(server);
  ASSERT_NO_FATAL_FAILURE(RoundTrip(*server, "tls", Url("tls", server->port()),
                                    Url("tls", server->port()), Certificate().cert));
  server->Stop();
}

TEST(ClientTransports, WssCarriesTheStream) {
  REQUIRE_CERTIFICATE();
  std::unique_ptr<Server> server = StartServer(true);
  ASSERT_TRUE(server);
  ASSERT_NO_FATAL_FAILURE(RoundTrip(*server, "wss", Url("wss", server->ws_port()) + "/",
                                    Url("wss", server->ws_port()), Certificate().cert));
  // tls publisher, wss subscriber.
  ASSERT_NO_FATAL_FAILURE(RoundTrip(*server, "tls-wss", Url("tls", server->port()),
                                    Url("wss", server->ws_port()), Certificate().cert));
  server->Stop();
}

TEST(ClientTransports, SelfSignedCertificateIsRefusedWithoutTheCa) {
  REQUIRE_CERTIFICATE();
  std::unique_ptr<Server> server = StartServer(true);
  ASSERT_TRUE(server);
  for (const std::string& url : {Url("tls", server->port()), Url("wss", server->ws_port())}) {
    auto publisher = Publisher::Connect(Options(url, "r", proto::ROLE_PUBLISH));
    ASSERT_FALSE(publisher.ok()) << url;
    const std::string& m = publisher.status().message();
    EXPECT_NE(m.find("TLS handshake with 127.0.0.1:"), std::string::npos) << m;
    EXPECT_NE(m.find("certificate rejected: self"), std::string::npos) << m;
    EXPECT_NE(m.find("--ca"), std::string::npos) << m;
    // A subscriber's first connection is not retried: Run() returns the same refusal.
    Subscriber subscriber(Options(url, "r", proto::ROLE_SUBSCRIBE), {});
    const Status s = subscriber.Run(std::chrono::steady_clock::now() + std::chrono::seconds(10));
    EXPECT_NE(s.message().find("certificate rejected"), std::string::npos) << s.message();
  }
  // --insecure accepts it (encrypted, not authenticated).
  ClientOptions insecure = Options(Url("wss", server->ws_port()), "r", proto::ROLE_PUBLISH);
  insecure.tls_insecure = true;
  auto publisher = Publisher::Connect(insecure);
  EXPECT_TRUE(publisher.ok()) << publisher.status().message();
  server->Stop();
}

TEST(ClientTransports, CertificateForAnotherHostIsRefused) {
  REQUIRE_CERTIFICATE();
  std::unique_ptr<Server> server = StartServer(true);
  ASSERT_TRUE(server);
  // The certificate names 127.0.0.1 only; "localhost" reaches the same server.
  {
    boost::asio::io_context ioc;
    boost::system::error_code ec;
    bool loopback = false;
    for (const auto& entry : boost::asio::ip::tcp::resolver(ioc).resolve("localhost", "1", ec))
      loopback = loopback || entry.endpoint().address().to_string() == "127.0.0.1";
    if (!loopback) GTEST_SKIP() << "localhost does not resolve to 127.0.0.1 here";
  }
  for (const std::string& url :
       {Url("tls", server->port(), "localhost"), Url("wss", server->ws_port(), "localhost")}) {
    ClientOptions o = Options(url, "r", proto::ROLE_PUBLISH);
    o.tls_ca_file = Certificate().cert;
    auto publisher = Publisher::Connect(o);
    ASSERT_FALSE(publisher.ok()) << url;
    EXPECT_NE(publisher.status().message().find("not valid for host 'localhost'"),
              std::string::npos)
        << publisher.status().message();
  }
  server->Stop();
}

TEST(ClientTransports, UnreadableCaFileIsAClearError) {
  ClientOptions o = Options("tls://127.0.0.1:1", "r", proto::ROLE_PUBLISH);
  o.tls_ca_file = "/nonexistent/ca.pem";
  auto publisher = Publisher::Connect(o);
  ASSERT_FALSE(publisher.ok());
  EXPECT_EQ(publisher.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(publisher.status().message().find("cannot read CA file '/nonexistent/ca.pem'"),
            std::string::npos)
      << publisher.status().message();
  // A file that is not PEM.
  const std::string junk = (std::filesystem::path(::testing::TempDir()) / "junk_ca.pem").string();
  {
    std::FILE* f = std::fopen(junk.c_str(), "w");
    ASSERT_TRUE(f);
    std::fputs("junk\n", f);
    std::fclose(f);
  }
  o.tls_ca_file = junk;
  publisher = Publisher::Connect(o);
  ASSERT_FALSE(publisher.ok());
  EXPECT_NE(publisher.status().message().find("no usable PEM certificate"), std::string::npos)
      << publisher.status().message();
}

TEST(ClientTransports, WebSocketOnTheStreamPortFailsCleanly) {
  std::unique_ptr<Server> server = StartServer(false);
  ASSERT_TRUE(server);
  auto publisher = Publisher::Connect(Options(Url("ws", server->port()), "r", proto::ROLE_PUBLISH));
  ASSERT_FALSE(publisher.ok());
  EXPECT_NE(publisher.status().message().find("WebSocket handshake with 127.0.0.1:"),
            std::string::npos)
      << publisher.status().message();
  server->Stop();
}

// Close() ends a WebSocket with a close frame: a bare Beast server sees error::closed (the
// close handshake), not a reset or an end of file.
TEST(ClientTransports, WebSocketCloseSendsACloseFrame) {
  namespace asio = boost::asio;
  namespace websocket = boost::beast::websocket;
  using tcp = asio::ip::tcp;
  asio::io_context ioc;
  tcp::acceptor acceptor(ioc, tcp::endpoint(asio::ip::make_address("127.0.0.1"), 0));
  const uint16_t port = acceptor.local_endpoint().port();
  boost::system::error_code end;
  std::thread peer([&] {
    try {
      websocket::stream<tcp::socket> ws(acceptor.accept());
      ws.accept();
      ws.binary(true);
      boost::beast::flat_buffer buffer;
      ws.read(buffer);  // Hello
      buffer.clear();
      ws.read(buffer);  // Join
      buffer.clear();
      proto::Envelope joined;
      joined.mutable_joined()->set_room("r");
      joined.mutable_joined()->set_role(proto::ROLE_PUBLISH);
      const std::string body = joined.SerializeAsString();
      ws.write(asio::buffer(body));
      ws.read(buffer, end);
    } catch (const std::exception&) {
      end = asio::error::fault;
    }
  });
  ClientOptions o = Options(Url("ws", port), "r", proto::ROLE_PUBLISH);
  o.reconnect = false;
  auto publisher = Publisher::Connect(o);
  EXPECT_TRUE(publisher.ok()) << publisher.status().message();
  if (publisher.ok()) (*publisher)->Close();
  peer.join();
  EXPECT_EQ(end, websocket::error::closed) << end.message();
}

// The commands: `facecast subscribe --server wss://... --ca FILE` receives a live publish.
TEST(ClientTransports, SubscribeCommandOverWssWithCa) {
  REQUIRE_CERTIFICATE();
  std::unique_ptr<Server> server = StartServer(true);
  ASSERT_TRUE(server);
  const std::filesystem::path dir =
      std::filesystem::path(::testing::TempDir()) / "facecast_wss_subscribe";
  std::filesystem::remove_all(dir);
  const std::string ca = Certificate().cert;
  int subscribe_rc = -1;
  std::thread subscriber([&] {
    subscribe_rc = Invoke(tools::RunSubscribe,
                          {"subscribe", "--server", Url("wss", server->ws_port()) + "/live", "--ca",
                           ca, "--room", "cli", "--token", Token("cli", proto::ROLE_SUBSCRIBE),
                           "--seconds", "60", "--until-end", "--out", dir.string()});
  });
  ASSERT_TRUE(
      WaitUntil([&] { return MetricValue(server->MetricsText(), "facecast_subscribers") == 1; }));
  EXPECT_EQ(
      Invoke(tools::RunPublish, {"publish", "--server", Url("tls", server->port()), "--ca", ca,
                                 "--room", "cli", "--token", Token("cli", proto::ROLE_PUBLISH),
                                 "--source", "synth", "--seconds", "0.4"}),
      0);
  subscriber.join();
  EXPECT_EQ(subscribe_rc, 0);
  size_t plys = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir))
    if (entry.path().extension() == ".ply" && entry.file_size() > 1000) ++plys;
  EXPECT_EQ(plys, 10u);  // 0.4 s at 25 fps
  // Without --ca the command refuses the certificate and exits non-zero.
  EXPECT_EQ(Invoke(tools::RunSubscribe,
                   {"subscribe", "--server", Url("wss", server->ws_port()), "--room", "cli",
                    "--token", Token("cli", proto::ROLE_SUBSCRIBE), "--seconds", "5"}),
            1);
  server->Stop();
}

}  // namespace
}  // namespace facecast::client
