// Room-scoped, expiring access tokens: minted by `facecast token` (tools), checked by the
// server's handshake. Part of facecast::net, which the server and the client both link.
//
// A token is base64url(payload) "." base64url(HMAC-SHA256(secret, payload)) without padding,
// where payload = room "|" role "|" expiry, role is "publish" or "subscribe" and expiry is
// the last valid second as a decimal Unix time. The signature is checked in constant time
// (OpenSSL CRYPTO_memcmp) before the payload is interpreted.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

#include "facecast/model/status.h"
#include "facecast/proto/stream.pb.h"

namespace facecast::net {

/// Shortest accepted secret (bytes). HMAC-SHA256 keys shorter than this are guessable.
constexpr size_t kMinSecretBytes = 16;
/// Longest token the server looks at (bytes); longer ones are refused unparsed.
constexpr size_t kMaxTokenBytes = 1024;
/// Longest room name (bytes).
constexpr size_t kMaxRoomNameBytes = 128;

/// Room names are 1..128 characters from [A-Za-z0-9._-].
Status ValidateRoomName(std::string_view room);
/// The token's spelling of a role: "publish", "subscribe"; "" for anything else.
std::string_view RoleName(proto::Role role);
/// Parses "publish" / "subscribe"; kInvalidArgument otherwise.
Result<proto::Role> ParseRole(std::string_view name);

/// What a valid token grants.
struct TokenClaims {
  std::string room;
  proto::Role role = proto::ROLE_UNSPECIFIED;
  int64_t expiry_unix = 0;  ///< last second at which the token is accepted
};

/// Why a token was refused.
enum class TokenError {
  kNone,
  kMissing,    ///< empty token
  kMalformed,  ///< not two base64url parts, bad payload, too long
  kForged,     ///< signature does not match (forged, altered or another secret)
  kExpired,    ///< valid signature, expiry in the past
};

/// Outcome of VerifyToken: error kNone and the claims, or the error and a message for people.
struct TokenCheck {
  TokenError error = TokenError::kNone;
  std::string message;
  TokenClaims claims;
  bool ok() const { return error == TokenError::kNone; }
};

/// Mints a token. Fails on an invalid room, an unspecified role or a secret shorter than
/// kMinSecretBytes.
Result<std::string> MintToken(const TokenClaims& claims, std::string_view secret);
/// Verifies signature first, then payload and expiry against `now_unix`.
TokenCheck VerifyToken(std::string_view token, std::string_view secret, int64_t now_unix);

/// Base64url without padding (RFC 4648 §5).
std::string Base64UrlEncode(std::string_view bytes);
/// Strict decoding: only the url alphabet, no padding, no trailing bits; false on error.
bool Base64UrlDecode(std::string_view text, std::string* out);

/// Current Unix time in seconds (system clock).
int64_t UnixNow();

}  // namespace facecast::net
