#include "facecast/client/sinks.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <utility>
#include <vector>

#include "facecast/client/viseme_mode.h"
#include "facecast/codec/archive.h"
#include "facecast/codec/audio.h"
#include "facecast/codec/decoder.h"
#include "facecast/codec/encoder.h"
#include "facecast/codec/framing.h"
#include "facecast/codec/mesh.h"
#include "facecast/codec/options.h"

namespace facecast::client {
namespace {

/// Textured meshes DIR/frame_NNNNNN.ply of the current stream's frames.
class MeshFolder {
 public:
  explicit MeshFolder(std::string dir) : dir_(std::move(dir)) {}
  /// The geometry of the stream's frames; max_edge_mm <= 0 keeps the previous threshold.
  void SetStream(const StreamParams& params, double max_edge_mm) {
    params_ = params;
    if (max_edge_mm > 0) triangulation_.max_edge_mm = max_edge_mm;
  }
  /// A frame that does not triangulate is a warning; a file that cannot be written an error.
  Status Write(const EllipsoidFrame& frame, const StreamSink::Warn& warn) {
    Result<Mesh> mesh = TriangulateFrame(frame, params_.map,
                                         DisplacementQuantiser(params_.range_mm), triangulation_);
    if (!mesh.ok()) {
      warn(mesh.status().message());
      return Status::Ok();
    }
    char name[64];
    std::snprintf(name, sizeof(name), "frame_%06u.ply", frame.index);
    FACECAST_RETURN_IF_ERROR(WritePly((std::filesystem::path(dir_) / name).string(), *mesh));
    ++written_;
    return Status::Ok();
  }
  uint64_t written() const { return written_; }

 private:
  std::string dir_;
  StreamParams params_;
  TriangulationOptions triangulation_;
  uint64_t written_ = 0;
};

/// Viseme mode into an archive: the synthesised frames coded losslessly, each with its audio
/// (held by encoder pts until its coded frame comes out). The archive's frames count from 0.
class VisemeArchiveEncoder {
 public:
  static Result<std::unique_ptr<VisemeArchiveEncoder>> Create(const proto::StreamHeader& header,
                                                              const StreamParams& params,
                                                              double samples_per_frame,
                                                              const std::string& path) {
    EncoderOptions options;
    options.gop_size = static_cast<int>(header.gop_size());
    options.mesh_max_edge_mm = header.mesh().max_edge_mm();
    Result<std::unique_ptr<FrameEncoder>> encoder = FrameEncoder::Create(params, options);
    if (!encoder.ok()) return encoder.status().WithContext("viseme mode archive");
    proto::StreamHeader archive_header = (*encoder)->header();
    if (header.has_audio()) *archive_header.mutable_audio() = header.audio();
    Result<std::unique_ptr<ArchiveWriter>> writer = ArchiveWriter::Open(path, archive_header);
    if (!writer.ok()) return writer.status();
    auto result = std::unique_ptr<VisemeArchiveEncoder>(new VisemeArchiveEncoder());
    result->encoder_ = std::move(*encoder);
    result->writer_ = std::move(*writer);
    result->samples_per_frame_ = samples_per_frame;
    return result;
  }

  void set_samples_per_frame(double samples) { samples_per_frame_ = samples; }

  Status Write(const EllipsoidFrame& frame, VisemeFrameInfo& info) {
    // Audio keeps its place relative to its frame.
    const int64_t shift =
        std::llround(static_cast<double>(info.pts - next_pts_) * samples_per_frame_);
    for (AudioPacket& a : info.audio) a.pts -= shift;
    const int64_t audio_pts = info.audio.empty() ? 0 : info.audio.front().pts;
    audio_[next_pts_++] = {audio_pts, std::move(info.audio)};
    Status s = encoder_->SendFrame(&frame);
    if (s.ok()) s = Drain();
    return s.ok() ? s : s.WithContext("viseme mode archive");
  }

  Status Flush() {
    Status s = encoder_->SendFrame(nullptr);
    if (s.ok()) s = Drain();
    return s.ok() ? s : s.WithContext("viseme mode archive");
  }

  ArchiveWriter& writer() { return *writer_; }

 private:
  VisemeArchiveEncoder() = default;

  Status Drain() {
    EncodedFrame coded;
    while (encoder_->ReceiveFrame(&coded).ok()) {
      auto audio = audio_.find(coded.header.pts());
      if (audio != audio_.end()) {
        if (!audio->second.second.empty()) coded.header.set_audio_pts(audio->second.first);
        coded.audio = std::move(audio->second.second);
        audio_.erase(audio);
      }
      FACECAST_RETURN_IF_ERROR(writer_->Write(coded));
    }
    return Status::Ok();
  }

  std::unique_ptr<FrameEncoder> encoder_;
  std::unique_ptr<ArchiveWriter> writer_;
  std::map<int64_t, std::pair<int64_t, std::vector<AudioPacket>>> audio_;
  int64_t next_pts_ = 0;
  double samples_per_frame_ = 0;
};

Status HeaderChanged() {
  return Unsupported("the stream header changed; an archive holds one stream");
}

}  // namespace

struct StreamSink::Impl {
  SinkOptions options;
  Warn warn;
  std::unique_ptr<MeshFolder> meshes;  // with mesh_dir
  proto::StreamHeader current_header;
  // Video streams.
  std::unique_ptr<FrameDecoder> decoder;  // with mesh_dir
  std::unique_ptr<ArchiveWriter> writer;  // with archive_path
  // Viseme mode: the receiver of the current stream and, with archive_path, the encoder.
  std::unique_ptr<VisemeReceiver> visemes;
  std::unique_ptr<VisemeArchiveEncoder> viseme_archive;
  VisemeSummary summary;

  bool archiving() const { return writer || viseme_archive; }
  bool SameStream(const proto::StreamHeader& header) const {
    return header.SerializeAsString() == current_header.SerializeAsString();
  }

  Status OnVisemeHeader(const proto::StreamHeader& header) {
    if (archiving() && !SameStream(header)) return HeaderChanged();
    Result<std::unique_ptr<VisemeReceiver>> receiver = VisemeReceiver::Create(header);
    if (!receiver.ok()) return receiver.status().WithContext("stream header");
    visemes = std::move(*receiver);
    decoder.reset();
    const VisemeLibrary& library = visemes->library();
    StreamParams params;
    params.map = library.map;
    params.range_mm = library.range_mm;
    params.texture_width = library.texture_width;
    params.texture_height = library.texture_height;
    params.frame_rate_num = header.frame_rate().num();
    params.frame_rate_den = header.frame_rate().den();
    if (meshes) meshes->SetStream(params, header.mesh().max_edge_mm());
    const double samples_per_frame = kAudioSampleRateHz / visemes->frame_rate();
    if (viseme_archive) viseme_archive->set_samples_per_frame(samples_per_frame);
    if (!options.archive_path.empty() && !archiving()) {
      Result<std::unique_ptr<VisemeArchiveEncoder>> archive =
          VisemeArchiveEncoder::Create(header, params, samples_per_frame, options.archive_path);
      if (!archive.ok()) return archive.status();
      viseme_archive = std::move(*archive);
    }
    current_header = header;
    summary = VisemeSummary();
    summary.library_bytes = header.visemes().library().size();
    summary.frame_rate = visemes->frame_rate();
    return Status::Ok();
  }

  Status OnVideoHeader(const proto::StreamHeader& header) {
    visemes.reset();
    summary.library_bytes = 0;  // a video stream: no viseme summary
    FACECAST_RETURN_IF_ERROR(ValidateStreamHeader(header).WithContext("stream header"));
    if (!options.archive_path.empty()) {
      if (archiving()) return SameStream(header) ? Status::Ok() : HeaderChanged();
      Result<std::unique_ptr<ArchiveWriter>> w = ArchiveWriter::Open(options.archive_path, header);
      if (!w.ok()) return w.status();
      writer = std::move(*w);
    }
    if (meshes) {
      Result<std::unique_ptr<FrameDecoder>> d = FrameDecoder::Create(header);
      if (!d.ok()) return d.status();
      decoder = std::move(*d);
      meshes->SetStream(StreamParamsFromHeader(header), header.mesh().max_edge_mm());
    }
    current_header = header;
    return Status::Ok();
  }

  Status OnVisemeFrame(proto::FramePacket& packet) {
    proto::Envelope envelope;
    *envelope.mutable_frame() = packet;
    summary.frame_bytes += kFrameLengthBytes + envelope.ByteSizeLong();
    ++summary.frames;
    VisemeFrameInfo info;
    const Status s = visemes->Accept(packet, &info);
    if (s.code() == StatusCode::kNeedMoreInput) return Status::Ok();
    if (!s.ok()) {
      warn("frame " + std::to_string(packet.header().frame_index()) +
           " not decoded: " + s.message());
      return Status::Ok();
    }
    if (!meshes && !viseme_archive) return Status::Ok();
    Result<EllipsoidFrame> frame = visemes->Synthesise(info);
    if (!frame.ok()) return frame.status().WithContext("viseme synthesis");
    if (meshes) FACECAST_RETURN_IF_ERROR(meshes->Write(*frame, warn));
    if (viseme_archive) FACECAST_RETURN_IF_ERROR(viseme_archive->Write(*frame, info));
    return Status::Ok();
  }

  Status OnVideoFrame(proto::FramePacket& packet) {
    if (writer)
      return writer->Write(TakeEncodedFrame(&packet, current_header.audio().frame_samples()));
    if (!decoder) return Status::Ok();
    if (Status s = decoder->SendFrame(TakeEncodedFrame(&packet)); !s.ok()) {
      warn("frame not decoded: " + s.message());
      return Status::Ok();
    }
    EllipsoidFrame frame;
    while (decoder->ReceiveFrame(&frame).ok()) FACECAST_RETURN_IF_ERROR(meshes->Write(frame, warn));
    return Status::Ok();
  }
};

StreamSink::StreamSink(SinkOptions options, Warn warn) : impl_(std::make_unique<Impl>()) {
  impl_->options = std::move(options);
  impl_->warn = std::move(warn);
  if (!impl_->options.mesh_dir.empty())
    impl_->meshes = std::make_unique<MeshFolder>(impl_->options.mesh_dir);
}

StreamSink::~StreamSink() = default;

Status StreamSink::OnHeader(const proto::StreamHeader& header) {
  return IsVisemeModeHeader(header) ? impl_->OnVisemeHeader(header) : impl_->OnVideoHeader(header);
}

Status StreamSink::OnFrame(proto::FramePacket& packet) {
  return impl_->visemes ? impl_->OnVisemeFrame(packet) : impl_->OnVideoFrame(packet);
}

Status StreamSink::Finish(bool flush) {
  Status status;
  if (impl_->viseme_archive && flush) status = impl_->viseme_archive->Flush();
  ArchiveWriter* writer =
      impl_->writer ? impl_->writer.get()
                    : (impl_->viseme_archive ? &impl_->viseme_archive->writer() : nullptr);
  if (writer) {
    if (Status c = writer->Close(); !c.ok() && status.ok()) status = c;
  }
  return status;
}

bool StreamSink::stats_only() const {
  return impl_->options.mesh_dir.empty() && impl_->options.archive_path.empty();
}
uint64_t StreamSink::meshes() const { return impl_->meshes ? impl_->meshes->written() : 0; }
const VisemeSummary& StreamSink::viseme_summary() const { return impl_->summary; }

}  // namespace facecast::client
