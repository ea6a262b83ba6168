#include "facecast/codec/archive.h"

extern "C" {
#include <libavutil/channel_layout.h>
#include <libavutil/intreadwrite.h>
#include <libavutil/mem.h>
#include <libavutil/pixdesc.h>
}

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <deque>
#include <fstream>

#include "av_util.h"
#include "facecast/codec/options.h"

namespace facecast {
namespace {

constexpr const char* kHeaderAttachmentName = "facecast-stream-header.pb";
constexpr const char* kHeaderMimeType = "application/x-protobuf";
constexpr size_t kMaxHeaderBytes = 1u << 20;
// BlockAddID of the FrameHeader (on the displacement block) and of the bi-level mask packet
// (on the texture block): FFmpeg 5.1's Matroska muxer writes BlockAddID 1 only.
constexpr uint64_t kFrameHeaderAdditionId = 1;
constexpr uint64_t kMaskAdditionId = 1;
// 60 ms Opus packets at 1 fps would be 17 per frame; more is corruption or abuse.
constexpr size_t kMaxAudioPacketsPerFrame = 64;
// Seeking: the SeekHead of a closed file lists the Cues (the muxer adds them at Close); it
// sits in the first bytes of the segment. A SeekID element (53 AB, size 84) naming the Cues
// element (1C 53 BB 6B).
constexpr size_t kSeekHeadProbeBytes = 4096;
constexpr uint8_t kCuesSeekEntry[] = {0x53, 0xAB, 0x84, 0x1C, 0x53, 0xBB, 0x6B};

std::string SecondsText(double seconds) {
  char text[32];
  std::snprintf(text, sizeof(text), "%.3f s", seconds);
  return text;
}

bool SeekHeadListsCues(const uint8_t* data, size_t size) {
  const uint8_t* end = data + std::min(size, kSeekHeadProbeBytes);
  return std::search(data, end, std::begin(kCuesSeekEntry), std::end(kCuesSeekEntry)) != end;
}

// Bi-level masks have no Matroska track: their packets ride on the texture blocks.
bool MaskHasTrack(const proto::StreamHeader& header) {
  return header.has_mask() && header.mask().codec() != proto::CODEC_BILEVEL_MASK;
}
bool MaskRidesOnTexture(const proto::StreamHeader& header) {
  return header.has_mask() && header.mask().codec() == proto::CODEC_BILEVEL_MASK;
}

AVCodecID CodecIdOf(proto::Codec codec) {
  switch (codec) {
    case proto::CODEC_FFV1:
      return AV_CODEC_ID_FFV1;
    case proto::CODEC_H264_RGB:
    case proto::CODEC_H264:
      return AV_CODEC_ID_H264;
    case proto::CODEC_HEVC:
      return AV_CODEC_ID_HEVC;
    default:
      return AV_CODEC_ID_NONE;
  }
}

Status SetExtradata(AVCodecParameters* par, const std::string& bytes) {
  if (bytes.empty()) return Status::Ok();
  par->extradata = static_cast<uint8_t*>(av_mallocz(bytes.size() + AV_INPUT_BUFFER_PADDING_SIZE));
  if (!par->extradata) return ResourceExhausted("cannot allocate extradata");
  std::memcpy(par->extradata, bytes.data(), bytes.size());
  par->extradata_size = static_cast<int>(bytes.size());
  return Status::Ok();
}

struct OutputContextDeleter {
  void operator()(AVFormatContext* context) const {
    if (!context) return;
    if (context->pb && !(context->oformat->flags & AVFMT_NOFILE)) avio_closep(&context->pb);
    avformat_free_context(context);
  }
};

class ArchiveWriterImpl final : public ArchiveWriter {
 public:
  ~ArchiveWriterImpl() override { (void)Close(); }

  Status Init(const std::string& path, const proto::StreamHeader& header,
              const ArchiveWriterOptions& options) {
    av::QuietLogs();
    options_ = options;
    header_ = header;
    AVFormatContext* raw = nullptr;
    int error = avformat_alloc_output_context2(&raw, nullptr, "matroska", path.c_str());
    if (error < 0) return av::ToStatus(error, "creating Matroska muxer");
    context_.reset(raw);
    const AVRational frame_time{header.frame_rate().den(), header.frame_rate().num()};
    frame_time_ = frame_time;
    std::vector<const proto::VideoTrack*> tracks = {&header.displacement(), &header.texture()};
    if (MaskHasTrack(header)) tracks.push_back(&header.mask());
    for (const proto::VideoTrack* track : tracks) {
      AVStream* stream = avformat_new_stream(raw, nullptr);
      if (!stream) return ResourceExhausted("cannot add stream");
      AVCodecParameters* par = stream->codecpar;
      par->codec_type = AVMEDIA_TYPE_VIDEO;
      par->codec_id = CodecIdOf(track->codec());
      par->width = static_cast<int>(track->width());
      par->height = static_cast<int>(track->height());
      par->format = av_get_pix_fmt(track->pixel_format().c_str());
      FACECAST_RETURN_IF_ERROR(SetExtradata(par, track->extradata()));
      stream->time_base = frame_time;
      stream->avg_frame_rate = AVRational{header.frame_rate().num(), header.frame_rate().den()};
      const char* title =
          track == &header.texture()
              ? (MaskRidesOnTexture(header) ? "facecast texture (BlockAdditional: validity mask)"
                                            : "facecast texture")
          : track == &header.mask() ? "facecast mask (255 = measured)"
          : header.has_mask()       ? "facecast displacement (windowed, mm)"
                                    : "facecast displacement (24-bit packed, mm)";
      av_dict_set(&stream->metadata, "title", title, 0);
    }
    if (header.has_audio()) {
      const proto::AudioTrack& track = header.audio();
      AVStream* stream = avformat_new_stream(raw, nullptr);
      if (!stream) return ResourceExhausted("cannot add audio stream");
      AVCodecParameters* par = stream->codecpar;
      par->codec_type = AVMEDIA_TYPE_AUDIO;
      par->codec_id = AV_CODEC_ID_OPUS;
      par->sample_rate = static_cast<int>(track.sample_rate());
      av_channel_layout_default(&par->ch_layout, static_cast<int>(track.channels()));
      FACECAST_RETURN_IF_ERROR(SetExtradata(par, track.extradata()));
      // The pre-skip travels in OpusHead only: Matroska's CodecDelay has millisecond
      // resolution and would shift the demuxed timestamps off the 48 kHz grid.
      stream->time_base = AVRational{1, static_cast<int>(track.sample_rate())};
      av_dict_set(&stream->metadata, "title", "facecast audio", 0);
      audio_stream_ = static_cast<int>(raw->nb_streams) - 1;
    }
    std::string serialized;
    if (!header.SerializeToString(&serialized)) return Internal("cannot serialise stream header");
    AVStream* attachment = avformat_new_stream(raw, nullptr);
    if (!attachment) return ResourceExhausted("cannot add attachment");
    attachment->codecpar->codec_type = AVMEDIA_TYPE_ATTACHMENT;
    attachment->codecpar->codec_id = AV_CODEC_ID_BIN_DATA;
    FACECAST_RETURN_IF_ERROR(SetExtradata(attachment->codecpar, serialized));
    av_dict_set(&attachment->metadata, "filename", kHeaderAttachmentName, 0);
    av_dict_set(&attachment->metadata, "mimetype", kHeaderMimeType, 0);
    av_dict_set(&raw->metadata, "facecast_format_version",
                std::to_string(header.format_version()).c_str(), 0);
    av_dict_set(&raw->metadata, "encoder", header.encoder().c_str(), 0);

    error = avio_open(&raw->pb, path.c_str(), AVIO_FLAG_WRITE);
    if (error < 0) return IoError("cannot create " + path + ": " + av::ErrorString(error));
    AVDictionary* mux_options = nullptr;
    if (!options.flush_every_frame) {
      const std::string limit =
          std::to_string(static_cast<int64_t>(header.gop_size()) * 1000 *
                         header.frame_rate().den() / header.frame_rate().num());
      av_dict_set(&mux_options, "cluster_time_limit", limit.c_str(), 0);
    }
    error = avformat_write_header(raw, &mux_options);
    av_dict_free(&mux_options);
    if (error < 0) return av::ToStatus(error, "writing Matroska header");
    header_written_ = true;
    packet_.reset(av_packet_alloc());
    if (!packet_) return ResourceExhausted("cannot allocate packet");
    avio_flush(raw->pb);
    return Status::Ok();
  }

  Status Write(const EncodedFrame& frame) override {
    if (!context_) return InvalidArgument("archive is closed");
    if (frame.displacement.empty() || frame.texture.empty() ||
        header_.has_mask() != !frame.mask.empty())
      return InvalidArgument("frame lacks a packet of one of the stream's tracks");
    if (!frame.audio.empty() && audio_stream_ < 0)
      return InvalidArgument("frame carries audio but the stream header has no audio track");
    if (frame.audio.size() > kMaxAudioPacketsPerFrame)
      return InvalidArgument("frame carries more than " + std::to_string(kMaxAudioPacketsPerFrame) +
                             " audio packets");
    // Audio first: a reader collects audio packets until the displacement block that opens
    // the frame they travel with.
    for (size_t k = 0; k < frame.audio.size(); ++k) {
      const int64_t pts =
          frame.header.audio_pts() + static_cast<int64_t>(k) * header_.audio().frame_samples();
      FACECAST_RETURN_IF_ERROR(WriteAudioPacket(frame.audio[k].data, pts));
    }
    std::string serialized;
    if (!frame.header.SerializeToString(&serialized))
      return Internal("cannot serialise frame header");
    const auto* header_bytes = reinterpret_cast<const uint8_t*>(serialized.data());
    FACECAST_RETURN_IF_ERROR(WritePacket(0, frame, frame.displacement, kFrameHeaderAdditionId,
                                         header_bytes, serialized.size()));
    if (MaskRidesOnTexture(header_)) {
      FACECAST_RETURN_IF_ERROR(WritePacket(1, frame, frame.texture, kMaskAdditionId,
                                           frame.mask.data(), frame.mask.size()));
    } else {
      FACECAST_RETURN_IF_ERROR(WritePacket(1, frame, frame.texture, 0, nullptr, 0));
    }
    if (MaskHasTrack(header_))
      FACECAST_RETURN_IF_ERROR(WritePacket(2, frame, frame.mask, 0, nullptr, 0));
    if (options_.flush_every_frame) {
      // A null packet closes the cluster; then everything up to this frame is on disk.
      const int error = av_write_frame(context_.get(), nullptr);
      if (error < 0) return av::ToStatus(error, "flushing cluster");
      avio_flush(context_->pb);
      if (context_->pb->error < 0)
        return IoError("write failed: " + av::ErrorString(context_->pb->error));
    }
    return Status::Ok();
  }

  Status Close() override {
    if (!context_) return Status::Ok();
    if (!header_written_) {  // Open failed part-way: nothing to finish
      context_.reset();
      return Status::Ok();
    }
    const int error = av_write_trailer(context_.get());
    context_.reset();
    if (error < 0) return av::ToStatus(error, "writing Matroska index");
    return Status::Ok();
  }

 private:
  // Writes one block; `additional` (when not null) becomes its BlockAdditional `id`.
  Status WritePacket(int stream_index, const EncodedFrame& frame, const std::vector<uint8_t>& data,
                     uint64_t id, const uint8_t* additional, size_t additional_size) {
    AVPacket* p = packet_.get();
    if (const int e = av_new_packet(p, static_cast<int>(data.size())); e < 0)
      return av::ToStatus(e, "packet");
    std::memcpy(p->data, data.data(), data.size());
    p->stream_index = stream_index;
    AVStream* stream = context_->streams[stream_index];
    p->pts = p->dts = av_rescale_q(frame.header.pts(), frame_time_, stream->time_base);
    p->duration = av_rescale_q(1, frame_time_, stream->time_base);
    if (frame.header.keyframe()) p->flags |= AV_PKT_FLAG_KEY;
    if (additional) {
      uint8_t* side =
          av_packet_new_side_data(p, AV_PKT_DATA_MATROSKA_BLOCKADDITIONAL, 8 + additional_size);
      if (!side) {
        av_packet_unref(p);
        return ResourceExhausted("side data");
      }
      AV_WB64(side, id);
      std::memcpy(side + 8, additional, additional_size);
    }
    const int error = av_write_frame(context_.get(), p);
    av_packet_unref(p);
    if (error < 0) return av::ToStatus(error, "writing packet");
    return Status::Ok();
  }

  Status WriteAudioPacket(const std::vector<uint8_t>& data, int64_t pts) {
    if (data.empty()) return InvalidArgument("empty audio packet");
    AVPacket* p = packet_.get();
    if (const int e = av_new_packet(p, static_cast<int>(data.size())); e < 0)
      return av::ToStatus(e, "audio packet");
    std::memcpy(p->data, data.data(), data.size());
    p->stream_index = audio_stream_;
    const AVRational sample_time{1, static_cast<int>(header_.audio().sample_rate())};
    AVStream* stream = context_->streams[audio_stream_];
    p->pts = p->dts = av_rescale_q(pts, sample_time, stream->time_base);
    p->duration = av_rescale_q(header_.audio().frame_samples(), sample_time, stream->time_base);
    p->flags |= AV_PKT_FLAG_KEY;
    const int error = av_write_frame(context_.get(), p);
    av_packet_unref(p);
    if (error < 0) return av::ToStatus(error, "writing audio packet");
    return Status::Ok();
  }

  std::unique_ptr<AVFormatContext, OutputContextDeleter> context_;
  av::PacketPtr packet_;
  int audio_stream_ = -1;
  ArchiveWriterOptions options_;
  proto::StreamHeader header_;
  AVRational frame_time_{1, 25};
  bool header_written_ = false;
};

class ArchiveReaderImpl final : public ArchiveReader {
 public:
  Status Init(const std::string* path, const uint8_t* data, size_t size,
              const ArchiveReaderOptions& options) {
    av::QuietLogs();
    options_ = options;
    ProbeCues(path, data, size);
    AVFormatContext* raw = avformat_alloc_context();
    if (!raw) return ResourceExhausted("cannot allocate demuxer");
    if (!path) {
      memory_ = std::make_unique<av::MemoryReader>(av::MemoryReader{data, size, 0});
      Result<av::IoContextPtr> io = av::OpenMemoryIo(memory_.get());
      if (!io.ok()) {
        avformat_free_context(raw);
        return io.status();
      }
      io_ = std::move(*io);
      raw->pb = io_.get();
      raw->flags |= AVFMT_FLAG_CUSTOM_IO;
    }
    const AVInputFormat* matroska = av_find_input_format("matroska");
    const std::string name = path ? *path : "<memory>";
    // avformat_open_input frees `raw` on failure.
    int error = avformat_open_input(&raw, path ? path->c_str() : nullptr, matroska, nullptr);
    if (error < 0)
      return InvalidData(name + " is not a readable Matroska file: " + av::ErrorString(error));
    context_.reset(raw);
    // Locate the facecast stream header attachment and the two video tracks.
    const AVStream* attachment = nullptr;
    for (unsigned k = 0; k < raw->nb_streams; ++k) {
      const AVStream* s = raw->streams[k];
      if (s->codecpar->codec_type == AVMEDIA_TYPE_ATTACHMENT) {
        const AVDictionaryEntry* filename = av_dict_get(s->metadata, "filename", nullptr, 0);
        if (filename && std::strcmp(filename->value, kHeaderAttachmentName) == 0) attachment = s;
      } else if (s->codecpar->codec_type == AVMEDIA_TYPE_VIDEO) {
        if (displacement_stream_ < 0)
          displacement_stream_ = static_cast<int>(k);
        else if (texture_stream_ < 0)
          texture_stream_ = static_cast<int>(k);
        else if (mask_stream_ < 0)
          mask_stream_ = static_cast<int>(k);
      } else if (s->codecpar->codec_type == AVMEDIA_TYPE_AUDIO && audio_stream_ < 0 &&
                 s->codecpar->codec_id == AV_CODEC_ID_OPUS) {
        audio_stream_ = static_cast<int>(k);
      }
    }
    if (!attachment)
      return InvalidData(name + " is not a facecast archive (no " + kHeaderAttachmentName +
                         " attachment)");
    if (attachment->codecpar->extradata_size <= 0 ||
        static_cast<size_t>(attachment->codecpar->extradata_size) > kMaxHeaderBytes)
      return InvalidData(name + ": stream header attachment is empty or larger than 1 MiB");
    if (!header_.ParseFromArray(attachment->codecpar->extradata,
                                attachment->codecpar->extradata_size))
      return InvalidData(name + ": stream header attachment is not a valid StreamHeader");
    Status valid = ValidateStreamHeader(header_);
    if (!valid.ok()) return valid.WithContext(name);
    if (displacement_stream_ < 0 || texture_stream_ < 0 ||
        (MaskHasTrack(header_) && mask_stream_ < 0))
      return InvalidData(name + ": archive lacks one of the tracks its stream header announces");
    if (!MaskHasTrack(header_)) mask_stream_ = -1;
    mask_on_texture_ = MaskRidesOnTexture(header_);
    if (header_.has_audio() && audio_stream_ < 0)
      return InvalidData(name + ": archive lacks the audio track its stream header announces");
    if (!header_.has_audio()) audio_stream_ = -1;
    for (int index : {displacement_stream_, texture_stream_, mask_stream_}) {
      if (index < 0) continue;
      const AVCodecParameters* par = raw->streams[index]->codecpar;
      const proto::VideoTrack& track = index == displacement_stream_ ? header_.displacement()
                                       : index == texture_stream_    ? header_.texture()
                                                                     : header_.mask();
      if (par->width != static_cast<int>(track.width()) ||
          par->height != static_cast<int>(track.height()) ||
          par->codec_id != CodecIdOf(track.codec()))
        return InvalidData(name + ": Matroska track parameters contradict the stream header");
      // The muxer stores H.264/HEVC packets length-prefixed with an avcC/hvcC record; the
      // decoder must be configured with the container's record, not the encoder's Annex B.
      proto::VideoTrack* mutable_track = index == displacement_stream_
                                             ? header_.mutable_displacement()
                                         : index == texture_stream_ ? header_.mutable_texture()
                                                                    : header_.mutable_mask();
      if (par->extradata_size > 0 && static_cast<size_t>(par->extradata_size) <= kMaxHeaderBytes)
        mutable_track->set_extradata(par->extradata, static_cast<size_t>(par->extradata_size));
    }
    frame_time_ = AVRational{header_.frame_rate().den(), header_.frame_rate().num()};
    packet_.reset(av_packet_alloc());
    if (!packet_) return ResourceExhausted("cannot allocate packet");
    return Status::Ok();
  }

  const proto::StreamHeader& header() const override { return header_; }

  Status Read(EncodedFrame* out) override {
    if (!replay_.empty()) {  // frames a Seek read ahead
      *out = std::move(replay_.front());
      replay_.pop_front();
      return Status::Ok();
    }
    if (!context_) return IoError("the archive could not be reopened; Seek again");
    for (;;) {
      AVPacket* p = packet_.get();
      const int error = av_read_frame(context_.get(), p);
      if (error < 0) {
        // End of file, or a file cut short by an interrupted writer: what was complete has
        // been returned.
        if (error == AVERROR_EOF || error == AVERROR_INVALIDDATA || error == AVERROR(EIO))
          return EndOfStream();
        return av::ToStatus(error, "reading archive");
      }
      struct Unref {
        AVPacket* p;
        ~Unref() { av_packet_unref(p); }
      } unref{p};
      if (p->stream_index != displacement_stream_ && p->stream_index != texture_stream_ &&
          p->stream_index != mask_stream_ && p->stream_index != audio_stream_)
        continue;
      if (p->size <= 0 || p->size > options_.max_packet_bytes)
        return InvalidData("archive packet of " + std::to_string(p->size) +
                           " bytes outside the accepted size");
      const AVStream* stream = context_->streams[p->stream_index];
      if (p->stream_index == audio_stream_) {
        Count(&audio_stats_, p);
        if (pending_audio_.size() >= kMaxAudioPacketsPerFrame)
          return InvalidData("more than " + std::to_string(kMaxAudioPacketsPerFrame) +
                             " audio packets without a video frame");
        pending_audio_.push_back(AudioPacket{std::vector<uint8_t>(p->data, p->data + p->size), 0});
        continue;
      }
      const int64_t pts =
          p->pts == AV_NOPTS_VALUE
              ? -1
              : av_rescale_q_rnd(p->pts, stream->time_base, frame_time_, AV_ROUND_NEAR_INF);
      if (p->stream_index == displacement_stream_) {
        size_t side_size = 0;
        const uint8_t* side =
            av_packet_get_side_data(p, AV_PKT_DATA_MATROSKA_BLOCKADDITIONAL, &side_size);
        if (!side || side_size < 8 || AV_RB64(side) != kFrameHeaderAdditionId)
          return InvalidData("displacement block without its frame header");
        pending_ = EncodedFrame{};
        if (!pending_.header.ParseFromArray(side + 8, static_cast<int>(side_size - 8)))
          return InvalidData("corrupted frame header");
        if (pending_.header.pts() != pts)
          return InvalidData("frame header pts " + std::to_string(pending_.header.pts()) +
                             " contradicts the block timestamp");
        pending_.displacement.assign(p->data, p->data + p->size);
        pending_.audio = std::move(pending_audio_);
        pending_audio_.clear();
        // Like the live framing: packet k starts at audio_pts + k * frame_samples.
        for (size_t k = 0; k < pending_.audio.size(); ++k)
          pending_.audio[k].pts = pending_.header.audio_pts() +
                                  static_cast<int64_t>(k) * header_.audio().frame_samples();
        pending_pts_ = pts;
        has_pending_ = true;
        Count(&displacement_stats_, p);
      } else {
        const bool texture = p->stream_index == texture_stream_;
        Count(texture ? &texture_stats_ : &mask_stats_, p);
        if (texture && mask_on_texture_) {
          size_t side_size = 0;
          const uint8_t* side =
              av_packet_get_side_data(p, AV_PKT_DATA_MATROSKA_BLOCKADDITIONAL, &side_size);
          if (!side || side_size <= 8 || AV_RB64(side) != kMaskAdditionId ||
              side_size - 8 > static_cast<size_t>(options_.max_packet_bytes))
            return InvalidData("texture block without its mask packet");
          ++mask_stats_.packets;
          mask_stats_.bytes += static_cast<int64_t>(side_size - 8);
          if (p->flags & AV_PKT_FLAG_KEY) ++mask_stats_.keyframes;
          if (has_pending_ && pts == pending_pts_) pending_.mask.assign(side + 8, side + side_size);
        }
        if (!has_pending_ || pts != pending_pts_) continue;  // orphan packet
        (texture ? pending_.texture : pending_.mask).assign(p->data, p->data + p->size);
      }
      if (has_pending_ && !pending_.texture.empty() &&
          ((mask_stream_ < 0 && !mask_on_texture_) || !pending_.mask.empty())) {
        has_pending_ = false;
        last_pts_ = pending_.header.pts();
        *out = std::move(pending_);
        return Status::Ok();
      }
    }
  }

  Result<ArchiveSeek> Seek(int64_t pts) override {
    if (pts < 0)
      return InvalidArgument("cannot seek to frame " + std::to_string(pts) +
                             ": before the first frame");
    ArchiveSeek seek;
    seek.target_pts = pts;
    if (has_cues_ && context_) {
      DropPending();
      const AVStream* stream = context_->streams[displacement_stream_];
      const int64_t ts = av_rescale_q(pts, frame_time_, stream->time_base);
      if (av_seek_frame(context_.get(), displacement_stream_, ts, AVSEEK_FLAG_BACKWARD) >= 0) {
        seek.used_cues = true;
        Status scanned = ScanTo(&seek);
        // Landed on a keyframe at or before the target: done (a target past the end is
        // refused here too, once the tail was read).
        if (scanned.ok() || scanned.code() == StatusCode::kInvalidArgument) {
          if (!scanned.ok()) return scanned;
          return seek;
        }
      }
      seek.used_cues = false;  // index unusable: scan instead
    }
    FACECAST_RETURN_IF_ERROR(Rewind());
    FACECAST_RETURN_IF_ERROR(ScanTo(&seek));
    return seek;
  }

  ArchiveTrackStats displacement_stats() const override { return displacement_stats_; }
  ArchiveTrackStats texture_stats() const override { return texture_stats_; }
  ArchiveTrackStats mask_stats() const override { return mask_stats_; }
  ArchiveTrackStats audio_stats() const override { return audio_stats_; }
  double duration_seconds() const override {
    if (context_ && context_->duration > 0)
      return context_->duration / static_cast<double>(AV_TIME_BASE);
    return last_pts_ < 0 ? 0 : (last_pts_ + 1) * av_q2d(frame_time_);
  }

 private:
  // Whether the file's SeekHead lists Cues (see SeekHeadListsCues).
  void ProbeCues(const std::string* path, const uint8_t* data, size_t size) {
    if (path) {
      path_ = *path;
      std::ifstream file(*path, std::ios::binary);
      std::vector<char> head(kSeekHeadProbeBytes);
      file.read(head.data(), static_cast<std::streamsize>(head.size()));
      const auto got = static_cast<size_t>(std::max<std::streamsize>(file.gcount(), 0));
      has_cues_ = SeekHeadListsCues(reinterpret_cast<const uint8_t*>(head.data()), got);
    } else {
      has_cues_ = SeekHeadListsCues(data, size);
    }
  }

  void DropPending() {
    replay_.clear();
    has_pending_ = false;
    pending_audio_.clear();
  }

  // Reopens the demuxer on the first cluster (the linear scan's start).
  Status Rewind() {
    DropPending();
    context_.reset();
    AVFormatContext* raw = avformat_alloc_context();
    if (!raw) return ResourceExhausted("cannot allocate demuxer");
    if (memory_) {
      memory_->position = 0;
      io_.reset();
      Result<av::IoContextPtr> io = av::OpenMemoryIo(memory_.get());
      if (!io.ok()) {
        avformat_free_context(raw);
        return io.status();
      }
      io_ = std::move(*io);
      raw->pb = io_.get();
      raw->flags |= AVFMT_FLAG_CUSTOM_IO;
    }
    const int error = avformat_open_input(&raw, memory_ ? nullptr : path_.c_str(),
                                          av_find_input_format("matroska"), nullptr);
    if (error < 0) return av::ToStatus(error, "reopening the archive to scan it");
    context_.reset(raw);
    if (static_cast<int>(raw->nb_streams) <=
        std::max({displacement_stream_, texture_stream_, mask_stream_, audio_stream_}))
      return InvalidData("archive changed while reading");
    return Status::Ok();
  }

  // Reads from the current position to the first frame with pts >= seek->target_pts and
  // holds the frames from the last keyframe at or before the target in replay_. Fails with
  // kInvalidData when the first frame read is not such a keyframe (a bad index) and with
  // kInvalidArgument when the file ends first.
  Status ScanTo(ArchiveSeek* seek) {
    const int64_t target = seek->target_pts;
    // A GOP longer than announced is tolerated up to this many frames.
    const size_t cap = 4 * static_cast<size_t>(std::max<uint32_t>(header_.gop_size(), 1)) + 16;
    std::deque<EncodedFrame> held;
    int64_t last = -1;
    for (;;) {
      EncodedFrame frame;
      Status s = Read(&frame);
      if (s.code() == StatusCode::kEndOfStream) {
        if (last < 0 && seek->used_cues) return InvalidData("the index points past the frames");
        const double fps = av_q2d(AVRational{frame_time_.den, frame_time_.num});
        return InvalidArgument("frame " + std::to_string(target) + " (at " +
                               SecondsText(target / fps) + ") is past the end of the archive" +
                               (last < 0 ? std::string(", which holds no complete frame")
                                         : " (last complete frame " + std::to_string(last) +
                                               ", which ends at " + SecondsText((last + 1) / fps) +
                                               ")"));
      }
      FACECAST_RETURN_IF_ERROR(s);
      const int64_t pts = frame.header.pts();
      if (last < 0 && seek->used_cues && (!frame.header.keyframe() || pts > target))
        return InvalidData("the index did not lead to a keyframe at or before the target");
      last = pts;
      if (frame.header.keyframe() && pts <= target) held.clear();
      if (held.empty() && !frame.header.keyframe()) continue;  // not decodable from here
      held.push_back(std::move(frame));
      if (pts >= target) break;
      if (held.size() > cap)
        return InvalidData("no keyframe for " + std::to_string(held.size()) + " frames");
    }
    seek->keyframe_pts = held.front().header.pts();
    seek->first_pts = held.back().header.pts();
    replay_ = std::move(held);
    return Status::Ok();
  }

  static void Count(ArchiveTrackStats* stats, const AVPacket* p) {
    ++stats->packets;
    stats->bytes += p->size;
    if (p->flags & AV_PKT_FLAG_KEY) ++stats->keyframes;
  }

  ArchiveReaderOptions options_;
  std::string path_;  // empty for OpenMemory
  bool has_cues_ = false;
  std::deque<EncodedFrame> replay_;  // frames Seek read ahead, returned first by Read
  std::unique_ptr<av::MemoryReader> memory_;
  av::IoContextPtr io_;
  av::InputContextPtr context_;
  av::PacketPtr packet_;
  proto::StreamHeader header_;
  int displacement_stream_ = -1, texture_stream_ = -1, mask_stream_ = -1, audio_stream_ = -1;
  bool mask_on_texture_ = false;  // CODEC_BILEVEL_MASK: mask packets in the texture blocks
  std::vector<AudioPacket> pending_audio_;  // audio read ahead of its frame's displacement
  AVRational frame_time_{1, 25};
  EncodedFrame pending_;
  int64_t pending_pts_ = -1;
  bool has_pending_ = false;
  int64_t last_pts_ = -1;
  ArchiveTrackStats displacement_stats_, texture_stats_, mask_stats_, audio_stats_;
};

}  // namespace

Result<ArchiveSeek> ArchiveReader::SeekSeconds(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0)
    return InvalidArgument("cannot seek to " + std::to_string(seconds) + " s");
  const proto::Rational& rate = header().frame_rate();
  const double frame = seconds * rate.num() / rate.den();
  if (frame > 1e15) return InvalidArgument("seek time out of range");
  return Seek(static_cast<int64_t>(std::floor(frame + 1e-6)));
}

Result<std::unique_ptr<ArchiveWriter>> ArchiveWriter::Open(const std::string& path,
                                                           const proto::StreamHeader& header,
                                                           const ArchiveWriterOptions& options) {
  FACECAST_RETURN_IF_ERROR(ValidateStreamHeader(header));
  FACECAST_RETURN_IF_ERROR(options.Validate());
  auto writer = std::make_unique<ArchiveWriterImpl>();
  FACECAST_RETURN_IF_ERROR(writer->Init(path, header, options));
  return std::unique_ptr<ArchiveWriter>(std::move(writer));
}

Result<std::unique_ptr<ArchiveReader>> ArchiveReader::Open(const std::string& path,
                                                           const ArchiveReaderOptions& options) {
  auto reader = std::make_unique<ArchiveReaderImpl>();
  FACECAST_RETURN_IF_ERROR(reader->Init(&path, nullptr, 0, options));
  return std::unique_ptr<ArchiveReader>(std::move(reader));
}

Result<std::unique_ptr<ArchiveReader>> ArchiveReader::OpenMemory(
    const uint8_t* data, size_t size, const ArchiveReaderOptions& options) {
  auto reader = std::make_unique<ArchiveReaderImpl>();
  FACECAST_RETURN_IF_ERROR(reader->Init(nullptr, data, size, options));
  return std::unique_ptr<ArchiveReader>(std::move(reader));
}

}  // namespace facecast
