// Configuration of the fan-out server: addresses, limits, queues, timeouts, auth and TLS.
// Every field has a documented default; Validate() checks them all before the server starts.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

#include "facecast/model/status.h"

namespace facecast::server {

struct ServerOptions {
  // ---- listeners (HOST:PORT or [IPv6]:PORT, net::ParseHostPort; port 0: ephemeral) ----
  /// TCP listener (length-prefixed Envelopes; TLS when tls_cert_file is set).
  std::string listen = "127.0.0.1:7700";
  /// HTTP listener of GET /metrics (Prometheus text format); "" disables it.
  std::string metrics_listen = "127.0.0.1:7701";
  /// WebSocket listener (one binary message per Envelope; wss when TLS is set); "" disables.
  std::string ws_listen;
  /// Threads running the I/O loop. Default 1 (one core serves thousands of subscribers).
  int threads = 1;

  // ---- auth ----
  /// HMAC secret of the tokens; FACECAST_SECRET overrides the config file. At least 16 bytes.
  std::string secret;
  /// Accept any connection without a token check (tests, local demos). Default false.
  bool allow_anonymous = false;

  // ---- TLS (both or neither) ----
  std::string tls_cert_file;  ///< PEM certificate chain
  std::string tls_key_file;   ///< PEM private key

  // ---- limits ----
  /// Largest message from a publisher (bytes, length prefix excluded). Default 16 MiB.
  uint32_t max_message_bytes = 16u << 20;
  /// Largest message before Join completes and from subscribers. Default 64 KiB.
  uint32_t max_control_message_bytes = 64u << 10;
  /// Open connections (all roles and handshakes). Default 10000.
  int max_connections = 10000;
  /// Rooms open at once. Default 1000.
  int max_rooms = 1000;
  /// Subscribers in one room. Default 5000.
  int max_subscribers_per_room = 5000;
  /// Hello and Join must both arrive within this time after accept (ms). Default 5000.
  int handshake_timeout_ms = 5000;
  /// A publisher silent for this long is disconnected (ms). Default 15000.
  int idle_timeout_ms = 15000;

  // ---- fan-out ----
  /// Frames queued per subscriber before it skips to the next keyframe. Default 64.
  int subscriber_queue_frames = 64;
  /// Bytes queued per subscriber before it skips to the next keyframe. Default 8 MiB.
  /// Buffers are shared between subscribers, so this bounds latency, not memory.
  uint32_t subscriber_queue_bytes = 8u << 20;
  /// A subscriber whose oldest unsent frame, or whose skipping, is older than this is
  /// disconnected with CODE_TOO_SLOW (ms). Default 5000.
  int max_lag_ms = 5000;
  /// At most one keyframe request per room is forwarded to the publisher per interval (ms).
  /// Default 500.
  int keyframe_request_interval_ms = 500;
  /// Largest cached GOP for late joiners (frames / bytes); a longer GOP is not cached and
  /// late joiners wait for the next keyframe. Defaults 250 frames, 64 MiB.
  int gop_cache_frames = 250;
  uint32_t gop_cache_bytes = 64u << 20;
  /// Socket send buffer of subscriber connections (bytes); 0 keeps the OS default.
  int socket_send_buffer_bytes = 0;

  // ---- shutdown and logs ----
  /// On Stop(), connections get this long to receive CODE_SHUTDOWN before they are cut (ms).
  /// Default 2000.
  int shutdown_grace_ms = 2000;
  /// "debug", "info", "warn", "error" or "off". Default "info".
  std::string log_level = "info";

  Status Validate() const;
};

/// Sets one option by its config-file key (the field name, e.g. "max_rooms").
Status SetOption(ServerOptions* options, std::string_view key, std::string_view value);
/// Applies "key = value" lines ('#' starts a comment, blank lines ignored); errors name the
/// line.
Status ApplyConfigText(ServerOptions* options, std::string_view text);
/// Reads `path` (at most 1 MiB) and applies it with ApplyConfigText.
Status ApplyConfigFile(ServerOptions* options, const std::string& path);
/// Uses FACECAST_SECRET from the environment when it is set.
void ApplySecretFromEnvironment(ServerOptions* options);

}  // namespace facecast::server
