// The client's plain TCP stream.
#include <boost/asio/ip/tcp.hpp>

#include "byte_stream.h"
#include "stream.h"

namespace facecast::client {

std::unique_ptr<Connection::Stream> MakeTcpStream(boost::asio::io_context& ioc) {
  return std::make_unique<ByteStream<boost::asio::ip::tcp::socket>>(ioc);
}

}  // namespace facecast::client
