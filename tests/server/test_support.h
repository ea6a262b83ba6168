// Helpers of the server tests: a blocking POSIX socket client with timeouts (asio's
// synchronous reads ignore SO_RCVTIMEO), message builders and a tiny HTTP GET.
#pragma once

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <functional>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "facecast/codec/framing.h"
#include "facecast/net/auth.h"
#include "facecast/proto/stream.pb.h"
#include "facecast/server/options.h"

namespace facecast::server::testing {

inline constexpr char kSecret[] = "test-secret-0123456789abcdef";

enum class ReadResult { kOk, kTimeout, kClosed, kBadData };

class RawClient {
 public:
  RawClient() = default;
  RawClient(const RawClient&) = delete;
  RawClient& operator=(const RawClient&) = delete;
  ~RawClient() { Close(); }

  /// Connects to 127.0.0.1:port; `receive_buffer` > 0 shrinks SO_RCVBUF before connecting.
  bool Connect(uint16_t port, int receive_buffer = 0) {
    Close();
    fd_ = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    if (fd_ < 0) return false;
    if (receive_buffer > 0)
      ::setsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &receive_buffer, sizeof(receive_buffer));
    int one = 1;
    ::setsockopt(fd_, IPPROTO_TCP, TCP_NODELAY, &one, sizeof(one));
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_port = htons(port);
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    return ::connect(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0;
  }

  bool SendBytes(const void* data, size_t size, int timeout_ms = 10000) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
    const uint8_t* p = static_cast<const uint8_t*>(data);
    while (size > 0) {
      if (!WaitFor(POLLOUT, deadline)) return false;
      const ssize_t n = ::send(fd_, p, size, MSG_NOSIGNAL | MSG_DONTWAIT);
      if (n < 0) {
        if (errno == EAGAIN || errno == EINTR) continue;
        return false;
      }
      p += n;
      size -= static_cast<size_t>(n);
    }
    return true;
  }
  bool SendBytes(const std::vector<uint8_t>& bytes, int timeout_ms = 10000) {
    return SendBytes(bytes.data(), bytes.size(), timeout_ms);
  }
  bool Send(const proto::Envelope& envelope, int timeout_ms = 10000) {
    return SendBytes(FrameMessage(envelope), timeout_ms);
  }

  /// Reads one framed Envelope; `raw` receives its bytes with the prefix.
  ReadResult Read(proto::Envelope* out, int timeout_ms = 10000,
                  std::vector<uint8_t>* raw = nullptr) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
    for (;;) {
      if (pending_.size() >= 4) {
        const uint32_t length = (uint32_t{pending_[0]} << 24) | (uint32_t{pending_[1]} << 16) |
                                (uint32_t{pending_[2]} << 8) | pending_[3];
        if (length > (64u << 20)) return ReadResult::kBadData;
        if (pending_.size() >= 4 + length) {
          const bool ok = out->ParseFromArray(pending_.data() + 4, static_cast<int>(length));
          if (raw) raw->assign(pending_.begin(), pending_.begin() + 4 + length);
          pending_.erase(pending_.begin(), pending_.begin() + 4 + length);
          return ok ? ReadResult::kOk : ReadResult::kBadData;
        }
      }
      const ReadResult r = Fill(deadline);
      if (r != ReadResult::kOk) return r;
    }
  }

  /// Reads and discards until the peer closes (true) or the timeout passes (false).
  bool WaitClosed(int timeout_ms = 10000) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
    for (;;) {
      pending_.clear();
      const ReadResult r = Fill(deadline);
      if (r == ReadResult::kClosed) return true;
      if (r == ReadResult::kTimeout) return false;
    }
  }

  void Close() {
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
    pending_.clear();
  }
  int fd() const { return fd_; }

 private:
  bool WaitFor(short events, std::chrono::steady_clock::time_point deadline) {
    for (;;) {
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
          deadline - std::chrono::steady_clock::now());
      if (left.count() <= 0) return false;
      pollfd p{fd_, events, 0};
      const int r = ::poll(&p, 1, static_cast<int>(left.count()));
      if (r > 0) return true;
      if (r < 0 && errno != EINTR) return false;
    }
  }

  ReadResult Fill(std::chrono::steady_clock::time_point deadline) {
    if (fd_ < 0) return ReadResult::kClosed;
    if (!WaitFor(POLLIN, deadline)) return ReadResult::kTimeout;
    uint8_t buffer[65536];
    const ssize_t n = ::recv(fd_, buffer, sizeof(buffer), MSG_DONTWAIT);
    if (n == 0) return ReadResult::kClosed;
    if (n < 0) {
      if (errno == EAGAIN || errno == EINTR) return ReadResult::kOk;
      return ReadResult::kClosed;  // ECONNRESET and friends
    }
    pending_.insert(pending_.end(), buffer, buffer + n);
    return ReadResult::kOk;
  }

  int fd_ = -1;
  std::vector<uint8_t> pending_;
};

inline ServerOptions TestOptions() {
  ServerOptions o;
  o.listen = "127.0.0.1:0";
  o.metrics_listen = "127.0.0.1:0";
  o.secret = kSecret;
  o.log_level = "error";
  o.shutdown_grace_ms = 500;
  return o;
}

inline std::string Token(const std::string& room, proto::Role role, int64_t ttl_s = 3600,
                         const std::string& secret = kSecret) {
  net::TokenClaims claims;
  claims.room = room;
  claims.role = role;
  claims.expiry_unix = net::UnixNow() + ttl_s;
  Result<std::string> token = net::MintToken(claims, secret);
  return token.ok() ? *token : std::string();
}

inline proto::Envelope HelloMessage(const std::string& token) {
  proto::Envelope e;
  e.mutable_hello()->set_protocol_version(1);
  e.mutable_hello()->set_token(token);
  e.mutable_hello()->set_client_name("test");
  return e;
}

inline proto::Envelope JoinMessage(const std::string& room, proto::Role role) {
  proto::Envelope e;
  e.mutable_join()->set_room(room);
  e.mutable_join()->set_role(role);
  return e;
}

inline proto::Envelope HeaderMessage(uint32_t gop = 10) {
  proto::Envelope e;
  proto::StreamHeader* h = e.mutable_stream_header();
  h->set_format_version(proto::FORMAT_VERSION_CURRENT);
  h->set_units("mm");
  h->set_gop_size(gop);
  h->mutable_frame_rate()->set_num(25);
  h->mutable_frame_rate()->set_den(1);
  h->set_encoder("server test");
  return e;
}

/// A frame whose payload bytes depend on the index, so that copies can be compared.
inline proto::Envelope FrameMessageFor(uint32_t index, bool keyframe, size_t payload = 256) {
  proto::Envelope e;
  proto::FramePacket* f = e.mutable_frame();
  f->mutable_header()->set_frame_index(index);
  f->mutable_header()->set_pts(index);
  f->mutable_header()->set_keyframe(keyframe);
  std::string bytes(payload, '\0');
  for (size_t i = 0; i < payload; ++i) bytes[i] = static_cast<char>((index * 131 + i * 7) & 0xff);
  f->set_displacement(bytes);
  f->set_texture(bytes.substr(0, payload / 2));
  return e;
}

/// Hello + Join; returns the first reply (Joined or Error) in `reply`.
inline ReadResult Handshake(RawClient* client, const std::string& token, const std::string& room,
                            proto::Role role, proto::Envelope* reply) {
  if (!client->Send(HelloMessage(token)) || !client->Send(JoinMessage(room, role)))
    return ReadResult::kClosed;
  return client->Read(reply);
}

/// GET http://127.0.0.1:port/path; returns the whole response (status line, headers, body).
inline std::string HttpGet(uint16_t port, const std::string& path) {
  RawClient c;
  if (!c.Connect(port)) return {};
  const std::string request = "GET " + path + " HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n";
  if (!c.SendBytes(request.data(), request.size())) return {};
  std::string response;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (std::chrono::steady_clock::now() < deadline) {
    pollfd p{c.fd(), POLLIN, 0};
    if (::poll(&p, 1, 100) <= 0) continue;
    char buffer[16384];
    const ssize_t n = ::recv(c.fd(), buffer, sizeof(buffer), 0);
    if (n <= 0) break;
    response.append(buffer, static_cast<size_t>(n));
  }
  return response;
}

/// Body of the response of HttpGet.
inline std::string HttpBody(const std::string& response) {
  const size_t end = response.find("\r\n\r\n");
  return end == std::string::npos ? std::string() : response.substr(end + 4);
}

/// Value of the first sample line starting with `series` ("name" or "name{labels}").
inline double MetricValue(const std::string& text, const std::string& series) {
  size_t pos = 0;
  while ((pos = text.find(series + " ", pos)) != std::string::npos) {
    if (pos == 0 || text[pos - 1] == '\n') return std::stod(text.substr(pos + series.size() + 1));
    pos += series.size();
  }
  return -1;
}

/// Polls `predicate` every 10 ms until it holds or `timeout_ms` passes.
inline bool WaitUntil(const std::function<bool()>& predicate, int timeout_ms = 10000) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  while (std::chrono::steady_clock::now() < deadline) {
    if (predicate()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return predicate();
}

/// Runs a facecast subcommand's entry point (tools::RunPublish, ...) with `args` as argv
/// (args[0] is the subcommand name) and returns its exit code.
inline int Invoke(int (*command)(int, char**), std::vector<std::string> args) {
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  return command(static_cast<int>(args.size()), argv.data());
}

/// A self-signed certificate and key for the address 127.0.0.1 (no host name), made once per
/// process at test time by the openssl command-line tool; `ok` is false when the tool is
/// missing or failed (tests then skip). One folder per process: ctest -j runs tests of one
/// binary in parallel processes.
struct TestCertificate {
  std::string cert, key;
  bool ok = false;
};

inline const TestCertificate& SelfSignedCertificate() {
  static const TestCertificate made = [] {
    TestCertificate c;
    if (std::system("command -v openssl >/dev/null 2>&1") != 0) return c;
    const std::filesystem::path dir = std::filesystem::path(::testing::TempDir()) /
                                      ("facecast_tls_" + std::to_string(::getpid()));
    std::filesystem::create_directories(dir);
    c.cert = (dir / "cert.pem").string();
    c.key = (dir / "key.pem").string();
    const std::string command =
        "openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -days 1 "
        "-subj /CN=127.0.0.1 -addext subjectAltName=IP:127.0.0.1 -keyout " +
        c.key + " -out " + c.cert + " >/dev/null 2>&1";
    c.ok = std::system(command.c_str()) == 0;
    return c;
  }();
  return made;
}

}  // namespace facecast::server::testing
