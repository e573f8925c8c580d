// One thread budget for the whole process. A pool of budget - 1 workers runs the simulator's
// parallel loop (parallel_for_chunks); a call made while the pool is busy (from another thread,
// or nested inside a chunk) runs on oneTBB, capped to the same number. The pool's workers spin
// for 200 us after a call, then sleep until the next one, so that the two do not oversubscribe
// the cores for long. The pool is kept because it measurably wins on the step on a quiet
// machine: it starts its workers in 1.3-1.4 us against oneTBB's 2.7-3.2 us, +11 % on 2 threads
// at 1024 robots, +4 % at 4096, +1 % at 16384 (docs/BENCHMARKS.md, "Threads", with its loss on
// small batches when another process takes a core). BATCHNAV_POOL=0 in the environment sends
// every call to oneTBB (scripts/ab_pool.py). There is no OpenMP runtime: the `omp simd` hints
// are compiled with -fopenmp-simd.
//
// Work is split into fixed chunks of instances and every instance's update depends only on its
// own state and its own counter-based random stream, so results are bit-identical for any
// number of threads.
#pragma once

#include <algorithm>
#include <memory>
#include <thread>
#include <type_traits>
#if defined(__x86_64__) || defined(__i386__)
#include <emmintrin.h>
#endif

namespace batchnav {

// One step of a busy wait: `pause` on x86 (a yield elsewhere).
inline void cpu_relax() {
#if defined(__x86_64__) || defined(__i386__)
  _mm_pause();
#else
  std::this_thread::yield();
#endif
}

// Waits while busy() holds, for waits of microseconds: pause, and yield now and then in case the
// thread being waited for lost its core (more threads than CPUs).
template <class Busy>
void spin_while(Busy busy) {
  for (int spins = 1; busy(); ++spins) {
    if (spins % 4096 == 0)
      std::this_thread::yield();
    else
      cpu_relax();
  }
}

// n <= 0 selects the number of hardware threads. Returns the budget in force. Set it between
// parallel loops, from one thread at a time (loops running on other threads read it).
int set_thread_budget(int n);
int thread_budget();

// A budget of the calling thread's own while it lives: thread_budget() on this thread returns
// it, and set_thread_budget() from this thread changes only it (not the process's, the pool's
// size or oneTBB's limit). The sweep runs each concurrent trial on a thread of its own with one
// of these, inside a oneTBB task_arena of the same size, so that a trial's loops use at most its
// share of the cores. Nesting is not supported.
class ScopedThreadBudget {
 public:
  explicit ScopedThreadBudget(int n);
  ~ScopedThreadBudget();
  ScopedThreadBudget(const ScopedThreadBudget&) = delete;
  ScopedThreadBudget& operator=(const ScopedThreadBudget&) = delete;
};

// Index of the share the calling thread started from within a parallel_for_chunks call, for
// tests and diagnostics: on the pool, 0 for the caller and 1, 2, ... for its workers; on the
// oneTBB fallback, whichever share oneTBB gave the thread. 0 outside a call.
int worker_index();

namespace detail {
// first (may be nullptr): run once, before any chunk, by the first thread to start.
void run_chunks(int chunks, int threads, void (*chunk)(void*, int), void* ctx,
                void (*first)(void*) = nullptr, void* first_ctx = nullptr);
}  // namespace detail

// Threads parallel_for_chunks(n, grain, f, min_per_thread) runs on.
inline int parallel_threads(int n, int grain, int min_per_thread = 1) {
  const int chunks = (n + grain - 1) / grain;
  return std::max(1, std::min({thread_budget(), chunks, n / std::max(1, min_per_thread)}));
}

// Chunks in each thread's share: ceil(chunks / threads). The last shares may be shorter, or
// empty (5 chunks on 4 threads: 2, 2, 1, 0); a thread with an empty share only takes over
// chunks from the others. BatchState's split columns keep one part per share.
inline int share_chunks(int chunks, int threads) {
  return (chunks + threads - 1) / threads;
}

namespace detail {
template <class F>
void for_chunks(int n, int grain, F& f, int min_per_thread, void (*first)(void*), void* first_ctx) {
  const int chunks = (n + grain - 1) / grain;
  const int threads = parallel_threads(n, grain, min_per_thread);
  if (threads <= 1) {  // no parallel region at all: a small batch pays no fork/join
    if (first) first(first_ctx);
    for (int c = 0; c < chunks; ++c) f(c * grain, std::min(n, (c + 1) * grain));
    return;
  }
  struct Ctx {
    F* f;
    int n, grain;
  } ctx{&f, n, grain};
  run_chunks(
      chunks, threads,
      [](void* p, int c) {
        const Ctx& x = *static_cast<const Ctx*>(p);
        (*x.f)(c * x.grain, std::min(x.n, (c + 1) * x.grain));
      },
      &ctx, first, first_ctx);
}
}  // namespace detail

// Calls f(begin, end) for consecutive chunks of [0, n) of `grain` items, in parallel, using no
// more threads than give each at least min_per_thread items (below that, waking a thread costs
// more than it saves).
//
// Each thread owns a contiguous share of share_chunks() chunks, the same share at every call, so
// the instances it steps stay in its core's cache from one step to the next. It takes its own
// chunks from the front; when they are gone it takes the chunks that another thread has not
// started yet from the back of that thread's share. On a shared machine a core that stalls
// (another tenant, an interrupt) then delays the step by one chunk, not by its whole share.
// Which thread runs a chunk never changes its result. The threads are the pool's (core/
// parallel.cpp): its workers spin for a while after each call, so the next one starts them
// within about a microsecond (bench: BM_ParallelChunks/2/2; docs/BENCHMARKS.md, "Threads").
// A call made while the pool is in use, from another thread or from inside a
// chunk, runs on oneTBB, one task per share. oneTBB's workers are capped at the budget too, but
// apart from the pool's: two threads stepping envs at the same time can have up to
// 2 x (budget - 1) workers besides themselves.
template <class F>
void parallel_for_chunks(int n, int grain, F&& f, int min_per_thread = 1) {
  detail::for_chunks(n, grain, f, min_per_thread, nullptr, nullptr);
}

// As parallel_for_chunks, with first() called once before any chunk runs: on the calling thread
// when the loop runs on one thread, else by whichever thread starts first while the others wait
// for it, so that it overlaps with their start-up (BatchEnv::step checks the actions this way).
// If first() throws, no chunk runs and the exception reaches the caller. first() must not use
// oneTBB or wait for another thread (a thread waiting inside it could take up a task of this
// loop that waits for first() in turn).
template <class First, class F>
void parallel_for_chunks_after(First&& first, int n, int grain, F&& f, int min_per_thread = 1) {
  using Fn = std::remove_reference_t<First>;
  detail::for_chunks(
      n, grain, f, min_per_thread, [](void* p) { (*static_cast<Fn*>(p))(); },
      const_cast<void*>(static_cast<const void*>(std::addressof(first))));
}

}  // namespace batchnav
