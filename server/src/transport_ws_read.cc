// WebSocket transports (ws_transport.h): reading messages.
#include <boost/asio/buffer.hpp>
#include <boost/asio/error.hpp>
#include <boost/beast/ssl.hpp>
#include <boost/beast/websocket.hpp>
#include <boost/beast/websocket/ssl.hpp>

#include <vector>

#include "facecast/codec/framing.h"
#include "ws_transport.h"

namespace facecast::server {

template <class NextLayer>
void WsTransport<NextLayer>::AsyncRead(uint32_t max_bytes, ReadHandler handler) {
  namespace asio = boost::asio;
  namespace websocket = boost::beast::websocket;
  ws_.read_message_max(max_bytes);
  buffer_.clear();
  ws_.async_read(buffer_, [this, handler = std::move(handler)](error_code ec, size_t n) {
    if (ec) {
      if (ec == websocket::error::message_too_big) {
        handler(asio::error::message_size, {});
      } else if (ec == websocket::error::closed) {
        handler(asio::error::eof, {});
      } else {
        handler(ec, {});
      }
      return;
    }
    std::vector<uint8_t> framed(kFrameLengthBytes + n);
    framed[0] = static_cast<uint8_t>(n >> 24);
    framed[1] = static_cast<uint8_t>(n >> 16);
    framed[2] = static_cast<uint8_t>(n >> 8);
    framed[3] = static_cast<uint8_t>(n);
    asio::buffer_copy(asio::buffer(framed.data() + kFrameLengthBytes, n), buffer_.data());
    buffer_.clear();
    handler({}, std::move(framed));
  });
}

template <class NextLayer>
void WsTransport<NextLayer>::AsyncDiscard(WriteHandler handler) {
  buffer_.clear();
  ws_.async_read(buffer_, [this, handler = std::move(handler)](error_code ec, size_t) {
    buffer_.clear();
    handler(ec);
  });
}

template void PlainWsTransport::AsyncRead(uint32_t, ReadHandler);
template void PlainWsTransport::AsyncDiscard(WriteHandler);
template void TlsWsTransport::AsyncRead(uint32_t, ReadHandler);
template void TlsWsTransport::AsyncDiscard(WriteHandler);

}  // namespace facecast::server
