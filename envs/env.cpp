// The step, in one place (BatchEnv::step_range): for each chunk of instances, in order,
//   clamp actions + integrate kinematics -> move moving obstacles -> contacts -> cast LiDAR ->
//   reward terms + termination -> observation -> auto-reset.
// Each stage is a loop over the chunk, so a chunk's columns stay in cache between stages. The
// step allocates nothing: scratch arrays are on the stack, sized by the chunk.
#include "envs/env.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "core/collision.hpp"
#include "core/kinematics.hpp"
#include "core/parallel.hpp"
#include "core/rng.hpp"

namespace batchnav {

namespace {

constexpr int kChunk = 64;
constexpr int kMaxTargetAttempts = 10000;

inline float rad_to_deg_0_360(float a) {
  float d = a * (180.0f / kPi);
  d = std::fmod(d, 360.0f);
  return d < 0.0f ? d + 360.0f : d;
}

inline float wrap_deg_180(float d) {
  d = std::fmod(d + 180.0f, 360.0f);
  if (d < 0.0f) d += 360.0f;
  return d - 180.0f;
}

// NAV's rejection boxes around the four bars (spec 1.4): (lo, hi, half-width) differ between
// the first target of an episode and a respawn after arrival.
bool in_nav_bar_box(float x, float y, bool respawn) {
  const float lo = respawn ? 1.6f : 1.7f, hi = respawn ? 2.4f : 2.3f, c = respawn ? 1.4f : 1.2f;
  const auto band = [&](float v) { return std::fabs(v) >= lo && std::fabs(v) <= hi; };
  return (band(x) && std::fabs(y) <= c) || (std::fabs(x) <= c && band(y));
}

}  // namespace

void RewardColumns::assign(int n, const RewardWeights& w) {
  arrive.assign(n, w.arrive);
  collision.assign(n, w.collision);
  progress.assign(n, w.progress);
  regress.assign(n, w.regress);
  regress_const.assign(n, w.regress_const);
  g_dis.assign(n, w.g_dis);
  distance.assign(n, w.distance);
  obstacle.assign(n, w.obstacle);
  obstacle_gamma.assign(n, w.obstacle_gamma);
  step.assign(n, w.step);
}

void RewardColumns::set(int i, const RewardWeights& w) {
  arrive[i] = w.arrive;
  collision[i] = w.collision;
  progress[i] = w.progress;
  regress[i] = w.regress;
  regress_const[i] = w.regress_const;
  g_dis[i] = w.g_dis;
  distance[i] = w.distance;
  obstacle[i] = w.obstacle;
  obstacle_gamma[i] = w.obstacle_gamma;
  step[i] = w.step;
}

RewardWeights RewardColumns::get(int i) const {
  return {arrive[i],   collision[i], progress[i],       regress[i], regress_const[i],
          g_dis[i],    distance[i],  obstacle[i],       obstacle_gamma[i], step[i]};
}

BatchEnv::BatchEnv(const Settings& s) : settings_(s), world_(build_world(s)), lidar_(s.sensor) {
  validate_settings(s);
  unicycle_ = s.drive == "unicycle";
  collision_rule_ = s.collision_rule == "lidar" ? 0 : s.collision_rule == "contact" ? 1 : 2;
  if (s.target_mode == "list" && world_.goal_list.empty())
    throw ConfigError("target.mode = list needs a world with a goal list (robotis_stage4)");
  const int n_read = lidar_.n_readings();
  const int obs_dim = s.obs_layout == "ref16" ? n_read + 6 : n_read + 4;
  state_.resize(s.n_envs, obs_dim, n_read, int(world_.moving.size()));
  rewards_.assign(s.n_envs, s.reward);
  noise_key_.assign(s.n_envs, 0);
  reset(uint64_t(s.seed));
}

CircleSpan BatchEnv::moving_of(int i) const {
  const int m = state_.n_moving;
  if (m == 0) return {};
  return {state_.moving_x.data() + size_t(i) * m, state_.moving_y.data() + size_t(i) * m,
          world_.moving_r.data(), m};
}

void BatchEnv::reset(uint64_t seed) {
  seed_ = seed;
  BatchState& st = state_;
  for (int i = 0; i < st.n; ++i) {
    noise_key_[i] = stream_key(seed, uint64_t(i), uint64_t(RngPurpose::kSensorNoise));
    st.episode[i] = 0;
    st.segment[i] = 0;
    st.rng_counter[i] = 0;
    st.target_index[i] = -1;
    st.target_x[i] = st.target_y[i] = 1e9f;  // no previous goal
    st.reward[i] = 0.0f;
    st.terminated[i] = st.truncated[i] = st.outcome[i] = 0;
    reset_instance(i, true);
  }
  std::fill(st.final_obs.begin(), st.final_obs.end(), 0.0f);
}

// Full reset: start pose, t = 0, fresh scan; always a new target. Arrival passes full = false.
void BatchEnv::reset_instance(int i, bool full) {
  BatchState& st = state_;
  if (full) {
    st.x[i] = settings_.start_x;
    st.y[i] = settings_.start_y;
    st.yaw[i] = wrap_angle(settings_.start_yaw);
    st.cos_yaw[i] = std::cos(st.yaw[i]);
    st.sin_yaw[i] = std::sin(st.yaw[i]);
    st.v[i] = st.w[i] = st.wheel_l[i] = st.wheel_r[i] = 0.0f;
    st.prev_a0[i] = st.prev_a1[i] = 0.0f;
    st.time[i] = 0.0f;
    for (int j = 0; j < st.n_moving; ++j) {
      const Vec2 p = moving_position(world_.moving[j], 0.0f, settings_);
      st.moving_x[size_t(i) * st.n_moving + j] = p.x;
      st.moving_y[size_t(i) * st.n_moving + j] = p.y;
    }
    sense(i);
  }
  const Vec2 t = draw_target(i, !full);
  st.target_x[i] = t.x;
  st.target_y[i] = t.y;
  st.prev_dist[i] = std::hypot(t.x - st.x[i], t.y - st.y[i]);
  st.step_count[i] = 0;
  st.segment_return[i] = 0.0f;
  observe(i, st.obs.data() + size_t(i) * st.obs_dim);
}

Vec2 BatchEnv::draw_target(int i, bool respawn) {
  BatchState& st = state_;
  const Settings& s = settings_;
  const bool first = st.episode[i] == 0 && st.segment[i] == 0;
  if (first && world_.has_first_goal && s.target_mode != "uniform") {
    st.target_index[i] = 0;
    return world_.first_goal;
  }
  CounterRng rng(stream_key(seed_, uint64_t(i), uint64_t(RngPurpose::kTarget), st.segment[i]));
  if (s.target_mode == "list") {
    const int n = int(world_.goal_list.size());
    int k = int(rng.below(uint32_t(n)));
    const int prev = st.target_index[i];
    if (n > 1 && prev >= 0) {  // never the same goal twice in a row
      k = int(rng.below(uint32_t(n - 1)));
      if (k >= prev) ++k;
    }
    st.target_index[i] = k;
    return world_.goal_list[k];
  }
  const float px = st.target_x[i], py = st.target_y[i];
  Vec2 p{};
  for (int attempt = 0; attempt < kMaxTargetAttempts; ++attempt) {
    if (s.target_mode == "grid") {
      const int nx = int(std::lround((s.target_x_max - s.target_x_min) / s.target_grid)) + 1;
      const int ny = int(std::lround((s.target_y_max - s.target_y_min) / s.target_grid)) + 1;
      p = {s.target_x_min + s.target_grid * float(rng.below(uint32_t(nx))),
           s.target_y_min + s.target_grid * float(rng.below(uint32_t(ny)))};
    } else {
      p = {rng.uniform(s.target_x_min, s.target_x_max), rng.uniform(s.target_y_min, s.target_y_max)};
    }
    bool ok = true;
    if (s.target_reject == "nav_bars") ok = !in_nav_bar_box(p.x, p.y, respawn);
    if (ok && s.target_reject == "robotis") {
      for (const Vec2& c : world_.exclusion)
        if (std::fabs(p.x - c.x) <= 0.4f && std::fabs(p.y - c.y) <= 0.4f) ok = false;
      if (std::fabs(p.x - px) < 1.0f && std::fabs(p.y - py) < 1.0f) ok = false;
    }
    if (ok && s.target_clearance > 0.0f &&
        world_.map.squared_distance_to_nearest(p.x, p.y) < s.target_clearance * s.target_clearance)
      ok = false;
    if (ok) return p;
  }
  return p;  // the region rejects nearly everything; BatchEnv's constructor checks it does not
}

void BatchEnv::sense(int i) {
  BatchState& st = state_;
  alignas(64) float dist[kMaxRays];
  const float ox = st.x[i] + settings_.sensor.offset_x * st.cos_yaw[i];
  const float oy = st.y[i] + settings_.sensor.offset_x * st.sin_yaw[i];
  lidar_.cast(world_.map, moving_of(i), ox, oy, st.cos_yaw[i], st.sin_yaw[i], dist);
  const uint32_t word = uint32_t(mix64(noise_key_[i] ^ st.rng_counter[i]));
  ++st.rng_counter[i];
  lidar_.to_readings(dist, word, st.ranges.data() + size_t(i) * st.n_readings);
}

void BatchEnv::observe(int i, float* out) const {
  const BatchState& st = state_;
  const Settings& s = settings_;
  const float* r = st.ranges.data() + size_t(i) * st.n_readings;
  const int n = st.n_readings;
  float dx = st.target_x[i] - st.x[i], dy = st.target_y[i] - st.y[i];
  const float d = std::hypot(dx, dy);
  if (s.obs_layout == "ref16") {
    // NAV PPO (spec section 3): ranges / norm, previous action, d / D, yaw / 360,
    // world-frame bearing / 360, (yaw - bearing) wrapped to [-180, 180] / 180.
    const float inv = 1.0f / s.range_norm;
    for (int k = 0; k < n; ++k) out[k] = r[k] * inv;
    float yaw_deg = rad_to_deg_0_360(st.yaw[i]);
    if (s.round_angles) {
      yaw_deg = std::fmod(std::round(yaw_deg), 360.0f);
      dx = std::round(dx * 10.0f) / 10.0f;
      dy = std::round(dy * 10.0f) / 10.0f;
    }
    const float bearing = rad_to_deg_0_360(std::atan2(dy, dx));
    out[n + 0] = st.prev_a0[i];
    out[n + 1] = st.prev_a1[i];
    out[n + 2] = d / s.distance_norm;
    out[n + 3] = yaw_deg / 360.0f;
    out[n + 4] = bearing / 360.0f;
    out[n + 5] = wrap_deg_180(yaw_deg - bearing) / 180.0f;
  } else {
    // Seed 002 / DRA (14-D for 10 rays): ranges in m, previous v and w, heading to the target
    // relative to the robot in [-pi, pi), distance in m.
    for (int k = 0; k < n; ++k) out[k] = r[k];
    float heading = wrap_angle(std::atan2(dy, dx) - st.yaw[i]);
    float dist = d;
    if (s.round_angles) {
      heading = std::round(heading * 1000.0f) / 1000.0f;
      dist = std::round(dist * 100.0f) / 100.0f;
    }
    out[n + 0] = st.v[i];
    out[n + 1] = st.w[i];
    out[n + 2] = heading;
    out[n + 3] = dist;
  }
}

void BatchEnv::step(std::span<const float> actions) {
  const size_t want = size_t(state_.n) * kActDim;
  if (actions.size() != want)
    throw std::invalid_argument("step: got " + std::to_string(actions.size()) +
                                " action values, expected n_envs x 2 = " + std::to_string(want));
  std::copy(actions.begin(), actions.end(), state_.action.begin());
  step();
}

void BatchEnv::step() {
  const float* a = state_.action.data();
  const size_t count = size_t(state_.n) * kActDim;
  size_t bad = count;
  for (size_t k = 0; k < count; ++k)
    if (!std::isfinite(a[k])) {
      bad = k;
      break;
    }
  if (bad != count && settings_.nonfinite_action == "error")
    throw std::invalid_argument("step: action[" + std::to_string(bad / kActDim) + "][" +
                                std::to_string(bad % kActDim) + "] = " + std::to_string(a[bad]) +
                                " is not finite (set env.nonfinite_action=zero to treat it as 0)");
  parallel_for_chunks(state_.n, kChunk, [this](int b, int e) { step_range(b, e); });
}

void BatchEnv::step_range(int b, int e) {
  float px[kChunk], py[kChunk];
  uint8_t contact[kChunk];
  move_robots(b, e, px, py);
  move_obstacles(b, e);
  resolve_contacts(b, e, px, py, contact);
  for (int i = b; i < e; ++i) sense(i);
  evaluate(b, e, contact);
  for (int i = b; i < e; ++i) observe(i, state_.obs.data() + size_t(i) * state_.obs_dim);
  auto_reset(b, e);
}

// Clamps each action to a0 in [0, 1], a1 in [-1, 1] (non-finite -> 0 in "zero" mode), maps it to
// (v, w) and integrates the motion model. px, py keep the previous position.
void BatchEnv::move_robots(int b, int e, float* px, float* py) {
  BatchState& st = state_;
  const Settings& s = settings_;
  const float dt_sub = s.dt / float(s.substeps);
  for (int i = b; i < e; ++i) {
    float a0 = st.action[size_t(i) * 2], a1 = st.action[size_t(i) * 2 + 1];
    if (!std::isfinite(a0)) a0 = 0.0f;
    if (!std::isfinite(a1)) a1 = 0.0f;
    a0 = std::clamp(a0, 0.0f, 1.0f);
    a1 = std::clamp(a1, -1.0f, 1.0f);
    st.prev_a0[i] = a0;
    st.prev_a1[i] = a1;
    const float v_cmd = a0 * s.v_max, w_cmd = a1 * s.w_max;
    px[i - b] = st.x[i];
    py[i - b] = st.y[i];
    PoseCS p{st.x[i], st.y[i], st.yaw[i], st.cos_yaw[i], st.sin_yaw[i]};
    if (unicycle_) {
      if (s.substeps == 1)
        integrate_unicycle(p, v_cmd, w_cmd, s.dt);
      else
        for (int k = 0; k < s.substeps; ++k) integrate_unicycle(p, v_cmd, w_cmd, dt_sub);
      st.v[i] = v_cmd;
      st.w[i] = w_cmd;
    } else {
      for (int k = 0; k < s.substeps; ++k) {
        float v, w;
        diff_drive_wheels(s.wheels, v_cmd, w_cmd, dt_sub, st.wheel_l[i], st.wheel_r[i], v, w);
        integrate_unicycle(p, v, w, dt_sub);
        st.v[i] = v;
        st.w[i] = w;
      }
    }
    st.x[i] = p.x;
    st.y[i] = p.y;
    st.yaw[i] = p.yaw;
    st.cos_yaw[i] = p.cos_yaw;
    st.sin_yaw[i] = p.sin_yaw;
    st.time[i] += s.dt;
  }
}

void BatchEnv::move_obstacles(int b, int e) {
  BatchState& st = state_;
  const int m = st.n_moving;
  if (m == 0) return;
  for (int i = b; i < e; ++i)
    for (int j = 0; j < m; ++j) {
      const Vec2 p = moving_position(world_.moving[j], st.time[i], settings_);
      st.moving_x[size_t(i) * m + j] = p.x;
      st.moving_y[size_t(i) * m + j] = p.y;
    }
}

// Exact robot-disc overlap. Under the lidar rule a contact does not end the episode: the robot
// is held at its previous position, as Gazebo's physics blocks a robot whose rays missed.
void BatchEnv::resolve_contacts(int b, int e, const float* px, const float* py, uint8_t* contact) {
  BatchState& st = state_;
  const float r = settings_.radius;
  for (int i = b; i < e; ++i) {
    const CircleSpan moving = moving_of(i);
    const bool hit = circle_hits_map(world_.map, st.x[i], st.y[i], r) ||
                     circle_hits_circles(moving, st.x[i], st.y[i], r);
    contact[i - b] = hit;
    if (hit && collision_rule_ == 0) {
      st.x[i] = px[i - b];
      st.y[i] = py[i - b];
    }
  }
}

float BatchEnv::obstacle_penalty_sum(int i, float gamma) const {
  const float x = state_.x[i], y = state_.y[i];
  const Map& m = world_.map;
  float sum = 0.0f;
  auto add = [&](float d2) { sum += std::exp(-gamma * std::sqrt(d2)); };
  for (const Aabb& bx : m.aabbs()) add(squared_distance_point_aabb(x, y, bx));
  for (const auto& bx : m.oriented_boxes()) add(squared_distance_point_box(x, y, bx));
  for (const auto& sg : m.segments()) add(squared_distance_point_segment(x, y, sg));
  for (const auto& c : m.circles()) add(squared_distance_point_circle(x, y, c));
  const CircleSpan mv = moving_of(i);
  for (int j = 0; j < mv.n; ++j) add(squared_distance_point_circle(x, y, {mv.cx[j], mv.cy[j], mv.r[j]}));
  return sum;
}

// Reward terms (settings.hpp lists them with their sources) and termination.
void BatchEnv::evaluate(int b, int e, const uint8_t* contact) {
  BatchState& st = state_;
  const Settings& s = settings_;
  const RewardColumns& w = rewards_;
  for (int i = b; i < e; ++i) {
    const float d = std::hypot(st.target_x[i] - st.x[i], st.target_y[i] - st.y[i]);
    const float dd = st.prev_dist[i] - d;
    const float* r = st.ranges.data() + size_t(i) * st.n_readings;
    const float min_range = *std::min_element(r, r + st.n_readings);
    const bool lidar_hit = min_range < s.collision_range;
    const bool arrived = d <= s.arrival_radius;
    const bool collided = collision_rule_ == 0   ? lidar_hit
                          : collision_rule_ == 1 ? bool(contact[i - b])
                                                 : (lidar_hit || contact[i - b]);
    float shaping = dd > 0.0f ? w.progress[i] * dd : w.regress[i] * dd + w.regress_const[i];
    shaping += (dd > 0.0f ? w.g_dis[i] : -w.g_dis[i]) - w.distance[i] * d + w.step[i];
    if (w.obstacle[i] != 0.0f) shaping -= w.obstacle[i] * obstacle_penalty_sum(i, w.obstacle_gamma[i]);
    float reward;
    if (s.reward_exclusive)
      reward = arrived ? w.arrive[i] : collided ? w.collision[i] : shaping;
    else
      reward = shaping + (arrived ? w.arrive[i] : 0.0f) + (collided ? w.collision[i] : 0.0f);
    st.reward[i] = reward;
    st.segment_return[i] += reward;
    st.prev_dist[i] = d;
    st.step_count[i] += 1;
    const bool terminated = arrived || collided;
    const bool truncated = !terminated && st.step_count[i] >= s.max_steps;
    st.terminated[i] = terminated;
    st.truncated[i] = truncated;
    st.outcome[i] = arrived ? kArrival : collided ? kCollision : truncated ? kTimeout : kNoOutcome;
  }
}

void BatchEnv::auto_reset(int b, int e) {
  BatchState& st = state_;
  const int od = st.obs_dim;
  for (int i = b; i < e; ++i) {
    if (st.outcome[i] == kNoOutcome) continue;
    std::copy_n(st.obs.data() + size_t(i) * od, od, st.final_obs.data() + size_t(i) * od);
    const bool full = st.outcome[i] != kArrival;
    if (full) ++st.episode[i];
    ++st.segment[i];
    reset_instance(i, full);
  }
}

}  // namespace batchnav
