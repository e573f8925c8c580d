// Pictures of a world: map colliders, moving obstacles, robot paths and targets, as SVG
// (vector) or PNG (rasterised here, compressed with zlib).
#pragma once

#include <string>
#include <vector>

#include "envs/worlds.hpp"

namespace batchnav {

struct Path {
  std::vector<Vec2> points;  // one polyline (a reset starts a new one)
  int env = 0;
};

struct Scene {
  const World* world = nullptr;
  std::vector<Path> paths;
  std::vector<Vec2> targets;
  std::vector<Vec2> moving;         // moving obstacle positions to draw (world->moving order)
  std::vector<float> moving_angle;  // and rotations (boxes)
  Vec2 start;
  float robot_radius = 0.105f;
};

// Writes an .svg or .png depending on the extension of `path` (atomically). Throws on an
// unknown extension or a write failure.
void render_scene(const Scene& scene, const std::string& path, int pixels = 800);

}  // namespace batchnav
