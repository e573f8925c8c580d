// `batchnav bench`: robot steps per second against the naive Box2D baseline (bench/bench_lib.hpp),
// the rows with a policy in the loop, and the learner updates (bench/bench_learners.hpp), as a
// table and optionally as JSON. PyTorch's figures for the same updates come from a file
// (--torch-json) that scripts/bench_learners has bench/torch_learners.py write just before.
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "app/common.hpp"
#include "bench/bench_learners.hpp"
#include "bench/bench_lib.hpp"
#include "bench/time_to_target.hpp"
#include "core/atomic_file.hpp"
#include "core/lidar.hpp"
#include "core/parallel.hpp"
#include "learners/learner_settings.hpp"

namespace batchnav {

namespace {

// The cases named on the command line (--world, --rays, --envs, --threads): every combination of
// the given values, the others at the headline case's (tb3_8x8_complex, 10 rays, 4096 envs, 1
// thread). Empty when none is given.
struct CaseArgs {
  std::vector<std::string> worlds;
  std::vector<int> rays, envs, threads;
  bool any() const { return !worlds.empty() || !rays.empty() || !envs.empty() || !threads.empty(); }
};

struct BenchArgs {
  bool quick = false, no_learners = false, only_learners = false, no_baseline = false;
  bool time_to_target = false;
  int seeds = 3;
  double target = 0.9;
  std::vector<std::string> presets;
  std::string json, torch_json;
  double seconds = 0.0;
  CaseArgs cases;
};

// The values in their first order, each once (--envs 64 64 is one case).
template <class T>
std::vector<T> once_each(std::vector<T> v, T fallback) {
  if (v.empty()) return {fallback};
  std::vector<T> out;
  for (const T& x : v)
    if (std::find(out.begin(), out.end(), x) == out.end()) out.push_back(x);
  return out;
}

std::vector<BenchCase> named_cases(const CaseArgs& a) {
  const BenchCase headline{"tb3_8x8_complex"};  // BenchCase's defaults for the rest
  const auto worlds = once_each(a.worlds, headline.world);
  for (const auto& w : worlds) (void)resolve_settings(w, "", {});  // an unknown world says so
  std::vector<BenchCase> out;
  for (const auto& w : worlds)
    for (int rays : once_each(a.rays, headline.n_rays))
      for (int n : once_each(a.envs, headline.n_envs))
        for (int t : once_each(a.threads, headline.threads)) out.push_back({w, rays, n, t});
  return out;
}

// OpenBLAS reads OPENBLAS_CORETYPE and OPENBLAS_L2_SIZE when it loads; this machine's values make
// it pick a kernel of half the speed. The learner rows are measured in this process as it is,
// so say so where they are set.
void hint_openblas_variables() {
#ifdef BATCHNAV_USE_OPENBLAS
  std::string set;
  for (const char* name : {"OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE"})
    if (const char* v = std::getenv(name))
      set += std::string(set.empty() ? "" : " ") + name + "=" + v;
  if (!set.empty())
    std::fprintf(stderr,
                 "bench: note: %s set: OpenBLAS picks its kernel by them, which can slow the "
                 "learner rows; scripts/bench_learners measures them with these unset, beside "
                 "PyTorch's\n",
                 set.c_str());
#endif
}

// The env rows (the grid, or the named cases).
std::vector<BenchRow> env_rows(const std::vector<BenchCase>& grid, double seconds, bool baseline) {
  std::vector<BenchRow> rows;
  std::fprintf(stderr, "bench: %zu cases, %.2f s each%s\n", grid.size(), seconds,
               baseline ? " plus as long for the Box2D baseline beside it" : "");
  for (size_t k = 0; k < grid.size(); ++k) {
    const BenchCase& c = grid[k];
    BenchRow row;
    row.c = c;
    row.seconds = seconds;
    const EnvRates r = measure_env_rates(c, seconds, baseline, true, &row.colliders, &row.tree);
    row.steps_per_s = r.env;
    row.box2d_steps_per_s = r.box2d;
    row.one_thread_steps_per_s = r.one_thread;
    row.one_thread_per_cpu = r.one_thread_per_cpu;
    rows.push_back(row);
    std::fprintf(stderr, "\r  %zu/%zu", k + 1, grid.size());
  }
  std::fprintf(stderr, "\n");
  return rows;
}

// The same world in the three modes: env only, env + inference, env + training. The training
// rows alternate 1- and 2-thread windows of one warmed-up loop each, 3 rounds, and report the
// medians with their ranges; the full run adds the reference (one-instance) PPO presets. (Not
// the reference DDPG: its update rounds come at episode ends, so its rate depends on how well the
// policy drives: a policy that keeps arriving ends no episode and updates nothing.)
void policy_rows(double seconds, bool quick, std::vector<BenchRow>& rows) {
  std::vector<BenchRow> training[2];
  std::vector<std::string> presets = {"tb3_8x8_simple_ppo_mlp_fast", "tb3_8x8_simple_ppo_res_fast",
                                      "tb3_8x8_simple_ddpg_fast"};
  if (!quick) presets.insert(presets.end(), {"tb3_8x8_simple_ppo_res", "tb3_8x8_simple_ppo_mlp"});
  for (const std::string& preset : presets) {
    TrainingLoop one(preset, 1), two(preset, 2);
    const double w = quick ? 0.6 : 3.0;
    const Interleaved m =
        measure_interleaved({[&] { return one.window(w); }, [&] { return two.window(w); }}, 3);
    for (int t = 0; t < 2; ++t) {
      BenchRow r;
      r.c = BenchCase{"tb3_8x8_simple", 10, resolve_run_config(preset, "", {}).env.n_envs, t + 1};
      r.mode = "env+training";
      r.preset = preset;
      r.seconds = 3 * w;
      r.windows = m.windows[size_t(t)];
      r.steps_per_s = median_of(r.windows);
      if (t == 1) {
        r.one_thread_windows = m.windows[0];
        r.one_thread_steps_per_s = median_of(r.one_thread_windows);
      }
      training[t].push_back(r);
    }
    std::fprintf(stderr, "\r  env+training: %s done            ", preset.c_str());
  }
  for (int threads : {1, 2}) {
    BenchCase c{"tb3_8x8_simple", 10, 4096, threads};
    BenchRow r;
    r.c = c, r.seconds = seconds;
    r.steps_per_s = measure_env(c, seconds, &r.colliders, &r.tree);
    rows.push_back(r);
    r.mode = "env+inference";
    r.steps_per_s = measure_env_inference(4096, threads, seconds);
    rows.push_back(r);
    for (BenchRow t : training[threads - 1]) {
      t.colliders = r.colliders, t.tree = r.tree;  // the same world
      rows.push_back(t);
    }
    std::fprintf(stderr, "\r  end-to-end rows, %d thread(s) done", threads);
  }
}

// The time-to-target rows alone: each preset x seed on 1 and 2 threads in turn.
int run_time_to_target(const BenchArgs& a) {
  std::vector<std::string> presets = a.presets;
  if (presets.empty())
    for (const char* w : {"tb3_4x4_simple", "tb3_8x8_simple"})
      for (const char* l : {"ppo_mlp_fast", "ppo_res_fast", "ddpg_fast"})
        presets.push_back(std::string(w) + "_" + l);
  for (const auto& p : presets) (void)resolve_run_config(p, "", {});  // an unknown preset says so
  if (!a.json.empty()) check_writable(a.json);
  std::vector<uint64_t> seeds;
  for (int s = 1; s <= a.seeds; ++s) seeds.push_back(uint64_t(s));
  TimeToTargetOptions o;
  o.target = a.target;
  std::fprintf(stderr,
               "bench: time to target (%.0f %% success): %zu presets x %d seeds x 1 and 2 "
               "threads\n",
               100.0 * o.target, presets.size(), a.seeds);
  const auto rows = time_to_target_rows(presets, seeds, {1, 2}, o, [](const std::string& line) {
    std::fprintf(stderr, "  %s\n", line.c_str());
  });
  std::cout << "machine: " << machine_description() << "\n" << time_to_target_table(rows, o);
  if (!a.json.empty()) {
    nlohmann::ordered_json j;
    j["machine"] = machine_description();
    j["time_to_target"] = time_to_target_json(rows, o);
    write_file_atomic(a.json, j.dump(2) + "\n");
    std::cout.flush();
    std::fprintf(stderr, "bench: wrote %s\n", a.json.c_str());
  }
  return 0;
}

int run_bench(BenchArgs a) {
  if (a.time_to_target) {
    if (a.quick || a.only_learners || a.no_learners || a.cases.any() || !a.torch_json.empty())
      throw std::invalid_argument(
          "bench: --time-to-target runs only the time-to-target rows; drop --quick, "
          "--learners-only, --no-learners, --torch-json and the named cases");
    return run_time_to_target(a);
  }
  if (!a.presets.empty() || a.seeds != 3 || a.target != 0.9)
    throw std::invalid_argument("bench: --preset, --seeds and --target belong to --time-to-target");
  const bool learners = (!a.no_learners || a.only_learners) && !a.cases.any();
  if (a.cases.any() && a.only_learners)
    throw std::invalid_argument(
        "bench: --learners-only measures no env cases; drop --world, "
        "--rays, --envs and --threads");
  if (!a.torch_json.empty() && !learners)
    throw std::invalid_argument(
        "bench: --torch-json compares the learner rows, which --no-learners or named cases "
        "leave out");
  // Read and check first: a bad file or an output that cannot be written is an error before
  // minutes of measuring.
  if (!a.json.empty()) check_writable(a.json);
  const std::vector<LearnerRow> trows =
      a.torch_json.empty() ? std::vector<LearnerRow>{} : read_torch_rows(a.torch_json);
  const auto grid = a.only_learners ? std::vector<BenchCase>{}
                    : a.cases.any() ? named_cases(a.cases)
                                    : bench_grid(a.quick);
  if (a.seconds <= 0) a.seconds = a.quick ? 0.25 : 0.5;
  std::vector<BenchRow> rows = env_rows(grid, a.seconds, !a.no_baseline);
  std::vector<LearnerRow> lrows;
  if (learners) {
    const double ls = a.quick ? 0.5 : 1.0;
    if (!a.only_learners) policy_rows(ls, a.quick, rows);
    std::fprintf(stderr, "\n  learner updates...\n");
    hint_openblas_variables();
    lrows = learner_rows(a.quick, ls);
  }
  set_thread_budget(1);
  std::cout << "machine: " << machine_description() << "\n"
            << bench_table(rows)
            << "(robot steps per second of wall time; on a shared machine a busy neighbour can cut "
               "a row several-fold: rerun, and compare rows within one run)\n";
  if (learners)
    std::cout << "(env+inference: the residual actor's mean action for every instance each "
                 "step; env+training: the named preset's whole loop of act, step, observe and "
                 "update, with its n_envs)\n\n"
              << "learner updates (ppo: seconds per full-batch epoch of 8000 samples, lower is "
                 "better; x pytorch > 1 means batchnav is faster; ddpg and ppo rows: 1 and 2 "
                 "threads in turn, the median of 3 windows each)\n"
              << learner_table(lrows, trows);
  if (!a.json.empty()) {
    std::vector<LearnerRow> all = lrows;
    all.insert(all.end(), trows.begin(), trows.end());
    write_file_atomic(a.json, bench_json(rows, machine_description(), learner_json(all)));
    std::cout.flush();  // the table first, when both streams go to one file
    std::fprintf(stderr, "bench: wrote %s\n", a.json.c_str());
  }
  return 0;
}

}  // namespace

Command add_bench(CLI::App& app) {
  auto a = std::make_shared<BenchArgs>();
  CLI::App* cmd =
      app.add_subcommand("bench", "measure robot steps/s against the naive Box2D baseline");
  cmd->add_flag("--quick", a->quick, "a subset that finishes within a minute");
  cmd->add_option("--json", a->json, "also write the rows as JSON");
  cmd->add_option("--seconds", a->seconds, "measuring time per case (default 0.5, quick 0.25)");
  cmd->add_flag("--learners-only", a->only_learners, "only the learner-update rows");
  cmd->add_flag("--no-learners", a->no_learners,
                "skip the env+inference, env+training and learner-update rows");
  cmd->add_option("--torch-json", a->torch_json,
                  "PyTorch's figures for the learner rows (bench/torch_learners.py --json; "
                  "scripts/bench_learners runs both)");
  cmd->add_flag("--time-to-target", a->time_to_target,
                "only the time-to-target rows: env steps and wall time until the deterministic "
                "policy reaches 90 % success, 1 and 2 threads (minutes)");
  cmd->add_option("--preset", a->presets,
                  "with --time-to-target: these training presets (default: the ppo_mlp, ppo_res "
                  "and ddpg fast presets of tb3_4x4_simple and tb3_8x8_simple)");
  cmd->add_option("--seeds", a->seeds, "with --time-to-target: seeds 1..N per preset (default 3)")
      ->check(CLI::Range(1, 100));
  cmd->add_option("--target", a->target,
                  "with --time-to-target: the deterministic success rate to reach (default 0.9)")
      ->check(CLI::Range(0.0, 1.0));
  cmd->add_flag("--no-baseline", a->no_baseline,
                "skip the Box2D baseline (its columns read - ; 0 in the JSON): only our steps/s");
  cmd->add_option("--world", a->cases.worlds,
                  "measure only these worlds (with --rays, --envs, --threads: every "
                  "combination; the others default to tb3_8x8_complex, 10, 4096, 1; no "
                  "learner rows)");
  cmd->add_option("--rays", a->cases.rays, "ray counts of the named cases")
      ->check(CLI::Range(1, kMaxRays));
  cmd->add_option("--envs", a->cases.envs, "n_envs of the named cases")
      ->check(CLI::Range(1, 1 << 24));
  cmd->add_option("--threads", a->cases.threads, "thread counts of the named cases")
      ->check(CLI::Range(1, 1024));
  return {cmd, [a] { return run_bench(*a); }};
}

}  // namespace batchnav
