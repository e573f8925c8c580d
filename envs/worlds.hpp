// World presets: the seed papers' maps, start poses and target rules by name (reference spec
// section 9), plus benchmark scenes. A preset sets its Settings values and builds its World.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "core/geometry.hpp"
#include "core/map.hpp"
#include "core/occupancy.hpp"
#include "envs/settings.hpp"

namespace batchnav {

// A moving cylinder (radius r) or box (half extents hx, hy > 0, initial rotation angle0).
// `rotating`: rigid rotation about (cx, cy) starting from (x0, y0) at Settings::moving_omega (a
// box turns with the rotation). Otherwise it follows the closed polyline `loop` (starting at
// loop[0]) at Settings::moving_speed, keeping its rotation.
struct MovingObstacle {
  float r = 0.15f;
  float hx = 0.0f, hy = 0.0f, angle0 = 0.0f;
  bool rotating = true;
  float cx = 0.0f, cy = 0.0f, x0 = 0.0f, y0 = 0.0f;
  std::vector<Vec2> loop;
  std::vector<float> seg_len;  // length of loop segment k (loop[k] -> loop[k+1], closing)
  float loop_len = 0.0f;       // filled by build_world
};

struct World {
  std::string name;
  Map map;
  // Impassable zones (ditch, river, pond): entering one ends the episode. They are not part of
  // `map`, so the LiDAR and the contact test do not see them.
  Map zones;
  std::vector<MovingObstacle> moving;
  std::vector<float> moving_r;              // radii, parallel to `moving` (boxes: bounding radius)
  std::vector<float> moving_hx, moving_hy;  // box half extents (0 for circles)
  bool moving_boxes = false;                // any moving obstacle is a box
  std::vector<Vec2> goal_list;              // target_mode = list
  std::vector<Vec2> exclusion;              // target_reject = robotis: 0.4 m boxes around these
  bool has_first_goal = false;              // the ROBOTIS stages start with a fixed goal
  Vec2 first_goal;
  // Where the static geometry came from when map.file replaced it. A map_server map: its grid,
  // its blocked and unknown cells and the boxes they were merged into. An SDF world: its models,
  // the boxes and circles, and what was left out (skipped: unsupported; notes: out of the scan
  // plane, floors, non-static models).
  struct MapSource {
    std::string file;
    int width = 0, height = 0, blocked = 0, unknown = 0, boxes = 0, circles = 0, models = 0;
    float resolution = 0.0f;
    OccupancyGrid grid;  // map_server maps, as read (export writes it back unchanged)
    std::vector<std::string> skipped, notes;
  };
  std::optional<MapSource> map_source;
};

struct WorldPreset {
  std::string name;
  std::string description;
  void (*apply)(Settings&);  // preset values of the config keys
  void (*build)(World&);     // geometry and target data
};

const std::vector<WorldPreset>& world_presets();
const WorldPreset* find_world(const std::string& name);  // nullptr if unknown
std::vector<std::string> world_names();

// Whether map.file names an SDF world (.world, .sdf) rather than a map_server YAML file.
bool is_sdf_file(const std::string& path);

// Builds the world named by s.world. Throws ConfigError for an unknown name.
World build_world(const Settings& s);

// Where moving obstacle `m` is at time t (s since the episode began), and its rotation, for
// the rotation rate omega (moving.omega, rad/s) and the loop speed (moving.speed, m/s).
Vec2 moving_position(const MovingObstacle& m, float t, float omega, float speed);
float moving_angle(const MovingObstacle& m, float t, float omega);
inline Vec2 moving_position(const MovingObstacle& m, float t, const Settings& s) {
  return moving_position(m, t, s.moving_omega, s.moving_speed);
}
inline float moving_angle(const MovingObstacle& m, float t, const Settings& s) {
  return moving_angle(m, t, s.moving_omega);
}

}  // namespace batchnav
