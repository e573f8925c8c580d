// envs/model.cpp: every setting resolved once into the step model's numbers and enums, and the
// settings that cannot work together refused when the model is built.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "envs/model.hpp"
#include "envs/settings.hpp"

using namespace batchnav;

namespace {

StepModel model_of(const std::string& world, const std::vector<std::string>& ov) {
  return make_step_model(resolve_settings(world, "", ov));
}

}  // namespace

TEST(StepModel, ResolvesEveryChoiceKeyIntoItsEnum) {
  EXPECT_EQ(model_of("tb3_8x8_simple", {"robot.drive=unicycle"}).drive, Drive::kUnicycle);
  EXPECT_EQ(model_of("tb3_8x8_simple", {"robot.drive=diff_drive"}).drive, Drive::kDiffDrive);
  EXPECT_EQ(model_of("tb3_8x8_simple", {"env.collision_rule=lidar"}).collision_rule,
            CollisionRule::kLidar);
  EXPECT_EQ(model_of("tb3_8x8_simple", {"env.collision_rule=contact"}).collision_rule,
            CollisionRule::kContact);
  EXPECT_EQ(model_of("tb3_8x8_simple", {"env.collision_rule=either"}).collision_rule,
            CollisionRule::kEither);
  EXPECT_EQ(model_of("tb3_8x8_simple", {"env.nonfinite_action=zero"}).nonfinite_action,
            NonfiniteAction::kZero);
  EXPECT_EQ(model_of("tb3_8x8_simple", {}).nonfinite_action, NonfiniteAction::kError);
  EXPECT_EQ(model_of("tb3_8x8_simple", {}).layout, ObsLayout::kRef16);
  EXPECT_EQ(model_of("tb3_8x8_simple", {"obs.layout=dra14"}).layout, ObsLayout::kDra14);
  EXPECT_EQ(model_of("tb3_8x8_simple", {"obs.layout=ref16_ddpg"}).layout, ObsLayout::kRef16Ddpg);
  EXPECT_EQ(model_of("tb3_8x8_simple", {"target.mode=grid"}).target_mode, TargetMode::kGrid);
  EXPECT_EQ(model_of("robotis_stage4", {}).target_mode, TargetMode::kList);
  EXPECT_EQ(model_of("tb3_8x8_simple", {}).target_mode, TargetMode::kUniform);
  EXPECT_EQ(model_of("tb3_8x8_simple", {}).target_reject, TargetReject::kNavBars);
  EXPECT_EQ(model_of("robotis_stage1", {}).target_reject, TargetReject::kRobotis);
  EXPECT_EQ(model_of("tb3_4x4_simple", {}).target_reject, TargetReject::kNone);
  EXPECT_EQ(model_of("cleaning_park", {}).target_order, TargetOrder::kNearest);
  EXPECT_EQ(model_of("cleaning_park", {"target.order=given"}).target_order, TargetOrder::kGiven);
}

TEST(StepModel, ResolvesTheNumbersTheStagesUse) {
  const StepModel ref = model_of("tb3_4x4_simple", {"sensor.n_rays=30", "sensor.pool=3"});
  EXPECT_EQ(ref.n_readings, 10);
  EXPECT_EQ(ref.obs_dim, 16);
  EXPECT_FLOAT_EQ(ref.range_scale, 1.0f / 1.8f);          // ref16: readings / obs.range_norm
  EXPECT_FLOAT_EQ(ref.inv_distance_norm, 1.0f / 2.828f);  // d / D
  EXPECT_FLOAT_EQ(ref.arrival_radius, 0.15f);
  const StepModel dra = model_of("tb3_4x4_simple", {"obs.layout=dra14", "obs.dra_distance_norm=4"});
  EXPECT_EQ(dra.obs_dim, 14);
  EXPECT_FLOAT_EQ(dra.range_scale, 1.0f);  // dra14: metres
  EXPECT_FLOAT_EQ(dra.inv_distance_norm, 0.25f);
  const StepModel park = model_of("cleaning_park", {});
  EXPECT_TRUE(park.has_zones);
  EXPECT_TRUE(park.zone_readings);
  EXPECT_EQ(park.n_stages, 5);
  EXPECT_EQ(park.obs_dim, 24);
  EXPECT_FALSE(model_of("tb3_8x8_simple", {}).has_zones);
  // A robot step costs about 20-40 ns per 16 rays: more rays, fewer robots per thread.
  EXPECT_GT(model_of("tb3_8x8_simple", {}).min_per_thread,
            model_of("tb3_8x8_simple", {"sensor.n_rays=360"}).min_per_thread);
}

TEST(StepModel, RefusesSettingsThatCannotWorkTogether) {
  auto error = [](const std::string& world, const std::vector<std::string>& ov) -> std::string {
    try {
      model_of(world, ov);
    } catch (const ConfigError& e) {
      return e.what();
    }
    return "";
  };
  EXPECT_NE(error("tb3_8x8_simple", {"obs.zone_readings=true"}).find("has no impassable zones"),
            std::string::npos);
  EXPECT_NE(error("tb3_8x8_complex", {"start.x=2.0", "start.y=0"}).find("inside a collider"),
            std::string::npos);
  EXPECT_NE(error("tb3_8x8_simple", {"target.mode=list"}).find("needs a world with a goal list"),
            std::string::npos);
  EXPECT_NE(error("tb3_4x4_simple", {"target.clearance=3"}).find("no target can be drawn"),
            std::string::npos);
}
