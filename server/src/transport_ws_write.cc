// WebSocket transports (ws_transport.h): writing messages and the close frame.
#include <boost/asio/buffer.hpp>
#include <boost/beast/ssl.hpp>
#include <boost/beast/websocket.hpp>
#include <boost/beast/websocket/ssl.hpp>

#include "facecast/codec/framing.h"
#include "ws_transport.h"

namespace facecast::server {

template <class NextLayer>
void WsTransport<NextLayer>::AsyncWrite(const SharedBuffer& framed, WriteHandler handler) {
  ws_.async_write(
      boost::asio::buffer(framed->data() + kFrameLengthBytes, framed->size() - kFrameLengthBytes),
      [framed, handler = std::move(handler)](error_code ec, size_t) { handler(ec); });
}

template <class NextLayer>
void WsTransport<NextLayer>::ShutdownSend(WriteHandler done) {
  ws_.async_close(boost::beast::websocket::close_code::normal, std::move(done));
}

template void PlainWsTransport::AsyncWrite(const SharedBuffer&, WriteHandler);
template void PlainWsTransport::ShutdownSend(WriteHandler);
template void TlsWsTransport::AsyncWrite(const SharedBuffer&, WriteHandler);
template void TlsWsTransport::ShutdownSend(WriteHandler);

}  // namespace facecast::server
