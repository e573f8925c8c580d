// StepModel: everything the step reads and never writes (MuJoCo's mjModel to BatchState's
// mjData): the world, the sensor set-up, and every setting resolved once, at construction, into
// numbers and enums. The stages (envs/pipeline.hpp) take it as `const StepModel&`; nothing in
// the step compares a string or reads Settings.
#pragma once

#include <cstdint>

#include "core/kinematics.hpp"
#include "core/lidar.hpp"
#include "envs/settings.hpp"
#include "envs/worlds.hpp"

namespace batchnav {

// What ended a segment in a step (BatchState::outcome).
enum Outcome : uint8_t {
  kNoOutcome = 0,
  kArrival = 1,
  kCollision = 2,
  kTimeout = 3,
  kImpassable = 4,
};

// Robots per chunk of the step, at most: a chunk's columns stay in the core's cache from stage to
// stage (128 measured 5-8 % faster than 64 on one or two threads when it was chosen).
inline constexpr int kChunk = 128;
inline constexpr int kMaxStages = 64;  // target.count

enum class Drive : uint8_t { kUnicycle, kDiffDrive };              // robot.drive
enum class CollisionRule : uint8_t { kLidar, kContact, kEither };  // env.collision_rule
enum class NonfiniteAction : uint8_t { kError, kZero };            // env.nonfinite_action
enum class ObsLayout : uint8_t { kRef16, kRef16Ddpg, kDra14 };     // obs.layout
enum class TargetMode : uint8_t { kUniform, kGrid, kList };        // target.mode
enum class TargetReject : uint8_t { kNone, kNavBars, kRobotis };   // target.reject
enum class TargetOrder : uint8_t { kGiven, kNearest };             // target.order

struct StepModel {
  StepModel(World w, const LidarSpec& sensor);  // the rest is set by make_step_model

  World world;       // map, impassable zones, moving obstacles, goal rules
  Lidar lidar;       // the sensor
  Lidar zone_lidar;  // the same rays against the impassable zones, noiseless (obs.zone_readings)
  bool has_zones{};  // the world has impassable zones

  // Robot and motion.
  Drive drive{};
  int substeps{};
  float dt{};  // s per step; each substep integrates dt / substeps
  float v_max{}, w_max{}, radius{};
  DiffDriveParams wheels;
  float sensor_offset{};  // sensor.offset_x
  float moving_omega{}, moving_speed{};

  // Observation.
  ObsLayout layout{};
  bool round_angles{};
  bool zone_readings{};
  int n_readings{}, obs_dim{};
  float range_scale{};        // readings are multiplied by this (ref16: 1 / obs.range_norm)
  float inv_distance_norm{};  // the distance feature is multiplied by this
  float no_return{};

  // Episode.
  CollisionRule collision_rule{};
  NonfiniteAction nonfinite_action{};
  bool reward_exclusive{};
  int max_steps{};
  int max_episode_steps{};  // env.max_episode_steps, 0 (no cap) as INT32_MAX
  float arrival_radius{}, collision_range{};
  float start_x{}, start_y{}, start_yaw{};

  // Targets.
  TargetMode target_mode{};
  TargetReject target_reject{};
  TargetOrder target_order{};
  float target_x_min{}, target_x_max{}, target_y_min{}, target_y_max{};
  float target_grid{}, target_clearance{}, target_noise{};
  int n_stages{};     // target.count
  bool first_goal{};  // the world has a fixed first goal and target.first_goal is on

  // Fewest robots worth a thread of the step (about 5-10 us of work).
  int min_per_thread{};
};

// Builds the world and the sensors and resolves every setting. Throws ConfigError naming the
// key for settings that cannot work together (validate_settings, a world without zones asked
// for zone readings, a goal list missing, a start pose inside a collider, target rules that
// leave nowhere to go).
StepModel make_step_model(const Settings& s);

// Width of the observation the settings give (LiDAR readings, zone readings, features).
int observation_dim(const Settings& s);

}  // namespace batchnav
