// The facecast fan-out server.
//
// Rooms hold one publisher and up to max_subscribers_per_room subscribers. A publisher sends
// Hello(token), Join(room, ROLE_PUBLISH), a StreamHeader and FramePackets; a subscriber sends
// Hello(token), Join(room, ROLE_SUBSCRIBE) and receives Joined, the StreamHeader and the frames
// from the cached current GOP on. Each frame is one immutable buffer shared by every
// subscriber write; each subscriber has a bounded queue, skips to the next keyframe when it
// overflows and is disconnected with CODE_TOO_SLOW when it stays behind for max_lag_ms.
// Refusals and errors are sent as Envelope{Error} before the connection closes.
//
// Usage:
//   facecast::server::ServerOptions options;  // defaults documented in options.h
//   options.secret = "...";                   // or ApplySecretFromEnvironment()
//   auto server = facecast::server::Server::Create(options);
//   if (!server.ok() || !(*server)->Start().ok()) ...;
//   ... (*server)->Stop();
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "facecast/model/status.h"
#include "facecast/server/options.h"

namespace facecast::server {

class Server {
 public:
  /// Validates `options` (and loads the TLS certificate and key when configured).
  static Result<std::unique_ptr<Server>> Create(const ServerOptions& options);
  /// Stops the server if it still runs.
  ~Server();
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  /// Binds every listener and starts options.threads I/O threads; returns at once.
  /// kIoError when an address cannot be bound.
  Status Start();
  /// Graceful stop: closes the listeners, sends CODE_SHUTDOWN to every connection, waits up
  /// to shutdown_grace_ms for them to close, then stops the I/O threads. Idempotent and
  /// safe to call from any thread except an I/O thread of this server.
  void Stop();

  /// Bound ports (useful with port 0); 0 for a disabled listener or before Start().
  uint16_t port() const;
  uint16_t metrics_port() const;
  uint16_t ws_port() const;
  /// Whether the stream listeners use TLS.
  bool tls() const;

  /// The Prometheus text served on /metrics.
  std::string MetricsText() const;

 private:
  struct Impl;
  explicit Server(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace facecast::server
