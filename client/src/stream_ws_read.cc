// The client's WebSocket streams (ws_stream.h): reading messages.
#include <boost/beast/websocket.hpp>
#include <boost/beast/websocket/ssl.hpp>

#include "ws_stream.h"

namespace facecast::client {

template <class Next>
void WsStream<Next>::AsyncRead(ReadHandler handler) {
  buffer_.clear();
  ws_.async_read(buffer_, [this, handler = std::move(handler)](error_code ec, size_t) {
    const auto data = buffer_.data();
    handler(ec, static_cast<const uint8_t*>(data.data()), ec ? 0 : data.size(), true);
    buffer_.clear();
  });
}

template void PlainWsStream::AsyncRead(ReadHandler);
template void TlsWsStream::AsyncRead(ReadHandler);

}  // namespace facecast::client
