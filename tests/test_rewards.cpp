// envs/rewards.cpp: reward terms against hand-computed values (reference spec section 4, the
// seeds' equations), and per-instance weights.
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
#include "envs/pipeline.hpp"
#include "test_helpers.hpp"

using namespace batchnav;
using namespace envtest;
using tst::kPiD;

TEST(Rewards, ProgressRewardFromSampledTarget) {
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

TEST(Rewards, Seed002Eq5RegressConstant) {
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

TEST(Rewards, Seed000Eq13DistanceSign) {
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

TEST(Rewards, Seed003Eq13DistanceAndObstacleTerms) {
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

TEST(Rewards, Seed003ObstacleTermCountsMovingObstacles) {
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

TEST(Rewards, StepPenalty) {
  auto env =
      tst::make_env("tb3_8x8_simple",
                    with_target({"run.n_envs=1", "sensor.noise=0", "reward.step=-0.5"}, 2.0, 0.0));
  tst::step_all(*env, 1.0f, 0.0f);
  EXPECT_NEAR(env->state().reward[0], 25.0 - 0.5, 2e-3);
}

TEST(Rewards, NonExclusiveSumsTerms) {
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

TEST(Rewards, PerInstanceRewardColumns) {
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

// The stage on its own, on a state made by hand (no BatchEnv): three robots that make progress,
// collide (a reading below c_o) and arrive.
TEST(Rewards, ScoreStepOnAHandMadeState) {
  const StepModel m = make_step_model(resolve_settings("tb3_8x8_simple", "", {}));
  BatchState st;
  st.resize(3, m.obs_dim, m.n_readings, 0);
  ChunkScratch s{};
  for (int i = 0; i < 3; ++i) {
    set_reward_weights(st, i, RewardWeights{});
    st.x[i] = 0.0f, st.y[i] = 0.0f;
    st.target_x[i] = 1.9f, st.target_y[i] = 0.0f;
    st.prev_dist[i] = 2.0f;
    s.min_reading[i] = 3.5f;
  }
  s.min_reading[1] = 0.15f;  // below env.collision_range = 0.2
  st.target_x[2] = 0.1f;     // within env.arrival_radius = 0.2
  st.step_count[0] = 799;    // the 800th step: a timeout unless something else happened
  score_step(m, st, Range{0, 3, 0}, s);
  EXPECT_NEAR(st.reward[0], 500.0 * (2.0 - 1.9), 1e-4);  // progress * (d_{t-1} - d_t)
  EXPECT_EQ(st.outcome[0], kTimeout);
  EXPECT_EQ(st.truncated[0], 1);
  EXPECT_EQ(st.terminated[0], 0);
  EXPECT_FLOAT_EQ(st.reward[1], -100.0f);  // exclusive: the collision reward alone
  EXPECT_EQ(st.outcome[1], kCollision);
  EXPECT_EQ(st.terminated[1], 1);
  EXPECT_FLOAT_EQ(st.reward[2], 120.0f);
  EXPECT_EQ(st.outcome[2], kArrival);
  for (int i = 0; i < 3; ++i) {
    EXPECT_FLOAT_EQ(st.segment_return[i], st.reward[i]) << i;
    EXPECT_FLOAT_EQ(st.prev_dist[i], distance(st.target_x[i], 0.0f)) << i;
  }
  EXPECT_EQ(st.step_count[1], 1);
}
