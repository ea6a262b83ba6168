#include "handshake.h"

#include "facecast/codec/framing.h"
#include "facecast/net/auth.h"

namespace facecast::server {

std::string RoleText(proto::Role role) {
  const std::string_view name = net::RoleName(role);
  return name.empty() ? "none" : std::string(name);
}

std::string MessageTooLongMessage(uint32_t max_bytes) {
  return "message length exceeds the limit of " + std::to_string(max_bytes) + " bytes";
}

bool ParseFramedEnvelope(const uint8_t* framed, size_t size, proto::Envelope* out) {
  if (size < kFrameLengthBytes) return false;
  const size_t body = size - kFrameLengthBytes;
  // protobuf takes an int size; transports cap messages far below this.
  if (body > static_cast<size_t>(INT32_MAX)) return false;
  return out->ParseFromArray(framed + kFrameLengthBytes, static_cast<int>(body));
}

HandshakeStep Handshake::Fail(proto::Error::Code code, std::string message, bool auth) {
  phase_ = Phase::kDone;
  HandshakeStep step;
  step.state = HandshakeStep::State::kFailed;
  step.code = code;
  step.message = std::move(message);
  step.auth_failure = auth;
  return step;
}

HandshakeStep Handshake::OnMessage(const proto::Envelope& envelope, const HandshakePolicy& policy) {
  switch (phase_) {
    case Phase::kHello:
      return OnHello(envelope);
    case Phase::kJoin:
      return OnJoin(envelope, policy);
    case Phase::kDone:
      break;
  }
  return Fail(proto::Error::CODE_BAD_MESSAGE, "handshake already finished");
}

HandshakeStep Handshake::OnHello(const proto::Envelope& envelope) {
  if (!envelope.has_hello())
    return Fail(proto::Error::CODE_BAD_MESSAGE, "expected Hello as the first message");
  const proto::Hello& hello = envelope.hello();
  if (hello.protocol_version() != kProtocolVersion) {
    return Fail(proto::Error::CODE_VERSION,
                "protocol version " + std::to_string(hello.protocol_version()) +
                    " not supported (server speaks " + std::to_string(kProtocolVersion) + ")");
  }
  request_.token = hello.token();
  request_.client_name = hello.client_name().substr(0, kMaxClientNameBytes);
  phase_ = Phase::kJoin;
  HandshakeStep step;
  step.state = HandshakeStep::State::kNeedJoin;
  return step;
}

HandshakeStep Handshake::OnJoin(const proto::Envelope& envelope, const HandshakePolicy& policy) {
  if (!envelope.has_join())
    return Fail(proto::Error::CODE_BAD_MESSAGE, "expected Join after Hello");
  const proto::Join& join = envelope.join();
  if (Status s = net::ValidateRoomName(join.room()); !s.ok())
    return Fail(proto::Error::CODE_BAD_MESSAGE, s.message());
  if (join.role() != proto::ROLE_PUBLISH && join.role() != proto::ROLE_SUBSCRIBE)
    return Fail(proto::Error::CODE_BAD_MESSAGE, "Join role must be ROLE_PUBLISH or ROLE_SUBSCRIBE");
  if (!policy.allow_anonymous) {
    const net::TokenCheck check = net::VerifyToken(request_.token, policy.secret, policy.now_unix);
    if (!check.ok()) {
      const proto::Error::Code code = check.error == net::TokenError::kExpired
                                          ? proto::Error::CODE_TOKEN_EXPIRED
                                          : proto::Error::CODE_UNAUTHORIZED;
      return Fail(code, check.message, /*auth=*/true);
    }
    if (check.claims.room != join.room()) {
      return Fail(proto::Error::CODE_UNAUTHORIZED,
                  "token is for room '" + check.claims.room + "', not '" + join.room() + "'",
                  /*auth=*/true);
    }
    if (check.claims.role != join.role()) {
      return Fail(proto::Error::CODE_UNAUTHORIZED,
                  std::string("token grants ") + RoleText(check.claims.role) + ", not " +
                      RoleText(join.role()),
                  /*auth=*/true);
    }
  }
  request_.room = join.room();
  request_.role = join.role();
  phase_ = Phase::kDone;
  HandshakeStep step;
  step.state = HandshakeStep::State::kJoined;
  return step;
}

HandshakeParse ParseHandshakeStream(const uint8_t* data, size_t size, uint32_t max_message_bytes,
                                    const HandshakePolicy& policy) {
  HandshakeParse result;
  Handshake handshake;
  auto fail = [&](proto::Error::Code code, std::string message, bool auth) {
    result.state = HandshakeParse::State::kFailed;
    result.code = code;
    result.message = std::move(message);
    result.auth_failure = auth;
    return result;
  };
  size_t at = 0;
  for (;;) {
    if (size - at < kFrameLengthBytes) return result;  // kNeedMoreInput
    // The length is bounded before the body is touched, as the transports do.
    Result<uint32_t> length = ReadFrameLength(data + at, max_message_bytes);
    if (!length.ok())
      return fail(proto::Error::CODE_LIMIT, MessageTooLongMessage(max_message_bytes), false);
    if (size - at - kFrameLengthBytes < *length) return result;  // kNeedMoreInput
    const size_t framed = kFrameLengthBytes + *length;
    proto::Envelope envelope;
    if (!ParseFramedEnvelope(data + at, framed, &envelope))
      return fail(proto::Error::CODE_BAD_MESSAGE, kNotAnEnvelopeMessage, false);
    at += framed;
    result.consumed = at;
    HandshakeStep step = handshake.OnMessage(envelope, policy);
    switch (step.state) {
      case HandshakeStep::State::kNeedJoin:
        continue;
      case HandshakeStep::State::kJoined:
        result.state = HandshakeParse::State::kJoined;
        result.request = handshake.request();
        return result;
      case HandshakeStep::State::kFailed:
        return fail(step.code, std::move(step.message), step.auth_failure);
    }
  }
}

}  // namespace facecast::server
