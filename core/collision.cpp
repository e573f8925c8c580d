#include "core/collision.hpp"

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

bool circle_hits_circles(const CircleSpan& m, float x, float y, float r) {
  for (int j = 0; j < m.n; ++j) {
    const float dx = x - m.cx[j], dy = y - m.cy[j], rr = r + m.r[j];
    if (dx * dx + dy * dy < rr * rr) return true;
  }
  return false;
}

float squared_distance_to_circles(const CircleSpan& m, float x, float y) {
  float best = std::numeric_limits<float>::infinity();
  for (int j = 0; j < m.n; ++j) {
    const float dx = x - m.cx[j], dy = y - m.cy[j];
    const float d = std::max(std::sqrt(dx * dx + dy * dy) - m.r[j], 0.0f);
    best = std::min(best, d * d);
  }
  return best;
}

}  // namespace batchnav
