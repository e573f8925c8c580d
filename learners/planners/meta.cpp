#include "learners/planners/meta.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

#include "core/rng.hpp"

namespace batchnav {

namespace {

using Clock = std::chrono::steady_clock;
using Genome = std::vector<double>;  // x1, y1, ..., xK, yK

struct Problem {
  const PlanGrid& g;
  Vec2 start, goal;
  const SwarmSettings& s;
  double lo_x, lo_y, hi_x, hi_y;

  Problem(const PlanGrid& grid, Vec2 a, Vec2 b, const SwarmSettings& st)
      : g(grid), start(a), goal(b), s(st) {
    const OccupancyGrid& o = grid.geometry;
    lo_x = o.origin_x, lo_y = o.origin_y, hi_x = o.x_at(o.width), hi_y = o.y_at(o.height);
  }
  double diagonal() const { return std::hypot(hi_x - lo_x, hi_y - lo_y); }
  bool blocked_at(double x, double y) const { return g.blocked_at({float(x), float(y)}); }
  std::vector<Vec2> path(const Genome& x) const {
    std::vector<Vec2> p{start};
    for (size_t k = 0; k + 1 < x.size(); k += 2) p.push_back({float(x[k]), float(x[k + 1])});
    p.push_back(goal);
    return p;
  }
  // Length, and the length lying in blocked cells (cell by cell along each segment; outside
  // the grid counts as blocked).
  void measure(const Genome& x, double& length, double& blocked) const {
    length = blocked = 0.0;
    const std::vector<Vec2> p = path(x);
    for (size_t k = 1; k < p.size(); ++k) {
      const double len = std::hypot(double(p[k].x) - p[k - 1].x, double(p[k].y) - p[k - 1].y);
      length += len;
      blocked += blocked_length(p[k - 1], p[k], len);
    }
  }
  double blocked_length(Vec2 a, Vec2 b, double len) const {
    if (len <= 0.0) return 0.0;
    const OccupancyGrid& o = g.geometry;
    double out = 0.0;
    walk_cells(o, a.x, a.y, (double(b.x) - a.x) / len, (double(b.y) - a.y) / len, len,
               [&](int i, int j, double t0, double t1) {
                 if (i < 0 || j < 0 || i >= o.width || j >= o.height ||
                     g.blocked[size_t(j) * size_t(o.width) + size_t(i)] != 0)
                   out += t1 - t0;
                 return true;
               });
    return out;
  }
  double cost(const Genome& x) const {
    double len, bl;
    measure(x, len, bl);
    // Any collision-free path beats any other (Deb's rule); among the others the blocked
    // length guides the search. Without the step, a path that clips a corner by a millimetre
    // would beat the detour around it.
    return len + s.penalty * bl + (bl > 0.0 ? 10.0 * diagonal() : 0.0);
  }
  void clamp(Genome& x) const {
    for (size_t k = 0; k + 1 < x.size(); k += 2)
      x[k] = std::clamp(x[k], lo_x, hi_x), x[k + 1] = std::clamp(x[k + 1], lo_y, hi_y);
  }
  // Member k of the initial population: odd ones with waypoints spread along the straight line,
  // scattered by half the distance; even ones with waypoints anywhere in the bounds.
  Genome initial(CounterRng& rng, size_t k) const {
    Genome x;
    const double d = std::hypot(double(goal.x) - start.x, double(goal.y) - start.y);
    for (int w = 1; w <= s.waypoints; ++w) {
      const double f = double(w) / (s.waypoints + 1);
      if (k % 2) {
        x.push_back(start.x + f * (goal.x - start.x) + 0.5 * d * rng.normal());
        x.push_back(start.y + f * (goal.y - start.y) + 0.5 * d * rng.normal());
      } else {
        x.push_back(lo_x + (hi_x - lo_x) * double(rng.uniform()));
        x.push_back(lo_y + (hi_y - lo_y) * double(rng.uniform()));
      }
    }
    clamp(x);
    return x;
  }
  PlanResult result(const Genome& best, long long evaluations, Clock::time_point t0) const {
    PlanResult r;
    double len, bl;
    measure(best, len, bl);
    r.expanded = evaluations;
    r.found = bl == 0.0;
    if (r.found) {
      r.path = path(best);
      r.length = len;
    } else {
      r.why = "no collision-free path found";
    }
    r.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
    return r;
  }
};

PlanResult blocked_end(const PlanGrid& g, Vec2 start, Vec2 goal, Clock::time_point t0) {
  PlanResult r;
  if (g.blocked_at(start))
    r.why = "start blocked";
  else if (g.blocked_at(goal))
    r.why = "goal blocked";
  r.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  return r;
}

double norm(const Genome& a, const Genome& b) {
  double s = 0.0;
  for (size_t k = 0; k < a.size(); ++k) s += (a[k] - b[k]) * (a[k] - b[k]);
  return std::sqrt(s);
}

}  // namespace

PlanResult qpso_plan(const PlanGrid& g, Vec2 start, Vec2 goal, const SwarmSettings& s,
                     uint64_t seed) {
  const auto t0 = Clock::now();
  if (PlanResult b = blocked_end(g, start, goal, t0); !b.why.empty()) return b;
  const Problem pr(g, start, goal, s);
  CounterRng rng(stream_key(seed, 0x5150534full));  // "QPSO"
  std::vector<Genome> x(size_t(s.population)), p;
  std::vector<double> pc(x.size());
  for (size_t i = 0; i < x.size(); ++i) x[i] = pr.initial(rng, i), pc[i] = pr.cost(x[i]);
  p = x;
  size_t best = size_t(std::min_element(pc.begin(), pc.end()) - pc.begin());
  long long evals = s.population;
  const double cap = pr.diagonal(), eps = 1e-9;
  for (int t = 0; t < s.iterations; ++t) {
    const double beta =
        s.beta_start + (s.beta_end - s.beta_start) * t / std::max(1, s.iterations - 1);
    const Genome gbest = p[best];
    for (size_t i = 0; i < x.size(); ++i) {
      const double L = std::min(cap, s.kappa * norm(gbest, x[i]) / (norm(gbest, p[i]) + eps));
      for (size_t d = 0; d < x[i].size(); ++d) {
        const double u = std::max(1e-12, double(rng.uniform()));
        const double diff = gbest[d] - x[i][d];
        const double sign = diff > 0 ? 1.0 : diff < 0 ? -1.0 : (rng.uniform() < 0.5f ? -1.0 : 1.0);
        x[i][d] = p[i][d] + beta * sign * L * std::log(1.0 / u);
      }
      pr.clamp(x[i]);
      const double c = pr.cost(x[i]);
      ++evals;
      if (c < pc[i]) {
        pc[i] = c, p[i] = x[i];
        if (c < pc[best]) best = i;
      }
    }
  }
  return pr.result(p[best], evals, t0);
}

PlanResult ga_plan(const PlanGrid& g, Vec2 start, Vec2 goal, const SwarmSettings& s,
                   uint64_t seed) {
  const auto t0 = Clock::now();
  if (PlanResult b = blocked_end(g, start, goal, t0); !b.why.empty()) return b;
  const Problem pr(g, start, goal, s);
  CounterRng rng(stream_key(seed, 0x4741ull));  // "GA"
  const size_t n = size_t(std::max(4, s.population));
  std::vector<Genome> pop(n), next(n);
  std::vector<double> cost(n);
  for (size_t i = 0; i < n; ++i) pop[i] = pr.initial(rng, i), cost[i] = pr.cost(pop[i]);
  long long evals = static_cast<long long>(n);
  const double extent = std::max(pr.hi_x - pr.lo_x, pr.hi_y - pr.lo_y);
  auto tournament = [&]() -> const Genome& {
    size_t b = rng.below(uint32_t(n));
    for (int k = 1; k < 3; ++k) {
      const size_t c = rng.below(uint32_t(n));
      if (cost[c] < cost[b]) b = c;
    }
    return pop[b];
  };
  for (int t = 0; t < s.iterations; ++t) {
    std::vector<size_t> order(n);
    for (size_t i = 0; i < n; ++i) order[i] = i;
    std::stable_sort(order.begin(), order.end(),
                     [&](size_t a, size_t b) { return cost[a] < cost[b]; });
    next[0] = pop[order[0]], next[1] = pop[order[1]];  // elites, and their costs
    const double elite0 = cost[order[0]], elite1 = cost[order[1]];
    const double sigma = extent * (0.1 + (0.01 - 0.1) * t / std::max(1, s.iterations - 1));
    for (size_t i = 2; i < n; ++i) {
      Genome child = tournament();
      if (rng.uniform() < s.crossover && s.waypoints > 1) {
        const Genome& other = tournament();
        const size_t cut = 2 * (1 + rng.below(uint32_t(s.waypoints - 1)));
        std::copy(other.begin() + long(cut), other.end(), child.begin() + long(cut));
      }
      for (double& v : child)
        if (rng.uniform() < s.mutation) v += sigma * rng.normal();
      pr.clamp(child);
      next[i] = std::move(child);
    }
    pop.swap(next);
    cost[0] = elite0, cost[1] = elite1;
    for (size_t i = 2; i < n; ++i) cost[i] = pr.cost(pop[i]);
    evals += static_cast<long long>(n - 2);
  }
  const size_t best = size_t(std::min_element(cost.begin(), cost.end()) - cost.begin());
  return pr.result(pop[best], evals, t0);
}

PlanResult qlearning_plan(const Map& map, float radius, Vec2 start, Vec2 goal,
                          const QLearningSettings& s, uint64_t seed) {
  const auto t0 = Clock::now();
  const PlanGrid g = make_plan_grid(map, radius, s.cell);
  if (PlanResult b = blocked_end(g, start, goal, t0); !b.why.empty()) return b;
  PlanResult r;
  const int w = g.geometry.width, h = g.geometry.height;
  int si, sj, gi, gj;
  g.cell_of(start, si, sj), g.cell_of(goal, gi, gj);
  auto free_at = [&](int i, int j) { return !g.blocked_cell(i, j); };
  static const int kDi[8] = {1, -1, 0, 0, 1, 1, -1, -1}, kDj[8] = {0, 0, 1, -1, 1, -1, 1, -1};
  auto allowed = [&](int i, int j, int a) {
    const int x = i + kDi[a], y = j + kDj[a];
    return free_at(x, y) && (a < 4 || (free_at(x, j) && free_at(i, y)));
  };
  std::vector<double> q(size_t(w) * size_t(h) * 8, 0.0);
  auto qa = [&](int i, int j, int a) -> double& {
    return q[(size_t(j) * size_t(w) + size_t(i)) * 8 + size_t(a)];
  };
  auto greedy = [&](int i, int j) {
    int best = -1;
    for (int a = 0; a < 8; ++a)
      if (allowed(i, j, a) && (best < 0 || qa(i, j, a) > qa(i, j, best))) best = a;
    return best;
  };
  CounterRng rng(stream_key(seed, 0x514cull));  // "QL"
  const int max_steps = 20 * (w + h);
  long long updates = 0;
  for (int e = 0; e < s.episodes && updates < s.max_updates; ++e) {
    int i = si, j = sj;
    for (int t = 0; t < max_steps && !(i == gi && j == gj); ++t) {
      int a = greedy(i, j);
      if (a < 0) break;  // boxed in
      if (rng.uniform() < s.epsilon) {
        int legal[8], m = 0;
        for (int b = 0; b < 8; ++b)
          if (allowed(i, j, b)) legal[m++] = b;
        a = legal[rng.below(uint32_t(m))];
      }
      const int x = i + kDi[a], y = j + kDj[a];
      const bool at_goal = x == gi && y == gj;
      const double rew = -(a < 4 ? 1.0 : std::sqrt(2.0)) + (at_goal ? s.goal_reward : 0.0);
      const int next = at_goal ? -1 : greedy(x, y);
      const double target = rew + (next < 0 ? 0.0 : s.gamma * qa(x, y, next));
      qa(i, j, a) += s.alpha * (target - qa(i, j, a));
      ++updates;
      i = x, j = y;
    }
  }
  // The greedy rollout.
  std::vector<uint8_t> seen(size_t(w) * size_t(h), 0);
  int i = si, j = sj;
  r.path.push_back(start);  // then every cell centre from the start cell's, as grid_plan's path
  r.path.push_back({g.geometry.x_at(si) + 0.5f * s.cell, g.geometry.y_at(sj) + 0.5f * s.cell});
  while (!(i == gi && j == gj)) {
    seen[size_t(j) * size_t(w) + size_t(i)] = 1;
    const int a = greedy(i, j);
    if (a < 0 || seen[size_t(j + kDj[a]) * size_t(w) + size_t(i + kDi[a])]) {
      r.path.clear();
      r.why = "the greedy policy loops (not converged in the episodes given)";
      r.expanded = updates;
      r.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
      return r;
    }
    i += kDi[a], j += kDj[a];
    r.path.push_back({g.geometry.x_at(i) + 0.5f * s.cell, g.geometry.y_at(j) + 0.5f * s.cell});
  }
  r.path.push_back(goal);
  r.found = true;
  r.length = path_length(r.path);
  r.expanded = updates;
  r.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  return r;
}

}  // namespace batchnav
