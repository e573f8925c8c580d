#include "learners/planners/grid.hpp"

#include <chrono>
#include <cmath>
#include <limits>
#include <queue>

#include "core/collision.hpp"

namespace batchnav {

int PlanGrid::cell_of(Vec2 p, int& i, int& j) const {
  const OccupancyGrid& g = geometry;
  i = int(std::floor((p.x - g.origin_x) / g.resolution));
  j = int(std::floor((p.y - g.origin_y) / g.resolution));
  return i >= 0 && j >= 0 && i < g.width && j < g.height;
}

PlanGrid make_plan_grid(const Map& map, float robot_radius, float resolution) {
  PlanGrid p;
  OccupancyGrid& g = p.geometry;
  const Aabb b = map.bounds();
  const float pad = robot_radius + resolution;
  g.resolution = resolution;
  g.origin_x = std::floor((b.min_x - pad) / resolution) * resolution;
  g.origin_y = std::floor((b.min_y - pad) / resolution) * resolution;
  g.width = std::max(1, int(std::ceil((b.max_x + pad - g.origin_x) / resolution)));
  g.height = std::max(1, int(std::ceil((b.max_y + pad - g.origin_y) / resolution)));
  p.blocked.resize(size_t(g.width) * size_t(g.height));
  for (int j = 0; j < g.height; ++j)
    for (int i = 0; i < g.width; ++i)
      p.blocked[size_t(j) * size_t(g.width) + size_t(i)] = circle_hits_map(
          map, g.x_at(i) + 0.5f * resolution, g.y_at(j) + 0.5f * resolution, robot_radius);
  return p;
}

double path_length(const std::vector<Vec2>& path) {
  double len = 0.0;
  for (size_t k = 1; k < path.size(); ++k)
    len += std::hypot(double(path[k].x) - path[k - 1].x, double(path[k].y) - path[k - 1].y);
  return len;
}

PlanResult grid_plan(const PlanGrid& p, Vec2 start, Vec2 goal, GridSearch kind) {
  const auto t0 = std::chrono::steady_clock::now();
  PlanResult r;
  const OccupancyGrid& g = p.geometry;
  const int w = g.width;
  int si, sj, gi, gj;
  auto done = [&](const char* why) {
    r.why = why;
    r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return r;
  };
  auto blocked = [&](int i, int j) { return p.blocked_cell(i, j); };
  if (p.blocked_at(start)) return done("start blocked");
  if (p.blocked_at(goal)) return done("goal blocked");
  p.cell_of(start, si, sj), p.cell_of(goal, gi, gj);

  const double inf = std::numeric_limits<double>::infinity(), diag = std::sqrt(2.0);
  const size_t n = size_t(w) * size_t(g.height);
  std::vector<double> cost(n, inf);
  std::vector<int32_t> parent(n, -1);
  std::vector<uint8_t> closed(n, 0);
  auto h = [&](int i, int j) {
    if (kind == GridSearch::kDijkstra) return 0.0;
    const int dx = std::abs(i - gi), dy = std::abs(j - gj);
    return double(std::max(dx, dy) - std::min(dx, dy)) + diag * double(std::min(dx, dy));
  };
  // (f, g, cell): the smaller f first, then the larger g (deeper), then the cell index.
  struct Node {
    double f, g;
    int32_t k;
    bool operator<(const Node& o) const {
      if (f != o.f) return f > o.f;
      if (g != o.g) return g < o.g;
      return k > o.k;
    }
  };
  std::priority_queue<Node> open;
  const int32_t s = sj * w + si, t = gj * w + gi;
  cost[size_t(s)] = 0.0;
  open.push({h(si, sj), 0.0, s});
  static const int kDi[8] = {1, -1, 0, 0, 1, 1, -1, -1}, kDj[8] = {0, 0, 1, -1, 1, -1, 1, -1};
  while (!open.empty()) {
    const Node cur = open.top();
    open.pop();
    if (closed[size_t(cur.k)]) continue;
    closed[size_t(cur.k)] = 1;
    ++r.expanded;
    if (cur.k == t) break;
    const int i = cur.k % w, j = cur.k / w;
    for (int m = 0; m < 8; ++m) {
      const int a = i + kDi[m], b = j + kDj[m];
      if (blocked(a, b)) continue;
      if (m >= 4 && (blocked(a, j) || blocked(i, b))) continue;  // no corner cutting
      const int32_t k = b * w + a;
      const double c = cur.g + (m >= 4 ? diag : 1.0);
      if (c < cost[size_t(k)]) {
        cost[size_t(k)] = c;
        parent[size_t(k)] = cur.k;
        open.push({c + h(a, b), c, k});
      }
    }
  }
  if (!closed[size_t(t)]) return done("no path");
  std::vector<Vec2> cells;
  for (int32_t k = t; k != -1; k = parent[size_t(k)])
    cells.push_back({g.x_at(k % w) + 0.5f * g.resolution, g.y_at(k / w) + 0.5f * g.resolution});
  r.path.push_back(start);
  r.path.insert(r.path.end(), cells.rbegin(), cells.rend());
  r.path.push_back(goal);
  r.found = true;
  r.length = path_length(r.path);
  return done("");
}

std::vector<Vec2> smooth_path(const PlanGrid& p, const std::vector<Vec2>& path) {
  if (path.size() <= 2) return path;
  auto visible = [&](Vec2 a, Vec2 b) {
    const double dx = double(b.x) - a.x, dy = double(b.y) - a.y, len = std::hypot(dx, dy);
    if (len == 0.0) return true;
    return std::isinf(grid_ray_distance(p.geometry, p.blocked, a.x, a.y, dx / len, dy / len, len));
  };
  std::vector<Vec2> out{path.front()};
  size_t at = 0;
  while (at + 1 < path.size()) {
    size_t next = at + 1;
    for (size_t k = path.size() - 1; k > at + 1; --k)
      if (visible(path[at], path[k])) {
        next = k;
        break;
      }
    out.push_back(path[next]);
    at = next;
  }
  return out;
}

}  // namespace batchnav
