// core/batch_state.hpp: the column table drives resize, repart, the hash and the checkpoint
// columns; BatchEnv's save_state / restore_state round-trip every saved column and reject
// restored values that the step would use out of range.
#include <gtest/gtest.h>

#include <cstring>
#include <limits>
#include <set>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "core/batch_state.hpp"
#include "envs/env.hpp"
#include "test_helpers.hpp"

using namespace batchnav;

namespace {

BatchState sample_state(int part_rows = 0) {
  BatchState st;
  st.resize(13, 16, 10, 3, 4, true, part_rows);
  return st;
}

// Writes byte `b` of element k of the named column.
void poke(BatchState& st, const std::string& name, size_t k, unsigned char b) {
  bool found = false;
  st.for_each_column([&](const ColumnInfo& info, auto& c) {
    if (info.name != name) return;
    found = true;
    auto& e = c[k];
    unsigned char bytes[sizeof e];
    std::memcpy(bytes, &e, sizeof e);
    bytes[0] ^= b;
    std::memcpy(&e, bytes, sizeof e);
  });
  ASSERT_TRUE(found) << name;
}

}  // namespace

TEST(BatchState, ResizeGivesEveryColumnItsWidth) {
  const BatchState st = sample_state(5);
  std::set<std::string> names;
  st.for_each_column([&](const ColumnInfo& info, const auto& c) {
    EXPECT_TRUE(names.insert(info.name).second) << "column " << info.name << " listed twice";
    EXPECT_EQ(c.size(), size_t(st.n) * size_t(st.width(info.width))) << info.name;
  });
  EXPECT_EQ(st.obs.size(), 13u * 16u);
  EXPECT_EQ(st.ranges.size(), 13u * 16u);  // 10 readings padded to 16
  EXPECT_EQ(st.zone_ranges.size(), 13u * 16u);
  EXPECT_EQ(st.moving_x.size(), 13u * 3u);
  EXPECT_EQ(st.stage_x.size(), 13u * 4u);
  EXPECT_EQ(st.action.size(), 13u * 2u);
  EXPECT_EQ(st.w_arrive.size(), 13u);
  EXPECT_EQ(st.x.parts(), 3u);  // 13 rows in parts of 5
}

TEST(BatchState, HashCoversExactlyTheHashedColumns) {
  BatchState st = sample_state(4);
  const uint64_t h0 = st.hash();
  int hashed = 0;
  st.for_each_column([&](const ColumnInfo& info, const auto& c) {
    if (c.size() == 0) return;
    BatchState copy = st;
    poke(copy, info.name, c.size() - 1, 0x40);
    if (info.flags & kHashed) {
      ++hashed;
      EXPECT_NE(copy.hash(), h0) << info.name << " is hashed but a change to it kept the hash";
    } else {
      EXPECT_EQ(copy.hash(), h0) << info.name << " is not hashed but changed the hash";
    }
  });
  EXPECT_GT(hashed, 30);
}

TEST(BatchState, RepartKeepsEveryColumn) {
  BatchState st = sample_state();
  uint64_t v = 1;
  st.for_each_column([&](const ColumnInfo&, auto& c) {
    for (size_t k = 0; k < c.size(); ++k) {
      v = v * 6364136223846793005ull + 1442695040888963407ull;
      using T = std::decay_t<decltype(c[k])>;
      c[k] = T(v >> 48);
    }
  });
  const BatchState before = st;
  for (int rows : {4, 7, 1, 0}) {
    st.repart(rows);
    EXPECT_EQ(st.hash(), before.hash()) << rows;
    before.for_each_column([&](const ColumnInfo& info, const auto& c) {
      st.for_each_column([&](const ColumnInfo& other, const auto& d) {
        if (std::string(other.name) == info.name) {
          EXPECT_EQ(column_bytes(d), column_bytes(c)) << info.name << " after repart " << rows;
        }
      });
    });
  }
}

TEST(BatchState, SaveRestoreRoundTripsEverySavedColumn) {
  const std::vector<std::string> ov = {"run.n_envs=9", "target.count=3", "target.reject=none",
                                       "run.seed=4"};
  auto env = tst::make_env("robotis_stage3", ov);
  RewardWeights w;
  w.arrive = 77.0f;
  env->set_reward_weights(2, w);
  for (int k = 0; k < 60; ++k) tst::step_all(*env, 0.8f, 0.3f);
  auto cols = env->save_state();
  std::set<std::string> saved;
  for (const auto& [name, bytes] : cols) saved.insert(name);
  env->state().for_each_column([&](const ColumnInfo& info, const auto&) {
    EXPECT_EQ(saved.count(info.name), (info.flags & kSaved) ? 1u : 0u) << info.name;
  });
  // Built with another seed: the restore brings the seed and every key derived from it.
  auto other = ov;
  other.back() = "run.seed=99";
  auto back = tst::make_env("robotis_stage3", other);
  ASSERT_NE(column_bytes(back->state().noise_key), column_bytes(env->state().noise_key));
  back->restore_state(env->seed(), cols);
  EXPECT_EQ(back->state().hash(), env->state().hash());
  EXPECT_FLOAT_EQ(back->reward_weights(2).arrive, 77.0f);
  EXPECT_EQ(column_bytes(back->state().noise_key), column_bytes(env->state().noise_key));
  for (int k = 0; k < 30; ++k) {
    tst::step_all(*env, 0.5f, -0.4f);
    tst::step_all(*back, 0.5f, -0.4f);
    ASSERT_EQ(back->state().hash(), env->state().hash()) << "step " << k << " after restore";
  }
}

TEST(BatchState, RestoreRejectsMissingColumnsAndBadIndices) {
  auto env = tst::make_env("tb3_8x8_simple", {"run.n_envs=4"});
  auto cols = env->save_state();
  auto without = [&](const std::string& name) {
    auto out = cols;
    std::erase_if(out, [&](const auto& c) { return c.first == name; });
    return out;
  };
  auto fresh = tst::make_env("tb3_8x8_simple", {"run.n_envs=4"});
  // A parameter column may be missing (a checkpoint from before it was saved): the configured
  // value stays. A state column may not.
  RewardWeights w;
  w.arrive = 5.0f;
  fresh->set_reward_weights(1, w);
  EXPECT_NO_THROW(fresh->restore_state(env->seed(), without("w_arrive")));
  EXPECT_FLOAT_EQ(fresh->reward_weights(1).arrive, 5.0f);
  EXPECT_FLOAT_EQ(fresh->reward_weights(0).arrive, 120.0f);
  try {
    fresh->restore_state(env->seed(), without("prev_dist"));
    ADD_FAILURE() << "a missing column was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("'prev_dist' is missing"), std::string::npos) << e.what();
  }
  auto set_at = [&](const std::string& name, size_t offset, const void* v, size_t n) {
    auto out = cols;
    for (auto& [c, bytes] : out)
      if (c == name) std::memcpy(bytes.data() + offset, v, n);
    return out;
  };
  auto set_int = [&](const std::string& name, int i, int32_t v) {
    return set_at(name, 4 * size_t(i), &v, 4);
  };
  auto set_byte = [&](const std::string& name, int i, uint8_t v) {
    return set_at(name, size_t(i), &v, 1);
  };
  const float inf = std::numeric_limits<float>::infinity();
  struct Bad {
    std::string what;
    std::vector<std::pair<std::string, std::string>> cols;
  };
  const std::vector<Bad> bad = {
      {"'stage' [2] = 1 is outside [0, 0]", set_int("stage", 2, 1)},
      {"'ended_stage' [2] = -1", set_int("ended_stage", 2, -1)},
      {"'target_index' [2] = 5", set_int("target_index", 2, 5)},
      {"'step_count' [2] = 100000", set_int("step_count", 2, 100000)},
      {"'step_count' [3] = -2", set_int("step_count", 3, -2)},
      {"'outcome' [1] = 9 is outside [0, 4]", set_byte("outcome", 1, 9)},
      {"'terminated' [0] = 2", set_byte("terminated", 0, 2)},
      {"'truncated' [3] = 7", set_byte("truncated", 3, 7)},
      {"'episode_end' [1] = 3", set_byte("episode_end", 1, 3)},
      {"'yaw' [2] = inf is not finite", set_at("yaw", 8, &inf, 4)},
  };
  const uint64_t clean = fresh->state().hash();
  for (const Bad& b : bad) {
    try {
      fresh->restore_state(env->seed(), b.cols);
      ADD_FAILURE() << b.what << " was accepted";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("env state column " + b.what), std::string::npos)
          << e.what();
    }
    // A refused restore leaves the env as reset(seed) leaves it, never half restored, and the
    // weights as they were.
    EXPECT_EQ(fresh->state().hash(), clean) << b.what;
    EXPECT_FLOAT_EQ(fresh->reward_weights(1).arrive, 5.0f) << b.what;
  }
}
