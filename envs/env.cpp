// The step, in one place (BatchEnv::step_range): for each chunk of instances, in order,
//   clamp actions + integrate kinematics -> move moving obstacles -> contacts -> cast LiDAR
//   and observe -> reward terms + termination -> auto-reset.
// The observation reads the pose, the target and the last action, which the reward does not
// change, so the scan writes it while the readings are in registers.
// Each stage is a loop over the chunk, so a chunk's columns stay in cache between stages. The
// step allocates nothing (scratch arrays are on the stack, sized by the chunk), except in the
// first step after the thread budget changed, when the state's split columns move to one part
// per new thread share (BatchState::repart), and on more than 8 threads (the shares' counters;
// core/parallel.cpp).
#include "envs/env.hpp"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstring>
#include <new>
#include <sstream>
#include <stdexcept>
#include <string>

#include "core/collision.hpp"
#include "core/fastmath.hpp"
#include "core/kinematics.hpp"
#include "core/parallel.hpp"
#include "core/rng.hpp"

namespace batchnav {

namespace {

constexpr int kChunk = BatchEnv::kChunk;
static_assert(kChunk % 16 == 0, "sense_range writes min_reading in groups of 16");
// A ray-major group with fewer robots than this is cast one robot at a time instead: below it,
// the idle lanes cost more than the one-robot kernel (measured: 10, 30 and 360 rays).
constexpr int kMinRayMajor = 12;
constexpr int kMaxTargetAttempts = 10000;

inline float distance(float dx, float dy) {
  return std::sqrt(dx * dx + dy * dy);
}

// Angle in [-pi, pi] to degrees in [0, 360).
inline float rad_to_deg_0_360(float a) {
  const float d = a * (180.0f / kPi);
  return d < 0.0f ? d + 360.0f : (d >= 360.0f ? d - 360.0f : d);
}

// Difference of two angles in [0, 360) wrapped to [-180, 180).
inline float wrap_deg_180(float d) {
  return d >= 180.0f ? d - 360.0f : (d < -180.0f ? d + 360.0f : d);
}

// Python's round(): half to even (nearbyint in the default rounding mode).
inline float round_even(float v) {
  return std::nearbyint(v);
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
  impassable.assign(n, w.impassable);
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
  impassable[i] = w.impassable;
}

RewardWeights RewardColumns::get(int i) const {
  return {arrive[i],   collision[i], progress[i],       regress[i], regress_const[i], g_dis[i],
          distance[i], obstacle[i],  obstacle_gamma[i], step[i],    impassable[i]};
}

int observation_dim(const Settings& s) {
  const int n_read = s.sensor.n_rays / std::max(1, s.sensor.pool);
  return n_read * (s.zone_readings ? 2 : 1) + (s.obs_layout == "ref16" ? 6 : 4);
}

namespace {
LidarSpec noiseless(LidarSpec s) {
  s.noise_sigma = 0.0f;
  return s;
}
}  // namespace

BatchEnv::BatchEnv(const Settings& s)
    : settings_(s), world_(build_world(s)), lidar_(s.sensor), zone_lidar_(noiseless(s.sensor)) {
  validate_settings(s);
  unicycle_ = s.drive == "unicycle";
  collision_rule_ = s.collision_rule == "lidar" ? 0 : s.collision_rule == "contact" ? 1 : 2;
  ref16_ = s.obs_layout == "ref16";
  nonfinite_zero_ = s.nonfinite_action == "zero";
  zones_ = world_.zones.n_colliders() > 0;
  if (s.zone_readings && !zones_)
    throw ConfigError("obs.zone_readings = true, but world " + s.world +
                      " has no impassable zones: every zone reading would be sensor.no_return");
  n_stages_ = s.target_count;
  target_mode_ = s.target_mode == "list"   ? TargetMode::kList
                 : s.target_mode == "grid" ? TargetMode::kGrid
                                           : TargetMode::kUniform;
  reject_ = s.target_reject == "nav_bars"  ? Reject::kNavBars
            : s.target_reject == "robotis" ? Reject::kRobotis
                                           : Reject::kNone;
  if (s.target_mode == "list" && world_.goal_list.empty())
    throw ConfigError("target.mode = list needs a world with a goal list (robotis_stage4)");
  seed_ = uint64_t(s.seed);
  check_start_pose();  // cheap checks before the large allocation
  check_target_region();
  const int n_read = lidar_.n_readings();
  const int obs_dim = observation_dim(s);
  try {
    state_.resize(s.n_envs, obs_dim, n_read, int(world_.moving.size()), s.target_count,
                  s.zone_readings, rows_per_part(s.n_envs));
  } catch (const std::bad_alloc&) {
    const double floats = double(s.n_envs) * (2.0 * obs_dim + (n_read + 15) / 16 * 16 + 40 +
                                              3.0 * world_.moving.size());
    std::ostringstream os;
    os << "run.n_envs = " << s.n_envs << " with " << n_read << " readings needs about "
       << floats * 4.0 / (1 << 30) << " GiB, more than this machine can allocate";
    throw ConfigError(os.str());
  }
  rewards_.assign(s.n_envs, s.reward);
  noise_key_.assign(s.n_envs, 0);
  reset(uint64_t(s.seed));
}

MovingSpan BatchEnv::moving_of(int i) const {
  const int m = state_.n_moving;
  if (m == 0) return {};
  MovingSpan span{state_.moving_x.row(size_t(i)), state_.moving_y.row(size_t(i)),
                  world_.moving_r.data(), m};
  if (world_.moving_boxes) {
    span.angle = state_.moving_a.row(size_t(i));
    span.hx = world_.moving_hx.data();
    span.hy = world_.moving_hy.data();
  }
  return span;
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
    st.stage[i] = st.ended_stage[i] = 0;
    st.episode_end[i] = 0;
    reset_instance(i, true);
  }
  std::fill(st.final_obs.begin(), st.final_obs.end(), 0.0f);
}

std::vector<std::pair<std::string, std::string>> BatchEnv::save_state() {
  std::vector<std::pair<std::string, std::string>> out;
  state_.for_each_column(
      [&](const char* name, const auto& c) { out.emplace_back(name, column_bytes(c)); });
  return out;
}

void BatchEnv::restore_state(uint64_t seed,
                             const std::vector<std::pair<std::string, std::string>>& cols) {
  reset(seed);  // the derived per-instance keys
  state_.for_each_column([&](const char* name, auto& c) {
    for (const auto& [n, bytes] : cols)
      if (n == name) {
        if (!set_column_bytes(c, bytes))
          throw std::invalid_argument(std::string("env state column '") + name + "' has " +
                                      std::to_string(bytes.size()) + " bytes, expected " +
                                      std::to_string(c.size() * sizeof(c[0])));
        return;
      }
    throw std::invalid_argument(std::string("env state column '") + name +
                                "' is missing (a checkpoint written by an older batchnav can be "
                                "evaluated but not resumed)");
  });
}

// Full reset: start pose, t = 0, fresh scan; always a new target. Arrival passes full = false.
void BatchEnv::reset_instance(int i, bool full) {
  BatchState& st = state_;
  if (full) {
    st.x[i] = settings_.start_x;
    st.y[i] = settings_.start_y;
    st.yaw[i] = wrap_angle(settings_.start_yaw);
    fast_sincos(st.yaw[i], st.sin_yaw[i], st.cos_yaw[i]);
    st.v[i] = st.w[i] = st.wheel_l[i] = st.wheel_r[i] = 0.0f;
    st.prev_a0[i] = st.prev_a1[i] = 0.0f;
    st.time[i] = 0.0f;
    for (int j = 0; j < st.n_moving; ++j) {
      const Vec2 p = moving_position(world_.moving[j], 0.0f, settings_);
      st.moving_x[size_t(i) * st.n_moving + j] = p.x;
      st.moving_y[size_t(i) * st.n_moving + j] = p.y;
      st.moving_a[size_t(i) * st.n_moving + j] = moving_angle(world_.moving[j], 0.0f, settings_);
    }
    sense(i);
  }
  Vec2 t;
  if (n_stages_ > 0) {
    if (full)
      draw_stages(i);
    else
      ++st.stage[i];
    const size_t k = size_t(i) * size_t(n_stages_) + size_t(st.stage[i]);
    t = {st.stage_x[k], st.stage_y[k]};
  } else {
    t = draw_target(i, !full);
  }
  st.target_x[i] = t.x;
  st.target_y[i] = t.y;
  st.prev_dist[i] = distance(t.x - st.x[i], t.y - st.y[i]);
  st.step_count[i] = 0;
  st.segment_return[i] = 0.0f;
  see_target(i);
  observe(i, st.obs.data() + size_t(i) * st.obs_dim);
}

// K targets by the target rules, each at least two arrival radii from the start and from the
// earlier ones. Returns false when one found no such point in kMaxTargetAttempts tries; it is
// then the last candidate the rules accept (closer than that to another), or, if none, the last
// one drawn.
bool BatchEnv::draw_stage_set(CounterRng& rng, Vec2* pts) const {
  const float sep2 = 4.0f * settings_.arrival_radius * settings_.arrival_radius;
  const Vec2 start{settings_.start_x, settings_.start_y};
  Vec2 prev{1e9f, 1e9f};
  bool all = true;
  for (int k = 0; k < n_stages_; ++k) {
    Vec2 p{}, fallback{};
    bool acceptable = false, found = false;
    for (int attempt = 0; attempt < kMaxTargetAttempts && !found; ++attempt) {
      p = target_candidate(rng);
      if (!target_acceptable(p, false, prev)) continue;
      fallback = p, acceptable = true;
      found = (p.x - start.x) * (p.x - start.x) + (p.y - start.y) * (p.y - start.y) >= sep2;
      for (int j = 0; j < k && found; ++j)
        found = (p.x - pts[j].x) * (p.x - pts[j].x) + (p.y - pts[j].y) * (p.y - pts[j].y) >= sep2;
    }
    pts[k] = prev = found ? p : (acceptable ? fallback : p);
    all = all && found;
  }
  return all;
}

// A multi-stage episode's K targets (draw_stage_set); "nearest" orders them greedily from the
// start.
void BatchEnv::draw_stages(int i) {
  BatchState& st = state_;
  const int K = n_stages_;
  CounterRng rng(stream_key(seed_, uint64_t(i), uint64_t(RngPurpose::kTarget),
                            (uint64_t(1) << 40) + st.episode[i]));
  Vec2 pts[kMaxStages];
  draw_stage_set(rng, pts);  // the constructor checked that the rules leave room
  const Vec2 start{settings_.start_x, settings_.start_y};
  if (settings_.target_order == "nearest") {
    Vec2 at = start;
    for (int k = 0; k < K; ++k) {
      int best = k;
      float best_d = 3.4e38f;
      for (int j = k; j < K; ++j) {
        const float d =
            (pts[j].x - at.x) * (pts[j].x - at.x) + (pts[j].y - at.y) * (pts[j].y - at.y);
        if (d < best_d) best_d = d, best = j;
      }
      std::swap(pts[k], pts[best]);
      at = pts[k];
    }
  }
  for (int k = 0; k < K; ++k) {
    st.stage_x[size_t(i) * K + k] = pts[k].x;
    st.stage_y[size_t(i) * K + k] = pts[k].y;
  }
  st.stage[i] = 0;
}

// The target as the observation sees it: exact, or with the detector's Gaussian error drawn
// afresh for each scan (target.noise).
void BatchEnv::see_target(int i) {
  BatchState& st = state_;
  const float sigma = settings_.target_noise;
  if (sigma == 0.0f) {
    st.seen_x[i] = st.target_x[i];
    st.seen_y[i] = st.target_y[i];
    return;
  }
  CounterRng rng(stream_key(seed_, uint64_t(i), uint64_t(RngPurpose::kDetector), st.segment[i]),
                 st.rng_counter[i] * 2u);
  const float u1 = (float(rng.next_u64() >> 40) + 0.5f) * 0x1.0p-24f;
  const float u2 = float(rng.next_u64() >> 40) * 0x1.0p-24f;
  const float rad = sigma * std::sqrt(-2.0f * std::log(u1));
  st.seen_x[i] = st.target_x[i] + rad * std::cos(2.0f * kPi * u2);
  st.seen_y[i] = st.target_y[i] + rad * std::sin(2.0f * kPi * u2);
}

Vec2 BatchEnv::draw_target(int i, bool respawn) {
  BatchState& st = state_;
  const bool first = st.episode[i] == 0 && st.segment[i] == 0;
  if (first && world_.has_first_goal && target_mode_ != TargetMode::kUniform) {
    st.target_index[i] = 0;
    return world_.first_goal;
  }
  CounterRng rng(stream_key(seed_, uint64_t(i), uint64_t(RngPurpose::kTarget), st.segment[i]));
  if (target_mode_ == TargetMode::kList) {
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
  const Vec2 prev{st.target_x[i], st.target_y[i]};
  Vec2 p{};
  for (int attempt = 0; attempt < kMaxTargetAttempts; ++attempt) {
    p = target_candidate(rng);
    if (target_acceptable(p, respawn, prev)) return p;
  }
  return p;  // the region rejects nearly everything; the constructor checks that it does not
}

Vec2 BatchEnv::target_candidate(CounterRng& rng) const {
  const Settings& s = settings_;
  if (target_mode_ == TargetMode::kGrid) {
    // Grid points inside the region only (floor, with a little slack for decimal steps).
    const int nx = int(std::floor((s.target_x_max - s.target_x_min) / s.target_grid + 1e-4f)) + 1;
    const int ny = int(std::floor((s.target_y_max - s.target_y_min) / s.target_grid + 1e-4f)) + 1;
    return {s.target_x_min + s.target_grid * float(rng.below(uint32_t(nx))),
            s.target_y_min + s.target_grid * float(rng.below(uint32_t(ny)))};
  }
  return {rng.uniform(s.target_x_min, s.target_x_max), rng.uniform(s.target_y_min, s.target_y_max)};
}

// Rejection zones (docs/ENVS.md): NAV's bar boxes, the ROBOTIS 0.4 m boxes around obstacles and
// the origin plus "not within 1 m in both x and y of the previous goal", and target.clearance.
bool BatchEnv::target_acceptable(Vec2 p, bool respawn, Vec2 prev) const {
  if (reject_ == Reject::kNavBars && in_nav_bar_box(p.x, p.y, respawn)) return false;
  if (reject_ == Reject::kRobotis) {
    // RML compares decimal grid values in double; 1e-4 absorbs the float grid's rounding so
    // that a point exactly 0.4 from a centre is rejected as there.
    constexpr float kBox = 0.4f + 1e-4f;
    for (const Vec2& c : world_.exclusion)
      if (std::fabs(p.x - c.x) <= kBox && std::fabs(p.y - c.y) <= kBox) return false;
    if (std::fabs(p.x - prev.x) < 1.0f - 1e-4f && std::fabs(p.y - prev.y) < 1.0f - 1e-4f)
      return false;
  }
  const float c = settings_.target_clearance;
  if (zones_ && circle_hits_map(world_.zones, p.x, p.y, std::max(c, settings_.radius)))
    return false;  // no target in (or at the edge of) an impassable zone
  return !(c > 0.0f && world_.map.squared_distance_to_nearest(p.x, p.y) < c * c);
}

// Fails early, with the keys to change, when the target rules leave (almost) nowhere to go.
void BatchEnv::check_target_region() const {
  if (target_mode_ == TargetMode::kList) return;
  if (n_stages_ > 0) {  // K separated targets, for a few episodes' worth of draws
    CounterRng rng(stream_key(seed_, uint64_t(RngPurpose::kTarget), 0x57a6e5));
    Vec2 pts[kMaxStages];
    for (int e = 0; e < 8; ++e)
      if (!draw_stage_set(rng, pts)) {
        const Settings& s = settings_;
        std::ostringstream os;
        os << "target.count = " << s.target_count << " targets, each at least 2 x "
           << "env.arrival_radius = " << 2.0f * s.arrival_radius
           << " m from the start and from each other, do not fit in the region target.x_min..x_max "
           << "= " << s.target_x_min << ".." << s.target_x_max
           << ", target.y_min..y_max = " << s.target_y_min << ".." << s.target_y_max
           << " (with target.reject = " << s.target_reject
           << ", target.clearance = " << s.target_clearance << " and the impassable zones)";
        throw ConfigError(os.str());
      }
  }
  // Draw a chain of targets as the episodes will (each after the previous, first and respawn
  // rules alternating); fail if one cannot be found in as many tries as a real draw gets.
  CounterRng rng(stream_key(seed_, uint64_t(RngPurpose::kTarget), 0xc0ffee));
  Vec2 prev{1e9f, 1e9f};
  for (int k = 0; k < 64; ++k) {
    bool found = false;
    for (int attempt = 0; attempt < kMaxTargetAttempts && !found; ++attempt) {
      const Vec2 p = target_candidate(rng);
      if (target_acceptable(p, k % 2 == 1, prev)) prev = p, found = true;
    }
    if (found) continue;
    const Settings& s = settings_;
    std::ostringstream os;
    os << "no target can be drawn: the region target.x_min..x_max = " << s.target_x_min << ".."
       << s.target_x_max << ", target.y_min..y_max = " << s.target_y_min << ".." << s.target_y_max
       << " with target.reject = " << s.target_reject
       << " and target.clearance = " << s.target_clearance << " rejects every point tried";
    throw ConfigError(os.str());
  }
}

// The start pose must leave the robot free: not inside or touching a collider.
void BatchEnv::check_start_pose() const {
  const Settings& s = settings_;
  if (circle_hits_map(world_.map, s.start_x, s.start_y, s.radius)) {
    std::ostringstream os;
    os << "start.x, start.y = (" << s.start_x << ", " << s.start_y
       << ") puts the robot (robot.radius = " << s.radius << ") inside a collider of world "
       << s.world;
    throw ConfigError(os.str());
  }
  if (zones_ && circle_hits_map(world_.zones, s.start_x, s.start_y, s.radius)) {
    std::ostringstream os;
    os << "start.x, start.y = (" << s.start_x << ", " << s.start_y
       << ") puts the robot (robot.radius = " << s.radius << ") inside an impassable zone of world "
       << s.world;
    throw ConfigError(os.str());
  }
}

void BatchEnv::sense(int i) {
  BatchState& st = state_;
  alignas(64) float dist[kMaxRays];
  const float ox = st.x[i] + settings_.sensor.offset_x * st.cos_yaw[i];
  const float oy = st.y[i] + settings_.sensor.offset_x * st.sin_yaw[i];
  lidar_.cast(world_.map, moving_of(i), ox, oy, st.cos_yaw[i], st.sin_yaw[i], dist);
  const uint32_t word = uint32_t(mix64(noise_key_[i] ^ st.rng_counter[i]));
  ++st.rng_counter[i];
  lidar_.to_readings_padded(dist, word, st.ranges.row(size_t(i)));
  if (st.zone_rows) sense_zones(i);
}

void BatchEnv::sense_zones(int i) {
  BatchState& st = state_;
  alignas(64) float dist[kMaxRays];
  const float ox = st.x[i] + settings_.sensor.offset_x * st.cos_yaw[i];
  const float oy = st.y[i] + settings_.sensor.offset_x * st.sin_yaw[i];
  zone_lidar_.cast(world_.zones, {}, ox, oy, st.cos_yaw[i], st.sin_yaw[i], dist);
  zone_lidar_.to_readings_padded(dist, 0u, st.zone_ranges.row(size_t(i)));
}

// The non-range features of one observation (ref16: 6, dra14: 4). Branch-free so that
// observe_range vectorises it across robots.
template <bool ref16, bool round_angles>
inline void observation_features(float inv_norm, float x, float y, float yaw, float tx, float ty,
                                 float a0, float a1, float v, float w, float& f0, float& f1,
                                 float& f2, float& f3, float& f4, float& f5) {
  float dx = tx - x, dy = ty - y;
  const float d = distance(dx, dy);
  if constexpr (ref16) {
    // NAV PPO (spec section 3): previous action, d / D, yaw / 360, world-frame bearing / 360,
    // (yaw - bearing) wrapped to [-180, 180) / 180.
    float yaw_deg = rad_to_deg_0_360(yaw);
    if constexpr (round_angles) {
      yaw_deg = round_even(yaw_deg);
      yaw_deg = yaw_deg >= 360.0f ? yaw_deg - 360.0f : yaw_deg;
      dx = round_even(dx * 10.0f) / 10.0f;
      dy = round_even(dy * 10.0f) / 10.0f;
    }
    const float bearing = rad_to_deg_0_360(fast_atan2(dy, dx));
    f0 = a0;
    f1 = a1;
    f2 = d * inv_norm;
    f3 = yaw_deg * (1.0f / 360.0f);
    f4 = bearing * (1.0f / 360.0f);
    f5 = wrap_deg_180(yaw_deg - bearing) * (1.0f / 180.0f);
  } else {
    // Seed 002 / DRA (14-D for 10 rays): previous v and w, heading to the target relative to
    // the robot in [-pi, pi), distance in m.
    // The distance is scaled by 1 / obs.dra_distance_norm (1 by default: metres).
    float heading = wrap_angle(fast_atan2(dy, dx) - yaw);
    float dist = d;
    if constexpr (round_angles) {
      heading = round_even(heading * 1000.0f) / 1000.0f;
      dist = round_even(dist * 100.0f) / 100.0f;
    }
    f0 = v;
    f1 = w;
    f2 = heading;
    f3 = dist * inv_norm;
    f4 = f5 = 0.0f;
  }
}

namespace {

// Features of robots b..e into f[j][i - b], vectorised across robots.
template <bool ref16, bool round_angles>
void features_range(const BatchState& st, float inv_norm, int b, int e, int part,
                    float (*f)[kChunk]) {
  const float* __restrict x = st.x.part_data(part);
  const float* __restrict y = st.y.part_data(part);
  const float* __restrict yaw = st.yaw.part_data(part);
  const float* __restrict tx = st.seen_x.part_data(part);
  const float* __restrict ty = st.seen_y.part_data(part);
  const float* __restrict a0 = st.prev_a0.part_data(part);
  const float* __restrict a1 = st.prev_a1.part_data(part);
  const float* __restrict v = st.v.part_data(part);
  const float* __restrict w = st.w.part_data(part);
  float* __restrict f0 = f[0];
  float* __restrict f1 = f[1];
  float* __restrict f2 = f[2];
  float* __restrict f3 = f[3];
  float* __restrict f4 = f[4];
  float* __restrict f5 = f[5];
#pragma omp simd
  for (int i = b; i < e; ++i) {
    const int k = i - b;
    observation_features<ref16, round_angles>(inv_norm, x[i], y[i], yaw[i], tx[i], ty[i], a0[i],
                                              a1[i], v[i], w[i], f0[k], f1[k], f2[k], f3[k], f4[k],
                                              f5[k]);
  }
}

}  // namespace

// The observation features of robots b..e (all in part `part`) into f[j][i - b] (vectorised
// across robots).
void BatchEnv::features_block(int b, int e, int part, float (*f)[kChunk]) const {
  const float inv_norm = 1.0f / (ref16_ ? settings_.distance_norm : settings_.dra_distance_norm);
  const bool round = settings_.round_angles;
  if (ref16_)
    round ? features_range<true, true>(state_, inv_norm, b, e, part, f)
          : features_range<true, false>(state_, inv_norm, b, e, part, f);
  else
    round ? features_range<false, true>(state_, inv_norm, b, e, part, f)
          : features_range<false, false>(state_, inv_norm, b, e, part, f);
}

// Scans of robots b..e, and min_reading[i - b], the smallest reading of each (the lidar rule;
// min_reading holds kChunk floats, and a short group's padding lanes write past e - b).
// On small static maps, 16 robots at a time ray-major (Lidar::cast_ray_major), which also
// writes their observations; elsewhere, and for a last group too small to fill the lanes
// (kMinRayMajor), one robot at a time. Both give the same bits
// (EnvRayMajor.SameBitsAsOneRobotAtATime). Returns the end of the robots whose observations are
// written.
int BatchEnv::sense_range(int b, int e, int part, float* min_reading) {
  assert(e - b <= kChunk);
  BatchState& st = state_;
  const int stride = st.ranges_stride;
  auto one_by_one = [&](int from) {
    for (int i = from; i < e; ++i) {
      sense(i);
      const float* r = st.ranges_of(i);  // padded with no_return, which is >= c_o
      float m = r[0];
      for (int k = 1; k < stride; ++k) m = min_val(m, r[k]);
      min_reading[i - b] = m;
    }
  };
  const int tail = (e - b) % 16;
  const int e_rm = tail > 0 && tail < kMinRayMajor ? e - tail : e;
  if (e_rm == b || !lidar_.casts_rays(world_.map, moving_of(b))) {
    one_by_one(b);
    return b;
  }
  const int n_read = lidar_.n_readings(), od = st.obs_dim, m = e_rm - b;
  const float off = settings_.sensor.offset_x, none = settings_.sensor.no_return;
  const float scale = ref16_ ? 1.0f / settings_.range_norm : 1.0f;
  // The observation rows are written here too unless zone readings sit between the readings
  // and the features (they come one robot at a time).
  const bool observe_here = !st.zone_rows;
  const int nf = od - n_read;
  // The chunk's sensor origins and noise words (one scan each), then, for the observation, the
  // detected targets (their draw follows the scan's counter) and the features.
  alignas(64) float ox[kChunk + 16], oy[kChunk + 16], cs16[kChunk + 16], sn16[kChunk + 16];
  alignas(64) uint32_t words[kChunk + 16];
  std::copy_n(st.cos_yaw.part_data(part) + b, m, cs16);
  std::copy_n(st.sin_yaw.part_data(part) + b, m, sn16);
  {
    const float* __restrict x = st.x.part_data(part) + b;
    const float* __restrict y = st.y.part_data(part) + b;
    const float* __restrict cs = st.cos_yaw.part_data(part) + b;
    const float* __restrict sn = st.sin_yaw.part_data(part) + b;
    const uint64_t* __restrict key = noise_key_.data() + b;
    uint64_t* __restrict counter = st.rng_counter.part_data(part) + b;
#pragma omp simd
    for (int k = 0; k < m; ++k) {
      ox[k] = x[k] + off * cs[k];
      oy[k] = y[k] + off * sn[k];
      words[k] = uint32_t(mix64(key[k] ^ counter[k]));
      counter[k] += 1;
    }
  }
  float f[6][kChunk];
  if (observe_here) {
    if (settings_.target_noise > 0.0f)
      for (int i = b; i < e_rm; ++i) see_target(i);
    features_block(b, e_rm, part, f);
  }
  // One tile holds a robot's readings and features (ref16 and dra14 with 10 readings): one
  // transpose gives both rows, the readings scaled for the observation.
  const bool one_tile = observe_here && stride == 16 && od <= 16;
  alignas(64) float dist[16 * kMaxRays];
  alignas(64) float cols[16 * (kMaxRays + 16)];
  for (int i0 = b; i0 < e_rm; i0 += 16) {
    const int k0 = i0 - b, count = std::min(16, e_rm - i0);
    for (int k = count; k < 16; ++k) {  // a short group repeats its last robot
      const int last = k0 + count - 1;
      ox[k0 + k] = ox[last], oy[k0 + k] = oy[last], cs16[k0 + k] = cs16[last];
      sn16[k0 + k] = sn16[last], words[k0 + k] = words[last];
      for (int j = 0; j < nf && observe_here; ++j) f[j][k0 + k] = f[j][last];
    }
    lidar_.cast_ray_major(world_.map, ox + k0, oy + k0, cs16 + k0, sn16 + k0, dist);
    lidar_.readings_ray_major(dist, words + k0, cols);
    float mn[16];
#pragma omp simd
    for (int g = 0; g < 16; ++g) mn[g] = cols[g];
    for (int j = 1; j < n_read; ++j)
#pragma omp simd
      for (int g = 0; g < 16; ++g) mn[g] = min_val(mn[g], cols[16 * j + g]);
    // All 16, a short group's extra lanes past e - b but inside min_reading's kChunk floats: a
    // fixed-size copy, where a loop of `count` would become a slow `rep movs`.
    std::memcpy(min_reading + k0, mn, sizeof mn);
    float* ranges = st.ranges.part_data(part) + size_t(i0) * stride;
    float* obs = st.obs.data() + size_t(i0) * od;
    if (one_tile) {
      for (int j = 0; j < nf; ++j) std::copy_n(&f[j][k0], 16, cols + 16 * (n_read + j));
      std::fill(cols + 16 * od, cols + 256, 0.0f);
      tile_rows(cols, n_read, none, scale, od, count, ranges, obs);
    } else {
      std::fill(cols + 16 * n_read, cols + 16 * stride, none);
      transpose_to_rows(cols, stride, count, ranges, stride);
      if (observe_here) {
        for (int j = 0; j < 16 * n_read; ++j) cols[j] *= scale;
        for (int j = 0; j < nf; ++j) std::copy_n(&f[j][k0], 16, cols + 16 * (n_read + j));
        transpose_to_rows(cols, od, count, obs, od);
      }
    }
    if (st.zone_rows)
      for (int k = 0; k < count; ++k) sense_zones(i0 + k);
  }
  one_by_one(e_rm);
  return observe_here ? e_rm : b;
}

void BatchEnv::observe(int i, float* out) const {
  const BatchState& st = state_;
  const float* r = st.ranges_of(i);
  const int n = st.n_readings;
  const float scale = ref16_ ? 1.0f / settings_.range_norm : 1.0f;
  for (int k = 0; k < n; ++k) out[k] = r[k] * scale;
  int nf = n;  // where the features start
  if (st.zone_rows) {
    const float* z = st.zone_ranges.row(size_t(i));
    for (int k = 0; k < n; ++k) out[n + k] = z[k] * scale;
    nf = 2 * n;
  }
  float f[6][kChunk];
  features_block(i, i + 1, st.part_of(i), f);
  for (int j = 0; j < st.obs_dim - nf; ++j) out[nf + j] = f[j][0];
}

void BatchEnv::observe_range(int b, int e, int part) {
  BatchState& st = state_;
  const int n = st.n_readings, od = st.obs_dim, n_rows = st.zone_rows ? 2 * n : n;
  const int nf = od - n_rows;
  const float scale = ref16_ ? 1.0f / settings_.range_norm : 1.0f;
  // When the padded readings row fits in the observation row (ref16 with 10 or 30 rays), copy it
  // whole: the features written next overwrite the padding.
  const int width = !st.zone_rows && st.ranges_stride <= od ? st.ranges_stride : n;
  const float* ranges = st.ranges.part_data(part);
  for (int i = b; i < e; ++i) {
    const float* r = ranges + size_t(i) * st.ranges_stride;
    float* o = st.obs.data() + size_t(i) * od;
#pragma omp simd
    for (int k = 0; k < width; ++k) o[k] = r[k] * scale;
    if (st.zone_rows) {
      const float* z = st.zone_ranges.row(size_t(i));
      for (int k = 0; k < n; ++k) o[n + k] = z[k] * scale;
    }
  }
  if (settings_.target_noise > 0.0f)
    for (int i = b; i < e; ++i) see_target(i);
  float f[6][kChunk];
  features_block(b, e, part, f);
  // The features into their rows (a fixed count, so the copies unroll).
  float* feat = st.obs.data() + size_t(b) * od + n_rows;
  if (nf == 6)
    for (int k = 0; k < e - b; ++k)
      for (int j = 0; j < 6; ++j) feat[size_t(k) * od + j] = f[j][k];
  else
    for (int k = 0; k < e - b; ++k)
      for (int j = 0; j < 4; ++j) feat[size_t(k) * od + j] = f[j][k];
}

void BatchEnv::step(std::span<const float> actions) {
  const size_t want = size_t(state_.n) * kActDim;
  if (actions.size() != want)
    throw std::invalid_argument("step: got " + std::to_string(actions.size()) +
                                " action values, expected n_envs x 2 = " + std::to_string(want));
  step_all(actions.data(), actions.data() == state_.action.data() ? nullptr : actions.data());
}

void BatchEnv::check_actions(const float* a) const {
  if (nonfinite_zero_) return;
  const size_t count = size_t(state_.n) * kActDim;
  // A float is NaN or infinite when its exponent bits are all ones: a branch-free OR over the
  // block (vectorised), then a search only when something was found.
  uint32_t any = 0;
#pragma omp simd reduction(| : any)
  for (size_t k = 0; k < count; ++k) {
    uint32_t bits;
    std::memcpy(&bits, a + k, sizeof bits);
    any |= uint32_t((bits & 0x7f800000u) == 0x7f800000u);
  }
  if (!any) return;
  for (size_t k = 0; k < count; ++k)
    if (!std::isfinite(a[k]))
      throw std::invalid_argument(
          "step: action[" + std::to_string(k / kActDim) + "][" + std::to_string(k % kActDim) +
          "] = " + std::to_string(a[k]) +
          " is not finite (set env.nonfinite_action=zero to treat it as 0)");
}

// A robot step costs 20-40 ns per 16 rays: each thread gets at least 5-10 us of work, against
// about 1 us to start and join a thread.
int BatchEnv::min_per_thread() const {
  return std::max(8, 4096 / lidar_.padded());
}

int BatchEnv::threads_for_step() const {
  return parallel_threads(state_.n, grain_for(state_.n), min_per_thread());
}

// Chunks of up to kChunk (128) robots; smaller ones when that is what it takes to give every thread
// work. Every robot's result is the same whatever chunk it lands in (no cross-robot state,
// no FMA contraction), so the chunk size changes speed only.
int BatchEnv::grain_for(int n) const {
  const int threads = std::clamp(n / min_per_thread(), 1, thread_budget());
  return std::clamp((n / (2 * threads) + 15) / 16 * 16, 16, kChunk);
}

// One part of the split columns per thread share of the step (n: one part).
int BatchEnv::rows_per_part(int n) const {
  const int g = grain_for(n);
  const int threads = parallel_threads(n, g, min_per_thread());
  return threads <= 1 ? n : share_chunks((n + g - 1) / g, threads) * g;
}

void BatchEnv::step() {
  step_all(state_.action.data(), nullptr);
}

void BatchEnv::step_all(const float* checked, const float* actions) {
  const int n = state_.n, grain = grain_for(n), rows = std::max(1, rows_per_part(n));
  auto chunk = [this, actions, rows](int b, int e) {
    if (probe_) probe_(probe_ctx_, b, e, false);
    step_range(b, e, b / rows, actions);
    if (probe_) probe_(probe_ctx_, b, e, true);
  };
  // The actions are checked before anything changes, so a rejected step changes nothing.
  if (rows != state_.part_rows) {
    // The first step after a new thread budget: check, then move the split columns to one part
    // per new thread share, then step.
    check_actions(checked);
    state_.repart(rows);
    parallel_for_chunks(n, grain, chunk, min_per_thread());
    return;
  }
  // Otherwise the check runs inside the parallel step, on the first thread to start, while the
  // others are still starting up; no robot moves before it has passed.
  parallel_for_chunks_after([this, checked] { check_actions(checked); }, n, grain, chunk,
                            min_per_thread());
}

void BatchEnv::step_range(int b, int e, int part, const float* actions) {
  float px[kChunk], py[kChunk], min_reading[kChunk];
  uint8_t contact[kChunk], zone[kChunk];
  if (actions)
    std::copy(actions + size_t(b) * kActDim, actions + size_t(e) * kActDim,
              state_.action.data() + size_t(b) * kActDim);
  move_robots(b, e, part, px, py);
  move_obstacles(b, e, part);
  resolve_contacts(b, e, part, px, py, contact, zone);
  // The observation reads the pose, the target and the last action, none of which the reward
  // changes: the ray-major scan writes it straight away.
  const int observed = sense_range(b, e, part, min_reading);
  evaluate(b, e, part, contact, zone, min_reading);
  if (observed < e) observe_range(observed, e, part);
  auto_reset(b, e, part);
}

// Clamps each action to a0 in [0, 1], a1 in [-1, 1] (non-finite -> 0 in "zero" mode; "error"
// mode rejected them before the step), maps it to (v, w) and integrates the motion model.
// px, py keep the previous position.
void BatchEnv::move_robots(int b, int e, int part, float* px, float* py) {
  BatchState& st = state_;
  const Settings& s = settings_;
  const float dt = s.dt / float(s.substeps), v_max = s.v_max, w_max = s.w_max;
  const int substeps = s.substeps;
  const float* act = st.action.data();
  if (unicycle_ && substeps == 1) {
    float a0s[kChunk], a1s[kChunk];  // de-interleaved so the vector loop needs no gathers
    for (int i = b; i < e; ++i) {
      a0s[i - b] = act[2 * i];
      a1s[i - b] = act[2 * i + 1];
    }
    float* __restrict x = st.x.part_data(part);
    float* __restrict y = st.y.part_data(part);
    float* __restrict yaw = st.yaw.part_data(part);
    float* __restrict cy = st.cos_yaw.part_data(part);
    float* __restrict sy = st.sin_yaw.part_data(part);
    float* __restrict pa0 = st.prev_a0.part_data(part);
    float* __restrict pa1 = st.prev_a1.part_data(part);
    float* __restrict vv = st.v.part_data(part);
    float* __restrict ww = st.w.part_data(part);
    float* __restrict time = st.time.part_data(part);
    const float dt_full = s.dt;
#pragma omp simd
    for (int i = b; i < e; ++i) {
      float a0 = a0s[i - b], a1 = a1s[i - b];
      a0 = std::isfinite(a0) ? clamp_val(a0, 0.0f, 1.0f) : 0.0f;
      a1 = std::isfinite(a1) ? clamp_val(a1, -1.0f, 1.0f) : 0.0f;
      pa0[i] = a0;
      pa1[i] = a1;
      const float v = a0 * v_max, w = a1 * w_max;
      px[i - b] = x[i];
      py[i - b] = y[i];
      PoseCS p{x[i], y[i], yaw[i], cy[i], sy[i]};
      integrate_unicycle(p, v, w, dt);
      x[i] = p.x;
      y[i] = p.y;
      yaw[i] = p.yaw;
      cy[i] = p.cos_yaw;
      sy[i] = p.sin_yaw;
      vv[i] = v;
      ww[i] = w;
      time[i] += dt_full;
    }
    return;
  }
  float* x = st.x.part_data(part);
  float* y = st.y.part_data(part);
  float* yaw = st.yaw.part_data(part);
  float* cy = st.cos_yaw.part_data(part);
  float* sy = st.sin_yaw.part_data(part);
  float* wl = st.wheel_l.part_data(part);
  float* wr = st.wheel_r.part_data(part);
  float* vv = st.v.part_data(part);
  float* ww = st.w.part_data(part);
  float* pa0 = st.prev_a0.part_data(part);
  float* pa1 = st.prev_a1.part_data(part);
  float* time = st.time.part_data(part);
  for (int i = b; i < e; ++i) {
    float a0 = act[2 * i], a1 = act[2 * i + 1];
    a0 = std::isfinite(a0) ? clamp_val(a0, 0.0f, 1.0f) : 0.0f;
    a1 = std::isfinite(a1) ? clamp_val(a1, -1.0f, 1.0f) : 0.0f;
    pa0[i] = a0;
    pa1[i] = a1;
    px[i - b] = x[i];
    py[i - b] = y[i];
    PoseCS p{x[i], y[i], yaw[i], cy[i], sy[i]};
    for (int k = 0; k < substeps; ++k) {
      float v = a0 * v_max, w = a1 * w_max;
      if (!unicycle_) diff_drive_wheels(s.wheels, a0 * v_max, a1 * w_max, dt, wl[i], wr[i], v, w);
      integrate_unicycle(p, v, w, dt);
      vv[i] = v;
      ww[i] = w;
    }
    x[i] = p.x;
    y[i] = p.y;
    yaw[i] = p.yaw;
    cy[i] = p.cos_yaw;
    sy[i] = p.sin_yaw;
    time[i] += s.dt;
  }
}

void BatchEnv::move_obstacles(int b, int e, int part) {
  BatchState& st = state_;
  const int m = st.n_moving;
  if (m == 0) return;
  const float* time = st.time.part_data(part);
  float* mx = st.moving_x.part_data(part);
  float* my = st.moving_y.part_data(part);
  float* ma = st.moving_a.part_data(part);
  for (int i = b; i < e; ++i)
    for (int j = 0; j < m; ++j) {
      const Vec2 p = moving_position(world_.moving[j], time[i], settings_);
      mx[size_t(i) * m + j] = p.x;
      my[size_t(i) * m + j] = p.y;
      ma[size_t(i) * m + j] = moving_angle(world_.moving[j], time[i], settings_);
    }
}

// Exact robot-disc overlap, one collider at a time over the chunk's robots (vectorised). Under
// the lidar rule a contact does not end the episode: the robot is held at its previous
// position, as Gazebo's physics blocks a robot whose rays missed the obstacle.
void BatchEnv::resolve_contacts(int b, int e, int part, const float* px, const float* py,
                                uint8_t* contact, uint8_t* zone) {
  BatchState& st = state_;
  const float r = settings_.radius;
  float* x = st.x.part_data(part);
  float* y = st.y.part_data(part);
  const int m = e - b;
  const Map& map = world_.map;
  circles_hit_map(map, x + b, y + b, m, r, contact);
  if (st.n_moving > 0)
    for (int i = 0; i < m; ++i)
      contact[i] |= circle_hits_moving(moving_of(b + i), x[b + i], y[b + i], r);
  // A step longer than the radius could jump a thin wall: test points along the way as well.
  const float step_len = settings_.v_max * settings_.dt;
  if (step_len > r) {
    const int k = int(std::ceil(step_len / r));
    for (int i = 0; i < m; ++i)
      for (int j = 1; j < k && !contact[i]; ++j) {
        const float f = float(j) / float(k);
        const float qx = px[i] + f * (x[b + i] - px[i]), qy = py[i] + f * (y[b + i] - py[i]);
        contact[i] =
            circle_hits_map(map, qx, qy, r) || circle_hits_moving(moving_of(b + i), qx, qy, r);
      }
  }
  if (collision_rule_ == 0) {
#pragma omp simd
    for (int i = 0; i < m; ++i) {
      x[b + i] = contact[i] ? px[i] : x[b + i];
      y[b + i] = contact[i] ? py[i] : y[b + i];
    }
  }
  // Impassable zones: the robot disc overlapping one at the end of the step, or on the way
  // there (the same points along a long step as for the colliders).
  for (int i = 0; i < m; ++i) zone[i] = 0;
  if (!zones_) return;
  const int k = step_len > r ? int(std::ceil(step_len / r)) : 1;
  for (int i = 0; i < m; ++i) {
    const float ex = x[b + i], ey = y[b + i];
    zone[i] = circle_hits_map(world_.zones, ex, ey, r);
    for (int j = 1; j < k && !zone[i]; ++j) {
      const float f = float(j) / float(k);
      zone[i] =
          circle_hits_map(world_.zones, px[i] + f * (ex - px[i]), py[i] + f * (ey - py[i]), r);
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
  const MovingSpan mv = moving_of(i);
  for (int j = 0; j < mv.n; ++j) add(squared_distance_to_moving(mv, j, x, y));
  return sum;
}

// Reward terms (settings.hpp lists them with their sources) and termination, vectorised
// across the chunk's robots.
void BatchEnv::evaluate(int b, int e, int part, const uint8_t* contact, const uint8_t* zone,
                        const float* min_reading) {
  BatchState& st = state_;
  const Settings& s = settings_;
  const RewardColumns& rc = rewards_;
  const float c_o = s.collision_range, c_d = s.arrival_radius;
  float lidar_hit_f[kChunk], obstacle_sum[kChunk], contact_f[kChunk], zone_f[kChunk];
  const int m = e - b;
#pragma omp simd
  for (int k = 0; k < m; ++k) {
    contact_f[k] = contact[k] ? 1.0f : 0.0f;
    zone_f[k] = zone[k] ? 1.0f : 0.0f;
  }
  // The lidar rule: any reading below c_o.
#pragma omp simd
  for (int k = 0; k < m; ++k) lidar_hit_f[k] = min_reading[k] < c_o ? 1.0f : 0.0f;
  // The obstacle term (seed 003) only where its weight is set: a sum over every collider.
  const float* w_obs = rc.obstacle.data() + b;
  int any_obstacle = 0;
#pragma omp simd reduction(| : any_obstacle)
  for (int k = 0; k < m; ++k) any_obstacle |= w_obs[k] != 0.0f;
  for (int k = 0; k < m; ++k) obstacle_sum[k] = 0.0f;
  if (any_obstacle)
    for (int i = b; i < e; ++i)
      if (rc.obstacle[i] != 0.0f)
        obstacle_sum[i - b] = obstacle_penalty_sum(i, rc.obstacle_gamma[i]);
  const int rule = collision_rule_, max_steps = s.max_steps;
  const bool exclusive = s.reward_exclusive;
  const float* __restrict tx = st.target_x.part_data(part);
  const float* __restrict ty = st.target_y.part_data(part);
  const float* __restrict x = st.x.part_data(part);
  const float* __restrict y = st.y.part_data(part);
  const float* __restrict wa = rc.arrive.data();
  const float* __restrict wc = rc.collision.data();
  const float* __restrict wp = rc.progress.data();
  const float* __restrict wr = rc.regress.data();
  const float* __restrict wrc = rc.regress_const.data();
  const float* __restrict wg = rc.g_dis.data();
  const float* __restrict wd = rc.distance.data();
  const float* __restrict ws = rc.step.data();
  const float* __restrict wo = rc.obstacle.data();
  const float* __restrict wi = rc.impassable.data();
  float* __restrict prev = st.prev_dist.part_data(part);
  float* __restrict rew = st.reward.data();
  float* __restrict ret = st.segment_return.part_data(part);
  int32_t* __restrict steps_col = st.step_count.part_data(part);
  int32_t code[kChunk];  // outcome, narrowed to the uint8 columns after the vector loop
#pragma omp simd
  for (int i = b; i < e; ++i) {
    // Every load is unconditional so that the loop if-converts and vectorises.
    const float w_arrive = wa[i], w_collision = wc[i], w_progress = wp[i];
    const float w_regress = wr[i], w_regress_const = wrc[i], w_gdis = wg[i];
    const float w_distance = wd[i], w_step = ws[i], w_obstacle = wo[i], w_zone = wi[i];
    const float d = distance(tx[i] - x[i], ty[i] - y[i]);
    const float dd = prev[i] - d;
    const bool lidar_hit = lidar_hit_f[i - b] != 0.0f;
    const bool touch = contact_f[i - b] != 0.0f;
    const bool in_zone = zone_f[i - b] != 0.0f;
    const bool arrived = d <= c_d;
    const bool collided = (rule != 1 && lidar_hit) | (rule != 0 && touch);
    const bool closer = dd > 0.0f;
    const float shaping = (closer ? w_progress * dd : w_regress * dd + w_regress_const) +
                          (closer ? w_gdis : -w_gdis) - w_distance * d + w_step -
                          w_obstacle * obstacle_sum[i - b];
    const float r_arrive = arrived ? w_arrive : 0.0f;
    const float r_collide = collided ? w_collision : 0.0f;
    const float r_zone = in_zone ? w_zone : 0.0f;
    const float exclusive_reward =
        arrived ? w_arrive : (collided ? w_collision : (in_zone ? w_zone : shaping));
    const float reward = exclusive ? exclusive_reward : shaping + r_arrive + r_collide + r_zone;
    rew[i] = reward;
    ret[i] += reward;
    prev[i] = d;
    const int32_t steps = steps_col[i] + 1;
    steps_col[i] = steps;
    code[i - b] = arrived    ? int32_t(kArrival)
                  : collided ? int32_t(kCollision)
                  : in_zone  ? int32_t(kImpassable)
                             : (steps >= max_steps ? int32_t(kTimeout) : 0);
  }
  uint8_t* __restrict outcome = st.outcome.data();
  uint8_t* __restrict terminated = st.terminated.data();
  uint8_t* __restrict truncated = st.truncated.data();
  for (int i = b; i < e; ++i) {
    const int32_t c = code[i - b];
    outcome[i] = uint8_t(c);
    terminated[i] = c == kArrival || c == kCollision || c == kImpassable;
    truncated[i] = c == kTimeout;
  }
}

void BatchEnv::auto_reset(int b, int e, int part) {
  BatchState& st = state_;
  uint8_t* episode_end = st.episode_end.part_data(part);
  std::fill(episode_end + b, episode_end + e, uint8_t(0));
  // Most steps end few segments: 8 outcomes at a time, and only a group with one looks closer.
  const uint8_t* outcome = st.outcome.data();
  for (int g = b; g < e; g += 8) {
    const int g_end = std::min(e, g + 8);
    if (g_end - g == 8) {
      uint64_t word;
      std::memcpy(&word, outcome + g, sizeof word);
      if (word == 0) continue;
    }
    for (int i = g; i < g_end; ++i)
      if (outcome[i] != kNoOutcome) end_segment(i);
  }
}

// The segment of robot i ended in this step (st.outcome[i]): keep its final observation, then
// reset it (back to the start on a full reset, else a new target from where it is).
void BatchEnv::end_segment(int i) {
  BatchState& st = state_;
  const int od = st.obs_dim;
  std::copy_n(st.obs.data() + size_t(i) * od, od, st.final_obs.data() + size_t(i) * od);
  // An arrival ends the episode only at the last of a multi-stage episode's targets.
  const bool full = st.outcome[i] != kArrival || (n_stages_ > 0 && st.stage[i] + 1 >= n_stages_);
  st.ended_stage[i] = st.stage[i];
  st.end_x[i] = st.x[i];
  st.end_y[i] = st.y[i];
  st.episode_end[i] = full;
  if (full) ++st.episode[i];
  ++st.segment[i];
  reset_instance(i, full);
}

}  // namespace batchnav
