// facecast-server as a child process: flags, config errors, SIGTERM shutdown, log lines.
#include <gtest/gtest.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>

#include <fstream>
#include <regex>

#include "test_support.h"

extern char** environ;

namespace facecast::server {
namespace {

using namespace facecast::server::testing;  // NOLINT

struct Child {
  pid_t pid = -1;
  int err_fd = -1;  // read end of the child's stderr
};

Child Spawn(const std::vector<std::string>& args, const std::vector<std::string>& env = {}) {
  int pipe_fds[2];
  if (pipe(pipe_fds) != 0) return {};
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_adddup2(&actions, pipe_fds[1], 2);
  posix_spawn_file_actions_addclose(&actions, pipe_fds[0]);
  std::vector<char*> argv;
  std::vector<std::string> storage = args;
  storage.insert(storage.begin(), FACECAST_SERVER_EXE);
  for (std::string& a : storage) argv.push_back(a.data());
  argv.push_back(nullptr);
  std::vector<std::string> env_storage;
  for (char** e = environ; *e; ++e)
    if (std::string(*e).rfind("FACECAST_SECRET=", 0) != 0) env_storage.emplace_back(*e);
  for (const std::string& e : env) env_storage.push_back(e);
  std::vector<char*> envp;
  for (std::string& e : env_storage) envp.push_back(e.data());
  envp.push_back(nullptr);
  Child child;
  if (posix_spawn(&child.pid, FACECAST_SERVER_EXE, &actions, nullptr, argv.data(), envp.data()) !=
      0)
    child.pid = -1;
  posix_spawn_file_actions_destroy(&actions);
  close(pipe_fds[1]);
  child.err_fd = pipe_fds[0];
  return child;
}

/// Reads the child's stderr until `pattern` matches a line or the timeout passes.
bool ReadUntil(const Child& child, const std::regex& pattern, std::string* all, std::smatch* m,
               int timeout_ms = 20000) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  std::string line;
  while (std::chrono::steady_clock::now() < deadline) {
    pollfd p{child.err_fd, POLLIN, 0};
    if (poll(&p, 1, 100) <= 0) continue;
    char c;
    const ssize_t n = read(child.err_fd, &c, 1);
    if (n <= 0) return false;
    *all += c;
    if (c != '\n') {
      line += c;
      continue;
    }
    static thread_local std::string matched;
    matched = line;
    if (std::regex_search(matched, *m, pattern)) return true;
    line.clear();
  }
  return false;
}

int WaitExit(pid_t pid, int timeout_ms = 20000) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  int status = 0;
  while (std::chrono::steady_clock::now() < deadline) {
    const pid_t r = waitpid(pid, &status, WNOHANG);
    if (r == pid) return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  kill(pid, SIGKILL);
  waitpid(pid, &status, 0);
  return -1;
}

TEST(ServerCli, HelpAndBadArguments) {
  Child help = Spawn({"--help"});
  ASSERT_GT(help.pid, 0);
  EXPECT_EQ(WaitExit(help.pid), 0);
  close(help.err_fd);

  Child bad = Spawn({"--bogus"});
  std::string err;
  std::smatch m;
  EXPECT_TRUE(ReadUntil(bad, std::regex("unknown argument"), &err, &m)) << err;
  EXPECT_EQ(WaitExit(bad.pid), 2);
  close(bad.err_fd);

  Child nosecret = Spawn({"--listen", "127.0.0.1:0", "--metrics", "off"});
  err.clear();
  EXPECT_TRUE(ReadUntil(nosecret, std::regex("FACECAST_SECRET"), &err, &m)) << err;
  EXPECT_EQ(WaitExit(nosecret.pid), 2);
  close(nosecret.err_fd);

  const std::string conf = ::testing::TempDir() + "/facecast_cli_bad.conf";
  std::ofstream(conf) << "max_rooms = lots\n";
  Child badconf = Spawn({"--config", conf}, {std::string("FACECAST_SECRET=") + kSecret});
  err.clear();
  EXPECT_TRUE(ReadUntil(badconf, std::regex("line 1"), &err, &m)) << err;
  EXPECT_EQ(WaitExit(badconf.pid), 2);
  close(badconf.err_fd);
}

TEST(ServerCli, ServesAndStopsOnSigterm) {
  const std::string conf = ::testing::TempDir() + "/facecast_cli.conf";
  std::ofstream(conf) << "# test config\nmax_lag_ms = 2000\nshutdown_grace_ms = 300\n";
  Child child = Spawn({"--listen", "127.0.0.1:0", "--metrics", "127.0.0.1:0", "--config", conf},
                      {std::string("FACECAST_SECRET=") + kSecret});
  ASSERT_GT(child.pid, 0);
  std::string err;
  std::smatch m;
  ASSERT_TRUE(
      ReadUntil(child, std::regex("event=listening port=(\\d+) metrics_port=(\\d+)"), &err, &m))
      << err;
  const uint16_t port = static_cast<uint16_t>(std::stoi(m[1]));
  const uint16_t metrics_port = static_cast<uint16_t>(std::stoi(m[2]));

  RawClient subscriber;
  ASSERT_TRUE(subscriber.Connect(port));
  proto::Envelope reply;
  ASSERT_EQ(Handshake(&subscriber, Token("cli", proto::ROLE_SUBSCRIBE), "cli",
                      proto::ROLE_SUBSCRIBE, &reply),
            ReadResult::kOk);
  EXPECT_TRUE(reply.has_joined());
  ASSERT_TRUE(ReadUntil(child, std::regex("event=join .*room=cli"), &err, &m)) << err;
  EXPECT_EQ(MetricValue(HttpBody(HttpGet(metrics_port, "/metrics")), "facecast_subscribers"), 1);

  ASSERT_EQ(kill(child.pid, SIGTERM), 0);
  proto::Envelope e;
  ASSERT_EQ(subscriber.Read(&e), ReadResult::kOk);
  ASSERT_TRUE(e.has_error());
  EXPECT_EQ(e.error().code(), proto::Error::CODE_SHUTDOWN);
  EXPECT_TRUE(ReadUntil(child, std::regex("event=stopped"), &err, &m)) << err;
  EXPECT_EQ(WaitExit(child.pid), 0);
  EXPECT_NE(err.find("event=shutdown signal=SIGTERM"), std::string::npos) << err;
  close(child.err_fd);
}

}  // namespace
}  // namespace facecast::server
