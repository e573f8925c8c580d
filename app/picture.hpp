// Pictures of a world: the map's colliders, impassable zones, moving obstacles, robot paths,
// their targets with the arrival circle around each, the start pose and a scale bar in metres.
// One drawing path (Cairo, anti-aliased) gives both formats: PNG (an image surface) and SVG (a
// vector surface).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "envs/worlds.hpp"

namespace batchnav {

struct Path {
  std::vector<Vec2> points;  // one polyline (a reset starts a new one)
  int env = 0;               // picks its colour (path_colour)
};

struct Target {
  Vec2 at;
  int env = 0;  // drawn in the colour of this env's path
};

struct Scene {
  const World* world = nullptr;
  std::vector<Path> paths;
  std::vector<Target> targets;
  std::vector<Vec2> moving;         // moving obstacle positions to draw (world->moving order)
  std::vector<float> moving_angle;  // and rotations (boxes)
  Vec2 start;
  float robot_radius = 0.105f;
  float arrival_radius = 0.2f;  // the circle drawn around each target (env.arrival_radius)
};

struct Rgb {
  uint8_t r, g, b;
};
// The colour of env `env`'s paths and targets (ten colours, repeating).
Rgb path_colour(int env);

// Where the world lands on the picture: a `width` x `height` pixel canvas, the scene's extent
// (map, zones, paths, targets and a 0.2 m margin) fitted into all but a strip of
// kScaleBarStrip pixels at the bottom, which holds the scale bar.
inline constexpr int kScaleBarStrip = 32;
struct View {
  double scale = 1.0;           // pixels per metre
  double min_x = 0, max_y = 0;  // the world point at the top-left corner
  int width = 0, height = 0;
  double X(double x) const { return (x - min_x) * scale; }
  double Y(double y) const { return (max_y - y) * scale; }
};
View make_view(const Scene& scene, int pixels);

// The picture as the bytes of a PNG or an SVG file, `pixels` wide and high. Throw
// std::runtime_error on a drawing failure.
std::string picture_png(const Scene& scene, int pixels = 800);
std::string picture_svg(const Scene& scene, int pixels = 800);

// Writes an .svg or .png depending on the extension of `path` (atomically). Throws on an
// unknown extension or a write failure.
void render_scene(const Scene& scene, const std::string& path, int pixels = 800);

// What render_scene would refuse, checked before the work that makes the scene: an unknown
// extension, or a path that cannot be written (core/atomic_file.hpp check_writable).
void check_picture_path(const std::string& path);

}  // namespace batchnav
