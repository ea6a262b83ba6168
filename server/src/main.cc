// facecast-server: the fan-out server as a program. A thin layer over facecast::server.
#include <google/protobuf/stubs/logging.h>
#include <boost/asio/io_context.hpp>
#include <boost/asio/signal_set.hpp>

#include <csignal>
#include <cstdio>
#include <cstring>
#include <string>
#include <utility>
#include <vector>

#include "facecast/server/options.h"
#include "facecast/server/server.h"
#include "log.h"

namespace {

constexpr char kUsage[] =
    "usage: facecast-server [--listen HOST:PORT] [--metrics HOST:PORT|off] [--ws HOST:PORT]\n"
    "                       [--config FILE] [--threads N] [--log-level LEVEL]\n"
    "                       [--set KEY=VALUE]... [--help]\n"
    "\n"
    "Fan-out server of facecast live streams (length-prefixed protobuf over TCP, WebSocket).\n"
    "\n"
    "  --listen HOST:PORT   stream listener (default 127.0.0.1:7700; TLS when tls_cert_file\n"
    "                       and tls_key_file are configured)\n"
    "  --metrics HOST:PORT  Prometheus /metrics listener (default 127.0.0.1:7701; off: none)\n"
    "  --ws HOST:PORT       WebSocket listener (default none)\n"
    "  --config FILE        key = value lines; keys are the options of docs/server.md\n"
    "  --threads N          I/O threads (default 1)\n"
    "  --log-level LEVEL    debug, info, warn, error or off (default info)\n"
    "  --set KEY=VALUE      any config key, e.g. --set max_lag_ms=2000\n"
    "\n"
    "The token secret comes from FACECAST_SECRET, else from 'secret' in the config file.\n"
    "Command-line flags override the config file. SIGINT/SIGTERM stop gracefully.\n"
    "Log lines on stderr are key=value.\n";

// protobuf logs an ERROR line for every message whose string fields hold invalid UTF-8
// before it refuses the message, so a hostile peer could fill stderr with them; the session
// already reports the refusal. Its lines go to the structured log at debug level (fatal ones
// at error level).
void ProtobufLog(google::protobuf::LogLevel level, const char* filename, int line,
                 const std::string& message) {
  using facecast::server::LogLevel;
  facecast::server::Log(
      level >= google::protobuf::LOGLEVEL_FATAL ? LogLevel::kError : LogLevel::kDebug, "protobuf",
      {{"at", std::string(filename) + ":" + std::to_string(line)}, {"message", message}});
}

int UsageError(const std::string& message) {
  std::fprintf(stderr, "facecast-server: %s\n(see facecast-server --help)\n", message.c_str());
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  google::protobuf::SetLogHandler(&ProtobufLog);
  using facecast::server::ServerOptions;
  std::string config;
  std::vector<std::pair<std::string, std::string>> overrides;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    auto value = [&](const char* key) -> bool {
      if (i + 1 >= argc) return false;
      overrides.emplace_back(key, argv[++i]);
      return true;
    };
    if (arg == "--help" || arg == "-h") {
      std::fputs(kUsage, stdout);
      return 0;
    } else if (arg == "--config") {
      if (i + 1 >= argc) return UsageError("--config needs a FILE");
      config = argv[++i];
    } else if (arg == "--listen") {
      if (!value("listen")) return UsageError("--listen needs HOST:PORT");
    } else if (arg == "--metrics") {
      if (!value("metrics_listen")) return UsageError("--metrics needs HOST:PORT or off");
      if (overrides.back().second == "off") overrides.back().second.clear();
    } else if (arg == "--ws") {
      if (!value("ws_listen")) return UsageError("--ws needs HOST:PORT");
    } else if (arg == "--threads") {
      if (!value("threads")) return UsageError("--threads needs N");
    } else if (arg == "--log-level") {
      if (!value("log_level")) return UsageError("--log-level needs LEVEL");
    } else if (arg == "--set") {
      if (i + 1 >= argc) return UsageError("--set needs KEY=VALUE");
      const std::string kv = argv[++i];
      const size_t eq = kv.find('=');
      if (eq == std::string::npos) return UsageError("--set needs KEY=VALUE, got '" + kv + "'");
      overrides.emplace_back(kv.substr(0, eq), kv.substr(eq + 1));
    } else {
      return UsageError("unknown argument '" + arg + "'");
    }
  }

  ServerOptions options;
  if (!config.empty()) {
    facecast::Status s = facecast::server::ApplyConfigFile(&options, config);
    if (!s.ok()) {
      std::fprintf(stderr, "facecast-server: %s\n", s.message().c_str());
      return 2;
    }
  }
  facecast::server::ApplySecretFromEnvironment(&options);
  for (const auto& [key, val] : overrides) {
    facecast::Status s = facecast::server::SetOption(&options, key, val);
    if (!s.ok()) return UsageError(s.message());
  }

  auto server = facecast::server::Server::Create(options);
  if (!server.ok()) {
    std::fprintf(stderr, "facecast-server: %s\n", server.status().message().c_str());
    return 2;
  }
  std::signal(SIGPIPE, SIG_IGN);
  if (facecast::Status s = (*server)->Start(); !s.ok()) {
    std::fprintf(stderr, "facecast-server: %s\n", s.message().c_str());
    return 1;
  }

  boost::asio::io_context signals_context;
  boost::asio::signal_set signals(signals_context, SIGINT, SIGTERM);
  signals.async_wait([&](const boost::system::error_code& ec, int signal_number) {
    if (ec) return;
    facecast::server::Log(facecast::server::LogLevel::kInfo, "shutdown",
                          {{"signal", signal_number == SIGINT ? "SIGINT" : "SIGTERM"}});
    (*server)->Stop();
  });
  signals_context.run();
  return 0;
}
