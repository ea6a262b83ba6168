// The reconstruction core's one way to run work on several threads (private to capture): the
// caller is one of the workers, helpers are plain std::threads joined before return, and the
// CPU time every participant spent is measured so stages can report CPU ms beside wall ms.
#pragma once

#include <time.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <thread>
#include <vector>

namespace facecast::parallel {

/// CPU ms consumed so far by the calling thread.
inline double ThreadCpuMs() {
  timespec t;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return 1e3 * static_cast<double>(t.tv_sec) + 1e-6 * static_cast<double>(t.tv_nsec);
}

/// CPU ms consumed so far by the whole process (stages that run threads of their own).
inline double ProcessCpuMs() {
  timespec t;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return 1e3 * static_cast<double>(t.tv_sec) + 1e-6 * static_cast<double>(t.tv_nsec);
}

/// Wall ms since `since`.
inline double ElapsedMs(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - since)
      .count();
}

/// Runs `worker()` on the calling thread and on threads - 1 helper threads at once; returns
/// the CPU ms the helpers spent (the caller measures its own share).
template <typename Worker>
double RunOnThreads(int threads, const Worker& worker) {
  std::vector<double> cpu(static_cast<size_t>(std::max(0, threads - 1)), 0.0);
  std::vector<std::thread> helpers;
  for (int k = 1; k < threads; ++k)
    helpers.emplace_back([&, k] {
      const double c0 = ThreadCpuMs();
      worker();
      cpu[static_cast<size_t>(k - 1)] = ThreadCpuMs() - c0;
    });
  worker();
  for (auto& t : helpers) t.join();
  double total = 0;
  for (double c : cpu) total += c;
  return total;
}

/// body(k) for every k in [0, count), items handed out one at a time to up to `threads`
/// threads (the caller is one). The items must be independent, so the result does not depend
/// on the thread count. Returns the CPU ms all participating threads spent.
template <typename Body>
double ParallelFor(int count, int threads, const Body& body) {
  std::atomic<int> next{0};
  const int workers = std::max(1, std::min(threads, count));
  const double c0 = ThreadCpuMs();
  const double helpers = RunOnThreads(workers, [&] {
    for (int k = next++; k < count; k = next++) body(k);
  });
  return helpers + ThreadCpuMs() - c0;
}

}  // namespace facecast::parallel
