// What the trainer's tests share (test_trainer, test_checkpoint, test_run_folder): small runs
// of PPO and DDPG that train in well under a second, quiet options, and whole-file reads and
// writes.
#pragma once

#include <cstdint>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "learners/trainer.hpp"

namespace tst {

inline batchnav::TrainOptions quiet_options(const std::string& dir, bool resume) {
  batchnav::TrainOptions o;
  o.out_dir = dir, o.resume = resume, o.quiet = true;
  return o;
}

inline batchnav::TrainSummary run(const batchnav::RunConfig& c, const std::string& dir,
                                  bool resume = false) {
  return batchnav::train(c, quiet_options(dir, resume));
}

// PPO with 16-wide networks on 8 instances, 128 env steps per update.
inline batchnav::RunConfig ppo_config(int64_t steps, std::vector<std::string> extra = {}) {
  std::vector<std::string> o = {"train.steps=" + std::to_string(steps),
                                "ppo.hidden=16,16",
                                "run.n_envs=8",
                                "ppo.steps_per_env=16",
                                "train.eval_episodes=0",
                                "train.progress_s=0"};
  o.insert(o.end(), extra.begin(), extra.end());
  return batchnav::resolve_run_config("tb3_4x4_simple_ppo_mlp_fast", "", o);
}

// DDPG with 16-wide networks on 8 instances, learning from env step 200.
inline batchnav::RunConfig ddpg_config(int64_t steps, std::vector<std::string> extra = {}) {
  std::vector<std::string> o = {"train.steps=" + std::to_string(steps),
                                "ddpg.actor_hidden=16",
                                "ddpg.critic_hidden=16,16",
                                "run.n_envs=8",
                                "ddpg.buffer=1500",
                                "ddpg.batch=32",
                                "ddpg.update_every=16",
                                "ddpg.updates_per_round=2",
                                "ddpg.learning_starts=200",
                                "ddpg.random_steps=200",
                                "train.log_every=1",
                                "train.eval_episodes=0",
                                "train.progress_s=0"};
  o.insert(o.end(), extra.begin(), extra.end());
  return batchnav::resolve_run_config("tb3_4x4_simple_ddpg_fast", "", o);
}

inline std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

inline void write_file(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), std::streamsize(bytes.size()));
}

inline bool contains(const std::string& s, const std::string& sub) {
  return s.find(sub) != std::string::npos;
}

}  // namespace tst
