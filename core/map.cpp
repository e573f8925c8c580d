#include "core/map.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "core/box2d_bridge.hpp"

namespace batchnav {

namespace {

bool finite_all(std::initializer_list<float> v) {
  return std::all_of(v.begin(), v.end(), [](float f) { return std::isfinite(f); });
}

}  // namespace

void Map::add_segment(const Segment& s) {
  tree_.reset();
  enclosure_.reset();
  if (!finite_all({s.x0, s.y0, s.x1, s.y1}))
    throw std::invalid_argument("map: segment with a non-finite coordinate");
  if (s.x0 == s.x1 && s.y0 == s.y1) throw std::invalid_argument("map: segment of zero length");
  segments_.push_back(s);
  segment_bounds_.push_back(
      {std::min(s.x0, s.x1), std::min(s.y0, s.y1), std::max(s.x0, s.x1), std::max(s.y0, s.y1)});
}

void Map::add_box(const Box& b) {
  tree_.reset();
  enclosure_.reset();
  if (!finite_all({b.cx, b.cy, b.hx, b.hy, b.angle}))
    throw std::invalid_argument("map: box with a non-finite value");
  if (!(b.hx > 0.0f && b.hy > 0.0f))
    throw std::invalid_argument("map: box half extents must be > 0");
  boxes_.push_back(b);
  // A rotation that is a multiple of 90 degrees (within 1e-6 rad) is stored as an AABB.
  const float quarter = b.angle / (0.5f * kPi);
  const float nearest = std::round(quarter);
  if (std::fabs(quarter - nearest) * 0.5f * kPi < 1e-6f) {
    const bool swap = (long(nearest) % 2) != 0;
    const float hx = swap ? b.hy : b.hx, hy = swap ? b.hx : b.hy;
    aabbs_.push_back({b.cx - hx, b.cy - hy, b.cx + hx, b.cy + hy});
    return;
  }
  const float ux = std::cos(b.angle), uy = std::sin(b.angle);
  const float ex = std::fabs(ux) * b.hx + std::fabs(uy) * b.hy;
  const float ey = std::fabs(uy) * b.hx + std::fabs(ux) * b.hy;
  oriented_.push_back(
      {b.cx, b.cy, ux, uy, b.hx, b.hy, {b.cx - ex, b.cy - ey, b.cx + ex, b.cy + ey}});
}

void Map::add_circle(const Circle& c) {
  tree_.reset();
  enclosure_.reset();
  if (!finite_all({c.cx, c.cy, c.r}))
    throw std::invalid_argument("map: circle with a non-finite value");
  if (!(c.r > 0.0f)) throw std::invalid_argument("map: circle radius must be > 0");
  circles_.push_back(c);
}

void Map::finalize(Broadphase mode, float reach) {
  tree_.reset();
  find_enclosure();
  const Aabb b = bounds();
  const float area = (b.max_x - b.min_x) * (b.max_y - b.min_y);
  const bool large =
      n_colliders() > kBroadphaseAbove && area > kBroadphaseArea * 4.0f * reach * reach;
  if (mode == Broadphase::kOff || (mode == Broadphase::kAuto && !large)) return;
  std::vector<Aabb> boxes;
  std::vector<int> tags;
  auto add = [&](const Aabb& b, int kind, size_t i) {
    boxes.push_back(b);
    tags.push_back(kind << kTagShift | int(i));
  };
  for (size_t i = 0; i < aabbs_.size(); ++i) add(aabbs_[i], 0, i);
  for (size_t i = 0; i < oriented_.size(); ++i) add(oriented_[i].bounds, 1, i);
  for (size_t i = 0; i < segment_bounds_.size(); ++i) add(segment_bounds_[i], 2, i);
  for (size_t i = 0; i < circles_.size(); ++i) {
    const Circle& c = circles_[i];
    add({c.cx - c.r, c.cy - c.r, c.cx + c.r, c.cy + c.r}, 3, i);
  }
  tree_ = std::make_shared<const Box2DTree>(boxes, tags);
}

void Map::find_enclosure() {
  enclosure_.reset();
  inner_aabbs_.clear();
  const int n = int(aabbs_.size());
  if (n < 4 || n > kEnclosureSearch) return;
  const std::vector<Aabb>& a = aabbs_;
  float best_area = 0.0f;
  int walls[4] = {};
  // l, r: the left and right walls; the room's x range is (l.max_x, r.min_x) and its y range
  // (b.max_y, t.min_y) must lie within both walls' y ranges; b and t span the x range.
  for (int l = 0; l < n; ++l)
    for (int r = 0; r < n; ++r) {
      const float x0 = a[l].max_x, x1 = a[r].min_x;
      if (r == l || !(x0 < x1)) continue;
      const float lo = std::max(a[l].min_y, a[r].min_y), hi = std::min(a[l].max_y, a[r].max_y);
      for (int b = 0; b < n; ++b) {
        const float y0 = a[b].max_y;
        if (b == l || b == r || a[b].min_x > x0 || a[b].max_x < x1 || y0 < lo) continue;
        for (int t = 0; t < n; ++t) {
          const float y1 = a[t].min_y;
          if (t == l || t == r || t == b || a[t].min_x > x0 || a[t].max_x < x1 || y1 > hi ||
              !(y0 < y1))
            continue;
          const float area = (x1 - x0) * (y1 - y0);
          if (area <= best_area) continue;
          best_area = area;
          enclosure_ = Enclosure{x0, y0, x1, y1};
          walls[0] = l, walls[1] = r, walls[2] = b, walls[3] = t;
        }
      }
    }
  if (!enclosure_) return;
  for (int k = 0; k < n; ++k)
    if (std::find(walls, walls + 4, k) == walls + 4) inner_aabbs_.push_back(a[k]);
}

Aabb Map::bounds() const {
  Aabb out{std::numeric_limits<float>::max(), std::numeric_limits<float>::max(),
           std::numeric_limits<float>::lowest(), std::numeric_limits<float>::lowest()};
  auto grow = [&](const Aabb& b) {
    out.min_x = std::min(out.min_x, b.min_x);
    out.min_y = std::min(out.min_y, b.min_y);
    out.max_x = std::max(out.max_x, b.max_x);
    out.max_y = std::max(out.max_y, b.max_y);
  };
  for (const auto& b : aabbs_) grow(b);
  for (const auto& b : oriented_) grow(b.bounds);
  for (const auto& b : segment_bounds_) grow(b);
  for (const auto& c : circles_) grow({c.cx - c.r, c.cy - c.r, c.cx + c.r, c.cy + c.r});
  if (out.min_x > out.max_x) return {0, 0, 0, 0};
  return out;
}

float Map::squared_distance_to_nearest(float px, float py) const {
  float best = std::numeric_limits<float>::infinity();
  for (const auto& b : aabbs_) best = std::min(best, squared_distance_point_aabb(px, py, b));
  for (const auto& b : oriented_) best = std::min(best, squared_distance_point_box(px, py, b));
  for (const auto& s : segments_) best = std::min(best, squared_distance_point_segment(px, py, s));
  for (const auto& c : circles_) best = std::min(best, squared_distance_point_circle(px, py, c));
  return best;
}

}  // namespace batchnav
