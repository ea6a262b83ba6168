// The facecast live-stream client: publish a stream to a room of a facecast-server, or
// subscribe to one with a frame callback. Both reconnect with exponential backoff after a
// lost connection; a subscriber that sees a gap in frame indices asks for a keyframe and
// skips frames until one arrives.
//
// Neither class starts threads: Publisher's calls and Subscriber::Run() do their I/O on the
// calling thread with timeouts. Subscriber::Stop() may be called from any thread.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "facecast/codec/encoder.h"
#include "facecast/model/status.h"
#include "facecast/proto/stream.pb.h"

namespace facecast::client {

struct ClientOptions {
  /// The server's stream listener: "HOST:PORT" or "tcp://HOST:PORT" (plain TCP),
  /// "tls://HOST:PORT" (TCP with TLS), "ws://HOST:PORT[/PATH]" (WebSocket, binary messages)
  /// or "wss://HOST:PORT[/PATH]" (WebSocket over TLS). Default "127.0.0.1:7700".
  std::string server = "127.0.0.1:7700";
  /// TLS (tls://, wss://): PEM file of the certificate authorities to trust; empty = the
  /// system's default store. The server certificate must also match the host name.
  std::string tls_ca_file;
  /// TLS: accept any server certificate (for tests and self-signed set-ups only; the
  /// connection is then encrypted but not authenticated). Default false. Excludes
  /// tls_ca_file. Both TLS fields are ignored by tcp:// and ws://.
  bool tls_insecure = false;
  std::string room;                      ///< room to join (required)
  std::string token;                     ///< token for `room` and the role (see `facecast token`)
  std::string client_name = "facecast";  ///< sent in Hello, shows in the server's log
  /// TCP connect plus Hello/Join reply (ms). Default 5000.
  int connect_timeout_ms = 5000;
  /// A single write may take this long before the connection counts as lost (ms).
  /// Default 5000.
  int write_timeout_ms = 5000;
  /// Reconnect after a lost connection (not after a refusal, nor when the first connection
  /// fails). Default true.
  bool reconnect = true;
  /// Backoff between reconnection attempts: doubles from initial to max (ms). Defaults
  /// 250 and 5000.
  int reconnect_initial_ms = 250;
  int reconnect_max_ms = 5000;
  /// Largest message accepted from the server (bytes). Default 16 MiB.
  uint32_t max_message_bytes = 16u << 20;

  /// kInvalidArgument with the reason: `server` not one of the forms above (unknown scheme,
  /// no host or port, port outside 1..65535, a path on tcp:// or tls://, spaces or control
  /// characters in the path), both tls_ca_file and tls_insecure, no room, non-positive
  /// timeouts, backoff not 1 <= initial <= max, max_message_bytes below 1024. The CA file is
  /// read at connect time.
  Status Validate() const;
};

/// Why the server ended or refused a connection (proto::Error), empty code when it did not.
struct ServerError {
  proto::Error::Code code = proto::Error::CODE_UNSPECIFIED;
  std::string message;
};

/// True for refusals that a reconnect cannot fix (bad or expired token, busy room, version).
bool IsPermanent(proto::Error::Code code);

struct PublisherStats {
  uint64_t frames_sent = 0;
  uint64_t bytes_sent = 0;
  uint64_t frames_dropped = 0;  ///< not sent because the connection was down
  uint64_t keyframe_requests = 0;
  uint64_t reconnects = 0;
};

class Publisher {
 public:
  /// Connects and joins `options.room` as publisher. A refusal is returned as an error
  /// whose message holds the server's reason.
  static Result<std::unique_ptr<Publisher>> Connect(const ClientOptions& options);
  ~Publisher();

  /// Sends the stream header; it is re-sent after every reconnect.
  Status SendHeader(const proto::StreamHeader& header);
  /// Sends a coded frame. While the connection is down the frame is dropped (kIoError) and a
  /// reconnect is tried once the backoff has passed; a permanent refusal is returned as is.
  Status SendFrame(const EncodedFrame& frame);
  Status SendFramePacket(const proto::FramePacket& frame);
  /// Ends the stream: subscribers get an EndOfStream with `reason` (at most 128 bytes kept)
  /// and the pts of the last frame sent (-1 if none). A new SendHeader starts a new stream.
  Status SendEndOfStream(const std::string& reason, int64_t last_pts);
  /// True once after the server forwarded a keyframe request, or after a reconnect (the
  /// server's GOP cache is gone): the caller should make its next frame a keyframe.
  bool TakeKeyframeRequest();
  /// Reads pending control messages without sending (call when idle).
  Status Poll();
  bool connected() const;
  const PublisherStats& stats() const;
  /// Last Error the server sent.
  const ServerError& server_error() const;
  void Close();

 private:
  struct Impl;
  explicit Publisher(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

struct SubscriberStats {
  std::atomic<uint64_t> frames{0};  ///< frames handed to on_frame
  std::atomic<uint64_t> bytes{0};   ///< bytes received, prefixes included
  std::atomic<uint64_t> keyframes{0};
  std::atomic<uint64_t> gaps{0};     ///< discontinuities in frame_index
  std::atomic<uint64_t> skipped{0};  ///< frames skipped while waiting for a keyframe
  std::atomic<uint64_t> keyframe_requests{0};
  std::atomic<uint64_t> reconnects{0};
  std::atomic<uint64_t> streams_ended{0};  ///< EndOfStream messages received
};

struct SubscriberCallbacks {
  /// A (new) stream header; frames that follow belong to it.
  std::function<void(const proto::StreamHeader&)> on_header;
  /// A frame in decodable order: the first after a header or a gap is a keyframe.
  std::function<void(proto::FramePacket& frame)> on_frame;
  /// The publisher ended its stream (or the server saw it disconnect without ending it:
  /// reason "publisher disconnected"). Frames resume with the next header.
  std::function<void(const proto::EndOfStream&)> on_end;
  /// The connection was lost or refused; `will_retry` tells whether Run() reconnects.
  std::function<void(const Status& status, bool will_retry)> on_disconnect;
};

class Subscriber {
 public:
  Subscriber(const ClientOptions& options, SubscriberCallbacks callbacks);
  ~Subscriber();

  /// Connects, joins and delivers frames until `until`, Stop(), or a permanent error.
  /// Returns OK when stopped or at `until`; the refusal or the connection error otherwise
  /// (the first connection is not retried, so a wrong address or token fails fast).
  Status Run(
      std::chrono::steady_clock::time_point until = std::chrono::steady_clock::time_point::max());
  /// Makes Run() return soon (thread-safe).
  void Stop();
  const SubscriberStats& stats() const;
  /// Last Error the server sent.
  ServerError server_error() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace facecast::client
