// Server counters and gauges, rendered in the Prometheus text exposition format 0.0.4.
#pragma once

#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <string>

#include "facecast/proto/stream.pb.h"

namespace facecast::server {

/// A fixed-bucket latency histogram with lock-free updates.
class LatencyHistogram {
 public:
  static constexpr std::array<double, 14> kBounds = {
      0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.02, 0.05, 0.1, 0.25, 0.5, 1.0, 5.0};
  void Observe(std::chrono::nanoseconds latency);
  /// Appends the _bucket, _sum and _count lines of `name`.
  void Render(const std::string& name, std::string* out) const;

 private:
  std::array<std::atomic<uint64_t>, kBounds.size() + 1> buckets_{};  // last is +Inf
  std::atomic<uint64_t> sum_ns_{0};
  std::atomic<uint64_t> count_{0};
};

struct Metrics {
  using Counter = std::atomic<uint64_t>;
  using Gauge = std::atomic<int64_t>;

  Counter connections_accepted{0};
  Counter connections_refused{0};  ///< over max_connections
  Gauge connections_open{0};
  Gauge rooms_open{0};
  Gauge publishers{0};
  Gauge subscribers{0};
  Counter frames_received{0};
  Counter bytes_received{0};  ///< every message read, prefix included
  Counter frames_sent{0};
  Counter bytes_sent{0};      ///< every message written, prefix included
  Counter frames_dropped{0};  ///< frames a subscriber skipped because its queue was full
  Counter keyframe_requests_forwarded{0};
  Counter keyframe_requests_throttled{0};
  Counter auth_failures{0};
  /// Connections ended with an Error, by proto::Error::Code.
  std::array<Counter, proto::Error::Code_ARRAYSIZE> errors_sent{};
  Gauge queue_frames{0};  ///< frames queued over all subscribers
  Gauge queue_bytes{0};   ///< bytes queued over all subscribers (shared buffers count per queue)
  LatencyHistogram fanout_latency;  ///< publisher message read -> subscriber write complete

  std::string Render() const;
};

}  // namespace facecast::server
