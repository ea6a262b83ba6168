// One client connection: handshake (Hello, Join), then the publisher's read loop or the
// subscriber's bounded write queue. Every member is touched only on the connection's strand;
// Deliver() and Shutdown() may be called from any thread and post to it.
#pragma once

#include <boost/asio/steady_timer.hpp>

#include <cstdint>
#include <deque>
#include <memory>
#include <string>

#include "facecast/proto/stream.pb.h"
#include "handshake.h"
#include "room.h"
#include "transport.h"

namespace facecast::server {

class Session : public std::enable_shared_from_this<Session> {
 public:
  Session(ServerState* state, std::unique_ptr<Transport> transport);
  ~Session();

  uint64_t id() const { return id_; }
  /// Starts the transport handshake, the watchdog and the read loop.
  void Start();
  /// Queues a message for this connection (thread-safe).
  void Deliver(QueueItem item);
  /// Sends CODE_SHUTDOWN and closes after it is written or the grace period (thread-safe).
  void Shutdown();

 private:
  enum class Phase { kStarting, kHello, kJoin, kPublisher, kSubscriber, kClosing, kClosed };

  void OnStarted(boost::system::error_code ec);
  void ReadNext();
  void OnRead(boost::system::error_code ec, std::vector<uint8_t> framed);
  /// Hello and Join go through handshake_; a completed Join enters the room.
  void OnHandshakeMessage(const proto::Envelope& envelope);
  void OnJoined(const HandshakeRequest& request);
  void OnPublisherMessage(proto::Envelope& envelope, std::vector<uint8_t> framed);
  void OnSubscriberMessage(const proto::Envelope& envelope);

  void Enqueue(QueueItem item);
  /// Removes queued items except the one in flight (only frames when `frames_only`).
  void DropPending(bool frames_only, bool count_as_drops);
  void CountDrop();
  void StartWrite();
  void OnWrite(boost::system::error_code ec);

  void ArmWatchdog();
  void OnWatchdog();

  /// Sends Error{code, message} after the message in flight, then closes.
  void Fail(proto::Error::Code code, const std::string& message, int grace_ms = 1000);
  /// Closes the connection at once.
  void Close(const char* reason);
  void LeaveRoom();
  void AccountPush(const QueueItem& item);
  void AccountPop(const QueueItem& item);

  ServerState* const state_;
  std::unique_ptr<Transport> transport_;
  const uint64_t id_;
  const std::string remote_;
  const boost::asio::any_io_executor executor_;
  boost::asio::steady_timer watchdog_;
  Phase phase_ = Phase::kStarting;
  proto::Role role_ = proto::ROLE_UNSPECIFIED;
  Handshake handshake_;
  std::string client_name_;
  std::shared_ptr<Room> room_;
  bool have_header_ = false;
  bool registered_ = false;
  bool reading_ = false;
  bool peer_closed_ = false;

  Clock::time_point created_;
  Clock::time_point last_read_;
  Clock::time_point close_deadline_;

  // Write queue. The front item is in flight while writing_.
  std::deque<QueueItem> queue_;
  bool writing_ = false;
  int live_frames_ = 0;  ///< queued frames that count against the bound (not replays)
  size_t live_bytes_ = 0;
  size_t queued_bytes_ = 0;  ///< all queued items (metrics gauge share)
  int queued_frames_ = 0;
  bool awaiting_keyframe_ = true;  ///< new subscriber or new header: skip until a keyframe
  bool dropping_ = false;          ///< queue overflowed: skip (counted) until a keyframe
  bool behind_ = false;            ///< dropped since the queue was last empty
  Clock::time_point behind_since_;
  uint64_t dropped_ = 0;
};

}  // namespace facecast::server
