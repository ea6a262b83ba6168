// Plain TCP: length-prefixed Envelopes over the socket.
#include <boost/asio/ip/tcp.hpp>

#include "stream_transport.h"
#include "transport.h"

namespace facecast::server {
namespace {

using tcp = boost::asio::ip::tcp;

class TcpTransport final : public StreamTransport<tcp::socket> {
 public:
  using StreamTransport::StreamTransport;
  const char* name() const override { return "tcp"; }
  void ShutdownSend(WriteHandler done) override {
    error_code ec;
    stream_.shutdown(tcp::socket::shutdown_send, ec);
    Done(std::move(done), ec);
  }
};

}  // namespace

std::string RemoteOf(const tcp::socket& socket) {
  boost::system::error_code ec;
  const tcp::endpoint ep = socket.remote_endpoint(ec);
  if (ec) return "unknown";
  return ep.address().to_string() + ":" + std::to_string(ep.port());
}

std::unique_ptr<Transport> MakeTcpTransport(tcp::socket socket) {
  std::string remote = RemoteOf(socket);
  return std::make_unique<TcpTransport>(std::move(remote), std::move(socket));
}

}  // namespace facecast::server
