// The archive: a Matroska file written and read through libavformat.
//
// Track 1 is the displacement video, track 2 the texture video (ffplay plays it), track 3
// (lossy streams only) the lossless validity mask, then (streams with audio) the Opus audio,
// whose packets precede the displacement block of the frame they travel with; each
// frame's FrameHeader travels as a BlockAdditional (id 1) of its displacement block, and the
// StreamHeader is an attachment named facecast-stream-header.pb. Every frame closes a
// cluster and is flushed, so a writer killed at any moment leaves a file that reads up to
// its last complete frame.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "facecast/codec/encoder.h"
#include "facecast/model/status.h"
#include "facecast/proto/stream.pb.h"

namespace facecast {

struct ArchiveWriterOptions {
  /// Close the Matroska cluster and flush to disk after every frame (durability). When
  /// false, clusters hold up to one GOP and a crash may lose the open one. Default true.
  bool flush_every_frame = true;
  Status Validate() const { return Status::Ok(); }
};

class ArchiveWriter {
 public:
  static Result<std::unique_ptr<ArchiveWriter>> Open(const std::string& path,
                                                     const proto::StreamHeader& header,
                                                     const ArchiveWriterOptions& options = {});
  virtual ~ArchiveWriter() = default;
  virtual Status Write(const EncodedFrame& frame) = 0;
  /// Writes the index (cues) and closes the file; also done by the destructor.
  virtual Status Close() = 0;
};

/// Per-track figures of an archive, gathered while reading.
struct ArchiveTrackStats {
  int64_t packets = 0;
  int64_t bytes = 0;
  int64_t keyframes = 0;
};

/// Where ArchiveReader::Seek put the reader.
struct ArchiveSeek {
  int64_t target_pts = 0;    ///< the frame asked for (frame index)
  int64_t keyframe_pts = 0;  ///< the keyframe the next Read returns (<= target_pts)
  int64_t first_pts = 0;     ///< the first frame with pts >= target_pts (the first to show)
  /// true: positioned by av_seek_frame, since the SeekHead lists Cues (if the Cues were cut
  /// off after Close, libavformat's own search does it: slower, still not growing with the
  /// position, docs/results.md); false: the reader's linear scan from the first frame.
  bool used_cues = false;
};

struct ArchiveReaderOptions {
  /// Largest packet accepted (bytes); larger ones are treated as corruption. Default 64 MiB.
  int64_t max_packet_bytes = 64 << 20;
};

class ArchiveReader {
 public:
  /// Opens and validates the stream header; a file that is not a facecast archive, or one
  /// of an unknown format version, is refused with a clear message.
  static Result<std::unique_ptr<ArchiveReader>> Open(const std::string& path,
                                                     const ArchiveReaderOptions& options = {});
  /// Same, over bytes in memory (used by the fuzz target); `data` must outlive the reader.
  static Result<std::unique_ptr<ArchiveReader>> OpenMemory(
      const uint8_t* data, size_t size, const ArchiveReaderOptions& options = {});
  virtual ~ArchiveReader() = default;

  virtual const proto::StreamHeader& header() const = 0;
  /// Next complete frame in file order; kEndOfStream at the end or where the file is cut.
  virtual Status Read(EncodedFrame* out) = 0;
  /// Positions the reader for decoding from frame `pts` (a frame index: the FrameHeader pts,
  /// in frame periods of 1/fps s from the first frame). The next Read returns the keyframe at
  /// or before `pts`, then the frames after it in file order, so a fresh FrameDecoder decodes
  /// from there; frames with pts < `pts` are the decoder's run-up, the caller drops their
  /// output. Pending partial frames and audio are discarded; every returned frame carries
  /// the audio packets it was written with (audio resumes at the keyframe's audio_pts).
  ///
  /// With Cues (written by ArchiveWriter::Close) the demuxer jumps to the cue point at or
  /// before `pts` (av_seek_frame, AVSEEK_FLAG_BACKWARD): the cost does not grow with the
  /// position. Without usable Cues (a file whose writer was interrupted) the reader falls
  /// back to a linear scan from the first frame: correct, but proportional to `pts`.
  /// In both cases the frames from the keyframe to `pts` are read ahead (demuxed only, at most
  /// one GOP is held) to check that `pts` exists.
  ///
  /// Errors: kInvalidArgument for `pts` < 0, or for `pts` past the last complete frame (the
  /// message names the last frame); the reader's position is then unspecified and another
  /// Seek is needed before reading.
  virtual Result<ArchiveSeek> Seek(int64_t pts) = 0;
  /// Seek to the frame shown at `seconds` (s from the first frame, fractions allowed): frame
  /// floor(seconds * fps), with a 1e-6 frame tolerance so that k / fps lands on frame k.
  Result<ArchiveSeek> SeekSeconds(double seconds);
  virtual ArchiveTrackStats displacement_stats() const = 0;
  virtual ArchiveTrackStats texture_stats() const = 0;
  virtual ArchiveTrackStats mask_stats() const = 0;
  virtual ArchiveTrackStats audio_stats() const = 0;
  /// Duration of the archive in seconds as far as read (or from the container).
  virtual double duration_seconds() const = 0;
};

}  // namespace facecast
