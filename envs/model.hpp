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

enum class Drive : uint8_t { kUnicycle, kDiffDrive };              // robot.drive
enum class CollisionRule : uint8_t { kLidar, kContact, kEither };  // env.collision_rule
enum class NonfiniteAction : uint8_t { kError, kZero };            // env.nonfinite_action
enum class ObsLayout : uint8_t { kRef16, kDra14 };                 // obs.layout
enum class TargetMode : uint8_t { kUniform, kGrid, kList };        // target.mode
enum class TargetReject : uint8_t { kNone, kNavBars, kRobotis };   // target.reject
enum class TargetOrder : uint8_t { kGiven, kNearest };             // target.order

struct StepModel {
  StepModel(World w, const LidarSpec& sensor);

  World world;       // map, impassable zones, moving obstacles, goal rules
  Lidar lidar;       // the sensor
  Lidar zone_lidar;  // the same rays against the impassable zones, noiseless (obs.zone_readings)
  bool has_zones = false;  // the world has impassable zones

  // Robot and motion.
  Drive drive = Drive::kUnicycle;
  int substeps = 1;
  float dt = 0.2f;  // s per step; each substep integrates dt / substeps
  float v_max = 0.25f, w_max = 1.0f, radius = 0.105f;
  DiffDriveParams wheels;
  float sensor_offset = 0.0f;  // sensor.offset_x
  float moving_omega = 0.0f, moving_speed = 0.0f;

  // Observation.
  ObsLayout layout = ObsLayout::kRef16;
  bool round_angles = true;
  bool zone_readings = false;
  int n_readings = 0, obs_dim = 0;
  float range_scale = 1.0f;        // readings are multiplied by this (ref16: 1 / obs.range_norm)
  float inv_distance_norm = 1.0f;  // the distance feature is multiplied by this
  float no_return = 3.5f;

  // Episode.
  CollisionRule collision_rule = CollisionRule::kLidar;
  NonfiniteAction nonfinite_action = NonfiniteAction::kError;
  bool reward_exclusive = true;
  int max_steps = 800;
  float arrival_radius = 0.2f, collision_range = 0.2f;
  float start_x = 0.0f, start_y = 0.0f, start_yaw = 0.0f;
  RewardWeights reward;  // every instance's weights after a reset

  // Targets.
  TargetMode target_mode = TargetMode::kUniform;
  TargetReject target_reject = TargetReject::kNone;
  TargetOrder target_order = TargetOrder::kGiven;
  float target_x_min = 0.0f, target_x_max = 0.0f, target_y_min = 0.0f, target_y_max = 0.0f;
  float target_grid = 0.1f, target_clearance = 0.0f, target_noise = 0.0f;
  int n_stages = 0;  // target.count

  // Fewest robots worth a thread of the step (about 5-10 us of work).
  int min_per_thread = 8;
};

// Builds the world and the sensors and resolves every setting. Throws ConfigError naming the
// key for settings that cannot work together (validate_settings, a world without zones asked
// for zone readings, a goal list missing, a start pose inside a collider, target rules that
// leave nowhere to go).
StepModel make_step_model(const Settings& s);

// Width of the observation the settings give (LiDAR readings, zone readings, features).
int observation_dim(const Settings& s);

}  // namespace batchnav
