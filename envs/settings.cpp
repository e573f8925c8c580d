#include "envs/settings.hpp"

#include <sstream>

#include "envs/worlds.hpp"

namespace batchnav {

ConfigSchema bind_settings(Settings& s) {
  ConfigSchema c;
  c.add("world", &s.world, world_names(), "world preset (batchnav worlds lists them)");

  c.add("run.n_envs", &s.n_envs, 1, 1 << 24, "parallel instances in the batch");
  c.add("run.seed", &s.seed, 0, INT64_MAX, "seed of every random stream");
  c.add("run.threads", &s.threads, 0, 1024, "thread budget (0 = all hardware threads)");

  c.add("sim.dt", &s.dt, 1e-4, 10.0, "control period, s (the reference's 5 Hz scan: 0.2)");
  c.add("sim.substeps", &s.substeps, 1, 1000, "kinematic substeps per control period");

  c.add("robot.drive", &s.drive, {"unicycle", "diff_drive"}, "motion model");
  c.add("robot.radius", &s.radius, 0.001, 10.0, "body radius for contact, m (TB3: 0.105)");
  c.add("robot.v_max", &s.v_max, 0.0, 100.0, "linear speed at a0 = 1, m/s");
  c.add("robot.w_max", &s.w_max, 0.0, 100.0, "angular speed at a1 = +-1, rad/s");
  c.add("robot.wheel_radius", &s.wheels.wheel_radius, 1e-4, 10.0, "diff_drive wheel radius R, m");
  c.add("robot.wheel_separation", &s.wheels.wheel_separation, 1e-4, 10.0,
        "diff_drive wheel separation L, m");
  c.add("robot.wheel_speed_max", &s.wheels.wheel_speed_max, 0.0, 1e4,
        "diff_drive wheel speed limit, rad/s");
  c.add("robot.wheel_accel_max", &s.wheels.wheel_accel_max, 0.0, 1e6,
        "diff_drive wheel acceleration limit, rad/s^2 (0 = none)");

  c.add("sensor.n_rays", &s.sensor.n_rays, 1, kMaxRays, "physical LiDAR rays");
  c.add("sensor.fov_deg", &s.sensor.fov_deg, 1e-3, 360.0, "field of view, degrees (360 = full)");
  c.add("sensor.pool", &s.sensor.pool, 1, kMaxRays, "min-pool groups of this many rays");
  c.add("sensor.range_min", &s.sensor.range_min, 0.0, 100.0, "minimum range, m");
  c.add("sensor.range_max", &s.sensor.range_max, 1e-3, 1000.0, "maximum range, m");
  c.add("sensor.no_return", &s.sensor.no_return, 0.0, 1000.0, "reading when nothing is hit, m");
  c.add("sensor.noise", &s.sensor.noise_sigma, 0.0, 10.0, "Gaussian range noise sigma, m");
  c.add("sensor.offset_x", &s.sensor.offset_x, -10.0, 10.0,
        "sensor position ahead of the robot centre, m (TB3: -0.032)");

  c.add("obs.layout", &s.obs_layout, {"ref16", "ref16_ddpg", "dra14"},
        "observation layout (docs/ENVS.md)");
  c.add("obs.range_norm", &s.range_norm, 1e-6, 1000.0, "ref16: ranges are divided by this");
  c.add("obs.distance_norm", &s.distance_norm, 1e-6, 1e6, "ref16: target distance divisor D");
  c.add("obs.dra_distance_norm", &s.dra_distance_norm, 1e-6, 1e6,
        "dra14: target distance divisor (1: metres)");
  c.add("obs.zone_readings", &s.zone_readings,
        "append a second set of readings: the same rays cast against the impassable zones only");
  c.add("obs.round_angles", &s.round_angles,
        "round yaw to whole degrees and the target offset to 0.1 m, as the reference code");

  c.add("reward.arrive", &s.reward.arrive, -1e6, 1e6, "reward on arrival");
  c.add("reward.collision", &s.reward.collision, -1e6, 1e6, "reward on collision");
  c.add("reward.progress", &s.reward.progress, -1e6, 1e6, "times d_{t-1} - d_t when it is > 0");
  c.add("reward.regress", &s.reward.regress, -1e6, 1e6, "times d_{t-1} - d_t when it is <= 0");
  c.add("reward.regress_const", &s.reward.regress_const, -1e6, 1e6,
        "added when d_{t-1} - d_t <= 0 (seed 002 c_r2)");
  c.add("reward.g_dis", &s.reward.g_dis, -1e6, 1e6, "+g_dis when closer, -g_dis otherwise");
  c.add("reward.distance", &s.reward.distance, -1e6, 1e6, "alpha: -alpha * d_t every step");
  c.add("reward.obstacle", &s.reward.obstacle, -1e6, 1e6,
        "beta: -beta * sum exp(-gamma * obstacle distance)");
  c.add("reward.obstacle_gamma", &s.reward.obstacle_gamma, 0.0, 1e6, "gamma of the obstacle term");
  c.add("reward.step", &s.reward.step, -1e6, 1e6, "added every step");
  c.add("reward.impassable", &s.reward.impassable, -1e6, 1e6,
        "reward on entering an impassable zone");
  c.add("reward.exclusive", &s.reward_exclusive, "arrival / collision reward replaces the others");

  c.add("env.max_steps", &s.max_steps, 1, 1 << 30,
        "steps before a segment (one target) is truncated");
  c.add("env.max_episode_steps", &s.max_episode_steps, 0, 1 << 30,
        "steps before an episode, across its arrivals, is truncated (0: no cap)");
  c.add("env.arrival_radius", &s.arrival_radius, 0.0, 100.0, "arrival when d_t <= this, m");
  c.add("env.test_arrival_radius", &s.test_arrival_radius, 0.0, 100.0,
        "arrival radius of `batchnav eval`, the reference's test mode, m (0: env.arrival_radius)");
  c.add("env.collision_range", &s.collision_range, 0.0, 100.0,
        "lidar rule: collision when the minimum reading < this, m");
  c.add("env.collision_rule", &s.collision_rule, {"lidar", "contact", "either"},
        "what ends an episode as a collision");
  c.add("env.nonfinite_action", &s.nonfinite_action, {"error", "zero"},
        "NaN or infinite action: reject the step, or treat the action as 0");

  c.add("start.x", &s.start_x, -1e4, 1e4, "start pose x, m");
  c.add("start.y", &s.start_y, -1e4, 1e4, "start pose y, m");
  c.add("start.yaw", &s.start_yaw, -6.2832, 6.2832, "start heading, rad");

  c.add("target.mode", &s.target_mode, {"uniform", "grid", "list"}, "how targets are drawn");
  c.add("target.x_min", &s.target_x_min, -1e4, 1e4, "target region, m");
  c.add("target.x_max", &s.target_x_max, -1e4, 1e4, "target region, m");
  c.add("target.y_min", &s.target_y_min, -1e4, 1e4, "target region, m");
  c.add("target.y_max", &s.target_y_max, -1e4, 1e4, "target region, m");
  c.add("target.grid", &s.target_grid, 1e-3, 100.0, "grid mode spacing, m");
  c.add("target.reject", &s.target_reject, {"none", "nav_bars", "robotis"},
        "rejection zones (docs/ENVS.md)");
  c.add("target.clearance", &s.target_clearance, 0.0, 100.0,
        "reject targets nearer than this to a collider, m");
  c.add(
      "target.first_goal", &s.target_first_goal,
      "a run's first target is the world's fixed first goal where it has one (ROBOTIS: (0.6, 0))");
  c.add("target.count", &s.target_count, 0, 64,
        "targets per episode, visited in order (0: endless, a new one after each arrival)");
  c.add("target.order", &s.target_order, {"given", "nearest"},
        "order of an episode's targets: as drawn, or nearest first (greedy from the start)");
  c.add("target.noise", &s.target_noise, 0.0, 100.0,
        "detector error: Gaussian sigma of the observed target position, m (0: exact)");

  c.add("map.broadphase", &s.broadphase, {"auto", "on", "off"},
        "LiDAR broad-phase tree: auto = above 64 colliders");
  c.add("map.file", &s.map_file, {},
        "map_server YAML map or SDF .world replacing the world's geometry (empty: its own)");
  c.add("map.unknown", &s.map_unknown, {"obstacle", "free"}, "the map file's unknown cells");
  c.add("map.model_path", &s.map_model_path, {},
        "SDF worlds: folders for model:// URIs, ':'-separated (then GAZEBO_MODEL_PATH, SDF_PATH)");
  c.add("map.scan_height", &s.map_scan_height, -100.0, 100.0,
        "SDF worlds: height of the plane that cuts the collision geometry, m");
  c.add("moving.omega", &s.moving_omega, -100.0, 100.0, "rotating obstacles' rate, rad/s");
  c.add("moving.speed", &s.moving_speed, 0.0, 100.0, "loop obstacles' speed, m/s");
  return c;
}

void validate_settings(const Settings& s) {
  auto fail = [](const std::string& m) { throw ConfigError(m); };
  if (s.sensor.n_rays % s.sensor.pool != 0)
    fail("sensor.pool = " + std::to_string(s.sensor.pool) +
         " must divide sensor.n_rays = " + std::to_string(s.sensor.n_rays));
  if (!(s.sensor.range_min < s.sensor.range_max))
    fail("sensor.range_min must be below sensor.range_max");
  if (s.target_count < 0 || s.target_count > 64)
    fail("target.count = " + std::to_string(s.target_count) + " is outside [0, 64]");
  if (s.target_count > 0 && s.target_mode == "list")
    fail("target.count = " + std::to_string(s.target_count) +
         " (multi-stage episodes) needs target.mode = uniform or grid, not list");
  if (s.target_x_min > s.target_x_max) fail("target.x_min must not exceed target.x_max");
  if (s.target_y_min > s.target_y_max) fail("target.y_min must not exceed target.y_max");
  auto num = [](float v) {
    std::ostringstream os;
    os << v;
    return os.str();
  };
  if (s.collision_rule != "contact" && s.collision_range > 0.0f) {  // c_o = 0: rule switched off
    if (s.sensor.range_min >= s.collision_range)
      fail("sensor.range_min = " + num(s.sensor.range_min) +
           " is not below env.collision_range = " + num(s.collision_range) +
           ": readings never fall below c_o, so the lidar collision rule "
           "could never fire");
    if (s.sensor.no_return < s.collision_range)
      fail("sensor.no_return = " + num(s.sensor.no_return) + " is below env.collision_range = " +
           num(s.collision_range) + ": every ray that hits nothing would count as a collision");
  }
}

Settings resolve_settings(const std::string& world_arg, const std::string& yaml_path,
                          const std::vector<std::string>& overrides) {
  // Which world: a world=NAME override, else --world, else the file's `world`, else the default.
  std::string world, source = "the default";
  if (!yaml_path.empty()) {
    std::string v;
    if (yaml_file_lookup(yaml_path, "world", v)) world = v, source = yaml_path;
  }
  if (!world_arg.empty()) world = world_arg, source = "--world";
  for (const auto& o : overrides)
    if (o.rfind("world=", 0) == 0) {
      const std::string v = o.substr(6);
      if (!world_arg.empty() && v != world_arg)
        throw ConfigError("command line: --world " + world_arg + " and world=" + v +
                          " name different worlds");
      world = v, source = "command line";
    }

  Settings s;
  if (world.empty()) world = s.world;
  const WorldPreset* p = find_world(world);
  if (!p) {
    std::string names;
    for (const auto& n : world_names()) names += " " + n;
    throw ConfigError(source + ": unknown world '" + world + "'; known worlds:" + names);
  }
  s.world = world;
  p->apply(s);
  const ConfigSchema schema = bind_settings(s);
  if (!yaml_path.empty()) schema.load_yaml_file(yaml_path);
  for (const auto& o : overrides) schema.set_override(o);
  s.world = world;  // the file's `world` may differ when --world overrides it
  validate_settings(s);
  return s;
}

}  // namespace batchnav
