#include "core/parallel.hpp"

#include <omp.h>
#include <tbb/blocked_range.h>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>
#include <tbb/partitioner.h>

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <exception>
#include <memory>
#include <thread>
#include <vector>
#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#endif

namespace batchnav {

namespace {
inline void cpu_relax() {
#if defined(__x86_64__) || defined(__i386__)
  _mm_pause();
#else
  std::this_thread::yield();
#endif
}

int g_budget = 1;
std::unique_ptr<tbb::global_control> g_tbb_limit;
thread_local int t_worker = 0;

// Share t is chunks [lo, hi), packed into one word so that front and back claims never
// overlap: (hi << 32) | lo. One cache line each.
struct alignas(64) Share {
  std::atomic<uint64_t> range;
};
}  // namespace

int set_thread_budget(int n) {
  if (n <= 0) n = int(std::max(1u, std::thread::hardware_concurrency()));
  g_budget = n;
  omp_set_num_threads(n);
  g_tbb_limit = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism,
                                                      size_t(n));
  return g_budget;
}

int thread_budget() {
  return g_budget;
}

int worker_index() {
  return t_worker;
}

namespace detail {

void run_chunks(int chunks, int threads, void (*chunk)(void*, int), void* ctx, void (*first)(void*),
                void* first_ctx) {
  // Per call, on the caller's stack: calls on different threads, or nested ones, do not meet.
  constexpr int kInline = 8;
  Share inline_shares[kInline];
  std::unique_ptr<Share[]> heap;  // more than kInline threads: the one allocation of a call
  Share* shares = inline_shares;
  if (threads > kInline) heap.reset(shares = new Share[size_t(threads)]);
  const int per = share_chunks(chunks, threads);
  for (int t = 0; t < threads; ++t) {
    const uint64_t lo = uint64_t(std::min(chunks, per * t));
    const uint64_t hi = uint64_t(std::min(chunks, per * (t + 1)));
    shares[t].range.store((hi << 32) | lo, std::memory_order_relaxed);
  }
  // first(): claimed by the first thread to start; the others wait until it has run.
  enum : int { kUnclaimed, kRunning, kDone, kFailed };
  struct alignas(64) FirstState {
    std::atomic<int> stage;
  } first_state{first ? kUnclaimed : kDone};
  std::exception_ptr first_error;
  auto run_first = [&]() {
    std::atomic<int>& stage = first_state.stage;
    int at = stage.load(std::memory_order_acquire);
    if (at == kUnclaimed &&
        stage.compare_exchange_strong(at, kRunning, std::memory_order_acq_rel)) {
      try {
        first(first_ctx);
        stage.store(kDone, std::memory_order_release);
      } catch (...) {
        first_error = std::current_exception();
        stage.store(kFailed, std::memory_order_release);
      }
      return stage.load(std::memory_order_relaxed) == kDone;
    }
    // Spin while the thread that claimed it runs it (a few microseconds); yield now and then, in
    // case that thread lost its core.
    for (int spins = 1; (at = stage.load(std::memory_order_acquire)) == kRunning; ++spins) {
      if (spins % 4096 == 0)
        std::this_thread::yield();
      else
        cpu_relax();
    }
    return at == kDone;
  };
  auto work = [&](int me) {
    if (first && !run_first()) return;
    const int saved = t_worker;
    t_worker = me;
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
        chunk(ctx, int(q == 0 ? lo : hi - 1));
        cur = r.load(std::memory_order_relaxed);
      }
    }
    t_worker = saved;
  };
  // One task per share; the static partitioner spreads them over the threads without
  // rebalancing (the shares do that: a thread that gets two tasks, or starts late, finds the
  // chunks it could not take already done).
  tbb::parallel_for(
      tbb::blocked_range<int>(0, threads, 1),
      [&](const tbb::blocked_range<int>& r) {
        for (int me = r.begin(); me < r.end(); ++me) work(me);
      },
      tbb::static_partitioner());
  if (first_error) std::rethrow_exception(first_error);
}

}  // namespace detail

}  // namespace batchnav
