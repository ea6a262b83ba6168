// One connection's byte transport. Every transport moves whole Envelopes: reads hand back the
// message with its 4-byte length prefix (so a publisher's bytes become the shared fan-out
// buffer unchanged) and writes take such a framed buffer. TCP and TLS send it as is;
// WebSocket sends the bytes after the prefix as one binary message.
//
// All handlers run on the connection's strand (the executor of the socket).
//
// The transports are split so that the heavy template instantiations (Beast's WebSocket over
// OpenSSL above all) compile in parallel: transport_tcp.cc and transport_tls.cc (their shared
// StreamTransport template is in stream_transport.h), and the WebSocket transports
// (ws_transport.h) in transport_ws_start.cc, transport_ws_read.cc and transport_ws_write.cc.
// This header names no TLS or Beast type, so that session.cc and room.cc do not parse them.
#pragma once

#include <boost/asio/any_io_executor.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/system/error_code.hpp>

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

namespace boost::asio::ssl {
class context;
}  // namespace boost::asio::ssl

namespace facecast::server {

/// Framed bytes shared by every subscriber write of one message.
using SharedBuffer = std::shared_ptr<const std::vector<uint8_t>>;

class Transport {
 public:
  using StartHandler = std::function<void(boost::system::error_code)>;
  /// `framed` holds prefix + body. An oversized length gives boost::asio::error::message_size;
  /// the peer's close gives boost::asio::error::eof with `framed` empty at a message boundary
  /// and non-empty (content unspecified) when the close cut a message.
  using ReadHandler = std::function<void(boost::system::error_code, std::vector<uint8_t> framed)>;
  using WriteHandler = std::function<void(boost::system::error_code)>;

  virtual ~Transport() = default;
  virtual boost::asio::any_io_executor executor() = 0;
  /// TLS and WebSocket handshakes; plain TCP completes at once.
  virtual void AsyncStart(StartHandler handler) = 0;
  /// Reads one message of at most `max_bytes` (prefix excluded); one read at a time.
  virtual void AsyncRead(uint32_t max_bytes, ReadHandler handler) = 0;
  /// Writes one framed message; one write at a time.
  virtual void AsyncWrite(const SharedBuffer& framed, WriteHandler handler) = 0;
  /// Reads and discards whatever arrives (used while closing); one read at a time.
  virtual void AsyncDiscard(WriteHandler handler) = 0;
  /// Ends the sending direction after the last write (TCP FIN, WebSocket close frame).
  virtual void ShutdownSend(WriteHandler done) = 0;
  /// Closes the socket; pending operations complete with operation_aborted.
  virtual void Close() = 0;
  virtual std::string remote() const = 0;
  virtual const char* name() const = 0;
};

/// "address:port" of the socket's peer, "unknown" when it has none (transport_tcp.cc).
std::string RemoteOf(const boost::asio::ip::tcp::socket& socket);

/// Transports over an accepted socket (whose executor is the connection's strand).
std::unique_ptr<Transport> MakeTcpTransport(boost::asio::ip::tcp::socket socket);
std::unique_ptr<Transport> MakeTlsTransport(boost::asio::ip::tcp::socket socket,
                                            boost::asio::ssl::context& tls);
std::unique_ptr<Transport> MakeWsTransport(boost::asio::ip::tcp::socket socket);
std::unique_ptr<Transport> MakeWssTransport(boost::asio::ip::tcp::socket socket,
                                            boost::asio::ssl::context& tls);

}  // namespace facecast::server
