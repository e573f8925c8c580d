#include "core/collision.hpp"

#include <cmath>
#include <limits>
#include <vector>

#include "core/box2d_bridge.hpp"
#include "core/fastmath.hpp"

namespace batchnav {

bool circle_hits_map(const Map& map, float x, float y, float r) {
  const float r2 = r * r;
  if (const Box2DTree* tree = map.broadphase()) {
    thread_local std::vector<int> tags;  // per-thread scratch, reused
    tree->query({x - r, y - r, x + r, y + r}, tags);
    constexpr int mask = (1 << Map::kTagShift) - 1;
    for (int t : tags) {
      const int kind = t >> Map::kTagShift, k = t & mask;
      float d2;
      if (kind == 0)
        d2 = squared_distance_point_aabb(x, y, map.aabbs()[k]);
      else if (kind == 1)
        d2 = squared_distance_point_box(x, y, map.oriented_boxes()[k]);
      else if (kind == 2)
        d2 = squared_distance_point_segment(x, y, map.segments()[k]);
      else
        d2 = squared_distance_point_circle(x, y, map.circles()[k]);
      if (d2 < r2) return true;
    }
    return false;
  }
  for (const Aabb& b : map.aabbs())
    if (squared_distance_point_aabb(x, y, b) < r2) return true;
  for (const auto& b : map.oriented_boxes())
    if (squared_distance_point_aabb(x, y, b.bounds) < r2 &&
        squared_distance_point_box(x, y, b) < r2)
      return true;
  const auto& segs = map.segments();
  const auto& sb = map.segment_bounds();
  for (size_t i = 0; i < segs.size(); ++i)
    if (squared_distance_point_aabb(x, y, sb[i]) < r2 &&
        squared_distance_point_segment(x, y, segs[i]) < r2)
      return true;
  for (const Circle& c : map.circles()) {
    const float dx = x - c.cx, dy = y - c.cy, rr = r + c.r;
    if (dx * dx + dy * dy < rr * rr) return true;
  }
  return false;
}

float squared_distance_to_moving(const MovingSpan& m, int j, float x, float y) {
  if (m.is_box(j)) {
    float ux, uy;
    fast_sincos(wrap_angle(m.angle[j]), uy, ux);
    return squared_distance_point_box(x, y, {m.cx[j], m.cy[j], ux, uy, m.hx[j], m.hy[j], {}});
  }
  return squared_distance_point_circle(x, y, {m.cx[j], m.cy[j], m.r[j]});
}

bool circle_hits_moving(const MovingSpan& m, float x, float y, float r) {
  for (int j = 0; j < m.n; ++j)
    if (squared_distance_to_moving(m, j, x, y) < r * r) return true;
  return false;
}

float squared_distance_to_nearest_moving(const MovingSpan& m, float x, float y) {
  float best = std::numeric_limits<float>::infinity();
  for (int j = 0; j < m.n; ++j) best = std::min(best, squared_distance_to_moving(m, j, x, y));
  return best;
}

}  // namespace batchnav
