#include "pipeline.h"

#include <cmath>
#include <cstdio>

#include "args.h"
#include "facecast/capture/speech/audio.h"

namespace facecast::tools {

Result<AudioSource> EncodeAudioFile(const std::string& path, const AudioEncoderOptions& options) {
  AudioReadOptions read;
  read.target_rate_hz = kAudioSampleRateHz;
  Result<AudioClip> clip = ReadAudioFile(path, read);
  if (!clip.ok()) return clip.status().WithContext(path);
  AudioSource source;
  Result<std::vector<AudioPacket>> packets = EncodeAudioClip(
      clip->samples.data(), clip->samples.size(), clip->sample_rate_hz, 1, options, &source.track);
  if (!packets.ok()) return packets.status().WithContext(path);
  source.packets = std::move(*packets);
  return source;
}

Status EncodeToArchive(const StreamParams& params, const EncoderOptions& options, int count,
                       const std::function<Result<EllipsoidFrame>(int)>& next,
                       const std::string& archive_path, EncodeStats* stats,
                       const AudioSource* audio) {
  Result<std::unique_ptr<FrameEncoder>> encoder = FrameEncoder::Create(params, options);
  if (!encoder.ok()) return encoder.status();
  // Opened with the first coded frame: a lossy stream's header is complete only then.
  std::unique_ptr<ArchiveWriter> writer;
  Progress progress("encode", count);
  // One coded frame is held back so that it takes the audio packets starting before the
  // next one, and the last frame takes the rest.
  EncodedFrame held;
  bool holding = false;
  size_t next_packet = 0;
  auto write_held = [&](int64_t next_pts) -> Status {
    if (!holding) return Status::Ok();
    holding = false;
    if (audio) {
      while (next_packet < audio->packets.size() &&
             (next_pts < 0 ||
              VideoFrameOfAudioPts(audio->packets[next_packet].pts, params.frame_rate_num,
                                   params.frame_rate_den) < next_pts)) {
        if (held.audio.empty()) held.header.set_audio_pts(audio->packets[next_packet].pts);
        stats->audio_bytes += static_cast<int64_t>(audio->packets[next_packet].data.size());
        held.audio.push_back(audio->packets[next_packet++]);
      }
    }
    return writer->Write(held);
  };
  auto drain = [&]() -> Status {
    for (;;) {
      EncodedFrame coded;
      const double start = NowSeconds();
      Status status = (*encoder)->ReceiveFrame(&coded);
      stats->encode_seconds += NowSeconds() - start;
      if (status.code() == StatusCode::kNeedMoreInput || status.code() == StatusCode::kEndOfStream)
        return Status::Ok();
      FACECAST_RETURN_IF_ERROR(status);
      ++stats->frames;
      stats->keyframes += coded.header.keyframe() ? 1 : 0;
      stats->displacement_bytes += static_cast<int64_t>(coded.displacement.size());
      stats->texture_bytes += static_cast<int64_t>(coded.texture.size());
      stats->mask_bytes += static_cast<int64_t>(coded.mask.size());
      stats->metadata_bytes += static_cast<int64_t>(coded.header.ByteSizeLong());
      stats->frame_bits.push_back(
          8.0 * static_cast<double>(coded.displacement.size() + coded.texture.size() +
                                    coded.mask.size() + coded.header.ByteSizeLong()));
      if (!writer) {
        proto::StreamHeader header = (*encoder)->header();
        if (audio) *header.mutable_audio() = audio->track;
        Result<std::unique_ptr<ArchiveWriter>> opened = ArchiveWriter::Open(archive_path, header);
        if (!opened.ok()) return opened.status();
        writer = std::move(*opened);
      }
      FACECAST_RETURN_IF_ERROR(write_held(coded.header.pts()));
      held = std::move(coded);
      holding = true;
    }
  };
  for (int k = 0; k < count; ++k) {
    Result<EllipsoidFrame> frame = next(k);
    if (!frame.ok()) return frame.status();
    const double start = NowSeconds();
    Status sent = (*encoder)->SendFrame(&*frame);
    stats->encode_seconds += NowSeconds() - start;
    FACECAST_RETURN_IF_ERROR(sent.WithContext("frame " + std::to_string(k)));
    FACECAST_RETURN_IF_ERROR(drain());
    progress.Update(k + 1);
  }
  const double start = NowSeconds();
  Status flushed = (*encoder)->SendFrame(nullptr);
  stats->encode_seconds += NowSeconds() - start;
  FACECAST_RETURN_IF_ERROR(flushed);
  FACECAST_RETURN_IF_ERROR(drain());
  progress.Finish();
  if (!writer) return InvalidData("no frame was encoded");
  if (audio) {
    // The last frame takes the rest, up to the archive's per-frame cap (about 1 s at 20 ms).
    const size_t left = audio->packets.size() - std::min(next_packet, audio->packets.size());
    const size_t cap =
        60 - std::min<size_t>(60, 2 * audio->packets.size() / std::max(stats->frames, 1));
    if (left > cap)
      return InvalidArgument(
          "the audio runs " +
          std::to_string(left * audio->track.frame_samples() / kAudioSampleRateHz) +
          " s past the last video frame; trim it or add frames");
  }
  FACECAST_RETURN_IF_ERROR(write_held(-1));
  stats->final = (*encoder)->stats();
  return writer->Close();
}

Status DecodeArchive(
    const std::string& archive_path,
    const std::function<Status(const proto::StreamHeader&, EllipsoidFrame&&)>& on_frame,
    int* frames, double* decode_seconds, std::vector<int16_t>* audio_pcm) {
  Result<std::unique_ptr<ArchiveReader>> reader = ArchiveReader::Open(archive_path);
  if (!reader.ok()) return reader.status();
  const proto::StreamHeader& header = (*reader)->header();
  Result<std::unique_ptr<FrameDecoder>> decoder = FrameDecoder::Create(header);
  if (!decoder.ok()) return decoder.status();
  std::unique_ptr<AudioDecoder> audio_decoder;
  if (audio_pcm && header.has_audio()) {
    Result<std::unique_ptr<AudioDecoder>> created = AudioDecoder::Create(header.audio());
    if (!created.ok()) return created.status();
    audio_decoder = std::move(*created);
  }
  int count = 0;
  if (frames) *frames = 0;
  for (;;) {
    EncodedFrame coded;
    Status status = (*reader)->Read(&coded);
    if (status.code() == StatusCode::kEndOfStream) break;
    FACECAST_RETURN_IF_ERROR(status);
    if (audio_decoder) {
      const size_t per_packet = header.audio().frame_samples() * header.audio().channels();
      for (const AudioPacket& packet : coded.audio) {
        const size_t before = audio_pcm->size();
        if (!audio_decoder->Decode(packet.data, audio_pcm).ok()) {
          audio_pcm->resize(before);
          audio_pcm->resize(before + per_packet, 0);  // conceal a corrupted packet
        }
      }
    }
    const double start = NowSeconds();
    Status sent = (*decoder)->SendFrame(coded);
    EllipsoidFrame frame;
    Status received = sent.ok() ? (*decoder)->ReceiveFrame(&frame) : sent;
    if (decode_seconds) *decode_seconds += NowSeconds() - start;
    if (received.code() == StatusCode::kNeedMoreInput) continue;
    FACECAST_RETURN_IF_ERROR(received.WithContext("frame " + std::to_string(coded.header.pts())));
    FACECAST_RETURN_IF_ERROR(on_frame(header, std::move(frame)));
    ++count;
    if (frames) *frames = count;
  }
  if (count == 0) return InvalidData(archive_path + " holds no complete frame");
  return Status::Ok();
}

Result<MeshFormat> ParseMeshFormat(const std::string& name) {
  if (name == "ply") return MeshFormat::kPly;
  if (name == "obj") return MeshFormat::kObj;
  if (name == "drc") return MeshFormat::kDrc;
  return InvalidArgument("unknown mesh format '" + name + "' (expected ply, obj or drc)");
}

const char* MeshExtension(MeshFormat format) {
  switch (format) {
    case MeshFormat::kPly:
      return "ply";
    case MeshFormat::kObj:
      return "obj";
    case MeshFormat::kDrc:
      return "drc";
  }
  return "";
}

Status WriteMesh(const std::string& path, MeshFormat format, const Mesh& mesh) {
  switch (format) {
    case MeshFormat::kPly:
      return WritePly(path, mesh);
    case MeshFormat::kObj:
      return WriteObj(path, mesh);
    case MeshFormat::kDrc:
      return WriteDrc(path, mesh, DracoOptions{});
  }
  return InvalidArgument("mesh format");
}

std::string FrameFileName(const std::string& prefix, int index, const std::string& extension) {
  char name[64];
  std::snprintf(name, sizeof(name), "%s_%05d.%s", prefix.c_str(), index, extension.c_str());
  return name;
}

}  // namespace facecast::tools
