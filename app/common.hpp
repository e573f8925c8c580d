// What the commands of the batchnav program share: the Command record main.cpp dispatches on,
// the options every simulator command takes (--world, --config, --threads, key=value
// overrides), and the rollout loop of `rollout` and `render`.
#pragma once

#include <CLI/CLI.hpp>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "envs/env.hpp"

namespace batchnav {

// A command of the program: its CLI11 subcommand and what runs when it was the one given
// (after the command line has been parsed; it returns the exit status or throws).
struct Command {
  CLI::App* cli = nullptr;
  std::function<int()> run;
};

// One add_* per command (app/<command>.cpp), each adding its subcommand to `app`.
Command add_worlds(CLI::App& app);
Command add_config(CLI::App& app);
Command add_rollout(CLI::App& app);
Command add_render(CLI::App& app);
Command add_bench(CLI::App& app);
Command add_train(CLI::App& app);
Command add_eval(CLI::App& app);
Command add_sweep(CLI::App& app);
Command add_repro(CLI::App& app);
Command add_plan(CLI::App& app);

// Runs `python3 SCRIPT ARGS...` for a command's figures, SCRIPT being scripts/<name> of this
// source tree or the file in the environment variable `env_override`; returns 0, or 1 with a
// message prefixed by `who` when the script is missing or fails.
int run_figures_script(const std::string& who, const std::string& name, const char* env_override,
                       const std::vector<std::string>& args);

// A value that must not start with '-' (CLI11's Range needs a type; this works for any).
extern const CLI::Validator kNonNegative;

// --world, --config, --threads and the trailing key=value overrides.
struct CommonArgs {
  std::string world;
  std::string config_file;
  std::vector<std::string> overrides;
  int threads = -1;
};
void add_common(CLI::App* cmd, CommonArgs& c, bool with_world = true);
Settings settings_of(const CommonArgs& c);

// The options of `rollout` and `render`: how many steps and envs, the seed, where the actions
// come from and where the output goes.
struct RolloutArgs {
  std::string actions = "random", out;
  int steps = 100, envs = 4;
  int64_t seed = -1;
  CLI::Option* envs_option = nullptr;  // given on the command line or not
};
void add_rollout_options(CLI::App* cmd, RolloutArgs& r, int max_steps, int max_envs,
                         const std::string& out_help);
// --envs beats the config file only when given; otherwise run.n_envs from the file (or an
// override), else RolloutArgs::envs' default; --seed beats run.seed.
Settings rollout_settings(const CommonArgs& c, const RolloutArgs& r);

// Steps `env` `steps` times with the actions of `actions` (a CSV file, envs/actions_csv.hpp, or
// "random": a uniform random policy keyed by the env's seed, the env and the step), calling
// after_step(t) after step t.
void run_rollout(BatchEnv& env, const std::string& actions, int steps,
                 const std::function<void(int)>& after_step);

}  // namespace batchnav
