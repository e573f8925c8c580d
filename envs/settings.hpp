// Settings: every parameter of world, robot, sensor, observation, reward and episode, as one
// plain struct. `bind_settings` gives each field its config key, range and help line; world
// presets (worlds.hpp) set their own values before a YAML file and `key=value` overrides.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "core/kinematics.hpp"
#include "core/lidar.hpp"

namespace batchnav {

// Reward term weights (one instance's). Terms, summed unless `exclusive` (see reward.hpp):
//   arrive               on arrival (seed 001 eq. 7 r_arrive; seed 000 eq. 12 g_arr)
//   collision            on collision (eq. 7 r_collision; seed 000 eq. 14 g_col)
//   progress * dd        when dd = d_{t-1} - d_t > 0 (eq. 7 c_r; seed 002 eq. 5 c_r1)
//   regress * dd + regress_const   when dd <= 0 (eq. 7: regress = c_r; eq. 5: regress_const = c_r2)
//   +-g_dis              +g_dis when dd > 0, -g_dis otherwise (seed 000 eq. 13)
//   -distance * d_t      (seed 003 eq. 13, alpha)
//   -obstacle * sum_j exp(-obstacle_gamma * |q - o_j|)   (seed 003 eq. 13, beta and gamma; o_j
//                        is the nearest point of collider j or moving obstacle j)
//   step                 every step (a time penalty when negative)
//   impassable           on entering an impassable zone (ditch, river; seed 000)
struct RewardWeights {
  float arrive = 120.0f;
  float collision = -100.0f;
  float progress = 500.0f;
  float regress = 500.0f;
  float regress_const = 0.0f;
  float g_dis = 0.0f;
  float distance = 0.0f;
  float obstacle = 0.0f;
  float obstacle_gamma = 1.0f;
  float step = 0.0f;
  float impassable = -100.0f;
};

struct Settings {
  std::string world = "tb3_8x8_simple";

  // run
  int n_envs = 64;
  int64_t seed = 0;
  int threads = 1;

  // sim
  float dt = 0.2f;
  int substeps = 1;

  // robot
  std::string drive = "unicycle";  // unicycle | diff_drive
  float radius = 0.105f;
  float v_max = 0.25f;  // v = a0 * v_max, a0 in [0, 1]
  float w_max = 1.0f;   // w = a1 * w_max, a1 in [-1, 1]
  DiffDriveParams wheels;

  LidarSpec sensor;

  // obs
  std::string obs_layout = "ref16";  // ref16 | ref16_ddpg | dra14
  float range_norm = 3.5f;           // ranges are divided by this in ref16
  float distance_norm = 10.748f;     // D in d/D
  float dra_distance_norm = 1.0f;    // dra14: the distance is divided by this (1: metres)
  bool zone_readings = false;        // append the rays cast against the impassable zones
  bool round_angles = true;          // the reference's integer-degree yaw and 0.1 m bearing

  // reward
  RewardWeights reward;
  bool reward_exclusive = true;  // arrival / collision reward replaces the shaping terms

  // episode
  int max_steps = 800;        // per segment (one target)
  int max_episode_steps = 0;  // per episode, across its arrivals; 0: no cap
  float arrival_radius = 0.2f;
  float test_arrival_radius = 0.0f;  // evaluation (the reference's test mode); 0: arrival_radius
  float collision_range = 0.2f;      // c_o: minimum reading below this is a collision
  std::string collision_rule = "lidar";    // lidar | contact | either
  std::string nonfinite_action = "error";  // error | zero

  // start pose
  float start_x = 0.0f, start_y = 0.0f, start_yaw = 0.0f;

  // targets
  std::string target_mode = "uniform";  // uniform | grid | list
  float target_x_min = -3.6f, target_x_max = 3.6f, target_y_min = -3.6f, target_y_max = 3.6f;
  float target_grid = 0.1f;
  std::string target_reject = "nav_bars";  // none | nav_bars | robotis
  float target_clearance = 0.0f;           // reject targets nearer than this to any collider
  // The world's fixed first goal (ROBOTIS: (0.6, 0)) as a run's first target, where it has one.
  bool target_first_goal = true;
  // Multi-stage episodes (seed 000): K targets per episode, visited one after another; each
  // arrival ends a segment and the robot starts the next leg from where it arrived. 0: endless
  // (a new target after each arrival, the TurtleBot3 worlds).
  int target_count = 0;
  std::string target_order = "given";  // given (as drawn) | nearest (greedy from the start)
  float target_noise = 0.0f;           // detector error: sigma of the observed target, m

  // map
  std::string broadphase = "auto";  // auto | on | off: b2DynamicTree culling for the LiDAR
  // A ROS map_server YAML file (core/map_file.hpp) or a Gazebo SDF world (.world, .sdf;
  // core/sdf_world.hpp) whose obstacles replace the world's static geometry (its moving
  // obstacles and goal list too); empty: the world's own.
  std::string map_file;
  std::string map_unknown = "obstacle";  // obstacle | free: the map's unknown cells
  // SDF worlds (map.file=*.world or *.sdf): folders for model:// URIs (':'-separated), and the
  // height of the scan plane that cuts the 3D collision geometry.
  std::string map_model_path;
  float map_scan_height = 0.15f;

  // moving obstacles
  float moving_omega = 0.5f;  // rad/s, rotating obstacles (ROBOTIS stage 3)
  float moving_speed = 0.1f;  // m/s along waypoint loops (ROBOTIS stage 4)
};

ConfigSchema bind_settings(Settings& s);

// defaults -> world preset -> YAML file -> overrides. The world is taken from the overrides
// ("world=NAME"), else `world_arg` (the command line's --world), else the file, else the
// default; world= and a different world_arg together are an error. Throws ConfigError.
Settings resolve_settings(const std::string& world_arg, const std::string& yaml_path,
                          const std::vector<std::string>& overrides);

// Checks cross-key constraints the per-key ranges cannot express. Throws ConfigError.
void validate_settings(const Settings& s);

}  // namespace batchnav
