// One thread budget for the whole process. OpenMP runs the simulator's loops; oneTBB and Eigen
// are capped to the same number so that no two pools oversubscribe the cores.
//
// Work is split into fixed chunks of instances and every instance's update depends only on its
// own state and its own counter-based random stream, so results are bit-identical for any
// number of threads.
#pragma once

#include <omp.h>

#include <algorithm>
#include <atomic>
#include <cstdint>

namespace batchnav {

// n <= 0 selects the number of hardware threads. Returns the budget in force.
int set_thread_budget(int n);
int thread_budget();

inline constexpr int kMaxThreads = 256;

// Calls f(begin, end) for consecutive chunks of [0, n) of `grain` items, in parallel, using no
// more threads than give each at least min_per_thread items (below that, waking a thread costs
// more than it saves).
//
// Each thread owns a contiguous share of the chunks, the same share at every call, so the
// instances it steps stay in its core's cache from one step to the next. It takes its own
// chunks from the front; when they are gone it takes the chunks that another thread has not
// started yet from the back of that thread's share. On a shared machine a core that stalls
// (another tenant, an interrupt) then delays the step by one chunk, not by its whole share.
// Which thread runs a chunk never changes its result.
template <class F>
void parallel_for_chunks(int n, int grain, F&& f, int min_per_thread = 1) {
  const int chunks = (n + grain - 1) / grain;
  const int threads = std::min(
      {thread_budget(), chunks, std::max(1, n / std::max(1, min_per_thread)), kMaxThreads});
  if (threads <= 1) {  // no OpenMP region at all: a small batch pays no fork/join
    for (int c = 0; c < chunks; ++c) f(c * grain, std::min(n, (c + 1) * grain));
    return;
  }
  // Share t is chunks [lo, hi), packed into one word so that front and back claims never
  // overlap: (hi << 32) | lo.
  struct alignas(64) Share {
    std::atomic<uint64_t> range;
  };
  Share shares[kMaxThreads];
  for (int t = 0; t < threads; ++t) {
    const uint64_t lo = uint64_t(int64_t(chunks) * t / threads);
    const uint64_t hi = uint64_t(int64_t(chunks) * (t + 1) / threads);
    shares[t].range.store((hi << 32) | lo, std::memory_order_relaxed);
  }
  auto run = [&](int c) { f(c * grain, std::min(n, (c + 1) * grain)); };
#pragma omp parallel num_threads(threads)
  {
    const int me = omp_get_thread_num();
    for (int q = 0; q < threads; ++q) {
      const int t = (me + q) % threads;
      std::atomic<uint64_t>& r = shares[t].range;
      uint64_t cur = r.load(std::memory_order_relaxed);
      for (;;) {
        const uint64_t lo = cur & 0xffffffffu, hi = cur >> 32;
        if (lo >= hi) break;
        // The owner takes the front chunk, a helper the back one.
        const uint64_t next = q == 0 ? (hi << 32) | (lo + 1) : ((hi - 1) << 32) | lo;
        if (!r.compare_exchange_weak(cur, next, std::memory_order_relaxed)) continue;
        run(int(q == 0 ? lo : hi - 1));
        cur = r.load(std::memory_order_relaxed);
      }
    }
  }
}

}  // namespace batchnav
