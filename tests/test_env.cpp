// envs/env.cpp: the step pipeline as a whole: determinism across threads, chunking, batch sizes
// and broad-phase, ray-major against one-robot-at-a-time sensing, and bad inputs.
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

// The view blocks (BatchEnv::set_views) hold exactly the split columns' values after every
// step, on any thread budget, after a reset and after a restore; turning them on changes
// nothing in the simulation, and a block that stays on does not move.
TEST(EnvViews, ViewBlocksFollowTheColumns) {
  const int n = 1000, steps = tst::scaled(60, 25);
  const std::vector<std::string> extra = {"run.n_envs=" + std::to_string(n), "env.max_steps=20"};
  tst::BudgetGuard budget(1);
  auto ref = tst::make_env("robotis_stage3", extra);
  auto env = tst::make_env("robotis_stage3", extra);
  const BatchState& st = env->state();
  const int rays = st.n_readings;
  auto check = [&](const char* when, int k) {
    for (int i = 0; i < n; ++i) {
      if (st.views & kViewPose) {
        ASSERT_EQ(st.pose_view[3 * size_t(i)], st.x[size_t(i)]) << when << k << " robot " << i;
        ASSERT_EQ(st.pose_view[3 * size_t(i) + 1], st.y[size_t(i)]) << when << k;
        ASSERT_EQ(st.pose_view[3 * size_t(i) + 2], st.yaw[size_t(i)]) << when << k;
      }
      if (st.views & kViewTarget) {
        ASSERT_EQ(st.target_view[2 * size_t(i)], st.target_x[size_t(i)]) << when << k;
        ASSERT_EQ(st.target_view[2 * size_t(i) + 1], st.target_y[size_t(i)]) << when << k;
      }
      if (st.views & kViewRanges) {
        for (int r = 0; r < rays; ++r) {
          ASSERT_EQ(st.ranges_view[size_t(i) * size_t(rays) + size_t(r)],
                    st.ranges.row(size_t(i))[r])
              << when << k << " robot " << i << " ray " << r;
        }
      }
    }
  };
  EXPECT_TRUE(st.pose_view.empty() && st.ranges_view.empty());  // off by default
  env->set_views(kViewPose);
  ASSERT_EQ(st.pose_view.size(), size_t(n) * 3);
  check("after set_views ", 0);
  const float* pose = st.pose_view.data();
  std::vector<float> a(size_t(n) * 2);
  int ended = 0;
  for (int k = 0; k < steps; ++k) {
    CounterRng rng(stream_key(0x71e, uint64_t(k)));
    for (float& v : a) v = rng.uniform(-0.2f, 1.2f);
    if (k == 5) env->set_views(kViewPose | kViewTarget | kViewRanges);
    set_thread_budget(1);
    ref->step(a);
    set_thread_budget(k % 3 == 0 ? 1 : 2);
    env->step(a);
    for (int i = 0; i < n; ++i) ended += st.outcome[size_t(i)] != 0;
    ASSERT_EQ(st.hash(), ref->state().hash()) << "step " << k;
    check("step ", k);
  }
  EXPECT_GT(ended, n / 10) << "the run should contain auto-resets";
  EXPECT_EQ(st.pose_view.data(), pose) << "a block that stays on does not move";
  set_thread_budget(1);
  const auto saved = ref->save_state();
  env->reset(99);
  check("after reset ", 0);
  env->restore_state(ref->seed(), saved);
  check("after restore ", 0);
  env->set_views(kViewRanges);
  EXPECT_TRUE(st.pose_view.empty() && st.target_view.empty());
  EXPECT_EQ(st.ranges_view.size(), size_t(n) * size_t(rays));
  check("after turning two off ", 0);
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
