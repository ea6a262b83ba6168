// Structured log lines on stderr: "ts=... level=info event=accept key=value ...".
#pragma once

#include <initializer_list>
#include <string>
#include <string_view>
#include <utility>

namespace facecast::server {

enum class LogLevel { kDebug = 0, kInfo = 1, kWarn = 2, kError = 3, kOff = 4 };

/// Parses the ServerOptions::log_level spelling; unknown names give kInfo.
LogLevel ParseLogLevel(std::string_view name);
/// Process-wide threshold (the last server started sets it).
void SetLogLevel(LogLevel level);
bool LogEnabled(LogLevel level);

using LogField = std::pair<std::string_view, std::string>;
/// Writes one line atomically; values with spaces, quotes or '=' are quoted.
void Log(LogLevel level, std::string_view event, std::initializer_list<LogField> fields = {});

}  // namespace facecast::server
