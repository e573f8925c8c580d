// Population planners over waypoint sequences, and tabular Q-learning on the grid: the
// baselines of seed 003 (QPSO, its eq. 8 and 11; a genetic algorithm) and seed 000 (Q-learning).
//
// QPSO and GA search paths start -> w_1 ... w_K -> goal (K free waypoints, 2K numbers) for the
// least cost = length + penalty * (the length of the path lying in blocked cells of the
// PlanGrid, cell by cell), plus ten map diagonals for any path with a blocked part (so that every
// collision-free path ranks above every other). A path is feasible when that blocked length is 0;
// the best feasible path found is returned ("no collision-free path found" otherwise).
//  - QPSO (seed 003 eq. 8): x_i <- p_i + lambda * sign(g - x_i) * L_i * ln(1 / u), per
//    coordinate, u ~ U(0, 1); L_i = kappa * |g - x_i| / (|g - p_i| + eps) (eq. 11), capped at
//    the map's diagonal. The DRL/GRU weight of eq. 10 is replaced by its static part: lambda is
//    the contraction-expansion coefficient, lowered linearly from beta_start to beta_end over
//    the iterations (the classical QPSO schedule, 1.0 -> 0.5).
//  - GA: tournament selection (3), one-point crossover of the waypoint lists (0.9), Gaussian
//    mutation of each coordinate (0.1; sigma from a tenth of the map's size down to a
//    hundredth), two elites kept. Seed 003 names the GA without its settings; these are ours.
// Both start from a population half of waypoints along the straight line with Gaussian scatter
// (half the distance), half of waypoints uniform over the map, draw from a counter-based stream
// of `seed`, and are deterministic.
//
// Q-learning (seed 000's baseline): states are the traversable cells of a grid of
// `cell` metres (coarser than the planning grid: seed 000's grid world), actions the 8 moves
// (no corner cutting), reward -move length per step and +goal_reward on reaching the goal cell,
// epsilon-greedy episodes from the start cell (each at most 20 (width + height) steps, all of
// them at most max_updates), alpha / gamma as given; the path is the greedy rollout (no path
// when it loops: not converged within the budget).
#pragma once

#include <cstdint>

#include "learners/planners/grid.hpp"

namespace batchnav {

struct SwarmSettings {
  int waypoints = 5;
  int population = 40;
  int iterations = 300;
  double penalty = 100.0;
  double beta_start = 1.0, beta_end = 0.5, kappa = 1.0;  // QPSO
  double crossover = 0.9, mutation = 0.1;                // GA
};

PlanResult qpso_plan(const PlanGrid& g, Vec2 start, Vec2 goal, const SwarmSettings& s,
                     uint64_t seed);
PlanResult ga_plan(const PlanGrid& g, Vec2 start, Vec2 goal, const SwarmSettings& s, uint64_t seed);

struct QLearningSettings {
  float cell = 0.2f;  // m
  int episodes = 3000;
  double alpha = 0.2, gamma = 0.99, epsilon = 0.2, goal_reward = 100.0;
  long long max_updates = 20'000'000;  // in all episodes: a large map stops here
};

// `map` and `robot_radius` build the coarse grid.
PlanResult qlearning_plan(const Map& map, float robot_radius, Vec2 start, Vec2 goal,
                          const QLearningSettings& s, uint64_t seed);

}  // namespace batchnav
