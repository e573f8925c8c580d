// The in-process trainer: one BatchEnv, one Agent, and the loop between them. Each batched step
// the agent writes the actions of every instance into the env's action block, the env steps,
// and the agent reads reward / terminated / truncated / final_obs in place; updates run when
// the agent says they are due. Nothing is copied between the simulator and the learner except
// into the learner's own buffers.
//
// A run folder holds: config.yaml (the resolved config), episodes.csv (one row per segment),
// updates.csv (one row per `train.log_every` updates), checkpoint/ (checkpoint.json naming the
// current state-*.safetensors with its SHA-256, and config.yaml), and eval.json after the
// final evaluation. Logs and checkpoints are rewritten atomically, so a run killed at any point
// can be resumed from its last checkpoint (`--resume DIR`): the logs are cut back to it and the
// run goes on exactly as an uninterrupted one would.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/geometry.hpp"
#include "envs/env.hpp"
#include "learners/agent.hpp"
#include "learners/learner_settings.hpp"

namespace batchnav {

std::unique_ptr<Agent> make_agent(const RunConfig& c, int obs_dim);

struct EvalResult {
  int episodes = 0, arrivals = 0, collisions = 0, timeouts = 0, impassables = 0;
  int targets_per_episode = 1;        // target.count of a multi-stage world, else 1
  double mean_targets_collected = 0;  // targets reached per episode
  double impassable_rate = 0;
  double success_rate = 0, collision_rate = 0, timeout_rate = 0;
  double mean_path_length_m = 0;  // successful episodes: distance driven to the target
  double mean_steps = 0;          // successful episodes: steps to the target
  double mean_time_to_target_s = 0;
  double mean_steps_all = 0;  // every episode
  double wall_s = 0;
  double arrival_radius_m = 0;  // env.test_arrival_radius when set, else env.arrival_radius
};

// Runs `episodes` evaluation episodes of the deterministic policy, one per instance, all in
// parallel: each starts at the start pose with a fresh target and ends at its first arrival,
// collision, timeout or impassable zone. In a multi-stage world (target.count = K) an episode
// is the whole tour: it succeeds when all K targets are reached, and the path length and
// steps are the tour's. `paths` / `targets`, if given, receive each episode's trajectory.
EvalResult evaluate(Agent& agent, Settings env_settings, int episodes, uint64_t seed,
                    std::vector<std::vector<Vec2>>* paths = nullptr,
                    std::vector<Vec2>* targets = nullptr);
std::string eval_json(const EvalResult& r, const std::string& world, const std::string& source);

struct TrainOptions {
  std::string out_dir;
  bool resume = false;  // continue the run in out_dir from its checkpoint
  bool quiet = false;   // no progress lines
};

struct TrainSummary {
  int64_t env_steps = 0, episodes = 0, updates = 0;
  double wall_s = 0, env_steps_per_s = 0;
  EvalResult eval;
  bool evaluated = false;
};

// Trains per `config` into opts.out_dir (created if needed). With opts.resume the config is
// read from out_dir/config.yaml and `config` is ignored. Throws ConfigError / CheckpointError /
// std::runtime_error with a message naming the file and the problem.
TrainSummary train(const RunConfig& config, const TrainOptions& opts);

// A checkpoint folder's config and agent (for eval). Verifies version and checksum.
struct LoadedCheckpoint {
  RunConfig config;
  std::unique_ptr<Agent> agent;
  int64_t env_steps = 0;
};
LoadedCheckpoint load_checkpoint(const std::string& dir);

}  // namespace batchnav
