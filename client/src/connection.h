// A blocking connection to a facecast-server with a timeout on every operation (Asio with
// a private io_context run for at most the timeout). Four transports, chosen by the scheme of
// ClientOptions::server: plain TCP and TLS carry length-prefixed Envelopes; WebSocket (ws,
// wss) carries one Envelope per binary message, without the prefix.
#pragma once

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "facecast/client/client.h"
#include "facecast/codec/framing.h"
#include "facecast/model/status.h"
#include "facecast/net/address.h"
#include "facecast/proto/stream.pb.h"

namespace boost::asio::ssl {
class context;
}  // namespace boost::asio::ssl

namespace facecast::client {

/// ClientOptions::server, parsed (net::ParseServerUrl).
using net::ServerUrl;

class Connection {
 public:
  /// `max_message_bytes` bounds every message read (length prefix or WebSocket message).
  explicit Connection(uint32_t max_message_bytes);
  ~Connection();
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  /// Resolves and connects to options.server, then runs the TLS handshake (SNI, certificate
  /// checked against options.tls_ca_file or the system store, and against the host name,
  /// unless options.tls_insecure) and the WebSocket upgrade, as the scheme asks; all within
  /// `timeout_ms` (name resolution excepted). Errors name the server and the step that failed.
  Status Connect(const ClientOptions& options, int timeout_ms);
  /// Hello + Join, then waits for Joined. A server Error fills `error` and is returned as a
  /// Status naming the code and the server's message.
  Status Handshake(const ClientOptions& options, proto::Role role, proto::Joined* joined,
                   ServerError* error);
  /// Writes a framed message (prefix + Envelope; WebSocket sends the Envelope alone); a
  /// timeout closes the connection (the stream would be cut).
  Status Write(const std::vector<uint8_t>& framed, int timeout_ms);
  Status Send(const proto::Envelope& envelope, int timeout_ms);
  /// Next message: kOk; kNeedMoreInput when nothing complete arrived within `timeout_ms`
  /// (0: only what has already arrived); kEndOfStream when the server closed; kIoError /
  /// kInvalidData otherwise (the connection is then closed).
  Status Read(proto::Envelope* out, int timeout_ms);
  /// Ends the connection: a WebSocket close frame or a TLS close_notify first (waiting at most
  /// 1 s for the server's answer), then the socket is closed. Idempotent.
  void Close();
  bool is_open() const;
  /// Bytes of the messages received so far, counted as framed (WebSocket messages + 4).
  uint64_t bytes_read() const { return bytes_read_; }

  /// The transport's byte interface (stream.h; one implementation per scheme).
  class Stream;

 private:
  /// Runs handlers until `done` or `deadline`; false when the deadline passed first (the
  /// operation is then still pending).
  bool RunUntil(const bool& done, std::chrono::steady_clock::time_point deadline);
  /// Starts the read that stays pending between Read() calls (one at a time).
  void StartRead();
  /// Closes the socket without a goodbye and runs the aborted handlers.
  void Abort();

  boost::asio::io_context ioc_;
  std::unique_ptr<boost::asio::ssl::context> tls_;  // outlives stream_ (declared first)
  std::unique_ptr<Stream> stream_;
  std::string peer_;  // "scheme://host:port" for messages
  EnvelopeParser parser_;
  const uint32_t max_message_bytes_;
  bool reading_ = false;                  // a read is pending
  bool read_done_ = false;                // the last read completed (set by its handler)
  boost::system::error_code read_error_;  // its error, if any
  bool failed_ = false;                   // an I/O error or timeout ended the connection
  uint64_t bytes_read_ = 0;
};

/// The Status for a server Error (UNAUTHORIZED -> kInvalidArgument, ROOM_FULL ->
/// kResourceExhausted, ...), message "server refused: CODE_...: reason".
Status StatusFromServerError(const proto::Error& error);

}  // namespace facecast::client
