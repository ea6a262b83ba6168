// Building blocks the facecast subcommands share: encoding frames into an archive,
// decoding an archive into frames and meshes, and round-trip error figures.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "facecast/codec/archive.h"
#include "facecast/codec/audio.h"
#include "facecast/codec/decoder.h"
#include "facecast/codec/encoder.h"
#include "facecast/codec/mesh.h"
#include "facecast/model/maps.h"
#include "facecast/model/metrics.h"
#include "facecast/model/status.h"

namespace facecast::tools {

struct EncodeStats {
  int frames = 0;
  int keyframes = 0;
  int64_t displacement_bytes = 0;
  int64_t texture_bytes = 0;
  int64_t mask_bytes = 0;          ///< lossy mode: the lossless mask track
  int64_t metadata_bytes = 0;      ///< serialised frame headers
  int64_t audio_bytes = 0;         ///< Opus packets (streams with audio)
  std::vector<double> frame_bits;  ///< per coded frame: video tracks + frame header, bits
  EncoderStats final;              ///< the encoder's own figures at the end
  double encode_seconds = 0;       ///< time spent inside the encoder (excludes frame production)
};

/// Coded audio to mux with the frames (see codec/audio.h).
struct AudioSource {
  proto::AudioTrack track;
  std::vector<AudioPacket> packets;  ///< consecutive, from pts 0
};

/// Reads an audio file (WAV or anything libavformat reads) and codes it with Opus.
Result<AudioSource> EncodeAudioFile(const std::string& path, const AudioEncoderOptions& options);

/// Encodes `count` frames produced by `next(index)` into `archive_path`, with `audio` (may be
/// null) muxed in: every packet travels with the frame it starts in, packets past the last
/// frame with the last one.
Status EncodeToArchive(const StreamParams& params, const EncoderOptions& options, int count,
                       const std::function<Result<EllipsoidFrame>(int)>& next,
                       const std::string& archive_path, EncodeStats* stats,
                       const AudioSource* audio = nullptr);

/// Calls `on_frame` for every decoded frame of an archive; stops at the first error that
/// the callback returns. With `audio_pcm`, the audio track (if any) is decoded into it
/// (interleaved, 48 kHz); a corrupted audio packet is replaced by silence. `frames` (the
/// count decoded) and `decode_seconds` may be null.
Status DecodeArchive(
    const std::string& archive_path,
    const std::function<Status(const proto::StreamHeader&, EllipsoidFrame&&)>& on_frame,
    int* frames, double* decode_seconds, std::vector<int16_t>* audio_pcm = nullptr);

enum class MeshFormat { kPly, kObj, kDrc };
Result<MeshFormat> ParseMeshFormat(const std::string& name);
const char* MeshExtension(MeshFormat format);
Status WriteMesh(const std::string& path, MeshFormat format, const Mesh& mesh);

std::string FrameFileName(const std::string& prefix, int index, const std::string& extension);

}  // namespace facecast::tools
