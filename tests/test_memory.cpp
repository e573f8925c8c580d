// core/memory.hpp: sizes within their keys' ranges that no machine here can hold are refused
// before the allocation, with a message naming the key, the estimate and what is available;
// and a replay memory too small to reach ddpg.learning_starts is refused at configuration.
// Each case asks for far more than any test machine has (skipped on one with more than a
// terabyte available, where the allocation itself could go ahead).
#include <gtest/gtest.h>

#include <string>

#include "core/config.hpp"
#include "core/memory.hpp"
#include "learners/ddpg.hpp"
#include "learners/learner_settings.hpp"
#include "learners/ppo.hpp"
#include "test_helpers.hpp"

using namespace batchnav;

namespace {

constexpr double kTerabyte = 1e12;

bool contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

// The ConfigError `make` throws, or "" when it throws none.
template <class Make>
std::string config_error(Make&& make) {
  try {
    make();
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

// What every memory message says: the key and value, the estimate and the available memory.
void expect_memory_message(const std::string& e, const std::string& key_and_value) {
  EXPECT_TRUE(contains(e, key_and_value)) << e;
  EXPECT_TRUE(contains(e, "needs about ")) << e;
  EXPECT_TRUE(contains(e, "GiB this machine has available")) << e;
}

TEST(Memory, AvailableIsKnownAndChecked) {
  const double available = available_memory_bytes();
  ASSERT_GT(available, 0.0);  // /proc/meminfo on Linux
  EXPECT_NO_THROW(check_memory(1 << 20, "a megabyte"));
  const std::string e = config_error([&] { check_memory(4 * available, "x = 3"); });
  expect_memory_message(e, "x = 3");
  EXPECT_EQ(gib_text(double(3ull << 29)), "1.5");
}

TEST(Memory, EnvInstancesBeyondTheMachine) {
  if (available_memory_bytes() > kTerabyte) GTEST_SKIP() << "more than 1 TB available";
  // 2^24 instances of 2048 rays: several hundred GiB of columns.
  const std::string e = config_error([] {
    tst::make_env("tb3_4x4_simple", {"run.n_envs=16777216", "sensor.n_rays=2048"});
  });
  expect_memory_message(e, "run.n_envs = 16777216 with 2048 readings");
}

DdpgSettings small_ddpg() {
  DdpgSettings s;
  s.actor_hidden = "8";
  s.critic_hidden = "8";
  s.batch = 4;
  s.buffer = 16;
  return s;
}

TEST(Memory, ReplayBufferBeyondTheMachine) {
  if (available_memory_bytes() > kTerabyte) GTEST_SKIP() << "more than 1 TB available";
  DdpgSettings s = small_ddpg();
  s.buffer = int64_t(1) << 32;  // the key's maximum: 2^32 x (2 x 1000 + 4) floats, 32 TB
  const std::string e = config_error([&] { Ddpg(s, 2, 1000, 1); });
  expect_memory_message(e, "ddpg.buffer = 4294967296 (replay memory");
}

TEST(Memory, MinibatchBeyondTheMachine) {
  if (available_memory_bytes() > kTerabyte) GTEST_SKIP() << "more than 1 TB available";
  DdpgSettings s = small_ddpg();
  s.batch = 1 << 20;  // the key's maximum, through a 60000-wide target actor: 0.5 TB of activations
  s.actor_hidden = "60000";
  const std::string e = config_error([&] { Ddpg(s, 2, 4, 1); });
  expect_memory_message(e, "with ddpg.batch = 1048576 (minibatch");
}

TEST(Memory, PpoRolloutBeyondTheMachine) {
  if (available_memory_bytes() > kTerabyte) GTEST_SKIP() << "more than 1 TB available";
  PpoSettings s;
  s.network = "mlp";
  s.hidden = std::string("4");  // (from a char literal GCC 12 warns -Wrestrict falsely)
  s.steps_per_env = 1 << 24;    // x 128 instances = 2^31 samples of 1000 floats: 8 TB
  const std::string e = config_error([&] { Ppo(s, 128, 1000, 1); });
  expect_memory_message(e, "ppo.steps_per_env x run.n_envs = 2147483648 samples");
}

// ---- the replay memory and learning_starts ----------------------------------------------

TEST(LearnerConfig, ReplayThatCannotHoldLearningStarts) {
  // The fast DDPG preset waits for 5000 transitions.
  std::string e = config_error(
      [] { resolve_run_config("tb3_4x4_simple_ddpg_fast", "", {"ddpg.buffer=4999"}); });
  EXPECT_TRUE(contains(e, "ddpg.learning_starts = 5000")) << e;
  EXPECT_TRUE(contains(e, "ddpg.buffer = 4999")) << e;
  EXPECT_TRUE(contains(e, "capacity of 4999 transitions")) << e;
  EXPECT_EQ(config_error(
                [] { resolve_run_config("tb3_4x4_simple_ddpg_fast", "", {"ddpg.buffer=5000"}); }),
            "");
  // MDDPG: 4 actors x 4 outcome rings of ddpg.buffer / 4 each (1250: 312, 4992 in all).
  e = config_error([] { resolve_run_config("cleaning_park_mddpg", "", {"ddpg.buffer=1000"}); });
  EXPECT_TRUE(contains(e, "ddpg.learning_starts = 5000")) << e;
  EXPECT_TRUE(contains(e, "capacity of 4000 transitions")) << e;
  EXPECT_TRUE(contains(e, "mddpg.actors = 4 x 4 ring(s)")) << e;
  e = config_error([] { resolve_run_config("cleaning_park_mddpg", "", {"ddpg.buffer=1250"}); });
  EXPECT_TRUE(contains(e, "capacity of 4992 transitions")) << e;
  EXPECT_EQ(
      config_error([] { resolve_run_config("cleaning_park_mddpg", "", {"ddpg.buffer=1252"}); }),
      "");
  // PPO has no replay: the DDPG keys do not matter.
  EXPECT_EQ(config_error([] {
              resolve_run_config("tb3_4x4_simple_ppo_mlp_fast", "",
                                 {"ddpg.buffer=1", "ddpg.learning_starts=10"});
            }),
            "");
}

}  // namespace
