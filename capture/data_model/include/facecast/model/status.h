// Status and Result<T>: how every facecast library reports errors. No exception crosses a
// library boundary; functions that can fail return one of these, marked [[nodiscard]].
#pragma once

#include <cassert>
#include <optional>
#include <string>
#include <utility>

namespace facecast {

/// Broad class of an error, stable for programs that branch on it.
enum class StatusCode {
  kOk = 0,
  kInvalidArgument,    ///< caller passed a bad value or option
  kInvalidData,        ///< input bytes are malformed, corrupted or hostile
  kUnsupported,        ///< valid but not supported (version, codec, pixel format)
  kIoError,            ///< the operating system failed a read or write
  kEndOfStream,        ///< no more data (not an error for streaming loops)
  kNeedMoreInput,      ///< a streaming API wants another input before it can output
  kResourceExhausted,  ///< a configured limit was hit
  kInternal,           ///< a library (FFmpeg, Draco, ...) failed unexpectedly
};

/// Result of an operation without a value: kOk or a code with a human-readable message.
class [[nodiscard]] Status {
 public:
  Status() = default;
  Status(StatusCode code, std::string message) : code_(code), message_(std::move(message)) {}

  static Status Ok() { return {}; }

  bool ok() const { return code_ == StatusCode::kOk; }
  StatusCode code() const { return code_; }
  const std::string& message() const { return message_; }

  /// Returns this status with `context` prepended to its message ("context: message").
  Status WithContext(const std::string& context) const {
    if (ok()) return *this;
    return Status(code_, context + ": " + message_);
  }

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
};

inline Status InvalidArgument(std::string m) {
  return {StatusCode::kInvalidArgument, std::move(m)};
}
inline Status InvalidData(std::string m) { return {StatusCode::kInvalidData, std::move(m)}; }
inline Status Unsupported(std::string m) { return {StatusCode::kUnsupported, std::move(m)}; }
inline Status IoError(std::string m) { return {StatusCode::kIoError, std::move(m)}; }
inline Status Internal(std::string m) { return {StatusCode::kInternal, std::move(m)}; }
inline Status EndOfStream() { return {StatusCode::kEndOfStream, "end of stream"}; }
inline Status ResourceExhausted(std::string m) {
  return {StatusCode::kResourceExhausted, std::move(m)};
}

/// A value or the Status that explains why there is none.
template <typename T>
class [[nodiscard]] Result {
 public:
  Result(T value) : value_(std::move(value)) {}         // NOLINT(google-explicit-constructor)
  Result(Status status) : status_(std::move(status)) {  // NOLINT(google-explicit-constructor)
    assert(!status_.ok() && "Result built from an OK status without a value");
    if (status_.ok()) status_ = Status(StatusCode::kInternal, "Result without value");
  }

  bool ok() const { return value_.has_value(); }
  const Status& status() const { return status_; }
  T& value() & { return *value_; }
  const T& value() const& { return *value_; }
  T&& value() && { return std::move(*value_); }
  T* operator->() { return &*value_; }
  const T* operator->() const { return &*value_; }
  T& operator*() { return *value_; }

 private:
  std::optional<T> value_;
  Status status_;
};

}  // namespace facecast

/// Returns early from the enclosing function when `expr` yields a failed Status.
#define FACECAST_RETURN_IF_ERROR(expr)                   \
  do {                                                   \
    ::facecast::Status facecast_status_ = (expr);        \
    if (!facecast_status_.ok()) return facecast_status_; \
  } while (0)
