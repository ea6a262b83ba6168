// SNI and certificate checks of the client's TLS streams (internal; stream_tls.cc).
#pragma once

#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/ssl/stream.hpp>

#include <string>

#include "connection.h"

namespace facecast::client {

/// SNI and certificate checks on a client TLS stream. With `insecure` the context's verify
/// mode is verify_none and nothing is checked; otherwise the chain is checked against the
/// context's trust store and the leaf against `host` (DNS name or IP address, RFC 6125).
/// `reason` receives the first check that failed.
void PrepareTls(boost::asio::ssl::stream<boost::asio::ip::tcp::socket>& stream,
                const ServerUrl& url, bool insecure, std::string* reason);

}  // namespace facecast::client
