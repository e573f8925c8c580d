// Plain geometry types shared by the map, the LiDAR and the collision code.
//
// Everything is single precision: Box2D (the reference) is float, the LiDAR kernel runs 16 float
// lanes per instruction, and a 50 m map keeps ~4 micrometre resolution in float.
#pragma once

#include <algorithm>
#include <cmath>
#include <numbers>

#include "core/fastmath.hpp"

namespace batchnav {

struct Vec2 {
  float x = 0.0f;
  float y = 0.0f;
};

// A line segment from (x0, y0) to (x1, y1). Zero thickness: only rays see it, not as a solid.
struct Segment {
  float x0, y0, x1, y1;
};

// An oriented box: centre, half extents along its own axes, rotation (rad, counter-clockwise).
struct Box {
  float cx, cy, hx, hy, angle = 0.0f;
};

struct Circle {
  float cx, cy, r;
};

// Axis-aligned bounding box.
struct Aabb {
  float min_x, min_y, max_x, max_y;
};

// The length of (dx, dy), as sqrt(dx^2 + dy^2) in float: the one formula for the distance to a
// target, so that the reward's progress term (d_{t-1} - d_t) compares like with like.
inline float distance(float dx, float dy) {
  return std::sqrt(dx * dx + dy * dy);
}

inline float squared_distance_point_aabb(float px, float py, const Aabb& b) {
  const float dx = max_val(max_val(b.min_x - px, 0.0f), px - b.max_x);
  const float dy = max_val(max_val(b.min_y - py, 0.0f), py - b.max_y);
  return dx * dx + dy * dy;
}

}  // namespace batchnav
