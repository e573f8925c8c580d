// batchnav_chunk_times: how long each chunk of BatchEnv::step takes, by its place in the batch
// and by the thread that ran it (EnvDiagnostics::set_chunk_probe). On two threads it shows the
// chunks next to the boundary between the threads' shares (docs/BENCHMARKS.md, thread
// scaling).
//
//   build/bench/batchnav_chunk_times [--world W] [--rays R] [--envs N] [--threads T]
//                                    [--steps S] [--split | --step-times]
//
// --split compares one env stepped on T threads with T separate envs of N / T robots, one
// thread each (separate allocations: no share boundary inside a column), running freely and
// meeting after every step at a spin barrier, as a synchronous step must.
//
// --step-times times every step() call of two envs of the same case, one on 1 thread and one on
// T threads, in 10 interleaved rounds of S / 10 steps each, and prints the spread of the step's
// wall time for each with the ratios of their minima, 10th percentiles and medians: on a
// shared machine a step waits for the slower of its T cores, so the tail shows what the host
// does and the low percentiles what the code does (docs/BENCHMARKS.md, thread scaling).
#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <exception>
#include <memory>
#include <span>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>
#if defined(__x86_64__) || defined(__i386__)
#include <x86intrin.h>
#endif

#include "bench/bench_lib.hpp"
#include "core/parallel.hpp"
#include "envs/diagnostics.hpp"
#include "envs/env.hpp"
#include "envs/settings.hpp"

using namespace batchnav;

namespace {

inline uint64_t ticks() {
#if defined(__x86_64__) || defined(__i386__)
  return __rdtsc();
#else
  return uint64_t(std::chrono::steady_clock::now().time_since_epoch().count());
#endif
}

// Per thread (worker index): a running sum of ticks and a count for each chunk, in the thread's
// own allocation, so that the threads never write to one cache line.
struct alignas(64) ThreadSums {
  std::vector<uint64_t> ticks;
  std::vector<uint32_t> runs;
};

struct Log {
  int grain = 1;
  std::vector<ThreadSums> threads;
};

thread_local uint64_t t_begin = 0;

// The least a synchronous step can do to join its threads: each one spins until all have
// arrived (no sleeping, no work handed out).
class SpinBarrier {
 public:
  explicit SpinBarrier(int n) : n_(n) {}
  void wait() {
    const int phase = phase_.load(std::memory_order_acquire);
    if (arrived_.fetch_add(1, std::memory_order_acq_rel) == n_ - 1) {
      arrived_.store(0, std::memory_order_relaxed);
      phase_.store(phase + 1, std::memory_order_release);
      return;
    }
    spin_while([&] { return phase_.load(std::memory_order_acquire) == phase; });
  }

 private:
  const int n_;
  alignas(64) std::atomic<int> arrived_{0};
  alignas(64) std::atomic<int> phase_{0};
};

void probe(void* ctx, int b, int, bool done) {
  if (!done) {
    t_begin = ticks();
    return;
  }
  const uint64_t t = ticks();
  Log& log = *static_cast<Log*>(ctx);
  ThreadSums& mine = log.threads[size_t(worker_index())];
  const size_t c = size_t(b / log.grain);
  mine.ticks[c] += t - t_begin;
  ++mine.runs[c];
}

// The case every mode runs: a world, its LiDAR, the robots, the threads and the steps timed,
// with `batchnav bench`'s actions.
struct Case {
  std::string world = "tb3_8x8_complex";
  int rays = 10, envs = 4096, threads = 2, steps = 3000;
  Settings settings(int n) const { return bench_settings(world, rays, n); }
};

// Actions for robots [first, first + n) of step k.
std::span<const float> actions_of(const ActionTape& tape, int k, int first, int n) {
  return std::span<const float>(tape.block(k) + size_t(first) * 2, size_t(n) * 2);
}

// --split: one env on 1 thread and on T threads against T envs of N / T robots, one thread
// each, running freely and meeting after every step.
void run_split(const Case& cs) {
  const auto& [world, rays, envs, threads, steps] = cs;
  const ActionTape tape(envs);  // as `batchnav bench`
  auto settings = [&](int n) { return cs.settings(n); };
  auto actions = [&](int k, int first, int n) { return actions_of(tape, k, first, n); };
  // Robot steps/s of `env` over `steps` steps after 200 untimed ones.
  // With a barrier, the thread waits after every step until all have made it.
  SpinBarrier* lockstep = nullptr;
  auto rate = [&](BatchEnv& env, int first) {
    const int n = env.n_envs();
    for (int k = 0; k < 200; ++k) {
      env.step(actions(k, first, n));
      if (lockstep) lockstep->wait();
    }
    const auto t0 = std::chrono::steady_clock::now();
    for (int k = 0; k < steps; ++k) {
      env.step(actions(200 + k, first, n));
      if (lockstep) lockstep->wait();
    }
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return double(steps) * n / s;
  };
  set_thread_budget(1);
  BatchEnv one(settings(envs));
  one.reset(1);
  const double r1 = rate(one, 0);
  set_thread_budget(threads);
  BatchEnv shared(settings(envs));
  shared.reset(1);
  const double rt = rate(shared, 0);
  set_thread_budget(1);
  const int part = envs / threads;
  std::vector<std::unique_ptr<BatchEnv>> parts;
  for (int t = 0; t < threads; ++t) {
    parts.push_back(std::make_unique<BatchEnv>(settings(part)));
    parts.back()->reset(uint64_t(t + 1));
  }
  // The sum of the envs' rates, each on its own thread (the one barrier's threads meet
  // after every step: each step then takes as long as the slowest env's).
  auto together = [&](SpinBarrier* barrier) {
    lockstep = barrier;
    std::vector<double> rp(static_cast<size_t>(threads), 0.0);
    std::vector<std::thread> pool;
    for (int t = 1; t < threads; ++t)
      pool.emplace_back([&, t] { rp[size_t(t)] = rate(*parts[size_t(t)], t * part); });
    rp[0] = rate(*parts[0], 0);
    for (std::thread& th : pool) th.join();
    double sum = 0;
    for (double r : rp) sum += r;
    return sum;
  };
  const double sum = together(nullptr);
  SpinBarrier barrier(threads);
  const double met = together(&barrier);
  std::printf("%s, %d rays, %d steps each, robot steps/s\n", world.c_str(), rays, steps);
  std::printf("one env of %d robots, 1 thread:        %.3e\n", envs, r1);
  std::printf("one env of %d robots, %d threads:       %.3e  (%.2f x)\n", envs, threads, rt,
              rt / r1);
  std::printf("%d envs of %d robots, 1 thread each:   %.3e  (%.2f x)\n", threads, part, sum,
              sum / r1);
  std::printf("the same, meeting after every step:   %.3e  (%.2f x)\n", met, met / r1);
}

// --step-times: the spread of one step's wall time on 1 thread and on T threads.
void run_step_times(const Case& cs) {
  const auto& [world, rays, envs, threads, steps] = cs;
  const ActionTape tape(envs);  // as `batchnav bench`
  auto settings = [&](int n) { return cs.settings(n); };
  auto actions = [&](int k, int first, int n) { return actions_of(tape, k, first, n); };
  constexpr int kRounds = 10;
  const int per_round = std::max(1, steps / kRounds);
  struct Run {
    int threads;
    std::unique_ptr<BatchEnv> env;
    std::vector<double> us;
    int k = 0;
  };
  std::vector<Run> runs;
  for (int t : {1, threads}) {
    set_thread_budget(t);
    runs.push_back({t, std::make_unique<BatchEnv>(settings(envs)), {}});
    runs.back().env->reset(1);
  }
  for (int round = 0; round < kRounds; ++round)
    for (Run& r : runs) {
      set_thread_budget(r.threads);
      for (int k = 0; k < 20; ++k) r.env->step(actions(r.k++, 0, envs));  // untimed
      for (int k = 0; k < per_round; ++k) {
        const auto t0 = std::chrono::steady_clock::now();
        r.env->step(actions(r.k++, 0, envs));
        r.us.push_back(
            std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0)
                .count());
      }
    }
  std::printf("%s, %d rays, %d robots, %d rounds of %d steps; wall time of one step, us\n",
              world.c_str(), rays, envs, kRounds, per_round);
  std::printf(
      "threads  used      min      p10   median      p90      p99     mean  robot steps/s\n");
  std::vector<std::vector<double>> q;
  for (Run& r : runs) {
    std::vector<double> s = r.us;
    std::sort(s.begin(), s.end());
    auto at = [&](double f) { return s[std::min(s.size() - 1, size_t(f * double(s.size())))]; };
    double sum = 0;
    for (double u : s) sum += u;
    const double mean = sum / double(s.size());
    q.push_back({s.front(), at(0.1), at(0.5)});
    set_thread_budget(r.threads);  // "used": the threads the step ran on with that budget
    std::printf("%7d %5d %8.1f %8.1f %8.1f %8.1f %8.1f %8.1f  %13.4g\n", r.threads,
                r.env->threads_for_step(), s.front(), at(0.1), at(0.5), at(0.9), at(0.99), mean,
                envs / mean * 1e6);
  }
  std::printf("1 thread over %d thread%s: min %.2f x, p10 %.2f x, median %.2f x\n", threads,
              threads == 1 ? "" : "s", q[0][0] / q[1][0], q[0][1] / q[1][1], q[0][2] / q[1][2]);
}

// The default: each chunk's mean time by its place in the batch and the threads that ran it.
void run_chunks(const Case& cs) {
  const auto& [world, rays, envs, threads, steps] = cs;
  const ActionTape tape(envs);  // as `batchnav bench`
  auto settings = [&](int n) { return cs.settings(n); };
  auto actions = [&](int k, int first, int n) { return actions_of(tape, k, first, n); };
  set_thread_budget(threads);
  BatchEnv env(settings(envs));
  env.reset(1);
  auto block = [&](int k) { return actions(k, 0, envs); };
  for (int k = 0; k < 200; ++k) env.step(block(k));

  // The chunk size the step picks (the first chunk's length, from one probed step).
  int first_end = envs;
  EnvDiagnostics::set_chunk_probe(
      env,
      [](void* ctx, int b, int e, bool done) {
        if (done && b == 0) *static_cast<int*>(ctx) = e;
      },
      &first_end);
  env.step(block(200));
  Log log;
  log.grain = first_end;
  const int chunks = (envs + log.grain - 1) / log.grain;
  log.threads.resize(size_t(threads));
  for (ThreadSums& t : log.threads)
    t.ticks.assign(size_t(chunks), 0), t.runs.assign(size_t(chunks), 0);

  EnvDiagnostics::set_chunk_probe(env, probe, &log);
  const auto w0 = std::chrono::steady_clock::now();
  const uint64_t c0 = ticks();
  for (int k = 0; k < steps; ++k) env.step(block(201 + k));
  const uint64_t c1 = ticks();
  const double wall_us =
      std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - w0).count();
  EnvDiagnostics::set_chunk_probe(env, nullptr, nullptr);
  const double us_per_tick = wall_us / double(c1 - c0);

  std::vector<double> mean(size_t(chunks), 0.0);
  for (int c = 0; c < chunks; ++c) {
    uint64_t sum = 0, runs = 0;
    for (const ThreadSums& t : log.threads) sum += t.ticks[size_t(c)], runs += t.runs[size_t(c)];
    if (runs != uint64_t(steps))
      throw std::runtime_error("chunk " + std::to_string(c) + " ran " + std::to_string(runs) +
                               " times in " + std::to_string(steps) + " steps");
    mean[size_t(c)] = double(sum) * us_per_tick / steps;
  }
  std::vector<double> sorted = mean;
  std::sort(sorted.begin(), sorted.end());
  const double median = sorted[sorted.size() / 2];
  std::printf(
      "%s, %d rays, %d robots, %d threads (the step used %d), %d steps: %.1f us per step, "
      "chunks of %d\n",
      world.c_str(), rays, envs, threads, env.threads_for_step(), steps, wall_us / steps,
      log.grain);
  std::printf("chunk  robots        mean us  x median  ran on thread (share of steps)\n");
  for (int c = 0; c < chunks; ++c) {
    const int b = c * log.grain, e = std::min(envs, b + log.grain);
    std::printf("%5d  %5d-%-6d  %7.2f  %8.2f ", c, b, e - 1, mean[size_t(c)],
                mean[size_t(c)] / median);
    for (int t = 0; t < threads; ++t)
      if (const uint32_t r = log.threads[size_t(t)].runs[size_t(c)]; r > 0)
        std::printf(" %d (%.1f %%)", t, 100.0 * r / steps);
    std::printf("\n");
  }
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"time each chunk of BatchEnv::step by its place in the batch"};
  Case cs;
  app.add_option("--world", cs.world, "world preset");
  app.add_option("--rays", cs.rays, "LiDAR rays")->check(CLI::Range(1, kMaxRays));
  app.add_option("--envs", cs.envs, "robots")->check(CLI::Range(1, 1 << 20));
  app.add_option("--threads", cs.threads, "thread budget")->check(CLI::Range(1, 64));
  app.add_option("--steps", cs.steps, "steps timed (after 200 untimed ones)")
      ->check(CLI::Range(1, 100000));
  bool split = false;
  app.add_flag("--split", split,
               "instead: robot steps/s of one env of --envs robots on 1 thread and on --threads "
               "threads, and of --threads envs of envs/threads robots, one thread each, running "
               "freely and meeting after every step");
  bool step_times = false;
  app.add_flag("--step-times", step_times,
               "instead: the spread of one step's wall time on 1 thread and on --threads threads "
               "(10 interleaved rounds of --steps / 10 steps each)")
      ->excludes("--split");
  CLI11_PARSE(app, argc, argv);
  try {
    if (split)
      run_split(cs);
    else if (step_times)
      run_step_times(cs);
    else
      run_chunks(cs);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "batchnav_chunk_times: %s\n", e.what());
    return 2;
  }
  return 0;
}
