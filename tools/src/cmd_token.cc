// facecast token: mints a room-scoped access token (facecast::net) for a server's secret.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "args.h"
#include "commands.h"
#include "facecast/net/auth.h"
#include "net_flags.h"

namespace facecast::tools {
namespace {

constexpr char kTokenHelp[] =
    "usage: facecast token --room R --role publish|subscribe --ttl SECONDS [--secret S]\n"
    "\n"
    "Prints a room-scoped token valid for SECONDS (HMAC-SHA256 with the server's secret).\n"
    "  --room R        room name, [A-Za-z0-9._-], at most 128 characters\n"
    "  --role ROLE     publish or subscribe\n"
    "  --ttl SECONDS   lifetime, 1 .. 315360000\n"
    "  --secret S      the server's secret (default: $FACECAST_SECRET), at least 16 bytes\n";

}  // namespace

int RunToken(int argc, char** argv) {
  Args args("token", "", "",
            {{"room", "R", "", ""},
             {"role", "ROLE", "", ""},
             {"ttl", "SECONDS", "", ""},
             {"secret", "S", "", ""}});
  args.set_help(kTokenHelp);
  if (int rc = ParseNetArgs(&args, argc, argv); rc >= 0) return rc;
  for (const char* required : {"room", "role", "ttl"})
    if (!args.Has(required)) return UsageError(args, std::string("--") + required + " is required");
  Result<proto::Role> role = net::ParseRole(args.Get("role"));
  if (!role.ok()) return UsageError(args, role.status().message());
  Result<double> ttl = args.GetDouble("ttl", 1, 315360000);
  if (!ttl.ok() || *ttl != std::floor(*ttl))
    return UsageError(args, "--ttl must be a whole number of seconds in [1, 315360000]");
  std::string secret = args.Get("secret");
  if (secret.empty()) {
    const char* env = std::getenv("FACECAST_SECRET");
    if (env) secret = env;
  }
  if (secret.empty()) return UsageError(args, "no secret: give --secret or set FACECAST_SECRET");
  net::TokenClaims claims;
  claims.room = args.Get("room");
  claims.role = *role;
  claims.expiry_unix = net::UnixNow() + static_cast<int64_t>(*ttl);
  Result<std::string> token = net::MintToken(claims, secret);
  if (!token.ok()) return UsageError(args, token.status().message());
  std::printf("%s\n", token->c_str());
  return 0;
}

}  // namespace facecast::tools
