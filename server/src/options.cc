#include "facecast/server/options.h"

#include <charconv>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <sstream>
#include <tuple>

#include "facecast/net/address.h"
#include "facecast/net/auth.h"

namespace facecast::server {
namespace {

std::string_view Trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t' || s.front() == '\r'))
    s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r'))
    s.remove_suffix(1);
  return s;
}

template <typename T>
Status ParseInt(std::string_view key, std::string_view value, T lo, T hi, T* out) {
  int64_t v = 0;
  auto [ptr, ec] = std::from_chars(value.data(), value.data() + value.size(), v);
  if (ec != std::errc() || ptr != value.data() + value.size() || value.empty())
    return InvalidArgument(std::string(key) + ": '" + std::string(value) + "' is not an integer");
  if (v < static_cast<int64_t>(lo) || v > static_cast<int64_t>(hi))
    return InvalidArgument(std::string(key) + ": " + std::string(value) + " outside [" +
                           std::to_string(lo) + ", " + std::to_string(hi) + "]");
  *out = static_cast<T>(v);
  return Status::Ok();
}

Status ParseBool(std::string_view key, std::string_view value, bool* out) {
  if (value == "true" || value == "1" || value == "yes") {
    *out = true;
    return Status::Ok();
  }
  if (value == "false" || value == "0" || value == "no") {
    *out = false;
    return Status::Ok();
  }
  return InvalidArgument(std::string(key) + ": '" + std::string(value) + "' is not true/false");
}

Status CheckRange(const char* name, int64_t v, int64_t lo, int64_t hi) {
  if (v < lo || v > hi)
    return InvalidArgument(std::string(name) + " = " + std::to_string(v) + " outside [" +
                           std::to_string(lo) + ", " + std::to_string(hi) + "]");
  return Status::Ok();
}

}  // namespace

Status ServerOptions::Validate() const {
  for (const auto& [name, address, optional] :
       {std::tuple("listen", &listen, false), std::tuple("metrics_listen", &metrics_listen, true),
        std::tuple("ws_listen", &ws_listen, true)}) {
    if (optional && address->empty()) continue;
    Result<net::HostPort> hp = net::ParseHostPort(*address, net::PortZero::kAllowed);
    if (!hp.ok()) return hp.status().WithContext(name);
  }
  FACECAST_RETURN_IF_ERROR(CheckRange("threads", threads, 1, 256));
  if (!allow_anonymous && secret.empty())
    return InvalidArgument("no token secret: set FACECAST_SECRET or 'secret' in the config file");
  if (!secret.empty() && secret.size() < net::kMinSecretBytes)
    return InvalidArgument("secret shorter than " + std::to_string(net::kMinSecretBytes) +
                           " bytes");
  if (tls_cert_file.empty() != tls_key_file.empty())
    return InvalidArgument("tls_cert_file and tls_key_file must be set together");
  FACECAST_RETURN_IF_ERROR(CheckRange("max_message_bytes", max_message_bytes, 1024, 1u << 30));
  FACECAST_RETURN_IF_ERROR(
      CheckRange("max_control_message_bytes", max_control_message_bytes, 256, 16u << 20));
  FACECAST_RETURN_IF_ERROR(CheckRange("max_connections", max_connections, 1, 1000000));
  FACECAST_RETURN_IF_ERROR(CheckRange("max_rooms", max_rooms, 1, 1000000));
  FACECAST_RETURN_IF_ERROR(
      CheckRange("max_subscribers_per_room", max_subscribers_per_room, 1, 1000000));
  FACECAST_RETURN_IF_ERROR(CheckRange("handshake_timeout_ms", handshake_timeout_ms, 10, 600000));
  FACECAST_RETURN_IF_ERROR(CheckRange("idle_timeout_ms", idle_timeout_ms, 10, 86400000));
  FACECAST_RETURN_IF_ERROR(
      CheckRange("subscriber_queue_frames", subscriber_queue_frames, 1, 100000));
  FACECAST_RETURN_IF_ERROR(
      CheckRange("subscriber_queue_bytes", subscriber_queue_bytes, 1024, 1u << 30));
  FACECAST_RETURN_IF_ERROR(CheckRange("max_lag_ms", max_lag_ms, 10, 600000));
  FACECAST_RETURN_IF_ERROR(
      CheckRange("keyframe_request_interval_ms", keyframe_request_interval_ms, 0, 600000));
  FACECAST_RETURN_IF_ERROR(CheckRange("gop_cache_frames", gop_cache_frames, 0, 100000));
  FACECAST_RETURN_IF_ERROR(CheckRange("gop_cache_bytes", gop_cache_bytes, 0, 1u << 31));
  FACECAST_RETURN_IF_ERROR(
      CheckRange("socket_send_buffer_bytes", socket_send_buffer_bytes, 0, 64 << 20));
  FACECAST_RETURN_IF_ERROR(CheckRange("shutdown_grace_ms", shutdown_grace_ms, 0, 600000));
  if (log_level != "debug" && log_level != "info" && log_level != "warn" && log_level != "error" &&
      log_level != "off")
    return InvalidArgument("log_level '" + log_level + "' is not debug, info, warn, error or off");
  return Status::Ok();
}

Status SetOption(ServerOptions* o, std::string_view key, std::string_view value) {
  using Setter = std::function<Status(std::string_view)>;
  auto str = [](std::string* field) {
    return Setter([field](std::string_view v) {
      *field = std::string(v);
      return Status::Ok();
    });
  };
  auto integer = [key](auto* field) {
    using T = std::remove_pointer_t<decltype(field)>;
    return Setter([key, field](std::string_view v) {
      return ParseInt<T>(key, v, std::numeric_limits<T>::min(), std::numeric_limits<T>::max(),
                         field);
    });
  };
  const std::map<std::string_view, Setter> setters = {
      {"listen", str(&o->listen)},
      {"metrics_listen", str(&o->metrics_listen)},
      {"ws_listen", str(&o->ws_listen)},
      {"threads", integer(&o->threads)},
      {"secret", str(&o->secret)},
      {"allow_anonymous",
       Setter([o, key](std::string_view v) { return ParseBool(key, v, &o->allow_anonymous); })},
      {"tls_cert_file", str(&o->tls_cert_file)},
      {"tls_key_file", str(&o->tls_key_file)},
      {"max_message_bytes", integer(&o->max_message_bytes)},
      {"max_control_message_bytes", integer(&o->max_control_message_bytes)},
      {"max_connections", integer(&o->max_connections)},
      {"max_rooms", integer(&o->max_rooms)},
      {"max_subscribers_per_room", integer(&o->max_subscribers_per_room)},
      {"handshake_timeout_ms", integer(&o->handshake_timeout_ms)},
      {"idle_timeout_ms", integer(&o->idle_timeout_ms)},
      {"subscriber_queue_frames", integer(&o->subscriber_queue_frames)},
      {"subscriber_queue_bytes", integer(&o->subscriber_queue_bytes)},
      {"max_lag_ms", integer(&o->max_lag_ms)},
      {"keyframe_request_interval_ms", integer(&o->keyframe_request_interval_ms)},
      {"gop_cache_frames", integer(&o->gop_cache_frames)},
      {"gop_cache_bytes", integer(&o->gop_cache_bytes)},
      {"socket_send_buffer_bytes", integer(&o->socket_send_buffer_bytes)},
      {"shutdown_grace_ms", integer(&o->shutdown_grace_ms)},
      {"log_level", str(&o->log_level)},
  };
  auto it = setters.find(key);
  if (it == setters.end()) return InvalidArgument("unknown option '" + std::string(key) + "'");
  return it->second(value);
}

Status ApplyConfigText(ServerOptions* options, std::string_view text) {
  int line_number = 0;
  while (!text.empty()) {
    ++line_number;
    const size_t nl = text.find('\n');
    std::string_view line = text.substr(0, nl);
    text = nl == std::string_view::npos ? std::string_view() : text.substr(nl + 1);
    const size_t hash = line.find('#');
    if (hash != std::string_view::npos) line = line.substr(0, hash);
    line = Trim(line);
    if (line.empty()) continue;
    const size_t eq = line.find('=');
    if (eq == std::string_view::npos)
      return InvalidArgument("line " + std::to_string(line_number) + ": expected key = value");
    Status s = SetOption(options, Trim(line.substr(0, eq)), Trim(line.substr(eq + 1)));
    if (!s.ok()) return s.WithContext("line " + std::to_string(line_number));
  }
  return Status::Ok();
}

Status ApplyConfigFile(ServerOptions* options, const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return IoError("cannot open config file " + path);
  std::string text;
  char buffer[4096];
  while (in.read(buffer, sizeof(buffer)) || in.gcount() > 0) {
    text.append(buffer, static_cast<size_t>(in.gcount()));
    if (text.size() > (1u << 20)) return InvalidArgument("config file " + path + " exceeds 1 MiB");
  }
  return ApplyConfigText(options, text).WithContext(path);
}

void ApplySecretFromEnvironment(ServerOptions* options) {
  if (const char* secret = std::getenv("FACECAST_SECRET"); secret != nullptr && *secret != '\0')
    options->secret = secret;
}

}  // namespace facecast::server
