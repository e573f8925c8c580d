// BatchEnv: n instances of one world stepped together, with the exported blocks learners read
// in place (BatchState::obs, reward, terminated, truncated, final_obs) and the action block they
// write (BatchState::action, n x 2). It holds the const StepModel (envs/model.hpp) and the
// BatchState, and runs the stages of envs/pipeline.hpp over chunks of robots on the process's
// thread budget.
//
// Auto-reset semantics (as the reference PPO code; docs/ENVS.md has the full table):
//  - arrival (d_t <= env.arrival_radius): terminated = 1, outcome = 1. The robot keeps its pose,
//    a new target is drawn, the step counter restarts. The segment ends here: no bootstrap.
//  - collision: terminated = 1, outcome = 2; the robot goes back to the start pose.
//  - env.max_steps steps in the segment: truncated = 1, outcome = 3; back to the start pose.
//  - entering an impassable zone: terminated = 1, outcome = 4; back to the start pose.
// Multi-stage episodes (target.count = K > 0): an episode draws K targets; an arrival makes the
// next one current (the robot goes on from the point of arrival) and the last arrival ends the
// episode (start pose, K new targets). st.episode_end marks the steps where an episode ended,
// st.ended_stage the index of the target whose segment ended.
// In each case final_obs holds the observation of the step's end state (the old target, the
// pose before any reset) and obs holds the first observation of what follows.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "core/batch_state.hpp"
#include "envs/model.hpp"
#include "envs/settings.hpp"

namespace batchnav {

class BatchEnv {
 public:
  static constexpr int kMaxStages = batchnav::kMaxStages;  // target.count
  static constexpr int kActDim = BatchState::kActDim;
  static constexpr int kChunk = batchnav::kChunk;  // robots per chunk of the step, at most

  explicit BatchEnv(const Settings& s);  // throws ConfigError / std::invalid_argument

  // Puts every instance at the start pose with a fresh target. Seeds every random stream.
  void reset(uint64_t seed);
  void reset() { reset(uint64_t(settings_.seed)); }

  // Copies n_envs x 2 actions into the action block, then steps. Throws std::invalid_argument
  // on a wrong count, or on a NaN / infinite action when env.nonfinite_action = error (the state
  // is then left as it was). The copy is part of the parallel step: each thread copies the
  // actions of the robots it steps, so the block stays in that thread's cache; the check runs
  // inside the parallel step too, on the first thread to start and before any robot moves (in
  // the first step after a new thread budget, on the calling thread before the state's split
  // columns move to the new thread shares).
  // `actions` may be action_block() itself, but no other memory the env writes (obs, rewards,
  // the view blocks, ...).
  void step(std::span<const float> actions);
  // Steps with the actions already written into action_block().
  void step();
  // Threads a step runs on: the thread budget, fewer for a batch too small to give each a few
  // microseconds of work.
  int threads_for_step() const;

  int n_envs() const { return state_.n; }
  int obs_dim() const { return state_.obs_dim; }
  float* action_block() { return state_.action.data(); }
  const BatchState& state() const { return state_; }
  const StepModel& model() const { return model_; }
  const World& world() const { return model_.world; }
  const Lidar& lidar() const { return model_.lidar; }
  const Settings& settings() const { return settings_; }
  uint64_t seed() const { return state_.seed; }

  // Per-instance reward weights (all instances start with the settings' reward.*).
  void set_reward_weights(int i, const RewardWeights& w);
  RewardWeights reward_weights(int i) const;

  // Checkpoints: every saved state column as raw bytes, by name, and back. restore() needs an
  // env built from the same settings; it throws std::invalid_argument on a missing or resized
  // column, or on a value that is out of range where the step uses it as an index or a count.
  std::vector<std::pair<std::string, std::string>> save_state();
  void restore_state(uint64_t seed, const std::vector<std::pair<std::string, std::string>>& cols);

  // Observation of instance i computed from its current state into out (obs_dim floats).
  void observe(int i, float* out) const;

  // Keeps the view blocks in `mask` (kViewPose | kViewTarget | kViewRanges) current: contiguous
  // copies of the pose, the target and the readings, which live in split columns
  // (core/split_column.hpp), for callers that want them as one array (the Python views). Every
  // step writes its rows into them after everything else, in the same parallel pass; reset and
  // restore_state fill them whole. 0 (the default) frees them and the step writes none.
  void set_views(unsigned mask);

 private:
  friend struct EnvDiagnostics;  // bench/: per-chunk timings (envs/diagnostics.hpp)
  using ChunkProbe = void (*)(void* ctx, int begin, int end, bool done);

  // Checks the actions at `checked`, then steps; `actions`: copied per chunk first (nullptr:
  // the action block already holds them).
  void step_all(const float* checked, const float* actions);
  void step_chunk(Range r, const float* actions);
  void check_actions(const float* a) const;
  void check_restored() const;
  void refresh_views();
  int grain_for(int n) const;
  int rows_per_part(int n) const;

  Settings settings_;
  const StepModel model_;
  BatchState state_;
  ChunkProbe probe_ = nullptr;
  void* probe_ctx_ = nullptr;
};

}  // namespace batchnav
