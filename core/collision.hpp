// Exact overlap of the robot's circle with the map and the moving circles (the "contact" rule).
// Box2D's b2TestOverlap is the reference in the tests.
#pragma once

#include "core/lidar.hpp"
#include "core/map.hpp"

namespace batchnav {

// True when the disc of radius r at (x, y) overlaps any collider's solid (touching excluded).
bool circle_hits_map(const Map& map, float x, float y, float r);
bool circle_hits_circles(const CircleSpan& moving, float x, float y, float r);

// Squared distance from (x, y) to the nearest moving circle's surface (0 inside), +inf if none.
float squared_distance_to_circles(const CircleSpan& moving, float x, float y);

}  // namespace batchnav
