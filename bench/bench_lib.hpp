// Throughput measurements shared by `batchnav bench` and the Google Benchmark binary.
//
// What is counted: robot steps, i.e. one instance advanced by one control period (actions
// clamped, kinematics, moving obstacles, contacts, a full LiDAR scan, reward, termination,
// observation, auto-reset). "env" mode feeds pre-drawn random actions, so no policy runs.
//
// The baseline is the naive implementation a newcomer would write with Box2D: one b2World with
// the map as static bodies, each robot's rays cast one by one with b2World::RayCast (closest-hit
// callback), on one thread, with the same kinematics, collision rule and resets.
#pragma once

#include <algorithm>
#include <chrono>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <utility>
#include <vector>

#include "envs/settings.hpp"

namespace batchnav {

// Units per second of work() calls (each returns the units it did) over at least `seconds`.
template <class Work>
double window_rate(double seconds, Work& work) {
  using Clock = std::chrono::steady_clock;
  double done = 0.0, elapsed = 0.0;
  const auto t0 = Clock::now();
  do {
    done += double(work());
    elapsed = std::chrono::duration<double>(Clock::now() - t0).count();
  } while (elapsed < seconds);
  return done / elapsed;
}

// The machine is shared: another tenant can steal the core for a while. Each figure is the best
// of three windows of min_seconds / 3, so a stall in one window does not set the number.
template <class Work>
double best_rate(double min_seconds, Work work) {
  double best = 0.0;
  for (int window = 0; window < 3; ++window)
    best = std::max(best, window_rate(min_seconds / 3.0, work));
  return best;
}

// A world preset's settings for a benchmark case: n_envs robots, n_rays rays (360 and more over
// the full circle), map.broadphase as given.
Settings bench_settings(const std::string& world, int n_rays, int n_envs,
                        const std::string& broadphase = "auto");

// K pre-drawn random action blocks, cycled: the policy costs nothing in "env" mode.
struct ActionTape {
  static constexpr int kBlocks = 8;
  std::vector<float> data;
  int n;
  explicit ActionTape(int n_envs);
  const float* block(int step) const { return data.data() + size_t(step % kBlocks) * n * 2; }
};

struct BenchCase {
  std::string world;
  int n_rays = 10;
  int n_envs = 4096;
  int threads = 1;
  std::string broadphase = "auto";  // map.broadphase
};

struct BenchRow {
  BenchCase c;
  std::string mode = "env";  // env | env+inference | env+training
  std::string preset;        // env+training: the training preset run
  int colliders = 0;
  bool tree = false;                    // the broad-phase tree was used
  double steps_per_s = 0.0;             // robot steps per second
  double box2d_steps_per_s = 0.0;       // the naive baseline, same scene, one thread
  double one_thread_steps_per_s = 0.0;  // threads > 1: the same case on 1 thread, side by side
                                        // (the mean over the CPUs of one_thread_per_cpu)
  std::vector<std::pair<int, double>> one_thread_per_cpu;  // (CPU, robot steps/s)
  double seconds = 0.0;                                    // time measured for steps_per_s
  // env+training: each window's figure (steps_per_s is their median), and for threads > 1 the
  // 1-thread windows taken in turn with them (one_thread_steps_per_s is their median).
  std::vector<double> windows, one_thread_windows;
};

// Robot steps per second of BatchEnv for a case, measured for at least min_seconds.
double measure_env(const BenchCase& c, double min_seconds, int* colliders = nullptr,
                   bool* tree = nullptr);

// Robot steps per second of the naive Box2D baseline (always one thread).
double measure_box2d_baseline(const std::string& world, int n_rays, int n_robots,
                              double min_seconds);

// A case's figures with their windows interleaved (env, Box2D, env on one thread; three
// times; each figure the best of its three windows, as best_rate), so that all of them see the
// same machine (on a shared host the two cores and the hours differ by up to 30 %, and a thread
// can be moved between cores between two measurements): the env on c.threads threads; the
// Box2D baseline beside it (box2d; 64 robots on the case's world and ray count); and, when
// c.threads > 1, a second env of the same case on one thread (one_thread), so that the gain from
// the threads is measured side by side as well, in the same phases of the machine. Each window
// starts after its thread budget is set and one untimed step. 0 for what was not measured.
//
// The 1-thread env gets one window per CPU the calling thread may run on (up to
// kMaxPinnedCpus of them, spread over the set) in each of the three rounds, each window as long
// as the row's, the thread pinned to that CPU; one_thread is the mean of the CPUs' figures (each
// the best of its three windows), with every CPU's figure in one_thread_per_cpu. On a host whose
// cores run at different speeds the figure of one unpinned thread depends on which core it
// happened to get; the mean is what one thread gets on these cores, on average. Where the
// thread cannot be pinned (one CPU, no permission, a pin that failed) the windows run unpinned
// and one_thread_per_cpu stays empty.
inline constexpr int kMaxPinnedCpus = 4;
struct EnvRates {
  double env = 0.0, box2d = 0.0, one_thread = 0.0;
  std::vector<std::pair<int, double>> one_thread_per_cpu;  // (CPU, robot steps/s)
};
EnvRates measure_env_rates(const BenchCase& c, double min_seconds, bool box2d, bool one_thread,
                           int* colliders = nullptr, bool* tree = nullptr);

// The benchmark grid; quick = the subset that finishes within a minute on 2 cores.
std::vector<BenchCase> bench_grid(bool quick);

std::string bench_table(const std::vector<BenchRow>& rows);

// The rows as the JSON of `batchnav bench --json` (tests/check_bench_json.py and
// scripts/bench_markdown.py read it): {"machine", "rows": [...], "learner_rows": learner_rows}
// (an array, bench_learners.hpp learner_json). A figure that is not finite is written as null:
// JSON has no NaN or infinity, and null reads as "no figure" rather than as a number.
std::string bench_json(const std::vector<BenchRow>& rows, const std::string& machine,
                       const nlohmann::ordered_json& learner_rows);
// v, or null where v is NaN or infinite.
nlohmann::ordered_json finite_or_null(double v);
std::string machine_description();

}  // namespace batchnav
