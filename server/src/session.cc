#include "session.h"

#include <boost/asio/error.hpp>
#include <boost/asio/post.hpp>

#include <algorithm>

#include "facecast/codec/framing.h"
#include "facecast/net/auth.h"
#include "log.h"

namespace facecast::server {
namespace {

namespace asio = boost::asio;
using std::chrono::milliseconds;

int64_t Ms(Clock::duration d) { return std::chrono::duration_cast<milliseconds>(d).count(); }

/// Watchdog period: fine enough for the shortest configured timeout.
milliseconds TickPeriod(const ServerOptions& o) {
  int ms = 250;
  ms = std::min(ms, o.handshake_timeout_ms / 4);
  ms = std::min(ms, o.idle_timeout_ms / 4);
  ms = std::min(ms, o.max_lag_ms / 4);
  return milliseconds(std::max(ms, 5));
}

}  // namespace

Session::Session(ServerState* state, std::unique_ptr<Transport> transport)
    : state_(state),
      transport_(std::move(transport)),
      id_(state->NextSessionId()),
      remote_(transport_->remote()),
      executor_(transport_->executor()),
      watchdog_(executor_) {}

Session::~Session() {
  for (const QueueItem& item : queue_) AccountPop(item);
  if (registered_) {
    state_->Unregister(id_);
    state_->metrics.connections_open.fetch_sub(1, std::memory_order_relaxed);
  }
}

void Session::Start() {
  asio::post(executor_, [self = shared_from_this()] {
    self->created_ = Clock::now();
    self->last_read_ = self->created_;
    self->registered_ = self->state_->Register(self->id_, self->weak_from_this());
    if (self->registered_) {
      self->state_->metrics.connections_open.fetch_add(1, std::memory_order_relaxed);
    } else {
      self->state_->metrics.connections_refused.fetch_add(1, std::memory_order_relaxed);
    }
    Log(LogLevel::kDebug, "connect",
        {{"session", std::to_string(self->id_)},
         {"remote", self->remote_},
         {"transport", self->transport_->name()}});
    self->ArmWatchdog();
    self->transport_->AsyncStart([self](boost::system::error_code ec) { self->OnStarted(ec); });
  });
}

void Session::OnStarted(boost::system::error_code ec) {
  if (phase_ != Phase::kStarting) return;
  if (ec) {
    Close("transport handshake failed");
    return;
  }
  phase_ = Phase::kHello;
  if (state_->stopping) {
    // Accepted while Stop() was closing the listeners.
    Fail(proto::Error::CODE_SHUTDOWN, "server shutting down", state_->options.shutdown_grace_ms);
  } else if (!registered_) {
    Fail(proto::Error::CODE_LIMIT, "server has the maximum of " +
                                       std::to_string(state_->options.max_connections) +
                                       " connections open");
  }
  ReadNext();
}

void Session::Deliver(QueueItem item) {
  asio::post(executor_, [self = shared_from_this(), item = std::move(item)]() mutable {
    self->Enqueue(std::move(item));
  });
}

void Session::Shutdown() {
  asio::post(executor_, [self = shared_from_this()] {
    if (self->phase_ == Phase::kStarting) {
      self->Close("server shutting down");
    } else {
      self->Fail(proto::Error::CODE_SHUTDOWN, "server shutting down",
                 self->state_->options.shutdown_grace_ms);
    }
  });
}

// ---- reading ----

void Session::ReadNext() {
  if (phase_ == Phase::kClosed || phase_ == Phase::kStarting || reading_) return;
  if (phase_ == Phase::kClosing) {
    reading_ = true;
    transport_->AsyncDiscard(
        [self = shared_from_this()](boost::system::error_code ec) { self->OnRead(ec, {}); });
    return;
  }
  const uint32_t max = phase_ == Phase::kPublisher ? state_->options.max_message_bytes
                                                   : state_->options.max_control_message_bytes;
  reading_ = true;
  transport_->AsyncRead(
      max, [self = shared_from_this()](boost::system::error_code ec, std::vector<uint8_t> framed) {
        self->OnRead(ec, std::move(framed));
      });
}

void Session::OnRead(boost::system::error_code ec, std::vector<uint8_t> framed) {
  reading_ = false;
  if (phase_ == Phase::kClosed) return;
  if (phase_ == Phase::kClosing) {
    // Draining after an Error: discard input so that closing does not reset the connection
    // before the peer has read the Error; stop at the peer's close or the grace deadline.
    if (ec) {
      peer_closed_ = true;
      if (!writing_ && queue_.empty()) Close("closed after error");
      return;
    }
    ReadNext();
    return;
  }
  if (ec) {
    if (ec == asio::error::message_size) {
      const uint32_t max = phase_ == Phase::kPublisher ? state_->options.max_message_bytes
                                                       : state_->options.max_control_message_bytes;
      Fail(proto::Error::CODE_LIMIT, MessageTooLongMessage(max));
      return;
    }
    if (ec == asio::error::eof && framed.empty()) {
      Close("peer closed");
    } else {
      Close(ec == asio::error::eof ? "peer closed mid-message" : "read failed");
    }
    return;
  }
  last_read_ = Clock::now();
  state_->metrics.bytes_received.fetch_add(framed.size(), std::memory_order_relaxed);
  proto::Envelope envelope;
  if (!ParseFramedEnvelope(framed.data(), framed.size(), &envelope)) {
    Fail(proto::Error::CODE_BAD_MESSAGE, kNotAnEnvelopeMessage);
    ReadNext();
    return;
  }
  switch (phase_) {
    case Phase::kHello:
    case Phase::kJoin:
      OnHandshakeMessage(envelope);
      break;
    case Phase::kPublisher:
      OnPublisherMessage(envelope, std::move(framed));
      break;
    case Phase::kSubscriber:
      OnSubscriberMessage(envelope);
      break;
    default:
      break;
  }
  ReadNext();
}

void Session::OnHandshakeMessage(const proto::Envelope& envelope) {
  HandshakePolicy policy;
  policy.secret = state_->options.secret;
  policy.allow_anonymous = state_->options.allow_anonymous;
  policy.now_unix = net::UnixNow();
  HandshakeStep step = handshake_.OnMessage(envelope, policy);
  switch (step.state) {
    case HandshakeStep::State::kNeedJoin:
      phase_ = Phase::kJoin;
      return;
    case HandshakeStep::State::kFailed:
      if (step.auth_failure) state_->metrics.auth_failures.fetch_add(1, std::memory_order_relaxed);
      Fail(step.code, step.message);
      return;
    case HandshakeStep::State::kJoined:
      OnJoined(handshake_.request());
      return;
  }
}

void Session::OnJoined(const HandshakeRequest& request) {
  client_name_ = request.client_name;
  std::string message;
  JoinSnapshot snapshot;
  std::shared_ptr<Room> room;
  const proto::Error::Code code =
      state_->JoinRoom(request.room, request.role, shared_from_this(), &room, &snapshot, &message);
  if (code != proto::Error::CODE_UNSPECIFIED) {
    Fail(code, message);
    return;
  }
  room_ = std::move(room);
  role_ = request.role;
  phase_ = role_ == proto::ROLE_PUBLISH ? Phase::kPublisher : Phase::kSubscriber;
  Log(LogLevel::kInfo, "join",
      {{"session", std::to_string(id_)},
       {"remote", remote_},
       {"room", room_->name()},
       {"role", RoleText(role_)},
       {"client", client_name_},
       {"transport", transport_->name()}});

  proto::Envelope joined;
  joined.mutable_joined()->set_room(room_->name());
  joined.mutable_joined()->set_role(role_);
  joined.mutable_joined()->set_session_id(std::to_string(id_));
  Enqueue(ControlItem(joined));
  if (role_ == proto::ROLE_SUBSCRIBE) {
    if (snapshot.header) {
      QueueItem header;
      header.buffer = std::move(snapshot.header);
      header.kind = QueueItem::Kind::kHeader;
      Enqueue(std::move(header));
    }
    for (QueueItem& frame : snapshot.gop) Enqueue(std::move(frame));
  }
}

void Session::OnPublisherMessage(proto::Envelope& envelope, std::vector<uint8_t> framed) {
  const Clock::time_point now = last_read_;
  if (envelope.has_stream_header()) {
    const uint32_t version = envelope.stream_header().format_version();
    if (version != proto::FORMAT_VERSION_CURRENT) {
      Fail(proto::Error::CODE_VERSION,
           "stream format version " + std::to_string(version) + " not supported");
      return;
    }
    have_header_ = true;
    room_->PublishHeader(this, std::make_shared<const std::vector<uint8_t>>(std::move(framed)),
                         now);
  } else if (envelope.has_frame()) {
    if (!have_header_) {
      Fail(proto::Error::CODE_BAD_MESSAGE, "FramePacket before StreamHeader");
      return;
    }
    state_->metrics.frames_received.fetch_add(1, std::memory_order_relaxed);
    const bool keyframe = envelope.frame().header().keyframe();
    room_->PublishFrame(this, std::make_shared<const std::vector<uint8_t>>(std::move(framed)),
                        keyframe, now);
  } else if (envelope.has_end_of_stream()) {
    if (!have_header_) {
      Fail(proto::Error::CODE_BAD_MESSAGE, "EndOfStream before StreamHeader");
      return;
    }
    have_header_ = false;
    const proto::EndOfStream& end = envelope.end_of_stream();
    Log(LogLevel::kInfo, "stream_end",
        {{"session", std::to_string(id_)},
         {"room", room_->name()},
         {"reason", end.reason().substr(0, 128)}});
    // Re-framed with the reason capped, not relayed byte for byte.
    room_->PublishEnd(this, EndOfStreamMessage(end.reason().substr(0, 128), end.last_pts()), now);
  } else if (envelope.has_error()) {
    Log(LogLevel::kInfo, "peer_error",
        {{"session", std::to_string(id_)}, {"message", envelope.error().message()}});
    Close("publisher sent an error");
  } else {
    Fail(proto::Error::CODE_BAD_MESSAGE,
         "a publisher may only send StreamHeader, FramePacket and EndOfStream");
  }
}

void Session::OnSubscriberMessage(const proto::Envelope& envelope) {
  if (envelope.has_keyframe_request()) {
    const bool forwarded =
        room_->RequestKeyframe(envelope.keyframe_request().reason().substr(0, 128));
    Log(LogLevel::kDebug, "keyframe_request",
        {{"session", std::to_string(id_)},
         {"room", room_->name()},
         {"forwarded", forwarded ? "true" : "false"}});
  } else if (envelope.has_error()) {
    Close("subscriber sent an error");
  } else {
    Fail(proto::Error::CODE_BAD_MESSAGE, "a subscriber may only send KeyframeRequest");
  }
}

// ---- writing ----

void Session::AccountPush(const QueueItem& item) {
  queued_bytes_ += item.buffer->size();
  state_->metrics.queue_bytes.fetch_add(static_cast<int64_t>(item.buffer->size()),
                                        std::memory_order_relaxed);
  if (item.kind == QueueItem::Kind::kFrame) {
    ++queued_frames_;
    state_->metrics.queue_frames.fetch_add(1, std::memory_order_relaxed);
    if (!item.replay) {
      ++live_frames_;
      live_bytes_ += item.buffer->size();
    }
  }
}

void Session::AccountPop(const QueueItem& item) {
  queued_bytes_ -= item.buffer->size();
  state_->metrics.queue_bytes.fetch_sub(static_cast<int64_t>(item.buffer->size()),
                                        std::memory_order_relaxed);
  if (item.kind == QueueItem::Kind::kFrame) {
    --queued_frames_;
    state_->metrics.queue_frames.fetch_sub(1, std::memory_order_relaxed);
    if (!item.replay) {
      --live_frames_;
      live_bytes_ -= item.buffer->size();
    }
  }
}

void Session::CountDrop() {
  ++dropped_;
  state_->metrics.frames_dropped.fetch_add(1, std::memory_order_relaxed);
  if (!behind_) {
    behind_ = true;
    behind_since_ = Clock::now();
  }
}

void Session::DropPending(bool frames_only, bool count_as_drops) {
  // The front item stays while it is being written: a message is never cut.
  std::deque<QueueItem> kept;
  size_t index = 0;
  for (QueueItem& item : queue_) {
    const bool in_flight = writing_ && index++ == 0;
    if (in_flight || (frames_only && item.kind != QueueItem::Kind::kFrame)) {
      kept.push_back(std::move(item));
      continue;
    }
    AccountPop(item);
    if (count_as_drops && item.kind == QueueItem::Kind::kFrame) CountDrop();
  }
  queue_.swap(kept);
}

void Session::Enqueue(QueueItem item) {
  if (phase_ == Phase::kClosing || phase_ == Phase::kClosed) return;
  const ServerOptions& o = state_->options;
  switch (item.kind) {
    case QueueItem::Kind::kControl:
      break;
    case QueueItem::Kind::kEnd:
      // Frames still queued are delivered first; nothing after it belongs to the stream.
      awaiting_keyframe_ = true;
      dropping_ = false;
      break;
    case QueueItem::Kind::kHeader:
      // A new stream: frames of the old one are useless now.
      DropPending(/*frames_only=*/true, /*count_as_drops=*/false);
      awaiting_keyframe_ = true;
      dropping_ = false;
      break;
    case QueueItem::Kind::kFrame: {
      if (awaiting_keyframe_ && !item.keyframe) return;  // joined mid-GOP: wait for a keyframe
      if (dropping_) {
        if (!item.keyframe) {
          CountDrop();
          return;
        }
        // Skip ahead: everything still queued is older than this keyframe.
        DropPending(/*frames_only=*/true, /*count_as_drops=*/true);
        dropping_ = false;
      }
      if (!item.replay && live_frames_ > 0 &&
          (live_frames_ >= o.subscriber_queue_frames ||
           live_bytes_ + item.buffer->size() > o.subscriber_queue_bytes)) {
        dropping_ = true;
        CountDrop();
        return;
      }
      awaiting_keyframe_ = false;
      break;
    }
  }
  item.enqueued = Clock::now();
  AccountPush(item);
  queue_.push_back(std::move(item));
  StartWrite();
}

void Session::StartWrite() {
  if (writing_ || queue_.empty() || phase_ == Phase::kClosed) return;
  writing_ = true;
  transport_->AsyncWrite(
      queue_.front().buffer,
      [self = shared_from_this()](boost::system::error_code ec) { self->OnWrite(ec); });
}

void Session::OnWrite(boost::system::error_code ec) {
  writing_ = false;
  if (phase_ == Phase::kClosed) return;
  if (ec) {
    Close("write failed");
    return;
  }
  QueueItem item = std::move(queue_.front());
  queue_.pop_front();
  AccountPop(item);
  Metrics& m = state_->metrics;
  m.bytes_sent.fetch_add(item.buffer->size(), std::memory_order_relaxed);
  if (item.kind == QueueItem::Kind::kFrame) {
    m.frames_sent.fetch_add(1, std::memory_order_relaxed);
    if (!item.replay) m.fanout_latency.Observe(Clock::now() - item.received);
  }
  if (queue_.empty()) behind_ = false;
  if (phase_ == Phase::kClosing && queue_.empty()) {
    transport_->ShutdownSend([self = shared_from_this()](boost::system::error_code) {});
    if (!reading_ || peer_closed_) Close("closed after error");
    return;
  }
  StartWrite();
}

// ---- timeouts and closing ----

void Session::ArmWatchdog() {
  watchdog_.expires_after(TickPeriod(state_->options));
  watchdog_.async_wait([self = shared_from_this()](boost::system::error_code ec) {
    if (ec != asio::error::operation_aborted) self->OnWatchdog();
  });
}

void Session::OnWatchdog() {
  if (phase_ == Phase::kClosed) return;
  const Clock::time_point now = Clock::now();
  const ServerOptions& o = state_->options;
  switch (phase_) {
    case Phase::kStarting:
      if (now - created_ > milliseconds(o.handshake_timeout_ms)) {
        Close("transport handshake timed out");
        return;
      }
      break;
    case Phase::kHello:
    case Phase::kJoin:
      if (now - created_ > milliseconds(o.handshake_timeout_ms))
        Fail(proto::Error::CODE_LIMIT, "Hello and Join not received within " +
                                           std::to_string(o.handshake_timeout_ms) + " ms");
      break;
    case Phase::kPublisher:
      if (now - last_read_ > milliseconds(o.idle_timeout_ms))
        Fail(proto::Error::CODE_LIMIT,
             "publisher sent nothing for " + std::to_string(o.idle_timeout_ms) + " ms");
      break;
    case Phase::kSubscriber: {
      const Clock::duration lag =
          queue_.empty() ? Clock::duration::zero() : now - queue_.front().enqueued;
      const Clock::duration skipping = behind_ ? now - behind_since_ : Clock::duration::zero();
      if (lag > milliseconds(o.max_lag_ms) || skipping > milliseconds(o.max_lag_ms)) {
        Fail(proto::Error::CODE_TOO_SLOW,
             "subscriber stayed behind for more than " + std::to_string(o.max_lag_ms) + " ms (" +
                 std::to_string(dropped_) + " frames dropped, oldest unsent " +
                 std::to_string(Ms(lag)) + " ms)");
      }
      break;
    }
    case Phase::kClosing:
      if (now >= close_deadline_) {
        Close("closed after error (grace period over)");
        return;
      }
      break;
    case Phase::kClosed:
      return;
  }
  if (phase_ != Phase::kClosed) ArmWatchdog();
}

void Session::Fail(proto::Error::Code code, const std::string& message, int grace_ms) {
  if (phase_ == Phase::kClosing || phase_ == Phase::kClosed) return;
  const LogLevel level = code == proto::Error::CODE_SHUTDOWN ? LogLevel::kDebug : LogLevel::kWarn;
  Log(level, "error",
      {{"session", std::to_string(id_)},
       {"remote", remote_},
       {"room", room_ ? room_->name() : std::string()},
       {"role", RoleText(role_)},
       {"code", proto::Error::Code_Name(code)},
       {"message", message}});
  state_->metrics.errors_sent[static_cast<size_t>(code)].fetch_add(1, std::memory_order_relaxed);
  LeaveRoom();
  phase_ = Phase::kClosing;
  DropPending(/*frames_only=*/false, /*count_as_drops=*/false);
  proto::Envelope envelope;
  envelope.mutable_error()->set_code(code);
  envelope.mutable_error()->set_message(message);
  QueueItem item = ControlItem(envelope);
  item.enqueued = Clock::now();
  AccountPush(item);
  queue_.push_back(std::move(item));
  close_deadline_ = Clock::now() + milliseconds(grace_ms);
  StartWrite();
}

void Session::LeaveRoom() {
  if (!room_) return;
  state_->LeaveRoom(room_, id_, role_);
  Log(LogLevel::kInfo, "leave",
      {{"session", std::to_string(id_)},
       {"room", room_->name()},
       {"role", RoleText(role_)},
       {"dropped", std::to_string(dropped_)}});
  room_.reset();
}

void Session::Close(const char* reason) {
  if (phase_ == Phase::kClosed) return;
  LeaveRoom();
  phase_ = Phase::kClosed;
  Log(LogLevel::kDebug, "close",
      {{"session", std::to_string(id_)}, {"remote", remote_}, {"reason", reason}});
  transport_->Close();
  watchdog_.cancel();
  if (!writing_) {
    for (const QueueItem& item : queue_) AccountPop(item);
    queue_.clear();
  }
  if (registered_) {
    registered_ = false;
    state_->Unregister(id_);
    state_->metrics.connections_open.fetch_sub(1, std::memory_order_relaxed);
  }
}

}  // namespace facecast::server
