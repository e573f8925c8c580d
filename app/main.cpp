// The batchnav command-line program. Every command accepts config overrides as trailing
// key=value words (`batchnav config` lists the keys).
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>
#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <map>
#include <sstream>
#include <tuple>

#include "app/learn_commands.hpp"
#include "app/render.hpp"
#include "bench/bench_learners.hpp"
#include "bench/bench_lib.hpp"
#include "core/atomic_file.hpp"
#include "core/parallel.hpp"
#include "core/rng.hpp"
#include "envs/env.hpp"
#include "learners/learner_settings.hpp"

using namespace batchnav;

namespace {

const CLI::Validator kNonNegative(
    [](std::string& v) {
      return (!v.empty() && v[0] == '-') ? std::string("must be >= 0, got ") + v : std::string();
    },
    "NONNEGATIVE");

struct Common {
  std::string world;
  std::string config_file;
  std::vector<std::string> overrides;
  int threads = -1;
};

void add_common(CLI::App* cmd, Common& c, bool with_world = true) {
  if (with_world) cmd->add_option("--world", c.world, "world preset (see `batchnav worlds`)");
  cmd->add_option("--config", c.config_file, "YAML config file")->check(CLI::ExistingFile);
  cmd->add_option("--threads", c.threads, "thread budget (0 = all hardware threads)")
      ->check(CLI::Range(0, 1024));
  cmd->add_option("overrides", c.overrides, "config overrides, key=value");
}

Settings settings_of(const Common& c) {
  std::vector<std::string> ov = c.overrides;
  if (c.threads >= 0) ov.push_back("run.threads=" + std::to_string(c.threads));
  return resolve_settings(c.world, c.config_file, ov);
}

// Actions from a CSV file: rows "step,env,a0,a1" (a header line is allowed), one per step and
// env for every step of the rollout.
std::vector<float> read_actions(const std::string& path, int steps, int envs) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open the actions file");
  std::vector<float> a(size_t(steps) * envs * 2, 0.0f);
  std::vector<uint8_t> seen(size_t(steps) * envs, 0);
  std::string line;
  int lineno = 0;
  while (std::getline(in, line)) {
    ++lineno;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty() || line[0] == '#') continue;
    if (lineno == 1 && !(std::isdigit(uint8_t(line[0])) || line[0] == '-' || line[0] == '+'))
      continue;
    std::stringstream ss(line);
    std::string f[4], extra;
    for (auto& x : f)
      if (!std::getline(ss, x, ',')) x.clear();
    const std::string where = path + ":" + std::to_string(lineno) + ": ";
    if (std::getline(ss, extra, ',') || f[0].empty() || f[1].empty() || f[2].empty() ||
        f[3].empty())
      throw std::runtime_error(where + "expected 4 fields step,env,a0,a1, got '" + line + "'");
    char* end;
    const long step = std::strtol(f[0].c_str(), &end, 10);
    if (*end || f[0].empty())
      throw std::runtime_error(where + "step '" + f[0] + "' is not an integer");
    const long env = std::strtol(f[1].c_str(), &end, 10);
    if (*end || f[1].empty())
      throw std::runtime_error(where + "env '" + f[1] + "' is not an integer");
    float v[2];
    for (int k = 0; k < 2; ++k) {
      v[k] = std::strtof(f[2 + k].c_str(), &end);
      if (*end)
        throw std::runtime_error(where + "a" + std::to_string(k) + " '" + f[2 + k] +
                                 "' is not a number");
    }
    if (step < 0 || env < 0 || env >= envs)
      throw std::runtime_error(where + "env " + std::to_string(env) + " is outside [0, " +
                               std::to_string(envs - 1) + "] or step is negative");
    if (step >= steps) continue;  // beyond --steps: not used
    const size_t k = size_t(step) * envs + size_t(env);
    if (seen[k])
      throw std::runtime_error(where + "duplicate row for step " + f[0] + ", env " + f[1]);
    seen[k] = 1;
    a[2 * k] = v[0];
    a[2 * k + 1] = v[1];
  }
  for (size_t k = 0; k < seen.size(); ++k)
    if (!seen[k])
      throw std::runtime_error(path + ": no action for step " + std::to_string(k / envs) +
                               ", env " + std::to_string(k % envs) +
                               " (every step of --steps needs a row per env)");
  return a;
}

void random_actions(uint64_t seed, int step, int envs, float* out) {
  for (int i = 0; i < envs; ++i) {
    CounterRng rng(stream_key(seed, uint64_t(i), uint64_t(RngPurpose::kPolicy), uint64_t(step)));
    out[2 * i] = rng.uniform();
    out[2 * i + 1] = rng.uniform(-1.0f, 1.0f);
  }
}

// Runs `steps` steps with actions from a file or a random policy, calling row(step) after each.
template <class Row>
void run_rollout(BatchEnv& env, const std::string& actions, int steps, Row row) {
  const int n = env.n_envs();
  std::vector<float> file;
  if (actions != "random") file = read_actions(actions, steps, n);
  for (int t = 0; t < steps; ++t) {
    if (file.empty())
      random_actions(env.seed(), t, n, env.action_block());
    else
      std::copy_n(file.data() + size_t(t) * n * 2, size_t(n) * 2, env.action_block());
    env.step();
    row(t);
  }
}

int cmd_worlds() {
  for (const auto& p : world_presets())
    std::printf("%-18s %s\n", p.name.c_str(), p.description.c_str());
  return 0;
}

int cmd_config(const Common& c, bool help) {
  Settings s = settings_of(c);
  const int readings = s.sensor.n_rays / s.sensor.pool;
  std::cout << "# derived: " << readings << " LiDAR readings per instance, observation width "
            << (s.obs_layout == "ref16" ? readings + 6 : readings + 4) << " (" << s.obs_layout
            << "), 2 actions\n";
  std::cout << bind_settings(s).to_yaml(help);
  return 0;
}

struct RolloutArgs {
  std::string actions = "random", out;
  int steps = 100, envs = 4;
  int64_t seed = -1;
  bool envs_given = false;
};

bool has_key(const std::vector<std::string>& overrides, const std::string& key) {
  for (const auto& o : overrides)
    if (o.rfind(key + "=", 0) == 0) return true;
  return false;
}

Settings rollout_settings(const Common& c, const RolloutArgs& r) {
  std::vector<std::string> ov = c.overrides;
  // --envs overrides the config file only when given; otherwise run.n_envs from the file, or 4.
  if (r.envs_given || (c.config_file.empty() && !has_key(c.overrides, "run.n_envs")))
    ov.insert(ov.begin(), "run.n_envs=" + std::to_string(r.envs));
  if (r.seed >= 0) ov.insert(ov.begin(), "run.seed=" + std::to_string(r.seed));
  if (c.threads >= 0) ov.push_back("run.threads=" + std::to_string(c.threads));
  return resolve_settings(c.world, c.config_file, ov);
}

int cmd_rollout(const Common& c, const RolloutArgs& r) {
  const Settings s = rollout_settings(c, r);
  // One CSV row per env per step, ~100+ bytes each: refuse what no disk would hold.
  if (double(r.steps) * s.n_envs > 2e8)
    throw std::runtime_error(
        "--steps x run.n_envs = " + std::to_string(double(r.steps) * s.n_envs) +
        " rows is more than the 2e8 a rollout CSV may have");
  set_thread_budget(s.threads);
  BatchEnv env(s);
  const int envs = env.n_envs();
  AtomicFile f(r.out);
  auto& os = f.stream();
  os << "step,env,x,y,yaw";
  for (int k = 0; k < env.state().n_readings; ++k) os << ",r" << k;
  os << ",reward,terminated,truncated,target_x,target_y,outcome\n";
  os.precision(7);
  const BatchState& st = env.state();
  long arrivals = 0, collisions = 0, timeouts = 0;
  run_rollout(env, r.actions, r.steps, [&](int t) {
    for (int i = 0; i < st.n; ++i) {
      os << t << ',' << i << ',' << st.x[i] << ',' << st.y[i] << ',' << st.yaw[i];
      for (int k = 0; k < st.n_readings; ++k) os << ',' << st.ranges_of(i)[k];
      os << ',' << st.reward[i] << ',' << int(st.terminated[i]) << ',' << int(st.truncated[i])
         << ',' << st.target_x[i] << ',' << st.target_y[i] << ',' << int(st.outcome[i]) << '\n';
      arrivals += st.outcome[i] == kArrival;
      collisions += st.outcome[i] == kCollision;
      timeouts += st.outcome[i] == kTimeout;
    }
  });
  f.commit();
  std::fprintf(
      stderr,
      "rollout: %s, %d envs x %d steps -> %s (%ld arrivals, %ld collisions, %ld timeouts)\n",
      s.world.c_str(), envs, r.steps, r.out.c_str(), arrivals, collisions, timeouts);
  return 0;
}

int cmd_render(const Common& c, const RolloutArgs& r) {
  const auto ends_with = [&](const char* e) {
    const std::string x = e;
    return r.out.size() >= x.size() && r.out.compare(r.out.size() - x.size(), x.size(), x) == 0;
  };
  if (!ends_with(".svg") && !ends_with(".png"))
    throw std::runtime_error(r.out + ": unknown picture format (use .svg or .png)");
  const Settings s = rollout_settings(c, r);
  set_thread_budget(s.threads);
  BatchEnv env(s);
  const BatchState& st = env.state();
  Scene scene;
  scene.world = &env.world();
  scene.start = {s.start_x, s.start_y};
  scene.robot_radius = s.radius;
  std::vector<Path> open(st.n);
  for (int i = 0; i < st.n; ++i) {
    open[i].env = i;
    open[i].points.push_back({st.x[i], st.y[i]});
    scene.targets.push_back({st.target_x[i], st.target_y[i]});
  }
  run_rollout(env, r.actions, r.steps, [&](int) {
    for (int i = 0; i < st.n; ++i) {
      if (st.outcome[i] == kCollision || st.outcome[i] == kTimeout) {
        scene.paths.push_back(std::move(open[i]));
        open[i] = Path{{}, i};
      }
      open[i].points.push_back({st.x[i], st.y[i]});
      if (st.outcome[i] != kNoOutcome) scene.targets.push_back({st.target_x[i], st.target_y[i]});
    }
  });
  for (auto& p : open) scene.paths.push_back(std::move(p));
  for (int j = 0; j < st.n_moving; ++j) {
    scene.moving.push_back({st.moving_x[j], st.moving_y[j]});
    scene.moving_angle.push_back(st.moving_a[j]);
  }
  render_scene(scene, r.out);
  std::fprintf(stderr, "render: %s, %d envs x %d steps -> %s\n", s.world.c_str(), st.n, r.steps,
               r.out.c_str());
  return 0;
}

// PyTorch's figures for the same learner updates, measured now by bench/torch_learners.py
// (OPENBLAS_CORETYPE and OPENBLAS_L2_SIZE unset for that command: they halve OpenBLAS here).
std::vector<LearnerRow> run_torch(const std::string& script, int threads, double seconds) {
  if (script == "none") return {};
  std::ifstream probe(script);
  if (!probe) {
    std::fprintf(stderr,
                 "bench: pytorch comparison skipped: %s not found (run from the "
                 "repository root, or pass --torch-script)\n",
                 script.c_str());
    return {};
  }
  if (std::system("/usr/bin/python3 -c 'import torch' >/dev/null 2>&1") != 0) {
    std::fprintf(stderr,
                 "bench: pytorch comparison skipped: /usr/bin/python3 cannot import torch "
                 "(apt-get install python3-torch libopenblas0)\n");
    return {};
  }
  char tmpl[] = "/tmp/batchnav-torch-XXXXXX";
  const int fd = mkstemp(tmpl);
  if (fd < 0) return {};
  close(fd);
  char secs[32];
  std::snprintf(secs, sizeof secs, "%.3f", seconds);
  const std::string cmd = "env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE /usr/bin/python3 " +
                          script + " --threads " + std::to_string(threads) + " --seconds " + secs +
                          " --json " + tmpl + " >&2";
  std::fprintf(stderr, "bench: %s\n", cmd.c_str());
  std::vector<LearnerRow> rows;
  if (std::system(cmd.c_str()) == 0)
    rows = read_torch_rows(tmpl);
  else
    std::fprintf(stderr, "bench: the pytorch script failed; its rows are left out\n");
  std::remove(tmpl);
  return rows;
}

// The learner rows. A build that hands its products to OpenBLAS measures them as the PyTorch
// script is measured: in a child process with OPENBLAS_CORETYPE and OPENBLAS_L2_SIZE unset
// (OpenBLAS reads them when it loads, and this machine's values halve its speed).
std::vector<LearnerRow> measure_learners(bool quick, double seconds) {
#ifdef BATCHNAV_USE_OPENBLAS
  if (std::getenv("OPENBLAS_CORETYPE") || std::getenv("OPENBLAS_L2_SIZE")) {
    char self[4096];
    const ssize_t len = readlink("/proc/self/exe", self, sizeof self - 1);
    char tmpl[] = "/tmp/batchnav-learners-XXXXXX";
    const int fd = mkstemp(tmpl);
    if (len > 0 && fd >= 0) {
      close(fd);
      self[len] = '\0';
      const std::string cmd = std::string("env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE ") + self +
                              " bench --learners-only --torch-script none" +
                              (quick ? " --quick" : "") + " --json " + tmpl + " >/dev/null";
      std::fprintf(stderr, "bench: %s\n", cmd.c_str());
      std::vector<LearnerRow> rows;
      if (std::system(cmd.c_str()) == 0) rows = read_torch_rows(tmpl);
      std::remove(tmpl);
      if (!rows.empty()) return rows;
    }
    std::fprintf(stderr, "bench: measuring the learner rows in this process instead\n");
  }
#endif
  return learner_rows(quick, seconds);
}

// The cases named on the command line (--world, --rays, --envs, --threads): every combination of
// the given values, the others at the headline case's (tb3_8x8_complex, 10 rays, 4096 envs, 1
// thread). Empty when none is given.
struct CaseArgs {
  std::vector<std::string> worlds;
  std::vector<int> rays, envs, threads;
  bool any() const { return !worlds.empty() || !rays.empty() || !envs.empty() || !threads.empty(); }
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

int cmd_bench(bool quick, const std::string& json, double seconds, bool learners,
              const std::string& torch_script, bool only_learners, const CaseArgs& cases,
              bool baseline) {
  if (cases.any() && only_learners)
    throw std::invalid_argument(
        "bench: --learners-only measures no env cases; drop --world, "
        "--rays, --envs and --threads");
  if (cases.any()) learners = false;
  const auto grid = only_learners ? std::vector<BenchCase>{}
                    : cases.any() ? named_cases(cases)
                                  : bench_grid(quick);
  if (seconds <= 0) seconds = quick ? 0.25 : 0.5;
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
  std::vector<LearnerRow> lrows, trows;
  if (learners) {
    // The same world in the three modes: env only, env + inference, env + training.
    const double ls = quick ? 0.5 : 1.0;
    for (int threads : {1, 2}) {
      if (only_learners) break;
      BenchCase c{"tb3_8x8_simple", 10, 4096, threads};
      BenchRow r;
      r.c = c, r.seconds = ls;
      r.steps_per_s = measure_env(c, ls, &r.colliders, &r.tree);
      rows.push_back(r);
      r.mode = "env+inference";
      r.steps_per_s = measure_env_inference(4096, threads, ls);
      rows.push_back(r);
      for (const char* preset : {"tb3_8x8_simple_ppo_mlp_fast", "tb3_8x8_simple_ppo_res_fast",
                                 "tb3_8x8_simple_ddpg_fast"}) {
        r.mode = "env+training";
        r.c.n_envs = resolve_run_config(preset, "", {}).env.n_envs;
        r.preset = preset;
        r.steps_per_s = measure_env_training(preset, threads, quick ? 2.0 : 4.0);
        rows.push_back(r);
      }
      std::fprintf(stderr, "\r  end-to-end rows, %d thread(s) done", threads);
    }
    std::fprintf(stderr, "\n  learner updates...\n");
    lrows = measure_learners(quick, ls);
    trows = run_torch(torch_script, 1, ls);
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
              << "learner updates, one thread (ppo: seconds per full-batch epoch of 8000 samples, "
                 "lower is better; x pytorch > 1 means batchnav is faster)\n"
              << learner_table(lrows, trows);
  if (!json.empty()) {
    std::vector<LearnerRow> all = lrows;
    all.insert(all.end(), trows.begin(), trows.end());
    write_file_atomic(json, bench_json(rows, machine_description(), learner_json(all)));
    std::cout.flush();  // the table first, when both streams go to one file
    std::fprintf(stderr, "bench: wrote %s\n", json.c_str());
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"batchnav: batch LiDAR navigation simulator"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "batchnav 0.1.0");

  Common common;
  RolloutArgs ra;

  app.add_subcommand("worlds", "list the world presets");

  auto* config = app.add_subcommand("config", "print the resolved configuration as YAML");
  bool config_help = false;
  add_common(config, common);
  config->add_flag("--describe", config_help, "add each key's help and allowed range");

  auto* rollout =
      app.add_subcommand("rollout", "step a batch and write one CSV row per env per step");
  add_common(rollout, common);
  rollout->add_option("--seed", ra.seed, "seed (default: run.seed)")->check(kNonNegative);
  rollout->add_option("--actions", ra.actions, "CSV of step,env,a0,a1 rows, or 'random'");
  rollout->add_option("--steps", ra.steps, "steps")->check(CLI::Range(1, 100000000));
  auto* rollout_envs =
      rollout
          ->add_option("--envs", ra.envs, "instances (default: run.n_envs from --config, else 4)")
          ->check(CLI::Range(1, 1 << 24));
  rollout->add_option("--out", ra.out, "output CSV")->required();

  auto* render =
      app.add_subcommand("render", "draw the map, robot paths and targets (.svg or .png)");
  RolloutArgs rr;
  rr.steps = 200;
  add_common(render, common);
  render->add_option("--seed", rr.seed, "seed (default: run.seed)")->check(kNonNegative);
  render->add_option("--actions", rr.actions, "CSV of step,env,a0,a1 rows, or 'random'");
  render->add_option("--steps", rr.steps, "steps")->check(CLI::Range(1, 100000));
  auto* render_envs =
      render->add_option("--envs", rr.envs, "instances (default: run.n_envs from --config, else 4)")
          ->check(CLI::Range(1, 4096));
  render->add_option("--out", rr.out, "output picture (.svg or .png)")->required();

  auto* bench =
      app.add_subcommand("bench", "measure robot steps/s against the naive Box2D baseline");
  bool quick = false;
  std::string json;
  double seconds = 0.0;
  bench->add_flag("--quick", quick, "a subset that finishes within a minute");
  bench->add_option("--json", json, "also write the rows as JSON");
  bench->add_option("--seconds", seconds, "measuring time per case (default 0.5, quick 0.25)");
  bool no_learners = false, only_learners = false;
  bench->add_flag("--learners-only", only_learners, "only the learner-update rows (and PyTorch's)");
  std::string torch_script = "bench/torch_learners.py";
  bench->add_flag("--no-learners", no_learners,
                  "skip the env+inference, env+training and learner-update rows");
  bench->add_option("--torch-script", torch_script,
                    "the PyTorch comparison script ('none' to skip)");
  CaseArgs cases;
  bool no_baseline = false;
  bench->add_flag("--no-baseline", no_baseline,
                  "skip the Box2D baseline (its columns read - ; 0 in the JSON): only our steps/s");
  bench->add_option("--world", cases.worlds,
                    "measure only these worlds (with --rays, --envs, --threads: every "
                    "combination; the others default to tb3_8x8_complex, 10, 4096, 1; no "
                    "learner rows)");
  bench->add_option("--rays", cases.rays, "ray counts of the named cases")
      ->check(CLI::Range(1, kMaxRays));
  bench->add_option("--envs", cases.envs, "n_envs of the named cases")
      ->check(CLI::Range(1, 1 << 24));
  bench->add_option("--threads", cases.threads, "thread counts of the named cases")
      ->check(CLI::Range(1, 1024));

  auto* train = app.add_subcommand("train", "train a policy (batchnav train --list: presets)");
  TrainArgs ta;
  add_train_options(train, ta);
  auto* eval = app.add_subcommand("eval", "evaluate a trained policy deterministically");
  EvalArgs ea;
  add_eval_options(eval, ea);

  CLI11_PARSE(app, argc, argv);
  ra.envs_given = rollout_envs->count() > 0;
  rr.envs_given = render_envs->count() > 0;
  try {
    if (app.got_subcommand("worlds")) return cmd_worlds();
    if (app.got_subcommand("config")) return cmd_config(common, config_help);
    if (app.got_subcommand("rollout")) return cmd_rollout(common, ra);
    if (app.got_subcommand("render")) return cmd_render(common, rr);
    if (app.got_subcommand("bench"))
      return cmd_bench(quick, json, seconds, !no_learners || only_learners, torch_script,
                       only_learners, cases, !no_baseline);
    if (app.got_subcommand("train")) return cmd_train(ta);
    if (app.got_subcommand("eval")) return cmd_eval(ea);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "batchnav: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
