#include "core/collision.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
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
  // No bounding-box pre-test: rounding can put the exact distance a few ulps below the box's,
  // and the answer must not depend on which path asked (the tree path and circles_hit_map
  // test the exact distance only).
  for (const auto& b : map.oriented_boxes())
    if (squared_distance_point_box(x, y, b) < r2) return true;
  for (const auto& g : map.segments())
    if (squared_distance_point_segment(x, y, g) < r2) return true;
  for (const Circle& c : map.circles()) {
    const float dx = x - c.cx, dy = y - c.cy, rr = r + c.r;
    if (dx * dx + dy * dy < rr * rr) return true;
  }
  return false;
}

namespace {

// circles_hit_map for m <= 64 discs. Every collider but a circle is "squared distance < r^2",
// so one running minimum per disc and one comparison at the end give the same answer as a
// comparison per collider.
void circles_hit_block(const Map& map, const float* xs, const float* ys, int m, float r,
                       uint8_t* contact) {
  // Fixed-length loops over local copies (a short block repeats its first disc): no remainder
  // loops and no aliasing checks in the vector code.
  constexpr int K = 64;
  const float r2 = r * r, inf = std::numeric_limits<float>::infinity();
  alignas(64) float x[K], y[K], d2[K];
  if (m == K) {
    std::memcpy(x, xs, sizeof x);
    std::memcpy(y, ys, sizeof y);
  } else {
    for (int i = 0; i < K; ++i) x[i] = xs[0], y[i] = ys[0];
    std::copy_n(xs, m, x);
    std::copy_n(ys, m, y);
  }
  const Map::Enclosure* room = map.enclosure();
  int outside = 0;
  if (room) {
    // For a centre strictly inside the room, squared_distance_point_aabb to the left wall is
    // (x - x0)^2 + 0^2: the wall spans the room's y range, so the other axis gives exactly 0
    // (finalize() checks the spans), and adding 0 is exact. The same for the other three.
    const float x0 = room->x0, x1 = room->x1, y0 = room->y0, y1 = room->y1;
#pragma omp simd reduction(+ : outside)
    for (int i = 0; i < K; ++i) {
      const float px = x[i], py = y[i];
      const bool in = (px > x0) & (px < x1) & (py > y0) & (py < y1);  // Enclosure::contains
      const float dl = px - x0, dr = x1 - px, db = py - y0, dt = y1 - py;
      const float w = min_val(min_val(dl * dl, dr * dr), min_val(db * db, dt * dt));
      d2[i] = in ? w : inf;
      outside += !in;
    }
  } else {
    for (int i = 0; i < K; ++i) d2[i] = inf;
  }
  // A centre on or beyond a wall (rare) meets the walls as boxes.
  const std::vector<Aabb>& boxes = room && outside == 0 ? map.inner_aabbs() : map.aabbs();
  for (const Aabb& bx : boxes) {
#pragma omp simd
    for (int i = 0; i < K; ++i) d2[i] = min_val(d2[i], squared_distance_point_aabb(x[i], y[i], bx));
  }
  for (const auto& bx : map.oriented_boxes()) {
#pragma omp simd
    for (int i = 0; i < K; ++i) d2[i] = min_val(d2[i], squared_distance_point_box(x[i], y[i], bx));
  }
  for (const auto& sg : map.segments()) {
#pragma omp simd
    for (int i = 0; i < K; ++i)
      d2[i] = min_val(d2[i], squared_distance_point_segment(x[i], y[i], sg));
  }
  alignas(64) uint8_t hit[K];
#pragma omp simd
  for (int i = 0; i < K; ++i) hit[i] = d2[i] < r2;
  for (const auto& c : map.circles()) {
    const float rr = (r + c.r) * (r + c.r);
#pragma omp simd
    for (int i = 0; i < K; ++i) {
      const float dx = x[i] - c.cx, dy = y[i] - c.cy;
      hit[i] |= dx * dx + dy * dy < rr;
    }
  }
  for (int i = 0; i < m; ++i) contact[i] = hit[i];
}

}  // namespace

void circles_hit_map(const Map& map, const float* x, const float* y, int m, float r,
                     uint8_t* contact) {
  if (map.broadphase()) {  // a large map: each disc asks the tree for the colliders near it
    for (int i = 0; i < m; ++i) contact[i] = circle_hits_map(map, x[i], y[i], r);
    return;
  }
  for (int b = 0; b < m; b += 64)
    circles_hit_block(map, x + b, y + b, std::min(64, m - b), r, contact + b);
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
