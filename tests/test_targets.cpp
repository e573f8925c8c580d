// envs/targets.cpp: target sampling against the reference worlds' rules (spec section 1.4).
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

namespace {

bool in_nav_box(double x, double y, double lo, double hi, double c, double eps) {
  // Strictly inside by eps (boundary points are ambiguous in float).
  auto band = [&](double v) { return std::fabs(v) > lo + eps && std::fabs(v) < hi - eps; };
  return (band(x) && std::fabs(y) < c - eps) || (std::fabs(x) < c - eps && band(y));
}

struct Targets {
  std::vector<std::vector<Vec2>> per_env;  // in order, the first one included
};

// Steps `steps` times with zero actions, recording each instance's target after every step.
Targets collect_targets(BatchEnv& env, int steps) {
  Targets t;
  t.per_env.resize(size_t(env.n_envs()));
  for (int i = 0; i < env.n_envs(); ++i)
    t.per_env[i].push_back({env.state().target_x[i], env.state().target_y[i]});
  for (int k = 0; k < steps; ++k) {
    tst::step_all(env, 0.0f, 0.0f);
    for (int i = 0; i < env.n_envs(); ++i) {
      if (env.state().outcome[i] == kNoOutcome) continue;
      t.per_env[i].push_back({env.state().target_x[i], env.state().target_y[i]});
    }
  }
  return t;
}

}  // namespace

TEST(Targets, Nav8x8UniformMinusBarBoxes) {
  for (const char* world : {"tb3_8x8_simple", "tb3_8x8_complex"}) {
    auto env = tst::make_env(world, {"run.n_envs=64", "env.max_steps=1"});
    const Targets t = collect_targets(*env, 60);
    int n = 0, between = 0;
    double lo_x = 1e9, hi_x = -1e9;
    for (const auto& seq : t.per_env)
      for (const Vec2& p : seq) {
        ++n;
        ASSERT_GE(p.x, -3.6f) << world;
        ASSERT_LE(p.x, 3.6f) << world;
        ASSERT_GE(p.y, -3.6f) << world;
        ASSERT_LE(p.y, 3.6f) << world;
        ASSERT_FALSE(in_nav_box(p.x, p.y, 1.7, 2.3, 1.2, 1e-6))
            << world << ": target (" << p.x << ", " << p.y << ") inside a bar box";
        between += in_nav_box(p.x, p.y, 1.6, 2.4, 1.4, 1e-6);
        lo_x = std::min(lo_x, double(p.x));
        hi_x = std::max(hi_x, double(p.x));
      }
    EXPECT_GE(n, 3800) << world;
    EXPECT_LT(lo_x, -3.5);
    EXPECT_GT(hi_x, 3.5);
    // First targets of episodes use the narrower reset boxes: some land in the ring that only
    // the respawn boxes exclude (about 7 % of the area).
    EXPECT_GT(between, n / 40) << world;
  }
}

TEST(Targets, NavRespawnAfterArrivalUsesWiderBoxes) {
  // env.arrival_radius = 100: every step is an arrival, so every later target is a respawn.
  auto env = tst::make_env("tb3_8x8_complex", {"run.n_envs=64", "env.arrival_radius=100"});
  const Targets t = collect_targets(*env, 60);
  int n = 0;
  for (const auto& seq : t.per_env)
    for (size_t k = 1; k < seq.size(); ++k) {
      const Vec2 p = seq[k];
      ++n;
      ASSERT_LE(std::fabs(p.x), 3.6f);
      ASSERT_LE(std::fabs(p.y), 3.6f);
      ASSERT_FALSE(in_nav_box(p.x, p.y, 1.6, 2.4, 1.4, 1e-6))
          << "respawn target (" << p.x << ", " << p.y << ") inside a 1.6-2.4 / 1.4 box";
    }
  EXPECT_GE(n, 3800);
  EXPECT_EQ(env->state().episode[0], 0u);
  EXPECT_GE(env->state().segment[0], 60u);
}

TEST(Targets, Lili4x4UniformWithoutRejection) {
  for (const char* world : {"tb3_4x4_simple", "tb3_4x4_complex"}) {
    auto env = tst::make_env(world, {"run.n_envs=64", "env.max_steps=1"});
    const Targets t = collect_targets(*env, 60);
    int n = 0, on_bar = 0;
    for (const auto& seq : t.per_env)
      for (const Vec2& p : seq) {
        ++n;
        ASSERT_LE(std::fabs(p.x), 1.8f) << world;
        ASSERT_LE(std::fabs(p.y), 1.8f) << world;
        // Near the complex world's bars (|x| in [0.9, 1.1], |y| <= 0.5 and transposed).
        on_bar += (std::fabs(std::fabs(p.x) - 1.0) < 0.1 && std::fabs(p.y) < 0.5) ||
                  (std::fabs(std::fabs(p.y) - 1.0) < 0.1 && std::fabs(p.x) < 0.5);
      }
    EXPECT_GE(n, 3800);
    EXPECT_GT(on_bar, n / 50) << world << ": LILI applies no rejection";
  }
}

TEST(Targets, RobotisGridWithExclusions) {
  for (const char* world : {"robotis_stage1", "robotis_stage2", "robotis_stage3"}) {
    // RML's respawnGoal applies the obstacle boxes in every stage 1-3 (the code path is shared),
    // including stage 1, which has no obstacles.
    const bool obstacles = true;
    auto env = tst::make_env(world, {"run.n_envs=64", "env.max_steps=1"});
    // The first target of the run is (0.6, 0).
    for (int i = 0; i < env->n_envs(); ++i) {
      ASSERT_FLOAT_EQ(env->state().target_x[i], 0.6f);
      ASSERT_FLOAT_EQ(env->state().target_y[i], 0.0f);
    }
    const Targets t = collect_targets(*env, 60);
    std::set<std::pair<int, int>> cells;
    int n = 0, near_origin = 0, near_obstacle = 0, near_previous = 0;
    std::string first_origin, first_obstacle, first_previous;
    auto text = [](const Vec2& p) {
      char b[100];
      std::snprintf(b, sizeof b, "(%.9g, %.9g)", p.x, p.y);
      return std::string(b);
    };
    for (const auto& seq : t.per_env) {
      for (size_t k = 0; k < seq.size(); ++k) {
        const Vec2 p = seq[k];
        ++n;
        const double gx = p.x * 10.0, gy = p.y * 10.0;
        const int ix = int(std::lround(gx)), iy = int(std::lround(gy));
        ASSERT_NEAR(gx, ix, 1e-4) << world << ": off the 0.1 grid: " << p.x;
        ASSERT_NEAR(gy, iy, 1e-4) << world << ": off the 0.1 grid: " << p.y;
        ASSERT_LE(std::abs(ix), 12) << world;
        ASSERT_LE(std::abs(iy), 12) << world;
        cells.insert({ix, iy});
        // In grid units a 0.4 m box is |d| <= 4 (inclusive, as RML's abs(...) <= 0.4).
        if (std::abs(ix) <= 4 && std::abs(iy) <= 4 && near_origin++ == 0) first_origin = text(p);
        if (obstacles)
          for (int cx : {-6, 6})
            for (int cy : {-6, 6})
              if (std::abs(ix - cx) <= 4 && std::abs(iy - cy) <= 4 && near_obstacle++ == 0)
                first_obstacle = text(p);
        if (k > 0) {
          // Never both |dx| < 1 and |dy| < 1 from the previous goal.
          const int px = int(std::lround(seq[k - 1].x * 10.0)),
                    py = int(std::lround(seq[k - 1].y * 10.0));
          if (std::abs(ix - px) < 10 && std::abs(iy - py) < 10 && near_previous++ == 0)
            first_previous = text(p) + " after " + text(seq[k - 1]);
        }
      }
    }
    EXPECT_EQ(near_origin, 0) << world << ": " << near_origin << " of " << n
                              << " targets within the 0.4 m box of the origin, e.g. "
                              << first_origin;
    EXPECT_EQ(near_obstacle, 0) << world << ": " << near_obstacle << " of " << n
                                << " targets within a 0.4 m box of an obstacle, e.g. "
                                << first_obstacle;
    EXPECT_EQ(near_previous, 0) << world << ": " << near_previous << " of " << n
                                << " targets within the 1 m box of the previous goal, e.g. "
                                << first_previous;
    EXPECT_GE(n, 3800);
    EXPECT_GT(cells.size(), 100u) << world;  // the grid is well covered
  }
}

TEST(Targets, RobotisFirstTargetAfterReset) {
  auto env = tst::make_env("robotis_stage2", {"run.n_envs=4", "env.max_steps=1"});
  tst::step_all(*env, 0.0f, 0.0f);
  EXPECT_FALSE(env->state().target_x[0] == 0.6f && env->state().target_y[0] == 0.0f &&
               env->state().target_x[1] == 0.6f && env->state().target_y[1] == 0.0f)
      << "later targets are drawn";
  env->reset(99);
  for (int i = 0; i < 4; ++i) {
    EXPECT_FLOAT_EQ(env->state().target_x[i], 0.6f);
    EXPECT_FLOAT_EQ(env->state().target_y[i], 0.0f);
    EXPECT_EQ(env->state().episode[i], 0u);
  }
}

TEST(Targets, FirstGoalOffDrawsTheFirstTargetToo) {
  // target.first_goal=false: the run's first targets come from the grid like every other.
  for (const char* world : {"robotis_stage1", "robotis_stage4"}) {
    auto env = tst::make_env(world, {"run.n_envs=64", "target.first_goal=false"});
    int at_first_goal = 0;
    for (int i = 0; i < env->n_envs(); ++i)
      at_first_goal += env->state().target_x[i] == 0.6f && env->state().target_y[i] == 0.0f;
    EXPECT_LT(at_first_goal, 16) << world;
  }
}

TEST(Targets, Stage4GoalListNeverRepeats) {
  auto env = tst::make_env("robotis_stage4", {"run.n_envs=64", "env.max_steps=1"});
  const std::vector<Vec2>& goals = env->world().goal_list;
  ASSERT_EQ(goals.size(), 13u);
  const Targets t = collect_targets(*env, 60);
  std::vector<int> hist(13, 0);
  int n = 0;
  for (const auto& seq : t.per_env) {
    int prev = -1;
    for (const Vec2& p : seq) {
      int idx = -1;
      for (int k = 0; k < 13; ++k)
        if (std::fabs(p.x - goals[k].x) < 1e-6f && std::fabs(p.y - goals[k].y) < 1e-6f) idx = k;
      ASSERT_GE(idx, 0) << "target (" << p.x << ", " << p.y << ") not in the goal list";
      ASSERT_NE(idx, prev) << "the same goal twice in a row";
      prev = idx;
      ++hist[idx];
      ++n;
    }
  }
  EXPECT_GE(n, 3800);
  for (int k = 0; k < 13; ++k) EXPECT_GT(hist[k], n / 13 / 2) << "goal " << k << " is rare";
}
