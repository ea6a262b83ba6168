// An EllipsoidFrame sequence on disk: a folder with a text manifest (sequence.txt,
// protobuf text format of facecast.proto.SequenceManifest) and per-frame lossless PNGs of
// the packed displacement and texture maps, plus optional ground-truth maps (PFM, mm).
#pragma once

#include <string>
#include <vector>

#include "facecast/model/image_io.h"
#include "facecast/model/maps.h"
#include "facecast/model/status.h"

namespace facecast {

/// Stream-level description of a sequence.
struct SequenceInfo {
  MapGeometry map;
  double range_mm = DisplacementQuantiser::kDefaultRangeMm;
  int texture_width = 512;
  int texture_height = 512;
  int frame_rate_num = 25;
  int frame_rate_den = 1;
  std::string source;  ///< free text, e.g. "procedural head seed 1"
};

/// Writes frames into a folder as they come.
class SequenceWriter {
 public:
  /// Creates `folder` (and parents) and remembers `info`. Fails if it holds a manifest.
  static Result<SequenceWriter> Create(const std::string& folder, const SequenceInfo& info);

  /// Writes one frame; `ground_truth` may be null.
  Status Append(const EllipsoidFrame& frame, const DisplacementMap* ground_truth);
  /// Writes the manifest. Frames appended after the last Finish are not listed.
  Status Finish();

 private:
  std::string folder_;
  SequenceInfo info_;
  std::string manifest_frames_;
  int frames_ = 0;
};

/// Reads a sequence folder written by SequenceWriter.
class SequenceReader {
 public:
  static Result<SequenceReader> Open(const std::string& folder);

  const SequenceInfo& info() const { return info_; }
  int frame_count() const { return static_cast<int>(frames_.size()); }
  Result<EllipsoidFrame> ReadFrame(int index) const;
  /// Ground-truth map of a frame, or an error when the sequence has none.
  Result<DisplacementMap> ReadGroundTruth(int index) const;

 private:
  struct FrameEntry {
    EllipsoidFrame meta;  // everything but the images
    std::string displacement_file, texture_file, ground_truth_file;
  };
  std::string folder_;
  SequenceInfo info_;
  std::vector<FrameEntry> frames_;
};

}  // namespace facecast
