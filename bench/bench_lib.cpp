#include "bench/bench_lib.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <thread>
#if defined(__linux__)
#include <sched.h>
#endif

#include "core/box2d_bridge.hpp"
#include "core/kinematics.hpp"
#include "core/parallel.hpp"
#include "core/rng.hpp"
#include "envs/env.hpp"

namespace batchnav {

Settings bench_settings(const std::string& world, int n_rays, int n_envs,
                        const std::string& broadphase) {
  Settings s = resolve_settings(world, "", {"map.broadphase=" + broadphase});
  s.n_envs = n_envs;
  s.sensor.n_rays = n_rays;
  if (n_rays >= 360) s.sensor.fov_deg = 360.0f;
  return s;
}

ActionTape::ActionTape(int n_envs) : data(size_t(kBlocks) * n_envs * 2), n(n_envs) {
  CounterRng rng(stream_key(7, uint64_t(RngPurpose::kPolicy)));
  for (size_t k = 0; k < data.size(); k += 2) {
    data[k] = rng.uniform();
    data[k + 1] = rng.uniform(-1.0f, 1.0f);
  }
}

namespace {

// The env under a case (it sets the thread budget to the case's): each call runs 8 steps of
// pre-drawn actions and returns the robot steps done.
class EnvRun {
 public:
  explicit EnvRun(const BenchCase& c)
      : c_(c),
        env_((set_thread_budget(c.threads),
              bench_settings(c.world, c.n_rays, c.n_envs, c.broadphase))),
        tape_(c.n_envs) {
    for (int k = 0; k < 3; ++k) step_once(k);  // warm up
  }
  long operator()() {
    for (int k = 0; k < 8; ++k) step_once(int(steps_) + k);
    steps_ += 8;
    return 8L * c_.n_envs;
  }
  const BatchEnv& env() const { return env_; }
  // Before a window: this case's thread budget, and one step that is not counted (the first
  // step under a new budget can move the split columns; this one also warms the caches).
  void prepare() {
    set_thread_budget(c_.threads);
    step_once(int(steps_++));
  }

 private:
  void step_once(int k) { env_.step({tape_.block(k), size_t(c_.n_envs) * 2}); }
  BenchCase c_;
  BatchEnv env_;
  ActionTape tape_;
  long steps_ = 0;
};

// The naive baseline: 64 robots (or n_robots) in one b2World, on one thread.
class Box2DRun {
 public:
  Box2DRun(const std::string& world, int n_rays, int n_robots)
      : s_(bench_settings(world, n_rays, n_robots)),
        w_(build_world(s_)),
        scene_(w_.map),
        lidar_(s_.sensor),
        tape_(n_robots),
        pose_(size_t(n_robots), start()),
        steps_in_episode_(size_t(n_robots), 0),
        ranges_(size_t(n_rays)),
        n_(n_robots) {}
  ~Box2DRun() {
    if (checksum_ == -1.0) std::puts("");  // keeps the work observable
  }
  long operator()() {
    const Settings& s = s_;
    const float* a = tape_.block(int(steps_ / n_));
    for (int i = 0; i < n_; ++i) {
      PoseCS& p = pose_[size_t(i)];
      integrate_unicycle(p, std::clamp(a[2 * i], 0.0f, 1.0f) * s.v_max,
                         std::clamp(a[2 * i + 1], -1.0f, 1.0f) * s.w_max, s.dt);
      const float ox = p.x + s.sensor.offset_x * p.cos_yaw,
                  oy = p.y + s.sensor.offset_x * p.sin_yaw;
      float min_range = s.sensor.range_max;
      for (int k = 0; k < s.sensor.n_rays; ++k) {
        const float ang = p.yaw + lidar_.ray_angle(k);
        float d = scene_.ray_cast_world(ox, oy, std::cos(ang), std::sin(ang), s.sensor.range_max);
        d = std::isfinite(d) ? std::max(d, s.sensor.range_min) : s.sensor.no_return;
        ranges_[size_t(k)] = d;
        min_range = std::min(min_range, d);
      }
      checksum_ += ranges_[0];
      if (min_range < s.collision_range || ++steps_in_episode_[size_t(i)] >= s.max_steps) {
        p = start();
        steps_in_episode_[size_t(i)] = 0;
      }
    }
    steps_ += n_;
    return long(n_);
  }

 private:
  PoseCS start() const {
    return {s_.start_x, s_.start_y, s_.start_yaw, std::cos(s_.start_yaw), std::sin(s_.start_yaw)};
  }
  Settings s_;
  World w_;
  Box2DScene scene_;
  Lidar lidar_;
  ActionTape tape_;
  std::vector<PoseCS> pose_;
  std::vector<int> steps_in_episode_;
  std::vector<float> ranges_;
  int n_;
  long steps_ = 0;
  double checksum_ = 0.0;
};

void describe(const BatchEnv& env, int* colliders, bool* tree) {
  if (colliders) *colliders = env.world().map.n_colliders() + int(env.world().moving.size());
  if (tree) *tree = env.world().map.broadphase() != nullptr;
}

}  // namespace

double measure_env(const BenchCase& c, double min_seconds, int* colliders, bool* tree) {
  EnvRun run(c);
  describe(run.env(), colliders, tree);
  return best_rate(min_seconds, [&] { return run(); });
}

double measure_box2d_baseline(const std::string& world, int n_rays, int n_robots,
                              double min_seconds) {
  Box2DRun run(world, n_rays, n_robots);
  return best_rate(min_seconds, [&] { return run(); });
}

namespace {

#if defined(__linux__)
// Pins the calling thread to one CPU for its lifetime, then gives it back the CPUs it had.
class PinnedTo {
 public:
  explicit PinnedTo(int cpu) {
    if (sched_getaffinity(0, sizeof saved_, &saved_) != 0) return;
    cpu_set_t one;
    CPU_ZERO(&one);
    CPU_SET(cpu, &one);
    ok_ = sched_setaffinity(0, sizeof one, &one) == 0;
  }
  ~PinnedTo() {
    if (ok_) sched_setaffinity(0, sizeof saved_, &saved_);
  }
  PinnedTo(const PinnedTo&) = delete;
  PinnedTo& operator=(const PinnedTo&) = delete;
  bool ok() const { return ok_; }

 private:
  cpu_set_t saved_{};
  bool ok_ = false;
};

// Up to `most` of the CPUs this thread may run on, spread over them; empty if there are fewer
// than two or the thread cannot be pinned.
std::vector<int> cpus_to_pin(int most) {
  cpu_set_t set;
  CPU_ZERO(&set);
  if (sched_getaffinity(0, sizeof set, &set) != 0) return {};
  std::vector<int> all;
  for (int c = 0; c < CPU_SETSIZE; ++c)
    if (CPU_ISSET(c, &set)) all.push_back(c);
  if (all.size() < 2) return {};
  std::vector<int> out;
  const size_t n = std::min(all.size(), size_t(most));
  for (size_t i = 0; i < n; ++i) out.push_back(all[i * all.size() / n]);
  if (!PinnedTo(out[0]).ok()) return {};
  return out;
}
#else
struct PinnedTo {
  explicit PinnedTo(int) {}
  bool ok() const { return false; }
};
std::vector<int> cpus_to_pin(int) {
  return {};
}
#endif

}  // namespace

EnvRates measure_env_rates(const BenchCase& c, double min_seconds, bool box2d, bool one_thread,
                           int* colliders, bool* tree) {
  one_thread = one_thread && c.threads > 1;
  std::unique_ptr<EnvRun> single;
  if (one_thread) {
    BenchCase c1 = c;
    c1.threads = 1;
    single = std::make_unique<EnvRun>(c1);
  }
  EnvRun env(c);
  describe(env.env(), colliders, tree);
  std::unique_ptr<Box2DRun> base;
  if (box2d) base = std::make_unique<Box2DRun>(c.world, c.n_rays, 64);
  EnvRates out;
  // The 1-thread windows: one per core in turn, pinned (-1: unpinned, where it cannot be done).
  std::vector<int> cpus = one_thread ? cpus_to_pin(kMaxPinnedCpus) : std::vector<int>{};
  if (cpus.empty()) cpus = {-1};
  std::vector<double> best(cpus.size(), 0.0);
  bool pinned = true;
  auto env_work = [&] { return env(); };
  auto single_work = [&] { return (*single)(); };
  auto base_work = [&] { return (*base)(); };
  for (int k = 0; k < 3; ++k) {
    env.prepare();  // unpinned: the calling thread has all its CPUs back
    out.env = std::max(out.env, window_rate(min_seconds / 3.0, env_work));
    if (base) out.box2d = std::max(out.box2d, window_rate(min_seconds / 3.0, base_work));
    if (single)
      for (size_t i = 0; i < cpus.size(); ++i) {
        std::optional<PinnedTo> pin;
        if (cpus[i] >= 0) pinned = pin.emplace(cpus[i]).ok() && pinned;
        single->prepare();  // budget 1: the pool's workers have gone, none starts pinned
        best[i] = std::max(best[i], window_rate(min_seconds / 3.0, single_work));
      }
  }
  if (single) {
    double sum = 0.0;
    for (size_t i = 0; i < cpus.size(); ++i) {
      sum += best[i];
      // A pin that failed (a CPU gone offline in between): the windows ran unpinned, and no
      // figure is put down to a CPU.
      if (cpus[i] >= 0 && pinned) out.one_thread_per_cpu.push_back({cpus[i], best[i]});
    }
    out.one_thread = sum / double(cpus.size());
  }
  set_thread_budget(c.threads);
  return out;
}

std::vector<BenchCase> bench_grid(bool quick) {
  std::vector<BenchCase> out;
  const std::vector<std::string> worlds = {"tb3_8x8_complex", "robotis_stage4", "bench_dense64"};
  const std::vector<int> envs =
      quick ? std::vector<int>{64, 4096} : std::vector<int>{1, 64, 1024, 4096, 16384};
  for (const auto& w : worlds)
    for (int rays : {10, 30, 360})
      for (int n : envs)
        for (int t : {1, 2}) {
          if (n == 1 && t == 2) continue;  // one instance cannot be split across threads
          out.push_back({w, rays, n, t});
        }
  // Large sparse maps, with and without the broad-phase tree: the benchmark scene and seed
  // 000's park (88 colliders over 50 x 50 m, plus the impassable zones' own rays).
  for (const char* w : {"bench_sparse400", "cleaning_park"})
    for (int rays : {10, 360})
      for (const char* bp : {"auto", "off"}) out.push_back({w, rays, quick ? 1024 : 4096, 1, bp});
  return out;
}

std::string machine_description() {
  std::ifstream cpu("/proc/cpuinfo");
  std::string line, model = "unknown CPU";
  while (std::getline(cpu, line))
    if (line.rfind("model name", 0) == 0) {
      model = line.substr(line.find(':') + 2);
      break;
    }
  return model + ", " + std::to_string(std::thread::hardware_concurrency()) + " hardware threads";
}

std::string bench_table(const std::vector<BenchRow>& rows) {
  std::ostringstream os;
  char buf[256];
  std::snprintf(buf, sizeof buf, "%-16s %5s %7s %7s %13s %5s %5s %14s %14s %8s %11s  %s\n", "world",
                "rays", "n_envs", "threads", "mode", "coll", "tree", "steps/s", "box2d steps/s",
                "x box2d", "x 1 thread", "preset");
  os << buf;
  for (const auto& r : rows) {
    // Rows without a baseline (policy modes, --no-baseline) show "-" in its two columns.
    char b2d[32] = "-", ratio[32] = "-", scaling[32] = "-";
    if (r.box2d_steps_per_s > 0) {
      std::snprintf(b2d, sizeof b2d, "%.4g", r.box2d_steps_per_s);
      std::snprintf(ratio, sizeof ratio, "%.1f", r.steps_per_s / r.box2d_steps_per_s);
    }
    if (r.one_thread_steps_per_s > 0)
      std::snprintf(scaling, sizeof scaling, "%.2f", r.steps_per_s / r.one_thread_steps_per_s);
    std::string preset = r.preset;
    if (!r.windows.empty()) {  // median of the windows: their range, and the ratios' range
      const auto [lo, hi] = std::minmax_element(r.windows.begin(), r.windows.end());
      char w[160];
      std::snprintf(w, sizeof w, "  median of %zu [%.4g, %.4g]", r.windows.size(), *lo, *hi);
      preset += w;
      if (r.one_thread_windows.size() == r.windows.size()) {
        std::vector<double> x;
        for (size_t k = 0; k < r.windows.size(); ++k)
          x.push_back(r.windows[k] / r.one_thread_windows[k]);
        const auto [xl, xh] = std::minmax_element(x.begin(), x.end());
        std::snprintf(w, sizeof w, ", x 1 thread per round [%.2f, %.2f]", *xl, *xh);
        preset += w;
      }
    }
    std::snprintf(buf, sizeof buf, "%-16s %5d %7d %7d %13s %5d %5s %14.4g %14s %8s %11s  %s\n",
                  r.c.world.c_str(), r.c.n_rays, r.c.n_envs, r.c.threads, r.mode.c_str(),
                  r.colliders, r.tree ? "yes" : "no", r.steps_per_s, b2d, ratio, scaling,
                  preset.c_str());
    os << buf;
  }
  // How far apart the cores' 1-thread figures were, over the rows that measured them per core.
  double spread = 1.0;
  std::string cores;
  for (const auto& r : rows) {
    if (r.one_thread_per_cpu.size() < 2) continue;
    double lo = r.one_thread_per_cpu[0].second, hi = lo;
    for (const auto& [cpu, rate] : r.one_thread_per_cpu)
      lo = std::min(lo, rate), hi = std::max(hi, rate);
    if (lo > 0) spread = std::max(spread, hi / lo);
    if (cores.empty())
      for (const auto& [cpu, rate] : r.one_thread_per_cpu)
        cores += (cores.empty() ? "" : ", ") + std::to_string(cpu);
  }
  if (!cores.empty()) {
    std::snprintf(buf, sizeof buf, "%.0f", 100.0 * (spread - 1.0));
    os << "(x 1 thread: the row over the mean of its 1-thread windows, pinned to CPU " << cores
       << " in turn; in this run one CPU's figure was up to " << buf << " % above another's)\n";
  }
  return os.str();
}

nlohmann::ordered_json finite_or_null(double v) {
  return std::isfinite(v) ? nlohmann::ordered_json(v) : nlohmann::ordered_json(nullptr);
}

std::string bench_json(const std::vector<BenchRow>& rows, const std::string& machine,
                       const nlohmann::ordered_json& learner_rows) {
  using Json = nlohmann::ordered_json;
  Json out = {{"machine", machine}, {"rows", Json::array()}, {"learner_rows", learner_rows}};
  if (!out["learner_rows"].is_array()) out["learner_rows"] = Json::array();
  for (const BenchRow& r : rows) {
    Json per_cpu = Json::array();
    for (const auto& [cpu, rate] : r.one_thread_per_cpu)
      per_cpu.push_back({{"cpu", cpu}, {"steps_per_s", finite_or_null(rate)}});
    Json row = {
        {"world", r.c.world},
        {"n_rays", r.c.n_rays},
        {"n_envs", r.c.n_envs},
        {"threads", r.c.threads},
        {"mode", r.mode},
        {"colliders", r.colliders},
        {"broadphase", r.tree},
        {"steps_per_s", finite_or_null(r.steps_per_s)},
        {"box2d_steps_per_s", finite_or_null(r.box2d_steps_per_s)},
        // 0: no baseline (or no 1-thread figure) measured for this row.
        {"speedup_vs_box2d",
         finite_or_null(r.box2d_steps_per_s > 0 ? r.steps_per_s / r.box2d_steps_per_s : 0.0)},
        {"one_thread_steps_per_s", finite_or_null(r.one_thread_steps_per_s)},
        {"speedup_vs_1_thread",
         finite_or_null(r.one_thread_steps_per_s > 0 ? r.steps_per_s / r.one_thread_steps_per_s
                                                     : 0.0)},
        {"one_thread_per_cpu", per_cpu},
        {"seconds", finite_or_null(r.seconds)},
    };
    if (!r.windows.empty()) {
      row["figure"] = "median of the windows";
      row["windows"] = r.windows;
      if (!r.one_thread_windows.empty()) row["one_thread_windows"] = r.one_thread_windows;
    }
    if (!r.preset.empty()) row["preset"] = r.preset;
    out["rows"].push_back(std::move(row));
  }
  // Invalid UTF-8 (a CPU name read from /proc) is replaced rather than thrown on.
  return out.dump(2, ' ', false, Json::error_handler_t::replace) + "\n";
}

}  // namespace batchnav
