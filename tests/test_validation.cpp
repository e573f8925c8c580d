// Inputs that would otherwise give silent garbage: they must be rejected with a message naming
// the keys, or handled as documented.
#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <string>

#include "test_helpers.hpp"

namespace {

using namespace batchnav;

std::string error_of(const std::string& world, std::vector<std::string> overrides) {
  try {
    tst::make_env(world, std::move(overrides));
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

TEST(Validation, StartInsideAWallIsRejected) {
  const std::string e = error_of("tb3_8x8_complex", {"start.x=2.0", "start.y=0"});
  EXPECT_NE(e.find("start.x"), std::string::npos) << e;
  EXPECT_NE(e.find("inside a collider"), std::string::npos) << e;
  EXPECT_EQ(error_of("tb3_8x8_complex", {"start.x=1.5"}), "");
}

TEST(Validation, LidarRuleThatCouldNeverOrAlwaysFire) {
  std::string e = error_of("tb3_8x8_simple", {"sensor.range_min=0.25"});
  EXPECT_NE(e.find("sensor.range_min"), std::string::npos) << e;
  EXPECT_NE(e.find("env.collision_range"), std::string::npos) << e;
  e = error_of("tb3_8x8_simple", {"sensor.no_return=0.1"});
  EXPECT_NE(e.find("sensor.no_return"), std::string::npos) << e;
  // Under the contact rule, or with c_o = 0 (lidar rule off), both are fine.
  EXPECT_EQ(error_of("tb3_8x8_simple", {"sensor.range_min=0.25", "env.collision_rule=contact"}),
            "");
  EXPECT_EQ(error_of("tb3_8x8_simple", {"env.collision_range=0"}), "");
}

TEST(Validation, TargetChainThatCannotContinueIsRejected) {
  // A 0.5 m region under the ROBOTIS rules: the first goal exists, but no second one is ever
  // 1 m away from it.
  const std::string e = error_of("robotis_stage1", {"target.x_min=0.9", "target.x_max=1.2",
                                                    "target.y_min=0.9", "target.y_max=1.2"});
  EXPECT_NE(e.find("no target can be drawn"), std::string::npos) << e;
}

TEST(Validation, GridTargetsStayInsideTheRegion) {
  auto env =
      tst::make_env("robotis_stage1",
                    {"run.n_envs=32", "env.max_steps=1", "target.reject=none", "target.x_min=-1.2",
                     "target.x_max=-0.95", "target.y_min=-1.2", "target.y_max=1.2"});
  for (int k = 0; k < 50; ++k) {
    tst::step_all(*env, 0.0f, 0.0f);
    for (int i = 0; i < env->n_envs(); ++i) {
      const float x = env->state().target_x[i];
      if (x == 0.6f) continue;  // the fixed first goal
      EXPECT_GE(x, -1.2f - 1e-5f);
      EXPECT_LE(x, -0.95f + 1e-5f) << "grid point past target.x_max";
    }
  }
}

TEST(Validation, FastRobotDoesNotTunnelThroughAWall) {
  // 1.25 m per step towards a 0.1 m wall 0.5 m away: the end pose lies beyond the wall.
  for (const char* rule : {"contact", "lidar"}) {
    auto env =
        tst::make_env("tb3_4x4_simple",
                      {"run.n_envs=1", "robot.v_max=6.25", "sensor.noise=0", "start.x=1.4",
                       std::string("env.collision_rule=") + rule, "target.reject=none",
                       "target.x_min=-1", "target.x_max=-1", "target.y_min=0", "target.y_max=0"});
    tst::step_all(*env, 1.0f, 0.0f);
    const BatchState& st = env->state();
    EXPECT_LT(st.x[0], 1.95f) << rule << ": the robot left the room";
    if (std::string(rule) == "contact") {
      EXPECT_EQ(st.outcome[0], kCollision);
    }
  }
}

TEST(Validation, RejectedActionsLeaveTheActionBlockUntouched) {
  auto env = tst::make_env("tb3_4x4_simple", {"run.n_envs=2"});
  std::vector<float> good = {0.5f, 0.1f, 0.2f, -0.3f};
  env->step(good);
  const uint64_t h = env->state().hash();
  const std::vector<float> before(env->state().action.begin(), env->state().action.end());
  std::vector<float> bad = {0.5f, 0.1f, std::numeric_limits<float>::quiet_NaN(), 0.0f};
  EXPECT_THROW(env->step(bad), std::invalid_argument);
  EXPECT_EQ(env->state().hash(), h);
  EXPECT_EQ(std::vector<float>(env->state().action.begin(), env->state().action.end()), before);
}

TEST(Validation, YamlKeyThatIsNotANameNamesTheLine) {
  const std::string path = ::testing::TempDir() + "/bad_key.yaml";
  {
    std::ofstream f(path);
    f << "sensor:\n  noise: 0\n? [a, b]\n: 3\n";
  }
  try {
    resolve_settings("", path, {});
    FAIL() << "accepted a list as a key";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find(path + ":3"), std::string::npos) << e.what();
  }
  std::remove(path.c_str());
}

}  // namespace
