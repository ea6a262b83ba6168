// The client's WebSocket streams (ws_stream.h): writing messages and the close frame.
#include <boost/asio/buffer.hpp>
#include <boost/asio/error.hpp>
#include <boost/asio/post.hpp>
#include <boost/beast/websocket.hpp>
#include <boost/beast/websocket/ssl.hpp>

#include "facecast/codec/framing.h"
#include "ws_stream.h"

namespace facecast::client {

template <class Next>
void WsStream<Next>::AsyncWrite(const std::vector<uint8_t>& framed, Handler handler) {
  namespace asio = boost::asio;
  if (framed.size() < kFrameLengthBytes) {
    asio::post(ws_.get_executor(),
               [handler = std::move(handler)] { handler(asio::error::invalid_argument); });
    return;
  }
  ws_.async_write(
      asio::buffer(framed.data() + kFrameLengthBytes, framed.size() - kFrameLengthBytes),
      [handler = std::move(handler)](error_code ec, size_t) { handler(ec); });
}

template <class Next>
void WsStream<Next>::AsyncGoodbye(Handler handler) {
  ws_.async_close(boost::beast::websocket::close_code::normal, std::move(handler));
}

template void PlainWsStream::AsyncWrite(const std::vector<uint8_t>&, Handler);
template void PlainWsStream::AsyncGoodbye(Handler);
template void TlsWsStream::AsyncWrite(const std::vector<uint8_t>&, Handler);
template void TlsWsStream::AsyncGoodbye(Handler);

}  // namespace facecast::client
