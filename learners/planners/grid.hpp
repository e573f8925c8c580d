// Grid planners: the classical baselines the learned policies are compared with (seed 000
// Table 2's A*, seed 003 Table 3's Dijkstra and A*).
//
// The configuration space as a grid: a cell of `resolution` metres is traversable when the robot
// (a disc of the robot radius) centred at the cell's centre overlaps no collider (the exact
// circle test the simulator's contact rule uses, core/collision.hpp), so obstacles are inflated
// by the robot radius. Moves are 8-connected: straight moves cost one cell, diagonal ones sqrt 2
// cells, and a diagonal move needs both cells beside it traversable (no cutting a corner).
// Dijkstra and A* (the octile distance, admissible and consistent, as its heuristic) both find a
// shortest such path; their lengths agree on every pair.
//
// The path runs start -> start cell's centre -> ... -> goal cell's centre -> goal; its length is
// the sum of those segments. smooth_path() shortcuts it: from each waypoint to the farthest later
// one whose straight segment crosses traversable cells only (a cell-by-cell march), an any-angle
// path that is never longer.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/geometry.hpp"
#include "core/occupancy.hpp"
#include "envs/worlds.hpp"

namespace batchnav {

struct PlanGrid {
  OccupancyGrid geometry;        // width, height, resolution, origin (values unused)
  std::vector<uint8_t> blocked;  // 1 where the robot centred there would overlap a collider
  int cell_of(Vec2 p, int& i, int& j) const;  // 1 when p lies in the grid
  // Cell (i, j) is blocked, or outside the grid; the cell of p, the same.
  bool blocked_cell(int i, int j) const {
    return i < 0 || j < 0 || i >= geometry.width || j >= geometry.height ||
           blocked[size_t(j) * size_t(geometry.width) + size_t(i)] != 0;
  }
  bool blocked_at(Vec2 p) const {
    int i, j;
    return !cell_of(p, i, j) || blocked_cell(i, j);
  }
};

// The grid over the map's bounds (plus one robot radius and a cell each side).
PlanGrid make_plan_grid(const Map& map, float robot_radius, float resolution);

struct PlanResult {
  bool found = false;
  std::vector<Vec2> path;  // start, the cell centres, goal
  double length = 0.0;     // m
  long long expanded = 0;  // nodes taken off the open list
  double seconds = 0.0;    // planning time
  std::string why;         // when not found: "start blocked", "goal blocked", "no path", ...
};

enum class GridSearch { kDijkstra, kAStar };
PlanResult grid_plan(const PlanGrid& g, Vec2 start, Vec2 goal, GridSearch kind);

// The shortcut path (above) and its length.
std::vector<Vec2> smooth_path(const PlanGrid& g, const std::vector<Vec2>& path);
double path_length(const std::vector<Vec2>& path);

}  // namespace batchnav
