#include "envs/model.hpp"

#include <algorithm>
#include <cstdint>
#include <sstream>
#include <utility>

#include "core/collision.hpp"
#include "envs/pipeline.hpp"

namespace batchnav {

namespace {

LidarSpec noiseless(LidarSpec s) {
  s.noise_sigma = 0.0f;
  return s;
}

// The start pose must leave the robot free: not inside or touching a collider or a zone.
void check_start_pose(const StepModel& m, const Settings& s) {
  auto fail = [&](const char* what) {
    std::ostringstream os;
    os << "start.x, start.y = (" << s.start_x << ", " << s.start_y
       << ") puts the robot (robot.radius = " << s.radius << ") inside " << what << " of world "
       << s.world;
    throw ConfigError(os.str());
  };
  if (circle_hits_map(m.world.map, s.start_x, s.start_y, s.radius)) fail("a collider");
  if (m.has_zones && circle_hits_map(m.world.zones, s.start_x, s.start_y, s.radius))
    fail("an impassable zone");
}

void resolve_robot(StepModel& m, const Settings& s) {
  m.drive = s.drive == "unicycle" ? Drive::kUnicycle : Drive::kDiffDrive;
  m.substeps = s.substeps;
  m.dt = s.dt;
  m.v_max = s.v_max, m.w_max = s.w_max, m.radius = s.radius;
  m.wheels = s.wheels;
  m.sensor_offset = s.sensor.offset_x;
  m.moving_omega = s.moving_omega, m.moving_speed = s.moving_speed;
  // A robot step costs 20-40 ns per 16 rays: each thread gets at least 5-10 us of work, against
  // about 1 us to start and join a thread.
  m.min_per_thread = std::max(8, 4096 / m.lidar.padded());
}

void resolve_observation(StepModel& m, const Settings& s) {
  const bool ref16 = s.obs_layout != "dra14";  // ref16 or ref16_ddpg
  m.layout = s.obs_layout == "ref16"        ? ObsLayout::kRef16
             : s.obs_layout == "ref16_ddpg" ? ObsLayout::kRef16Ddpg
                                            : ObsLayout::kDra14;
  m.round_angles = s.round_angles;
  m.zone_readings = s.zone_readings;
  m.n_readings = m.lidar.n_readings();
  m.obs_dim = observation_dim(s);
  m.range_scale = ref16 ? 1.0f / s.range_norm : 1.0f;
  m.inv_distance_norm = 1.0f / (ref16 ? s.distance_norm : s.dra_distance_norm);
  m.no_return = s.sensor.no_return;
}

void resolve_episode(StepModel& m, const Settings& s) {
  m.collision_rule = s.collision_rule == "lidar"     ? CollisionRule::kLidar
                     : s.collision_rule == "contact" ? CollisionRule::kContact
                                                     : CollisionRule::kEither;
  m.nonfinite_action =
      s.nonfinite_action == "zero" ? NonfiniteAction::kZero : NonfiniteAction::kError;
  m.reward_exclusive = s.reward_exclusive;
  m.max_steps = s.max_steps;
  m.max_episode_steps = s.max_episode_steps > 0 ? s.max_episode_steps : INT32_MAX;
  m.arrival_radius = s.arrival_radius, m.collision_range = s.collision_range;
  m.start_x = s.start_x, m.start_y = s.start_y, m.start_yaw = s.start_yaw;
}

void resolve_targets(StepModel& m, const Settings& s) {
  m.target_mode = s.target_mode == "list"   ? TargetMode::kList
                  : s.target_mode == "grid" ? TargetMode::kGrid
                                            : TargetMode::kUniform;
  m.target_reject = s.target_reject == "nav_bars"  ? TargetReject::kNavBars
                    : s.target_reject == "robotis" ? TargetReject::kRobotis
                                                   : TargetReject::kNone;
  m.target_order = s.target_order == "nearest" ? TargetOrder::kNearest : TargetOrder::kGiven;
  m.target_x_min = s.target_x_min, m.target_x_max = s.target_x_max;
  m.target_y_min = s.target_y_min, m.target_y_max = s.target_y_max;
  m.target_grid = s.target_grid, m.target_clearance = s.target_clearance;
  m.target_noise = s.target_noise;
  m.n_stages = s.target_count;
  m.first_goal =
      s.target_first_goal && m.world.has_first_goal && m.target_mode != TargetMode::kUniform;
}

}  // namespace

StepModel::StepModel(World w, const LidarSpec& sensor)
    : world(std::move(w)), lidar(sensor), zone_lidar(noiseless(sensor)) {}

int observation_dim(const Settings& s) {
  const int n_read = s.sensor.n_rays / std::max(1, s.sensor.pool);
  return n_read * (s.zone_readings ? 2 : 1) + (s.obs_layout != "dra14" ? 6 : 4);
}

StepModel make_step_model(const Settings& s) {
  StepModel m(build_world(s), s.sensor);
  validate_settings(s);
  m.has_zones = m.world.zones.n_colliders() > 0;
  if (s.zone_readings && !m.has_zones)
    throw ConfigError("obs.zone_readings = true, but world " + s.world +
                      " has no impassable zones: every zone reading would be sensor.no_return");
  resolve_robot(m, s);
  resolve_observation(m, s);
  resolve_episode(m, s);
  resolve_targets(m, s);
  if (m.target_mode == TargetMode::kList && m.world.goal_list.empty())
    throw ConfigError("target.mode = list needs a world with a goal list (robotis_stage4)");
  check_start_pose(m, s);
  check_target_region(m, s);
  return m;
}

}  // namespace batchnav
