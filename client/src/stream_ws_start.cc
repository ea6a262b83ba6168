// The client's WebSocket streams (ws_stream.h): the TLS handshake of wss (checks as
// stream_tls.cc's), the upgrade, and the Make functions.
#include <boost/asio/ssl.hpp>
#include <boost/beast/http/field.hpp>
#include <boost/beast/websocket.hpp>
#include <boost/beast/websocket/ssl.hpp>

#include "stream.h"
#include "tls_checks.h"
#include "ws_stream.h"

namespace facecast::client {

template <class Next>
void WsStream<Next>::Configure(uint32_t max_message) {
  namespace websocket = boost::beast::websocket;
  ws_.read_message_max(max_message);
  ws_.binary(true);
  ws_.set_option(websocket::stream_base::decorator([](websocket::request_type& request) {
    request.set(boost::beast::http::field::user_agent, "facecast-client");
  }));
}

template <class Next>
void WsStream<Next>::AsyncHandshake(const ServerUrl& url, Handler handler) {
  url_ = url;
  if constexpr (kTls) {
    PrepareTls(ws_.next_layer(), url, insecure_, &reason_);
    ws_.next_layer().async_handshake(boost::asio::ssl::stream_base::client,
                                     [this, handler = std::move(handler)](error_code ec) {
                                       if (ec) {
                                         handler(ec);
                                         return;
                                       }
                                       tls_done_ = true;
                                       Upgrade(std::move(handler));
                                     });
  } else {
    Upgrade(std::move(handler));
  }
}

template <class Next>
void WsStream<Next>::Upgrade(Handler handler) {
  ws_.async_handshake(url_.Authority(), url_.path, std::move(handler));
}

template <class Next>
std::string WsStream<Next>::HandshakeError(error_code ec) const {
  if (kTls && !tls_done_) return TlsHandshakeError(url_, ec, reason_);
  return "WebSocket handshake with " + url_.Authority() + url_.path + " failed: " + ec.message();
}

template class WsStream<boost::asio::ip::tcp::socket>;
template class WsStream<boost::asio::ssl::stream<boost::asio::ip::tcp::socket>>;

std::unique_ptr<Connection::Stream> MakeWsStream(boost::asio::io_context& ioc,
                                                 uint32_t max_message) {
  return std::make_unique<PlainWsStream>(false, max_message, ioc);
}

std::unique_ptr<Connection::Stream> MakeWssStream(boost::asio::io_context& ioc,
                                                  boost::asio::ssl::context& tls, bool insecure,
                                                  uint32_t max_message) {
  return std::make_unique<TlsWsStream>(insecure, max_message, ioc, tls);
}

}  // namespace facecast::client
