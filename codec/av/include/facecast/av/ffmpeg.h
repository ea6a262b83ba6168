// facecast::av — the one set of FFmpeg helpers that the codec and the speech code share: RAII
// owners for every FFmpeg handle they hold, FFmpeg errors as Status, and reading a demuxer's
// input from memory. Internal to facecast (no stability promise); link facecast::av.
#pragma once

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/dict.h>
#include <libavutil/error.h>
#include <libavutil/frame.h>
#include <libswresample/swresample.h>
}

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

#include "facecast/model/status.h"

namespace facecast::av {

struct CodecContextDeleter {
  void operator()(AVCodecContext* context) const { avcodec_free_context(&context); }
};
struct FrameDeleter {
  void operator()(AVFrame* frame) const { av_frame_free(&frame); }
};
struct PacketDeleter {
  void operator()(AVPacket* packet) const { av_packet_free(&packet); }
};
struct DictionaryDeleter {
  void operator()(AVDictionary* dictionary) const { av_dict_free(&dictionary); }
};
/// For demuxers opened with avformat_open_input.
struct InputContextDeleter {
  void operator()(AVFormatContext* context) const { avformat_close_input(&context); }
};
struct ResamplerDeleter {
  void operator()(SwrContext* context) const { swr_free(&context); }
};
/// An AVIOContext owns its buffer through av_malloc; frees both.
struct IoContextDeleter {
  void operator()(AVIOContext* io) const {
    if (io == nullptr) return;
    av_freep(&io->buffer);
    avio_context_free(&io);
  }
};
using CodecContextPtr = std::unique_ptr<AVCodecContext, CodecContextDeleter>;
using FramePtr = std::unique_ptr<AVFrame, FrameDeleter>;
using PacketPtr = std::unique_ptr<AVPacket, PacketDeleter>;
using DictionaryPtr = std::unique_ptr<AVDictionary, DictionaryDeleter>;
using InputContextPtr = std::unique_ptr<AVFormatContext, InputContextDeleter>;
using ResamplerPtr = std::unique_ptr<SwrContext, ResamplerDeleter>;
using IoContextPtr = std::unique_ptr<AVIOContext, IoContextDeleter>;

/// FFmpeg's message for an error code, e.g. "Invalid data found when processing input".
std::string ErrorString(int error);
/// Status for a negative FFmpeg return value (Ok for >= 0); `what` names the failed operation.
/// EOF maps to kEndOfStream, EAGAIN to kNeedMoreInput, ENOMEM to kResourceExhausted.
Status ToStatus(int error, const std::string& what);
/// Silences FFmpeg's log below errors once per process (decoders of hostile input are noisy).
void QuietLogs();

/// A read-only, seekable view of bytes in memory for a custom AVIOContext. The bytes are not
/// owned and must outlive the reader and any context reading through it.
struct MemoryReader {
  const uint8_t* data = nullptr;
  size_t size = 0;
  size_t position = 0;

  /// avio read callback: up to `capacity` bytes, AVERROR_EOF at the end.
  static int Read(void* opaque, uint8_t* buffer, int capacity);
  /// avio seek callback: SEEK_SET/CUR/END within [0, size], AVSEEK_SIZE gives the size.
  static int64_t Seek(void* opaque, int64_t offset, int whence);
};

/// A read-only AVIOContext over `reader` (not owned) with a 64 KiB buffer, for demuxers:
/// assign it to AVFormatContext::pb and set AVFMT_FLAG_CUSTOM_IO before avformat_open_input.
[[nodiscard]] Result<IoContextPtr> OpenMemoryIo(MemoryReader* reader);

}  // namespace facecast::av
