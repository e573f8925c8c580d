// envs/env.hpp: multi-stage episodes (target.count, target.order, target.noise), impassable
// zones (World::zones, outcome kImpassable, reward.impassable, obs.zone_readings) and the
// cleaning_park world, checked against hand computations in double precision.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "core/lidar.hpp"
#include "core/parallel.hpp"
#include "envs/env.hpp"
#include "test_helpers.hpp"

using namespace batchnav;
using tst::kPiD;

namespace {

const double kDeg = kPiD / 180.0;

// Distance along the unit ray (dx, dy) from (ox, oy) to an oriented box's solid: 0 from inside,
// +inf on a miss (slab test in the box's frame).
double ray_box(double ox, double oy, double dx, double dy, const Box& b) {
  const double c = std::cos(double(b.angle)), s = std::sin(double(b.angle));
  const double rx = ox - b.cx, ry = oy - b.cy;
  const double l[2] = {rx * c + ry * s, -rx * s + ry * c};
  const double d[2] = {dx * c + dy * s, -dx * s + dy * c};
  const double h[2] = {b.hx, b.hy};
  double t0 = -tst::kInfD, t1 = tst::kInfD;
  for (int k = 0; k < 2; ++k) {
    if (std::fabs(d[k]) < 1e-15) {
      if (std::fabs(l[k]) > h[k]) return tst::kInfD;
      continue;
    }
    const double a = (-h[k] - l[k]) / d[k], e = (h[k] - l[k]) / d[k];
    t0 = std::max(t0, std::min(a, e));
    t1 = std::min(t1, std::max(a, e));
  }
  if (t1 < std::max(t0, 0.0)) return tst::kInfD;
  return std::max(t0, 0.0);
}

double ray_circle(double ox, double oy, double dx, double dy, const Circle& c) {
  const double rx = ox - c.cx, ry = oy - c.cy;
  const double b = rx * dx + ry * dy, q = rx * rx + ry * ry - double(c.r) * c.r;
  if (q <= 0.0) return 0.0;
  const double disc = b * b - q;
  if (disc < 0.0) return tst::kInfD;
  const double t = -b - std::sqrt(disc);
  return t >= 0.0 ? t : tst::kInfD;
}

// Nearest hit of a ray on a map of boxes and circles (the impassable zones), in double.
double ray_zones(const Map& zones, double ox, double oy, double a) {
  const double dx = std::cos(a), dy = std::sin(a);
  double t = tst::kInfD;
  for (const Box& b : zones.boxes()) t = std::min(t, ray_box(ox, oy, dx, dy, b));
  for (const Circle& c : zones.circles()) t = std::min(t, ray_circle(ox, oy, dx, dy, c));
  return t;
}

// Distance from a point to the nearest zone solid (0 inside), in double.
double zone_distance(const Map& zones, double x, double y) {
  return tst::map_distance(zones, x, y);
}

// A reading as the noiseless LiDAR reports a distance t.
double reading_of(double t, const LidarSpec& s) {
  return t > s.range_max ? s.no_return : std::clamp(t, double(s.range_min), double(s.range_max));
}

// Ray k of the cleaning robot's 10-ray, 180-degree LiDAR relative to the heading.
double park_ray(int k) {
  return (-90.0 + 20.0 * k) * kDeg;
}

// Steers to (tx, ty): turn in place while the heading error is large, else drive ahead while
// cancelling the error (the turn is capped at w_max).
void steer(const BatchState& st, int i, double tx, double ty, double w_max, double dt, float* a) {
  const double e = tst::wrap_rad(std::atan2(ty - st.y[i], tx - st.x[i]) - st.yaw[i]);
  a[0] = std::fabs(e) < 0.3 ? 1.0f : 0.0f;
  a[1] = float(std::clamp(e / (w_max * dt), -1.0, 1.0));
}

std::vector<Vec2> stages_of(const BatchState& st, int i) {
  std::vector<Vec2> out;
  for (int k = 0; k < st.n_stages; ++k) {
    const size_t j = size_t(i) * st.n_stages + k;
    out.push_back({st.stage_x[j], st.stage_y[j]});
  }
  return out;
}

bool same_points(const std::vector<Vec2>& a, const std::vector<Vec2>& b) {
  if (a.size() != b.size()) return false;
  for (size_t k = 0; k < a.size(); ++k)
    if (a[k].x != b[k].x || a[k].y != b[k].y) return false;
  return true;
}

// The documented separation of an episode's targets: at least two arrival radii from the
// start and from each other; and inside the target region.
void expect_stage_set(const std::vector<Vec2>& p, const Settings& s, const std::string& what) {
  const double sep = 2.0 * s.arrival_radius - 1e-5;
  for (size_t k = 0; k < p.size(); ++k) {
    EXPECT_GE(p[k].x, s.target_x_min) << what;
    EXPECT_LE(p[k].x, s.target_x_max) << what;
    EXPECT_GE(p[k].y, s.target_y_min) << what;
    EXPECT_LE(p[k].y, s.target_y_max) << what;
    EXPECT_GE(std::hypot(double(p[k].x) - s.start_x, double(p[k].y) - s.start_y), sep)
        << what << ": target " << k << " too near the start";
    for (size_t j = 0; j < k; ++j)
      EXPECT_GE(std::hypot(double(p[k].x) - p[j].x, double(p[k].y) - p[j].y), sep)
          << what << ": targets " << j << " and " << k << " too near each other";
  }
}

}  // namespace

// --------------------------------------------------------------------------------------------
// Multi-stage bookkeeping.

// Drives every instance to its targets with a controller computed here; checks every step's
// pose against the exact arc, every intermediate arrival (stage k -> k + 1, the pose kept) and
// every last arrival (episode end, start pose, K fresh targets).
TEST(StagesEpisode, ArrivalsAdvanceStagesAndTheLastEndsTheEpisode) {
  const int n = 4, K = 3, episodes = 2;
  auto env = tst::make_env(
      "tb3_8x8_simple", {"run.n_envs=4", "sensor.noise=0", "target.count=3", "target.reject=none"});
  const BatchState& st = env->state();
  const Settings& s = env->settings();
  ASSERT_EQ(st.n_stages, K);
  const double D = s.distance_norm, r_arr = s.arrival_radius;
  for (int i = 0; i < n; ++i) {
    EXPECT_EQ(st.stage[i], 0);
    EXPECT_EQ(st.target_x[i], st.stage_x[size_t(i) * K]);
    EXPECT_EQ(st.target_y[i], st.stage_y[size_t(i) * K]);
    expect_stage_set(stages_of(st, i), s, "reset");
  }
  std::vector<int> done(n, 0), arrivals(n, 0), intermediate(n, 0);
  std::vector<float> a(2 * n);
  const int max_steps = 5000;
  int step = 0;
  for (; step < max_steps; ++step) {
    if (*std::min_element(done.begin(), done.end()) >= episodes) break;
    // The state before the step.
    std::vector<double> x(n), y(n), yaw(n), tx(n), ty(n);
    std::vector<int> stage(n), steps(n);
    std::vector<uint32_t> episode(n), segment(n);
    std::vector<std::vector<Vec2>> pts(n);
    for (int i = 0; i < n; ++i) {
      x[i] = st.x[i], y[i] = st.y[i], yaw[i] = st.yaw[i];
      tx[i] = st.target_x[i], ty[i] = st.target_y[i];
      stage[i] = st.stage[i], steps[i] = st.step_count[i];
      episode[i] = st.episode[i], segment[i] = st.segment[i];
      pts[i] = stages_of(st, i);
      steer(st, i, tx[i], ty[i], s.w_max, s.dt, &a[2 * i]);
    }
    env->step(a);
    for (int i = 0; i < n; ++i) {
      const std::string what = "instance " + std::to_string(i) + " step " + std::to_string(step);
      double ex = x[i], ey = y[i], eyaw = yaw[i];
      tst::arc(ex, ey, eyaw, s.v_max * a[2 * i], s.w_max * a[2 * i + 1], s.dt);
      const int out = st.outcome[i];
      ASSERT_TRUE(out == kNoOutcome || out == kArrival) << what << ": outcome " << out;
      if (out == kNoOutcome) {
        EXPECT_NEAR(st.x[i], ex, 1e-5) << what;
        EXPECT_NEAR(st.y[i], ey, 1e-5) << what;
        EXPECT_GT(std::hypot(ex - tx[i], ey - ty[i]), r_arr - 1e-5) << what;
        EXPECT_EQ(st.stage[i], stage[i]) << what;
        EXPECT_EQ(st.step_count[i], steps[i] + 1) << what;
        EXPECT_EQ(st.terminated[i] + st.truncated[i], 0) << what;
        EXPECT_EQ(st.episode_end[i], 0) << what;
        continue;
      }
      // Arrival: the end-of-step pose is within the arrival radius of the old target.
      ++arrivals[i];
      const double d_old = std::hypot(ex - tx[i], ey - ty[i]);
      EXPECT_LE(d_old, r_arr + 1e-5) << what;
      EXPECT_EQ(st.terminated[i], 1) << what;
      EXPECT_EQ(st.truncated[i], 0) << what;
      EXPECT_FLOAT_EQ(st.reward[i], s.reward.arrive) << what;  // exclusive
      EXPECT_EQ(st.ended_stage[i], stage[i]) << what;
      EXPECT_EQ(st.segment[i], segment[i] + 1) << what;
      EXPECT_EQ(st.step_count[i], 0) << what;
      const float* fo = st.final_obs.data() + size_t(i) * st.obs_dim;
      const float* ob = st.obs.data() + size_t(i) * st.obs_dim;
      EXPECT_NEAR(fo[12], d_old / D, 1e-5) << what << ": final_obs sees the old target";
      if (stage[i] + 1 < K) {
        // Intermediate: the next target becomes current, the robot goes on from here.
        ++intermediate[i];
        EXPECT_EQ(st.episode_end[i], 0) << what;
        EXPECT_EQ(st.stage[i], stage[i] + 1) << what;
        EXPECT_EQ(st.episode[i], episode[i]) << what;
        EXPECT_TRUE(same_points(stages_of(st, i), pts[i])) << what << ": the stages changed";
        EXPECT_EQ(st.target_x[i], pts[i][stage[i] + 1].x) << what;
        EXPECT_EQ(st.target_y[i], pts[i][stage[i] + 1].y) << what;
        EXPECT_EQ(st.seen_x[i], st.target_x[i]) << what;
        EXPECT_EQ(st.seen_y[i], st.target_y[i]) << what;
        EXPECT_NEAR(st.x[i], ex, 1e-5) << what << ": the pose must survive the arrival";
        EXPECT_NEAR(st.y[i], ey, 1e-5) << what;
        EXPECT_LT(tst::angle_diff(st.yaw[i], eyaw), 1e-5) << what;
        const double d_new =
            std::hypot(double(pts[i][stage[i] + 1].x) - ex, double(pts[i][stage[i] + 1].y) - ey);
        EXPECT_NEAR(st.prev_dist[i], d_new, 1e-5) << what;
        EXPECT_NEAR(ob[12], d_new / D, 1e-5) << what << ": obs sees the new target";
      } else {
        // Last: the episode ends, start pose, K fresh targets.
        ++done[i];
        EXPECT_EQ(st.episode_end[i], 1) << what;
        EXPECT_EQ(st.ended_stage[i], K - 1) << what;
        EXPECT_EQ(st.stage[i], 0) << what;
        EXPECT_EQ(st.episode[i], episode[i] + 1) << what;
        EXPECT_EQ(st.x[i], s.start_x) << what;
        EXPECT_EQ(st.y[i], s.start_y) << what;
        EXPECT_EQ(st.yaw[i], s.start_yaw) << what;
        EXPECT_EQ(st.time[i], 0.0f) << what;
        const std::vector<Vec2> fresh = stages_of(st, i);
        EXPECT_FALSE(same_points(fresh, pts[i])) << what << ": no new targets drawn";
        for (int k = 0; k < K; ++k)
          for (int j = 0; j < K; ++j)
            EXPECT_FALSE(fresh[k].x == pts[i][j].x && fresh[k].y == pts[i][j].y)
                << what << ": target " << k << " reused";
        expect_stage_set(fresh, s, what);
        EXPECT_EQ(st.target_x[i], fresh[0].x) << what;
        EXPECT_EQ(st.target_y[i], fresh[0].y) << what;
        EXPECT_NEAR(st.prev_dist[i],
                    std::hypot(double(fresh[0].x) - s.start_x, double(fresh[0].y) - s.start_y),
                    1e-5)
            << what;
        EXPECT_NEAR(ob[12],
                    std::hypot(double(fresh[0].x) - s.start_x, double(fresh[0].y) - s.start_y) / D,
                    1e-5)
            << what;
      }
    }
    if (HasFatalFailure()) return;
  }
  ASSERT_LT(step, max_steps) << "the controller did not finish its episodes";
  for (int i = 0; i < n; ++i) {  // the faster instances went on while the others finished
    EXPECT_GE(done[i], episodes);
    EXPECT_EQ(st.episode[i], uint32_t(done[i]));
    EXPECT_EQ(arrivals[i], done[i] * K + st.stage[i]);
    EXPECT_EQ(intermediate[i], done[i] * (K - 1) + st.stage[i]);
  }
}

// A timeout in the middle of an episode ends the episode: start pose, stage 0, K new targets.
TEST(StagesEpisode, MidEpisodeTimeoutEndsTheEpisode) {
  const int K = 3;
  auto env = tst::make_env("tb3_8x8_simple", {"run.n_envs=1", "sensor.noise=0", "target.count=3",
                                              "target.reject=none", "env.max_steps=300"});
  const BatchState& st = env->state();
  const Settings& s = env->settings();
  float a[2];
  int step = 0;
  while (st.outcome[0] != kArrival && step < 300) {
    steer(st, 0, st.target_x[0], st.target_y[0], s.w_max, s.dt, a);
    env->step(a);
    ++step;
  }
  ASSERT_EQ(st.outcome[0], kArrival);
  ASSERT_EQ(st.stage[0], 1);
  const std::vector<Vec2> pts = stages_of(st, 0);
  const double ax = st.x[0], ay = st.y[0];
  for (int k = 1; k < s.max_steps; ++k) {
    tst::step_all(*env, 0.0f, 0.0f);
    ASSERT_EQ(st.outcome[0], kNoOutcome) << "step " << k;
    EXPECT_EQ(st.x[0], float(ax));
    EXPECT_EQ(st.y[0], float(ay));
  }
  tst::step_all(*env, 0.0f, 0.0f);
  EXPECT_EQ(st.outcome[0], kTimeout);
  EXPECT_EQ(st.truncated[0], 1);
  EXPECT_EQ(st.terminated[0], 0);
  EXPECT_EQ(st.episode_end[0], 1);
  EXPECT_EQ(st.ended_stage[0], 1);
  EXPECT_EQ(st.stage[0], 0);
  EXPECT_EQ(st.episode[0], 1u);
  EXPECT_EQ(st.x[0], s.start_x);
  EXPECT_EQ(st.y[0], s.start_y);
  EXPECT_EQ(st.yaw[0], s.start_yaw);
  const std::vector<Vec2> fresh = stages_of(st, 0);
  EXPECT_FALSE(same_points(fresh, pts));
  expect_stage_set(fresh, s, "after the timeout");
  EXPECT_EQ(st.target_x[0], fresh[0].x);
  EXPECT_EQ(st.target_y[0], fresh[0].y);
  EXPECT_EQ(K, st.n_stages);
}

// --------------------------------------------------------------------------------------------
// target.order = nearest.

// The same seed draws the same set under both orders (the draw does not depend on the order);
// "nearest" stores it as the greedy nearest-neighbour chain from the start, recomputed here.
TEST(StagesOrder, NearestIsTheGreedyChainFromTheStart) {
  const int n = tst::scaled(256, 64), seeds = tst::scaled(4, 2);
  auto given =
      tst::make_env("cleaning_park", {"run.n_envs=" + std::to_string(n), "target.order=given"});
  auto nearest =
      tst::make_env("cleaning_park", {"run.n_envs=" + std::to_string(n), "target.order=nearest"});
  const Settings& s = nearest->settings();
  const int K = s.target_count;
  ASSERT_EQ(K, 5);
  int reordered = 0, checked = 0, skipped = 0;
  for (int seed = 1; seed <= seeds; ++seed) {
    given->reset(uint64_t(seed));
    nearest->reset(uint64_t(seed));
    for (int i = 0; i < n; ++i) {
      const std::vector<Vec2> g = stages_of(given->state(), i);
      const std::vector<Vec2> got = stages_of(nearest->state(), i);
      // Greedy chain in double from the start over the drawn set.
      std::vector<Vec2> left = g, want;
      double ax = s.start_x, ay = s.start_y;
      bool tie = false;
      while (!left.empty()) {
        std::vector<double> d;
        for (const Vec2& p : left) d.push_back(std::hypot(p.x - ax, p.y - ay));
        const size_t best = size_t(std::min_element(d.begin(), d.end()) - d.begin());
        for (size_t j = 0; j < d.size(); ++j)
          if (j != best && std::fabs(d[j] - d[best]) < 1e-4 * (1.0 + d[best])) tie = true;
        want.push_back(left[best]);
        ax = left[best].x, ay = left[best].y;
        left.erase(left.begin() + long(best));
      }
      if (tie) {
        ++skipped;
        continue;
      }
      ++checked;
      reordered += !same_points(g, want);
      EXPECT_TRUE(same_points(got, want)) << "seed " << seed << " instance " << i;
      EXPECT_EQ(nearest->state().target_x[i], want[0].x);
      EXPECT_EQ(nearest->state().target_y[i], want[0].y);
    }
  }
  EXPECT_LT(skipped, checked / 100 + 1);
  EXPECT_GT(reordered, checked / 2) << "the draw order is (almost) always the nearest one";
}

// --------------------------------------------------------------------------------------------
// Target placement on cleaning_park.

// Many episodes' targets, checked with double-precision geometry: none in (or within the
// clearance of) an impassable zone, none within target.clearance of a collider, all in the
// region and apart. The rejected area is not negligible (checked on uniform points).
TEST(StagesTargets, ParkTargetsKeepClearOfZonesAndColliders) {
  const int n = tst::scaled(500, 100), seeds = tst::scaled(8, 2);
  auto env = tst::make_env("cleaning_park", {"run.n_envs=" + std::to_string(n)});
  const Settings& s = env->settings();
  const World& w = env->world();
  ASSERT_EQ(w.zones.boxes().size(), 2u);
  ASSERT_EQ(w.zones.circles().size(), 1u);
  const double clear = s.target_clearance;
  ASSERT_GT(clear, 0.0);
  const double zone_clear = std::max(clear, double(s.radius));
  double min_map = tst::kInfD, min_zone = tst::kInfD;
  int count = 0;
  for (int seed = 0; seed < seeds; ++seed) {
    env->reset(uint64_t(100 + seed));
    for (int i = 0; i < n; ++i) {
      const std::vector<Vec2> p = stages_of(env->state(), i);
      expect_stage_set(p, s, "seed " + std::to_string(seed) + " instance " + std::to_string(i));
      for (const Vec2& q : p) {
        const double dm = tst::map_distance(w.map, q.x, q.y);
        const double dz = zone_distance(w.zones, q.x, q.y);
        min_map = std::min(min_map, dm);
        min_zone = std::min(min_zone, dz);
        EXPECT_GE(dm, clear - 1e-4) << "(" << q.x << ", " << q.y << ") near a collider";
        EXPECT_GE(dz, zone_clear - 1e-4) << "(" << q.x << ", " << q.y << ") near a zone";
        ++count;
      }
    }
  }
  EXPECT_EQ(count, n * seeds * s.target_count);
  // Non-vacuous: a fair share of the region is rejected.
  tst::Rng g(stream_key(0x57a9e5, 1));
  int bad = 0, tries = 20000;
  for (int k = 0; k < tries; ++k) {
    const double x = g.u(s.target_x_min, s.target_x_max), y = g.u(s.target_y_min, s.target_y_max);
    bad += tst::map_distance(w.map, x, y) < clear || zone_distance(w.zones, x, y) < zone_clear;
  }
  EXPECT_GT(bad, tries / 20) << "the rejection rules reject almost nothing";
  std::printf("min distance of a target: %.4f to a collider, %.4f to a zone (%d targets)\n",
              min_map, min_zone, count);
}

// --------------------------------------------------------------------------------------------
// Impassable zones.

namespace {

// A pose 1.5 m south of the river's south face (y = 3), facing north (checked in the tests).
constexpr float kRiverX = -10.5f, kRiverY = 1.5f;

std::vector<std::string> river_start(std::vector<std::string> ov) {
  ov.insert(ov.end(),
            {"start.x=-10.5", "start.y=1.5", "start.yaw=1.5707963267948966",
             // targets far away in the south-east: none on the way into the river
             "target.x_min=10", "target.x_max=20", "target.y_min=-20", "target.y_max=-15"});
  return ov;
}

}  // namespace

// The LiDAR does not see the river: its readings are those of the map alone (no return where
// only the river lies ahead); the zone readings are the river's distances along the same rays.
TEST(StagesZones, LidarIgnoresZonesZoneReadingsSeeThem) {
  auto env = tst::make_env("cleaning_park", river_start({"run.n_envs=2", "sensor.noise=0"}));
  const BatchState& st = env->state();
  const Settings& s = env->settings();
  const World& w = env->world();
  const int n_read = st.n_readings;
  ASSERT_EQ(n_read, 10);
  ASSERT_TRUE(st.zone_rows);
  ASSERT_EQ(env->obs_dim(), 2 * 10 + 4);
  ASSERT_EQ(s.sensor.offset_x, 0.0f);
  // The start is free: no collider or zone within the radius.
  const double x = kRiverX, y = kRiverY, yaw = 0.5 * kPiD;
  ASSERT_GT(tst::map_distance(w.map, x, y), s.radius + 0.5);
  ASSERT_GT(zone_distance(w.zones, x, y), s.radius + 0.5);
  EXPECT_EQ(st.x[0], kRiverX);
  EXPECT_EQ(st.y[0], kRiverY);
  int zone_only = 0;
  for (int k = 0; k < n_read; ++k) {
    const double ang = yaw + park_ray(k);
    EXPECT_NEAR(env->lidar().ray_angle(k), park_ray(k), 1e-6);
    const double t_map = cast_ray_reference(w.map, {}, x, y, std::cos(ang), std::sin(ang),
                                            double(s.sensor.range_max));
    const double t_zone = ray_zones(w.zones, x, y, ang);
    const double want_lidar = reading_of(t_map, s.sensor);
    const double want_zone = reading_of(t_zone, s.sensor);
    for (int i = 0; i < st.n; ++i) {
      const float* ob = st.obs.data() + size_t(i) * st.obs_dim;
      EXPECT_NEAR(st.ranges_of(i)[k], want_lidar, 1e-4) << "ray " << k;
      EXPECT_NEAR(ob[k], want_lidar, 1e-4) << "ray " << k;
      EXPECT_NEAR(st.zone_ranges[size_t(i) * st.ranges_stride + k], want_zone, 1e-4) << "ray " << k;
      EXPECT_NEAR(ob[n_read + k], want_zone, 1e-4) << "ray " << k;
    }
    if (t_map > s.sensor.range_max && t_zone < s.sensor.range_max) {
      ++zone_only;
      EXPECT_EQ(st.ranges_of(0)[k], s.sensor.no_return) << "ray " << k << " sees the river";
    }
  }
  // The rays at +-10 degrees reach the river's face y = 3 at 1.5 / cos(10 deg).
  EXPECT_NEAR(st.zone_ranges[4], 1.5 / std::cos(10.0 * kDeg), 1e-4);
  EXPECT_NEAR(st.zone_ranges[5], 1.5 / std::cos(10.0 * kDeg), 1e-4);
  EXPECT_GE(zone_only, 6) << "the scenario should have rays that see only the river";
}

// Driving straight north into the river: outcome 4 at the first step whose pose is within the
// radius of the river (computed here), exclusive reward reward.impassable, back to the start.
TEST(StagesZones, EnteringTheRiverEndsTheEpisode) {
  for (const bool exclusive : {true, false}) {
    auto env = tst::make_env(
        "cleaning_park",
        river_start({"run.n_envs=1", "sensor.noise=0", "reward.impassable=-77",
                     std::string("reward.exclusive=") + (exclusive ? "true" : "false")}));
    const BatchState& st = env->state();
    const Settings& s = env->settings();
    const World& w = env->world();
    const Box& river = w.zones.boxes()[0];
    ASSERT_NEAR(river.cy - river.hy, 3.0, 1e-6);
    // Hand prediction: y_k = 1.5 + k * v_max * dt; the zone is entered when the disc overlaps it.
    double yk = kRiverY;
    int k_enter = 0;
    for (int k = 1; k < 100 && k_enter == 0; ++k) {
      yk += s.v_max * s.dt;
      // Every pose on the way stays clear of colliders (no lidar or contact collision).
      ASSERT_GT(tst::map_distance(w.map, kRiverX, yk), s.collision_range + 0.1);
      if (tst::dist_box(kRiverX, yk, river) < s.radius) k_enter = k;
    }
    ASSERT_EQ(k_enter, 7);  // y = 2.9: 0.1 m from the face, less than the 0.2 m radius
    const std::vector<Vec2> pts = stages_of(st, 0);
    double prev_d = std::hypot(double(st.target_x[0]) - kRiverX, double(st.target_y[0]) - kRiverY);
    const double tx = st.target_x[0], ty = st.target_y[0];
    for (int k = 1; k < k_enter; ++k) {
      tst::step_all(*env, 1.0f, 0.0f);
      ASSERT_EQ(st.outcome[0], kNoOutcome) << "step " << k;
      const double d = std::hypot(tx - st.x[0], ty - st.y[0]);
      const double shaping = d < prev_d ? s.reward.g_dis : -s.reward.g_dis;
      EXPECT_NEAR(st.reward[0], shaping, 1e-5) << "step " << k;
      EXPECT_NEAR(st.y[0], kRiverY + k * s.v_max * s.dt, 1e-5);
      prev_d = d;
    }
    tst::step_all(*env, 1.0f, 0.0f);
    const std::string what = exclusive ? "exclusive" : "summed";
    EXPECT_EQ(st.outcome[0], kImpassable) << what;
    EXPECT_EQ(st.terminated[0], 1) << what;
    EXPECT_EQ(st.truncated[0], 0) << what;
    EXPECT_EQ(st.episode_end[0], 1) << what;
    EXPECT_EQ(st.ended_stage[0], 0) << what;
    // The step moved away from the targets in the south-east: shaping -g_dis.
    const double want = exclusive ? -77.0 : -77.0 - s.reward.g_dis;
    EXPECT_NEAR(st.reward[0], want, 1e-4) << what;
    EXPECT_EQ(st.x[0], kRiverX) << what;
    EXPECT_EQ(st.y[0], kRiverY) << what;
    EXPECT_EQ(st.yaw[0], s.start_yaw) << what;
    EXPECT_EQ(st.stage[0], 0) << what;
    EXPECT_EQ(st.episode[0], 1u) << what;
    EXPECT_EQ(st.step_count[0], 0) << what;
    EXPECT_FALSE(same_points(stages_of(st, 0), pts)) << what << ": new targets";
    // final_obs: the pose 0.1 m from the river's face; the zone rays read the clamped distances.
    for (int k = 0; k < 10; ++k) {
      const double ang = 0.5 * kPiD + park_ray(k);
      const double t = ray_zones(w.zones, kRiverX, kRiverY + k_enter * s.v_max * s.dt, ang);
      EXPECT_NEAR(st.final_obs[10 + k], reading_of(t, s.sensor), 1e-4) << what << " ray " << k;
    }
    EXPECT_NEAR(st.final_obs[10 + 4], s.sensor.range_min, 1e-6) << what;  // 0.1 / cos 10 deg
    EXPECT_GT(st.final_obs[10 + 1], s.sensor.range_min) << what;          // 0.1 / cos 70 deg
  }
}

// --------------------------------------------------------------------------------------------
// Detector noise (target.noise).

namespace {

// The target the dra14 observation row describes: pose + dist * (cos, sin)(yaw + heading).
void seen_from_obs(const BatchState& st, int i, const float* ob, int nf, double dn, double& sx,
                   double& sy) {
  const double heading = ob[nf + 2], d = ob[nf + 3] * dn;
  sx = st.x[i] + d * std::cos(double(st.yaw[i]) + heading);
  sy = st.y[i] + d * std::sin(double(st.yaw[i]) + heading);
}

}  // namespace

TEST(StagesNoise, NoNoiseObservesTheTrueTarget) {
  const int n = 64;
  auto env = tst::make_env("cleaning_park", {"run.n_envs=64"});
  const BatchState& st = env->state();
  const Settings& s = env->settings();
  ASSERT_EQ(s.target_noise, 0.0f);
  ASSERT_FALSE(s.round_angles);
  const int nf = 2 * st.n_readings;
  for (int step = 0; step < 20; ++step) {
    for (int i = 0; i < n; ++i) {
      const float* ob = st.obs.data() + size_t(i) * st.obs_dim;
      const double dx = double(st.target_x[i]) - st.x[i], dy = double(st.target_y[i]) - st.y[i];
      EXPECT_EQ(st.seen_x[i], st.target_x[i]);
      EXPECT_EQ(st.seen_y[i], st.target_y[i]);
      EXPECT_LT(tst::angle_diff(ob[nf + 2], std::atan2(dy, dx) - st.yaw[i]), 1e-4);
      EXPECT_NEAR(ob[nf + 3], std::hypot(dx, dy) / s.dra_distance_norm, 1e-5);
    }
    tst::step_all(*env, 0.5f, 0.3f);
  }
}

// sigma > 0: the observed target is the true one plus a fresh N(0, sigma^2) error per axis and
// per scan; the error reconstructed from the observation has sample std ~ sigma.
TEST(StagesNoise, SeenTargetErrorHasStdSigma) {
  const int n = tst::scaled(4000, 1000);
  const double sigma = 0.5;
  auto env =
      tst::make_env("cleaning_park", {"run.n_envs=" + std::to_string(n), "target.noise=0.5"});
  const BatchState& st = env->state();
  const Settings& s = env->settings();
  const int nf = 2 * st.n_readings;
  std::vector<double> prev_ex(n);
  for (int step = 0; step < 3; ++step) {
    double sx = 0, sy = 0, sxx = 0, syy = 0, sxy = 0, s_lag = 0;
    int differs = 0;
    for (int i = 0; i < n; ++i) {
      const float* ob = st.obs.data() + size_t(i) * st.obs_dim;
      double ox, oy;
      seen_from_obs(st, i, ob, nf, s.dra_distance_norm, ox, oy);
      EXPECT_NEAR(ox, st.seen_x[i], 2e-3);
      EXPECT_NEAR(oy, st.seen_y[i], 2e-3);
      const double ex = ox - st.target_x[i], ey = oy - st.target_y[i];
      differs += std::hypot(ex, ey) > 1e-3;
      sx += ex, sy += ey, sxx += ex * ex, syy += ey * ey, sxy += ex * ey;
      if (step > 0) s_lag += ex * prev_ex[i];
      prev_ex[i] = ex;
    }
    const double mx = sx / n, my = sy / n;
    const double vx = sxx / n - mx * mx, vy = syy / n - my * my;
    EXPECT_GT(differs, n * 99 / 100) << "step " << step;
    EXPECT_LT(std::fabs(mx), 4.0 * sigma / std::sqrt(double(n))) << "step " << step;
    EXPECT_LT(std::fabs(my), 4.0 * sigma / std::sqrt(double(n))) << "step " << step;
    // The sample std has relative sd 1 / sqrt(2 n): allow 5 of those (and at least 5 %).
    const double tol = std::max(0.05, 5.0 / std::sqrt(2.0 * n));
    EXPECT_NEAR(std::sqrt(vx), sigma, tol * sigma) << "step " << step;
    EXPECT_NEAR(std::sqrt(vy), sigma, tol * sigma) << "step " << step;
    EXPECT_LT(std::fabs(sxy / n) / (sigma * sigma), 0.1) << "x and y errors correlated";
    if (step > 0) {
      EXPECT_LT(std::fabs(s_lag / n) / (sigma * sigma), 0.1) << "the error is not drawn afresh";
    }
    tst::step_all(*env, 0.0f, 0.0f);
  }
}

// Arrival, termination and reward use the true target: drive to the true target under a large
// detector error and compare every step with the true distances.
TEST(StagesNoise, ArrivalAndRewardUseTheTrueTarget) {
  const int n = 4;
  auto env = tst::make_env(
      "tb3_8x8_simple", {"run.n_envs=4", "sensor.noise=0", "target.count=2", "target.reject=none",
                         "target.noise=1.0", "obs.layout=dra14", "obs.round_angles=false"});
  const BatchState& st = env->state();
  const Settings& s = env->settings();
  const int nf = st.n_readings;
  const double r_arr = s.arrival_radius;
  std::vector<float> a(2 * n);
  int arrivals = 0, seen_far_at_arrival = 0, seen_near_no_arrival = 0;
  for (int step = 0; step < tst::scaled(3000, 1500); ++step) {
    std::vector<double> x(n), y(n), yaw(n), tx(n), ty(n), prev(n);
    for (int i = 0; i < n; ++i) {
      x[i] = st.x[i], y[i] = st.y[i], yaw[i] = st.yaw[i];
      tx[i] = st.target_x[i], ty[i] = st.target_y[i];
      prev[i] = std::hypot(tx[i] - x[i], ty[i] - y[i]);
      EXPECT_NEAR(st.prev_dist[i], prev[i], 1e-5);
      steer(st, i, tx[i], ty[i], s.w_max, s.dt, &a[2 * i]);
    }
    env->step(a);
    for (int i = 0; i < n; ++i) {
      const std::string what = "instance " + std::to_string(i) + " step " + std::to_string(step);
      // The end-of-step pose, by the exact arc (the last arrival resets the pose).
      double ex = x[i], ey = y[i], eyaw = yaw[i];
      tst::arc(ex, ey, eyaw, s.v_max * a[2 * i], s.w_max * a[2 * i + 1], s.dt);
      const float* fo = st.final_obs.data() + size_t(i) * st.obs_dim;
      const float* ob = st.obs.data() + size_t(i) * st.obs_dim;
      ASSERT_TRUE(st.outcome[i] == kNoOutcome || st.outcome[i] == kArrival) << what;
      const double d = std::hypot(tx[i] - ex, ty[i] - ey);  // to the true target
      if (std::fabs(d - r_arr) < 1e-5) continue;            // a tie in float
      const bool arrived = d <= r_arr;
      EXPECT_EQ(st.outcome[i] == kArrival, arrived) << what << ": true distance " << d;
      EXPECT_EQ(st.terminated[i], arrived ? 1 : 0) << what;
      if (arrived) {
        ++arrivals;
        EXPECT_FLOAT_EQ(st.reward[i], s.reward.arrive) << what;
        seen_far_at_arrival += fo[nf + 3] * s.dra_distance_norm > r_arr;
      } else {
        const double dd = prev[i] - d;
        const double want = dd > 0 ? s.reward.progress * dd : s.reward.regress * dd;
        EXPECT_NEAR(st.reward[i], want, 2e-3) << what;
        seen_near_no_arrival += ob[nf + 3] * s.dra_distance_norm <= r_arr;
      }
    }
    if (HasFatalFailure()) return;
  }
  EXPECT_GE(arrivals, 8);
  EXPECT_GT(seen_far_at_arrival, arrivals / 2) << "arrivals should not depend on the seen target";
  std::printf(
      "arrivals %d, seen target beyond the radius at %d of them; %d steps saw the target "
      "within the radius without arriving\n",
      arrivals, seen_far_at_arrival, seen_near_no_arrival);
}

// --------------------------------------------------------------------------------------------
// Determinism.

namespace {

struct ParkRun {
  uint64_t hash;
  int outcomes[5];
};

ParkRun park_run(int n, int steps, int threads, int seed = 11) {
  const int before = thread_budget();
  set_thread_budget(threads);
  // Start by the river with targets near it, a short max_steps and detector noise: random
  // actions then give arrivals, collisions, timeouts and zone entries.
  auto env = tst::make_env(
      "cleaning_park",
      {"run.n_envs=" + std::to_string(n), "run.seed=" + std::to_string(seed), "start.x=-10.5",
       "start.y=1.5", "start.yaw=1.5707963267948966", "target.x_min=-13", "target.x_max=-8",
       "target.y_min=-1", "target.y_max=2.4", "env.max_steps=30", "target.noise=0.2"});
  ParkRun r{};
  std::vector<float> a(size_t(n) * 2);
  for (int k = 0; k < steps; ++k) {
    CounterRng rng(stream_key(0x9a7c, uint64_t(k)));
    for (int i = 0; i < n; ++i) {
      a[2 * i] = rng.uniform(-0.2f, 1.2f);
      a[2 * i + 1] = rng.uniform(-1.2f, 1.2f);
    }
    env->step(a);
    for (int i = 0; i < n; ++i) ++r.outcomes[env->state().outcome[i]];
  }
  r.hash = env->state().hash();
  set_thread_budget(before);
  return r;
}

}  // namespace

TEST(StagesDeterminism, ParkSameHashForOneAndTwoThreads) {
  ASSERT_EQ(std::max(8, 4096 / Lidar(tst::settings_for("cleaning_park", {}).sensor).padded()), 256);
  // 512 instances: the step gives a second thread work only from 512 instances on (10 rays).
  const int n = 512, steps = tst::scaled(80, 40);
  const ParkRun one = park_run(n, steps, 1);
  const ParkRun two = park_run(n, steps, 2);
  EXPECT_EQ(one.hash, two.hash);
  EXPECT_EQ(park_run(n, steps, 1).hash, one.hash) << "two runs";
  EXPECT_NE(park_run(n, steps, 1, 12).hash, one.hash) << "different seeds";
  for (int o = 0; o < 5; ++o) EXPECT_EQ(one.outcomes[o], two.outcomes[o]) << "outcome " << o;
  for (int o = 1; o < 5; ++o) EXPECT_GT(one.outcomes[o], 0) << "no outcome " << o << " in the run";
  std::printf("outcomes: arrival %d, collision %d, timeout %d, impassable %d\n", one.outcomes[1],
              one.outcomes[2], one.outcomes[3], one.outcomes[4]);
}

TEST(StagesZones, StartPoseInsideAZoneIsRejected) {
  try {
    tst::make_env("cleaning_park", {"run.n_envs=1", "start.x=-10.5", "start.y=4.5"});
    FAIL() << "a start inside the river was accepted";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("impassable zone"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("start.x"), std::string::npos) << e.what();
  }
}

TEST(StagesZones, AFastRobotCannotJumpAZone) {
  // 6 m per step from 1.5 m south of the 3 m wide river: the end pose (y = 7.5) is past it,
  // but the points on the way are tested as for colliders.
  auto env = tst::make_env("cleaning_park",
                           river_start({"run.n_envs=1", "sensor.noise=0", "robot.v_max=30"}));
  ASSERT_GT(tst::dist_box(kRiverX, kRiverY + 6.0, env->world().zones.boxes()[0]), 0.5)
      << "the end pose is clear of the river";
  tst::step_all(*env, 1.0f, 0.0f);
  EXPECT_EQ(env->state().outcome[0], kImpassable);
}

TEST(StagesTargets, TargetsThatCannotBeSeparatedAreAConfigError) {
  // Five targets two arrival radii (0.4 m) apart cannot fit in a 0.1 m square.
  try {
    tst::make_env("tb3_8x8_simple",
                  {"run.n_envs=1", "target.count=5", "target.x_min=0", "target.x_max=0.1",
                   "target.y_min=1", "target.y_max=1.1", "target.reject=none"});
    FAIL() << "accepted";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("target.count = 5"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("env.arrival_radius"), std::string::npos) << e.what();
  }
  // A region that is mostly pond: whatever is drawn is outside the pond.
  auto env = tst::make_env(
      "cleaning_park", {"run.n_envs=50", "target.x_min=-13", "target.x_max=-5", "target.y_min=-17",
                        "target.y_max=-11", "target.order=given"});
  const BatchState& st = env->state();
  const Circle pond = env->world().zones.circles()[0];
  for (int k = 0; k < 50 * 5; ++k)
    EXPECT_GT(std::hypot(st.stage_x[size_t(k)] - pond.cx, st.stage_y[size_t(k)] - pond.cy),
              pond.r + 0.2f);
}

TEST(StagesZones, ZoneReadingsNeedAWorldWithZones) {
  try {
    tst::make_env("tb3_8x8_simple", {"run.n_envs=1", "obs.zone_readings=true"});
    FAIL() << "accepted";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("obs.zone_readings"), std::string::npos) << e.what();
  }
}
