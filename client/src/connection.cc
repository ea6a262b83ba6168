#include "connection.h"

#include <boost/asio/connect.hpp>
#include <boost/asio/ssl/context.hpp>
#include <boost/asio/ssl/error.hpp>
#include <boost/beast/websocket/error.hpp>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>

#include "stream.h"

namespace facecast::client {

namespace asio = boost::asio;
namespace websocket = boost::beast::websocket;
using tcp = asio::ip::tcp;
using boost::system::error_code;
using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;

Status StatusFromServerError(const proto::Error& error) {
  const std::string message =
      "server refused: " + proto::Error::Code_Name(error.code()) + ": " + error.message();
  switch (error.code()) {
    case proto::Error::CODE_UNAUTHORIZED:
    case proto::Error::CODE_TOKEN_EXPIRED:
    case proto::Error::CODE_BAD_MESSAGE:
      return InvalidArgument(message);
    case proto::Error::CODE_ROOM_BUSY:
    case proto::Error::CODE_ROOM_FULL:
    case proto::Error::CODE_LIMIT:
      return ResourceExhausted(message);
    case proto::Error::CODE_VERSION:
      return Unsupported(message);
    default:
      return IoError(message);
  }
}

namespace {

constexpr uint32_t kProtocolVersion = 1;  // Hello.protocol_version (docs/server.md)
constexpr auto kGoodbyeTimeout = std::chrono::seconds(1);

/// The trust settings of ClientOptions in a client TLS context.
Result<std::unique_ptr<asio::ssl::context>> MakeTlsContext(const ClientOptions& options) {
  auto context = std::make_unique<asio::ssl::context>(asio::ssl::context::tls_client);
  error_code ec;
  context->set_options(asio::ssl::context::default_workarounds | asio::ssl::context::no_sslv2 |
                           asio::ssl::context::no_sslv3 | asio::ssl::context::no_tlsv1 |
                           asio::ssl::context::no_tlsv1_1,
                       ec);
  if (options.tls_insecure) {
    context->set_verify_mode(asio::ssl::verify_none, ec);
    return context;
  }
  context->set_verify_mode(asio::ssl::verify_peer, ec);
  if (ec) return Internal("TLS: cannot set the verify mode: " + ec.message());
  if (!options.tls_ca_file.empty()) {
    // Checked first so that a typo gives the system's reason, not an OpenSSL error stack.
    std::FILE* file = std::fopen(options.tls_ca_file.c_str(), "rb");
    if (!file)
      return InvalidArgument("cannot read CA file '" + options.tls_ca_file +
                             "': " + std::strerror(errno));
    std::fclose(file);
    context->load_verify_file(options.tls_ca_file, ec);
    if (ec)
      return InvalidArgument("CA file '" + options.tls_ca_file +
                             "' holds no usable PEM certificate: " + ec.message());
  } else {
    context->set_default_verify_paths(ec);
    if (ec) return Internal("TLS: cannot load the system's CA store: " + ec.message());
  }
  return context;
}

}  // namespace

// ---- Connection ----

Connection::Connection(uint32_t max_message_bytes)
    : parser_(max_message_bytes), max_message_bytes_(max_message_bytes) {}

Connection::~Connection() { Close(); }

bool Connection::is_open() const { return stream_ && !failed_ && stream_->IsOpen(); }

bool Connection::RunUntil(const bool& done, Clock::time_point deadline) {
  while (!done) {
    const Clock::time_point now = Clock::now();
    if (now >= deadline) return false;
    if (ioc_.stopped()) ioc_.restart();
    if (ioc_.run_one_for(deadline - now) == 0 && ioc_.stopped()) return done;  // no work left
  }
  return true;
}

void Connection::Abort() {
  if (!stream_) return;
  error_code ignored;
  tcp::socket& socket = stream_->socket();
  if (socket.is_open()) {
    socket.shutdown(tcp::socket::shutdown_both, ignored);
    socket.close(ignored);
  }
  // Closing aborts every pending operation; run their handlers now, while what they
  // reference is still alive (bounded in case one does not finish).
  ioc_.restart();
  ioc_.run_for(std::chrono::seconds(1));
}

Status Connection::Connect(const ClientOptions& options, int timeout_ms) {
  Result<ServerUrl> url = net::ParseServerUrl(options.server);
  if (!url.ok()) return url.status();
  const Clock::time_point deadline = Clock::now() + milliseconds(timeout_ms);
  peer_ = options.server;
  if (url->tls()) {
    Result<std::unique_ptr<asio::ssl::context>> context = MakeTlsContext(options);
    if (!context.ok()) return context.status();
    tls_ = std::move(*context);
  }
  switch (url->scheme) {
    case ServerUrl::Scheme::kTcp:
      stream_ = MakeTcpStream(ioc_);
      break;
    case ServerUrl::Scheme::kTls:
      stream_ = MakeTlsStream(ioc_, *tls_, options.tls_insecure);
      break;
    case ServerUrl::Scheme::kWs:
      stream_ = MakeWsStream(ioc_, max_message_bytes_);
      break;
    case ServerUrl::Scheme::kWss:
      stream_ = MakeWssStream(ioc_, *tls_, options.tls_insecure, max_message_bytes_);
      break;
  }

  error_code ec;
  tcp::resolver resolver(ioc_);
  const auto endpoints = resolver.resolve(url->host, std::to_string(url->port), ec);
  if (ec) return IoError("cannot resolve " + url->Authority() + ": " + ec.message());
  bool done = false;
  error_code result;
  asio::async_connect(stream_->socket(), endpoints, [&](error_code e, const tcp::endpoint&) {
    result = e;
    done = true;
  });
  if (!RunUntil(done, deadline)) {
    Abort();
    return IoError("cannot connect to " + peer_ + ": timed out");
  }
  if (result) {
    Abort();
    return IoError("cannot connect to " + peer_ + ": " + result.message());
  }
  stream_->socket().set_option(tcp::no_delay(true), ec);

  if (url->tls() || url->websocket()) {
    done = false;
    stream_->AsyncHandshake(*url, [&](error_code e) {
      result = e;
      done = true;
    });
    if (!RunUntil(done, deadline)) {
      Abort();
      return IoError((url->tls() ? "TLS" : "WebSocket") + std::string(" handshake with ") + peer_ +
                     " timed out after " + std::to_string(timeout_ms) + " ms");
    }
    if (result) {
      const std::string message = stream_->HandshakeError(result);
      Abort();
      return IoError(message);
    }
  }
  return Status::Ok();
}

Status Connection::Handshake(const ClientOptions& options, proto::Role role, proto::Joined* joined,
                             ServerError* error) {
  proto::Envelope hello;
  hello.mutable_hello()->set_protocol_version(kProtocolVersion);
  hello.mutable_hello()->set_token(options.token);
  hello.mutable_hello()->set_client_name(options.client_name);
  proto::Envelope join;
  join.mutable_join()->set_room(options.room);
  join.mutable_join()->set_role(role);
  FACECAST_RETURN_IF_ERROR(Send(hello, options.connect_timeout_ms));
  FACECAST_RETURN_IF_ERROR(Send(join, options.connect_timeout_ms));
  proto::Envelope reply;
  Status s = Read(&reply, options.connect_timeout_ms);
  if (s.code() == StatusCode::kNeedMoreInput) return IoError("no reply to Join from the server");
  if (s.code() == StatusCode::kEndOfStream) return IoError("server closed during the handshake");
  FACECAST_RETURN_IF_ERROR(s);
  if (reply.has_error()) {
    error->code = reply.error().code();
    error->message = reply.error().message();
    Close();
    return StatusFromServerError(reply.error());
  }
  if (!reply.has_joined()) return InvalidData("server answered Join with an unexpected message");
  *joined = reply.joined();
  return Status::Ok();
}

Status Connection::Write(const std::vector<uint8_t>& framed, int timeout_ms) {
  if (!is_open()) return IoError("not connected");
  const Clock::time_point deadline = Clock::now() + milliseconds(timeout_ms);
  bool done = false;
  error_code result;
  stream_->AsyncWrite(framed, [&](error_code e) {
    result = e;
    done = true;
  });
  if (!RunUntil(done, deadline)) {
    failed_ = true;
    Abort();
    return IoError("write timed out after " + std::to_string(timeout_ms) + " ms");
  }
  if (result) {
    failed_ = true;
    Abort();
    return IoError("connection lost: " + result.message());
  }
  return Status::Ok();
}

Status Connection::Send(const proto::Envelope& envelope, int timeout_ms) {
  return Write(FrameMessage(envelope), timeout_ms);
}

void Connection::StartRead() {
  if (reading_ || !is_open()) return;
  reading_ = true;
  read_done_ = false;
  stream_->AsyncRead([this](error_code ec, const uint8_t* data, size_t size, bool whole) {
    reading_ = false;
    read_done_ = true;
    if (ec) {
      read_error_ = ec;
      return;
    }
    if (whole) {
      // A WebSocket message is one Envelope: give it the prefix the parser expects, so the
      // same parser (and its size cap) serves every transport.
      const std::array<uint8_t, kFrameLengthBytes> prefix = {
          static_cast<uint8_t>(size >> 24), static_cast<uint8_t>(size >> 16),
          static_cast<uint8_t>(size >> 8), static_cast<uint8_t>(size)};
      parser_.Feed(prefix.data(), prefix.size());
      bytes_read_ += prefix.size();
    }
    parser_.Feed(data, size);
    bytes_read_ += size;
  });
}

Status Connection::Read(proto::Envelope* out, int timeout_ms) {
  const Clock::time_point deadline = Clock::now() + milliseconds(std::max(timeout_ms, 0));
  bool polled = false;
  for (;;) {
    Status s = parser_.Next(out);
    if (s.ok()) return s;
    if (s.code() != StatusCode::kNeedMoreInput) {
      failed_ = true;
      Abort();
      return s;
    }
    if (read_error_) {
      const error_code ec = read_error_;
      read_error_ = {};
      failed_ = true;
      Abort();
      if (ec == asio::error::eof || ec == websocket::error::closed ||
          ec == asio::ssl::error::stream_truncated)
        return EndOfStream();
      if (ec == websocket::error::message_too_big)
        return InvalidData("message exceeds the limit of " + std::to_string(max_message_bytes_) +
                           " bytes");
      return IoError("connection lost: " + ec.message());
    }
    if (!is_open()) return EndOfStream();
    StartRead();  // stays pending across calls: no read is ever cut in the middle
    if (Clock::now() >= deadline) {
      if (polled) return {StatusCode::kNeedMoreInput, "no message within the timeout"};
      // Out of time: only what has arrived already, without waiting.
      polled = true;
      if (ioc_.stopped()) ioc_.restart();
      ioc_.poll();
      continue;
    }
    RunUntil(read_done_, deadline);
  }
}

void Connection::Close() {
  if (!stream_) return;
  if (is_open() && stream_->HasGoodbye()) {
    const Clock::time_point deadline = Clock::now() + kGoodbyeTimeout;
    bool ok = true;
    if (reading_ && stream_->GoodbyeNeedsIdleReader()) {
      error_code ignored;
      stream_->socket().cancel(ignored);
      ok = RunUntil(read_done_, deadline);
    }
    if (ok) {
      bool done = false;
      stream_->AsyncGoodbye([&done](error_code) { done = true; });
      RunUntil(done, deadline);
    }
  }
  failed_ = true;
  Abort();
}

}  // namespace facecast::client
