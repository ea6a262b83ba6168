#include "facecast/net/address.h"

#include <cctype>

namespace facecast::net {
namespace {

/// Splits `authority` into `out`; the reason it is not HOST:PORT, or "" when it is.
std::string SplitHostPort(std::string_view authority, PortZero port_zero, HostPort* out) {
  if (authority.empty()) return "no HOST:PORT";
  std::string_view host, port;
  bool bracketed = false;
  if (authority.front() == '[') {
    const size_t close = authority.find(']');
    if (close == std::string_view::npos) return "'[' without ']' around the address";
    host = authority.substr(1, close - 1);
    const std::string_view after = authority.substr(close + 1);
    if (after.empty()) return "no port (HOST:PORT)";
    if (after.front() != ':') return "expected ':PORT' after ']'";
    port = after.substr(1);
    bracketed = true;
  } else {
    const size_t colon = authority.rfind(':');
    if (colon == std::string_view::npos) return "no port (HOST:PORT)";
    host = authority.substr(0, colon);
    port = authority.substr(colon + 1);
    if (host.find(':') != std::string_view::npos)
      return "an IPv6 address needs brackets: [ADDRESS]:PORT";
  }
  if (host.empty()) return "no host before the port";
  for (const char c : host) {
    const bool ok = std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '-' ||
                    c == '_' || (bracketed && (c == ':' || c == '%'));
    if (!ok)
      return "the host holds a character that is not allowed there ('" + std::string(1, c) + "')";
  }
  if (port.empty()) return "no port (HOST:PORT)";
  const uint32_t lowest = port_zero == PortZero::kAllowed ? 0 : 1;
  const std::string range =
      "port '" + std::string(port) + "' is not a number in " + std::to_string(lowest) + "..65535";
  uint32_t value = 0;
  for (const char c : port) {
    if (c < '0' || c > '9' || value > 65535) return range;
    value = value * 10 + static_cast<uint32_t>(c - '0');
  }
  if (value < lowest || value > 65535) return range;
  out->host = std::string(host);
  out->port = static_cast<uint16_t>(value);
  return "";
}

}  // namespace

std::string HostPort::Authority() const {
  const bool v6 = host.find(':') != std::string::npos;
  return (v6 ? "[" + host + "]" : host) + ":" + std::to_string(port);
}

Result<HostPort> ParseHostPort(std::string_view text, PortZero port_zero) {
  HostPort hp;
  if (std::string why = SplitHostPort(text, port_zero, &hp); !why.empty())
    return InvalidArgument("'" + std::string(text) + "': " + why);
  return hp;
}

Result<ServerUrl> ParseServerUrl(std::string_view text) {
  const std::string quoted = "server '" + std::string(text) + "'";
  auto bad = [&](const std::string& why) { return InvalidArgument(quoted + ": " + why); };
  ServerUrl url;
  std::string_view rest = text;
  if (const size_t sep = text.find("://"); sep != std::string_view::npos) {
    std::string scheme(text.substr(0, sep));
    for (char& c : scheme) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    if (scheme == "tcp") {
      url.scheme = ServerUrl::Scheme::kTcp;
    } else if (scheme == "tls") {
      url.scheme = ServerUrl::Scheme::kTls;
    } else if (scheme == "ws") {
      url.scheme = ServerUrl::Scheme::kWs;
    } else if (scheme == "wss") {
      url.scheme = ServerUrl::Scheme::kWss;
    } else {
      return bad("unknown scheme '" + scheme + "://' (use tcp://, tls://, ws:// or wss://)");
    }
    rest = text.substr(sep + 3);
  }
  const size_t slash = rest.find('/');
  if (slash != std::string_view::npos) {
    if (!url.websocket()) return bad("a path is only allowed with ws:// and wss://");
    url.path = std::string(rest.substr(slash));
    for (const char c : url.path)
      if (static_cast<unsigned char>(c) <= 0x20 || static_cast<unsigned char>(c) >= 0x7f)
        return bad("the path holds a space, a control or a non-ASCII character");
  }
  if (std::string why = SplitHostPort(rest.substr(0, slash), PortZero::kRefused, &url);
      !why.empty())
    return bad(why);
  return url;
}

}  // namespace facecast::net
