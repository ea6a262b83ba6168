// The client's TLS stream, and the TLS checks it shares with the WebSocket-over-TLS stream.
#include <openssl/ssl.h>
#include <openssl/x509_vfy.h>
#include <boost/asio/ip/address.hpp>
#include <boost/asio/ssl.hpp>

#include "byte_stream.h"
#include "stream.h"
#include "tls_checks.h"

namespace facecast::client {
namespace {

namespace asio = boost::asio;
using tcp = asio::ip::tcp;
using boost::system::error_code;

bool IsIpAddress(const std::string& host) {
  error_code ec;
  asio::ip::make_address(host, ec);
  return !ec;
}

class TlsStream final : public ByteStream<asio::ssl::stream<tcp::socket>> {
 public:
  TlsStream(asio::io_context& ioc, asio::ssl::context& tls, bool insecure)
      : ByteStream(ioc, tls), insecure_(insecure) {}

  void AsyncHandshake(const ServerUrl& url, Handler handler) override {
    url_ = url;
    PrepareTls(stream_, url, insecure_, &reason_);
    stream_.async_handshake(asio::ssl::stream_base::client,
                            [this, handler = std::move(handler)](error_code ec) {
                              handshaken_ = !ec;
                              handler(ec);
                            });
  }

  bool HasGoodbye() const override { return handshaken_; }

  void AsyncGoodbye(Handler handler) override {
    handshaken_ = false;
    stream_.async_shutdown(std::move(handler));
  }

  std::string HandshakeError(error_code ec) const override {
    return TlsHandshakeError(url_, ec, reason_);
  }

 private:
  const bool insecure_;
  ServerUrl url_;
  std::string reason_;
  bool handshaken_ = false;
};

}  // namespace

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

std::unique_ptr<Connection::Stream> MakeTlsStream(asio::io_context& ioc, asio::ssl::context& tls,
                                                  bool insecure) {
  return std::make_unique<TlsStream>(ioc, tls, insecure);
}

}  // namespace facecast::client
