// libFuzzer target: the server's handshake reader (server/src/handshake.h), as a TCP peer
// reaches it: length prefixes bounded by the control-message limit, Envelope parse, Hello
// (protocol version) and Join (room name, role, token HMAC-SHA256 against a fixed test
// secret at a fixed time). The first input byte picks the policy: bit 0 = anonymous (no token
// check), bit 1 = the default 64 KiB control limit (else 256 bytes). The rest is the stream.
// FACECAST_FUZZ_SECRET and FACECAST_FUZZ_NOW come from tests/fuzz/CMakeLists.txt, shared
// with make_corpus.cc, which mints the seed tokens.
#include <google/protobuf/stubs/logging.h>

#include <cstddef>
#include <cstdint>
#include <string>

#include "facecast/net/auth.h"
#include "handshake.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace facecast;
  using namespace facecast::server;
  using namespace facecast::net;
  // protobuf logs every string field that is not UTF-8; the verdict is what is checked.
  static const bool quiet = [] {
    google::protobuf::SetLogHandler(nullptr);
    return true;
  }();
  (void)quiet;
  if (size < 1) return 0;
  HandshakePolicy policy;
  policy.secret = FACECAST_FUZZ_SECRET;
  policy.allow_anonymous = (data[0] & 1) != 0;
  policy.now_unix = FACECAST_FUZZ_NOW;
  const uint32_t max_bytes = (data[0] & 2) != 0 ? 65536 : 256;
  const uint8_t* stream = data + 1;
  const size_t length = size - 1;

  const HandshakeParse result = ParseHandshakeStream(stream, length, max_bytes, policy);
  if (result.consumed > length) __builtin_trap();
  switch (result.state) {
    case HandshakeParse::State::kNeedMoreInput:
      if (result.code != proto::Error::CODE_UNSPECIFIED || result.auth_failure) __builtin_trap();
      break;
    case HandshakeParse::State::kFailed:
      if (result.code == proto::Error::CODE_UNSPECIFIED || result.message.empty()) __builtin_trap();
      // Only the token check reports auth failures, and only when it runs.
      if (result.auth_failure &&
          (policy.allow_anonymous || (result.code != proto::Error::CODE_UNAUTHORIZED &&
                                      result.code != proto::Error::CODE_TOKEN_EXPIRED)))
        __builtin_trap();
      break;
    case HandshakeParse::State::kJoined: {
      const HandshakeRequest& r = result.request;
      if (!ValidateRoomName(r.room).ok()) __builtin_trap();
      if (r.role != proto::ROLE_PUBLISH && r.role != proto::ROLE_SUBSCRIBE) __builtin_trap();
      if (r.client_name.size() > kMaxClientNameBytes) __builtin_trap();
      if (!policy.allow_anonymous) {
        // An accepted token really grants this room and role at this time.
        const TokenCheck check = VerifyToken(r.token, policy.secret, policy.now_unix);
        if (!check.ok() || check.claims.room != r.room || check.claims.role != r.role ||
            check.claims.expiry_unix < policy.now_unix)
          __builtin_trap();
        // ...and not with another secret, nor one second after it expires.
        if (VerifyToken(r.token, "another-secret-0123456789", policy.now_unix).ok())
          __builtin_trap();
        if (check.claims.expiry_unix < INT64_MAX &&
            VerifyToken(r.token, policy.secret, check.claims.expiry_unix + 1).ok())
          __builtin_trap();
      }
      // The messages consumed alone give the same verdict (nothing after Join is read).
      const HandshakeParse again = ParseHandshakeStream(stream, result.consumed, max_bytes, policy);
      if (again.state != HandshakeParse::State::kJoined || again.request.room != r.room ||
          again.request.role != r.role || again.consumed != result.consumed)
        __builtin_trap();
      break;
    }
  }
  return 0;
}
