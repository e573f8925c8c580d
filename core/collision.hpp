// Exact overlap of the robot's circle with the map and the moving circles (the "contact" rule).
// Box2D's b2TestOverlap is the reference in the tests.
#pragma once

#include <cstdint>

#include "core/lidar.hpp"
#include "core/map.hpp"

namespace batchnav {

// True when the disc of radius r at (x, y) overlaps any collider's solid (touching excluded).
bool circle_hits_map(const Map& map, float x, float y, float r);
// The same test for m discs at once (x[i], y[i]), vectorised over the discs: contact[i] is set
// to circle_hits_map(map, x[i], y[i], r) bit for bit. Inside the map's room (Map::enclosure), a
// wall's squared distance is that to its face, one subtraction instead of a box test.
void circles_hit_map(const Map& map, const float* x, const float* y, int m, float r,
                     uint8_t* contact);
// Moving obstacles: circles and boxes (see MovingSpan).
bool circle_hits_moving(const MovingSpan& moving, float x, float y, float r);

// Squared distance from (x, y) to moving obstacle j's solid (0 inside).
float squared_distance_to_moving(const MovingSpan& moving, int j, float x, float y);
// ... and to the nearest of them, +inf if none.
float squared_distance_to_nearest_moving(const MovingSpan& moving, float x, float y);

}  // namespace batchnav
