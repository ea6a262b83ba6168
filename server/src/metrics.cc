#include "metrics.h"

#include <cctype>
#include <cstdio>

namespace facecast::server {
namespace {

std::string FormatDouble(double v) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.9g", v);
  return buf;
}

void Header(std::string* out, const char* name, const char* type, const char* help) {
  *out += "# HELP ";
  *out += name;
  *out += ' ';
  *out += help;
  *out += "\n# TYPE ";
  *out += name;
  *out += ' ';
  *out += type;
  *out += '\n';
}

template <typename T>
void Simple(std::string* out, const char* name, const char* type, const char* help,
            const std::atomic<T>& value) {
  Header(out, name, type, help);
  *out += name;
  *out += ' ';
  *out += std::to_string(value.load(std::memory_order_relaxed));
  *out += '\n';
}

std::string CodeLabel(int code) {
  std::string name = proto::Error::Code_Name(static_cast<proto::Error::Code>(code));
  if (name.rfind("CODE_", 0) == 0) name = name.substr(5);
  for (char& c : name) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return name;
}

}  // namespace

void LatencyHistogram::Observe(std::chrono::nanoseconds latency) {
  const double seconds = std::chrono::duration<double>(latency).count();
  size_t i = 0;
  while (i < kBounds.size() && seconds > kBounds[i]) ++i;
  buckets_[i].fetch_add(1, std::memory_order_relaxed);
  sum_ns_.fetch_add(static_cast<uint64_t>(latency.count() < 0 ? 0 : latency.count()),
                    std::memory_order_relaxed);
  count_.fetch_add(1, std::memory_order_relaxed);
}

void LatencyHistogram::Render(const std::string& name, std::string* out) const {
  uint64_t cumulative = 0;
  for (size_t i = 0; i <= kBounds.size(); ++i) {
    cumulative += buckets_[i].load(std::memory_order_relaxed);
    *out += name + "_bucket{le=\"" + (i < kBounds.size() ? FormatDouble(kBounds[i]) : "+Inf") +
            "\"} " + std::to_string(cumulative) + "\n";
  }
  *out += name + "_sum " + FormatDouble(static_cast<double>(sum_ns_.load()) * 1e-9) + "\n";
  // _count equals the +Inf bucket by construction of the cumulative sum above.
  *out += name + "_count " + std::to_string(cumulative) + "\n";
}

std::string Metrics::Render() const {
  std::string out;
  out.reserve(4096);
  Simple(&out, "facecast_connections_accepted_total", "counter",
         "Connections accepted on the stream listeners.", connections_accepted);
  Simple(&out, "facecast_connections_refused_total", "counter",
         "Connections refused because max_connections was reached.", connections_refused);
  Simple(&out, "facecast_connections", "gauge", "Open stream connections.", connections_open);
  Simple(&out, "facecast_rooms", "gauge", "Open rooms.", rooms_open);
  Simple(&out, "facecast_publishers", "gauge", "Connected publishers.", publishers);
  Simple(&out, "facecast_subscribers", "gauge", "Connected subscribers.", subscribers);
  Simple(&out, "facecast_received_frames_total", "counter", "Frames received from publishers.",
         frames_received);
  Simple(&out, "facecast_received_bytes_total", "counter",
         "Bytes of messages received, length prefixes included.", bytes_received);
  Simple(&out, "facecast_sent_frames_total", "counter", "Frames written to subscribers.",
         frames_sent);
  Simple(&out, "facecast_sent_bytes_total", "counter",
         "Bytes of messages written, length prefixes included.", bytes_sent);
  Simple(&out, "facecast_dropped_frames_total", "counter",
         "Frames skipped for subscribers whose queue was full.", frames_dropped);
  Header(&out, "facecast_keyframe_requests_total", "counter",
         "Keyframe requests from subscribers by outcome.");
  out += "facecast_keyframe_requests_total{outcome=\"forwarded\"} " +
         std::to_string(keyframe_requests_forwarded.load()) + "\n";
  out += "facecast_keyframe_requests_total{outcome=\"throttled\"} " +
         std::to_string(keyframe_requests_throttled.load()) + "\n";
  Simple(&out, "facecast_auth_failures_total", "counter",
         "Joins refused for a missing, forged, expired or mismatched token.", auth_failures);
  Header(&out, "facecast_errors_sent_total", "counter",
         "Connections ended with an Error message, by code.");
  for (int code = 1; code < proto::Error::Code_ARRAYSIZE; ++code)
    out += "facecast_errors_sent_total{code=\"" + CodeLabel(code) + "\"} " +
           std::to_string(errors_sent[static_cast<size_t>(code)].load()) + "\n";
  Simple(&out, "facecast_subscriber_queue_frames", "gauge",
         "Frames waiting in subscriber queues, summed over subscribers.", queue_frames);
  Simple(&out, "facecast_subscriber_queue_bytes", "gauge",
         "Bytes waiting in subscriber queues, summed over subscribers.", queue_bytes);
  Header(&out, "facecast_fanout_latency_seconds", "histogram",
         "Time from reading a frame from the publisher to finishing its write to a subscriber.");
  fanout_latency.Render("facecast_fanout_latency_seconds", &out);
  return out;
}

}  // namespace facecast::server
