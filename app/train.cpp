// `batchnav train`: a training run from a preset, a config file and key=value overrides, or the
// continuation of one (--resume); --list and --print-config show the presets and the config.
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <memory>

#include "app/common.hpp"
#include "core/stop_signal.hpp"
#include "learners/trainer.hpp"

namespace batchnav {

namespace {

struct TrainArgs {
  std::string preset, config_file, out, resume;
  std::vector<std::string> overrides;
  int envs = -1, threads = -1;
  long long steps = -1, seed = -1;
  bool quiet = false, print_config = false, describe = false, list = false, force = false;
};

void add_train_options(CLI::App* cmd, TrainArgs& a) {
  cmd->add_option("--preset", a.preset, "training preset (--list shows them)");
  cmd->add_option("--config", a.config_file, "YAML config file")->check(CLI::ExistingFile);
  cmd->add_option("--envs", a.envs, "parallel instances (run.n_envs)")
      ->check(CLI::Range(1, 1 << 24));
  cmd->add_option("--threads", a.threads, "thread budget (0 = all hardware threads)")
      ->check(CLI::Range(0, 1024));
  cmd->add_option("--steps", a.steps, "env steps to train (train.steps)")
      ->check(CLI::Range(1LL, 1LL << 50));
  cmd->add_option("--seed", a.seed, "seed (run.seed)")->check(CLI::Range(0LL, 1LL << 62));
  cmd->add_option("--out", a.out, "run folder (default runs/<preset>-seed<S>)");
  cmd->add_option("--resume", a.resume, "continue the run in this folder from its checkpoint");
  cmd->add_flag("--force", a.force,
                "start in a non-empty --out folder that is not a run (its files may be replaced)");
  cmd->add_flag("--quiet", a.quiet, "no progress lines");
  cmd->add_flag("--print-config", a.print_config, "print the resolved config and exit");
  cmd->add_flag("--describe", a.describe,
                "with --print-config: add each key's help and allowed range");
  cmd->add_flag("--list", a.list, "list the training presets and exit");
  cmd->add_option("overrides", a.overrides, "config overrides, key=value");
}

// Ctrl-C or SIGTERM stops the run with a checkpoint; the exit status is then 128 + the
// signal's number, as a shell reports a process the signal ended.
int run_with_signals(const RunConfig& c, const TrainOptions& opts) {
  StopSignals signals;
  const TrainSummary s = train(c, opts);
  if (s.signal) return 128 + s.signal;
  if (const int late = StopSignals::received()) {  // during the final evaluation
    std::fprintf(stderr, "train: %s during the final evaluation (the run itself is complete)\n",
                 StopSignals::name(late));
    return 128 + late;
  }
  return 0;
}

int run_train(const TrainArgs& a) {
  if (a.list) {
    for (const auto& p : train_presets())
      std::printf("%-34s %-16s %s\n", p.name.c_str(), p.world.c_str(), p.description.c_str());
    return 0;
  }
  TrainOptions opts;
  opts.quiet = a.quiet;
  opts.stop_on_signals = true;
  if (!a.resume.empty()) {
    if (!a.preset.empty() || !a.config_file.empty() || !a.overrides.empty() || a.envs >= 0 ||
        a.steps >= 0 || a.seed >= 0 || a.force || !a.out.empty())
      throw std::runtime_error(
          "--resume continues a run with its own config in its own folder: drop --preset, "
          "--config, --envs, --steps, --seed, --out, --force and key=value overrides (--threads "
          "may change: the results do not depend on it)");
    opts.out_dir = a.resume;
    opts.resume = true;
    opts.threads = a.threads;
    return run_with_signals(RunConfig{}, opts);
  }
  std::vector<std::string> ov = a.overrides;
  if (a.envs >= 0) ov.push_back("run.n_envs=" + std::to_string(a.envs));
  if (a.threads >= 0) ov.push_back("run.threads=" + std::to_string(a.threads));
  if (a.steps >= 0) ov.push_back("train.steps=" + std::to_string(a.steps));
  if (a.seed >= 0) ov.push_back("run.seed=" + std::to_string(a.seed));
  RunConfig c = resolve_run_config(a.preset, a.config_file, ov);
  if (a.describe && !a.print_config)
    throw std::runtime_error("--describe goes with --print-config");
  if (a.print_config) {
    std::cout << bind_run_config(c).to_yaml(a.describe);
    return 0;
  }
  opts.out_dir = a.out;
  if (opts.out_dir.empty())
    opts.out_dir = "runs/" + (c.preset.empty() ? c.env.world + "_" + c.train.algo : c.preset) +
                   "-seed" + std::to_string(c.env.seed);
  opts.force = a.force;
  opts.config_file = a.config_file;
  return run_with_signals(c, opts);
}

}  // namespace

Command add_train(CLI::App& app) {
  auto a = std::make_shared<TrainArgs>();
  CLI::App* cmd = app.add_subcommand("train", "train a policy (batchnav train --list: presets)");
  add_train_options(cmd, *a);
  return {cmd, [a] { return run_train(*a); }};
}

}  // namespace batchnav
