// envs/motion.cpp: poses after one step against the closed-form unicycle arc, substeps, action
// clamping and differential drive.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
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

TEST(Motion, StartPoseAndStraightStep) {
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

TEST(Motion, ArcsMatchClosedFormAndActionsClamp) {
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

TEST(Motion, SubstepsFollowTheSameArc) {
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

TEST(Motion, DiffDriveClampsWheelsToTb3Limit) {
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
