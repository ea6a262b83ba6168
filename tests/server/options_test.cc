#include "facecast/server/options.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>

#include "facecast/net/address.h"

namespace facecast::server {
namespace {

ServerOptions Valid() {
  ServerOptions o;
  o.secret = "0123456789abcdef";
  return o;
}

TEST(ServerOptions, DefaultsNeedOnlyASecret) {
  ServerOptions o;
  Status s = o.Validate();
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("FACECAST_SECRET"), std::string::npos);
  EXPECT_TRUE(Valid().Validate().ok());
  EXPECT_EQ(o.listen, "127.0.0.1:7700");
  EXPECT_EQ(o.metrics_listen, "127.0.0.1:7701");
  EXPECT_EQ(o.keyframe_request_interval_ms, 500);
  EXPECT_EQ(o.max_lag_ms, 5000);
}

TEST(ServerOptions, ValidateNamesTheBadField) {
  ServerOptions o = Valid();
  o.secret = "short";
  EXPECT_FALSE(o.Validate().ok());
  o = Valid();
  o.subscriber_queue_frames = 0;
  EXPECT_NE(o.Validate().message().find("subscriber_queue_frames"), std::string::npos);
  o = Valid();
  o.tls_cert_file = "cert.pem";
  EXPECT_NE(o.Validate().message().find("tls_key_file"), std::string::npos);
  o = Valid();
  o.listen = "nonsense";
  EXPECT_NE(o.Validate().message().find("listen"), std::string::npos);
  o = Valid();
  o.log_level = "loud";
  EXPECT_FALSE(o.Validate().ok());
}

TEST(ServerOptions, ConfigTextSetsFieldsAndReportsLines) {
  ServerOptions o;
  Status s = ApplyConfigText(&o,
                             "# facecast-server\n"
                             "listen = 0.0.0.0:9000\n"
                             "\n"
                             "secret=abcdefghijklmnopqrstuvwxyz  # trailing comment\n"
                             "max_rooms = 12\r\n"
                             "allow_anonymous = true\n");
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(o.listen, "0.0.0.0:9000");
  EXPECT_EQ(o.secret, "abcdefghijklmnopqrstuvwxyz");
  EXPECT_EQ(o.max_rooms, 12);
  EXPECT_TRUE(o.allow_anonymous);
  s = ApplyConfigText(&o, "max_rooms = 1\nmax_rooms = many\n");
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("line 2"), std::string::npos) << s.message();
  s = ApplyConfigText(&o, "no_such_key = 1\n");
  EXPECT_NE(s.message().find("no_such_key"), std::string::npos);
  s = ApplyConfigText(&o, "just words\n");
  EXPECT_FALSE(s.ok());
  s = ApplyConfigText(&o, "max_message_bytes = -5\n");
  EXPECT_FALSE(s.ok());
}

TEST(ServerOptions, ConfigFileAndEnvironment) {
  const std::string path = ::testing::TempDir() + "/facecast_server_test.conf";
  {
    std::ofstream out(path);
    out << "secret = from-the-config-file-123\nthreads = 2\n";
  }
  ServerOptions o;
  ASSERT_TRUE(ApplyConfigFile(&o, path).ok());
  EXPECT_EQ(o.threads, 2);
  EXPECT_EQ(o.secret, "from-the-config-file-123");
  ::setenv("FACECAST_SECRET", "from-the-environment-456", 1);
  ApplySecretFromEnvironment(&o);
  ::unsetenv("FACECAST_SECRET");
  EXPECT_EQ(o.secret, "from-the-environment-456");
  EXPECT_FALSE(ApplyConfigFile(&o, path + ".missing").ok());
}

TEST(HostPort, Parses) {
  Result<net::HostPort> a = net::ParseHostPort("127.0.0.1:7700");
  ASSERT_TRUE(a.ok());
  EXPECT_EQ(a->host, "127.0.0.1");
  EXPECT_EQ(a->port, 7700);
  Result<net::HostPort> b = net::ParseHostPort("[::1]:0", net::PortZero::kAllowed);
  ASSERT_TRUE(b.ok());
  EXPECT_EQ(b->host, "::1");
  EXPECT_FALSE(net::ParseHostPort("host").ok());
  EXPECT_FALSE(net::ParseHostPort("host:65536").ok());
  EXPECT_FALSE(net::ParseHostPort(":80").ok());
  EXPECT_FALSE(net::ParseHostPort("host:").ok());
}

}  // namespace
}  // namespace facecast::server
