// envs/contacts.cpp: the collision rules (lidar, contact, either) against a wall at a known
// distance.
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

TEST(Contacts, ContactRules) {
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
