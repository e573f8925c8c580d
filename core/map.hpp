// Map: the static world every instance shares. Built once, then const during simulation
// (MuJoCo's mjModel vs mjData split: Map is the model, BatchState the data).
//
// Colliders are kept in the form the LiDAR kernel wants: boxes whose rotation is a multiple of
// 90 degrees become axis-aligned slabs (no per-ray rotation), other boxes keep their frame, and
// segments and circles have their own arrays. Every collider also keeps its bounding box so a
// robot can skip the ones beyond the sensor's range.
#pragma once

#include <algorithm>
#include <cmath>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/geometry.hpp"

namespace batchnav {

class Box2DTree;

class Map {
 public:
  void add_segment(const Segment& s);
  void add_box(const Box& b);
  void add_circle(const Circle& c);

  // Colliders as they were added (the Box2D bridge and renderers use these).
  const std::vector<Segment>& segments() const { return segments_; }
  const std::vector<Box>& boxes() const { return boxes_; }
  const std::vector<Circle>& circles() const { return circles_; }
  int n_colliders() const { return int(segments_.size() + boxes_.size() + circles_.size()); }

  // Kernel views. Axis-aligned boxes (rotation a multiple of 90 degrees):
  const std::vector<Aabb>& aabbs() const { return aabbs_; }
  // Rotated boxes with their frame: unit x axis (ux, uy) and half extents.
  struct OrientedBox {
    float cx, cy, ux, uy, hx, hy;
    Aabb bounds;
  };
  const std::vector<OrientedBox>& oriented_boxes() const { return oriented_; }
  // Segment bounding boxes, parallel to segments().
  const std::vector<Aabb>& segment_bounds() const { return segment_bounds_; }

  // The room: four axis-aligned boxes (left, right, bottom, top walls) that close off the
  // rectangle (x0, x1) x (y0, y1), found by finalize() among at most kEnclosureSearch boxes (the
  // largest such rectangle when there are several). A ray from a point strictly inside meets
  // those walls first at the rectangle's boundary, so the LiDAR replaces their four slab tests
  // by one exit test; inner_aabbs() are the boxes that remain. Null when there is none.
  struct Enclosure {
    float x0, y0, x1, y1;
    bool contains(float x, float y) const { return x > x0 && x < x1 && y > y0 && y < y1; }
  };
  static constexpr int kEnclosureSearch = 32;
  const Enclosure* enclosure() const { return enclosure_ ? &*enclosure_ : nullptr; }
  const std::vector<Aabb>& inner_aabbs() const { return inner_aabbs_; }

  // Bounding box of every collider; empty map gives {0,0,0,0}.
  Aabb bounds() const;

  // Squared distance from a point to the nearest point of any collider's solid (segments count
  // as zero-thickness solids). Returns +inf for an empty map. Used for rewards and placement.
  float squared_distance_to_nearest(float px, float py) const;

  // Broad-phase for large maps: a b2DynamicTree over the colliders' bounding boxes, whose tags
  // encode (kind << 28 | index) with kind 0 aabb, 1 oriented box, 2 segment, 3 circle. Built by
  // finalize() in auto mode when the map has more than kBroadphaseAbove colliders and covers
  // more than kBroadphaseArea times the square a sensor of range `reach` sees (2 reach)^2:
  // only then does a query skip most of the colliders. kOn / kOff force it.
  static constexpr int kBroadphaseAbove = 64;
  static constexpr float kBroadphaseArea = 4.0f;
  enum class Broadphase { kAuto, kOn, kOff };
  // Also looks for the enclosure (above).
  void finalize(Broadphase mode = Broadphase::kAuto, float reach = 3.5f);
  const Box2DTree* broadphase() const { return tree_.get(); }
  static constexpr int kTagShift = 28;

 private:
  std::vector<Segment> segments_;
  std::vector<Box> boxes_;
  std::vector<Circle> circles_;
  std::vector<Aabb> aabbs_;
  std::vector<OrientedBox> oriented_;
  std::vector<Aabb> segment_bounds_;
  std::shared_ptr<const Box2DTree> tree_;
  std::optional<Enclosure> enclosure_;
  std::vector<Aabb> inner_aabbs_;
  void find_enclosure();
};

// Squared distances from a point to a collider's solid (0 inside). Inline and branch-free:
// the contact stage runs them across robots in vector registers.
inline float squared_distance_point_segment(float px, float py, const Segment& s) {
  const float dx = s.x1 - s.x0, dy = s.y1 - s.y0;
  float t = ((px - s.x0) * dx + (py - s.y0) * dy) / (dx * dx + dy * dy);
  t = clamp_val(t, 0.0f, 1.0f);
  const float qx = s.x0 + t * dx - px, qy = s.y0 + t * dy - py;
  return qx * qx + qy * qy;
}

inline float squared_distance_point_box(float px, float py, const Map::OrientedBox& b) {
  const float rx = px - b.cx, ry = py - b.cy;
  const float lx = rx * b.ux + ry * b.uy, ly = -rx * b.uy + ry * b.ux;
  const float dx = max_val(std::fabs(lx) - b.hx, 0.0f), dy = max_val(std::fabs(ly) - b.hy, 0.0f);
  return dx * dx + dy * dy;
}

inline float squared_distance_point_circle(float px, float py, const Circle& c) {
  const float dx = px - c.cx, dy = py - c.cy;
  const float d = max_val(std::sqrt(dx * dx + dy * dy) - c.r, 0.0f);
  return d * d;
}

}  // namespace batchnav
