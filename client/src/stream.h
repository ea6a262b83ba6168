// The transports under Connection (internal), split so that the Beast/OpenSSL instantiations
// compile in parallel: stream_tcp.cc, stream_tls.cc (their shared template: byte_stream.h),
// and the WebSocket streams (ws_stream.h) in stream_ws_start.cc, stream_ws_read.cc and
// stream_ws_write.cc.
#pragma once

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/system/error_code.hpp>

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "connection.h"

namespace facecast::client {

/// What Connection needs of a transport. Every operation is asynchronous on the
/// connection's io_context; at most one read and one write (or goodbye) are pending at a time.
class Connection::Stream {
 public:
  using error_code = boost::system::error_code;
  using Handler = std::function<void(error_code)>;
  /// Bytes received: a stream chunk, or one whole WebSocket message (`whole`), valid only
  /// during the call.
  using ReadHandler = std::function<void(error_code, const uint8_t* data, size_t size, bool whole)>;

  virtual ~Stream() = default;
  virtual boost::asio::ip::tcp::socket& socket() = 0;
  virtual bool IsOpen() const = 0;
  /// TLS handshake and/or WebSocket upgrade; plain TCP completes at once.
  virtual void AsyncHandshake(const ServerUrl& url, Handler handler) = 0;
  /// Writes a framed message (WebSocket: without its prefix, as one binary message).
  virtual void AsyncWrite(const std::vector<uint8_t>& framed, Handler handler) = 0;
  virtual void AsyncRead(ReadHandler handler) = 0;
  /// True when there is a goodbye to send (WebSocket close frame, TLS close_notify).
  virtual bool HasGoodbye() const = 0;
  /// True when the pending read must be over before the goodbye starts (TLS shutdown reads).
  virtual bool GoodbyeNeedsIdleReader() const = 0;
  virtual void AsyncGoodbye(Handler handler) = 0;
  /// Why the handshake failed, for people: names the step and, for TLS, the certificate check.
  virtual std::string HandshakeError(error_code ec) const = 0;
};

/// Length-prefixed Envelopes over TCP, or over TLS with `tls`'s trust settings (`insecure`:
/// no certificate check).
std::unique_ptr<Connection::Stream> MakeTcpStream(boost::asio::io_context& ioc);
std::unique_ptr<Connection::Stream> MakeTlsStream(boost::asio::io_context& ioc,
                                                  boost::asio::ssl::context& tls, bool insecure);
/// One Envelope per binary WebSocket message of at most `max_message` bytes, over TCP or TLS.
std::unique_ptr<Connection::Stream> MakeWsStream(boost::asio::io_context& ioc,
                                                 uint32_t max_message);
std::unique_ptr<Connection::Stream> MakeWssStream(boost::asio::io_context& ioc,
                                                  boost::asio::ssl::context& tls, bool insecure,
                                                  uint32_t max_message);

/// "TLS handshake with HOST:PORT failed: ...", naming the certificate check that failed
/// (`reason`, from the verify callback) and how to trust the server (stream_tls.cc).
std::string TlsHandshakeError(const ServerUrl& url, boost::system::error_code ec,
                              const std::string& reason);

}  // namespace facecast::client
