// Length-prefixed Envelopes over a byte stream, the part of the TCP and TLS transports that
// is the same for both (transport_tcp.cc, transport_tls.cc supply the rest). Internal.
#pragma once

#include <boost/asio/buffer.hpp>
#include <boost/asio/error.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/read.hpp>
#include <boost/asio/write.hpp>

#include <array>
#include <cstring>
#include <string>
#include <utility>
#include <vector>

#include "facecast/codec/framing.h"
#include "transport.h"

namespace facecast::server {

/// `Stream` is tcp::socket or ssl::stream<tcp::socket>. AsyncStart completes at once and
/// ShutdownSend does nothing but call back; transports override what they do differently.
template <class Stream>
class StreamTransport : public Transport {
 public:
  using error_code = boost::system::error_code;

  template <class... Args>
  StreamTransport(std::string remote, Args&&... args)
      : remote_(std::move(remote)), stream_(std::forward<Args>(args)...) {}

  boost::asio::any_io_executor executor() override { return stream_.get_executor(); }
  std::string remote() const override { return remote_; }

  void AsyncStart(StartHandler handler) override {
    boost::asio::post(stream_.get_executor(), [handler = std::move(handler)] { handler({}); });
  }

  void AsyncRead(uint32_t max_bytes, ReadHandler handler) override {
    namespace asio = boost::asio;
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
    boost::asio::async_write(
        stream_, boost::asio::buffer(*framed),
        [framed, handler = std::move(handler)](error_code ec, size_t) { handler(ec); });
  }

  void AsyncDiscard(WriteHandler handler) override {
    stream_.async_read_some(boost::asio::buffer(scratch_),
                            [handler = std::move(handler)](error_code ec, size_t) { handler(ec); });
  }

  void ShutdownSend(WriteHandler done) override { Done(std::move(done), {}); }

  void Close() override {
    error_code ec;
    stream_.lowest_layer().close(ec);
  }

 protected:
  /// Calls `done(ec)` from the executor.
  void Done(WriteHandler done, error_code ec) {
    boost::asio::post(stream_.get_executor(), [done = std::move(done), ec] { done(ec); });
  }
  /// A read error as the session should see it.
  virtual error_code Normalise(error_code ec) const { return ec; }

  std::string remote_;
  Stream stream_;

 private:
  std::array<uint8_t, kFrameLengthBytes> prefix_{};
  std::vector<uint8_t> rx_;
  std::array<uint8_t, 4096> scratch_{};
};

}  // namespace facecast::server
