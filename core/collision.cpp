#include "core/collision.hpp"

#include "core/fastmath.hpp"

#include <cmath>
#include <limits>

namespace batchnav {

bool circle_hits_map(const Map& map, float x, float y, float r) {
  const float r2 = r * r;
  for (const Aabb& b : map.aabbs())
    if (squared_distance_point_aabb(x, y, b) < r2) return true;
  for (const auto& b : map.oriented_boxes())
    if (squared_distance_point_aabb(x, y, b.bounds) < r2 && squared_distance_point_box(x, y, b) < r2)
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

float squared_distance_to_circles(const MovingSpan& m, float x, float y) {
  float best = std::numeric_limits<float>::infinity();
  for (int j = 0; j < m.n; ++j) best = std::min(best, squared_distance_to_moving(m, j, x, y));
  return best;
}

}  // namespace batchnav
