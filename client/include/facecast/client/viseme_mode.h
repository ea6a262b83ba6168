// Viseme mode on the live stream (issue 7, beyond the thesis; docs/synthesis.md §5): instead
// of 3D video a publisher sends its viseme library once (StreamHeader.visemes), then per
// 40 ms frame one viseme packet (EncodeVisemePacket: viseme events and head pose), with the
// Opus audio riding in the frame it starts in; the receiver rebuilds the viseme timeline and
// synthesises the frames (thesis eq. 6.1-6.4). The server relays it like any other stream.
//
// Timing rule (what makes synthesis at once possible): frame f at t = f / fps needs the
// visemes j and k whose middles bracket t (VisemeSynthesiser::Sample), and k may start after
// t. So an event travels in the first frame that needs it: frame f carries every event not
// yet sent up to the first one whose middle lies after t (usually about half a viseme before
// it starts). A keyframe repeats the events from the last one whose middle lies before t,
// with its pose coded against the zero pose, so a receiver that starts there synthesises
// the same frames as one that saw the whole stream.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "facecast/capture/speech/audio.h"
#include "facecast/capture/speech/viseme.h"
#include "facecast/capture/synthesis/speech_synthesis.h"
#include "facecast/capture/synthesis/viseme_library.h"
#include "facecast/codec/audio.h"
#include "facecast/model/geometry.h"
#include "facecast/model/maps.h"
#include "facecast/model/status.h"
#include "facecast/proto/stream.pb.h"

namespace facecast::client {

/// True when `header` announces a viseme-mode stream (StreamHeader.visemes is present).
bool IsVisemeModeHeader(const proto::StreamHeader& header);

// ---------------------------------------------------------------------------------------
// Publisher side.

struct VisemeSourceOptions {
  /// Frames per second of the stream (one viseme packet per frame). Default 25 (the
  /// thesis's synthesis rate, 40 ms packets). 1..240.
  int frame_rate = 25;
  /// Frames from one keyframe to the next. Default 25 (one second). 1..10000.
  int keyframe_interval = 25;
  /// Opus encoding of the audio track (default 16 kbit/s, 20 ms packets).
  AudioEncoderOptions audio;
  /// Step-discontinuity threshold written to the header for the receiver's meshing (mm).
  /// Default 10, as for video streams.
  double mesh_max_edge_mm = 10.0;
  Status Validate() const;
};

/// What a publisher sends: a library, a viseme timeline, a pose per frame and the audio.
struct VisemePerformance {
  std::vector<uint8_t> library;  ///< a viseme library file (FCVL), sent as is
  VisemeTimeline timeline;       ///< sorted, non-overlapping, seconds from the stream start
  /// Head pose of frame k (world from head frame). Frames past the end hold the last pose;
  /// empty = identity pose throughout.
  std::vector<Pose> poses;
  AudioClip audio;  ///< mono speech; no samples = no audio track
};

/// Builds a performance from files as `facecast publish --source visemes` does: the audio
/// file (any format ReadAudioFile reads), phonemes by PocketSphinx (forced alignment of
/// `transcript`, phone recognition when it is empty) mapped to visemes, the library file
/// (at most 15 MiB, so that the header fits a live message; it is read and checked first),
/// and `moving_head` poses, one per 40 ms frame: the procedural head's slow rigid motion
/// standing in for a head tracker (false: identity). Analysis warnings are appended to
/// `warnings` (may be null).
Result<VisemePerformance> LoadVisemePerformance(const std::string& audio_path,
                                                const std::string& library_path,
                                                const std::string& transcript, bool moving_head,
                                                std::vector<std::string>* warnings);

/// Turns a performance into the stream header and one FramePacket per frame, in order.
/// Frames cover [0, end of the last viseme) like VisemeSynthesiser::FrameCount. Viseme times
/// are rounded to 1 ms up front, so timeline() is exactly what a receiver decodes.
class VisemeStreamSource {
 public:
  /// Checks the options, decodes the library (its map geometry goes into the header), checks
  /// and rounds the timeline and encodes the audio (Opus).
  static Result<std::unique_ptr<VisemeStreamSource>> Create(
      VisemePerformance performance, const VisemeSourceOptions& options = {});

  /// Format version, units, map geometry and quantisation range of the library, frame rate,
  /// gop_size = keyframe interval, mesh parameters, audio track (when there is audio) and
  /// visemes.library; no video tracks.
  const proto::StreamHeader& header() const { return header_; }
  int frame_count() const { return frame_count_; }
  int next_frame() const { return next_; }
  bool done() const { return next_ >= frame_count_; }
  /// The timeline with times rounded to 1 ms.
  const VisemeTimeline& timeline() const { return timeline_; }
  /// The pose of frame `index` as sent (before quantisation).
  Pose PoseOf(int index) const;
  /// All audio packets in order (pts in 48 kHz samples), as distributed over the frames.
  const std::vector<AudioPacket>& audio_packets() const { return audio_packets_; }
  /// Events that did not fit a packet's 64 and were sent one frame later (0 in practice).
  int64_t deferred_events() const { return deferred_; }

  /// The next frame: header (pts = frame_index = its number, keyframe, audio_pts), its viseme
  /// packet and audio. A keyframe when one is due or `force_keyframe` (a subscriber asked
  /// for one, or the publisher reconnected). kEndOfStream after the last frame.
  Result<proto::FramePacket> Next(bool force_keyframe = false);

 private:
  VisemeStreamSource() = default;

  VisemeSourceOptions options_;
  proto::StreamHeader header_;
  VisemeTimeline timeline_;
  std::vector<Pose> poses_;
  std::vector<AudioPacket> audio_packets_;
  std::vector<std::vector<size_t>> audio_of_frame_;  ///< indices into audio_packets_
  int frame_count_ = 0;
  int next_ = 0;
  size_t sent_ = 0;  ///< events [0, sent_) have been sent
  Pose previous_pose_;
  int64_t deferred_ = 0;
};

// ---------------------------------------------------------------------------------------
// Receiver side.

struct VisemeReceiverOptions {
  /// Largest library accepted in a header (bytes). Default 16 MiB (the live message cap).
  uint32_t max_library_bytes = 16u << 20;
  /// Largest map and texture width/height accepted, checked before the library is inflated
  /// (17 visemes of 512 x 512 hold about 50 MB decoded). Default 512 each, 8..1024.
  int max_map_dimension = 512;
  int max_texture_dimension = 512;
  /// Blending of the synthesis (default flow-aligned, eq. 6.2-6.4); the frame rate comes
  /// from the header.
  BlendMode blend = BlendMode::kFlowAligned;
  Status Validate() const;
};

/// One decoded frame of a viseme-mode stream, ready to synthesise.
struct VisemeFrameInfo {
  int64_t pts = 0;     ///< frame number (FrameHeader.pts)
  uint32_t index = 0;  ///< FrameHeader.frame_index
  bool keyframe = false;
  Pose pose;                       ///< decoded (quantised) head pose
  std::vector<AudioPacket> audio;  ///< this frame's Opus packets with their pts
};

/// Receives a viseme-mode stream: takes the header, then FramePackets in order, and
/// synthesises EllipsoidFrames. Thread-compatible.
class VisemeReceiver {
 public:
  /// Validates the header (version, units, no video tracks, frame rate, GOP size, mesh
  /// parameters, audio track) and loads the library from its bytes with every size capped:
  /// a corrupt or oversized library is kInvalidData / kResourceExhausted with a message
  /// starting "viseme library". The library's geometry must match the header's map.
  static Result<std::unique_ptr<VisemeReceiver>> Create(const proto::StreamHeader& header,
                                                        const VisemeReceiverOptions& options = {});

  const proto::StreamHeader& header() const { return header_; }
  const VisemeLibrary& library() const { return synthesiser_->library(); }
  /// The viseme events received so far (times in s, rounded to 1 ms by the sender).
  const VisemeTimeline& timeline() const { return timeline_; }
  double frame_rate() const { return frame_rate_; }

  /// Decodes a frame's viseme packet (pose against the previous frame's, or the zero pose
  /// on a keyframe) and merges its events into the timeline. Returns kNeedMoreInput for a
  /// frame skipped while waiting for a keyframe (the first frame, and every frame after a
  /// gap in frame_index or a bad packet), kInvalidData for a malformed packet (the receiver
  /// then waits for the next keyframe). `info` may be null.
  Status Accept(const proto::FramePacket& packet, VisemeFrameInfo* info);
  /// Synthesises an accepted frame: maps from the timeline at pts / frame rate, the
  /// library's ellipsoid moved by the pose, index = pts.
  Result<EllipsoidFrame> Synthesise(const VisemeFrameInfo& info);

  uint64_t frames_accepted() const { return accepted_; }
  uint64_t frames_skipped() const { return skipped_; }
  uint64_t bad_packets() const { return bad_; }

 private:
  VisemeReceiver() = default;
  Status Merge(const std::vector<TimedViseme>& events, bool keyframe);

  proto::StreamHeader header_;
  std::unique_ptr<VisemeSynthesiser> synthesiser_;
  double frame_rate_ = 25;
  VisemeTimeline timeline_;
  Pose previous_pose_;
  bool waiting_keyframe_ = true;
  int64_t last_index_ = -1;
  uint64_t accepted_ = 0, skipped_ = 0, bad_ = 0;
};

}  // namespace facecast::client
