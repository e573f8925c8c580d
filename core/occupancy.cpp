#include "core/occupancy.hpp"

#include <cmath>
#include <limits>

#include "core/box2d_bridge.hpp"

namespace batchnav {

std::vector<uint8_t> blocked_cells(const OccupancyGrid& g, UnknownCells unknown) {
  std::vector<uint8_t> m(g.value.size());
  for (size_t k = 0; k < m.size(); ++k)
    m[k] = g.value[k] == 100 || (g.value[k] < 0 && unknown == UnknownCells::kObstacle);
  return m;
}

std::vector<CellRect> cover_rectangles(const std::vector<uint8_t>& mask, int w, int h) {
  std::vector<uint8_t> covered(mask.size(), 0);
  auto free_at = [&](int i, int j) {
    const size_t k = size_t(j) * size_t(w) + size_t(i);
    return mask[k] && !covered[k];
  };
  std::vector<CellRect> out;
  for (int j = 0; j < h; ++j)
    for (int i = 0; i < w; ++i) {
      if (!free_at(i, j)) continue;
      int x1 = i + 1;
      while (x1 < w && free_at(x1, j)) ++x1;
      int y1 = j + 1;
      for (bool grow = true; grow && y1 < h; y1 += grow) {
        for (int x = i; x < x1 && grow; ++x) grow = free_at(x, y1);
      }
      for (int y = j; y < y1; ++y)
        for (int x = i; x < x1; ++x) covered[size_t(y) * size_t(w) + size_t(x)] = 1;
      out.push_back({i, j, x1, y1});
    }
  return out;
}

int add_cell_boxes(Map& map, const OccupancyGrid& g, const std::vector<CellRect>& rects) {
  for (const CellRect& r : rects) {
    // Corners from the same formula as every other cell edge, so neighbours share edges exactly.
    const float x0 = g.x_at(r.x0), x1 = g.x_at(r.x1), y0 = g.y_at(r.y0), y1 = g.y_at(r.y1);
    map.add_box({0.5f * (x0 + x1), 0.5f * (y0 + y1), 0.5f * (x1 - x0), 0.5f * (y1 - y0), 0.0f});
  }
  return int(rects.size());
}

double grid_ray_distance(const OccupancyGrid& g, const std::vector<uint8_t>& mask, double ox,
                         double oy, double dx, double dy, double max_range) {
  double hit = std::numeric_limits<double>::infinity();
  walk_cells(g, ox, oy, dx, dy, max_range, [&](int i, int j, double t0, double) {
    const bool blocked = i >= 0 && j >= 0 && i < g.width && j < g.height &&
                         mask[size_t(j) * size_t(g.width) + size_t(i)] != 0;
    if (blocked) hit = t0;
    return !blocked;
  });
  return hit;
}

OccupancyGrid rasterize(const Map& map, float resolution, Aabb b) {
  OccupancyGrid g;
  g.resolution = resolution;
  g.origin_x = std::floor(b.min_x / resolution) * resolution;
  g.origin_y = std::floor(b.min_y / resolution) * resolution;
  g.width = std::max(1, int(std::ceil((b.max_x - g.origin_x) / resolution - 1e-4f)));
  g.height = std::max(1, int(std::ceil((b.max_y - g.origin_y) / resolution - 1e-4f)));
  g.value.assign(size_t(g.width) * size_t(g.height), 0);
  const Box2DScene scene(map);
  // The cell shrunk by a thousandth of its size: a collider that only touches it (a wall whose
  // face lies on a cell edge) leaves it free.
  const float h = 0.5f * resolution * (1.0f - 1e-3f);
  for (int j = 0; j < g.height; ++j)
    for (int i = 0; i < g.width; ++i) {
      const float cx = g.x_at(i) + 0.5f * resolution, cy = g.y_at(j) + 0.5f * resolution;
      if (scene.box_overlaps(cx, cy, h, h)) g.value[size_t(j) * size_t(g.width) + size_t(i)] = 100;
    }
  return g;
}

}  // namespace batchnav
