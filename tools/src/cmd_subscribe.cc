// facecast subscribe: receives a live stream from a facecast-server room (reconnecting with
// backoff) into one of the client library's stream sinks, with statistics lines.
#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>

#include "args.h"
#include "commands.h"
#include "facecast/client/client.h"
#include "facecast/client/sinks.h"
#include "net_flags.h"

namespace facecast::tools {
namespace {

using Clock = std::chrono::steady_clock;

constexpr char kSubscribeHelp[] =
    "usage: facecast subscribe --server HOST:PORT --room R --token T [--seconds N]\n"
    "                          [--out DIR | --archive FILE.mkv | --stats]\n"
    "\n"
    "Receives a live stream (reconnecting with backoff when the connection drops).\n"
    "  --out DIR         decode every frame into DIR/frame_NNNNNN.ply (textured mesh)\n"
    "  --archive FILE    re-mux the coded frames into a Matroska archive\n"
    "  --stats           print one key=value line per second: fps, kbit/s, latency (default)\n"
    "  --seconds N       stop after N seconds (default: until the stream ends or fails)\n"
    "  --until-end       with --seconds: also stop when the publisher ends its stream\n"
    "Without --seconds it exits 0 when the publisher ends its stream (EndOfStream) or\n"
    "disconnects; with --seconds it keeps waiting for the room's next stream.\n"
    "A viseme-mode stream (publish --source visemes) is synthesised from its viseme library:\n"
    "--out writes the synthesised meshes, --archive encodes the synthesised frames losslessly\n"
    "with the audio track into a normal archive, and at the end a line gives the stream's\n"
    "steady-state rate (frame messages after the header, kbit/s).\n"
    "The server is HOST:PORT or tcp://, tls://, ws://, wss://HOST:PORT[/PATH] (TLS: --ca FILE\n"
    "trusts that PEM CA file instead of the system store; --insecure skips verification).\n";

/// The --stats lines: one a second, over the frames of that second.
class StatsWindow {
 public:
  void Frame(int64_t latency_us) {
    if (latency_us >= 0 && latency_us < 60 * 1000000LL) {
      const double ms = static_cast<double>(latency_us) / 1000.0;
      latency_sum_ += ms;
      latency_max_ = std::max(latency_max_, ms);
      ++latency_n_;
    }
    ++frames_;
  }

  /// Prints the line once a second has passed since the last one.
  void MaybePrint(const client::SubscriberStats& stats) {
    const Clock::time_point now = Clock::now();
    if (now - start_ < std::chrono::seconds(1)) return;
    const double dt = std::chrono::duration<double>(now - start_).count();
    const uint64_t bytes = stats.bytes.load();
    std::printf(
        "t_s=%.1f fps=%.1f kbit_s=%.1f latency_ms_mean=%.1f latency_ms_max=%.1f frames=%llu "
        "gaps=%llu skipped=%llu reconnects=%llu\n",
        std::chrono::duration<double>(now - run_start_).count(), frames_ / dt,
        8.0 * static_cast<double>(bytes - bytes_base_) / dt / 1000.0,
        latency_n_ ? latency_sum_ / static_cast<double>(latency_n_) : 0.0, latency_max_,
        static_cast<unsigned long long>(stats.frames.load()),
        static_cast<unsigned long long>(stats.gaps.load()),
        static_cast<unsigned long long>(stats.skipped.load()),
        static_cast<unsigned long long>(stats.reconnects.load()));
    std::fflush(stdout);
    start_ = now;
    frames_ = 0;
    bytes_base_ = bytes;
    latency_sum_ = latency_max_ = 0;
    latency_n_ = 0;
  }

 private:
  const Clock::time_point run_start_ = Clock::now();
  Clock::time_point start_ = run_start_;
  uint64_t frames_ = 0, bytes_base_ = 0;
  double latency_sum_ = 0, latency_max_ = 0;
  uint64_t latency_n_ = 0;
};

void PrintSummary(const client::SubscriberStats& st, const client::StreamSink& sink) {
  std::fprintf(stderr,
               "facecast subscribe: frames=%llu keyframes=%llu gaps=%llu skipped=%llu "
               "keyframe_requests=%llu reconnects=%llu meshes=%llu\n",
               static_cast<unsigned long long>(st.frames.load()),
               static_cast<unsigned long long>(st.keyframes.load()),
               static_cast<unsigned long long>(st.gaps.load()),
               static_cast<unsigned long long>(st.skipped.load()),
               static_cast<unsigned long long>(st.keyframe_requests.load()),
               static_cast<unsigned long long>(st.reconnects.load()),
               static_cast<unsigned long long>(sink.meshes()));
  const client::VisemeSummary& v = sink.viseme_summary();
  if (v.library_bytes == 0) return;
  // Steady state: the frame messages after the (last) header, over the frames' duration.
  const double stream_s = static_cast<double>(v.frames) / v.frame_rate;
  std::fprintf(stderr,
               "facecast subscribe: viseme mode: library_bytes=%zu frames=%llu frame_bytes=%llu "
               "seconds=%.2f kbit_s=%.2f\n",
               v.library_bytes, static_cast<unsigned long long>(v.frames),
               static_cast<unsigned long long>(v.frame_bytes), stream_s,
               stream_s > 0 ? 8.0 * static_cast<double>(v.frame_bytes) / stream_s / 1000.0 : 0.0);
}

}  // namespace

int RunSubscribe(int argc, char** argv) {
  Args args = ClientArgs("subscribe", kSubscribeHelp,
                         {{"seconds", "N", "", ""},
                          {"out", "DIR", "", ""},
                          {"archive", "FILE", "", ""},
                          {"stats", "", "", ""},
                          {"until-end", "", "", ""}});
  client::ClientOptions options;
  if (int rc = ParseClientArgs(&args, argc, argv, &options); rc >= 0) return rc;
  if (args.Has("out") + args.Has("archive") + args.Has("stats") > 1)
    return UsageError(args, "give one of --out, --archive, --stats");
  double seconds = -1;
  if (int rc = SecondsFromArgs(args, &seconds); rc >= 0) return rc;
  client::SinkOptions sink_options;
  sink_options.mesh_dir = args.Get("out");
  sink_options.archive_path = args.Get("archive");
  if (!sink_options.mesh_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(sink_options.mesh_dir, ec);
    if (ec) return NetFail(args, "cannot create " + sink_options.mesh_dir + ": " + ec.message());
  }
  client::StreamSink sink(sink_options, [&](const std::string& m) { NetNote(args, m); });

  Status failure;
  StatsWindow window;
  std::unique_ptr<client::Subscriber> subscriber;
  auto stop_on_error = [&](Status s) {
    if (s.ok()) return false;
    failure = std::move(s);
    subscriber->Stop();
    return true;
  };
  client::SubscriberCallbacks callbacks;
  callbacks.on_header = [&](const proto::StreamHeader& header) {
    stop_on_error(sink.OnHeader(header));
  };
  callbacks.on_frame = [&](proto::FramePacket& packet) {
    window.Frame(UnixMicros() - packet.header().timestamp_us());
    if (stop_on_error(sink.OnFrame(packet))) return;
    if (sink.stats_only()) window.MaybePrint(subscriber->stats());
  };
  const bool stop_at_end = seconds < 0 || args.Has("until-end");
  callbacks.on_end = [&](const proto::EndOfStream& end) {
    NetNote(args,
            "stream ended (" + end.reason() + ") after pts " + std::to_string(end.last_pts()));
    if (stop_at_end) subscriber->Stop();
  };
  callbacks.on_disconnect = [&](const Status& status, bool will_retry) {
    if (will_retry) NetNote(args, status.message() + "; reconnecting");
  };
  subscriber = std::make_unique<client::Subscriber>(options, callbacks);
  const Clock::time_point until =
      seconds < 0 ? Clock::time_point::max()
                  : Clock::now() + std::chrono::microseconds(static_cast<int64_t>(seconds * 1e6));
  Status s = subscriber->Run(until);
  if (Status finish = sink.Finish(failure.ok()); failure.ok()) failure = finish;
  PrintSummary(subscriber->stats(), sink);
  if (!failure.ok()) return NetFail(args, failure.message());
  if (!s.ok()) return NetFail(args, s.message());
  return 0;
}

}  // namespace facecast::tools
