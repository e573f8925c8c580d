#include "core/parallel.hpp"

#include <tbb/blocked_range.h>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>
#include <tbb/partitioner.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <cstdlib>
#include <exception>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <utility>
#include <vector>
namespace batchnav {

namespace {
std::atomic<int> g_budget{1};  // set between loops, from one thread at a time
std::unique_ptr<tbb::global_control> g_tbb_limit;
thread_local int t_budget = 0;  // > 0: this thread's own (ScopedThreadBudget)
thread_local int t_worker = 0;
thread_local bool t_in_pool = false;  // inside a call that the pool runs

// Share t is chunks [lo, hi), packed into one word so that front and back claims never
// overlap: (hi << 32) | lo. One cache line each.
struct alignas(64) Share {
  std::atomic<uint64_t> range;
};

// The step's own workers: budget - 1 threads that, after each call, spin on the pool's state for
// a while (kSpinFor) before they sleep on it, so that the next call, typically 20-100 us later,
// starts them in well under a microsecond. oneTBB's workers leave the arena when its work runs
// out and come back through its market, about 2.5 us after the call on this machine
// (docs/BENCHMARKS.md, "Threads"). Only one call at a time uses the pool; a call made
// while it is busy (from another thread, or from inside a chunk) goes to oneTBB instead.
class Pool {
 public:
  // Never destroyed: its workers sleep (or spin out their 200 us) until the process ends, so
  // that exit() from any thread, a worker's included, joins nothing.
  static Pool& get() {
    static Pool* pool = new Pool;
    return *pool;
  }

  // Runs job(ctx, me) for me = 0 (on the caller) and on every worker below `threads` that
  // starts before the caller has finished its own part; returns when those have left. false:
  // the pool is in use, nothing ran.
  bool run(int threads, void (*job)(void*, int), void* ctx) {
    if (t_in_pool || busy_.exchange(true, std::memory_order_acquire)) return false;
    Release release{busy_};  // also if starting a worker throws (no more threads)
    if (int(workers_.size()) < threads - 1) resize(threads - 1);
    job_ = job;
    ctx_ = ctx;
    threads_ = threads;
    error_ = nullptr;
    epoch_ = uint32_t(epoch_ + 1);
    state_.store(uint64_t(epoch_) << 32, std::memory_order_seq_cst);
    if (sleepers_.load(std::memory_order_seq_cst) > 0) wake_all();
    std::exception_ptr mine;
    t_in_pool = true;
    try {
      job(ctx, 0);
    } catch (...) {
      mine = std::current_exception();
    }
    t_in_pool = false;
    // Close the call: workers that have not entered yet stay out; wait for those inside.
    state_.fetch_or(kClosed, std::memory_order_acq_rel);
    spin_while([&] { return (state_.load(std::memory_order_acquire) & kCount) != 0; });
    std::exception_ptr theirs = std::exchange(error_, nullptr);
    if (mine) std::rethrow_exception(mine);
    if (theirs) std::rethrow_exception(theirs);
    return true;
  }

  // Called with the pool idle and held (by shrink() or run()).
  void resize(int workers) {
    if (int(workers_.size()) == workers) return;
    stop_.store(true, std::memory_order_relaxed);
    epoch_ = uint32_t(epoch_ + 1);
    state_.store((uint64_t(epoch_) << 32) | kClosed, std::memory_order_seq_cst);
    wake_all();
    for (std::thread& t : workers_) t.join();
    workers_.clear();
    stop_.store(false, std::memory_order_relaxed);
    // Each worker starts from the epoch now in force, however late its thread gets going.
    for (int w = 0; w < workers; ++w)
      workers_.emplace_back([this, w, at = epoch_] { loop(w + 1, at); });
  }

  // A smaller budget lets the workers above it go (a larger one starts them in the next call).
  // Called from inside a call (a chunk setting the budget), it leaves them: they take no part in
  // calls with fewer threads, and the next budget set outside a call lets them go.
  void shrink(int workers) {
    if (t_in_pool) return;
    while (busy_.exchange(true, std::memory_order_acquire)) std::this_thread::yield();
    Release release{busy_};
    if (int(workers_.size()) > workers) resize(workers);
  }

 private:
  struct Release {  // gives the pool back at the end of the scope that took it
    std::atomic<bool>& busy;
    ~Release() { busy.store(false, std::memory_order_release); }
  };
  static constexpr uint64_t kClosed = uint64_t(1) << 31, kCount = kClosed - 1;
  static constexpr auto kSpinFor = std::chrono::microseconds(200);

  void wake_all() {
    { std::lock_guard<std::mutex> lock(sleep_mutex_); }  // a sleeper is either in wait() or
    wake_.notify_all();                                  // will see the new state
  }

  void loop(int me, uint32_t seen) {
    t_in_pool = true;
    for (;;) {
      uint64_t s = state_.load(std::memory_order_acquire);
      if ((s >> 32) == seen) {
        auto until = std::chrono::steady_clock::now() + kSpinFor;
        for (int spins = 1; ((s = state_.load(std::memory_order_acquire)) >> 32) == seen; ++spins) {
          if (spins % 256 == 0 && std::chrono::steady_clock::now() > until) {
            std::unique_lock<std::mutex> lock(sleep_mutex_);
            sleepers_.fetch_add(1, std::memory_order_seq_cst);
            while ((state_.load(std::memory_order_seq_cst) >> 32) == seen) wake_.wait(lock);
            sleepers_.fetch_sub(1, std::memory_order_relaxed);
            until = std::chrono::steady_clock::now() + kSpinFor;
          } else {
            cpu_relax();
          }
        }
      }
      seen = s >> 32;
      if (stop_.load(std::memory_order_relaxed)) return;
      // Enter, unless the call is closed or a newer one has begun.
      bool in = false;
      while ((s >> 32) == seen && !(s & kClosed))
        if (state_.compare_exchange_weak(s, s + 1, std::memory_order_acquire)) {
          in = true;
          break;
        }
      if (!in) continue;
      if (me < threads_) {
        try {
          job_(ctx_, me);
        } catch (...) {
          std::lock_guard<std::mutex> lock(error_mutex_);
          if (!error_) error_ = std::current_exception();
        }
      }
      state_.fetch_sub(1, std::memory_order_release);
    }
  }

  alignas(64) std::atomic<uint64_t> state_{0};  // (epoch << 32) | closed | workers inside
  alignas(64) std::atomic<int> sleepers_{0};
  alignas(64) std::atomic<bool> busy_{false};
  std::atomic<bool> stop_{false};
  uint32_t epoch_ = 0;
  void (*job_)(void*, int) = nullptr;
  void* ctx_ = nullptr;
  int threads_ = 0;
  std::exception_ptr error_;
  std::mutex error_mutex_, sleep_mutex_;
  std::condition_variable wake_;
  std::vector<std::thread> workers_;
};
}  // namespace

int set_thread_budget(int n) {
  if (n <= 0) n = int(std::max(1u, std::thread::hardware_concurrency()));
  if (t_budget > 0) return t_budget = n;
  g_budget.store(n, std::memory_order_relaxed);
  Pool::get().shrink(n - 1);
  g_tbb_limit = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism,
                                                      size_t(n));
  return n;
}

int thread_budget() {
  return t_budget > 0 ? t_budget : g_budget.load(std::memory_order_relaxed);
}

ScopedThreadBudget::ScopedThreadBudget(int n) {
  t_budget = n > 0 ? n : int(std::max(1u, std::thread::hardware_concurrency()));
}

ScopedThreadBudget::~ScopedThreadBudget() {
  t_budget = 0;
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
    // Wait while the thread that claimed it runs it (a few microseconds).
    spin_while([&] { return (at = stage.load(std::memory_order_acquire)) == kRunning; });
    return at == kDone;
  };
  auto work = [&](int me) {
    if (first && !run_first()) return;
    struct Index {  // worker_index() is me inside this call, even if a chunk throws
      int saved = t_worker;
      ~Index() { t_worker = saved; }
    } index;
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
  };
  // On the pool: share me on its thread me. If the pool is busy, on oneTBB: one task per share;
  // the static partitioner spreads them over the threads without rebalancing (the shares do
  // that: a thread that gets two tasks, or starts late, finds the chunks it could not take
  // already done).
  struct Work {
    decltype(work)* f;
  } w{&work};
  // BATCHNAV_POOL=0 in the environment sends every call to oneTBB: the A/B of the two
  // (docs/BENCHMARKS.md, "Threads").
  static const bool use_pool = [] {
    const char* v = std::getenv("BATCHNAV_POOL");
    return !(v && std::string(v) == "0");
  }();
  if (!use_pool || !Pool::get().run(
                       threads, [](void* p, int me) { (*static_cast<Work*>(p)->f)(me); }, &w))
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
