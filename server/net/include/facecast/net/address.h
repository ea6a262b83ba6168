// Network addresses, parsed once for the server and the client: "HOST:PORT" (the server's
// listeners, the client's plain form) and the client's server URLs (tcp://, tls://, ws://,
// wss://). Part of facecast::net.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

#include "facecast/model/status.h"

namespace facecast::net {

/// "HOST:PORT" split; "[::1]:7700" for IPv6.
struct HostPort {
  std::string host;  ///< name or address; an IPv6 address without its brackets
  uint16_t port = 0;
  /// "host:port", with brackets around an IPv6 address.
  std::string Authority() const;
};

/// Whether port 0 is accepted: a listener's "ask the OS for an ephemeral port".
enum class PortZero { kRefused, kAllowed };

/// Parses "HOST:PORT" or "[IPv6]:PORT". HOST is letters, digits, '.', '-', '_' (and ':', '%'
/// between brackets); PORT is 1..65535, or 0..65535 with PortZero::kAllowed.
/// kInvalidArgument "'TEXT': reason" otherwise (no port, no host, a bare IPv6 address without
/// brackets, a character not allowed in a host, a port out of range).
Result<HostPort> ParseHostPort(std::string_view text, PortZero port_zero = PortZero::kRefused);

/// A client's server address, parsed: the scheme, HOST:PORT and the WebSocket path.
struct ServerUrl : HostPort {
  enum class Scheme { kTcp, kTls, kWs, kWss };
  Scheme scheme = Scheme::kTcp;
  std::string path = "/";  ///< WebSocket request target (ws, wss); "/" for the others

  bool tls() const { return scheme == Scheme::kTls || scheme == Scheme::kWss; }
  bool websocket() const { return scheme == Scheme::kWs || scheme == Scheme::kWss; }
};

/// Parses "HOST:PORT", "tcp://HOST:PORT", "tls://HOST:PORT", "ws://HOST:PORT[/PATH]" or
/// "wss://HOST:PORT[/PATH]" (HOST:PORT as ParseHostPort, port 1..65535). kInvalidArgument
/// "server 'TEXT': reason": unknown scheme, a path on tcp:// or tls://, control characters or
/// spaces in the path, or ParseHostPort's reason.
Result<ServerUrl> ParseServerUrl(std::string_view text);

}  // namespace facecast::net
