// The socket-free first step of every connection: a framed Hello, then a framed Join, each
// validated (protocol version, room name, role, token) before the server does anything else.
// Session feeds it the messages its transport reads; the fuzz target fuzz_handshake feeds it
// arbitrary bytes through ParseHandshakeStream. Needs only protobuf, the codec's framing
// constants and the tokens of facecast::net (net/src/auth.cc), so it builds without Boost.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "facecast/proto/stream.pb.h"

namespace facecast::server {

/// The live-stream protocol version this server speaks (Hello.protocol_version).
inline constexpr uint32_t kProtocolVersion = 1;
/// Longest client name kept from Hello (bytes); longer names are cut.
inline constexpr size_t kMaxClientNameBytes = 64;

/// What the token check needs from the server's options, at the time of the Join.
struct HandshakePolicy {
  std::string_view secret;       ///< token HMAC key (not read when allow_anonymous)
  bool allow_anonymous = false;  ///< skip the token check
  int64_t now_unix = 0;          ///< current Unix time (s), for token expiry
};

/// What a connection asked for once Hello and Join passed.
struct HandshakeRequest {
  std::string token;
  std::string client_name;                     ///< at most kMaxClientNameBytes
  std::string room;                            ///< valid room name
  proto::Role role = proto::ROLE_UNSPECIFIED;  ///< ROLE_PUBLISH or ROLE_SUBSCRIBE
};

/// A role for logs and messages: "publish", "subscribe" or "none".
std::string RoleText(proto::Role role);

/// Outcome of one handshake message.
struct HandshakeStep {
  enum class State {
    kNeedJoin,  ///< Hello accepted; the next message must be Join
    kJoined,    ///< Join accepted; request() holds room, role and client name
    kFailed,    ///< refused: send Error{code, message} and close
  };
  State state = State::kFailed;
  proto::Error::Code code = proto::Error::CODE_UNSPECIFIED;  ///< kFailed only
  std::string message;                                       ///< kFailed only
  bool auth_failure = false;  ///< kFailed because of the token (counts as an auth failure)
};

/// Error message for a message that is not an Envelope (CODE_BAD_MESSAGE).
inline constexpr char kNotAnEnvelopeMessage[] = "message is not a valid Envelope";
/// Error message for a length prefix above `max_bytes` (CODE_LIMIT).
std::string MessageTooLongMessage(uint32_t max_bytes);

/// Parses one framed message (4-byte length prefix + body, as transports hand it over) into
/// `out`. False when it is shorter than the prefix or the body is not an Envelope. The
/// prefix's value is not checked here (the transport bounded it before reading the body).
[[nodiscard]] bool ParseFramedEnvelope(const uint8_t* framed, size_t size, proto::Envelope* out);

/// The Hello/Join state machine of one connection. Not thread-safe.
class Handshake {
 public:
  /// Feeds the next message. After kJoined or kFailed the handshake is over, and every later
  /// call fails with CODE_BAD_MESSAGE.
  HandshakeStep OnMessage(const proto::Envelope& envelope, const HandshakePolicy& policy);
  /// Valid after kJoined (token and client name after kNeedJoin already).
  const HandshakeRequest& request() const { return request_; }
  bool done() const { return phase_ == Phase::kDone; }

 private:
  enum class Phase { kHello, kJoin, kDone };
  HandshakeStep OnHello(const proto::Envelope& envelope);
  HandshakeStep OnJoin(const proto::Envelope& envelope, const HandshakePolicy& policy);
  HandshakeStep Fail(proto::Error::Code code, std::string message, bool auth = false);

  Phase phase_ = Phase::kHello;
  HandshakeRequest request_;
};

/// Outcome of ParseHandshakeStream.
struct HandshakeParse {
  enum class State {
    kNeedMoreInput,  ///< the bytes ended before Join was complete (the server would wait)
    kJoined,         ///< Hello and Join passed; `request` holds them
    kFailed,         ///< refused: `code` and `message` are the Error the server sends
  };
  State state = State::kNeedMoreInput;
  proto::Error::Code code = proto::Error::CODE_UNSPECIFIED;
  std::string message;
  bool auth_failure = false;
  HandshakeRequest request;
  size_t consumed = 0;  ///< bytes of `data` taken by the messages that were read
};

/// The handshake as the server runs it over a TCP byte stream: length prefixes checked
/// against `max_message_bytes` before a body is looked at (CODE_LIMIT, as the transport
/// refuses them), Envelope parse (CODE_BAD_MESSAGE), then Handshake::OnMessage for each
/// message until Join. Bytes after the Join are left unread (see `consumed`).
HandshakeParse ParseHandshakeStream(const uint8_t* data, size_t size, uint32_t max_message_bytes,
                                    const HandshakePolicy& policy);

}  // namespace facecast::server
