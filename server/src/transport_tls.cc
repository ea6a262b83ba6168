// TLS: length-prefixed Envelopes over an OpenSSL stream.
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/ssl.hpp>

#include "stream_transport.h"
#include "transport.h"

namespace facecast::server {
namespace {

namespace asio = boost::asio;
using tcp = asio::ip::tcp;

class TlsTransport final : public StreamTransport<asio::ssl::stream<tcp::socket>> {
 public:
  using StreamTransport::StreamTransport;
  const char* name() const override { return "tls"; }
  void AsyncStart(StartHandler handler) override {
    stream_.async_handshake(asio::ssl::stream_base::server, std::move(handler));
  }

 private:
  error_code Normalise(error_code ec) const override {
    // A TLS peer that closes without close_notify is a plain close for our purposes.
    if (ec == asio::ssl::error::stream_truncated) return asio::error::eof;
    return ec;
  }
};

}  // namespace

std::unique_ptr<Transport> MakeTlsTransport(tcp::socket socket, asio::ssl::context& tls) {
  std::string remote = RemoteOf(socket);
  return std::make_unique<TlsTransport>(std::move(remote), std::move(socket), tls);
}

}  // namespace facecast::server
