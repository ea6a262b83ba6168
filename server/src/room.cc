#include "room.h"

#include "facecast/codec/framing.h"
#include "log.h"
#include "session.h"

namespace facecast::server {

void Room::PublishHeader(const Session* publisher, const SharedBuffer& header,
                         Clock::time_point now) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (publisher_.get() != publisher) return;  // a publisher that already left
  StartStreamLocked(header, QueueItem::Kind::kHeader, now);
}

void Room::StartStreamLocked(const SharedBuffer& header_or_end, QueueItem::Kind kind,
                             Clock::time_point now) {
  header_ = kind == QueueItem::Kind::kHeader ? header_or_end : nullptr;
  gop_.clear();
  gop_bytes_ = 0;
  gop_valid_ = false;
  QueueItem item;
  item.buffer = header_or_end;
  item.kind = kind;
  item.received = now;
  for (auto& [id, subscriber] : subscribers_) subscriber->Deliver(item);
}

void Room::PublishFrame(const Session* publisher, const SharedBuffer& frame, bool keyframe,
                        Clock::time_point now) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (publisher_.get() != publisher) return;
  QueueItem item;
  item.buffer = frame;
  item.kind = QueueItem::Kind::kFrame;
  item.keyframe = keyframe;
  item.received = now;

  const ServerOptions& o = state_->options;
  if (keyframe) {
    gop_.clear();
    gop_bytes_ = 0;
    gop_valid_ = true;
  }
  if (gop_valid_) {
    if (static_cast<int>(gop_.size()) < o.gop_cache_frames &&
        gop_bytes_ + frame->size() <= o.gop_cache_bytes) {
      QueueItem cached = item;
      cached.replay = true;
      gop_.push_back(std::move(cached));
      gop_bytes_ += frame->size();
    } else {
      // Too long to cache: late joiners wait for the next keyframe instead.
      gop_.clear();
      gop_bytes_ = 0;
      gop_valid_ = false;
    }
  }
  for (auto& [id, subscriber] : subscribers_) subscriber->Deliver(item);
}

void Room::PublishEnd(const Session* publisher, const SharedBuffer& message,
                      Clock::time_point now) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (publisher_.get() != publisher) return;
  EndStreamLocked(message, now);
}

void Room::EndStreamLocked(const SharedBuffer& message, Clock::time_point now) {
  StartStreamLocked(message, QueueItem::Kind::kEnd, now);
}

SharedBuffer EndOfStreamMessage(const std::string& reason, int64_t last_pts) {
  proto::Envelope envelope;
  envelope.mutable_end_of_stream()->set_reason(reason);
  envelope.mutable_end_of_stream()->set_last_pts(last_pts);
  return std::make_shared<const std::vector<uint8_t>>(FrameMessage(envelope));
}

QueueItem ControlItem(const proto::Envelope& envelope) {
  QueueItem item;
  item.buffer = std::make_shared<const std::vector<uint8_t>>(FrameMessage(envelope));
  item.kind = QueueItem::Kind::kControl;
  return item;
}

bool Room::RequestKeyframe(const std::string& reason) {
  std::lock_guard<std::mutex> lock(mutex_);
  const Clock::time_point now = Clock::now();
  const auto interval = std::chrono::milliseconds(state_->options.keyframe_request_interval_ms);
  if (!publisher_ || (forwarded_once_ && now - last_forward_ < interval)) {
    state_->metrics.keyframe_requests_throttled.fetch_add(1, std::memory_order_relaxed);
    return false;
  }
  forwarded_once_ = true;
  last_forward_ = now;
  proto::Envelope envelope;
  envelope.mutable_keyframe_request()->set_room(name_);
  envelope.mutable_keyframe_request()->set_reason(reason);
  QueueItem item = ControlItem(envelope);
  item.received = now;
  publisher_->Deliver(std::move(item));
  state_->metrics.keyframe_requests_forwarded.fetch_add(1, std::memory_order_relaxed);
  return true;
}

proto::Error::Code ServerState::JoinRoom(const std::string& name, proto::Role role,
                                         const std::shared_ptr<Session>& session,
                                         std::shared_ptr<Room>* room_out, JoinSnapshot* snapshot,
                                         std::string* message) {
  std::lock_guard<std::mutex> rooms_lock(rooms_mutex_);
  auto it = rooms_.find(name);
  std::shared_ptr<Room> room;
  if (it == rooms_.end()) {
    if (static_cast<int>(rooms_.size()) >= options.max_rooms) {
      *message = "server has the maximum of " + std::to_string(options.max_rooms) + " rooms open";
      return proto::Error::CODE_LIMIT;
    }
    room = std::make_shared<Room>(name, this);
  } else {
    room = it->second;
  }
  {
    std::lock_guard<std::mutex> lock(room->mutex_);
    if (role == proto::ROLE_PUBLISH) {
      if (room->publisher_) {
        *message = "room '" + name + "' already has a publisher";
        return proto::Error::CODE_ROOM_BUSY;
      }
      room->publisher_ = session;
      room->forwarded_once_ = false;
      metrics.publishers.fetch_add(1, std::memory_order_relaxed);
    } else {
      if (static_cast<int>(room->subscribers_.size()) >= options.max_subscribers_per_room) {
        *message = "room '" + name + "' has the maximum of " +
                   std::to_string(options.max_subscribers_per_room) + " subscribers";
        return proto::Error::CODE_ROOM_FULL;
      }
      room->subscribers_.emplace(session->id(), session);
      snapshot->header = room->header_;
      if (room->gop_valid_) snapshot->gop = room->gop_;
      metrics.subscribers.fetch_add(1, std::memory_order_relaxed);
    }
  }
  if (it == rooms_.end()) {
    rooms_.emplace(name, room);
    metrics.rooms_open.fetch_add(1, std::memory_order_relaxed);
    Log(LogLevel::kInfo, "room_open", {{"room", name}});
  }
  *room_out = room;
  return proto::Error::CODE_UNSPECIFIED;
}

void ServerState::LeaveRoom(const std::shared_ptr<Room>& room, uint64_t session_id,
                            proto::Role role) {
  std::lock_guard<std::mutex> rooms_lock(rooms_mutex_);
  bool empty = false;
  {
    std::lock_guard<std::mutex> lock(room->mutex_);
    if (role == proto::ROLE_PUBLISH) {
      if (room->publisher_ && room->publisher_->id() == session_id) {
        room->publisher_.reset();
        // A stream still open ends here: its subscribers learn why instead of waiting.
        if (room->header_)
          room->EndStreamLocked(EndOfStreamMessage("publisher disconnected", -1), Clock::now());
        metrics.publishers.fetch_sub(1, std::memory_order_relaxed);
      }
    } else if (room->subscribers_.erase(session_id) > 0) {
      metrics.subscribers.fetch_sub(1, std::memory_order_relaxed);
    }
    empty = room->empty();
  }
  if (empty) {
    auto it = rooms_.find(room->name());
    if (it != rooms_.end() && it->second == room) {
      rooms_.erase(it);
      metrics.rooms_open.fetch_sub(1, std::memory_order_relaxed);
      Log(LogLevel::kInfo, "room_close", {{"room", room->name()}});
    }
  }
}

bool ServerState::Register(uint64_t id, const std::weak_ptr<Session>& session) {
  std::lock_guard<std::mutex> lock(sessions_mutex_);
  if (static_cast<int>(sessions_.size()) >= options.max_connections) return false;
  sessions_.emplace(id, session);
  return true;
}

void ServerState::Unregister(uint64_t id) {
  std::lock_guard<std::mutex> lock(sessions_mutex_);
  sessions_.erase(id);
}

std::vector<std::shared_ptr<Session>> ServerState::Sessions() {
  std::lock_guard<std::mutex> lock(sessions_mutex_);
  std::vector<std::shared_ptr<Session>> out;
  out.reserve(sessions_.size());
  for (auto& [id, weak] : sessions_)
    if (auto s = weak.lock()) out.push_back(std::move(s));
  return out;
}

size_t ServerState::SessionCount() {
  std::lock_guard<std::mutex> lock(sessions_mutex_);
  return sessions_.size();
}

void ServerState::ClearRooms() {
  std::map<std::string, std::shared_ptr<Room>> rooms;
  {
    std::lock_guard<std::mutex> lock(rooms_mutex_);
    rooms.swap(rooms_);
  }
  for (auto& [name, room] : rooms) {
    std::lock_guard<std::mutex> lock(room->mutex_);
    room->publisher_.reset();
    room->subscribers_.clear();
    room->gop_.clear();
  }
}

}  // namespace facecast::server
