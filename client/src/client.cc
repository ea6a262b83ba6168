#include "facecast/client/client.h"

#include <algorithm>
#include <mutex>
#include <thread>

#include "connection.h"

namespace facecast::client {
namespace {

using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;

/// Exponential backoff between reconnection attempts.
class Backoff {
 public:
  Backoff(int initial_ms, int max_ms) : initial_(initial_ms), max_(max_ms), next_(initial_ms) {}
  milliseconds Next() {
    const int current = next_;
    next_ = std::min(max_, next_ * 2);
    return milliseconds(current);
  }
  void Reset() { next_ = initial_; }

 private:
  int initial_, max_, next_;
};

}  // namespace

bool IsPermanent(proto::Error::Code code) {
  switch (code) {
    case proto::Error::CODE_UNAUTHORIZED:
    case proto::Error::CODE_TOKEN_EXPIRED:
    case proto::Error::CODE_ROOM_BUSY:
    case proto::Error::CODE_ROOM_FULL:
    case proto::Error::CODE_VERSION:
    case proto::Error::CODE_BAD_MESSAGE:
      return true;
    default:
      return false;
  }
}

Status ClientOptions::Validate() const {
  if (Result<ServerUrl> url = net::ParseServerUrl(server); !url.ok()) return url.status();
  if (tls_insecure && !tls_ca_file.empty())
    return InvalidArgument("tls_ca_file (--ca) and tls_insecure (--insecure) exclude each other");
  if (room.empty()) return InvalidArgument("no room given");
  if (connect_timeout_ms < 1 || write_timeout_ms < 1)
    return InvalidArgument("timeouts must be positive");
  if (reconnect_initial_ms < 1 || reconnect_max_ms < reconnect_initial_ms)
    return InvalidArgument("reconnect backoff must satisfy 1 <= initial <= max");
  if (max_message_bytes < 1024) return InvalidArgument("max_message_bytes below 1024");
  return Status::Ok();
}

// ---- Publisher ----

struct Publisher::Impl {
  ClientOptions options;
  std::unique_ptr<Connection> connection;
  std::vector<uint8_t> header;  // framed, re-sent after reconnects
  PublisherStats stats;
  ServerError server_error;
  Status permanent;  // a refusal: every later call returns it
  bool keyframe_requested = false;
  Backoff backoff{250, 5000};
  Clock::time_point next_attempt;

  Status Open() {
    auto c = std::make_unique<Connection>(options.max_message_bytes);
    FACECAST_RETURN_IF_ERROR(c->Connect(options, options.connect_timeout_ms));
    proto::Joined joined;
    Status s = c->Handshake(options, proto::ROLE_PUBLISH, &joined, &server_error);
    if (!s.ok()) {
      if (IsPermanent(server_error.code)) permanent = s;
      return s;
    }
    connection = std::move(c);
    return Status::Ok();
  }

  void Lost() {
    connection.reset();
    next_attempt = Clock::now() + backoff.Next();
  }

  /// Ensures a connection, reconnecting when the backoff allows.
  Status Ensure() {
    if (!permanent.ok()) return permanent;
    if (connection && connection->is_open()) return Status::Ok();
    if (!options.reconnect) return IoError("connection lost (reconnect disabled)");
    if (Clock::now() < next_attempt) return IoError("connection lost; reconnecting");
    Status s = Open();
    if (s.ok() && !header.empty()) s = connection->Write(header, options.write_timeout_ms);
    if (!s.ok()) {
      Lost();
      return permanent.ok() ? s : permanent;
    }
    backoff.Reset();
    ++stats.reconnects;
    keyframe_requested = true;  // the server has no GOP from us any more
    return Status::Ok();
  }

  Status Drain() {
    if (!connection) return Status::Ok();
    for (;;) {
      proto::Envelope e;
      Status s = connection->Read(&e, 0);
      if (s.code() == StatusCode::kNeedMoreInput) return Status::Ok();
      if (!s.ok()) {
        Lost();
        return s.code() == StatusCode::kEndOfStream ? IoError("server closed the connection") : s;
      }
      if (e.has_keyframe_request()) {
        keyframe_requested = true;
        ++stats.keyframe_requests;
      } else if (e.has_error()) {
        server_error.code = e.error().code();
        server_error.message = e.error().message();
        Status err = StatusFromServerError(e.error());
        if (IsPermanent(e.error().code())) permanent = err;
        Lost();
        return err;
      }
    }
  }

  Status SendFramed(const std::vector<uint8_t>& framed) {
    Status s = Ensure();
    if (s.ok()) s = Drain();
    if (s.ok()) s = connection->Write(framed, options.write_timeout_ms);
    if (!s.ok()) {
      if (connection && !connection->is_open()) Lost();
      ++stats.frames_dropped;
      return s;
    }
    ++stats.frames_sent;
    stats.bytes_sent += framed.size();
    return Status::Ok();
  }
};

Publisher::Publisher(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Publisher::~Publisher() { Close(); }

Result<std::unique_ptr<Publisher>> Publisher::Connect(const ClientOptions& options) {
  FACECAST_RETURN_IF_ERROR(options.Validate());
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  impl->backoff = Backoff(options.reconnect_initial_ms, options.reconnect_max_ms);
  FACECAST_RETURN_IF_ERROR(impl->Open());
  return std::unique_ptr<Publisher>(new Publisher(std::move(impl)));
}

Status Publisher::SendHeader(const proto::StreamHeader& header) {
  impl_->header = FrameMessage(MakeHeaderEnvelope(header));
  Status s = impl_->Ensure();
  if (!s.ok()) return s;
  s = impl_->connection->Write(impl_->header, impl_->options.write_timeout_ms);
  if (!s.ok()) impl_->Lost();
  return s;
}

Status Publisher::SendFrame(const EncodedFrame& frame) {
  return impl_->SendFramed(FrameMessage(MakeFrameEnvelope(frame)));
}

Status Publisher::SendFramePacket(const proto::FramePacket& frame) {
  proto::Envelope envelope;
  *envelope.mutable_frame() = frame;
  return impl_->SendFramed(FrameMessage(envelope));
}

Status Publisher::SendEndOfStream(const std::string& reason, int64_t last_pts) {
  proto::Envelope envelope;
  envelope.mutable_end_of_stream()->set_reason(reason.substr(0, 128));
  envelope.mutable_end_of_stream()->set_last_pts(last_pts);
  Status s = impl_->Ensure();
  if (s.ok()) s = impl_->Drain();
  if (s.ok()) s = impl_->connection->Write(FrameMessage(envelope), impl_->options.write_timeout_ms);
  if (!s.ok() && impl_->connection && !impl_->connection->is_open()) impl_->Lost();
  return s;
}

bool Publisher::TakeKeyframeRequest() {
  const bool requested = impl_->keyframe_requested;
  impl_->keyframe_requested = false;
  return requested;
}

Status Publisher::Poll() {
  Status s = impl_->Ensure();
  if (!s.ok()) return s;
  return impl_->Drain();
}

bool Publisher::connected() const { return impl_->connection && impl_->connection->is_open(); }
const PublisherStats& Publisher::stats() const { return impl_->stats; }
const ServerError& Publisher::server_error() const { return impl_->server_error; }
void Publisher::Close() {
  if (impl_ && impl_->connection) impl_->connection.reset();
}

// ---- Subscriber ----

struct Subscriber::Impl {
  ClientOptions options;
  SubscriberCallbacks callbacks;
  SubscriberStats stats;
  std::atomic<bool> stop{false};
  mutable std::mutex error_mutex;
  ServerError server_error;

  bool have_header = false;
  bool waiting_keyframe = true;
  int64_t last_index = -1;
  Clock::time_point last_request;
  bool requested_once = false;

  void SetError(const proto::Error& e) {
    std::lock_guard<std::mutex> lock(error_mutex);
    server_error.code = e.code();
    server_error.message = e.message();
  }

  void RequestKeyframe(Connection* c, const char* reason) {
    const Clock::time_point now = Clock::now();
    if (requested_once && now - last_request < milliseconds(500)) return;
    requested_once = true;
    last_request = now;
    proto::Envelope request;
    request.mutable_keyframe_request()->set_room(options.room);
    request.mutable_keyframe_request()->set_reason(reason);
    if (c->Send(request, options.write_timeout_ms).ok()) ++stats.keyframe_requests;
  }

  void OnFrame(Connection* c, proto::FramePacket& frame) {
    const proto::FrameHeader& h = frame.header();
    const int64_t index = h.frame_index();
    const bool continuous = last_index >= 0 && index == last_index + 1;
    if (!h.keyframe() && !waiting_keyframe && !continuous) {
      ++stats.gaps;
      waiting_keyframe = true;
      RequestKeyframe(c, "gap in frame_index");
    }
    last_index = index;
    if (waiting_keyframe && !h.keyframe()) {
      ++stats.skipped;
      return;
    }
    waiting_keyframe = false;
    if (h.keyframe()) ++stats.keyframes;
    ++stats.frames;
    if (callbacks.on_frame) callbacks.on_frame(frame);
  }

  /// One connection's life. Returns the reason it ended; `joined` tells whether it got as
  /// far as Joined (only then is a reconnect attempted).
  Status Session(Clock::time_point until, bool* joined) {
    *joined = false;
    {
      std::lock_guard<std::mutex> lock(error_mutex);
      server_error = ServerError();
    }
    Connection c(options.max_message_bytes);
    FACECAST_RETURN_IF_ERROR(c.Connect(options, options.connect_timeout_ms));
    proto::Joined j;
    ServerError e;
    Status s = c.Handshake(options, proto::ROLE_SUBSCRIBE, &j, &e);
    if (!s.ok()) {
      if (e.code != proto::Error::CODE_UNSPECIFIED) {
        proto::Error err;
        err.set_code(e.code);
        err.set_message(e.message);
        SetError(err);
      }
      return s;
    }
    *joined = true;
    waiting_keyframe = true;
    last_index = -1;
    uint64_t counted = c.bytes_read();
    while (!stop.load() && Clock::now() < until) {
      proto::Envelope m;
      s = c.Read(&m, 100);
      stats.bytes += c.bytes_read() - counted;
      counted = c.bytes_read();
      if (s.code() == StatusCode::kNeedMoreInput) continue;
      if (s.code() == StatusCode::kEndOfStream) return IoError("server closed the connection");
      if (!s.ok()) return s;
      if (m.has_stream_header()) {
        have_header = true;
        waiting_keyframe = true;
        last_index = -1;
        if (callbacks.on_header) callbacks.on_header(m.stream_header());
      } else if (m.has_frame()) {
        if (have_header) OnFrame(&c, *m.mutable_frame());
      } else if (m.has_end_of_stream()) {
        have_header = false;
        waiting_keyframe = true;
        last_index = -1;
        ++stats.streams_ended;
        if (callbacks.on_end) callbacks.on_end(m.end_of_stream());
      } else if (m.has_error()) {
        SetError(m.error());
        return StatusFromServerError(m.error());
      }
    }
    return Status::Ok();
  }
};

Subscriber::Subscriber(const ClientOptions& options, SubscriberCallbacks callbacks)
    : impl_(std::make_unique<Impl>()) {
  impl_->options = options;
  impl_->callbacks = std::move(callbacks);
}

Subscriber::~Subscriber() = default;

Status Subscriber::Run(Clock::time_point until) {
  Impl& d = *impl_;
  FACECAST_RETURN_IF_ERROR(d.options.Validate());
  Backoff backoff(d.options.reconnect_initial_ms, d.options.reconnect_max_ms);
  bool ever_joined = false;
  while (!d.stop.load() && Clock::now() < until) {
    bool joined = false;
    Status s = d.Session(until, &joined);
    if (s.ok()) return s;  // stopped or deadline
    ever_joined = ever_joined || joined;
    const bool permanent = IsPermanent(server_error().code);
    const bool retry = d.options.reconnect && ever_joined && !permanent;
    if (d.callbacks.on_disconnect) d.callbacks.on_disconnect(s, retry);
    if (!retry) return s;
    if (joined) backoff.Reset();
    // Wait out the backoff in small steps so that Stop() stays responsive.
    const Clock::time_point resume = Clock::now() + backoff.Next();
    while (!d.stop.load() && Clock::now() < std::min(resume, until))
      std::this_thread::sleep_for(milliseconds(20));
    if (d.stop.load() || Clock::now() >= until) break;
    ++d.stats.reconnects;
  }
  return Status::Ok();
}

void Subscriber::Stop() { impl_->stop.store(true); }
const SubscriberStats& Subscriber::stats() const { return impl_->stats; }
ServerError Subscriber::server_error() const {
  std::lock_guard<std::mutex> lock(impl_->error_mutex);
  return impl_->server_error;
}

}  // namespace facecast::client
