// WebSocket and TLS transports: the same protocol over ws://, tls and wss://, with a
// self-signed certificate generated at test time by the openssl command-line tool.
#include <gtest/gtest.h>

#include <boost/asio/connect.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/read.hpp>
#include <boost/asio/ssl.hpp>
#include <boost/asio/write.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>
#include <boost/beast/websocket/ssl.hpp>

#include <cstdlib>
#include <filesystem>

#include "facecast/server/server.h"
#include "test_support.h"

namespace facecast::server {
namespace {

using namespace facecast::server::testing;  // NOLINT
namespace asio = boost::asio;
namespace beast = boost::beast;
namespace websocket = beast::websocket;
using tcp = asio::ip::tcp;

std::vector<uint8_t> Body(const proto::Envelope& e) {
  std::vector<uint8_t> framed = FrameMessage(e);
  return std::vector<uint8_t>(framed.begin() + 4, framed.end());
}

/// A synchronous client over a length-prefixed byte stream (TLS) or WebSocket.
template <class Stream>
class StreamClient {
 public:
  template <class... Args>
  explicit StreamClient(Args&&... args) : stream_(std::forward<Args>(args)...) {}
  Stream& stream() { return stream_; }

  void Send(const proto::Envelope& e) {
    if constexpr (kWebSocket) {
      stream_.binary(true);
      stream_.write(asio::buffer(Body(e)));
    } else {
      asio::write(stream_, asio::buffer(FrameMessage(e)));
    }
  }
  /// Returns the message body (no prefix).
  std::vector<uint8_t> Receive(proto::Envelope* e) {
    std::vector<uint8_t> body;
    if constexpr (kWebSocket) {
      beast::flat_buffer buffer;
      stream_.read(buffer);
      body.resize(buffer.size());
      asio::buffer_copy(asio::buffer(body), buffer.data());
    } else {
      uint8_t prefix[4];
      asio::read(stream_, asio::buffer(prefix));
      const uint32_t n = (uint32_t{prefix[0]} << 24) | (uint32_t{prefix[1]} << 16) |
                         (uint32_t{prefix[2]} << 8) | prefix[3];
      body.resize(n);
      asio::read(stream_, asio::buffer(body));
    }
    EXPECT_TRUE(e->ParseFromArray(body.data(), static_cast<int>(body.size())));
    return body;
  }
  void Join(const std::string& room, proto::Role role) {
    Send(HelloMessage(Token(room, role)));
    Send(JoinMessage(room, role));
    proto::Envelope reply;
    Receive(&reply);
    ASSERT_TRUE(reply.has_joined()) << reply.DebugString();
  }

 private:
  static constexpr bool kWebSocket = !std::is_same_v<Stream, asio::ssl::stream<tcp::socket>>;
  Stream stream_;
};

using WsClient = StreamClient<websocket::stream<tcp::socket>>;
using TlsClient = StreamClient<asio::ssl::stream<tcp::socket>>;
using WssClient = StreamClient<websocket::stream<asio::ssl::stream<tcp::socket>>>;

tcp::endpoint Local(uint16_t port) { return {asio::ip::make_address("127.0.0.1"), port}; }

TEST(Transports, WebSocketAndTcpShareOneStream) {
  ServerOptions o = TestOptions();
  o.ws_listen = "127.0.0.1:0";
  auto created = Server::Create(o);
  ASSERT_TRUE(created.ok());
  std::unique_ptr<Server> server = std::move(*created);
  ASSERT_TRUE(server->Start().ok());
  ASSERT_NE(server->ws_port(), 0);

  asio::io_context ioc;
  WsClient publisher(ioc), ws_subscriber(ioc);
  for (WsClient* c : {&publisher, &ws_subscriber}) {
    beast::get_lowest_layer(c->stream()).connect(Local(server->ws_port()));
    c->stream().handshake("127.0.0.1", "/");
  }
  ASSERT_NO_FATAL_FAILURE(publisher.Join("ws", proto::ROLE_PUBLISH));
  ASSERT_NO_FATAL_FAILURE(ws_subscriber.Join("ws", proto::ROLE_SUBSCRIBE));
  RawClient tcp_subscriber;
  ASSERT_TRUE(tcp_subscriber.Connect(server->port()));
  proto::Envelope reply;
  ASSERT_EQ(Handshake(&tcp_subscriber, Token("ws", proto::ROLE_SUBSCRIBE), "ws",
                      proto::ROLE_SUBSCRIBE, &reply),
            ReadResult::kOk);
  ASSERT_TRUE(reply.has_joined());

  std::vector<proto::Envelope> sent = {HeaderMessage()};
  for (uint32_t i = 0; i < 10; ++i) sent.push_back(FrameMessageFor(i, i == 0, 5000));
  for (const proto::Envelope& e : sent) publisher.Send(e);
  for (const proto::Envelope& e : sent) {
    proto::Envelope got;
    EXPECT_EQ(ws_subscriber.Receive(&got), Body(e));
    std::vector<uint8_t> raw;
    ASSERT_EQ(tcp_subscriber.Read(&got, 10000, &raw), ReadResult::kOk);
    EXPECT_EQ(raw, FrameMessage(e));
  }

  // An unauthenticated WebSocket peer gets the Error as a binary message.
  WsClient bad(ioc);
  beast::get_lowest_layer(bad.stream()).connect(Local(server->ws_port()));
  bad.stream().handshake("127.0.0.1", "/");
  bad.Send(HelloMessage("forged.token"));
  bad.Send(JoinMessage("ws", proto::ROLE_SUBSCRIBE));
  proto::Envelope error;
  bad.Receive(&error);
  ASSERT_TRUE(error.has_error());
  EXPECT_EQ(error.error().code(), proto::Error::CODE_UNAUTHORIZED);
  server->Stop();
}

TEST(Transports, TlsAndWssWithASelfSignedCertificate) {
  const TestCertificate& certificate = SelfSignedCertificate();
  if (!certificate.ok) GTEST_SKIP() << "openssl command-line tool missing or failed";
  const std::string& cert = certificate.cert;
  const std::string& key = certificate.key;

  ServerOptions o = TestOptions();
  o.ws_listen = "127.0.0.1:0";
  o.tls_cert_file = cert;
  o.tls_key_file = key;
  auto created = Server::Create(o);
  ASSERT_TRUE(created.ok()) << created.status().message();
  std::unique_ptr<Server> server = std::move(*created);
  ASSERT_TRUE(server->Start().ok());
  EXPECT_TRUE(server->tls());

  asio::io_context ioc;
  asio::ssl::context tls(asio::ssl::context::tls_client);
  tls.load_verify_file(cert);
  tls.set_verify_mode(asio::ssl::verify_peer);

  TlsClient publisher(ioc, tls);
  publisher.stream().lowest_layer().connect(Local(server->port()));
  publisher.stream().handshake(asio::ssl::stream_base::client);
  ASSERT_NO_FATAL_FAILURE(publisher.Join("tls", proto::ROLE_PUBLISH));

  WssClient subscriber(ioc, tls);
  beast::get_lowest_layer(subscriber.stream()).connect(Local(server->ws_port()));
  subscriber.stream().next_layer().handshake(asio::ssl::stream_base::client);
  subscriber.stream().handshake("127.0.0.1", "/");
  ASSERT_NO_FATAL_FAILURE(subscriber.Join("tls", proto::ROLE_SUBSCRIBE));

  publisher.Send(HeaderMessage());
  publisher.Send(FrameMessageFor(0, true, 3000));
  proto::Envelope got;
  EXPECT_EQ(subscriber.Receive(&got), Body(HeaderMessage()));
  EXPECT_EQ(subscriber.Receive(&got), Body(FrameMessageFor(0, true, 3000)));

  // Plain bytes on the TLS port: the handshake fails and only that connection ends.
  RawClient plain;
  ASSERT_TRUE(plain.Connect(server->port()));
  ASSERT_TRUE(plain.Send(HelloMessage("")));
  EXPECT_TRUE(plain.WaitClosed());
  publisher.Send(FrameMessageFor(1, false, 3000));
  EXPECT_EQ(subscriber.Receive(&got), Body(FrameMessageFor(1, false, 3000)));
  server->Stop();
}

TEST(Transports, MissingCertificateIsAClearError) {
  ServerOptions o = TestOptions();
  o.tls_cert_file = "/nonexistent/cert.pem";
  o.tls_key_file = "/nonexistent/key.pem";
  auto created = Server::Create(o);
  ASSERT_FALSE(created.ok());
  EXPECT_NE(created.status().message().find("/nonexistent/cert.pem"), std::string::npos);
}

}  // namespace
}  // namespace facecast::server
