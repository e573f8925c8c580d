// `batchnav train` and `batchnav eval`.
#pragma once

#include <CLI/CLI.hpp>
#include <string>
#include <vector>

namespace batchnav {

struct TrainArgs {
  std::string preset, config_file, out, resume;
  std::vector<std::string> overrides;
  int envs = -1, threads = -1;
  long long steps = -1, seed = -1;
  bool quiet = false, print_config = false, describe = false, list = false;
};

struct EvalArgs {
  std::string checkpoint, world, json, render;
  std::vector<std::string> overrides;
  int episodes = 200, threads = -1;
  long long seed = 12345;
};

void add_train_options(CLI::App* cmd, TrainArgs& a);
void add_eval_options(CLI::App* cmd, EvalArgs& a);
int cmd_train(const TrainArgs& a);
int cmd_eval(const EvalArgs& a);

}  // namespace batchnav
