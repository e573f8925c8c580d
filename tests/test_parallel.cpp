// core/parallel.hpp: parallel_for_chunks runs every chunk exactly once, including the chunks
// that one thread takes over from another that stalls.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <optional>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "core/parallel.hpp"
#include "test_helpers.hpp"

using namespace batchnav;

namespace {

using tst::BudgetGuard;

// Runs parallel_for_chunks over n items and returns how often each item was visited, and
// (through ran_by) which thread ran each chunk. threads > 0: under that budget (1 again after);
// 0: under the budget in force, left as it is.
std::vector<int> visits(int n, int grain, int threads, std::vector<int>* ran_by, int stall_thread,
                        std::vector<int>* order = nullptr) {
  std::optional<BudgetGuard> guard;
  if (threads > 0) guard.emplace(threads);
  std::vector<std::atomic<int>> count(n);
  const int chunks = (n + grain - 1) / grain;
  std::vector<int> by(chunks, -1), seq(chunks, -1);
  std::atomic<int> started{0};
  parallel_for_chunks(n, grain, [&](int b, int e) {
    const int me = worker_index();
    by[b / grain] = me;
    seq[b / grain] = started.fetch_add(1);
    for (int i = b; i < e; ++i) count[i].fetch_add(1);
    if (me == stall_thread) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  });
  if (ran_by) *ran_by = by;
  if (order) *order = seq;
  std::vector<int> out(n);
  for (int i = 0; i < n; ++i) out[i] = count[i].load();
  return out;
}

}  // namespace

TEST(ParallelForChunks, EveryItemOnceForAnyThreadCountAndGrain) {
  for (int threads : {1, 2, 3, 7})
    for (int n : {1, 15, 16, 17, 1000, 4096})
      for (int grain : {1, 16, 64}) {
        const std::vector<int> v = visits(n, grain, threads, nullptr, -1);
        for (int i = 0; i < n; ++i)
          ASSERT_EQ(v[i], 1) << "item " << i << " of " << n << ", grain " << grain << ", "
                             << threads << " threads";
      }
}

// Thread 0 sleeps after each chunk: thread 1 finishes its own share, then takes the rest of
// thread 0's from the back. Every chunk still runs once, and in each share the owner's chunks
// are a run at the front and the helper's a run at the back (no chunk is taken from the middle).
TEST(ParallelForChunks, AStalledThreadsChunksAreTakenOverOnce) {
  BudgetGuard guard(2);
  parallel_for_chunks(64 * 16, 16, [](int, int) {});  // the worker is up before the timed call
  std::vector<int> by, seq;
  const std::vector<int> v = visits(64 * 16, 16, 0, &by, 0, &seq);
  for (int i = 0; i < 64 * 16; ++i) ASSERT_EQ(v[i], 1) << "item " << i;
  if (std::count(by.begin(), by.end(), 1) == 0) GTEST_SKIP() << "no second thread ran";
  for (int owner : {0, 1}) {
    const int lo = 32 * owner, hi = lo + 32;
    int c = lo;
    while (c < hi && by[c] == owner) ++c;
    while (c < hi && by[c] == 1 - owner) ++c;
    EXPECT_EQ(c, hi) << "share of thread " << owner << ": chunk " << c << " breaks the runs";
  }
  // Thread 0 sleeps 20 ms per chunk: thread 1 has taken over most of its share, last chunk
  // first (from the back: each chunk it took there started before the one below it).
  EXPECT_GT(std::count(by.begin(), by.begin() + 32, 1), 16);
  for (int c = 1; c < 32; ++c)
    if (by[c - 1] == 1 && by[c] == 1) {
      EXPECT_GT(seq[c - 1], seq[c]) << "chunk " << c << " was taken before chunk " << c - 1;
    }
}

// Two threads calling at the same time (they start together behind a spin barrier; one gets the
// pool, the other, finding it busy, oneTBB), a call made from inside a chunk, and calls after the
// workers have gone idle: every item once.
TEST(ParallelForChunks, ConcurrentNestedAndAfterSleepCallsVisitEveryItemOnce) {
  BudgetGuard guard(2);
  auto check = [](int n, int grain) {
    std::vector<std::atomic<int>> count(n);
    parallel_for_chunks(n, grain, [&](int b, int e) {
      for (int i = b; i < e; ++i) count[i].fetch_add(1);
    });
    for (int i = 0; i < n; ++i)
      if (count[i].load() != 1) return false;
    return true;
  };
  for (int round = 0; round < 50; ++round) {
    bool a = false, b = false;
    std::atomic<int> ready{0};
    auto together = [&] {
      ready.fetch_add(1);
      while (ready.load() < 2) std::this_thread::yield();
    };
    std::thread other([&] {
      together();
      b = check(4096, 16);
    });
    together();
    a = check(4096, 16);
    other.join();
    ASSERT_TRUE(a && b) << "round " << round;
  }
  std::vector<std::atomic<int>> outer(256), inner(256 * 64);
  parallel_for_chunks(256, 16, [&](int b, int e) {
    for (int i = b; i < e; ++i) outer[i].fetch_add(1);
    parallel_for_chunks(64, 16, [&](int ib, int ie) {
      for (int j = ib; j < ie; ++j) inner[size_t(b) * 64 + j].fetch_add(1);
    });
  });
  for (int i = 0; i < 256; ++i) ASSERT_EQ(outer[i].load(), 1) << "outer item " << i;
  for (int c = 0; c < 256; c += 16)
    for (int j = 0; j < 64; ++j) ASSERT_EQ(inner[size_t(c) * 64 + j].load(), 1);
  for (int round = 0; round < 3; ++round) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));  // long enough for workers to idle
    ASSERT_TRUE(check(1000, 16)) << "after sleep " << round;
  }
}

// parallel_for_chunks_after: first() runs once, before any chunk, on one thread or two; when it
// throws, no chunk runs and the caller gets the exception.
TEST(ParallelForChunks, FirstRunsOnceBeforeAnyChunk) {
  for (int threads : {1, 2}) {
    BudgetGuard guard(threads);
    for (int round = 0; round < 200; ++round) {
      std::atomic<int> first_calls{0}, early{0}, items{0};
      parallel_for_chunks_after(
          [&] {
            std::this_thread::yield();
            first_calls.fetch_add(1);
          },
          1024, 16,
          [&](int b, int e) {
            if (first_calls.load() != 1) early.fetch_add(1);
            items.fetch_add(e - b);
          });
      ASSERT_EQ(first_calls.load(), 1) << threads << " threads, round " << round;
      ASSERT_EQ(early.load(), 0) << "a chunk ran before first(), round " << round;
      ASSERT_EQ(items.load(), 1024);
      std::atomic<int> ran{0};
      try {
        parallel_for_chunks_after([] { throw std::invalid_argument("bad"); }, 1024, 16,
                                  [&](int, int) { ran.fetch_add(1); });
        ADD_FAILURE() << "no exception";
      } catch (const std::invalid_argument& e) {
        EXPECT_STREQ(e.what(), "bad");
      }
      ASSERT_EQ(ran.load(), 0) << threads << " threads, round " << round;
    }
  }
}

// The pool's workers come and go with the budget: a smaller budget lets the extra ones go, a
// larger one starts them in its first call. Changing it between calls, up and down, in any
// order, neither hangs nor loses a chunk (a worker thread that starts late must still see the
// pool's current call, or its stop, and not wait for a call that has gone by).
TEST(ParallelForChunks, BudgetChangesBetweenCallsVisitEveryItemOnce) {
  BudgetGuard guard(1);
  const int budgets[] = {2, 1, 3, 2, 4, 1, 4, 2, 2, 3, 1, 1, 2};
  for (int round = 0; round < tst::scaled(40, 8); ++round)
    for (int b : budgets) {
      set_thread_budget(b);
      const std::vector<int> v = visits(1000, 16, 0, nullptr, -1);
      for (int i = 0; i < 1000; ++i)
        ASSERT_EQ(v[i], 1) << "item " << i << ", budget " << b << ", round " << round;
    }
}

// A chunk that throws, on whichever thread runs it: the caller gets the exception once every
// thread has left the call (the chunks not yet started when it was thrown may or may not run),
// and the next call works as before.
TEST(ParallelForChunks, AChunksExceptionReachesTheCaller) {
  BudgetGuard guard(2);
  for (int bad : {0, 40, 63}) {
    for (int round = 0; round < 50; ++round) {
      try {
        parallel_for_chunks(64 * 16, 16, [&](int b, int) {
          if (b / 16 == bad) throw std::runtime_error("chunk " + std::to_string(bad));
        });
        ADD_FAILURE() << "no exception";
      } catch (const std::runtime_error& e) {
        EXPECT_EQ(std::string(e.what()), "chunk " + std::to_string(bad)) << "round " << round;
      }
      ASSERT_EQ(thread_budget(), 2);
      const std::vector<int> v = visits(1000, 16, 0, nullptr, -1);
      for (int i = 0; i < 1000; ++i) ASSERT_EQ(v[i], 1) << "item " << i << " after the throw";
    }
  }
}
