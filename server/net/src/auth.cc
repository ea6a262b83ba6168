#include "facecast/net/auth.h"

#include <openssl/crypto.h>
#include <openssl/evp.h>
#include <openssl/hmac.h>

#include <array>
#include <charconv>
#include <chrono>

namespace facecast::net {
namespace {

constexpr char kAlphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-_";

int DecodeChar(char c) {
  if (c >= 'A' && c <= 'Z') return c - 'A';
  if (c >= 'a' && c <= 'z') return c - 'a' + 26;
  if (c >= '0' && c <= '9') return c - '0' + 52;
  if (c == '-') return 62;
  if (c == '_') return 63;
  return -1;
}

bool HmacSha256(std::string_view secret, std::string_view data, std::array<uint8_t, 32>* out) {
  unsigned int length = 0;
  const unsigned char* result =
      HMAC(EVP_sha256(), secret.data(), static_cast<int>(secret.size()),
           reinterpret_cast<const unsigned char*>(data.data()), data.size(), out->data(), &length);
  return result != nullptr && length == out->size();
}

}  // namespace

Status ValidateRoomName(std::string_view room) {
  if (room.empty()) return InvalidArgument("room name is empty");
  if (room.size() > kMaxRoomNameBytes)
    return InvalidArgument("room name longer than " + std::to_string(kMaxRoomNameBytes) + " bytes");
  for (char c : room) {
    const bool ok = (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') ||
                    c == '.' || c == '_' || c == '-';
    if (!ok) return InvalidArgument("room name may only hold [A-Za-z0-9._-]");
  }
  return Status::Ok();
}

std::string_view RoleName(proto::Role role) {
  switch (role) {
    case proto::ROLE_PUBLISH:
      return "publish";
    case proto::ROLE_SUBSCRIBE:
      return "subscribe";
    default:
      return "";
  }
}

Result<proto::Role> ParseRole(std::string_view name) {
  if (name == "publish") return proto::ROLE_PUBLISH;
  if (name == "subscribe") return proto::ROLE_SUBSCRIBE;
  return InvalidArgument("role '" + std::string(name) + "' is not publish or subscribe");
}

std::string Base64UrlEncode(std::string_view bytes) {
  std::string out;
  out.reserve((bytes.size() * 4 + 2) / 3);
  size_t i = 0;
  for (; i + 3 <= bytes.size(); i += 3) {
    const uint32_t v = (static_cast<uint8_t>(bytes[i]) << 16) |
                       (static_cast<uint8_t>(bytes[i + 1]) << 8) |
                       static_cast<uint8_t>(bytes[i + 2]);
    out += kAlphabet[(v >> 18) & 63];
    out += kAlphabet[(v >> 12) & 63];
    out += kAlphabet[(v >> 6) & 63];
    out += kAlphabet[v & 63];
  }
  const size_t rest = bytes.size() - i;
  if (rest == 1) {
    const uint32_t v = static_cast<uint8_t>(bytes[i]) << 16;
    out += kAlphabet[(v >> 18) & 63];
    out += kAlphabet[(v >> 12) & 63];
  } else if (rest == 2) {
    const uint32_t v =
        (static_cast<uint8_t>(bytes[i]) << 16) | (static_cast<uint8_t>(bytes[i + 1]) << 8);
    out += kAlphabet[(v >> 18) & 63];
    out += kAlphabet[(v >> 12) & 63];
    out += kAlphabet[(v >> 6) & 63];
  }
  return out;
}

bool Base64UrlDecode(std::string_view text, std::string* out) {
  out->clear();
  if (text.size() % 4 == 1) return false;
  uint32_t acc = 0;
  int bits = 0;
  for (char c : text) {
    const int v = DecodeChar(c);
    if (v < 0) return false;
    acc = (acc << 6) | static_cast<uint32_t>(v);
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      out->push_back(static_cast<char>((acc >> bits) & 0xff));
    }
  }
  // Leftover bits must be zero (canonical encoding only).
  return (acc & ((1u << bits) - 1)) == 0;
}

int64_t UnixNow() {
  return std::chrono::duration_cast<std::chrono::seconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

Result<std::string> MintToken(const TokenClaims& claims, std::string_view secret) {
  FACECAST_RETURN_IF_ERROR(ValidateRoomName(claims.room));
  const std::string_view role = RoleName(claims.role);
  if (role.empty()) return InvalidArgument("token role must be publish or subscribe");
  if (secret.size() < kMinSecretBytes)
    return InvalidArgument("secret shorter than " + std::to_string(kMinSecretBytes) + " bytes");
  const std::string payload =
      claims.room + "|" + std::string(role) + "|" + std::to_string(claims.expiry_unix);
  std::array<uint8_t, 32> mac{};
  if (!HmacSha256(secret, payload, &mac)) return Internal("OpenSSL HMAC-SHA256 failed");
  return Base64UrlEncode(payload) + "." +
         Base64UrlEncode(std::string_view(reinterpret_cast<const char*>(mac.data()), mac.size()));
}

TokenCheck VerifyToken(std::string_view token, std::string_view secret, int64_t now_unix) {
  TokenCheck check;
  auto fail = [&check](TokenError error, std::string message) {
    check.error = error;
    check.message = std::move(message);
    check.claims = {};
    return check;
  };
  if (token.empty()) return fail(TokenError::kMissing, "no token given");
  if (token.size() > kMaxTokenBytes)
    return fail(TokenError::kMalformed,
                "token longer than " + std::to_string(kMaxTokenBytes) + " bytes");
  const size_t dot = token.find('.');
  if (dot == std::string_view::npos || token.find('.', dot + 1) != std::string_view::npos)
    return fail(TokenError::kMalformed, "token is not payload.signature");
  std::string payload, signature;
  if (!Base64UrlDecode(token.substr(0, dot), &payload) ||
      !Base64UrlDecode(token.substr(dot + 1), &signature))
    return fail(TokenError::kMalformed, "token is not base64url");
  std::array<uint8_t, 32> mac{};
  if (secret.empty() || !HmacSha256(secret, payload, &mac))
    return fail(TokenError::kForged, "server has no usable secret");
  if (signature.size() != mac.size() ||
      CRYPTO_memcmp(signature.data(), mac.data(), mac.size()) != 0)
    return fail(TokenError::kForged,
                "token signature does not match (forged, altered or signed with another secret)");

  // Signed by us: now the payload can be trusted to be well formed, but check anyway.
  const size_t bar2 = payload.rfind('|');
  const size_t bar1 =
      bar2 == std::string::npos || bar2 == 0 ? std::string::npos : payload.rfind('|', bar2 - 1);
  if (bar1 == std::string::npos) return fail(TokenError::kMalformed, "token payload malformed");
  TokenClaims claims;
  claims.room = payload.substr(0, bar1);
  Result<proto::Role> role = ParseRole(std::string_view(payload).substr(bar1 + 1, bar2 - bar1 - 1));
  if (!role.ok() || !ValidateRoomName(claims.room).ok())
    return fail(TokenError::kMalformed, "token payload malformed");
  claims.role = *role;
  const char* first = payload.data() + bar2 + 1;
  const char* last = payload.data() + payload.size();
  auto [ptr, ec] = std::from_chars(first, last, claims.expiry_unix);
  if (ec != std::errc() || ptr != last || first == last)
    return fail(TokenError::kMalformed, "token expiry malformed");
  if (claims.expiry_unix < now_unix)
    return fail(TokenError::kExpired, "token expired at " + std::to_string(claims.expiry_unix) +
                                          " (now " + std::to_string(now_unix) + ")");
  check.claims = std::move(claims);
  return check;
}

}  // namespace facecast::net
