#include "pipeline.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "args.h"
#include "decode_range.h"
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

Status DecodeRange::Validate() const {
  if (!std::isfinite(start_s) || start_s < 0)
    return InvalidArgument("the start must be a time >= 0 s");
  if (!std::isfinite(duration_s) || duration_s < 0)
    return InvalidArgument("the duration must be a time >= 0 s");
  if (start_s + duration_s > 1e9) return InvalidArgument("start or duration out of range");
  return Status::Ok();
}

Status DecodeArchive(
    const std::string& archive_path,
    const std::function<Status(const proto::StreamHeader&, EllipsoidFrame&&)>& on_frame,
    int* frames, double* decode_seconds, std::vector<int16_t>* audio_pcm) {
  return DecodeArchiveRange(archive_path, DecodeRange{}, on_frame, frames, decode_seconds,
                            audio_pcm);
}

Status DecodeArchiveRange(
    const std::string& archive_path, const DecodeRange& range,
    const std::function<Status(const proto::StreamHeader&, EllipsoidFrame&&)>& on_frame,
    int* frames, double* decode_seconds, std::vector<int16_t>* audio_pcm) {
  FACECAST_RETURN_IF_ERROR(range.Validate());
  Result<std::unique_ptr<ArchiveReader>> reader = ArchiveReader::Open(archive_path);
  if (!reader.ok()) return reader.status();
  const proto::StreamHeader& header = (*reader)->header();
  const double fps =
      static_cast<double>(header.frame_rate().num()) / std::max(header.frame_rate().den(), 1);
  // Frames [first, end) are passed on; the 1e-6 tolerance lands k / fps on frame k.
  const auto first = static_cast<int64_t>(std::floor(range.start_s * fps + 1e-6));
  const int64_t end =
      range.duration_s > 0
          ? static_cast<int64_t>(std::ceil((range.start_s + range.duration_s) * fps - 1e-6))
          : std::numeric_limits<int64_t>::max();
  if (first > 0 && range.seek) {
    Result<ArchiveSeek> seek = (*reader)->Seek(first);
    if (!seek.ok()) return seek.status().WithContext(archive_path);
  }
  Result<std::unique_ptr<FrameDecoder>> decoder = FrameDecoder::Create(header);
  if (!decoder.ok()) return decoder.status();
  std::unique_ptr<AudioDecoder> audio_decoder;
  if (audio_pcm && header.has_audio()) {
    Result<std::unique_ptr<AudioDecoder>> created = AudioDecoder::Create(header.audio());
    if (!created.ok()) return created.status();
    audio_decoder = std::move(*created);
  }
  // Audio alignment: the Opus decoder drops the pre-skip P (OpusHead bytes 10-11) from the
  // first samples it decodes, here those of the keyframe's packets when the decoding starts
  // after a seek. Sample 0 of the output is made the one at the first shown frame's time
  // (coded timeline: time t is sample t * rate + P), as in a full decode.
  int64_t pre_skip = 0;
  if (header.has_audio()) {
    const std::string& head = header.audio().extradata();
    if (head.size() >= 12 && head.compare(0, 8, "OpusHead") == 0)
      pre_skip = static_cast<uint8_t>(head[10]) | static_cast<uint8_t>(head[11]) << 8;
  }
  int64_t decoded_from = -1;  // coded-timeline sample where the decoder's output begins
  bool audio_aligned = false;
  int count = 0;
  if (frames) *frames = 0;
  int64_t last_pts = -1;
  for (;;) {
    EncodedFrame coded;
    Status status = (*reader)->Read(&coded);
    if (status.code() == StatusCode::kEndOfStream) break;
    FACECAST_RETURN_IF_ERROR(status);
    if (coded.header.pts() >= end) break;
    last_pts = coded.header.pts();
    const bool shown = coded.header.pts() >= first;
    const size_t pcm_before = audio_pcm ? audio_pcm->size() : 0;
    if (audio_decoder) {
      const size_t per_packet = header.audio().frame_samples() * header.audio().channels();
      for (const AudioPacket& packet : coded.audio) {
        if (decoded_from < 0) decoded_from = packet.pts + pre_skip;
        const size_t before = audio_pcm->size();
        if (!audio_decoder->Decode(packet.data, audio_pcm).ok()) {
          audio_pcm->resize(before);
          audio_pcm->resize(before + per_packet, 0);  // conceal a corrupted packet
        }
      }
      if (shown && !audio_aligned && !coded.audio.empty()) {
        audio_aligned = true;
        const int64_t rate = header.audio().sample_rate(), channels = header.audio().channels();
        const int64_t wanted =
            first * rate * header.frame_rate().den() / std::max(header.frame_rate().num(), 1) +
            pre_skip;
        const int64_t have = std::max(coded.audio.front().pts, decoded_from);
        const int64_t shift = wanted - have;  // > 0: drop samples; < 0: pad with silence
        const auto at = audio_pcm->begin() + static_cast<std::ptrdiff_t>(pcm_before);
        const int64_t produced = static_cast<int64_t>(audio_pcm->size() - pcm_before) / channels;
        if (shift > 0 && shift <= produced) {
          audio_pcm->erase(at, at + static_cast<std::ptrdiff_t>(shift * channels));
        } else if (shift < 0 && -shift <= rate) {
          audio_pcm->insert(at, static_cast<size_t>(-shift * channels), int16_t{0});
        }
      }
    }
    const double start = NowSeconds();
    Status sent = (*decoder)->SendFrame(coded);
    EllipsoidFrame frame;
    Status received = sent.ok() ? (*decoder)->ReceiveFrame(&frame) : sent;
    if (decode_seconds) *decode_seconds += NowSeconds() - start;
    if (!shown && audio_pcm) audio_pcm->resize(pcm_before);  // run-up: primes the decoder
    if (received.code() == StatusCode::kNeedMoreInput) continue;
    FACECAST_RETURN_IF_ERROR(received.WithContext("frame " + std::to_string(coded.header.pts())));
    if (!shown) continue;  // run-up from the keyframe
    FACECAST_RETURN_IF_ERROR(on_frame(header, std::move(frame)));
    ++count;
    if (frames) *frames = count;
  }
  if (count == 0 && first > 0 && last_pts < first)
    return InvalidArgument(
        archive_path + ": frame " + std::to_string(first) + " is past the end of the archive" +
        (last_pts < 0 ? std::string() : " (last complete frame " + std::to_string(last_pts) + ")"));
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
