// envs/observation.cpp: ref16 and dra14 observations against the spec's formulas written in
// double precision, with and without the reference's rounding.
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

TEST(Observation, Ref16RoundedByHand) {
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

// NAV's DDPG observation (obs.layout=ref16_ddpg): the previous action always 0, D = 10.465,
// the unsigned heading error |bearing - yaw| folded into [0, 180]; the rest as ref16.
TEST(Observation, Ref16DdpgByHand) {
  const std::vector<std::string> base = {"run.n_envs=1", "sensor.noise=0", "start.x=0.3",
                                         "start.y=-0.2", "start.yaw=-2.5"};
  auto with = [&](std::vector<std::string> extra) {
    std::vector<std::string> o = base;
    o.insert(o.end(), extra.begin(), extra.end());
    return with_target(o, 2.0, 0.1);
  };
  auto ddpg =
      tst::make_env("tb3_8x8_simple", with({"obs.layout=ref16_ddpg", "obs.distance_norm=10.465"}));
  auto ref = tst::make_env("tb3_8x8_simple", with({}));
  ASSERT_EQ(ddpg->obs_dim(), 16);
  // Hand values at the start: yaw -143.24 deg -> 216.76 -> 217; (dx, dy) = (1.7, 0.3), bearing
  // 10.008 deg; |10.008 - 217| = 206.99 -> folded 153.01 (ref16's signed error: -153.01).
  const float* o = obs_row(*ddpg, 0);
  const double bearing = std::atan2(0.3, 1.7) / kDeg;
  EXPECT_NEAR(o[12], std::hypot(1.7, 0.3) / 10.465, 1e-5);
  EXPECT_NEAR(o[13], 217.0 / 360.0, 1e-6);
  EXPECT_NEAR(o[14], bearing / 360.0, 1e-5);
  EXPECT_NEAR(o[15], (360.0 - (217.0 - bearing)) / 180.0, 1e-5);
  EXPECT_NEAR(obs_row(*ref, 0)[15], -(360.0 - (217.0 - bearing)) / 180.0, 1e-5);
  const float acts[4][2] = {{0.6f, -0.4f}, {1.0f, 1.0f}, {0.2f, 0.9f}, {0.9f, -1.0f}};
  for (const auto& a : acts) {
    tst::step_all(*ddpg, a[0], a[1]);
    tst::step_all(*ref, a[0], a[1]);
    const float* d = obs_row(*ddpg, 0);
    const float* r = obs_row(*ref, 0);
    for (int k = 0; k < 10; ++k) EXPECT_EQ(d[k], r[k]) << k;  // the same readings
    EXPECT_EQ(d[10], 0.0f);                                   // no previous action
    EXPECT_EQ(d[11], 0.0f);
    EXPECT_EQ(r[10], a[0]);
    EXPECT_EQ(r[11], a[1]);
    EXPECT_NEAR(d[12], r[12] * 10.748f / 10.465f, 1e-5);
    EXPECT_EQ(d[13], r[13]);
    EXPECT_EQ(d[14], r[14]);
    EXPECT_NEAR(d[15], std::fabs(r[15]), 1e-6);  // unsigned, in [0, 1]
    EXPECT_GE(d[15], 0.0f);
    EXPECT_LE(d[15], 1.0f);
  }
}

TEST(Observation, Ref16UnroundedByHand) {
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

TEST(Observation, Ref16ReadingsIn8x8ByHand) {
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

TEST(Observation, RoundHalfEvenOnTargetOffset) {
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

TEST(Observation, DeltaWrapsToPlusMinus180) {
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

TEST(Observation, Dra14ByHand) {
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

TEST(Observation, ObserveMatchesObsBlockInBatches) {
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
