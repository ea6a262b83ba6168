#include "facecast/av/ffmpeg.h"

#include <algorithm>
#include <cstring>
#include <mutex>

namespace facecast::av {

std::string ErrorString(int error) {
  char buffer[AV_ERROR_MAX_STRING_SIZE] = {};
  av_strerror(error, buffer, sizeof(buffer));
  return buffer;
}

Status ToStatus(int error, const std::string& what) {
  if (error >= 0) return Status::Ok();
  if (error == AVERROR_EOF) return EndOfStream();
  if (error == AVERROR(EAGAIN)) return {StatusCode::kNeedMoreInput, what + ": needs more input"};
  if (error == AVERROR_INVALIDDATA) return InvalidData(what + ": " + ErrorString(error));
  if (error == AVERROR(ENOMEM)) return ResourceExhausted(what + ": out of memory");
  if (error == AVERROR_ENCODER_NOT_FOUND || error == AVERROR_DECODER_NOT_FOUND)
    return Unsupported(what + ": " + ErrorString(error));
  return Internal(what + ": " + ErrorString(error));
}

void QuietLogs() {
  static std::once_flag once;
  std::call_once(once, [] { av_log_set_level(AV_LOG_ERROR); });
}

int MemoryReader::Read(void* opaque, uint8_t* buffer, int capacity) {
  auto* self = static_cast<MemoryReader*>(opaque);
  const size_t left = self->size - self->position;
  if (left == 0 || capacity <= 0) return AVERROR_EOF;
  const size_t n = std::min(left, static_cast<size_t>(capacity));
  std::memcpy(buffer, self->data + self->position, n);
  self->position += n;
  return static_cast<int>(n);
}

int64_t MemoryReader::Seek(void* opaque, int64_t offset, int whence) {
  auto* self = static_cast<MemoryReader*>(opaque);
  whence &= ~AVSEEK_FORCE;
  if (whence == AVSEEK_SIZE) return static_cast<int64_t>(self->size);
  int64_t base = 0;
  if (whence == SEEK_CUR)
    base = static_cast<int64_t>(self->position);
  else if (whence == SEEK_END)
    base = static_cast<int64_t>(self->size);
  else if (whence != SEEK_SET)
    return AVERROR(EINVAL);
  const int64_t target = base + offset;
  if (target < 0 || target > static_cast<int64_t>(self->size)) return AVERROR(EINVAL);
  self->position = static_cast<size_t>(target);
  return target;
}

Result<IoContextPtr> OpenMemoryIo(MemoryReader* reader) {
  constexpr int kBufferSize = 1 << 16;
  auto* buffer = static_cast<uint8_t*>(av_malloc(kBufferSize));
  if (buffer == nullptr) return ResourceExhausted("cannot allocate an I/O buffer");
  IoContextPtr io(avio_alloc_context(buffer, kBufferSize, 0, reader, &MemoryReader::Read, nullptr,
                                     &MemoryReader::Seek));
  if (!io) {
    av_free(buffer);
    return ResourceExhausted("cannot allocate an I/O context");
  }
  return io;
}

}  // namespace facecast::av
