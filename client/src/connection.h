// A blocking connection to a facecast-server with a timeout on every operation (Asio with
// a private io_context run for at most the timeout).
#pragma once

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "facecast/capture/status.h"
#include "facecast/client/client.h"
#include "facecast/codec/framing.h"
#include "facecast/proto/stream.pb.h"

namespace facecast::client {

class Connection {
 public:
  explicit Connection(uint32_t max_message_bytes);
  ~Connection();

  Status Connect(const std::string& host_port, int timeout_ms);
  /// Hello + Join, then waits for Joined. A server Error fills `error` and is returned as a
  /// Status naming the code and the server's message.
  Status Handshake(const ClientOptions& options, proto::Role role, proto::Joined* joined,
                   ServerError* error);
  /// Writes a framed message; a timeout closes the connection (the stream would be cut).
  Status Write(const std::vector<uint8_t>& framed, int timeout_ms);
  Status Send(const proto::Envelope& envelope, int timeout_ms);
  /// Next message: kOk; kNeedMoreInput when nothing complete arrived within `timeout_ms`;
  /// kEndOfStream when the server closed; kIoError / kInvalidData otherwise.
  Status Read(proto::Envelope* out, int timeout_ms);
  void Close();
  bool is_open() const { return socket_.is_open(); }
  uint64_t bytes_read() const { return bytes_read_; }

 private:
  boost::asio::io_context ioc_;
  boost::asio::ip::tcp::socket socket_;
  EnvelopeParser parser_;
  std::array<uint8_t, 64 * 1024> buffer_{};
  uint64_t bytes_read_ = 0;
};

/// The Status for a server Error (UNAUTHORIZED -> kInvalidArgument, ROOM_FULL ->
/// kResourceExhausted, ...), message "server refused: CODE_...: reason".
Status StatusFromServerError(const proto::Error& error);

}  // namespace facecast::client
