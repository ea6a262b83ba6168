// Shared state of the server (Beast example's "shared_state"): rooms with their publisher,
// subscribers, stream header and cached GOP, the connection registry and the metrics.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <unordered_map>
#include <vector>

#include "facecast/proto/stream.pb.h"
#include "facecast/server/options.h"
#include "metrics.h"
#include "transport.h"

namespace facecast::server {

using Clock = std::chrono::steady_clock;

/// One message waiting to be written to a connection.
struct QueueItem {
  /// kEnd: an EndOfStream; never dropped, written after the frames queued before it; the
  /// subscriber then waits for the next stream's header and keyframe.
  enum class Kind : uint8_t { kControl, kHeader, kFrame, kEnd };
  SharedBuffer buffer;
  Kind kind = Kind::kControl;
  bool keyframe = false;
  bool replay = false;         ///< from the GOP cache (no latency sample, no queue bound)
  Clock::time_point received;  ///< when the server finished reading it from the publisher
  Clock::time_point enqueued;  ///< when it entered this connection's queue
};

class Session;
class ServerState;

/// Everything a new subscriber must receive before live frames, taken atomically with its
/// registration so that no frame is missed or sent twice.
struct JoinSnapshot {
  SharedBuffer header;         ///< null when no publisher has sent one yet
  std::vector<QueueItem> gop;  ///< starts with a keyframe, or is empty
};

/// A framed EndOfStream envelope.
SharedBuffer EndOfStreamMessage(const std::string& reason, int64_t last_pts);
/// A control message (Joined, Error, KeyframeRequest) framed into a queue item of kControl.
QueueItem ControlItem(const proto::Envelope& envelope);

class Room {
 public:
  Room(std::string name, ServerState* state) : name_(std::move(name)), state_(state) {}
  const std::string& name() const { return name_; }

  /// Replaces the stream header, clears the GOP cache and forwards it to every subscriber.
  void PublishHeader(const Session* publisher, const SharedBuffer& header, Clock::time_point now);
  /// Caches (if it belongs to the current GOP) and forwards a frame to every subscriber.
  void PublishFrame(const Session* publisher, const SharedBuffer& frame, bool keyframe,
                    Clock::time_point now);
  /// Ends the current stream: forwards `message` (a framed EndOfStream) to every subscriber
  /// and drops the header and GOP, so late joiners wait for the next stream.
  void PublishEnd(const Session* publisher, const SharedBuffer& message, Clock::time_point now);
  /// Forwards a keyframe request to the publisher unless one was forwarded less than
  /// keyframe_request_interval_ms ago. Returns true when forwarded.
  bool RequestKeyframe(const std::string& reason);

 private:
  friend class ServerState;
  void EndStreamLocked(const SharedBuffer& message, Clock::time_point now);  // mutex_ held
  /// mutex_ held: a new stream (kHeader: `header_or_end` becomes the header) or none (kEnd):
  /// the GOP cache restarts and every subscriber gets the message.
  void StartStreamLocked(const SharedBuffer& header_or_end, QueueItem::Kind kind,
                         Clock::time_point now);
  bool empty() const { return !publisher_ && subscribers_.empty(); }

  const std::string name_;
  ServerState* const state_;
  std::mutex mutex_;
  std::shared_ptr<Session> publisher_;
  std::unordered_map<uint64_t, std::shared_ptr<Session>> subscribers_;
  SharedBuffer header_;
  std::vector<QueueItem> gop_;
  size_t gop_bytes_ = 0;
  bool gop_valid_ = false;
  bool forwarded_once_ = false;
  Clock::time_point last_forward_;
};

class ServerState {
 public:
  explicit ServerState(ServerOptions opts) : options(std::move(opts)) {}

  const ServerOptions options;
  Metrics metrics;
  std::atomic<bool> stopping{false};

  uint64_t NextSessionId() { return next_id_.fetch_add(1) + 1; }

  /// Joins `session` to `room` as `role`; on success fills `room_out` (and `snapshot` for
  /// subscribers) and returns CODE_UNSPECIFIED, otherwise the refusal code and a message.
  proto::Error::Code JoinRoom(const std::string& room, proto::Role role,
                              const std::shared_ptr<Session>& session,
                              std::shared_ptr<Room>* room_out, JoinSnapshot* snapshot,
                              std::string* message);
  /// Removes the session from its room; closes the room when it becomes empty. A leaving
  /// publisher takes the header and GOP with it.
  void LeaveRoom(const std::shared_ptr<Room>& room, uint64_t session_id, proto::Role role);

  /// Connection registry (for graceful shutdown and max_connections).
  bool Register(uint64_t id, const std::weak_ptr<Session>& session);
  void Unregister(uint64_t id);
  std::vector<std::shared_ptr<Session>> Sessions();
  size_t SessionCount();
  /// Drops every room (after the I/O threads stopped) to break session references.
  void ClearRooms();

 private:
  std::atomic<uint64_t> next_id_{0};
  std::mutex rooms_mutex_;
  std::map<std::string, std::shared_ptr<Room>> rooms_;
  std::mutex sessions_mutex_;
  std::unordered_map<uint64_t, std::weak_ptr<Session>> sessions_;
};

}  // namespace facecast::server
