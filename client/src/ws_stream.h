// One Envelope per binary WebSocket message, over tcp::socket (ws) or
// ssl::stream<tcp::socket> (wss): the client's WebSocket streams (internal). Beast's
// operations are the heaviest templates of the client, so the members are defined in three
// files, each instantiating its operations for both layers: stream_ws_start.cc (TLS
// handshake, upgrade; the Make functions), stream_ws_read.cc, stream_ws_write.cc (writes,
// close).
#pragma once

#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/ssl/stream.hpp>
#include <boost/beast/core/flat_buffer.hpp>
#include <boost/beast/core/stream_traits.hpp>
#include <boost/beast/websocket/stream.hpp>

#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "stream.h"

namespace facecast::client {

template <class Next>
class WsStream final : public Connection::Stream {
 public:
  static constexpr bool kTls = !std::is_same_v<Next, boost::asio::ip::tcp::socket>;

  /// `args` make the next layer: the io_context, and the TLS context for wss.
  template <class... Args>
  WsStream(bool insecure, uint32_t max_message, Args&&... args)
      : ws_(std::forward<Args>(args)...), insecure_(insecure) {
    Configure(max_message);
  }

  boost::asio::ip::tcp::socket& socket() override { return boost::beast::get_lowest_layer(ws_); }
  bool IsOpen() const override { return boost::beast::get_lowest_layer(ws_).is_open(); }
  bool HasGoodbye() const override { return ws_.is_open(); }
  bool GoodbyeNeedsIdleReader() const override { return false; }  // Beast reads the answer

  void AsyncHandshake(const ServerUrl& url, Handler handler) override;  // stream_ws_start.cc
  std::string HandshakeError(error_code ec) const override;             // stream_ws_start.cc
  void AsyncRead(ReadHandler handler) override;                         // stream_ws_read.cc
  void AsyncWrite(const std::vector<uint8_t>& framed, Handler handler) override;  // _write.cc
  void AsyncGoodbye(Handler handler) override;                                    // _write.cc

 private:
  /// Message limit, binary messages, the User-Agent of the upgrade request.
  void Configure(uint32_t max_message);  // stream_ws_start.cc
  void Upgrade(Handler handler);

  boost::beast::websocket::stream<Next> ws_;
  const bool insecure_;
  ServerUrl url_;
  std::string reason_;
  bool tls_done_ = false;
  boost::beast::flat_buffer buffer_;
};

using PlainWsStream = WsStream<boost::asio::ip::tcp::socket>;
using TlsWsStream = WsStream<boost::asio::ssl::stream<boost::asio::ip::tcp::socket>>;

}  // namespace facecast::client
