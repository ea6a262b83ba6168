#include "facecast/model/file_io.h"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>

namespace facecast {

Status WriteFileBytes(const std::string& path, const void* data, size_t size) {
  std::FILE* file = std::fopen(path.c_str(), "wb");
  if (file == nullptr) return IoError("cannot open " + path + ": " + std::strerror(errno));
  const size_t written = size == 0 ? 0 : std::fwrite(data, 1, size, file);
  const bool write_failed = written != size;
  const int write_errno = errno;
  const bool close_failed = std::fclose(file) != 0;
  if (write_failed) return IoError("cannot write " + path + ": " + std::strerror(write_errno));
  if (close_failed) return IoError("cannot close " + path + ": " + std::strerror(errno));
  return Status::Ok();
}

Result<std::string> ReadFileBytes(const std::string& path, size_t max_bytes) {
  std::ifstream file(path, std::ios::binary | std::ios::ate);
  if (!file) return IoError("cannot open " + path);
  const std::streamoff size = file.tellg();
  if (size < 0) return IoError("cannot read " + path);
  if (static_cast<unsigned long long>(size) > max_bytes)
    return InvalidData(path + ": larger than " + std::to_string(max_bytes) + " bytes");
  std::string data(static_cast<size_t>(size), '\0');
  file.seekg(0);
  if (size > 0 && !file.read(data.data(), size)) return IoError("cannot read " + path);
  return data;
}

}  // namespace facecast
