// learners/planners/grid.hpp: A* and Dijkstra against an independent shortest-path reference
// (Bellman-Ford relaxation over the same 8-connected grid), hand-computed lengths, the smoothed
// path's contract, and the failures.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <vector>

#include "core/collision.hpp"
#include "core/rng.hpp"
#include "learners/planners/grid.hpp"
#include "learners/planners/meta.hpp"
#include "learners/planners/sampling.hpp"

using namespace batchnav;

namespace {

Map random_map(CounterRng& rng, int boxes) {
  Map m;
  // A 6 x 6 m room of 0.1 m walls, boxes inside.
  m.add_box({0.0f, 3.0f, 3.1f, 0.05f, 0.0f});
  m.add_box({0.0f, -3.0f, 3.1f, 0.05f, 0.0f});
  m.add_box({3.0f, 0.0f, 0.05f, 3.1f, 0.0f});
  m.add_box({-3.0f, 0.0f, 0.05f, 3.1f, 0.0f});
  for (int k = 0; k < boxes; ++k)
    m.add_box({rng.uniform(-2.5f, 2.5f), rng.uniform(-2.5f, 2.5f), rng.uniform(0.05f, 0.6f),
               rng.uniform(0.05f, 0.6f), rng.uniform(-1.5f, 1.5f)});
  m.finalize();
  return m;
}

// Shortest 8-connected path costs (cells) from cell s by relaxation to a fixed point, with the
// same move rules as the planner but none of its code.
std::vector<double> bellman_ford(const PlanGrid& g, int si, int sj) {
  const int w = g.geometry.width, h = g.geometry.height;
  auto free_at = [&](int i, int j) {
    return i >= 0 && j >= 0 && i < w && j < h && !g.blocked[size_t(j) * w + size_t(i)];
  };
  std::vector<double> d(size_t(w) * h, std::numeric_limits<double>::infinity());
  d[size_t(sj) * w + size_t(si)] = 0.0;
  for (bool changed = true; changed;) {
    changed = false;
    for (int j = 0; j < h; ++j)
      for (int i = 0; i < w; ++i) {
        if (!free_at(i, j)) continue;
        double& here = d[size_t(j) * w + size_t(i)];
        for (int dj = -1; dj <= 1; ++dj)
          for (int di = -1; di <= 1; ++di) {
            if ((di == 0 && dj == 0) || !free_at(i + di, j + dj)) continue;
            if (di != 0 && dj != 0 && (!free_at(i + di, j) || !free_at(i, j + dj))) continue;
            const double c = d[size_t(j + dj) * w + size_t(i + di)] +
                             (di != 0 && dj != 0 ? std::sqrt(2.0) : 1.0);
            if (c < here - 1e-12) here = c, changed = true;
          }
      }
  }
  return d;
}

Vec2 centre(const PlanGrid& g, int i, int j) {
  return {g.geometry.x_at(i) + 0.5f * g.geometry.resolution,
          g.geometry.y_at(j) + 0.5f * g.geometry.resolution};
}

}  // namespace

TEST(GridPlanner, AStarAndDijkstraAreOptimalAndAgree) {
  CounterRng rng(stream_key(72, 1));
  int compared = 0, unreachable = 0;
  for (int trial = 0; trial < 6; ++trial) {
    const Map m = random_map(rng, 4 + 2 * trial);
    const PlanGrid g = make_plan_grid(m, 0.105f, 0.1f);
    for (int pair = 0; pair < 6; ++pair) {
      int si, sj, ti, tj;
      do {
        si = int(rng.below(uint32_t(g.geometry.width))),
        sj = int(rng.below(uint32_t(g.geometry.height)));
      } while (g.blocked[size_t(sj) * g.geometry.width + size_t(si)]);
      do {
        ti = int(rng.below(uint32_t(g.geometry.width))),
        tj = int(rng.below(uint32_t(g.geometry.height)));
      } while (g.blocked[size_t(tj) * g.geometry.width + size_t(ti)]);
      // Start and goal at the cells' centres: the path length is the grid cost times the cell.
      const Vec2 s = centre(g, si, sj), t = centre(g, ti, tj);
      const PlanResult a = grid_plan(g, s, t, GridSearch::kAStar);
      const PlanResult d = grid_plan(g, s, t, GridSearch::kDijkstra);
      const double ref = bellman_ford(g, si, sj)[size_t(tj) * g.geometry.width + size_t(ti)];
      ++compared;
      ASSERT_EQ(a.found, d.found);
      ASSERT_EQ(a.found, std::isfinite(ref)) << a.why;
      if (!a.found) {
        ++unreachable;
        EXPECT_EQ(a.why, "no path");
        continue;
      }
      EXPECT_NEAR(a.length, ref * 0.1, 1e-4) << "trial " << trial << " pair " << pair;
      EXPECT_NEAR(d.length, ref * 0.1, 1e-4);
      EXPECT_LE(a.expanded, d.expanded);
      // Every cell of the path is traversable and each step one of the 8 moves.
      for (size_t k = 1; k + 1 < a.path.size(); ++k) {
        int i, j;
        ASSERT_TRUE(g.cell_of(a.path[k], i, j));
        EXPECT_FALSE(g.blocked[size_t(j) * g.geometry.width + size_t(i)]);
        EXPECT_FALSE(circle_hits_map(m, a.path[k].x, a.path[k].y, 0.105f));
      }
      // Smoothed: same ends, never longer, at least the straight line.
      const auto sm = smooth_path(g, a.path);
      EXPECT_EQ(sm.front().x, s.x);
      EXPECT_EQ(sm.back().y, t.y);
      EXPECT_LE(path_length(sm), a.length + 1e-9);
      EXPECT_GE(path_length(sm), std::hypot(double(t.x) - s.x, double(t.y) - s.y) - 1e-6);
    }
  }
  EXPECT_LT(unreachable, compared);
}

TEST(GridPlanner, HandComputedLengthsInAnEmptyRoom) {
  CounterRng rng(stream_key(72, 2));
  const Map m = random_map(rng, 0);
  const PlanGrid g = make_plan_grid(m, 0.1f, 0.1f);
  // The same row: 3 cells to the right (0.3 m between the centres), plus the two ends.
  const Vec2 s{0.01f, 0.02f}, t{0.33f, 0.04f};
  const PlanResult r = grid_plan(g, s, t, GridSearch::kAStar);
  ASSERT_TRUE(r.found);
  int i0, j0, i1, j1;
  g.cell_of(s, i0, j0), g.cell_of(t, i1, j1);
  const Vec2 c0 = centre(g, i0, j0), c1 = centre(g, i1, j1);
  const double expect = std::hypot(double(c0.x) - s.x, double(c0.y) - s.y) +
                        0.1 * std::abs(i1 - i0) +
                        std::hypot(double(t.x) - c1.x, double(t.y) - c1.y);
  EXPECT_EQ(j0, j1);
  EXPECT_NEAR(r.length, expect, 1e-5);
  // A diagonal: 10 cells up and 10 right is 10 sqrt 2 cells.
  const Vec2 a = centre(g, i0, j0), b = centre(g, i0 + 10, j0 + 10);
  EXPECT_NEAR(grid_plan(g, a, b, GridSearch::kDijkstra).length, 1.0 * std::sqrt(2.0), 1e-5);
  // 10 right and 4 up: 6 straight + 4 diagonal.
  const Vec2 c = centre(g, i0 + 10, j0 + 4);
  EXPECT_NEAR(grid_plan(g, a, c, GridSearch::kAStar).length, 0.6 + 0.4 * std::sqrt(2.0), 1e-5);
  // Smoothing in an empty room gives the straight line.
  const auto sm = smooth_path(g, grid_plan(g, a, c, GridSearch::kAStar).path);
  EXPECT_EQ(sm.size(), 2u);
  EXPECT_NEAR(path_length(sm), std::hypot(1.0, 0.4), 1e-5);
}

TEST(GridPlanner, BlockedEndsAndWalledOffGoals) {
  Map m;
  m.add_box({0.0f, 0.0f, 0.5f, 0.5f, 0.0f});
  m.add_box({3.0f, 0.0f, 0.05f, 3.0f, 0.0f});  // a wall from y = -3 to 3 at x = 3
  m.add_box({-3.0f, 0.0f, 0.05f, 3.0f, 0.0f});
  m.add_box({0.0f, 3.0f, 3.0f, 0.05f, 0.0f});
  m.add_box({0.0f, -3.0f, 3.0f, 0.05f, 0.0f});
  // A closed 1 m pen around (-1.5, -1.5).
  m.add_box({-1.5f, -1.0f, 0.55f, 0.05f, 0.0f});
  m.add_box({-1.5f, -2.0f, 0.55f, 0.05f, 0.0f});
  m.add_box({-1.0f, -1.5f, 0.05f, 0.55f, 0.0f});
  m.add_box({-2.0f, -1.5f, 0.05f, 0.55f, 0.0f});
  m.finalize();
  const PlanGrid g = make_plan_grid(m, 0.105f, 0.05f);
  EXPECT_EQ(grid_plan(g, {0.0f, 0.0f}, {1.5f, 1.5f}, GridSearch::kAStar).why, "start blocked");
  EXPECT_EQ(grid_plan(g, {1.5f, 1.5f}, {0.55f, 0.0f}, GridSearch::kAStar).why, "goal blocked");
  EXPECT_EQ(grid_plan(g, {1.5f, 1.5f}, {50.0f, 0.0f}, GridSearch::kAStar).why, "goal blocked");
  const PlanResult out = grid_plan(g, {1.5f, 1.5f}, {-1.5f, -1.5f}, GridSearch::kDijkstra);
  EXPECT_FALSE(out.found);
  EXPECT_EQ(out.why, "no path");  // inside the pen
  const PlanResult around = grid_plan(g, {-1.5f, 0.0f}, {1.5f, 0.0f}, GridSearch::kAStar);
  ASSERT_TRUE(around.found);
  EXPECT_GT(around.length, 3.0);  // around the block
}

// OMPL's RRT* and PRM with the simulator's collision test: a path that is valid state by state,
// no shorter than the straight line, near smoothed A*'s length (a loose bound: the budget is
// short here; docs/PLANNERS.md measures the default one).
TEST(SamplingPlanner, RrtStarAndPrmFindValidNearShortestPaths) {
  set_sampling_seed(5);
  Map m;
  m.add_box({0.0f, 2.0f, 2.1f, 0.05f, 0.0f});
  m.add_box({0.0f, -2.0f, 2.1f, 0.05f, 0.0f});
  m.add_box({2.0f, 0.0f, 0.05f, 2.1f, 0.0f});
  m.add_box({-2.0f, 0.0f, 0.05f, 2.1f, 0.0f});
  m.add_box({0.0f, 0.3f, 0.1f, 1.4f, 0.0f});  // a wall between start and goal, open below
  m.finalize();
  const PlanGrid g = make_plan_grid(m, 0.105f, 0.05f);
  const OccupancyGrid& gg = g.geometry;
  const Aabb bounds{gg.origin_x, gg.origin_y, gg.x_at(gg.width), gg.y_at(gg.height)};
  const Vec2 s{-1.0f, 0.5f}, t{1.0f, 0.5f};
  const PlanResult a = grid_plan(g, s, t, GridSearch::kAStar);
  ASSERT_TRUE(a.found);
  const double smoothed_astar = path_length(smooth_path(g, a.path));
  for (SamplingPlanner kind : {SamplingPlanner::kRRTStar, SamplingPlanner::kPRM}) {
    double smoothed = 0.0;
    const PlanResult r = sampling_plan(m, 0.105f, bounds, s, t, kind, 0.3, smoothed);
    ASSERT_TRUE(r.found) << r.why;
    EXPECT_EQ(r.path.front().x, s.x);
    EXPECT_EQ(r.path.back().x, t.x);
    for (const Vec2& p : r.path) EXPECT_FALSE(circle_hits_map(m, p.x, p.y, 0.105f));
    EXPECT_GE(r.length, 2.0 * std::hypot(1.0, 1.1) - 0.3);  // around the wall's end at y = -1.1
    EXPECT_LE(smoothed, r.length + 1e-9);
    EXPECT_LT(smoothed, 1.15 * smoothed_astar);
    EXPECT_GT(r.expanded, 0);
  }
  double ignored;
  EXPECT_EQ(
      sampling_plan(m, 0.105f, bounds, {0.0f, 0.3f}, t, SamplingPlanner::kRRTStar, 0.1, ignored)
          .why,
      "start blocked");
}

namespace {

// The room with a wall between start and goal (open at both ends), as the OMPL test uses.
Map walled_room() {
  Map m;
  m.add_box({0.0f, 2.0f, 2.1f, 0.05f, 0.0f});
  m.add_box({0.0f, -2.0f, 2.1f, 0.05f, 0.0f});
  m.add_box({2.0f, 0.0f, 0.05f, 2.1f, 0.0f});
  m.add_box({-2.0f, 0.0f, 0.05f, 2.1f, 0.0f});
  m.add_box({0.0f, 0.3f, 0.1f, 1.4f, 0.0f});
  m.finalize();
  return m;
}

// Every sample of the path, every quarter cell, in a traversable cell.
bool path_in_free_cells(const PlanGrid& g, const std::vector<Vec2>& p) {
  for (size_t k = 1; k < p.size(); ++k) {
    const double dx = p[k].x - p[k - 1].x, dy = p[k].y - p[k - 1].y;
    const int n = std::max(1, int(std::ceil(std::hypot(dx, dy) / (0.25 * g.geometry.resolution))));
    for (int m = 0; m <= n; ++m) {
      int i, j;
      if (!g.cell_of({float(p[k - 1].x + dx * m / n), float(p[k - 1].y + dy * m / n)}, i, j) ||
          g.blocked[size_t(j) * g.geometry.width + size_t(i)])
        return false;
    }
  }
  return true;
}

}  // namespace

TEST(SwarmPlanners, QpsoAndGaFindFreePathsDeterministically) {
  const Map m = walled_room();
  const PlanGrid g = make_plan_grid(m, 0.105f, 0.05f);
  const Vec2 s{-1.0f, 0.5f}, t{1.0f, 0.5f};
  const double astar = path_length(smooth_path(g, grid_plan(g, s, t, GridSearch::kAStar).path));
  SwarmSettings set;
  // Stochastic searches: over 10 seeds each finds a way round the wall in most, and every path
  // it calls found is collision-free (cell by cell) and no shorter than going round.
  for (int which = 0; which < 2; ++which) {
    int found = 0;
    for (uint64_t seed = 0; seed < 10; ++seed) {
      const PlanResult a = which ? ga_plan(g, s, t, set, seed) : qpso_plan(g, s, t, set, seed);
      if (!a.found) {
        EXPECT_EQ(a.why, "no collision-free path found");
        continue;
      }
      ++found;
      EXPECT_EQ(a.path.size(), size_t(set.waypoints + 2));
      EXPECT_TRUE(path_in_free_cells(g, a.path)) << which << " seed " << seed;
      EXPECT_NEAR(a.length, path_length(a.path), 1e-9);
      EXPECT_GE(a.length, astar - 0.05)
          << which << " seed " << seed;  // any-angle A* is near-optimal
      EXPECT_LT(a.length, 2.0 * astar) << which << " seed " << seed;
      const PlanResult b = which ? ga_plan(g, s, t, set, seed) : qpso_plan(g, s, t, set, seed);
      EXPECT_EQ(a.length, b.length) << "the same seed, another path";
    }
    EXPECT_GE(found, 5) << (which ? "GA" : "QPSO");
  }
  // Without a way through: not found, and said so.
  Map closed = walled_room();
  closed.add_box({0.0f, 1.85f, 0.1f, 0.15f, 0.0f});
  closed.add_box({0.0f, -1.55f, 0.1f, 0.45f, 0.0f});
  closed.finalize();
  const PlanGrid cg = make_plan_grid(closed, 0.105f, 0.05f);
  ASSERT_FALSE(grid_plan(cg, s, t, GridSearch::kAStar).found);
  const PlanResult none = ga_plan(cg, s, t, set, 3);
  EXPECT_FALSE(none.found);
  EXPECT_EQ(none.why, "no collision-free path found");
}

TEST(QLearningPlanner, GreedyPathIsAGridPathNoShorterThanAStars) {
  const Map m = walled_room();
  QLearningSettings q;
  const Vec2 s{-1.0f, 0.5f}, t{1.0f, 0.5f};
  const PlanResult r = qlearning_plan(m, 0.105f, s, t, q, 9);
  ASSERT_TRUE(r.found) << r.why;
  // On the same coarse grid A* is optimal: Q-learning's path can only match or exceed it.
  const PlanGrid coarse = make_plan_grid(m, 0.105f, q.cell);
  const PlanResult a = grid_plan(coarse, s, t, GridSearch::kAStar);
  ASSERT_TRUE(a.found);
  EXPECT_GE(r.length, a.length - 1e-6);
  EXPECT_LT(r.length, 1.3 * a.length);
  EXPECT_TRUE(path_in_free_cells(coarse, std::vector<Vec2>(r.path.begin() + 1, r.path.end() - 1)));
  EXPECT_EQ(qlearning_plan(m, 0.105f, s, t, q, 9).length, r.length);
}
