#include "transport.h"

#include <boost/asio/post.hpp>
#include <boost/asio/read.hpp>
#include <boost/asio/ssl.hpp>
#include <boost/asio/write.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/ssl.hpp>
#include <boost/beast/websocket.hpp>
#include <boost/beast/websocket/ssl.hpp>

#include <array>
#include <cstring>
#include <type_traits>

#include "facecast/codec/framing.h"

namespace facecast::server {
namespace {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace websocket = beast::websocket;
using tcp = asio::ip::tcp;
using boost::system::error_code;

std::string RemoteOf(const tcp::socket& socket) {
  error_code ec;
  const tcp::endpoint ep = socket.remote_endpoint(ec);
  if (ec) return "unknown";
  return ep.address().to_string() + ":" + std::to_string(ep.port());
}

void PutLength(uint8_t* p, size_t n) {
  p[0] = static_cast<uint8_t>(n >> 24);
  p[1] = static_cast<uint8_t>(n >> 16);
  p[2] = static_cast<uint8_t>(n >> 8);
  p[3] = static_cast<uint8_t>(n);
}

/// Length-prefixed Envelopes over a byte stream: tcp::socket or ssl::stream<tcp::socket>.
template <class Stream>
class StreamTransport final : public Transport {
 public:
  static constexpr bool kTls = !std::is_same_v<Stream, tcp::socket>;

  template <class... Args>
  StreamTransport(std::string remote, Args&&... args)
      : remote_(std::move(remote)), stream_(std::forward<Args>(args)...) {}

  asio::any_io_executor executor() override { return stream_.get_executor(); }
  std::string remote() const override { return remote_; }
  const char* name() const override { return kTls ? "tls" : "tcp"; }

  void AsyncStart(StartHandler handler) override {
    if constexpr (kTls) {
      stream_.async_handshake(asio::ssl::stream_base::server, std::move(handler));
    } else {
      asio::post(stream_.get_executor(), [handler = std::move(handler)] { handler({}); });
    }
  }

  void AsyncRead(uint32_t max_bytes, ReadHandler handler) override {
    asio::async_read(
        stream_, asio::buffer(prefix_),
        [this, max_bytes, handler = std::move(handler)](error_code ec, size_t n) mutable {
          if (ec) {
            handler(Normalise(ec), n == 0 ? std::vector<uint8_t>() : std::vector<uint8_t>(1));
            return;
          }
          Result<uint32_t> length = ReadFrameLength(prefix_.data(), max_bytes);
          if (!length.ok()) {
            handler(asio::error::message_size, {});
            return;
          }
          // The length is bounded by max_bytes before anything is allocated.
          rx_.resize(kFrameLengthBytes + *length);
          std::memcpy(rx_.data(), prefix_.data(), kFrameLengthBytes);
          asio::async_read(stream_, asio::buffer(rx_.data() + kFrameLengthBytes, *length),
                           [this, handler = std::move(handler)](error_code ec2, size_t) mutable {
                             if (ec2) {
                               handler(Normalise(ec2), std::vector<uint8_t>(1));
                               return;
                             }
                             handler({}, std::move(rx_));
                           });
        });
  }

  void AsyncWrite(const SharedBuffer& framed, WriteHandler handler) override {
    asio::async_write(
        stream_, asio::buffer(*framed),
        [framed, handler = std::move(handler)](error_code ec, size_t) { handler(ec); });
  }

  void AsyncDiscard(WriteHandler handler) override {
    stream_.async_read_some(asio::buffer(scratch_),
                            [handler = std::move(handler)](error_code ec, size_t) { handler(ec); });
  }

  void ShutdownSend(WriteHandler done) override {
    error_code ec;
    if constexpr (!kTls) stream_.shutdown(tcp::socket::shutdown_send, ec);
    asio::post(stream_.get_executor(), [done = std::move(done), ec] { done(ec); });
  }

  void Close() override {
    error_code ec;
    stream_.lowest_layer().close(ec);
  }

 private:
  static error_code Normalise(error_code ec) {
    // A TLS peer that closes without close_notify is a plain close for our purposes.
    if (ec == asio::ssl::error::stream_truncated) return asio::error::eof;
    return ec;
  }

  std::string remote_;
  Stream stream_;
  std::array<uint8_t, kFrameLengthBytes> prefix_{};
  std::vector<uint8_t> rx_;
  std::array<uint8_t, 4096> scratch_{};
};

/// One Envelope per binary WebSocket message: websocket::stream over beast::tcp_stream or
/// beast::ssl_stream<beast::tcp_stream>.
template <class NextLayer>
class WsTransport final : public Transport {
 public:
  static constexpr bool kTls = !std::is_same_v<NextLayer, beast::tcp_stream>;

  template <class... Args>
  WsTransport(std::string remote, Args&&... args)
      : remote_(std::move(remote)), ws_(std::forward<Args>(args)...) {}

  asio::any_io_executor executor() override { return ws_.get_executor(); }
  std::string remote() const override { return remote_; }
  const char* name() const override { return kTls ? "wss" : "ws"; }

  void AsyncStart(StartHandler handler) override {
    if constexpr (kTls) {
      ws_.next_layer().async_handshake(asio::ssl::stream_base::server,
                                       [this, handler = std::move(handler)](error_code ec) mutable {
                                         if (ec) {
                                           handler(ec);
                                           return;
                                         }
                                         Accept(std::move(handler));
                                       });
    } else {
      Accept(std::move(handler));
    }
  }

  void AsyncRead(uint32_t max_bytes, ReadHandler handler) override {
    ws_.read_message_max(max_bytes);
    buffer_.clear();
    ws_.async_read(buffer_, [this, handler = std::move(handler)](error_code ec, size_t n) {
      if (ec) {
        if (ec == websocket::error::message_too_big) {
          handler(asio::error::message_size, {});
        } else if (ec == websocket::error::closed) {
          handler(asio::error::eof, {});
        } else {
          handler(ec, {});
        }
        return;
      }
      std::vector<uint8_t> framed(kFrameLengthBytes + n);
      PutLength(framed.data(), n);
      asio::buffer_copy(asio::buffer(framed.data() + kFrameLengthBytes, n), buffer_.data());
      buffer_.clear();
      handler({}, std::move(framed));
    });
  }

  void AsyncWrite(const SharedBuffer& framed, WriteHandler handler) override {
    ws_.async_write(
        asio::buffer(framed->data() + kFrameLengthBytes, framed->size() - kFrameLengthBytes),
        [framed, handler = std::move(handler)](error_code ec, size_t) { handler(ec); });
  }

  void AsyncDiscard(WriteHandler handler) override {
    buffer_.clear();
    ws_.async_read(buffer_, [this, handler = std::move(handler)](error_code ec, size_t) {
      buffer_.clear();
      handler(ec);
    });
  }

  void ShutdownSend(WriteHandler done) override {
    ws_.async_close(websocket::close_code::normal, std::move(done));
  }

  void Close() override {
    error_code ec;
    beast::get_lowest_layer(ws_).socket().close(ec);
  }

 private:
  void Accept(StartHandler handler) {
    ws_.set_option(websocket::stream_base::timeout::suggested(beast::role_type::server));
    ws_.set_option(websocket::stream_base::decorator([](websocket::response_type& res) {
      res.set(beast::http::field::server, "facecast-server");
    }));
    ws_.binary(true);
    ws_.async_accept(std::move(handler));
  }

  std::string remote_;
  websocket::stream<NextLayer> ws_;
  beast::flat_buffer buffer_;
};

}  // namespace

std::unique_ptr<Transport> MakeTcpTransport(tcp::socket socket) {
  std::string remote = RemoteOf(socket);
  return std::make_unique<StreamTransport<tcp::socket>>(std::move(remote), std::move(socket));
}

std::unique_ptr<Transport> MakeTlsTransport(tcp::socket socket, asio::ssl::context& tls) {
  std::string remote = RemoteOf(socket);
  return std::make_unique<StreamTransport<asio::ssl::stream<tcp::socket>>>(std::move(remote),
                                                                           std::move(socket), tls);
}

std::unique_ptr<Transport> MakeWsTransport(tcp::socket socket) {
  std::string remote = RemoteOf(socket);
  return std::make_unique<WsTransport<beast::tcp_stream>>(std::move(remote), std::move(socket));
}

std::unique_ptr<Transport> MakeWssTransport(tcp::socket socket, asio::ssl::context& tls) {
  std::string remote = RemoteOf(socket);
  return std::make_unique<WsTransport<beast::ssl_stream<beast::tcp_stream>>>(
      std::move(remote), std::move(socket), tls);
}

}  // namespace facecast::server
