// Checkpoints of a training run. DIR/checkpoint/ holds
//   state-<env steps>.safetensors  the agent (weights, optimiser moments, replay memory), the
//                                  env's state columns and the trainer's counters
//   config.yaml                    the run's resolved config
//   checkpoint.json                the manifest: format, version, both files' names and SHA-256,
//                                  preset, algorithm, env steps, updates
//
// Kill-safe at any moment: a file a manifest names is never written again. Each save writes the
// state under a name no file has yet (state-<env steps>-<k>.safetensors when a state of that
// step exists, as when a finished run is resumed), the config only when its text changed (then
// as config-<k>.yaml), then the manifest, each to a temporary file that is fsynced, renamed
// into place, and its directory fsynced; the files the old manifest named are removed only
// after the new manifest is on disk. A kill before the manifest's rename leaves the previous
// checkpoint whole; after it, the new one.
//
// Loading checks everything the run will use: the manifest's fields and checksums, file names
// (plain names in the folder), every tensor's shape and finiteness and every counter's range
// (learners/state_io.hpp), the counters against each other (env steps = steps x instances,
// the agent's rollouts), and the env state columns the simulator indexes with (stage,
// ended_stage, step_count, target_index, outcome flags) and its poses and observations.
#pragma once

#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "envs/env.hpp"
#include "learners/agent.hpp"
#include "learners/learner_settings.hpp"
#include "learners/safetensors.hpp"

namespace batchnav {

inline constexpr int kCheckpointVersion = 1;

// A loss (train.on_nonfinite=stop, the default) or a parameter to be saved became NaN or
// infinite: the run stops and its last checkpoint stays as it was.
struct NonFiniteError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// The trainer's counters, saved as metadata "trainer.<name>". elapsed_s and row_time are wall
// clock: a resumed run's differ from an uninterrupted one's (docs/RUNS.md).
struct TrainerCounters {
  int64_t env_steps = 0;  // env steps so far (all instances together)
  int64_t step = 0;       // batched steps so far: env_steps / n_envs
  int64_t episodes = 0;   // segments logged in episodes.csv
  int64_t rollouts = 0;   // the agent's completed rollouts (PPO), which key its env resets
  // The updates.csv row in progress, so that a resumed run writes the same rows: env steps at
  // the last row, segments and their outcomes since, update statistics summed since.
  int64_t steps_at_row = 0, row_episodes = 0, row_arrivals = 0, row_collisions = 0, acc_n = 0;
  double row_avg_sum = 0, acc_policy = 0, acc_value = 0, acc_entropy = 0, acc_noise = 0;
  double elapsed_s = 0, row_time = 0;  // wall clock, s: run time so far, at the last row

  // f(key, field) for every counter: the one list checkpoints save and load.
  template <class Self, class F>
  static void for_each(Self& k, F&& f) {
    f("trainer.env_steps", k.env_steps), f("trainer.step", k.step);
    f("trainer.episodes", k.episodes), f("trainer.rollouts", k.rollouts);
    f("trainer.steps_at_row", k.steps_at_row), f("trainer.row_episodes", k.row_episodes);
    f("trainer.row_arrivals", k.row_arrivals), f("trainer.row_collisions", k.row_collisions);
    f("trainer.acc_n", k.acc_n), f("trainer.row_avg_sum", k.row_avg_sum);
    f("trainer.acc_policy", k.acc_policy), f("trainer.acc_value", k.acc_value);
    f("trainer.acc_entropy", k.acc_entropy), f("trainer.acc_noise", k.acc_noise);
    f("trainer.elapsed_s", k.elapsed_s), f("trainer.row_time", k.row_time);
  }
};

// Everything of the trainer's own that a checkpoint holds.
struct TrainerState {
  TrainerCounters k;
  std::vector<float> segment_length, segment_return;  // per instance: the segment in progress
  // The policy selection's best so far (success rate, then mean steps), exact: a resumed run
  // compares the next results with the same doubles ("trainer.best_success", ".best_steps";
  // a checkpoint of an older build lacks them: best_known false, and the trainer reads them
  // back from selection.csv).
  double best_success = -1.0, best_steps = 0.0;
  bool best_known = false;
};

// The state file's content: the agent's tensors, the env's columns ("env_state.<column>", raw
// bytes packed 4 to a float), the trainer's counters and segments.
TensorFile checkpoint_state(const RunConfig& c, const Agent& agent, BatchEnv& env,
                            const TrainerState& t);
// The inverse, into an agent and env built from `c` (and t's vectors sized n_envs), with the
// checks above. Throws CheckpointError naming the file and the value.
void restore_checkpoint_state(const TensorFile& f, Agent& agent, BatchEnv& env, TrainerState& t);

// Writes a checkpoint into run_dir/checkpoint (the order and names above).
void write_checkpoint(const std::string& run_dir, const RunConfig& c, const TensorFile& state,
                      int64_t env_steps, int64_t updates);

bool has_checkpoint(const std::string& run_dir);  // run_dir/checkpoint/checkpoint.json exists

// A checkpoint's config and state file, verified (manifest, names, checksums, version), and
// the manifest's counters.
struct CheckpointFiles {
  RunConfig config;
  TensorFile state;
  int64_t env_steps = 0, updates = 0;  // as checkpoint.json says
};
CheckpointFiles read_checkpoint(const std::string& run_dir);
// Throws CheckpointError unless the manifest's counters are those of the state it names (the
// env steps and updates the state holds, once loaded).
void check_manifest_counters(const CheckpointFiles& cf, int64_t env_steps, int64_t updates);

// A checkpoint folder's config and agent (for eval).
struct LoadedCheckpoint {
  RunConfig config;
  std::unique_ptr<Agent> agent;
  int64_t env_steps = 0;
};
LoadedCheckpoint load_checkpoint(const std::string& run_dir);

}  // namespace batchnav
