// batchnav_chunk_times: how long each chunk of BatchEnv::step takes, by its place in the batch
// and by the thread that ran it (BatchEnv::set_chunk_probe). On two threads it shows the
// chunks next to the boundary between the threads' shares (docs/BENCHMARKS.md, thread
// scaling).
//
//   build/bench/batchnav_chunk_times [--world W] [--rays R] [--envs N] [--threads T]
//                                    [--steps S]
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <exception>
#include <string>
#include <vector>
#if defined(__x86_64__) || defined(__i386__)
#include <x86intrin.h>
#endif

#include "core/config.hpp"
#include "core/parallel.hpp"
#include "core/rng.hpp"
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

struct Record {
  uint64_t ticks = 0;
  int worker = -1;
};

// One record per (step, chunk), written by the thread that ran the chunk.
struct Log {
  int step = 0, grain = 1, chunks = 1;
  std::vector<Record> records;
};

thread_local uint64_t t_begin = 0;

void probe(void* ctx, int b, int, bool done) {
  if (!done) {
    t_begin = ticks();
    return;
  }
  const uint64_t t = ticks();
  Log& log = *static_cast<Log*>(ctx);
  Record& r = log.records[size_t(log.step) * size_t(log.chunks) + size_t(b / log.grain)];
  r.ticks = t - t_begin;
  r.worker = worker_index();
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"time each chunk of BatchEnv::step by its place in the batch"};
  std::string world = "tb3_8x8_complex";
  int rays = 10, envs = 4096, threads = 2, steps = 3000;
  app.add_option("--world", world, "world preset");
  app.add_option("--rays", rays, "LiDAR rays")->check(CLI::Range(1, kMaxRays));
  app.add_option("--envs", envs, "robots")->check(CLI::Range(1, 1 << 20));
  app.add_option("--threads", threads, "thread budget")->check(CLI::Range(1, 64));
  app.add_option("--steps", steps, "steps timed (after 200 untimed ones)")
      ->check(CLI::Range(1, 100000));
  CLI11_PARSE(app, argc, argv);
  try {
    Settings s = resolve_settings(world, "", {});
    s.n_envs = envs;
    s.sensor.n_rays = rays;
    if (rays >= 360) s.sensor.fov_deg = 360.0f;
    set_thread_budget(threads);
    BatchEnv env(s);
    env.reset(1);
    // Random actions, eight blocks cycled (as `batchnav bench`).
    std::vector<float> tape(size_t(8) * size_t(envs) * 2);
    CounterRng rng(stream_key(7, uint64_t(RngPurpose::kPolicy)));
    for (size_t k = 0; k < tape.size(); k += 2)
      tape[k] = rng.uniform(), tape[k + 1] = rng.uniform(-1.0f, 1.0f);
    auto block = [&](int k) {
      return std::span<const float>(tape.data() + size_t(k % 8) * size_t(envs) * 2,
                                    size_t(envs) * 2);
    };
    for (int k = 0; k < 200; ++k) env.step(block(k));

    // The chunk size the step picks (the first chunk's length, from one probed step).
    Log log;
    int first_end = envs;
    env.set_chunk_probe(
        [](void* ctx, int b, int e, bool done) {
          if (done && b == 0) *static_cast<int*>(ctx) = e;
        },
        &first_end);
    env.step(block(200));
    log.grain = first_end;
    log.chunks = (envs + log.grain - 1) / log.grain;
    log.records.assign(size_t(steps) * size_t(log.chunks), Record{});  // touched before timing

    env.set_chunk_probe(probe, &log);
    const auto w0 = std::chrono::steady_clock::now();
    const uint64_t c0 = ticks();
    for (log.step = 0; log.step < steps; ++log.step) env.step(block(201 + log.step));
    const uint64_t c1 = ticks();
    const double wall_us =
        std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - w0).count();
    env.set_chunk_probe(nullptr, nullptr);
    const double us_per_tick = wall_us / double(c1 - c0);

    std::vector<double> mean(size_t(log.chunks), 0.0);
    std::vector<std::vector<int>> by(size_t(log.chunks), std::vector<int>(size_t(threads), 0));
    for (int k = 0; k < steps; ++k)
      for (int c = 0; c < log.chunks; ++c) {
        const Record& r = log.records[size_t(k) * size_t(log.chunks) + size_t(c)];
        mean[size_t(c)] += double(r.ticks) * us_per_tick / steps;
        if (r.worker >= 0 && r.worker < threads) ++by[size_t(c)][size_t(r.worker)];
      }
    std::vector<double> sorted = mean;
    std::sort(sorted.begin(), sorted.end());
    const double median = sorted[sorted.size() / 2];
    std::printf("%s, %d rays, %d robots, %d threads, %d steps: %.1f us per step, chunks of %d\n",
                world.c_str(), rays, envs, threads, steps, wall_us / steps, log.grain);
    std::printf("chunk  robots        mean us  x median  ran on thread (share of steps)\n");
    for (int c = 0; c < log.chunks; ++c) {
      const int b = c * log.grain, e = std::min(envs, b + log.grain);
      std::printf("%5d  %5d-%-6d  %7.2f  %8.2f ", c, b, e - 1, mean[size_t(c)],
                  mean[size_t(c)] / median);
      for (int t = 0; t < threads; ++t)
        if (by[size_t(c)][size_t(t)] > 0)
          std::printf(" %d (%.1f %%)", t, 100.0 * by[size_t(c)][size_t(t)] / steps);
      std::printf("\n");
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "batchnav_chunk_times: %s\n", e.what());
    return 2;
  }
  return 0;
}
