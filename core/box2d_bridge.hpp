// The only door to Box2D (2.4). Every collider of a Map also exists here as a Box2D shape:
//  - exact single-shape queries (b2Shape::RayCast, b2TestOverlap) are the test oracles;
//  - a b2World holding the map as static bodies, queried with b2World::RayCast, is the naive
//    baseline the benchmarks compare against;
//  - a b2DynamicTree over the colliders' bounding boxes is the broad-phase for large maps.
// The rest of batchnav sees only the types declared here.
#pragma once

#include <memory>
#include <vector>

#include "core/map.hpp"

namespace batchnav {

class Box2DScene {
 public:
  explicit Box2DScene(const Map& map);
  ~Box2DScene();
  Box2DScene(const Box2DScene&) = delete;
  Box2DScene& operator=(const Box2DScene&) = delete;

  // Nearest hit of the ray o + t d (d unit), t in [0, max_range], over every shape's own
  // RayCast; +inf if none. A ray starting inside a shape does not hit that shape (Box2D's rule).
  float ray_cast_shapes(float ox, float oy, float dx, float dy, float max_range) const;

  // The same through b2World::RayCast with a closest-hit callback (the naive baseline).
  float ray_cast_world(float ox, float oy, float dx, float dy, float max_range) const;

  // Whether a circle overlaps any collider (b2TestOverlap; polygon skin radius set to 0).
  bool circle_overlaps(float cx, float cy, float r) const;
  // Whether the solid axis-aligned box (cx, cy) +- (hx, hy) overlaps any collider (the tree
  // finds the candidates, b2TestOverlap decides; shapes that only touch may count).
  bool box_overlaps(float cx, float cy, float hx, float hy) const;
  // Adds a moving circle to the overlap test (for per-instance obstacles).
  static bool circle_overlaps_circle(float ax, float ay, float ar, float bx, float by, float br);

  // Indices of colliders (in the order segments, boxes, circles of the Map) whose fattened
  // bounding boxes overlap `box`, from the b2DynamicTree.
  void query(const Aabb& box, std::vector<int>& out) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// A b2DynamicTree over bounding boxes with integer tags: the LiDAR's broad-phase on large maps.
// Immutable after construction; queries are const and thread-safe.
class Box2DTree {
 public:
  Box2DTree(const std::vector<Aabb>& boxes, const std::vector<int>& tags);
  ~Box2DTree();
  Box2DTree(const Box2DTree&) = delete;
  Box2DTree& operator=(const Box2DTree&) = delete;
  // Appends the tags of the boxes overlapping `box` to out (cleared first).
  void query(const Aabb& box, std::vector<int>& out) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace batchnav
