// envs/env.hpp: BatchEnv's step against hand-computed poses, rewards, terminations and
// observations (reference spec sections 1.4, 3 and 4), target sampling, determinism across
// threads, and bad inputs.
#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdio>
#include <limits>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/parallel.hpp"
#include "envs/env.hpp"
#include "test_helpers.hpp"

using namespace batchnav;
using tst::kPiD;

namespace {

const double kDeg = kPiD / 180.0;

// Readings of the default 10-ray, 180-degree LiDAR (sensor 0.032 m behind the centre, noise 0)
// inside the closed square room |x|, |y| <= half.
std::vector<double> room_readings(double x, double y, double yaw, double half, double no_return,
                                  double rmin = 0.12, double rmax = 3.5) {
  const double ox = x - 0.032 * std::cos(yaw), oy = y - 0.032 * std::sin(yaw);
  std::vector<double> r;
  for (int k = 0; k < 10; ++k) {
    const double t = tst::room_ray(ox, oy, yaw + (-90.0 + 20.0 * k) * kDeg, half);
    if (std::fabs(t - rmax) < 1e-3) ADD_FAILURE() << "scenario has a ray at range_max";
    r.push_back(t > rmax ? no_return : std::clamp(t, rmin, rmax));
  }
  return r;
}

// Set when a reference observation had a rounded quantity within 1e-3 of a rounding tie (the
// comparison is then ill-conditioned in float). Hand-made scenarios must not set it; random ones
// skip such comparisons.
bool g_near_tie = false;
void guard_tie(double v, double scale) {
  const double s = v * scale, f = s - std::floor(s);
  if (std::fabs(f - 0.5) < 1e-3) g_near_tie = true;
}

// NAV PPO 16-D observation (spec section 3), written from the spec in double precision.
std::vector<double> ref16(const std::vector<double>& readings, double range_norm, double D,
                          double a0, double a1, double x, double y, double yaw, double tx,
                          double ty, bool round) {
  std::vector<double> o;
  for (double r : readings) o.push_back(r / range_norm);
  double dx = tx - x, dy = ty - y;
  const double d = std::hypot(dx, dy);
  double yaw_deg;
  if (round) {
    guard_tie(yaw / kDeg, 1.0);
    guard_tie(dx, 10.0);
    guard_tie(dy, 10.0);
    yaw_deg = tst::py_round(yaw / kDeg);  // Python: round(math.degrees(yaw)), then +360 if < 0
    if (yaw_deg < 0) yaw_deg += 360.0;
    dx = tst::py_round(dx * 10.0) / 10.0;
    dy = tst::py_round(dy * 10.0) / 10.0;
  } else {
    yaw_deg = tst::deg_0_360(yaw);
  }
  const double bearing = tst::deg_0_360(std::atan2(dy, dx));
  o.push_back(a0);
  o.push_back(a1);
  o.push_back(d / D);
  o.push_back(yaw_deg / 360.0);
  o.push_back(bearing / 360.0);
  o.push_back(tst::wrap_deg(yaw_deg - bearing) / 180.0);
  return o;
}

// DRA 14-D observation (spec section 3).
std::vector<double> dra14(const std::vector<double>& readings, double v, double w, double x,
                          double y, double yaw, double tx, double ty, bool round) {
  std::vector<double> o(readings);
  double heading = tst::wrap_rad(std::atan2(ty - y, tx - x) - yaw);
  double d = std::hypot(tx - x, ty - y);
  if (round) {
    guard_tie(heading, 1000.0);
    guard_tie(d, 100.0);
    heading = tst::py_round(heading * 1000.0) / 1000.0;
    d = tst::py_round(d * 100.0) / 100.0;
  }
  o.push_back(v);
  o.push_back(w);
  o.push_back(heading);
  o.push_back(d);
  return o;
}

// Compares an observation row with a reference; hand-made scenarios (strict) must be clear of
// rounding ties, random ones skip rows that are not.
void expect_obs(const float* got, const std::vector<double>& want, double tol,
                const std::string& what, bool strict = true) {
  if (g_near_tie) {
    g_near_tie = false;
    if (strict) ADD_FAILURE() << what << ": scenario near a rounding tie";
    return;
  }
  for (size_t k = 0; k < want.size(); ++k)
    EXPECT_NEAR(got[k], want[k], tol) << what << ": feature " << k;
}

const float* obs_row(const BatchEnv& env, int i) {
  return env.state().obs.data() + size_t(i) * env.obs_dim();
}
const float* final_row(const BatchEnv& env, int i) {
  return env.state().final_obs.data() + size_t(i) * env.obs_dim();
}

std::string fixed_target(double x, double y) {
  char buf[200];
  std::snprintf(buf, sizeof buf, "%.9g", x);
  const std::string xs = buf;
  std::snprintf(buf, sizeof buf, "%.9g", y);
  const std::string ys = buf;
  return "target.x_min=" + xs + ",target.x_max=" + xs + ",target.y_min=" + ys +
         ",target.y_max=" + ys;
}

// Overrides with a fixed target (split on commas).
std::vector<std::string> with_target(std::vector<std::string> ov, double x, double y) {
  std::string s = fixed_target(x, y);
  size_t p = 0;
  while (true) {
    const size_t q = s.find(',', p);
    ov.push_back(s.substr(p, q - p));
    if (q == std::string::npos) break;
    p = q + 1;
  }
  ov.push_back("target.reject=none");
  return ov;
}

}  // namespace

// --------------------------------------------------------------------------------------------
// Poses and actions.

TEST(EnvStep, StartPoseAndStraightStep) {
  auto env = tst::make_env("tb3_8x8_simple", {"run.n_envs=1", "sensor.noise=0"});
  const BatchState& st = env->state();
  EXPECT_EQ(st.x[0], 0.0f);
  EXPECT_EQ(st.y[0], 0.0f);
  EXPECT_EQ(st.yaw[0], 0.0f);
  EXPECT_EQ(env->obs_dim(), 16);
  tst::step_all(*env, 1.0f, 0.0f);
  EXPECT_NEAR(st.x[0], 0.05, 1e-6);  // 0.25 m/s for 0.2 s
  EXPECT_NEAR(st.y[0], 0.0, 1e-7);
  EXPECT_NEAR(st.yaw[0], 0.0, 1e-7);
  EXPECT_FLOAT_EQ(st.v[0], 0.25f);
  EXPECT_FLOAT_EQ(st.w[0], 0.0f);
  EXPECT_FLOAT_EQ(st.prev_a0[0], 1.0f);
  EXPECT_EQ(st.step_count[0], 1);
  EXPECT_NEAR(st.time[0], 0.2, 1e-6);
}

TEST(EnvStep, ArcsMatchClosedFormAndActionsClamp) {
  auto env =
      tst::make_env("tb3_8x8_simple", with_target({"run.n_envs=4", "sensor.noise=0"}, 3.0, 3.0));
  const BatchState& st = env->state();
  // Per instance: raw action, and the clamped one the spec implies (a0 in [0,1], a1 in [-1,1]).
  const float raw[4][2] = {{0.6f, 0.7f}, {2.0f, -3.0f}, {-0.5f, 0.25f}, {0.3f, -1.0f}};
  const double clamped[4][2] = {{0.6, 0.7}, {1.0, -1.0}, {0.0, 0.25}, {0.3, -1.0}};
  double x[4] = {0, 0, 0, 0}, y[4] = {0, 0, 0, 0}, yaw[4] = {0, 0, 0, 0};
  for (int k = 0; k < 6; ++k) {
    std::vector<float> a;
    for (int i = 0; i < 4; ++i) a.insert(a.end(), {raw[i][0], raw[i][1]});
    env->step(a);
    for (int i = 0; i < 4; ++i) {
      tst::arc(x[i], y[i], yaw[i], 0.25 * clamped[i][0], 1.0 * clamped[i][1], 0.2);
      ASSERT_EQ(st.outcome[i], 0);
      EXPECT_NEAR(st.x[i], x[i], 1e-5) << "instance " << i << " step " << k;
      EXPECT_NEAR(st.y[i], y[i], 1e-5) << "instance " << i << " step " << k;
      EXPECT_LT(tst::angle_diff(st.yaw[i], yaw[i]), 1e-5) << "instance " << i << " step " << k;
      EXPECT_NEAR(st.cos_yaw[i], std::cos(yaw[i]), 1e-5);
      EXPECT_NEAR(st.sin_yaw[i], std::sin(yaw[i]), 1e-5);
      EXPECT_FLOAT_EQ(st.prev_a0[i], float(clamped[i][0]));
      EXPECT_FLOAT_EQ(st.prev_a1[i], float(clamped[i][1]));
    }
  }
}

TEST(EnvStep, SubstepsFollowTheSameArc) {
  auto one = tst::make_env("tb3_8x8_simple", with_target({"run.n_envs=1", "sensor.noise=0"}, 3, 3));
  auto ten = tst::make_env(
      "tb3_8x8_simple", with_target({"run.n_envs=1", "sensor.noise=0", "sim.substeps=10"}, 3, 3));
  for (int k = 0; k < 10; ++k) {
    tst::step_all(*one, 0.8f, -0.6f);
    tst::step_all(*ten, 0.8f, -0.6f);
    ASSERT_NEAR(one->state().x[0], ten->state().x[0], 1e-5);
    ASSERT_NEAR(one->state().y[0], ten->state().y[0], 1e-5);
    ASSERT_LT(tst::angle_diff(one->state().yaw[0], ten->state().yaw[0]), 1e-5);
  }
}

TEST(EnvStep, DiffDriveClampsWheelsToTb3Limit) {
  // v_cmd = 0.25 m/s needs 7.58 rad/s; the Burger's 6.67 rad/s limit gives 0.22 m/s.
  auto env = tst::make_env(
      "tb3_8x8_simple",
      with_target({"run.n_envs=1", "sensor.noise=0", "robot.drive=diff_drive"}, 3, 3));
  tst::step_all(*env, 1.0f, 0.0f);
  const BatchState& st = env->state();
  EXPECT_NEAR(st.v[0], 0.033 * 6.67, 1e-6);
  EXPECT_NEAR(st.x[0], 0.033 * 6.67 * 0.2, 1e-6);
  EXPECT_NEAR(st.wheel_l[0], 6.67, 1e-5);
  EXPECT_NEAR(st.wheel_r[0], 6.67, 1e-5);
  // Turning in place at 1 rad/s: wheels at -+0.08/0.033 rad/s.
  tst::step_all(*env, 0.0f, 1.0f);
  EXPECT_NEAR(st.w[0], 1.0, 1e-5);
  EXPECT_NEAR(st.wheel_r[0], 0.08 / 0.033, 1e-4);
  EXPECT_NEAR(st.yaw[0], 0.2, 1e-5);
}

TEST(EnvStep, ContactRules) {
  // The robot (r = 0.105) starting 0.045 m from the wall face at 1.95, with the LiDAR rule
  // disabled (collision_range = 0): contact holds the robot back under the lidar rule and ends
  // the episode under the contact and either rules.
  const std::vector<std::string> base = {"run.n_envs=1", "sensor.noise=0", "start.x=1.8",
                                         "env.collision_range=0"};
  {
    auto env = tst::make_env("tb3_4x4_simple", with_target(base, -1.0, 0.0));
    tst::step_all(*env, 1.0f, 0.0f);
    EXPECT_EQ(env->state().outcome[0], 0);
    EXPECT_NEAR(env->state().x[0], 1.8, 1e-6) << "blocked at the previous position";
    EXPECT_EQ(env->state().step_count[0], 1);
  }
  for (const char* rule : {"env.collision_rule=contact", "env.collision_rule=either"}) {
    std::vector<std::string> ov = base;
    ov.push_back(rule);
    auto env = tst::make_env("tb3_4x4_simple", with_target(ov, -1.0, 0.0));
    tst::step_all(*env, 1.0f, 0.0f);
    EXPECT_EQ(env->state().outcome[0], kCollision) << rule;
    EXPECT_EQ(env->state().terminated[0], 1) << rule;
    EXPECT_FLOAT_EQ(env->state().reward[0], -100.0f) << rule;
    EXPECT_NEAR(env->state().x[0], 1.8, 1e-6) << rule << ": back at the start";
  }
  // Contact rule: a LiDAR reading below c_o alone does not end the episode.
  {
    std::vector<std::string> ov = {"run.n_envs=1", "sensor.noise=0", "start.x=1.75",
                                   "env.collision_rule=contact"};
    auto env = tst::make_env("tb3_4x4_simple", with_target(ov, -1.0, 0.0));
    tst::step_all(*env, 1.0f, 0.0f);  // front readings 0.185 < 0.2, no contact
    EXPECT_EQ(env->state().outcome[0], 0);
  }
}

// --------------------------------------------------------------------------------------------
// Reward and termination (spec section 4).

TEST(EnvReward, ProgressRewardFromSampledTarget) {
  for (int seed = 0; seed < 5; ++seed) {
    auto env = tst::make_env(
        "tb3_8x8_simple", {"run.n_envs=1", "sensor.noise=0", "run.seed=" + std::to_string(seed)});
    const BatchState& st = env->state();
    const double tx = st.target_x[0], ty = st.target_y[0];
    const double d0 = std::hypot(tx, ty);
    if (d0 < 0.5) continue;
    EXPECT_NEAR(st.prev_dist[0], d0, 1e-5);
    tst::step_all(*env, 1.0f, 0.0f);
    const double d1 = std::hypot(tx - 0.05, ty);
    EXPECT_EQ(st.outcome[0], 0);
    EXPECT_NEAR(st.reward[0], 500.0 * (d0 - d1), 2e-3)
        << "seed " << seed << " target " << tx << ", " << ty;
    EXPECT_NEAR(st.segment_return[0], 500.0 * (d0 - d1), 2e-3);
    // A second step along an arc.
    double x = 0.05, y = 0.0, yaw = 0.0;
    tst::arc(x, y, yaw, 0.25 * 0.5, -0.8, 0.2);
    tst::step_all(*env, 0.5f, -0.8f);
    const double d2 = std::hypot(tx - x, ty - y);
    EXPECT_NEAR(st.reward[0], 500.0 * (d1 - d2), 2e-3);
    EXPECT_NEAR(st.segment_return[0], 500.0 * (d0 - d2), 4e-3);
  }
}

namespace {

// One robot whose targets lie in a 4 x 4 cm square around (0.22, 0): one full-speed step from the
// start arrives (at most 0.191 m away).
std::unique_ptr<BatchEnv> arrival_env() {
  return tst::make_env("tb3_8x8_simple",
                       {"run.n_envs=1", "sensor.noise=0", "target.reject=none", "target.x_min=0.2",
                        "target.x_max=0.24", "target.y_min=-0.02", "target.y_max=0.02"});
}

}  // namespace

TEST(EnvReward, ArrivalKeepsPoseAndDrawsNewTarget) {
  // Targets drawn from a 4 x 4 cm square around (0.22, 0): after one 0.05 m step forward the
  // robot is at most 0.191 m from it.
  auto env = arrival_env();
  const BatchState& st = env->state();
  const double tx = st.target_x[0], ty = st.target_y[0];
  tst::step_all(*env, 1.0f, 0.0f);
  EXPECT_FLOAT_EQ(st.reward[0], 120.0f);
  EXPECT_EQ(st.terminated[0], 1);
  EXPECT_EQ(st.truncated[0], 0);
  EXPECT_EQ(st.outcome[0], kArrival);
  // The pose is kept; the step counter restarts; a new target is drawn.
  EXPECT_NEAR(st.x[0], 0.05, 1e-6);
  EXPECT_NEAR(st.y[0], 0.0, 1e-7);
  EXPECT_EQ(st.step_count[0], 0);
  EXPECT_EQ(st.episode[0], 0u);
  EXPECT_EQ(st.segment[0], 1u);
  EXPECT_FLOAT_EQ(st.prev_a0[0], 1.0f);  // no reset: the previous action stays
  EXPECT_TRUE(st.target_x[0] != float(tx) || st.target_y[0] != float(ty)) << "no new target";
  EXPECT_GE(st.target_x[0], 0.2f);
  EXPECT_LE(st.target_x[0], 0.24f);
  EXPECT_NEAR(st.prev_dist[0], std::hypot(st.target_x[0] - 0.05, st.target_y[0]), 1e-6)
      << "past distance is reset to the new target";
  EXPECT_FLOAT_EQ(st.segment_return[0], 0.0f);
  // Stand still: the new target is within 0.2 m too, so it arrives again.
  tst::step_all(*env, 0.0f, 0.0f);
  EXPECT_EQ(st.outcome[0], kArrival);
  EXPECT_EQ(st.segment[0], 2u);
}

TEST(EnvReward, ArrivalRadiusIsInclusive) {
  // d_t <= c_d arrives: target 0.5 ahead, c_d = 0.25, a 0.25 m step (all exact in float).
  auto env = tst::make_env(
      "tb3_8x8_simple",
      with_target({"run.n_envs=1", "sensor.noise=0", "env.arrival_radius=0.25", "robot.v_max=1.25"},
                  0.5, 0.0));
  tst::step_all(*env, 1.0f, 0.0f);  // 1.25 m/s * 0.2 s = 0.25 m: d = 0.25 exactly
  EXPECT_FLOAT_EQ(env->state().x[0], 0.25f);
  EXPECT_EQ(env->state().outcome[0], kArrival);
}

TEST(EnvReward, CollisionResetsToStart) {
  // Inner face at 1.95; start at x = 1.75 facing it. After one step the centre is at 1.80, the
  // sensor at 1.768, and the +-10 degree rays read 0.182 / cos(10 deg) = 0.185 < c_o = 0.2.
  auto env = tst::make_env(
      "tb3_4x4_simple", with_target({"run.n_envs=1", "sensor.noise=0", "start.x=1.75"}, -1.0, 0.0));
  const BatchState& st = env->state();
  const double r0 = *std::min_element(st.ranges_of(0), st.ranges_of(0) + st.n_readings);
  EXPECT_NEAR(r0, (1.95 - 1.718) / std::cos(10 * kDeg), 1e-5);
  tst::step_all(*env, 1.0f, 0.0f);
  EXPECT_FLOAT_EQ(st.reward[0], -100.0f);
  EXPECT_EQ(st.terminated[0], 1);
  EXPECT_EQ(st.truncated[0], 0);
  EXPECT_EQ(st.outcome[0], kCollision);
  EXPECT_NEAR(st.x[0], 1.75, 1e-6) << "back at the start pose";
  EXPECT_EQ(st.y[0], 0.0f);
  EXPECT_EQ(st.yaw[0], 0.0f);
  EXPECT_EQ(st.step_count[0], 0);
  EXPECT_EQ(st.episode[0], 1u);
  EXPECT_FLOAT_EQ(st.prev_a0[0], 0.0f);
  EXPECT_FLOAT_EQ(st.time[0], 0.0f);
  // The end state's observation: the front rays read 0.185 m (LILI divides by 1.8).
  const float* f = final_row(*env, 0);
  EXPECT_NEAR(f[4], (1.95 - 1.768) / std::cos(10 * kDeg) / 1.8, 1e-5);
  EXPECT_NEAR(f[5], (1.95 - 1.768) / std::cos(10 * kDeg) / 1.8, 1e-5);
  EXPECT_NEAR(f[12], 2.8 / 2.828, 1e-5);
  // After the reset the scan is the start pose's again.
  EXPECT_NEAR(obs_row(*env, 0)[4], r0 / 1.8, 1e-5);
}

TEST(EnvReward, TimeoutAfter800Steps) {
  auto env =
      tst::make_env("tb3_8x8_simple", with_target({"run.n_envs=1", "sensor.noise=0"}, 3.0, 3.0));
  const BatchState& st = env->state();
  for (int k = 1; k < 800; ++k) {
    tst::step_all(*env, 0.0f, 0.3f);  // spin in place: no progress, no collision
    ASSERT_EQ(st.outcome[0], 0) << "step " << k;
    ASSERT_EQ(st.truncated[0], 0);
    ASSERT_EQ(st.step_count[0], k);
    ASSERT_NEAR(st.reward[0], 0.0, 1e-4);
  }
  tst::step_all(*env, 0.0f, 0.3f);
  EXPECT_EQ(st.truncated[0], 1);
  EXPECT_EQ(st.terminated[0], 0);
  EXPECT_EQ(st.outcome[0], kTimeout);
  EXPECT_EQ(st.step_count[0], 0);
  EXPECT_EQ(st.yaw[0], 0.0f) << "back at the start pose";
  EXPECT_EQ(st.episode[0], 1u);
  // env.max_steps changes the cap.
  auto short_env =
      tst::make_env("tb3_8x8_simple",
                    with_target({"run.n_envs=1", "sensor.noise=0", "env.max_steps=5"}, 3.0, 3.0));
  for (int k = 1; k <= 4; ++k) {
    tst::step_all(*short_env, 0.0f, 0.0f);
    ASSERT_EQ(short_env->state().outcome[0], 0);
  }
  tst::step_all(*short_env, 0.0f, 0.0f);
  EXPECT_EQ(short_env->state().outcome[0], kTimeout);
  EXPECT_EQ(short_env->state().truncated[0], 1);
}

TEST(EnvReward, Seed002Eq5RegressConstant) {
  // c_r1 * dd when closer, c_r2 otherwise (reward.regress = 0, reward.regress_const = c_r2).
  const std::vector<std::string> base = {"run.n_envs=1", "sensor.noise=0", "reward.regress=0",
                                         "reward.regress_const=-3"};
  auto toward = tst::make_env("tb3_8x8_simple", with_target(base, 2.0, 0.0));
  tst::step_all(*toward, 1.0f, 0.0f);
  EXPECT_NEAR(toward->state().reward[0], 500.0 * 0.05, 2e-3);
  auto away = tst::make_env("tb3_8x8_simple", with_target(base, -2.0, 0.0));
  tst::step_all(*away, 1.0f, 0.0f);
  EXPECT_NEAR(away->state().reward[0], -3.0, 1e-6);
  tst::step_all(*away, 0.0f, 0.0f);  // dd = 0 counts as not closer
  EXPECT_NEAR(away->state().reward[0], -3.0, 1e-6);
  // The default regress = c_r: 500 * dd either way.
  auto plain =
      tst::make_env("tb3_8x8_simple", with_target({"run.n_envs=1", "sensor.noise=0"}, -2.0, 0.0));
  tst::step_all(*plain, 1.0f, 0.0f);
  EXPECT_NEAR(plain->state().reward[0], -500.0 * 0.05, 2e-3);
}

TEST(EnvReward, Seed000Eq13DistanceSign) {
  const std::vector<std::string> base = {"run.n_envs=1", "sensor.noise=0", "reward.progress=0",
                                         "reward.regress=0", "reward.g_dis=2"};
  auto toward = tst::make_env("tb3_8x8_simple", with_target(base, 2.0, 1.0));
  tst::step_all(*toward, 1.0f, 0.0f);
  EXPECT_NEAR(toward->state().reward[0], 2.0, 1e-6);
  auto away = tst::make_env("tb3_8x8_simple", with_target(base, -2.0, 1.0));
  tst::step_all(*away, 1.0f, 0.0f);
  EXPECT_NEAR(away->state().reward[0], -2.0, 1e-6);
  tst::step_all(*away, 0.0f, 1.0f);  // no progress: -g_dis
  EXPECT_NEAR(away->state().reward[0], -2.0, 1e-6);
  // Together with the default progress term: 500 dd + g_dis.
  auto both =
      tst::make_env("tb3_8x8_simple",
                    with_target({"run.n_envs=1", "sensor.noise=0", "reward.g_dis=2"}, 2.0, 0.0));
  tst::step_all(*both, 1.0f, 0.0f);
  EXPECT_NEAR(both->state().reward[0], 25.0 + 2.0, 2e-3);
}

TEST(EnvReward, Seed003Eq13DistanceAndObstacleTerms) {
  // tb3_8x8_complex after one step to (0.05, 0): distances to the four bars and four walls.
  const double alpha = 0.5, beta = 1.5, gamma = 0.8;
  const std::vector<std::string> base = {
      "run.n_envs=1",        "sensor.noise=0",      "reward.progress=0",        "reward.regress=0",
      "reward.distance=0.5", "reward.obstacle=1.5", "reward.obstacle_gamma=0.8"};
  auto env = tst::make_env("tb3_8x8_complex", with_target(base, 3.0, 3.0));
  tst::step_all(*env, 1.0f, 0.0f);
  const double dists[] = {1.85, 1.95, 1.9, 1.9, 3.85, 3.95, 3.9, 3.9};
  double sum = 0;
  for (double d : dists) sum += std::exp(-gamma * d);
  const double d1 = std::hypot(3.0 - 0.05, 3.0);
  EXPECT_NEAR(env->state().reward[0], -alpha * d1 - beta * sum, 1e-4);
  // Cross-check the hand distances with the map.
  double map_sum = 0;
  for (const Box& b : env->world().map.boxes())
    map_sum += std::exp(-gamma * tst::dist_box(0.05, 0.0, b));
  EXPECT_NEAR(map_sum, sum, 1e-6);
  // Plus the progress term when it is on.
  auto with_progress = tst::make_env(
      "tb3_8x8_complex", with_target({"run.n_envs=1", "sensor.noise=0", "reward.distance=0.5",
                                      "reward.obstacle=1.5", "reward.obstacle_gamma=0.8"},
                                     3.0, 3.0));
  tst::step_all(*with_progress, 1.0f, 0.0f);
  EXPECT_NEAR(with_progress->state().reward[0],
              500.0 * (std::sqrt(18.0) - d1) - alpha * d1 - beta * sum, 2e-3);
}

TEST(EnvReward, Seed003ObstacleTermCountsMovingObstacles) {
  // robotis_stage3: the first target is (0.6, 0); after one step the robot is at (0.05, 0) and
  // the cylinders have turned by 0.5 rad/s * 0.2 s = 0.1 rad.
  auto env = tst::make_env(
      "robotis_stage3", {"run.n_envs=1", "sensor.noise=0", "reward.progress=0", "reward.regress=0",
                         "reward.distance=2", "reward.obstacle=3", "reward.obstacle_gamma=1.5"});
  ASSERT_FLOAT_EQ(env->state().target_x[0], 0.6f);
  tst::step_all(*env, 1.0f, 0.0f);
  ASSERT_EQ(env->state().outcome[0], 0);
  double sum = 0;
  for (double d : {1.8, 1.9, 1.85, 1.85}) sum += std::exp(-1.5 * d);  // the four walls
  for (double sx : {-0.6, 0.6})
    for (double sy : {-0.6, 0.6}) {
      const double px = sx * std::cos(0.1) - sy * std::sin(0.1),
                   py = sx * std::sin(0.1) + sy * std::cos(0.1);
      sum += std::exp(-1.5 * (std::hypot(px - 0.05, py) - 0.15));
    }
  EXPECT_NEAR(env->state().reward[0], -2.0 * 0.55 - 3.0 * sum, 1e-4);
}

TEST(EnvReward, StepPenalty) {
  auto env =
      tst::make_env("tb3_8x8_simple",
                    with_target({"run.n_envs=1", "sensor.noise=0", "reward.step=-0.5"}, 2.0, 0.0));
  tst::step_all(*env, 1.0f, 0.0f);
  EXPECT_NEAR(env->state().reward[0], 25.0 - 0.5, 2e-3);
}

TEST(EnvReward, NonExclusiveSumsTerms) {
  // Arrival: 500 * (0.22 - 0.17) + 120 = 145 (exclusive: 120).
  for (bool exclusive : {true, false}) {
    auto env = tst::make_env("tb3_8x8_simple", with_target({"run.n_envs=1", "sensor.noise=0",
                                                            std::string("reward.exclusive=") +
                                                                (exclusive ? "true" : "false")},
                                                           0.22, 0.0));
    tst::step_all(*env, 1.0f, 0.0f);
    EXPECT_EQ(env->state().outcome[0], kArrival);
    EXPECT_NEAR(env->state().reward[0], exclusive ? 120.0 : 145.0, 2e-3) << exclusive;
  }
  // Collision moving away from the target: 500 * (2.75 - 2.80) - 100 = -125.
  for (bool exclusive : {true, false}) {
    auto env = tst::make_env(
        "tb3_4x4_simple",
        with_target({"run.n_envs=1", "sensor.noise=0", "start.x=1.75",
                     std::string("reward.exclusive=") + (exclusive ? "true" : "false")},
                    -1.0, 0.0));
    tst::step_all(*env, 1.0f, 0.0f);
    EXPECT_EQ(env->state().outcome[0], kCollision);
    EXPECT_NEAR(env->state().reward[0], exclusive ? -100.0 : -125.0, 2e-3) << exclusive;
  }
  // Custom terminal rewards (the paper's 100 / -120 reading).
  auto env = tst::make_env(
      "tb3_8x8_simple",
      with_target({"run.n_envs=1", "sensor.noise=0", "reward.arrive=100", "reward.collision=-120"},
                  0.22, 0.0));
  tst::step_all(*env, 1.0f, 0.0f);
  EXPECT_FLOAT_EQ(env->state().reward[0], 100.0f);
}

TEST(EnvReward, PerInstanceRewardColumns) {
  auto env =
      tst::make_env("tb3_8x8_simple", with_target({"run.n_envs=4", "sensor.noise=0"}, 2.0, 0.0));
  RewardWeights w1;
  w1.progress = 1000.0f;
  RewardWeights w2;
  w2.progress = 0.0f;
  w2.step = -7.0f;
  RewardWeights w3;
  w3.g_dis = 4.0f;
  env->set_reward_weights(1, w1);
  env->set_reward_weights(2, w2);
  env->set_reward_weights(3, w3);
  EXPECT_FLOAT_EQ(env->reward_weights(1).progress, 1000.0f);
  EXPECT_FLOAT_EQ(env->reward_weights(2).step, -7.0f);
  EXPECT_FLOAT_EQ(env->reward_weights(0).progress, 500.0f);
  tst::step_all(*env, 1.0f, 0.0f);
  const BatchState& st = env->state();
  EXPECT_NEAR(st.reward[0], 25.0, 2e-3);
  EXPECT_NEAR(st.reward[1], 50.0, 4e-3);
  EXPECT_NEAR(st.reward[2], -7.0, 1e-6);
  EXPECT_NEAR(st.reward[3], 29.0, 2e-3);
  // Terminal rewards per instance too: every instance arrives at a target 0.22 ahead.
  auto arr =
      tst::make_env("tb3_8x8_simple", with_target({"run.n_envs=2", "sensor.noise=0"}, 0.22, 0.0));
  RewardWeights big;
  big.arrive = 1000.0f;
  arr->set_reward_weights(1, big);
  tst::step_all(*arr, 1.0f, 0.0f);
  EXPECT_FLOAT_EQ(arr->state().reward[0], 120.0f);
  EXPECT_FLOAT_EQ(arr->state().reward[1], 1000.0f);
}

// --------------------------------------------------------------------------------------------
// Observations (spec section 3).

TEST(EnvObs, Ref16RoundedByHand) {
  auto env =
      tst::make_env("tb3_4x4_simple", with_target({"run.n_envs=1", "sensor.noise=0", "start.x=0.3",
                                                   "start.y=-0.2", "start.yaw=2.5"},
                                                  -1.23, 0.87));
  const BatchState& st = env->state();
  ASSERT_EQ(env->obs_dim(), 16);
  double x = 0.3, y = -0.2, yaw = 2.5;
  // Hand values at the start: yaw 143.24 deg -> 143; (dx, dy) = (-1.53, 1.07) -> (-1.5, 1.1).
  const float* o = obs_row(*env, 0);
  EXPECT_NEAR(o[13], 143.0 / 360.0, 1e-6);
  EXPECT_NEAR(o[14], (180.0 - std::atan(1.1 / 1.5) / kDeg) / 360.0, 1e-5);
  EXPECT_NEAR(o[12], std::hypot(-1.53, 1.07) / 2.828, 1e-5);
  EXPECT_EQ(o[10], 0.0f);
  EXPECT_EQ(o[11], 0.0f);
  expect_obs(
      o, ref16(room_readings(x, y, yaw, 1.95, 1.8), 1.8, 2.828, 0, 0, x, y, yaw, -1.23, 0.87, true),
      2e-5, "reset");
  const float acts[3][2] = {{0.6f, -0.4f}, {1.0f, 1.0f}, {0.2f, 0.9f}};
  for (const auto& a : acts) {
    tst::step_all(*env, a[0], a[1]);
    tst::arc(x, y, yaw, 0.25 * a[0], a[1], 0.2);
    ASSERT_NEAR(st.x[0], x, 1e-5);
    ASSERT_NEAR(st.y[0], y, 1e-5);
    expect_obs(obs_row(*env, 0),
               ref16(room_readings(x, y, yaw, 1.95, 1.8), 1.8, 2.828, a[0], a[1], x, y, yaw, -1.23,
                     0.87, true),
               2e-5, "after step");
  }
}

TEST(EnvObs, Ref16UnroundedByHand) {
  auto env = tst::make_env("tb3_8x8_complex",
                           with_target({"run.n_envs=1", "sensor.noise=0", "start.x=-0.4",
                                        "start.y=0.9", "start.yaw=-2.2", "obs.round_angles=false"},
                                       2.71, -3.02));
  double x = -0.4, y = 0.9, yaw = -2.2;
  const float* o = obs_row(*env, 0);
  EXPECT_NEAR(o[13], (360.0 - 2.2 / kDeg) / 360.0, 1e-6);  // 233.95 deg, unrounded
  for (int k = 0; k < 4; ++k) {
    tst::step_all(*env, 0.9f, 0.8f);
    tst::arc(x, y, yaw, 0.225, 0.8, 0.2);
  }
  const BatchState& st = env->state();
  ASSERT_NEAR(st.x[0], x, 1e-5);
  // Ranges here come from the env's own scan (the 8x8 complex room is not a plain square); the
  // scalar features are checked by hand.
  std::vector<double> readings(st.ranges_of(0), st.ranges_of(0) + 10);
  expect_obs(obs_row(*env, 0),
             ref16(readings, 3.5, 10.748, 0.9, 0.8, x, y, yaw, 2.71, -3.02, false), 2e-5,
             "unrounded");
}

TEST(EnvObs, Ref16ReadingsIn8x8ByHand) {
  // tb3_8x8_simple near a corner gives real readings (by hand, square room); from the origin
  // every wall is 3.95 m away, so all ten readings are the no-return value 3.5 -> 1.0.
  auto env =
      tst::make_env("tb3_8x8_simple", with_target({"run.n_envs=1", "sensor.noise=0", "start.x=3.0",
                                                   "start.y=-3.3", "start.yaw=-0.3"},
                                                  0.0, 0.0));
  const double x = 3.0, y = -3.3, yaw = -0.3;
  expect_obs(
      obs_row(*env, 0),
      ref16(room_readings(x, y, yaw, 3.95, 3.5), 3.5, 10.748, 0, 0, x, y, yaw, 0.0, 0.0, true),
      2e-5, "near a corner");
  auto centre = tst::make_env("tb3_8x8_simple", {"run.n_envs=1", "sensor.noise=0"});
  for (int k = 0; k < 10; ++k) EXPECT_FLOAT_EQ(obs_row(*centre, 0)[k], 1.0f) << k;
}

TEST(EnvObs, RoundHalfEvenOnTargetOffset) {
  // dx = 1.25 and dy = -0.25 are exact ties: Python's round gives (1.2, -0.2), so the bearing
  // is atan2(-0.2, 1.2) = 350.54 deg (half away from zero would give 346.99 deg).
  auto env =
      tst::make_env("tb3_8x8_simple", with_target({"run.n_envs=1", "sensor.noise=0"}, 1.25, -0.25));
  const double bearing = 360.0 + std::atan2(-0.2, 1.2) / kDeg;
  EXPECT_NEAR(obs_row(*env, 0)[14], bearing / 360.0, 1e-6);
  EXPECT_NEAR(obs_row(*env, 0)[15], tst::wrap_deg(0.0 - bearing) / 180.0, 1e-6);
  auto env2 =
      tst::make_env("tb3_8x8_simple", with_target({"run.n_envs=1", "sensor.noise=0"}, 0.25, 0.75));
  EXPECT_NEAR(obs_row(*env2, 0)[14], std::atan2(0.8, 0.2) / kDeg / 360.0, 1e-6);
}

TEST(EnvObs, DeltaWrapsToPlusMinus180) {
  // yaw -0.2 rad -> -11.46 -> -11 -> 349 deg; target at bearing ~8.5 deg: delta -19.5 deg.
  const double tx = 2.0 * std::cos(10 * kDeg), ty = 2.0 * std::sin(10 * kDeg);
  auto a = tst::make_env("tb3_8x8_simple",
                         with_target({"run.n_envs=1", "sensor.noise=0", "start.yaw=-0.2"}, tx, ty));
  const double bearing_a = std::atan2(0.3, 2.0) / kDeg;
  EXPECT_NEAR(obs_row(*a, 0)[13], 349.0 / 360.0, 1e-6);
  EXPECT_NEAR(obs_row(*a, 0)[15], (349.0 - bearing_a - 360.0) / 180.0, 1e-6);
  auto b = tst::make_env("tb3_8x8_simple",
                         with_target({"run.n_envs=1", "sensor.noise=0", "start.yaw=0.2"}, tx, -ty));
  const double bearing_b = 360.0 + std::atan2(-0.3, 2.0) / kDeg;
  EXPECT_NEAR(obs_row(*b, 0)[13], 11.0 / 360.0, 1e-6);
  EXPECT_NEAR(obs_row(*b, 0)[15], (11.0 - bearing_b + 360.0) / 180.0, 1e-6);
}

TEST(EnvObs, Dra14ByHand) {
  for (bool round : {true, false}) {
    auto env =
        tst::make_env("tb3_4x4_simple",
                      with_target({"run.n_envs=1", "sensor.noise=0", "obs.layout=dra14",
                                   "start.x=-0.5", "start.y=0.4", "start.yaw=1.1",
                                   std::string("obs.round_angles=") + (round ? "true" : "false")},
                                  1.37, -0.61));
    ASSERT_EQ(env->obs_dim(), 14);
    double x = -0.5, y = 0.4, yaw = 1.1;
    expect_obs(obs_row(*env, 0),
               dra14(room_readings(x, y, yaw, 1.95, 1.8), 0, 0, x, y, yaw, 1.37, -0.61, round),
               2e-5, "reset");
    tst::step_all(*env, 0.6f, -0.4f);
    tst::arc(x, y, yaw, 0.15, -0.4, 0.2);
    expect_obs(
        obs_row(*env, 0),
        dra14(room_readings(x, y, yaw, 1.95, 1.8), 0.15, -0.4, x, y, yaw, 1.37, -0.61, round), 2e-5,
        round ? "rounded" : "unrounded");
  }
  // With 30 rays pooled by 3 the layout still has 10 + 4 entries.
  auto pooled = tst::make_env(
      "tb3_4x4_simple", {"run.n_envs=1", "obs.layout=dra14", "sensor.n_rays=30", "sensor.pool=3"});
  EXPECT_EQ(pooled->obs_dim(), 14);
  auto pooled16 =
      tst::make_env("tb3_4x4_simple", {"run.n_envs=1", "sensor.n_rays=30", "sensor.pool=3"});
  EXPECT_EQ(pooled16->obs_dim(), 16);
}

TEST(EnvObs, FinalObsOnTimeoutHoldsEndState) {
  // env.max_steps = 1: every step times out. final_obs describes the moved robot and the old
  // target; obs the start pose, a fresh scan, zero previous action and the new target.
  auto env = tst::make_env("tb3_4x4_simple", {"run.n_envs=3", "sensor.noise=0", "env.max_steps=1",
                                              "env.arrival_radius=0"});
  const BatchState& st = env->state();
  for (int k = 0; k < 5; ++k) {
    std::vector<double> old_tx(3), old_ty(3);
    for (int i = 0; i < 3; ++i) {
      old_tx[i] = st.target_x[i];
      old_ty[i] = st.target_y[i];
    }
    tst::step_all(*env, 1.0f, 0.5f);
    double x = 0, y = 0, yaw = 0;
    tst::arc(x, y, yaw, 0.25, 0.5, 0.2);
    for (int i = 0; i < 3; ++i) {
      ASSERT_EQ(st.outcome[i], kTimeout);
      EXPECT_NE(st.target_x[i], float(old_tx[i])) << "a new target";
      expect_obs(final_row(*env, i),
                 ref16(room_readings(x, y, yaw, 1.95, 1.8), 1.8, 2.828, 1.0, 0.5, x, y, yaw,
                       old_tx[i], old_ty[i], true),
                 2e-5, "final_obs", false);
      expect_obs(obs_row(*env, i),
                 ref16(room_readings(0, 0, 0, 1.95, 1.8), 1.8, 2.828, 0, 0, 0, 0, 0, st.target_x[i],
                       st.target_y[i], true),
                 2e-5, "obs after reset", false);
    }
  }
}

TEST(EnvObs, FinalObsOnArrivalHoldsOldTarget) {
  auto env = arrival_env();
  const BatchState& st = env->state();
  const double tx = st.target_x[0], ty = st.target_y[0];
  tst::step_all(*env, 1.0f, 0.0f);
  ASSERT_EQ(st.outcome[0], kArrival);
  const float* f = final_row(*env, 0);
  const float* o = obs_row(*env, 0);
  EXPECT_NEAR(f[12], std::hypot(tx - 0.05, ty) / 10.748, 1e-6) << "final_obs: old target";
  EXPECT_NEAR(o[12], std::hypot(st.target_x[0] - 0.05, st.target_y[0]) / 10.748, 1e-6)
      << "obs: new target";
  // Same pose, same scan, same previous action in both.
  for (int k = 0; k < 12; ++k) EXPECT_FLOAT_EQ(f[k], o[k]) << k;
  EXPECT_FLOAT_EQ(f[10], 1.0f);
}

TEST(EnvObs, ObserveMatchesObsBlockInBatches) {
  // The block BatchEnv writes (after auto-reset) equals observe(i) on the current state, bit
  // for bit, for a batch spanning several chunks with random actions and every kind of
  // outcome: from the ray-major scan (small static maps, which writes the rows itself) and
  // from the one-robot-at-a-time path (moving obstacles), every layout, pooled and 30-ray
  // scans, a noisy target detector.
  const std::vector<std::vector<std::string>> variants = {
      {}, {"sensor.n_rays=30"}, {"sensor.n_rays=30", "sensor.pool=3"}, {"target.noise=0.05"}};
  for (const char* world : {"robotis_stage3", "tb3_8x8_complex", "tb3_4x4_complex"})
    for (const auto& variant : variants)
      for (const char* layout : {"obs.layout=ref16", "obs.layout=dra14"}) {
        std::vector<std::string> keys = {"run.n_envs=150", layout, "env.max_steps=40"};
        keys.insert(keys.end(), variant.begin(), variant.end());
        auto env = tst::make_env(world, keys);
        std::vector<float> out(size_t(env->obs_dim()));
        std::vector<float> a(300);
        for (int k = 0; k < tst::scaled(60, 15); ++k) {
          CounterRng rng(stream_key(5, uint64_t(k)));
          for (float& v : a) v = rng.uniform(-1.0f, 1.2f);
          env->step(a);
          for (int i = 0; i < env->n_envs(); ++i) {
            env->observe(i, out.data());
            const float* row = obs_row(*env, i);
            for (int j = 0; j < env->obs_dim(); ++j)
              ASSERT_EQ(out[j], row[j]) << world << " " << layout << " " << variant.size()
                                        << " step " << k << " env " << i << " feature " << j;
          }
        }
      }
}

// --------------------------------------------------------------------------------------------
// Target sampling (spec section 1.4).

namespace {

bool in_nav_box(double x, double y, double lo, double hi, double c, double eps) {
  // Strictly inside by eps (boundary points are ambiguous in float).
  auto band = [&](double v) { return std::fabs(v) > lo + eps && std::fabs(v) < hi - eps; };
  return (band(x) && std::fabs(y) < c - eps) || (std::fabs(x) < c - eps && band(y));
}

struct Targets {
  std::vector<std::vector<Vec2>> per_env;  // in order, the first one included
};

// Steps `steps` times with zero actions, recording each instance's target after every step.
Targets collect_targets(BatchEnv& env, int steps) {
  Targets t;
  t.per_env.resize(size_t(env.n_envs()));
  for (int i = 0; i < env.n_envs(); ++i)
    t.per_env[i].push_back({env.state().target_x[i], env.state().target_y[i]});
  for (int k = 0; k < steps; ++k) {
    tst::step_all(env, 0.0f, 0.0f);
    for (int i = 0; i < env.n_envs(); ++i) {
      if (env.state().outcome[i] == kNoOutcome) continue;
      t.per_env[i].push_back({env.state().target_x[i], env.state().target_y[i]});
    }
  }
  return t;
}

}  // namespace

TEST(EnvTargets, Nav8x8UniformMinusBarBoxes) {
  for (const char* world : {"tb3_8x8_simple", "tb3_8x8_complex"}) {
    auto env = tst::make_env(world, {"run.n_envs=64", "env.max_steps=1"});
    const Targets t = collect_targets(*env, 60);
    int n = 0, between = 0;
    double lo_x = 1e9, hi_x = -1e9;
    for (const auto& seq : t.per_env)
      for (const Vec2& p : seq) {
        ++n;
        ASSERT_GE(p.x, -3.6f) << world;
        ASSERT_LE(p.x, 3.6f) << world;
        ASSERT_GE(p.y, -3.6f) << world;
        ASSERT_LE(p.y, 3.6f) << world;
        ASSERT_FALSE(in_nav_box(p.x, p.y, 1.7, 2.3, 1.2, 1e-6))
            << world << ": target (" << p.x << ", " << p.y << ") inside a bar box";
        between += in_nav_box(p.x, p.y, 1.6, 2.4, 1.4, 1e-6);
        lo_x = std::min(lo_x, double(p.x));
        hi_x = std::max(hi_x, double(p.x));
      }
    EXPECT_GE(n, 3800) << world;
    EXPECT_LT(lo_x, -3.5);
    EXPECT_GT(hi_x, 3.5);
    // First targets of episodes use the narrower reset boxes: some land in the ring that only
    // the respawn boxes exclude (about 7 % of the area).
    EXPECT_GT(between, n / 40) << world;
  }
}

TEST(EnvTargets, NavRespawnAfterArrivalUsesWiderBoxes) {
  // env.arrival_radius = 100: every step is an arrival, so every later target is a respawn.
  auto env = tst::make_env("tb3_8x8_complex", {"run.n_envs=64", "env.arrival_radius=100"});
  const Targets t = collect_targets(*env, 60);
  int n = 0;
  for (const auto& seq : t.per_env)
    for (size_t k = 1; k < seq.size(); ++k) {
      const Vec2 p = seq[k];
      ++n;
      ASSERT_LE(std::fabs(p.x), 3.6f);
      ASSERT_LE(std::fabs(p.y), 3.6f);
      ASSERT_FALSE(in_nav_box(p.x, p.y, 1.6, 2.4, 1.4, 1e-6))
          << "respawn target (" << p.x << ", " << p.y << ") inside a 1.6-2.4 / 1.4 box";
    }
  EXPECT_GE(n, 3800);
  EXPECT_EQ(env->state().episode[0], 0u);
  EXPECT_GE(env->state().segment[0], 60u);
}

TEST(EnvTargets, Lili4x4UniformWithoutRejection) {
  for (const char* world : {"tb3_4x4_simple", "tb3_4x4_complex"}) {
    auto env = tst::make_env(world, {"run.n_envs=64", "env.max_steps=1"});
    const Targets t = collect_targets(*env, 60);
    int n = 0, on_bar = 0;
    for (const auto& seq : t.per_env)
      for (const Vec2& p : seq) {
        ++n;
        ASSERT_LE(std::fabs(p.x), 1.8f) << world;
        ASSERT_LE(std::fabs(p.y), 1.8f) << world;
        // Near the complex world's bars (|x| in [0.9, 1.1], |y| <= 0.5 and transposed).
        on_bar += (std::fabs(std::fabs(p.x) - 1.0) < 0.1 && std::fabs(p.y) < 0.5) ||
                  (std::fabs(std::fabs(p.y) - 1.0) < 0.1 && std::fabs(p.x) < 0.5);
      }
    EXPECT_GE(n, 3800);
    EXPECT_GT(on_bar, n / 50) << world << ": LILI applies no rejection";
  }
}

TEST(EnvTargets, RobotisGridWithExclusions) {
  for (const char* world : {"robotis_stage1", "robotis_stage2", "robotis_stage3"}) {
    // RML's respawnGoal applies the obstacle boxes in every stage 1-3 (the code path is shared),
    // including stage 1, which has no obstacles.
    const bool obstacles = true;
    auto env = tst::make_env(world, {"run.n_envs=64", "env.max_steps=1"});
    // The first target of the run is (0.6, 0).
    for (int i = 0; i < env->n_envs(); ++i) {
      ASSERT_FLOAT_EQ(env->state().target_x[i], 0.6f);
      ASSERT_FLOAT_EQ(env->state().target_y[i], 0.0f);
    }
    const Targets t = collect_targets(*env, 60);
    std::set<std::pair<int, int>> cells;
    int n = 0, near_origin = 0, near_obstacle = 0, near_previous = 0;
    std::string first_origin, first_obstacle, first_previous;
    auto text = [](const Vec2& p) {
      char b[100];
      std::snprintf(b, sizeof b, "(%.9g, %.9g)", p.x, p.y);
      return std::string(b);
    };
    for (const auto& seq : t.per_env) {
      for (size_t k = 0; k < seq.size(); ++k) {
        const Vec2 p = seq[k];
        ++n;
        const double gx = p.x * 10.0, gy = p.y * 10.0;
        const int ix = int(std::lround(gx)), iy = int(std::lround(gy));
        ASSERT_NEAR(gx, ix, 1e-4) << world << ": off the 0.1 grid: " << p.x;
        ASSERT_NEAR(gy, iy, 1e-4) << world << ": off the 0.1 grid: " << p.y;
        ASSERT_LE(std::abs(ix), 12) << world;
        ASSERT_LE(std::abs(iy), 12) << world;
        cells.insert({ix, iy});
        // In grid units a 0.4 m box is |d| <= 4 (inclusive, as RML's abs(...) <= 0.4).
        if (std::abs(ix) <= 4 && std::abs(iy) <= 4 && near_origin++ == 0) first_origin = text(p);
        if (obstacles)
          for (int cx : {-6, 6})
            for (int cy : {-6, 6})
              if (std::abs(ix - cx) <= 4 && std::abs(iy - cy) <= 4 && near_obstacle++ == 0)
                first_obstacle = text(p);
        if (k > 0) {
          // Never both |dx| < 1 and |dy| < 1 from the previous goal.
          const int px = int(std::lround(seq[k - 1].x * 10.0)),
                    py = int(std::lround(seq[k - 1].y * 10.0));
          if (std::abs(ix - px) < 10 && std::abs(iy - py) < 10 && near_previous++ == 0)
            first_previous = text(p) + " after " + text(seq[k - 1]);
        }
      }
    }
    EXPECT_EQ(near_origin, 0) << world << ": " << near_origin << " of " << n
                              << " targets within the 0.4 m box of the origin, e.g. "
                              << first_origin;
    EXPECT_EQ(near_obstacle, 0) << world << ": " << near_obstacle << " of " << n
                                << " targets within a 0.4 m box of an obstacle, e.g. "
                                << first_obstacle;
    EXPECT_EQ(near_previous, 0) << world << ": " << near_previous << " of " << n
                                << " targets within the 1 m box of the previous goal, e.g. "
                                << first_previous;
    EXPECT_GE(n, 3800);
    EXPECT_GT(cells.size(), 100u) << world;  // the grid is well covered
  }
}

TEST(EnvTargets, RobotisFirstTargetAfterReset) {
  auto env = tst::make_env("robotis_stage2", {"run.n_envs=4", "env.max_steps=1"});
  tst::step_all(*env, 0.0f, 0.0f);
  EXPECT_FALSE(env->state().target_x[0] == 0.6f && env->state().target_y[0] == 0.0f &&
               env->state().target_x[1] == 0.6f && env->state().target_y[1] == 0.0f)
      << "later targets are drawn";
  env->reset(99);
  for (int i = 0; i < 4; ++i) {
    EXPECT_FLOAT_EQ(env->state().target_x[i], 0.6f);
    EXPECT_FLOAT_EQ(env->state().target_y[i], 0.0f);
    EXPECT_EQ(env->state().episode[i], 0u);
  }
}

TEST(EnvTargets, Stage4GoalListNeverRepeats) {
  auto env = tst::make_env("robotis_stage4", {"run.n_envs=64", "env.max_steps=1"});
  const std::vector<Vec2>& goals = env->world().goal_list;
  ASSERT_EQ(goals.size(), 13u);
  const Targets t = collect_targets(*env, 60);
  std::vector<int> hist(13, 0);
  int n = 0;
  for (const auto& seq : t.per_env) {
    int prev = -1;
    for (const Vec2& p : seq) {
      int idx = -1;
      for (int k = 0; k < 13; ++k)
        if (std::fabs(p.x - goals[k].x) < 1e-6f && std::fabs(p.y - goals[k].y) < 1e-6f) idx = k;
      ASSERT_GE(idx, 0) << "target (" << p.x << ", " << p.y << ") not in the goal list";
      ASSERT_NE(idx, prev) << "the same goal twice in a row";
      prev = idx;
      ++hist[idx];
      ++n;
    }
  }
  EXPECT_GE(n, 3800);
  for (int k = 0; k < 13; ++k) EXPECT_GT(hist[k], n / 13 / 2) << "goal " << k << " is rare";
}

// --------------------------------------------------------------------------------------------
// Determinism.

namespace {

uint64_t run_hash(const std::string& world, int n_envs, int steps, int threads, uint64_t seed,
                  int* outcomes = nullptr, std::vector<std::string> extra = {}) {
  set_thread_budget(threads);
  extra.push_back("run.n_envs=" + std::to_string(n_envs));
  extra.push_back("run.seed=" + std::to_string(seed));
  auto env = tst::make_env(world, extra);
  // The step must really run on the threads asked for (it uses fewer on small batches).
  if (threads > 1) {
    EXPECT_GT(env->threads_for_step(), 1) << world << " with " << n_envs;
  }
  std::vector<float> a(size_t(n_envs) * 2);
  int count = 0;
  for (int k = 0; k < steps; ++k) {
    CounterRng rng(stream_key(0xac7, uint64_t(k)));
    for (int i = 0; i < n_envs; ++i) {
      a[2 * i] = rng.uniform(-0.2f, 1.2f);
      a[2 * i + 1] = rng.uniform(-1.2f, 1.2f);
    }
    env->step(a);
    for (int i = 0; i < n_envs; ++i) count += env->state().outcome[i] != 0;
  }
  set_thread_budget(1);
  if (outcomes) *outcomes = count;
  return env->state().hash();
}

}  // namespace

TEST(EnvDeterminism, SameHashForOneAndTwoThreadsAndRepeats) {
  // 600 instances: enough for the step to use two threads at 10 rays (256 per thread at least).
  const int n = 600, steps = tst::scaled(1000, 120);
  for (const char* world : {"robotis_stage3", "tb3_8x8_complex"}) {
    int outcomes = 0;
    const uint64_t h1 = run_hash(world, n, steps, 1, 7, &outcomes);
    const uint64_t h2 = run_hash(world, n, steps, 2, 7);
    const uint64_t h1b = run_hash(world, n, steps, 1, 7);
    EXPECT_EQ(h1, h2) << world << ": 1 vs 2 threads";
    EXPECT_EQ(h1, h1b) << world << ": two runs";
    EXPECT_GT(outcomes, n / 10) << world << ": the run should contain resets";
    const uint64_t other = run_hash(world, n, steps, 1, 8);
    EXPECT_NE(h1, other) << world << ": different seeds";
  }
}

// step(actions) copies each chunk's actions on the thread that steps it; writing the block and
// calling step(), or passing the block itself to step(actions), must give the same states.
TEST(EnvDeterminism, ActionsBySpanOrBlockAgree) {
  tst::BudgetGuard budget(2);
  const int n = 600, steps = tst::scaled(200, 40);
  const std::vector<std::string> extra = {"run.n_envs=" + std::to_string(n)};
  auto by_span = tst::make_env("tb3_8x8_complex", extra);
  auto by_block = tst::make_env("tb3_8x8_complex", extra);
  auto aliased = tst::make_env("tb3_8x8_complex", extra);
  ASSERT_GT(by_span->threads_for_step(), 1);
  std::vector<float> a(size_t(n) * 2);
  for (int k = 0; k < steps; ++k) {
    CounterRng rng(stream_key(0xb10c, uint64_t(k)));
    for (float& v : a) v = rng.uniform(-1.0f, 1.0f);
    by_span->step(a);
    std::copy(a.begin(), a.end(), by_block->action_block());
    by_block->step();
    std::copy(a.begin(), a.end(), aliased->action_block());
    aliased->step({aliased->action_block(), a.size()});
    ASSERT_EQ(by_span->state().hash(), by_block->state().hash()) << "step " << k;
    ASSERT_EQ(by_span->state().hash(), aliased->state().hash()) << "step " << k;
  }
}

// The columns other than the exported blocks are split into one part per thread share
// (core/split_column.hpp). A thread budget that changes between steps moves them to the new
// parts; the run must go on exactly as on one thread, and a checkpoint taken on two threads must
// restore on one.
TEST(EnvDeterminism, SplitColumnsFollowTheThreadBudget) {
  const int n = 1000, steps = tst::scaled(90, 30);
  const std::vector<std::string> extra = {"run.n_envs=" + std::to_string(n), "env.max_steps=20"};
  tst::BudgetGuard budget(1);
  auto ref = tst::make_env("robotis_stage3", extra);
  set_thread_budget(2);
  auto env = tst::make_env("robotis_stage3", extra);
  ASSERT_EQ(env->threads_for_step(), 2);
  ASSERT_EQ(env->state().part_rows, 512);  // 8 chunks of 128, 4 per thread
  EXPECT_EQ(env->state().x.parts(), 2u);
  std::vector<float> a(size_t(n) * 2);
  std::vector<std::pair<std::string, std::string>> saved;
  for (int k = 0; k < steps; ++k) {
    CounterRng rng(stream_key(0x5911, uint64_t(k)));
    for (float& v : a) v = rng.uniform(-0.2f, 1.2f);
    set_thread_budget(1);
    ref->step(a);
    set_thread_budget(k / 10 % 2 == 0 ? 2 : 1);  // 10 steps on two threads, 10 on one, ...
    env->step(a);
    EXPECT_EQ(env->state().x.parts(), k / 10 % 2 == 0 ? 2u : 1u) << "step " << k;
    ASSERT_EQ(env->state().hash(), ref->state().hash()) << "step " << k;
    if (k == steps / 2) {
      set_thread_budget(2);
      env->step(a), ref->step(a);  // on two threads: split columns
      ASSERT_EQ(env->state().x.parts(), 2u);
      saved = env->save_state();
      EXPECT_EQ(saved, ref->save_state()) << "a checkpoint holds the elements, not the layout";
    }
  }
  set_thread_budget(1);
  auto restored = tst::make_env("robotis_stage3", extra);
  restored->restore_state(env->seed(), saved);
  EXPECT_EQ(restored->save_state(), saved);
}

TEST(EnvDeterminism, ChunkingDoesNotChangeResults) {
  // The chunk size follows the thread budget: with 360 rays, 200 instances split into chunks of
  // 64, 48 and 32 for 2, 3 and 4 threads (one thread: 112). Every split must give the same state.
  const int steps = tst::scaled(150, 40);
  const std::vector<std::string> rays360 = {"sensor.n_rays=360", "sensor.fov_deg=360"};
  for (const char* world : {"robotis_stage3_boxes", "robotis_stage4", "tb3_4x4_complex"}) {
    const uint64_t h1 = run_hash(world, 200, steps, 1, 3, nullptr, rays360);
    for (int t : {2, 3, 4})
      EXPECT_EQ(run_hash(world, 200, steps, t, 3, nullptr, rays360), h1)
          << world << ", " << t << " threads";
  }
}

// A robot's results depend on its own index and seed only, so robot i of a batch of 11 (below
// the ray-major group size: every scan one robot at a time) and of a batch of 150 (ray-major
// groups of 16, then a tail of 6 one at a time) must agree bit for bit after every step: pose,
// readings, observation (written by the ray-major scan), final observation, reward, outcome,
// the detected target and the noise counters. Worlds: boxes only (TB3), boxes and circles
// (robotis_stage2), moving obstacles (robotis_stage3: one robot at a time everywhere).
TEST(EnvRayMajor, SameBitsAsOneRobotAtATime) {
  const std::vector<std::vector<std::string>> variants = {
      {"obs.layout=ref16"},
      {"obs.layout=dra14", "target.noise=0.05"},
      {"sensor.n_rays=30", "sensor.pool=3", "obs.layout=ref16"},
      {"sensor.n_rays=30", "obs.layout=ref16", "sensor.range_min=0"}};
  auto bits = [](float v) { return std::bit_cast<uint32_t>(v); };
  for (const char* world :
       {"tb3_8x8_complex", "tb3_4x4_simple", "robotis_stage2", "robotis_stage3"})
    for (const auto& variant : variants) {
      std::vector<std::string> keys = variant;
      keys.push_back("env.max_steps=12");  // timeouts within the shortest (sanitizer) run
      auto small_keys = keys, big_keys = keys;
      small_keys.push_back("run.n_envs=11");
      big_keys.push_back("run.n_envs=150");
      auto small = tst::make_env(world, small_keys), big = tst::make_env(world, big_keys);
      const int od = small->obs_dim();
      int outcomes = 0;
      for (int k = 0; k < tst::scaled(80, 30); ++k) {
        std::vector<float> a(300);
        for (int i = 0; i < 150; ++i) {
          CounterRng rng(stream_key(0x5a, uint64_t(i), uint64_t(k)));
          a[2 * i] = rng.uniform(-0.2f, 1.2f), a[2 * i + 1] = rng.uniform(-1.2f, 1.2f);
        }
        big->step(a);
        small->step(std::span<const float>(a.data(), 22));
        const BatchState &s = small->state(), &b = big->state();
        for (int i = 0; i < 11; ++i) {
          const std::string at = std::string(world) + " " + keys[0] + " step " + std::to_string(k) +
                                 " env " + std::to_string(i);
          outcomes += s.outcome[i] != 0;
          ASSERT_EQ(s.outcome[i], b.outcome[i]) << at;
          ASSERT_EQ(bits(s.reward[i]), bits(b.reward[i])) << at;
          ASSERT_EQ(bits(s.x[i]), bits(b.x[i])) << at;
          ASSERT_EQ(bits(s.seen_x[i]), bits(b.seen_x[i])) << at;
          ASSERT_EQ(s.rng_counter[i], b.rng_counter[i]) << at;
          for (int r = 0; r < s.ranges_stride; ++r)
            ASSERT_EQ(bits(s.ranges_of(i)[r]), bits(b.ranges_of(i)[r])) << at << " reading " << r;
          for (int j = 0; j < od; ++j) {
            ASSERT_EQ(bits(s.obs[size_t(i) * od + j]), bits(b.obs[size_t(i) * od + j]))
                << at << " obs " << j;
            ASSERT_EQ(bits(s.final_obs[size_t(i) * od + j]), bits(b.final_obs[size_t(i) * od + j]))
                << at << " final_obs " << j;
          }
        }
      }
      EXPECT_GT(outcomes, 5) << world << ": the run should contain resets";
    }
}

TEST(EnvDeterminism, BroadphaseDoesNotChangeResults) {
  // bench_dense64 has 68 colliders in an 8 x 8 m room: auto keeps it flat (the sensor sees most
  // of the room); the tree is forced on for the comparison.
  auto with_tree = tst::make_env("bench_dense64", {"run.n_envs=64", "map.broadphase=on"});
  auto auto_tree = tst::make_env("bench_dense64", {"run.n_envs=64"});
  auto flat = tst::make_env("bench_dense64", {"run.n_envs=64", "map.broadphase=off"});
  ASSERT_NE(with_tree->world().map.broadphase(), nullptr);
  ASSERT_EQ(auto_tree->world().map.broadphase(), nullptr);
  ASSERT_EQ(flat->world().map.broadphase(), nullptr);
  int outcomes = 0;
  for (int k = 0; k < tst::scaled(300, 200); ++k) {
    CounterRng rng(stream_key(0xb0, uint64_t(k)));
    std::vector<float> a(128);
    for (float& v : a) v = rng.uniform(0.0f, 1.0f);
    with_tree->step(a);
    auto_tree->step(a);
    flat->step(a);
    for (int i = 0; i < 64; ++i) outcomes += flat->state().outcome[i] != 0;
    ASSERT_EQ(with_tree->state().hash(), flat->state().hash()) << "step " << k;
    ASSERT_EQ(auto_tree->state().hash(), flat->state().hash()) << "step " << k;
  }
  EXPECT_GT(outcomes, 10);
}

TEST(EnvDeterminism, ResetReproducesTheRun) {
  auto env = tst::make_env("robotis_stage3", {"run.n_envs=70"});
  const uint64_t h0 = env->state().hash();
  for (int k = 0; k < 30; ++k) tst::step_all(*env, 0.7f, 0.3f);
  const uint64_t h30 = env->state().hash();
  EXPECT_NE(h0, h30);
  env->reset(0);
  EXPECT_EQ(env->state().hash(), h0) << "reset(seed) restores the initial state";
  for (int k = 0; k < 30; ++k) tst::step_all(*env, 0.7f, 0.3f);
  EXPECT_EQ(env->state().hash(), h30);
  env->reset(1);
  EXPECT_NE(env->state().hash(), h0);
}

TEST(EnvDeterminism, InstancesAreIndependentOfBatchSize) {
  // Instance i's trajectory depends only on its own streams: the first 10 instances of a batch
  // of 10 and of a batch of 130 agree.
  auto small = tst::make_env("tb3_8x8_complex", {"run.n_envs=10"});
  auto big = tst::make_env("tb3_8x8_complex", {"run.n_envs=130"});
  for (int k = 0; k < 100; ++k) {
    tst::step_all(*small, 0.9f, 0.4f);
    tst::step_all(*big, 0.9f, 0.4f);
  }
  for (int i = 0; i < 10; ++i) {
    EXPECT_NEAR(small->state().x[i], big->state().x[i], 1e-5) << i;
    EXPECT_EQ(small->state().target_x[i], big->state().target_x[i]) << i;
    EXPECT_EQ(small->state().episode[i], big->state().episode[i]) << i;
    for (int j = 0; j < 16; ++j) EXPECT_NEAR(obs_row(*small, i)[j], obs_row(*big, i)[j], 1e-5);
  }
}

// --------------------------------------------------------------------------------------------
// Bad inputs.

// On two threads the check runs inside the parallel step (the first thread to start checks the
// whole block, the other waits): a non-finite action anywhere, in either thread's share, must
// still stop the step before any robot moves.
TEST(EnvBadInput, NonFiniteActionOnTwoThreadsLeavesStateUnchanged) {
  tst::BudgetGuard budget(2);
  const int n = 1000;
  auto env = tst::make_env("tb3_8x8_complex", {"run.n_envs=" + std::to_string(n)});
  ASSERT_EQ(env->threads_for_step(), 2);
  std::vector<float> a(size_t(n) * 2, 0.5f);
  env->step(a);
  const uint64_t before = env->state().hash();
  for (int bad_env : {0, 511, 512, 999}) {
    std::vector<float> b = a;
    b[size_t(bad_env) * 2] = std::numeric_limits<float>::infinity();
    for (int round = 0; round < 20; ++round) {
      try {
        env->step(b);
        ADD_FAILURE() << "no exception for env " << bad_env;
      } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find("action[" + std::to_string(bad_env) + "]"),
                  std::string::npos)
            << e.what();
      }
      ASSERT_EQ(env->state().hash(), before) << "env " << bad_env << ", round " << round;
    }
  }
  env->step(a);
  EXPECT_EQ(env->state().step_count[0], 2);
  // The first step after a new thread budget moves the split columns to the new parts; a
  // rejected one must not (the check comes first there).
  set_thread_budget(1);
  const uint64_t on_two = env->state().hash();
  ASSERT_EQ(env->state().part_rows, 512);
  std::vector<float> b = a;
  b[7] = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(env->step(b), std::invalid_argument);
  EXPECT_EQ(env->state().part_rows, 512) << "a rejected step moved the columns";
  EXPECT_EQ(env->state().hash(), on_two);
  env->step(a);
  EXPECT_EQ(env->state().part_rows, n);
}

TEST(EnvBadInput, NonFiniteActionThrowsAndLeavesStateUnchanged) {
  auto env = tst::make_env("tb3_8x8_simple", {"run.n_envs=8"});
  tst::step_all(*env, 0.5f, 0.1f);
  const uint64_t before = env->state().hash();
  const float bad_values[] = {std::numeric_limits<float>::quiet_NaN(),
                              std::numeric_limits<float>::infinity(),
                              -std::numeric_limits<float>::infinity()};
  for (float bad : bad_values) {
    std::vector<float> a(16, 0.5f);
    a[2 * 3 + 1] = bad;  // instance 3, a1
    try {
      env->step(a);
      ADD_FAILURE() << "no exception for " << bad;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("action[3]"), std::string::npos) << e.what();
    }
    EXPECT_EQ(env->state().hash(), before) << "state changed by a rejected step";
  }
  // Through the action block as well.
  std::fill(env->action_block(), env->action_block() + 16, 0.5f);
  env->action_block()[2 * 6] = std::numeric_limits<float>::quiet_NaN();
  try {
    env->step();
    ADD_FAILURE() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("action[6]"), std::string::npos) << e.what();
  }
  EXPECT_EQ(env->state().hash(), before);
  // The environment still works afterwards.
  tst::step_all(*env, 0.5f, 0.1f);
  EXPECT_EQ(env->state().step_count[0], 2);
}

TEST(EnvBadInput, NonFiniteActionZeroMode) {
  auto a = tst::make_env("tb3_8x8_complex", {"run.n_envs=6", "env.nonfinite_action=zero"});
  auto b = tst::make_env("tb3_8x8_complex", {"run.n_envs=6", "env.nonfinite_action=zero"});
  const float nan = std::numeric_limits<float>::quiet_NaN(),
              inf = std::numeric_limits<float>::infinity();
  for (int k = 0; k < 20; ++k) {
    std::vector<float> bad = {0.7f, nan, inf, 0.2f, 0.9f, -inf, nan, nan, 0.4f, 0.4f, -inf, inf};
    std::vector<float> good = {0.7f, 0.0f, 0.0f, 0.2f, 0.9f, 0.0f,
                               0.0f, 0.0f, 0.4f, 0.4f, 0.0f, 0.0f};
    ASSERT_NO_THROW(a->step(bad));
    b->step(good);
    ASSERT_EQ(a->state().hash(), b->state().hash()) << "step " << k;
  }
  EXPECT_EQ(a->state().prev_a0[1], 0.0f) << "+inf is treated as 0, not clamped to 1";
  EXPECT_EQ(a->state().prev_a1[1], 0.2f);
  EXPECT_EQ(a->state().prev_a0[3], 0.0f);
  EXPECT_EQ(a->state().prev_a1[3], 0.0f);
  EXPECT_EQ(a->state().prev_a1[5], 0.0f) << "-inf is treated as 0, not clamped to 1";
}

TEST(EnvBadInput, WrongActionCount) {
  auto env = tst::make_env("tb3_8x8_simple", {"run.n_envs=5"});
  const uint64_t before = env->state().hash();
  for (size_t n : {size_t(0), size_t(9), size_t(11), size_t(20)}) {
    std::vector<float> a(n, 0.5f);
    try {
      env->step(a);
      ADD_FAILURE() << "no exception for " << n << " values";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(std::to_string(n)), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("10"), std::string::npos) << e.what();
    }
  }
  EXPECT_EQ(env->state().hash(), before);
}

TEST(EnvBadInput, BadSettingsThrow) {
  Settings s;
  s.world = "no_such_world";
  EXPECT_THROW(BatchEnv{s}, ConfigError);
  Settings p = tst::settings_for("tb3_8x8_simple", {});
  p.sensor.pool = 3;  // does not divide 10 rays
  EXPECT_ANY_THROW(BatchEnv{p});
  Settings l = tst::settings_for("tb3_8x8_simple", {"target.mode=list"});
  EXPECT_THROW(BatchEnv{l}, ConfigError);  // no goal list in this world
  // A target region the rejection rules empty: fails at construction, naming the keys.
  Settings r = tst::settings_for("tb3_8x8_complex", {"target.x_min=1.9", "target.x_max=2.1",
                                                     "target.y_min=-0.5", "target.y_max=0.5"});
  try {
    BatchEnv env(r);
    ADD_FAILURE() << "no exception for an empty target region";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("target.reject"), std::string::npos) << e.what();
  }
}
