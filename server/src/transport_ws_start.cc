// WebSocket transports (ws_transport.h): the TLS handshake of wss, the upgrade, and the Make
// functions.
#include <boost/asio/ssl.hpp>
#include <boost/beast/http/field.hpp>
#include <boost/beast/ssl.hpp>
#include <boost/beast/websocket.hpp>
#include <boost/beast/websocket/ssl.hpp>

#include "transport.h"
#include "ws_transport.h"

namespace facecast::server {

template <class NextLayer>
void WsTransport<NextLayer>::AsyncStart(StartHandler handler) {
  if constexpr (kTls) {
    ws_.next_layer().async_handshake(boost::asio::ssl::stream_base::server,
                                     [this, handler = std::move(handler)](error_code ec) mutable {
                                       if (ec) {
                                         handler(ec);
                                         return;
                                       }
                                       Accept(std::move(handler));
                                     });
  } else {
    Accept(std::move(handler));
  }
}

template <class NextLayer>
void WsTransport<NextLayer>::Accept(StartHandler handler) {
  namespace beast = boost::beast;
  namespace websocket = beast::websocket;
  ws_.set_option(websocket::stream_base::timeout::suggested(beast::role_type::server));
  ws_.set_option(websocket::stream_base::decorator([](websocket::response_type& res) {
    res.set(beast::http::field::server, "facecast-server");
  }));
  ws_.binary(true);
  ws_.async_accept(std::move(handler));
}

template class WsTransport<boost::beast::tcp_stream>;
template class WsTransport<boost::beast::ssl_stream<boost::beast::tcp_stream>>;

std::unique_ptr<Transport> MakeWsTransport(boost::asio::ip::tcp::socket socket) {
  std::string remote = RemoteOf(socket);
  return std::make_unique<PlainWsTransport>(std::move(remote), std::move(socket));
}

std::unique_ptr<Transport> MakeWssTransport(boost::asio::ip::tcp::socket socket,
                                            boost::asio::ssl::context& tls) {
  std::string remote = RemoteOf(socket);
  return std::make_unique<TlsWsTransport>(std::move(remote), std::move(socket), tls);
}

}  // namespace facecast::server
