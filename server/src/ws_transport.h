// One Envelope per binary WebSocket message, over beast::tcp_stream (ws) or
// beast::ssl_stream<beast::tcp_stream> (wss). Internal. Beast's operations are the heaviest
// templates of the server, so the members are defined in three files, each instantiating its
// operations for both layers: transport_ws_start.cc (TLS handshake, upgrade; the Make
// functions), transport_ws_read.cc (reads), transport_ws_write.cc (writes, close).
#pragma once

#include <boost/asio/ssl/context.hpp>
#include <boost/beast/core/flat_buffer.hpp>
#include <boost/beast/core/stream_traits.hpp>
#include <boost/beast/core/tcp_stream.hpp>
#include <boost/beast/ssl/ssl_stream.hpp>
#include <boost/beast/websocket/stream.hpp>

#include <string>
#include <type_traits>
#include <utility>

#include "transport.h"

namespace facecast::server {

template <class NextLayer>
class WsTransport final : public Transport {
 public:
  using error_code = boost::system::error_code;
  static constexpr bool kTls = !std::is_same_v<NextLayer, boost::beast::tcp_stream>;

  template <class... Args>
  WsTransport(std::string remote, Args&&... args)
      : remote_(std::move(remote)), ws_(std::forward<Args>(args)...) {}

  boost::asio::any_io_executor executor() override { return ws_.get_executor(); }
  std::string remote() const override { return remote_; }
  const char* name() const override { return kTls ? "wss" : "ws"; }
  void Close() override {
    error_code ec;
    boost::beast::get_lowest_layer(ws_).socket().close(ec);
  }

  void AsyncStart(StartHandler handler) override;                    // transport_ws_start.cc
  void AsyncRead(uint32_t max_bytes, ReadHandler handler) override;  // transport_ws_read.cc
  void AsyncDiscard(WriteHandler handler) override;                  // transport_ws_read.cc
  void AsyncWrite(const SharedBuffer& framed, WriteHandler handler) override;  // ..._write.cc
  void ShutdownSend(WriteHandler done) override;                               // ..._write.cc

 private:
  /// The WebSocket upgrade (server role, binary messages, Beast's suggested timeouts).
  void Accept(StartHandler handler);

  std::string remote_;
  boost::beast::websocket::stream<NextLayer> ws_;
  boost::beast::flat_buffer buffer_;
};

using PlainWsTransport = WsTransport<boost::beast::tcp_stream>;
using TlsWsTransport = WsTransport<boost::beast::ssl_stream<boost::beast::tcp_stream>>;

}  // namespace facecast::server
