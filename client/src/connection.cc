#include "connection.h"

#include <openssl/ssl.h>
#include <openssl/x509_vfy.h>
#include <boost/asio/connect.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/ssl.hpp>
#include <boost/asio/write.hpp>
#include <boost/beast/core/flat_buffer.hpp>
#include <boost/beast/websocket.hpp>
#include <boost/beast/websocket/ssl.hpp>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <functional>
#include <type_traits>

namespace facecast::client {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace websocket = beast::websocket;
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

// ---- transports ----

/// What Connection needs of a transport. Every operation is asynchronous on the
/// connection's io_context; at most one read and one write (or goodbye) are pending at a time.
class Connection::Stream {
 public:
  using Handler = std::function<void(error_code)>;
  /// Bytes received: a stream chunk, or one whole WebSocket message (`whole`), valid only
  /// during the call.
  using ReadHandler = std::function<void(error_code, const uint8_t* data, size_t size, bool whole)>;

  virtual ~Stream() = default;
  virtual tcp::socket& socket() = 0;
  virtual bool IsOpen() const = 0;
  /// TLS handshake and/or WebSocket upgrade; plain TCP completes at once.
  virtual void AsyncHandshake(const ServerUrl& url, Handler handler) = 0;
  /// Writes a framed message (WebSocket: without its prefix, as one binary message).
  virtual void AsyncWrite(const std::vector<uint8_t>& framed, Handler handler) = 0;
  virtual void AsyncRead(ReadHandler handler) = 0;
  /// True when there is a goodbye to send (WebSocket close frame, TLS close_notify).
  virtual bool HasGoodbye() const = 0;
  /// True when the pending read must be over before the goodbye starts (TLS shutdown reads).
  virtual bool GoodbyeNeedsIdleReader() const = 0;
  virtual void AsyncGoodbye(Handler handler) = 0;
  /// Why the handshake failed, for people: names the step and, for TLS, the certificate check.
  virtual std::string HandshakeError(error_code ec) const = 0;
};

namespace {

constexpr uint32_t kProtocolVersion = 1;  // Hello.protocol_version (docs/server.md)
constexpr auto kGoodbyeTimeout = std::chrono::seconds(1);

bool IsIpAddress(const std::string& host) {
  error_code ec;
  asio::ip::make_address(host, ec);
  return !ec;
}

/// SNI and certificate checks on a client TLS stream. With `insecure` the context's verify
/// mode is verify_none and nothing is checked; otherwise the chain is checked against the
/// context's trust store and the leaf against `host` (DNS name or IP address, RFC 6125).
/// `reason` receives the first check that failed.
void PrepareTls(asio::ssl::stream<tcp::socket>& stream, const ServerUrl& url, bool insecure,
                std::string* reason) {
  // RFC 6066 §3: SNI carries DNS names only, never address literals.
  if (!IsIpAddress(url.host)) SSL_set_tlsext_host_name(stream.native_handle(), url.host.c_str());
  if (insecure) return;
  stream.set_verify_callback(
      [verifier = asio::ssl::host_name_verification(url.host), host = url.host, reason](
          bool preverified, asio::ssl::verify_context& context) mutable {
        const bool ok = verifier(preverified, context);
        if (!ok && reason->empty()) {
          if (!preverified) {
            const int error = X509_STORE_CTX_get_error(context.native_handle());
            *reason = X509_verify_cert_error_string(error);
          } else {
            *reason = "the certificate is not valid for host '" + host + "'";
          }
        }
        return ok;
      });
}

std::string TlsHandshakeError(const ServerUrl& url, error_code ec, const std::string& reason) {
  std::string message = "TLS handshake with " + url.Authority() + " failed: ";
  if (!reason.empty()) {
    message += "certificate rejected: " + reason +
               " (trust its CA with tls_ca_file / --ca FILE, or skip the check with "
               "tls_insecure / --insecure)";
  } else {
    message += ec.message();
  }
  return message;
}

/// Length-prefixed Envelopes over tcp::socket or ssl::stream<tcp::socket>.
template <class S>
class ByteStream final : public Connection::Stream {
 public:
  static constexpr bool kTls = !std::is_same_v<S, tcp::socket>;

  ByteStream(asio::io_context& ioc, asio::ssl::context* tls, bool insecure)
      : stream_(Make(ioc, tls)), insecure_(insecure) {}

  tcp::socket& socket() override { return beast::get_lowest_layer(stream_); }
  bool IsOpen() const override { return beast::get_lowest_layer(stream_).is_open(); }

  void AsyncHandshake(const ServerUrl& url, Handler handler) override {
    if constexpr (kTls) {
      url_ = url;
      PrepareTls(stream_, url, insecure_, &reason_);
      stream_.async_handshake(asio::ssl::stream_base::client,
                              [this, handler = std::move(handler)](error_code ec) {
                                handshaken_ = !ec;
                                handler(ec);
                              });
    } else {
      asio::post(stream_.get_executor(), [handler = std::move(handler)] { handler({}); });
    }
  }

  void AsyncWrite(const std::vector<uint8_t>& framed, Handler handler) override {
    asio::async_write(stream_, asio::buffer(framed),
                      [handler = std::move(handler)](error_code ec, size_t) { handler(ec); });
  }

  void AsyncRead(ReadHandler handler) override {
    stream_.async_read_some(asio::buffer(buffer_),
                            [this, handler = std::move(handler)](error_code ec, size_t n) {
                              handler(ec, buffer_.data(), n, false);
                            });
  }

  bool HasGoodbye() const override { return kTls && handshaken_; }
  bool GoodbyeNeedsIdleReader() const override { return true; }

  void AsyncGoodbye(Handler handler) override {
    if constexpr (kTls) {
      handshaken_ = false;
      stream_.async_shutdown(std::move(handler));
    } else {
      asio::post(stream_.get_executor(), [handler = std::move(handler)] { handler({}); });
    }
  }

  std::string HandshakeError(error_code ec) const override {
    return TlsHandshakeError(url_, ec, reason_);
  }

 private:
  static S Make(asio::io_context& ioc, asio::ssl::context* tls) {
    if constexpr (kTls) {
      return S(ioc, *tls);
    } else {
      (void)tls;
      return S(ioc);
    }
  }

  S stream_;
  const bool insecure_;
  ServerUrl url_;
  std::string reason_;
  bool handshaken_ = false;
  std::array<uint8_t, 64 * 1024> buffer_{};
};

/// One Envelope per binary WebSocket message, over tcp::socket or ssl::stream<tcp::socket>.
template <class Next>
class WsStream final : public Connection::Stream {
 public:
  static constexpr bool kTls = !std::is_same_v<Next, tcp::socket>;

  WsStream(asio::io_context& ioc, asio::ssl::context* tls, bool insecure, uint32_t max_message)
      : ws_(Make(ioc, tls)), insecure_(insecure) {
    ws_.read_message_max(max_message);
    ws_.binary(true);
    ws_.set_option(websocket::stream_base::decorator([](websocket::request_type& request) {
      request.set(beast::http::field::user_agent, "facecast-client");
    }));
  }

  tcp::socket& socket() override { return beast::get_lowest_layer(ws_); }
  bool IsOpen() const override { return beast::get_lowest_layer(ws_).is_open(); }

  void AsyncHandshake(const ServerUrl& url, Handler handler) override {
    url_ = url;
    if constexpr (kTls) {
      PrepareTls(ws_.next_layer(), url, insecure_, &reason_);
      ws_.next_layer().async_handshake(asio::ssl::stream_base::client,
                                       [this, handler = std::move(handler)](error_code ec) {
                                         if (ec) {
                                           handler(ec);
                                           return;
                                         }
                                         tls_done_ = true;
                                         Upgrade(std::move(handler));
                                       });
    } else {
      Upgrade(std::move(handler));
    }
  }

  void AsyncWrite(const std::vector<uint8_t>& framed, Handler handler) override {
    if (framed.size() < kFrameLengthBytes) {
      asio::post(ws_.get_executor(),
                 [handler = std::move(handler)] { handler(asio::error::invalid_argument); });
      return;
    }
    ws_.async_write(
        asio::buffer(framed.data() + kFrameLengthBytes, framed.size() - kFrameLengthBytes),
        [handler = std::move(handler)](error_code ec, size_t) { handler(ec); });
  }

  void AsyncRead(ReadHandler handler) override {
    buffer_.clear();
    ws_.async_read(buffer_, [this, handler = std::move(handler)](error_code ec, size_t) {
      const auto data = buffer_.data();
      handler(ec, static_cast<const uint8_t*>(data.data()), ec ? 0 : data.size(), true);
      buffer_.clear();
    });
  }

  bool HasGoodbye() const override { return ws_.is_open(); }
  bool GoodbyeNeedsIdleReader() const override { return false; }  // Beast reads the answer

  void AsyncGoodbye(Handler handler) override {
    ws_.async_close(websocket::close_code::normal, std::move(handler));
  }

  std::string HandshakeError(error_code ec) const override {
    if (kTls && !tls_done_) return TlsHandshakeError(url_, ec, reason_);
    return "WebSocket handshake with " + url_.Authority() + url_.path + " failed: " + ec.message();
  }

 private:
  static websocket::stream<Next> Make(asio::io_context& ioc, asio::ssl::context* tls) {
    if constexpr (kTls) {
      return websocket::stream<Next>(ioc, *tls);
    } else {
      (void)tls;
      return websocket::stream<Next>(ioc);
    }
  }

  void Upgrade(Handler handler) {
    ws_.async_handshake(url_.Authority(), url_.path, std::move(handler));
  }

  websocket::stream<Next> ws_;
  const bool insecure_;
  ServerUrl url_;
  std::string reason_;
  bool tls_done_ = false;
  beast::flat_buffer buffer_;
};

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
      stream_ = std::make_unique<ByteStream<tcp::socket>>(ioc_, nullptr, false);
      break;
    case ServerUrl::Scheme::kTls:
      stream_ = std::make_unique<ByteStream<asio::ssl::stream<tcp::socket>>>(ioc_, tls_.get(),
                                                                             options.tls_insecure);
      break;
    case ServerUrl::Scheme::kWs:
      stream_ = std::make_unique<WsStream<tcp::socket>>(ioc_, nullptr, false, max_message_bytes_);
      break;
    case ServerUrl::Scheme::kWss:
      stream_ = std::make_unique<WsStream<asio::ssl::stream<tcp::socket>>>(
          ioc_, tls_.get(), options.tls_insecure, max_message_bytes_);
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
