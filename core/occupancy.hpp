// Occupancy grids: the ROS map_server's map model (nav_msgs/OccupancyGrid), its conversion into
// the box colliders the simulator casts against, and back.
//
// A grid is width x height cells of `resolution` metres; cell (i, j) covers
// [origin_x + i res, origin_x + (i + 1) res) x [origin_y + j res, origin_y + (j + 1) res), row 0
// at the bottom (map_server's origin is the pose of the lower-left pixel). Values are
// map_server's: 0 free ... 100 occupied, -1 unknown. A cell blocks the robot when its value is
// 100, or when it is unknown and unknown cells count as obstacles; nothing else blocks.
//
// Blocked cells become axis-aligned boxes, merged into few rectangles by a greedy cover (each
// uncovered blocked cell, in row order, grows right and then up as far as blocked, uncovered
// cells allow; the rectangles are disjoint and cover exactly the blocked cells), so that a
// 4000-cell wall is one collider. grid_ray_distance() marches a ray cell by cell through the
// grid itself, the reference the LiDAR against those boxes must equal.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "core/geometry.hpp"
#include "core/map.hpp"

namespace batchnav {

struct OccupancyGrid {
  int width = 0, height = 0;
  float resolution = 0.05f;
  float origin_x = 0.0f, origin_y = 0.0f;
  std::vector<int8_t> value;  // width * height, row-major from the bottom row

  int8_t at(int i, int j) const { return value[size_t(j) * size_t(width) + size_t(i)]; }
  float x_at(int i) const { return origin_x + float(i) * resolution; }
  float y_at(int j) const { return origin_y + float(j) * resolution; }
};

enum class UnknownCells { kObstacle, kFree };

// 1 where the cell blocks, width * height bytes in the grid's order.
std::vector<uint8_t> blocked_cells(const OccupancyGrid& g, UnknownCells unknown);

// Cells [x0, x1) x [y0, y1).
struct CellRect {
  int x0, y0, x1, y1;
};

// The greedy cover above of the 1-cells of `mask` (w x h, row-major from the bottom).
std::vector<CellRect> cover_rectangles(const std::vector<uint8_t>& mask, int w, int h);

// Adds one axis-aligned box per rectangle to `map`. Returns how many were added.
int add_cell_boxes(Map& map, const OccupancyGrid& g, const std::vector<CellRect>& rects);

// Distance from (ox, oy) along the unit direction (dx, dy) to the first blocked cell's
// boundary, marching cell by cell (Amanatides and Woo's traversal, in double); 0 when the
// origin's cell blocks; +inf when no blocked cell lies within max_range. Cells outside the grid
// are free.
double grid_ray_distance(const OccupancyGrid& g, const std::vector<uint8_t>& mask, double ox,
                         double oy, double dx, double dy, double max_range);

// The cells the ray (ox, oy) + t (dx, dy), (dx, dy) a unit vector, crosses for t in
// [0, length], in order (Amanatides and Woo's traversal, in double): visit(i, j, t0, t1) for
// each, t0 and t1 the ray parameter where it enters and leaves the cell (t1 capped at length);
// cells outside the grid are visited too (i or j out of range). Stops when visit returns false.
template <class Visit>
void walk_cells(const OccupancyGrid& g, double ox, double oy, double dx, double dy, double length,
                Visit&& visit) {
  const double inf = std::numeric_limits<double>::infinity(), res = g.resolution;
  const double px = (ox - g.origin_x) / res, py = (oy - g.origin_y) / res;  // in cells
  int i = int(std::floor(px)), j = int(std::floor(py));
  const int si = dx > 0 ? 1 : -1, sj = dy > 0 ? 1 : -1;
  // Ray parameter at the next vertical / horizontal cell boundary, and per cell.
  const double tdx = dx != 0.0 ? res / std::fabs(dx) : inf;
  const double tdy = dy != 0.0 ? res / std::fabs(dy) : inf;
  double tx = dx != 0.0 ? (dx > 0 ? std::floor(px) + 1.0 - px : px - std::floor(px)) * tdx : inf;
  double ty = dy != 0.0 ? (dy > 0 ? std::floor(py) + 1.0 - py : py - std::floor(py)) * tdy : inf;
  for (double t = 0.0; t <= length;) {
    const double next = std::min(std::min(tx, ty), length);
    if (!visit(i, j, t, next) || next >= length) return;
    t = next;
    if (tx < ty)
      tx += tdx, i += si;
    else
      ty += tdy, j += sj;
  }
}

// The map's colliders drawn into a grid of `resolution` over `bounds` (enlarged to whole
// cells): a cell is occupied (100) when a collider overlaps its square (Box2D's b2TestOverlap;
// touching is not overlapping), free (0) otherwise. A thin collider (a segment) marks every
// cell it crosses.
OccupancyGrid rasterize(const Map& map, float resolution, Aabb bounds);

}  // namespace batchnav
