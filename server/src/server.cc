#include "facecast/server/server.h"

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/ssl/context.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>

#include <mutex>
#include <optional>
#include <thread>
#include <vector>

#include "facecast/net/address.h"
#include "log.h"
#include "room.h"
#include "session.h"
#include "transport.h"

namespace facecast::server {
namespace {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
using tcp = asio::ip::tcp;
using boost::system::error_code;

/// GET /metrics over HTTP/1.1, one request per connection.
class HttpSession : public std::enable_shared_from_this<HttpSession> {
 public:
  HttpSession(tcp::socket socket, ServerState* state) : stream_(std::move(socket)), state_(state) {}

  void Start() {
    parser_.emplace();
    parser_->header_limit(8 * 1024);
    stream_.expires_after(std::chrono::seconds(10));
    http::async_read(stream_, buffer_, *parser_,
                     [self = shared_from_this()](error_code ec, size_t) { self->OnRead(ec); });
  }

 private:
  void OnRead(error_code ec) {
    if (ec) {
      stream_.socket().close(ec);
      return;
    }
    const auto& request = parser_->get();
    response_.version(request.version());
    response_.keep_alive(false);
    response_.set(http::field::server, "facecast-server");
    const std::string_view target(request.target().data(), request.target().size());
    const std::string_view path = target.substr(0, target.find('?'));
    if (request.method() != http::verb::get && request.method() != http::verb::head) {
      response_.result(http::status::method_not_allowed);
      response_.set(http::field::allow, "GET, HEAD");
      response_.set(http::field::content_type, "text/plain; charset=utf-8");
      response_.body() = "method not allowed\n";
    } else if (path == "/metrics") {
      response_.result(http::status::ok);
      response_.set(http::field::content_type, "text/plain; version=0.0.4; charset=utf-8");
      response_.body() = state_->metrics.Render();
    } else {
      response_.result(http::status::not_found);
      response_.set(http::field::content_type, "text/plain; charset=utf-8");
      response_.body() = "not found; metrics are at /metrics\n";
    }
    response_.prepare_payload();
    if (request.method() == http::verb::head) response_.body().clear();
    http::async_write(stream_, response_, [self = shared_from_this()](error_code e, size_t) {
      self->stream_.socket().shutdown(tcp::socket::shutdown_send, e);
    });
  }

  beast::tcp_stream stream_;
  ServerState* state_;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::empty_body>> parser_;
  http::response<http::string_body> response_;
};

enum class ListenerKind { kStream, kWebSocket, kMetrics };

}  // namespace

struct Server::Impl {
  explicit Impl(const ServerOptions& o)
      : options(o),
        state(std::make_unique<ServerState>(o)),
        ioc(o.threads),
        acceptor_strand(asio::make_strand(ioc)) {}

  Status Bind(const std::string& address, ListenerKind kind, uint16_t* port);
  void Accept(tcp::acceptor* acceptor, ListenerKind kind);
  void OnAccepted(tcp::socket socket, ListenerKind kind);

  ServerOptions options;
  std::unique_ptr<ServerState> state;
  std::optional<asio::ssl::context> tls;
  asio::io_context ioc;
  asio::strand<asio::io_context::executor_type> acceptor_strand;
  struct Listener {
    std::unique_ptr<tcp::acceptor> acceptor;
    std::unique_ptr<asio::steady_timer> retry;
    ListenerKind kind;
  };
  std::vector<Listener> listeners;
  std::vector<std::thread> threads;
  uint16_t port = 0;
  uint16_t metrics_port = 0;
  uint16_t ws_port = 0;
  std::mutex mutex;
  bool started = false;
  bool stopped = false;
};

Status Server::Impl::Bind(const std::string& address, ListenerKind kind, uint16_t* bound_port) {
  Result<net::HostPort> hp = net::ParseHostPort(address, net::PortZero::kAllowed);
  if (!hp.ok()) return hp.status();
  error_code ec;
  tcp::resolver resolver(ioc);
  auto results = resolver.resolve(hp->host, std::to_string(hp->port),
                                  tcp::resolver::passive | tcp::resolver::numeric_service, ec);
  if (ec || results.empty()) return IoError("cannot resolve " + address + ": " + ec.message());
  const tcp::endpoint endpoint = results.begin()->endpoint();
  auto acceptor = std::make_unique<tcp::acceptor>(acceptor_strand);
  acceptor->open(endpoint.protocol(), ec);
  if (!ec) acceptor->set_option(asio::socket_base::reuse_address(true), ec);
  if (!ec) acceptor->bind(endpoint, ec);
  if (!ec) acceptor->listen(asio::socket_base::max_listen_connections, ec);
  if (ec) return IoError("cannot listen on " + address + ": " + ec.message());
  *bound_port = acceptor->local_endpoint(ec).port();
  Listener listener;
  listener.acceptor = std::move(acceptor);
  listener.retry = std::make_unique<asio::steady_timer>(acceptor_strand);
  listener.kind = kind;
  listeners.push_back(std::move(listener));
  return Status::Ok();
}

void Server::Impl::Accept(tcp::acceptor* acceptor, ListenerKind kind) {
  acceptor->async_accept(
      asio::make_strand(ioc), [this, acceptor, kind](error_code ec, tcp::socket socket) {
        if (ec == asio::error::operation_aborted || !acceptor->is_open() || state->stopping) return;
        if (ec) {
          // Out of descriptors or similar: back off instead of spinning.
          Log(LogLevel::kWarn, "accept_failed", {{"error", ec.message()}});
          for (Listener& l : listeners) {
            if (l.acceptor.get() != acceptor) continue;
            l.retry->expires_after(std::chrono::milliseconds(100));
            l.retry->async_wait([this, acceptor, kind](error_code e) {
              if (!e && acceptor->is_open()) Accept(acceptor, kind);
            });
          }
          return;
        }
        OnAccepted(std::move(socket), kind);
        Accept(acceptor, kind);
      });
}

void Server::Impl::OnAccepted(tcp::socket socket, ListenerKind kind) {
  error_code ec;
  if (kind == ListenerKind::kMetrics) {
    std::make_shared<HttpSession>(std::move(socket), state.get())->Start();
    return;
  }
  state->metrics.connections_accepted.fetch_add(1, std::memory_order_relaxed);
  socket.set_option(tcp::no_delay(true), ec);
  if (options.socket_send_buffer_bytes > 0)
    socket.set_option(asio::socket_base::send_buffer_size(options.socket_send_buffer_bytes), ec);
  socket.set_option(asio::socket_base::keep_alive(true), ec);
  std::unique_ptr<Transport> transport;
  if (kind == ListenerKind::kWebSocket) {
    transport =
        tls ? MakeWssTransport(std::move(socket), *tls) : MakeWsTransport(std::move(socket));
  } else {
    transport =
        tls ? MakeTlsTransport(std::move(socket), *tls) : MakeTcpTransport(std::move(socket));
  }
  std::make_shared<Session>(state.get(), std::move(transport))->Start();
}

Result<std::unique_ptr<Server>> Server::Create(const ServerOptions& options) {
  FACECAST_RETURN_IF_ERROR(options.Validate());
  SetLogLevel(ParseLogLevel(options.log_level));
  auto impl = std::make_unique<Impl>(options);
  if (!options.tls_cert_file.empty()) {
    impl->tls.emplace(asio::ssl::context::tls_server);
    error_code ec;
    impl->tls->set_options(asio::ssl::context::default_workarounds | asio::ssl::context::no_sslv2 |
                               asio::ssl::context::no_sslv3 | asio::ssl::context::no_tlsv1 |
                               asio::ssl::context::no_tlsv1_1 | asio::ssl::context::single_dh_use,
                           ec);
    impl->tls->use_certificate_chain_file(options.tls_cert_file, ec);
    if (ec)
      return InvalidArgument("cannot load TLS certificate " + options.tls_cert_file + ": " +
                             ec.message());
    impl->tls->use_private_key_file(options.tls_key_file, asio::ssl::context::pem, ec);
    if (ec)
      return InvalidArgument("cannot load TLS key " + options.tls_key_file + ": " + ec.message());
  }
  return std::unique_ptr<Server>(new Server(std::move(impl)));
}

Server::Server(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

Server::~Server() { Stop(); }

Status Server::Start() {
  Impl& d = *impl_;
  std::lock_guard<std::mutex> lock(d.mutex);
  if (d.started) return InvalidArgument("server already started");
  FACECAST_RETURN_IF_ERROR(d.Bind(d.options.listen, ListenerKind::kStream, &d.port));
  if (!d.options.ws_listen.empty())
    FACECAST_RETURN_IF_ERROR(d.Bind(d.options.ws_listen, ListenerKind::kWebSocket, &d.ws_port));
  if (!d.options.metrics_listen.empty())
    FACECAST_RETURN_IF_ERROR(
        d.Bind(d.options.metrics_listen, ListenerKind::kMetrics, &d.metrics_port));
  for (Impl::Listener& l : d.listeners) {
    tcp::acceptor* acceptor = l.acceptor.get();
    const ListenerKind kind = l.kind;
    asio::post(d.acceptor_strand, [&d, acceptor, kind] { d.Accept(acceptor, kind); });
  }
  d.started = true;
  for (int i = 0; i < d.options.threads; ++i) {
    d.threads.emplace_back([&d] {
      for (;;) {
        try {
          d.ioc.run();
          return;
        } catch (const std::exception& e) {
          // Handlers do not throw by design; a bad_alloc must not take the process down.
          Log(LogLevel::kError, "io_exception", {{"what", e.what()}});
        }
      }
    });
  }
  Log(LogLevel::kInfo, "listening",
      {{"port", std::to_string(d.port)},
       {"metrics_port", std::to_string(d.metrics_port)},
       {"ws_port", std::to_string(d.ws_port)},
       {"tls", d.tls ? "true" : "false"},
       {"threads", std::to_string(d.options.threads)}});
  return Status::Ok();
}

void Server::Stop() {
  Impl& d = *impl_;
  {
    std::lock_guard<std::mutex> lock(d.mutex);
    if (!d.started || d.stopped) return;
    d.stopped = true;
  }
  d.state->stopping = true;
  asio::post(d.acceptor_strand, [&d] {
    for (Impl::Listener& l : d.listeners) {
      error_code ec;
      l.acceptor->close(ec);
      l.retry->cancel();
    }
  });
  for (const std::shared_ptr<Session>& session : d.state->Sessions()) session->Shutdown();
  const auto deadline = Clock::now() + std::chrono::milliseconds(d.options.shutdown_grace_ms + 500);
  while (d.state->SessionCount() > 0 && Clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  d.ioc.stop();
  for (std::thread& t : d.threads) t.join();
  d.threads.clear();
  d.state->ClearRooms();
  Log(LogLevel::kInfo, "stopped", {{"connections_left", std::to_string(d.state->SessionCount())}});
}

uint16_t Server::port() const { return impl_->port; }
uint16_t Server::metrics_port() const { return impl_->metrics_port; }
uint16_t Server::ws_port() const { return impl_->ws_port; }
bool Server::tls() const { return impl_->tls.has_value(); }
std::string Server::MetricsText() const { return impl_->state->metrics.Render(); }

}  // namespace facecast::server
