// envs/reset.cpp: what each outcome does (arrival keeps the pose and draws a new target;
// collision and timeout go back to the start) and the final observations kept.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/parallel.hpp"
#include "env_scenarios.hpp"
#include "envs/env.hpp"
#include "test_helpers.hpp"

using namespace batchnav;
using namespace envtest;
using tst::kPiD;

namespace {

// One robot whose targets lie in a 4 x 4 cm square around (0.22, 0): one full-speed step from the
// start arrives (at most 0.191 m away).
std::unique_ptr<BatchEnv> arrival_env() {
  return tst::make_env("tb3_8x8_simple",
                       {"run.n_envs=1", "sensor.noise=0", "target.reject=none", "target.x_min=0.2",
                        "target.x_max=0.24", "target.y_min=-0.02", "target.y_max=0.02"});
}

}  // namespace

TEST(Reset, ArrivalKeepsPoseAndDrawsNewTarget) {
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

TEST(Reset, ArrivalRadiusIsInclusive) {
  // d_t <= c_d arrives: target 0.5 ahead, c_d = 0.25, a 0.25 m step (all exact in float).
  auto env = tst::make_env(
      "tb3_8x8_simple",
      with_target({"run.n_envs=1", "sensor.noise=0", "env.arrival_radius=0.25", "robot.v_max=1.25"},
                  0.5, 0.0));
  tst::step_all(*env, 1.0f, 0.0f);  // 1.25 m/s * 0.2 s = 0.25 m: d = 0.25 exactly
  EXPECT_FLOAT_EQ(env->state().x[0], 0.25f);
  EXPECT_EQ(env->state().outcome[0], kArrival);
}

TEST(Reset, CollisionResetsToStart) {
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

TEST(Reset, TimeoutAfter800Steps) {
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

TEST(Reset, EpisodeCapCountsStepsAcrossArrivals) {
  // env.max_episode_steps = 3 with a target in reach at every step: two arrivals go on from
  // where they arrived (the episode's count goes on, the segment's restarts); the third, on the
  // episode's last step, is still an arrival (terminated, no bootstrap) but ends the episode.
  auto env = tst::make_env(
      "tb3_8x8_simple",
      {"run.n_envs=1", "sensor.noise=0", "target.reject=none", "target.x_min=0.2",
       "target.x_max=0.24", "target.y_min=-0.02", "target.y_max=0.02", "env.max_episode_steps=3"});
  const BatchState& st = env->state();
  for (int k = 1; k <= 2; ++k) {
    tst::step_all(*env, k == 1 ? 1.0f : 0.0f, 0.0f);
    ASSERT_EQ(st.outcome[0], kArrival) << "step " << k;
    EXPECT_EQ(st.episode_end[0], 0);
    EXPECT_EQ(st.episode_steps[0], k);
    EXPECT_EQ(st.step_count[0], 0);
    EXPECT_NEAR(st.x[0], 0.05, 1e-6) << "the pose is kept";
  }
  tst::step_all(*env, 0.0f, 0.0f);
  EXPECT_EQ(st.outcome[0], kArrival);
  EXPECT_EQ(st.terminated[0], 1);
  EXPECT_EQ(st.truncated[0], 0);
  EXPECT_EQ(st.episode_end[0], 1);
  EXPECT_EQ(st.episode[0], 1u);
  EXPECT_EQ(st.episode_steps[0], 0);
  EXPECT_EQ(st.x[0], 0.0f) << "back at the start pose";
  EXPECT_FLOAT_EQ(st.prev_a0[0], 0.0f);

  // Without an arrival the cap is a timeout, before env.max_steps.
  auto spin = tst::make_env(
      "tb3_8x8_simple",
      with_target({"run.n_envs=1", "sensor.noise=0", "env.max_episode_steps=5"}, 3.0, 3.0));
  for (int k = 1; k <= 4; ++k) {
    tst::step_all(*spin, 0.0f, 0.3f);
    ASSERT_EQ(spin->state().outcome[0], 0) << "step " << k;
  }
  tst::step_all(*spin, 0.0f, 0.3f);
  EXPECT_EQ(spin->state().outcome[0], kTimeout);
  EXPECT_EQ(spin->state().truncated[0], 1);
  EXPECT_EQ(spin->state().episode_end[0], 1);
  EXPECT_EQ(spin->state().episode[0], 1u);
  EXPECT_EQ(spin->state().yaw[0], 0.0f);
}

TEST(Reset, FinalObsOnTimeoutHoldsEndState) {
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

TEST(Reset, FinalObsOnArrivalHoldsOldTarget) {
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
