#include "net_flags.h"

#include <chrono>
#include <cstdio>

#include "facecast/net/auth.h"

namespace facecast::tools {

int ParseNetArgs(Args* args, int argc, char** argv) {
  if (!args->Parse(argc, argv)) return UsageError(*args, args->error());
  if (args->help_requested()) {
    std::fputs(args->Help().c_str(), stdout);
    return 0;
  }
  if (!args->positionals().empty())
    return UsageError(*args, "unknown argument '" + args->positionals().front() + "'");
  return -1;
}

int UsageError(const Args& args, const std::string& message) {
  std::fprintf(stderr, "facecast %s: %s\n\n%s", args.command().c_str(), message.c_str(),
               args.Help().c_str());
  return 2;
}

int NetFail(const Args& args, const std::string& message) {
  NetNote(args, message);
  return 1;
}

void NetNote(const Args& args, const std::string& message) {
  std::fprintf(stderr, "facecast %s: %s\n", args.command().c_str(), message.c_str());
}

Args ClientArgs(const std::string& command, const char* help, std::vector<FlagSpec> flags) {
  flags.insert(flags.begin(), {{"server", "HOST:PORT", "", ""},
                               {"room", "R", "", ""},
                               {"token", "T", "", ""},
                               {"ca", "FILE", "", ""},
                               {"insecure", "", "", ""}});
  Args args(command, "", "", std::move(flags));
  args.set_help(help);
  return args;
}

int ParseClientArgs(Args* args, int argc, char** argv, client::ClientOptions* options) {
  if (int rc = ParseNetArgs(args, argc, argv); rc >= 0) return rc;
  for (const char* required : {"server", "room", "token"})
    if (!args->Has(required))
      return UsageError(*args, std::string("--") + required + " is required");
  options->server = args->Get("server");
  options->room = args->Get("room");
  options->token = args->Get("token");
  options->tls_ca_file = args->Get("ca");
  options->tls_insecure = args->Has("insecure");
  options->client_name = "facecast " + args->command();
  if (Status s = net::ValidateRoomName(options->room); !s.ok())
    return UsageError(*args, s.message());
  if (Status s = options->Validate(); !s.ok()) return UsageError(*args, s.message());
  return -1;
}

int SecondsFromArgs(const Args& args, double* seconds) {
  if (!args.Has("seconds")) return -1;
  Result<double> s = args.GetDouble("seconds", 0, 1e7);
  if (!s.ok()) return UsageError(args, "--seconds must be a number >= 0");
  *seconds = *s;
  return -1;
}

int64_t UnixMicros() {
  return std::chrono::duration_cast<std::chrono::microseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

}  // namespace facecast::tools
