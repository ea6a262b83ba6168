// Length-prefixed Envelopes over a byte stream: what the client's TCP and TLS streams share
// (internal; stream_tcp.cc, stream_tls.cc).
#pragma once

#include <boost/asio/buffer.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/write.hpp>
#include <boost/beast/core/stream_traits.hpp>

#include <array>
#include <utility>
#include <vector>

#include "stream.h"

namespace facecast::client {

/// `S` is tcp::socket or ssl::stream<tcp::socket>. The handshake completes at once and there
/// is no goodbye; the TLS stream overrides both.
template <class S>
class ByteStream : public Connection::Stream {
 public:
  template <class... Args>
  explicit ByteStream(Args&&... args) : stream_(std::forward<Args>(args)...) {}

  boost::asio::ip::tcp::socket& socket() override {
    return boost::beast::get_lowest_layer(stream_);
  }
  bool IsOpen() const override { return boost::beast::get_lowest_layer(stream_).is_open(); }

  void AsyncHandshake(const ServerUrl& /*url*/, Handler handler) override { Post(handler); }

  void AsyncWrite(const std::vector<uint8_t>& framed, Handler handler) override {
    boost::asio::async_write(
        stream_, boost::asio::buffer(framed),
        [handler = std::move(handler)](error_code ec, size_t) { handler(ec); });
  }

  void AsyncRead(ReadHandler handler) override {
    stream_.async_read_some(boost::asio::buffer(buffer_),
                            [this, handler = std::move(handler)](error_code ec, size_t n) {
                              handler(ec, buffer_.data(), n, false);
                            });
  }

  bool HasGoodbye() const override { return false; }
  bool GoodbyeNeedsIdleReader() const override { return true; }
  void AsyncGoodbye(Handler handler) override { Post(handler); }
  std::string HandshakeError(error_code ec) const override { return ec.message(); }

 protected:
  /// Calls `handler({})` from the io_context.
  void Post(Handler& handler) {
    boost::asio::post(stream_.get_executor(), [handler = std::move(handler)] { handler({}); });
  }

  S stream_;

 private:
  std::array<uint8_t, 64 * 1024> buffer_{};
};

}  // namespace facecast::client
