// Where a subscriber's frames go: StreamSink follows a subscribed stream, header after header
// (video or viseme mode, see viseme_mode.h), and writes every frame into a mesh folder or an
// archive, or only checks it (statistics only). `facecast subscribe` drives one from its
// Subscriber callbacks.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "facecast/model/status.h"
#include "facecast/proto/stream.pb.h"

namespace facecast::client {

struct SinkOptions {
  /// Decode (video) or synthesise (viseme mode) every frame into DIR/frame_NNNNNN.ply
  /// (textured mesh). The folder must exist.
  std::string mesh_dir;
  /// Re-mux the coded frames into a Matroska archive (video), or encode the synthesised
  /// frames losslessly with the stream's audio track into a normal archive (viseme mode).
  /// An archive holds one stream: a changed header is an error.
  std::string archive_path;
  // Neither: statistics only (viseme packets are still decoded, not synthesised).
};

/// The viseme-mode figures of the current stream: its frame messages after the header as
/// the server relays them (length prefix + Envelope).
struct VisemeSummary {
  size_t library_bytes = 0;  ///< 0: the current stream is a video stream
  uint64_t frames = 0;
  uint64_t frame_bytes = 0;
  double frame_rate = 25.0;
};

class StreamSink {
 public:
  /// Problems that do not stop the stream (a frame that does not decode or mesh), for people.
  using Warn = std::function<void(const std::string& message)>;
  /// Exactly one of mesh_dir, archive_path, or neither.
  StreamSink(SinkOptions options, Warn warn);
  ~StreamSink();
  StreamSink(const StreamSink&) = delete;
  StreamSink& operator=(const StreamSink&) = delete;

  /// A (new) stream header. An error (invalid header, archive cannot be opened or the header
  /// changed under an archive) should end the subscription.
  Status OnHeader(const proto::StreamHeader& header);
  /// A frame of the current stream. An error (writing failed) should end the subscription.
  Status OnFrame(proto::FramePacket& packet);
  /// Ends the output: with `flush`, the frames the viseme archive encoder still holds are
  /// written; then the archive is closed. The first error.
  Status Finish(bool flush);

  bool stats_only() const;
  uint64_t meshes() const;
  const VisemeSummary& viseme_summary() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace facecast::client
