// BatchEnv: n instances of one world stepped together, with the exported blocks learners read
// in place (BatchState::obs, reward, terminated, truncated, final_obs) and the action block they
// write (BatchState::action, n x 2).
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
#include "core/lidar.hpp"
#include "core/rng.hpp"
#include "envs/settings.hpp"
#include "envs/worlds.hpp"

namespace batchnav {

enum Outcome : uint8_t {
  kNoOutcome = 0,
  kArrival = 1,
  kCollision = 2,
  kTimeout = 3,
  kImpassable = 4,
};

// Reward weights as per-instance columns, so one batch can hold many reward configurations.
struct RewardColumns {
  Column<float> arrive, collision, progress, regress, regress_const, g_dis, distance, obstacle,
      obstacle_gamma, step, impassable;
  void assign(int n, const RewardWeights& w);
  void set(int i, const RewardWeights& w);
  RewardWeights get(int i) const;
};

// Width of the observation the settings give (LiDAR readings, zone readings, features).
int observation_dim(const Settings& s);

class BatchEnv {
 public:
  static constexpr int kMaxStages = 64;  // target.count
  static constexpr int kActDim = BatchState::kActDim;
  // Robots per chunk of the step, at most (128 steps 5-8 % faster than 64 on one or two threads;
  // docs/BENCHMARKS.md).
  static constexpr int kChunk = 128;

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
  // ...).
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
  RewardColumns& reward_weights() { return rewards_; }
  const World& world() const { return world_; }
  const Lidar& lidar() const { return lidar_; }
  const Settings& settings() const { return settings_; }
  uint64_t seed() const { return seed_; }

  // Checkpoints: every state column as raw bytes, by name, and back. restore() needs an env
  // built from the same settings; it throws std::invalid_argument on a missing or resized
  // column.
  std::vector<std::pair<std::string, std::string>> save_state();
  void restore_state(uint64_t seed, const std::vector<std::pair<std::string, std::string>>& cols);

  // Observation of instance i computed from its current state into out (obs_dim floats).
  void observe(int i, float* out) const;

  // Diagnostics (bench/chunk_times.cpp): when set, the step calls probe(ctx, b, e, false)
  // before and probe(ctx, b, e, true) after each chunk [b, e), on the thread that steps it.
  // nullptr (the default) turns it off.
  using ChunkProbe = void (*)(void* ctx, int begin, int end, bool done);
  void set_chunk_probe(ChunkProbe probe, void* ctx) { probe_ = probe, probe_ctx_ = ctx; }

 private:
  // Checks the actions at `checked`, then steps; `actions`: copied per chunk first (nullptr:
  // the action block already holds them).
  void step_all(const float* checked, const float* actions);
  // A chunk [b, e) of the robots, all in part `part` of the split columns.
  void step_range(int b, int e, int part, const float* actions);
  void move_robots(int b, int e, int part, float* px, float* py);
  void move_obstacles(int b, int e, int part);
  void resolve_contacts(int b, int e, int part, const float* px, const float* py, uint8_t* contact,
                        uint8_t* zone);
  void sense(int i);
  int sense_range(int b, int e, int part, float* min_reading);
  void evaluate(int b, int e, int part, const uint8_t* contact, const uint8_t* zone,
                const float* min_reading);
  void observe_range(int b, int e, int part);
  int min_per_thread() const;
  int grain_for(int n) const;
  int rows_per_part(int n) const;
  void features_block(int b, int e, int part, float (*f)[kChunk]) const;
  void auto_reset(int b, int e, int part);
  void end_segment(int i);
  void reset_instance(int i, bool full);
  Vec2 draw_target(int i, bool respawn);
  void draw_stages(int i);
  bool draw_stage_set(CounterRng& rng, Vec2* pts) const;
  void sense_zones(int i);
  void see_target(int i);
  Vec2 target_candidate(CounterRng& rng) const;
  bool target_acceptable(Vec2 p, bool respawn, Vec2 prev) const;
  void check_target_region() const;
  void check_start_pose() const;
  void check_actions(const float* a) const;
  float obstacle_penalty_sum(int i, float gamma) const;
  MovingSpan moving_of(int i) const;

  Settings settings_;
  World world_;
  Lidar lidar_;
  Lidar zone_lidar_;  // the same rays against the impassable zones (obs.zone_readings)
  BatchState state_;
  RewardColumns rewards_;
  Column<uint64_t> noise_key_;
  uint64_t seed_ = 0;
  ChunkProbe probe_ = nullptr;
  void* probe_ctx_ = nullptr;
  bool unicycle_ = true;
  int collision_rule_ = 0;  // 0 lidar, 1 contact, 2 either
  bool ref16_ = true;
  bool nonfinite_zero_ = false;
  bool zones_ = false;  // the world has impassable zones
  int n_stages_ = 0;    // target.count
  enum class TargetMode { kUniform, kGrid, kList } target_mode_ = TargetMode::kUniform;
  enum class Reject { kNone, kNavBars, kRobotis } reject_ = Reject::kNone;
};

}  // namespace batchnav
