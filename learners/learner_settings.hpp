// Learner and trainer settings: every number of PPO, DDPG and the training run is a config key
// (learner.*, ppo.*, ddpg.*, train.*, eval.*) in the same tree as the environment's keys, so a
// sweep can vary any of them. Training presets (spec section 5 and 9) are plain lists of
// key=value assignments applied after the world preset and before a YAML file and the command
// line, so `batchnav train --preset X --print-config` shows exactly what a preset sets.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "envs/settings.hpp"

namespace batchnav {

struct PpoSettings {
  std::string network = "residual";  // residual | mlp
  std::string hidden = "512";        // residual: block width; mlp: comma-separated widths
  std::string activation = "relu";   // mlp hidden activation: relu | leaky_relu | tanh
  int steps_per_env = 8000;          // rollout length T per instance; batch = T * run.n_envs
  int epochs = 50;
  int minibatches = 1;
  float lr_actor = 3e-4f, lr_critic = 3e-4f;
  float gamma = 0.99f;
  float lambda = 1.0f;  // 1: Monte-Carlo returns (the reference)
  float clip = 0.2f;
  float ent_coef = 0.0f;
  float vf_coef = 1.0f;
  float max_grad_norm = 0.0f;  // 0: off
  bool adv_norm = true;
  bool learned_std = false;         // false: the reference's fixed, decaying variance
  float var_init = 0.8f;            // fixed variance per action dimension (reference 0.8)
  float var_decay = 0.995f;         // multiplied at each segment end once past var_decay_after
  float var_min = 0.1f;             // decay only while var >= var_min (reference)
  int64_t var_decay_after = 50000;  // env steps
  int64_t var_decay_every = 0;      // 0: decay at each segment end; E: once every E env steps
  float log_std_init = -0.11f;      // learned std: initial log sigma (sqrt(0.8) -> -0.11)
  bool bootstrap = true;            // bootstrap timeouts and the rollout end from V
  bool reset_each_rollout = false;  // the reference resets the env at every rollout start
};

struct DdpgSettings {
  std::string actor_hidden = "400,300";
  std::string critic_hidden = "400,300";
  int critic_join = 0;        // 0: Q(concat(s, a)); 1: the action joins after layer 1 (seed 002)
  bool coupled_head = false;  // the reference actor's one-unit speed head (spec pitfall 6)
  float lr_actor = 1e-4f, lr_critic = 1e-3f;
  float gamma = 0.99f;
  float tau = 0.005f;
  int64_t buffer = 1000000;
  int batch = 100;
  std::string noise = "gaussian";  // gaussian | ou
  float noise_sigma = 0.1f;        // per action dimension, in policy units
  float noise_decay = 1.0f;        // sigma multiplied by this after each update round
  float noise_min = 0.0f;
  float ou_theta = 0.15f;
  int update_every = 0;  // env steps (all instances) between update rounds; 0: per episode
  int updates_per_round = 200;
  int64_t learning_starts = 0;  // transitions stored before the first update
  int64_t random_steps = 0;     // env steps with uniform random actions at the start
  float critic_weight_decay = 0.0f;
  float max_grad_norm = 0.0f;
};

// MDDPG (seed 000): `actors` actor networks act on disjoint groups of instances and share one
// critic; the rest (networks, rates, noise, schedule) is DdpgSettings. The replay memory is one
// ring per actor, or ("outcome") four per actor by the outcome of the step: arrival, exploration
// (no outcome or a timeout), collision, impassable zone; a minibatch draws each sample's buffer
// with the probabilities p_* (renormalised over the buffers that hold data).
struct MddpgSettings {
  int actors = 4;
  std::string replay = "outcome";  // single | outcome
  // Defaults: each rare outcome several times its share of the data (arrivals end about one
  // step in 150 on cleaning_park), exploration the bulk. docs/MDDPG.md has the pilot runs:
  // heavier shares for collisions and zones taught the policy to stand still.
  float p_arrival = 0.05f, p_exploration = 0.90f, p_collision = 0.03f, p_impassable = 0.02f;
  int eval_actor = -1;             // evaluation policy: -1 the best by recent return, else an index
  float return_smoothing = 0.01f;  // weight of each new segment return in the recent-return average
};

struct TrainSettings {
  std::string algo = "ppo";   // ppo | ddpg | mddpg
  int64_t steps = 200000;     // env steps (all instances together)
  float progress_s = 2.0f;    // seconds between progress lines
  int checkpoint_every = 0;   // updates between checkpoints (0: only at the end)
  float checkpoint_s = 300;   // also checkpoint when this many seconds have passed (0: never)
  int log_every = 1;          // updates per updates.csv row
  int eval_episodes = 200;    // evaluation after training (0: none)
  int64_t select_every = 0;   // env steps between selection evaluations (0: keep the last policy)
  int select_episodes = 100;  // episodes per selection evaluation
  std::string on_nonfinite = "stop";  // a NaN or infinite loss: stop | continue
  PpoSettings ppo;
  DdpgSettings ddpg;
  MddpgSettings mddpg;
};

// The whole tree of a training run.
struct RunConfig {
  Settings env;
  TrainSettings train;
  std::string preset;  // training preset name, if any
};

ConfigSchema bind_run_config(RunConfig& c);  // env keys + learner keys

struct TrainPreset {
  std::string name, world, description;
  std::vector<std::string> assignments;  // key=value, applied in order
};
const std::vector<TrainPreset>& train_presets();
const TrainPreset* find_train_preset(const std::string& name);

// defaults -> world preset -> training preset -> YAML file -> overrides (the world comes from
// world=, else the preset, else the file, else the default). Throws ConfigError.
RunConfig resolve_run_config(const std::string& preset, const std::string& yaml_path,
                             const std::vector<std::string>& overrides);

void validate_run_config(const RunConfig& c);

// "400,300" -> {400, 300}; throws ConfigError naming the key.
std::vector<int> parse_widths(const std::string& key, const std::string& text);

}  // namespace batchnav
