// facecast loadtest: the fan-out server under load on loopback (issue 4's load test).
//
// A server process (forked, one I/O thread) serves one publisher and N subscribers, M of
// them stalled (they never read after joining). The parent runs the publisher (paced at
// --fps with --frame-bytes frames) and every subscriber in one epoll loop, and reads the
// server's CPU time and resident memory from /proc. With --raw the same receivers are fed
// by a plain socket sender process instead (same frames, same connections, no protocol,
// unpaced), and the server is also run unpaced: the ratio of the two aggregate receive
// rates is the fan-out efficiency against raw loopback TCP.
#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <signal.h>
#include <sys/epoll.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "args.h"
#include "commands.h"
#include "facecast/codec/framing.h"
#include "facecast/server/server.h"

namespace facecast::tools {
namespace {

using Clock = std::chrono::steady_clock;

int64_t NowMicros() {
  return std::chrono::duration_cast<std::chrono::microseconds>(Clock::now().time_since_epoch())
      .count();
}

struct ProcessSample {
  double cpu_seconds = 0;
  int64_t rss_bytes = 0;
};

ProcessSample SampleProcess(pid_t pid) {
  ProcessSample sample;
  std::ifstream stat("/proc/" + std::to_string(pid) + "/stat");
  std::string content((std::istreambuf_iterator<char>(stat)), std::istreambuf_iterator<char>());
  const size_t close_paren = content.rfind(')');
  if (close_paren != std::string::npos) {
    std::istringstream fields(content.substr(close_paren + 2));
    std::string field;
    unsigned long long utime = 0, stime = 0;
    for (int k = 3; k <= 15 && fields >> field; ++k) {
      if (k == 14) utime = std::stoull(field);
      if (k == 15) stime = std::stoull(field);
    }
    sample.cpu_seconds =
        static_cast<double>(utime + stime) / static_cast<double>(sysconf(_SC_CLK_TCK));
  }
  std::ifstream status("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind("VmRSS:", 0) == 0) sample.rss_bytes = std::stoll(line.substr(6)) * 1024;
  }
  return sample;
}

int ConnectLoopback(uint16_t port, int receive_buffer) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return -1;
  if (receive_buffer > 0)
    ::setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &receive_buffer, sizeof(receive_buffer));
  int one = 1;
  ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof(one));
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(port);
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) {
    ::close(fd);
    return -1;
  }
  return fd;
}

bool WriteAll(int fd, const std::vector<uint8_t>& bytes) {
  size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::send(fd, bytes.data() + done, bytes.size() - done, MSG_NOSIGNAL);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    done += static_cast<size_t>(n);
  }
  return true;
}

std::vector<uint8_t> Framed(const proto::Envelope& envelope) { return FrameMessage(envelope); }

std::vector<uint8_t> HandshakeBytes(const std::string& room, proto::Role role) {
  proto::Envelope hello;
  hello.mutable_hello()->set_protocol_version(1);
  hello.mutable_hello()->set_client_name("loadtest");
  proto::Envelope join;
  join.mutable_join()->set_room(room);
  join.mutable_join()->set_role(role);
  std::vector<uint8_t> bytes = Framed(hello);
  const std::vector<uint8_t> second = Framed(join);
  bytes.insert(bytes.end(), second.begin(), second.end());
  return bytes;
}

// Reads a protobuf varint from [p, end); false when malformed.
bool Varint(const uint8_t*& p, const uint8_t* end, uint64_t* value) {
  *value = 0;
  for (int shift = 0; shift < 64 && p < end; shift += 7) {
    const uint8_t byte = *p++;
    *value |= static_cast<uint64_t>(byte & 0x7f) << shift;
    if (!(byte & 0x80)) return true;
  }
  return false;
}

// Finds length-delimited field `number` in a serialised message.
bool SubMessage(const uint8_t* p, const uint8_t* end, uint32_t number, const uint8_t** begin,
                size_t* size) {
  while (p < end) {
    uint64_t key = 0, length = 0;
    if (!Varint(p, end, &key)) return false;
    const uint32_t wire = key & 7;
    if (wire == 2) {
      if (!Varint(p, end, &length) || length > static_cast<uint64_t>(end - p)) return false;
      if ((key >> 3) == number) {
        *begin = p;
        *size = static_cast<size_t>(length);
        return true;
      }
      p += length;
    } else if (wire == 0) {
      if (!Varint(p, end, &length)) return false;
    } else if (wire == 1) {
      p += 8;
    } else if (wire == 5) {
      p += 4;
    } else {
      return false;
    }
  }
  return false;
}

// What one receiving connection saw.
struct Receiver {
  int fd = -1;
  bool stalled = false;
  bool closed = false;
  std::vector<uint8_t> buffer;
  size_t used = 0;
  int64_t frames = 0;
  int64_t bytes = 0;
  int64_t missing = 0;  // frame_index gaps
  int64_t last_index = -1;
};

struct Results {
  std::vector<double> latencies_ms;
  int64_t frames = 0, bytes = 0, missing = 0, closed = 0;
};

// Consumes complete messages in r's buffer. In raw mode every message is a frame whose
// first 12 bytes are (index u32, send time µs i64), big-endian-free host order.
void ConsumeMessages(Receiver* r, bool raw, Results* results) {
  size_t offset = 0;
  while (r->used - offset >= 4) {
    const uint8_t* prefix = r->buffer.data() + offset;
    const uint32_t length = (uint32_t{prefix[0]} << 24) | (uint32_t{prefix[1]} << 16) |
                            (uint32_t{prefix[2]} << 8) | prefix[3];
    if (r->used - offset - 4 < length) break;
    const uint8_t* body = prefix + 4;
    int64_t index = -1, sent_us = -1;
    if (raw) {
      if (length >= 12) {
        uint32_t i32;
        std::memcpy(&i32, body, 4);
        std::memcpy(&sent_us, body + 4, 8);
        index = i32;
      }
    } else {
      const uint8_t *frame = nullptr, *header = nullptr;
      size_t frame_size = 0, header_size = 0;
      if (SubMessage(body, body + length, 5, &frame, &frame_size) &&
          SubMessage(frame, frame + frame_size, 1, &header, &header_size)) {
        proto::FrameHeader h;
        if (h.ParseFromArray(header, static_cast<int>(header_size))) {
          index = h.frame_index();
          sent_us = h.timestamp_us();
        }
      }
    }
    if (index >= 0) {
      ++r->frames;
      if (r->last_index >= 0 && index > r->last_index + 1) r->missing += index - r->last_index - 1;
      r->last_index = index;
      results->latencies_ms.push_back(static_cast<double>(NowMicros() - sent_us) / 1000.0);
    }
    r->bytes += 4 + length;
    offset += 4 + length;
  }
  if (offset > 0) {
    std::memmove(r->buffer.data(), r->buffer.data() + offset, r->used - offset);
    r->used -= offset;
  }
}

// Reads every fast receiver until `until`; stalled ones are never read.
void ReceiveLoop(std::vector<Receiver>* receivers, bool raw, Clock::time_point until,
                 const std::atomic<bool>* stop, Results* results) {
  const int epoll = ::epoll_create1(EPOLL_CLOEXEC);
  for (size_t k = 0; k < receivers->size(); ++k) {
    Receiver& r = (*receivers)[k];
    if (r.stalled || r.fd < 0) continue;
    ::fcntl(r.fd, F_SETFL, ::fcntl(r.fd, F_GETFL) | O_NONBLOCK);
    epoll_event event{};
    event.events = EPOLLIN;
    event.data.u64 = k;
    ::epoll_ctl(epoll, EPOLL_CTL_ADD, r.fd, &event);
  }
  std::vector<epoll_event> events(256);
  while (Clock::now() < until && !stop->load()) {
    const int n = ::epoll_wait(epoll, events.data(), static_cast<int>(events.size()), 20);
    for (int e = 0; e < n; ++e) {
      Receiver& r = (*receivers)[events[e].data.u64];
      for (;;) {
        if (r.buffer.size() - r.used < 65536) r.buffer.resize(r.used + 65536 * 2);
        const ssize_t got = ::recv(r.fd, r.buffer.data() + r.used, r.buffer.size() - r.used, 0);
        if (got > 0) {
          r.used += static_cast<size_t>(got);
          continue;
        }
        if (got == 0 || (errno != EAGAIN && errno != EINTR)) {
          r.closed = true;
          ::epoll_ctl(epoll, EPOLL_CTL_DEL, r.fd, nullptr);
        }
        break;
      }
      ConsumeMessages(&r, raw, results);
    }
  }
  ::close(epoll);
}

// The raw TCP baseline: accepts `count` connections and writes `frame` to each, round
// robin, as fast as the sockets take it, for `seconds`.
[[noreturn]] void RawSenderProcess(int listen_fd, int count, std::vector<uint8_t> frame,
                                   double seconds, int ready_pipe) {
  std::vector<int> fds;
  while (static_cast<int>(fds.size()) < count) {
    const int fd = ::accept4(listen_fd, nullptr, nullptr, SOCK_CLOEXEC);
    if (fd < 0) continue;
    int one = 1;
    ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof(one));
    fds.push_back(fd);
  }
  char go = 0;
  if (::read(ready_pipe, &go, 1) != 1) _exit(1);
  const Clock::time_point until = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                                     std::chrono::duration<double>(seconds));
  uint32_t index = 0;
  while (Clock::now() < until) {
    const int64_t now = NowMicros();
    std::memcpy(frame.data() + 4, &index, 4);
    std::memcpy(frame.data() + 8, &now, 8);
    for (int fd : fds) WriteAll(fd, frame);
    ++index;
  }
  for (int fd : fds) ::close(fd);
  _exit(0);
}

double Percentile(std::vector<double>* values, double p) {
  if (values->empty()) return 0;
  const size_t k =
      std::min(values->size() - 1, static_cast<size_t>(p * static_cast<double>(values->size())));
  std::nth_element(values->begin(), values->begin() + static_cast<std::ptrdiff_t>(k),
                   values->end());
  return (*values)[k];
}

struct RunConfig {
  int subscribers = 200;
  int stalled = 0;
  int frame_bytes = 8192;
  double fps = 25;
  double seconds = 10;
  int gop = 25;
  bool paced = true;
};

struct RunReport {
  bool ok = false;
  std::string error;
  double delivered_fps = 0;  // per fast subscriber
  double p50_ms = 0, p99_ms = 0, max_ms = 0;
  int64_t fast_missing = 0;  // frames lost by fast subscribers
  int64_t stalled_disconnected = 0;
  double server_cpu_percent = 0;
  double server_kib_per_subscriber = 0;
  double aggregate_mbit_s = 0;  // all fast subscribers together
};

// Runs the fan-out server in a child process and the clients here.
RunReport RunServer(const RunConfig& config) {
  RunReport report;
  int port_pipe[2], stop_pipe[2];
  if (::pipe(port_pipe) != 0 || ::pipe(stop_pipe) != 0) {
    report.error = "pipe failed";
    return report;
  }
  const pid_t child = ::fork();
  if (child < 0) {
    report.error = "fork failed";
    return report;
  }
  if (child == 0) {
    ::close(port_pipe[0]);
    ::close(stop_pipe[1]);
    server::ServerOptions options;
    options.listen = "127.0.0.1:0";
    options.metrics_listen = "";
    options.allow_anonymous = true;
    options.threads = 1;
    options.log_level = "error";
    options.max_connections = config.subscribers + 16;
    options.max_subscribers_per_room = config.subscribers + 1;
    options.shutdown_grace_ms = 200;
    auto created = server::Server::Create(options);
    uint16_t port = 0;
    if (created.ok() && (*created)->Start().ok()) port = (*created)->port();
    if (::write(port_pipe[1], &port, sizeof(port)) != sizeof(port)) _exit(1);
    char ignored;
    while (::read(stop_pipe[0], &ignored, 1) > 0) {
    }
    if (created.ok()) (*created)->Stop();
    _exit(0);
  }
  ::close(port_pipe[1]);
  ::close(stop_pipe[0]);
  uint16_t port = 0;
  if (::read(port_pipe[0], &port, sizeof(port)) != sizeof(port) || port == 0) {
    report.error = "the server did not start";
    ::close(stop_pipe[1]);
    ::waitpid(child, nullptr, 0);
    return report;
  }
  const ProcessSample idle = SampleProcess(child);

  std::vector<Receiver> receivers(static_cast<size_t>(config.subscribers));
  const std::vector<uint8_t> subscribe = HandshakeBytes("load", proto::ROLE_SUBSCRIBE);
  for (size_t k = 0; k < receivers.size(); ++k) {
    Receiver& r = receivers[k];
    r.stalled = static_cast<int>(k) < config.stalled;
    r.fd = ConnectLoopback(port, r.stalled ? 4096 : 0);
    if (r.fd < 0 || !WriteAll(r.fd, subscribe)) {
      report.error = "subscriber " + std::to_string(k) + " could not connect (open files limit?)";
      break;
    }
  }
  int publisher = report.error.empty() ? ConnectLoopback(port, 0) : -1;
  if (publisher >= 0) {
    WriteAll(publisher, HandshakeBytes("load", proto::ROLE_PUBLISH));
    proto::Envelope header;
    header.mutable_stream_header()->set_format_version(proto::FORMAT_VERSION_CURRENT);
    header.mutable_stream_header()->set_units("mm");
    header.mutable_stream_header()->set_gop_size(static_cast<uint32_t>(config.gop));
    WriteAll(publisher, Framed(header));
  }
  // Joined + header reach everyone before the clock starts.
  std::this_thread::sleep_for(std::chrono::milliseconds(300 + config.subscribers / 5));
  const ProcessSample joined = SampleProcess(child);

  Results results;
  std::atomic<bool> stop{false};
  const Clock::time_point start = Clock::now();
  const Clock::time_point until = start + std::chrono::duration_cast<Clock::duration>(
                                              std::chrono::duration<double>(config.seconds));
  std::thread sender([&] {
    if (publisher < 0) return;
    proto::Envelope frame;
    frame.mutable_frame()->set_displacement(
        std::string(static_cast<size_t>(config.frame_bytes), 'x'));
    for (int64_t i = 0; Clock::now() < until; ++i) {
      if (config.paced)
        std::this_thread::sleep_until(start + std::chrono::microseconds(static_cast<int64_t>(
                                                  1e6 * static_cast<double>(i) / config.fps)));
      proto::FrameHeader* h = frame.mutable_frame()->mutable_header();
      h->set_frame_index(static_cast<uint32_t>(i));
      h->set_pts(i);
      h->set_keyframe(i % config.gop == 0);
      h->set_timestamp_us(NowMicros());
      if (!WriteAll(publisher, Framed(frame))) break;
      // Joined and forwarded keyframe requests: read and ignored.
      char sink[4096];
      while (::recv(publisher, sink, sizeof(sink), MSG_DONTWAIT) > 0) {
      }
    }
  });
  ReceiveLoop(&receivers, false, until + std::chrono::milliseconds(300), &stop, &results);
  sender.join();
  const double elapsed = std::chrono::duration<double>(Clock::now() - start).count();
  const ProcessSample end = SampleProcess(child);

  int64_t fast = 0;
  for (Receiver& r : receivers) {
    if (r.stalled) {
      // A stalled subscriber the server cut off reads as closed once its buffer is drained.
      char sink[65536];
      ::fcntl(r.fd, F_SETFL, ::fcntl(r.fd, F_GETFL) | O_NONBLOCK);
      ssize_t n;
      while ((n = ::recv(r.fd, sink, sizeof(sink), 0)) > 0) {
      }
      if (n == 0) ++report.stalled_disconnected;
      continue;
    }
    ++fast;
    results.frames += r.frames;
    results.bytes += r.bytes;
    report.fast_missing += r.missing;
  }
  for (Receiver& r : receivers)
    if (r.fd >= 0) ::close(r.fd);
  if (publisher >= 0) ::close(publisher);
  ::close(stop_pipe[1]);
  ::waitpid(child, nullptr, 0);

  report.delivered_fps = fast ? static_cast<double>(results.frames) / fast / config.seconds : 0;
  report.p50_ms = Percentile(&results.latencies_ms, 0.50);
  report.p99_ms = Percentile(&results.latencies_ms, 0.99);
  report.max_ms = results.latencies_ms.empty()
                      ? 0
                      : *std::max_element(results.latencies_ms.begin(), results.latencies_ms.end());
  report.server_cpu_percent = 100.0 * (end.cpu_seconds - joined.cpu_seconds) / elapsed;
  report.server_kib_per_subscriber =
      config.subscribers
          ? static_cast<double>(joined.rss_bytes - idle.rss_bytes) / 1024.0 / config.subscribers
          : 0;
  report.aggregate_mbit_s = static_cast<double>(results.bytes) * 8 / config.seconds / 1e6;
  report.ok = report.error.empty();
  return report;
}

// The raw TCP baseline over the same number of (fast) connections.
RunReport RunRaw(const RunConfig& config) {
  RunReport report;
  const int listen_fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t length = sizeof(addr);
  if (listen_fd < 0 || ::bind(listen_fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0 ||
      ::listen(listen_fd, 4096) != 0 ||
      ::getsockname(listen_fd, reinterpret_cast<sockaddr*>(&addr), &length) != 0) {
    report.error = "cannot listen on loopback";
    return report;
  }
  const int fast = config.subscribers - config.stalled;
  std::vector<uint8_t> frame(4 + static_cast<size_t>(config.frame_bytes) + 12, 'x');
  const uint32_t body = static_cast<uint32_t>(frame.size() - 4);
  frame[0] = static_cast<uint8_t>(body >> 24), frame[1] = static_cast<uint8_t>(body >> 16);
  frame[2] = static_cast<uint8_t>(body >> 8), frame[3] = static_cast<uint8_t>(body);
  int go_pipe[2];
  if (::pipe(go_pipe) != 0) {
    report.error = "pipe failed";
    return report;
  }
  const pid_t child = ::fork();
  if (child == 0) {
    ::close(go_pipe[1]);
    RawSenderProcess(listen_fd, fast, frame, config.seconds, go_pipe[0]);
  }
  ::close(go_pipe[0]);
  ::close(listen_fd);
  std::vector<Receiver> receivers(static_cast<size_t>(fast));
  for (Receiver& r : receivers) r.fd = ConnectLoopback(ntohs(addr.sin_port), 0);
  const Clock::time_point start = Clock::now();
  if (::write(go_pipe[1], "g", 1) != 1) report.error = "raw sender gone";
  Results results;
  std::atomic<bool> stop{false};
  ReceiveLoop(&receivers, true,
              start + std::chrono::duration_cast<Clock::duration>(
                          std::chrono::duration<double>(config.seconds)),
              &stop, &results);
  const ProcessSample sender = SampleProcess(child);
  for (Receiver& r : receivers) {
    results.bytes += r.bytes;
    if (r.fd >= 0) ::close(r.fd);
  }
  ::close(go_pipe[1]);
  ::kill(child, SIGTERM);
  ::waitpid(child, nullptr, 0);
  report.aggregate_mbit_s = static_cast<double>(results.bytes) * 8 / config.seconds / 1e6;
  report.server_cpu_percent = 100.0 * sender.cpu_seconds / config.seconds;
  report.ok = report.error.empty();
  return report;
}

}  // namespace

int RunLoadtest(int argc, char** argv) {
  Args args("loadtest", "[--subscribers N] [--stalled M] [--frame-bytes B] [--seconds S] [--raw]",
            "Starts a fan-out server (one I/O thread, separate process) on loopback, publishes\n"
            "frames of B bytes at --fps to N subscribers, M of them stalled (they stop reading),\n"
            "and reports delivered fps, publish-to-receive latency p50/p99/max over the fast\n"
            "subscribers, their lost frames, how many stalled ones the server cut off, and the\n"
            "server's CPU and resident memory per subscriber. --raw adds the throughput\n"
            "comparison: the server unpaced against a plain socket sender over the same number\n"
            "of fast connections (aggregate Mbit/s and their ratio). Raise the open-files limit\n"
            "(ulimit -n) for thousands of subscribers.",
            {{"subscribers", "N", "subscriber connections", "200"},
             {"stalled", "M", "of them, subscribers that never read", "0"},
             {"frame-bytes", "B", "payload bytes per frame", "8192"},
             {"fps", "F", "publisher frame rate (paced run)", "25"},
             {"seconds", "S", "duration of each run", "10"},
             {"raw", "", "also run the unpaced server-vs-raw-TCP throughput comparison", ""},
             {"json", "", "print the figures as JSON", ""}});
  bool done = false;
  const int code = ParseOrExit(&args, argc, argv, &done);
  if (done) return code;
  RunConfig config;
  Result<int> subscribers = args.GetInt("subscribers", 1, 20000);
  Result<int> stalled = args.GetInt("stalled", 0, 20000);
  Result<int> bytes = args.GetInt("frame-bytes", 16, 4 << 20);
  Result<double> fps = args.GetDouble("fps", 1, 1000);
  Result<double> seconds = args.GetDouble("seconds", 1, 600);
  for (const Status& s :
       {subscribers.status(), stalled.status(), bytes.status(), fps.status(), seconds.status()})
    if (!s.ok()) return Fail("loadtest", s);
  config.subscribers = *subscribers;
  config.stalled = *stalled;
  config.frame_bytes = *bytes;
  config.fps = *fps;
  config.seconds = *seconds;
  if (config.stalled >= config.subscribers)
    return Fail("loadtest", InvalidArgument("--stalled must be smaller than --subscribers"));
  rlimit files{};
  if (::getrlimit(RLIMIT_NOFILE, &files) == 0 && files.rlim_cur < files.rlim_max) {
    files.rlim_cur = files.rlim_max;  // as many sockets as the hard limit allows
    ::setrlimit(RLIMIT_NOFILE, &files);
  }
  ::signal(SIGPIPE, SIG_IGN);

  const RunReport paced = RunServer(config);
  if (!paced.ok) return Fail("loadtest", Internal(paced.error));
  RunReport unpaced, raw;
  if (args.Has("raw")) {
    RunConfig flat = config;
    flat.stalled = 0;
    flat.subscribers = config.subscribers - config.stalled;
    flat.paced = false;
    unpaced = RunServer(flat);
    raw = RunRaw(flat);
    if (!unpaced.ok) return Fail("loadtest", Internal(unpaced.error));
    if (!raw.ok) return Fail("loadtest", Internal(raw.error));
  }
  if (args.Has("json")) {
    JsonObject json;
    json.Add("subscribers", config.subscribers)
        .Add("stalled", config.stalled)
        .Add("frame_bytes", config.frame_bytes)
        .Add("fps", config.fps)
        .Add("seconds", config.seconds)
        .Add("delivered_fps", paced.delivered_fps)
        .Add("latency_p50_ms", paced.p50_ms)
        .Add("latency_p99_ms", paced.p99_ms)
        .Add("latency_max_ms", paced.max_ms)
        .Add("fast_subscriber_lost_frames", paced.fast_missing)
        .Add("stalled_disconnected", paced.stalled_disconnected)
        .Add("server_cpu_percent", paced.server_cpu_percent)
        .Add("server_kib_per_subscriber", paced.server_kib_per_subscriber);
    if (args.Has("raw")) {
      json.Add("fanout_mbit_s", unpaced.aggregate_mbit_s)
          .Add("raw_tcp_mbit_s", raw.aggregate_mbit_s)
          .Add("fanout_to_raw_ratio",
               raw.aggregate_mbit_s > 0 ? unpaced.aggregate_mbit_s / raw.aggregate_mbit_s : 0);
    }
    std::cout << json.str() << "\n";
    return 0;
  }
  std::printf(
      "facecast loadtest: %d subscribers (%d stalled), %d-byte frames at %.0f fps, %.0f s, "
      "one server thread\n",
      config.subscribers, config.stalled, config.frame_bytes, config.fps, config.seconds);
  std::printf("%-44s %12s %12s\n", "", "measured", "target");
  std::printf("%-44s %12.1f %12.0f\n", "delivered fps per fast subscriber", paced.delivered_fps,
              config.fps);
  std::printf("%-44s %12.2f %12s\n", "publish-to-receive latency p50 (ms)", paced.p50_ms, "-");
  std::printf("%-44s %12.2f %12s\n", "publish-to-receive latency p99 (ms)", paced.p99_ms, "<= 20");
  std::printf("%-44s %12.2f %12s\n", "publish-to-receive latency max (ms)", paced.max_ms, "-");
  std::printf("%-44s %12lld %12s\n", "frames lost by fast subscribers",
              static_cast<long long>(paced.fast_missing), "0");
  std::printf("%-44s %12lld %12d\n", "stalled subscribers cut off by the server",
              static_cast<long long>(paced.stalled_disconnected), config.stalled);
  std::printf("%-44s %12.1f %12s\n", "server CPU (% of one core)", paced.server_cpu_percent, "-");
  std::printf("%-44s %12.1f %12s\n", "server memory per subscriber (KiB)",
              paced.server_kib_per_subscriber, "<= 64");
  if (args.Has("raw")) {
    std::printf("%-44s %12.0f %12s\n", "fan-out throughput, unpaced (Mbit/s)",
                unpaced.aggregate_mbit_s, "-");
    std::printf("%-44s %12.0f %12s\n", "raw loopback TCP, same connections (Mbit/s)",
                raw.aggregate_mbit_s, "-");
    std::printf("%-44s %12.2f %12s\n", "fan-out / raw TCP",
                raw.aggregate_mbit_s > 0 ? unpaced.aggregate_mbit_s / raw.aggregate_mbit_s : 0,
                ">= 0.5");
  }
  return 0;
}

}  // namespace facecast::tools
