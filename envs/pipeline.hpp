// The step's stages, each a free function of (const StepModel&, BatchState&, Range) in the file
// of its concern; BatchEnv's step_chunk (envs/env.cpp) calls them in order over one chunk of at
// most kChunk robots, so a chunk's columns stay in cache from stage to stage:
//
//   integrate_motion   clamp actions, kinematics                         envs/motion.cpp
//   move_obstacles     moving obstacles at the episode's time            envs/motion.cpp
//   resolve_contacts   robot-disc overlaps, the lidar rule's hold-back   envs/contacts.cpp
//   cast_lidar         scans (and, ray-major, their observations)        envs/sensing.cpp
//   score_step         reward terms, outcome, termination                envs/rewards.cpp
//   observe_range      the observations cast_lidar did not write         envs/observation.cpp
//   auto_reset         final observations, new targets, start poses      envs/reset.cpp
//   write_views        the view blocks asked for (BatchEnv::set_views)    envs/observation.cpp
//
// Targets (sampling, rejection zones, multi-stage order) are in envs/targets.cpp. A stage reads
// and writes only the rows of its range, so chunks can run on any thread in any order.
#pragma once

#include <cstdint>

#include "core/batch_state.hpp"
#include "core/rng.hpp"
#include "envs/model.hpp"

namespace batchnav {

// What one chunk's stages hand on to the next ones (on the stack of the thread stepping it).
struct ChunkScratch {
  float px[kChunk], py[kChunk];  // positions before the move
  uint8_t contact[kChunk];       // the robot disc overlaps a collider or moving obstacle
  uint8_t zone[kChunk];          // ... or an impassable zone
  float min_reading[kChunk];     // smallest reading of each scan
};

// motion.cpp
void integrate_motion(const StepModel& m, BatchState& st, Range r, ChunkScratch& s);
void move_obstacles(const StepModel& m, BatchState& st, Range r);
void place_obstacles(const StepModel& m, BatchState& st, int i);  // at the episode's start

// contacts.cpp
void resolve_contacts(const StepModel& m, BatchState& st, Range r, ChunkScratch& s);

// sensing.cpp. cast_lidar returns the end of the robots whose observations it wrote.
int cast_lidar(const StepModel& m, BatchState& st, Range r, ChunkScratch& s);
void sense_one(const StepModel& m, BatchState& st, int i);  // one robot's scan
MovingSpan moving_of(const StepModel& m, const BatchState& st, int i);

// rewards.cpp
void score_step(const StepModel& m, BatchState& st, Range r, const ChunkScratch& s);
float obstacle_penalty_sum(const StepModel& m, const BatchState& st, int i, float gamma);
void set_reward_weights(BatchState& st, int i, const RewardWeights& w);
RewardWeights reward_weights(const BatchState& st, int i);

// observation.cpp
void observe_range(const StepModel& m, BatchState& st, Range r);
void observe_one(const StepModel& m, const BatchState& st, int i, float* out);
// The non-range features of robots r into f[j][i - r.begin] (ref16: 6, dra14: 4).
void observation_features(const StepModel& m, const BatchState& st, Range r, float (*f)[kChunk]);
// One 16 x 16 tile, cols[16 * k + g] = robot g's column k (its n_read readings, then the rest of
// its observation), into the rows of the first `count` robots: ranges (stride 16: the readings,
// then `none`) and obs (stride od <= 16: the readings x scale, then the rest as they are).
void tile_rows(const float* cols, int n_read, float none, float scale, int od, int count,
               float* ranges, float* obs);

// The rows of r into the view blocks that st.views asks for.
void write_views(BatchState& st, Range r);

// targets.cpp
Vec2 draw_target(const StepModel& m, BatchState& st, int i, bool respawn);
void draw_stages(const StepModel& m, BatchState& st, int i);
void see_target(const StepModel& m, BatchState& st, int i);
// Fails early, naming the keys to change, when the target rules leave (almost) nowhere to go.
void check_target_region(const StepModel& m, const Settings& s);

// reset.cpp
void reset_all(const StepModel& m, BatchState& st, uint64_t seed);
void reset_instance(const StepModel& m, BatchState& st, int i, bool full);
void auto_reset(const StepModel& m, BatchState& st, Range r);

}  // namespace batchnav
