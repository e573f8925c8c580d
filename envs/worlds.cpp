#include "envs/worlds.hpp"

#include <cmath>
#include <cstdio>
#include <sstream>

#include "core/collision.hpp"
#include "core/fastmath.hpp"
#include "core/map_file.hpp"
#include "core/rng.hpp"
#include "core/sdf_world.hpp"

namespace batchnav {

namespace {

// A wall given as the spec does: centre, length, thickness, and whether it runs along y.
void wall(Map& m, float cx, float cy, float length, float thickness, bool vertical) {
  if (vertical)
    m.add_box({cx, cy, 0.5f * thickness, 0.5f * length, 0.0f});
  else
    m.add_box({cx, cy, 0.5f * length, 0.5f * thickness, 0.0f});
}

void square_room(Map& m, float centre, float length, float thickness) {
  wall(m, centre, 0.0f, length, thickness, true);
  wall(m, -centre, 0.0f, length, thickness, true);
  wall(m, 0.0f, centre, length, thickness, false);
  wall(m, 0.0f, -centre, length, thickness, false);
}

// Four bars on the middle halves of the sides of a square of half-size `at` (spec 1.2 / 1.3).
void bars(Map& m, float at, float length, float thickness) {
  wall(m, at, 0.0f, length, thickness, true);
  wall(m, -at, 0.0f, length, thickness, true);
  wall(m, 0.0f, at, length, thickness, false);
  wall(m, 0.0f, -at, length, thickness, false);
}

void nav8(Settings& s) {
  s.start_x = s.start_y = s.start_yaw = 0.0f;
  s.sensor.range_max = 3.5f;
  s.sensor.no_return = 3.5f;
  s.range_norm = 3.5f;
  s.distance_norm = 10.748f;  // sqrt(2) * 7.6, "map diagonal" in the reference
  s.arrival_radius = 0.2f;
  s.test_arrival_radius = 0.4f;  // spec 4: 0.2 in training, 0.4 in test mode
  s.collision_range = 0.2f;
  s.target_mode = "uniform";
  s.target_x_min = s.target_y_min = -3.6f;
  s.target_x_max = s.target_y_max = 3.6f;
  s.target_reject = "nav_bars";  // applied even without bars, as the reference does
}

void lili4(Settings& s) {
  nav8(s);
  s.sensor.no_return = 1.8f;  // LILI maps inf to 1.8 and divides by 1.8 (spec pitfall 9)
  s.range_norm = 1.8f;
  s.distance_norm = 2.828f;
  s.arrival_radius = 0.15f;
  s.test_arrival_radius = 0.3f;  // LILI: 0.15 train / 0.3 test
  s.target_x_min = s.target_y_min = -1.8f;
  s.target_x_max = s.target_y_max = 1.8f;
  s.target_reject = "none";
}

void robotis(Settings& s) {
  nav8(s);
  s.distance_norm = 5.233f;   // diagonal of the 3.7 m free square
  s.collision_range = 0.13f;  // RML
  s.arrival_radius = 0.2f;
  s.test_arrival_radius = 0.2f;
  s.target_mode = "grid";
  s.target_grid = 0.1f;
  s.target_x_min = s.target_y_min = -1.2f;
  s.target_x_max = s.target_y_max = 1.2f;
  s.target_reject = "robotis";
}

void robotis4(Settings& s) {
  robotis(s);
  s.distance_norm = 6.647f;  // diagonal of the 4.7 m free square
  s.start_x = -0.7f;
  s.target_mode = "list";
  s.target_reject = "none";
}

void robotis_goals(World& w, bool obstacles) {
  w.has_first_goal = true;
  w.first_goal = {0.6f, 0.0f};
  w.exclusion = {{0.0f, 0.0f}};
  if (obstacles)
    for (float x : {-0.6f, 0.6f})
      for (float y : {-0.6f, 0.6f}) w.exclusion.push_back({x, y});
}

void build_stage_square(World& w) {
  square_room(w.map, 1.925f, 4.0f, 0.15f);
}

// Stage 3: four obstacles at (+-0.6, +-0.6) turning about the origin; r 0.15 cylinders, or
// 0.3 x 0.3 boxes that turn with the rotation.
void build_stage3(World& w, bool boxes) {
  build_stage_square(w);
  for (float x : {-0.6f, 0.6f})
    for (float y : {-0.6f, 0.6f}) {
      MovingObstacle m;
      if (boxes)
        m.hx = m.hy = 0.15f;
      else
        m.r = 0.15f;
      m.rotating = true;
      m.x0 = x;
      m.y0 = y;
      w.moving.push_back(m);
    }
  robotis_goals(w, true);
}

// Seed 000's cleaning task: a 50 x 50 m park. The robot (0.2 m radius, 1 m/s) starts at its
// dock on the south side and collects K = 5 garbage items, nearest first. Buildings and benches
// are boxes, trees circles; a river band, a ditch and a pond are impassable zones, which the
// LiDAR does not see (a second set of readings, obs.zone_readings, stands for the camera that
// would). The layout is fixed: the same park for every seed.
void cleaning_settings(Settings& s) {
  s.radius = 0.2f;
  s.v_max = 1.0f;
  s.w_max = 1.5f;
  s.sensor.n_rays = 10;
  s.sensor.fov_deg = 180.0f;
  s.sensor.pool = 1;
  s.sensor.range_max = 5.0f;
  s.sensor.no_return = 5.0f;
  s.sensor.offset_x = 0.0f;
  s.obs_layout = "dra14";
  s.dra_distance_norm = 10.0f;
  s.zone_readings = true;
  s.round_angles = false;
  s.max_steps = 500;
  s.arrival_radius = 0.5f;
  s.test_arrival_radius = 0.5f;
  s.collision_rule = "either";
  s.collision_range = 0.3f;  // seed 000's d_2, measured from the LiDAR at the robot centre
  s.start_x = 0.0f;
  s.start_y = -22.0f;
  s.start_yaw = 0.5f * kPi;
  s.target_mode = "uniform";
  s.target_x_min = s.target_y_min = -24.0f;
  s.target_x_max = s.target_y_max = 24.0f;
  s.target_reject = "none";
  s.target_clearance = 0.6f;
  s.target_count = 5;
  s.target_order = "nearest";
  // Seed 000 eq. 12-14 and an impassable-zone term; no other shaping.
  s.reward = RewardWeights{};
  s.reward.arrive = 200.0f;
  s.reward.collision = -100.0f;
  s.reward.impassable = -100.0f;
  s.reward.g_dis = 1.0f;
  s.reward.progress = s.reward.regress = 0.0f;
  s.reward_exclusive = true;
}

void build_cleaning_park(World& w) {
  Map& m = w.map;
  square_room(m, 25.0f, 50.3f, 0.3f);
  const Box buildings[] = {{-15.0f, 15.0f, 4.0f, 3.0f, 0.0f},
                           {16.0f, -12.0f, 3.0f, 5.0f, 0.3f},
                           {15.0f, 16.0f, 3.5f, 2.5f, 0.0f},
                           {-6.0f, -10.0f, 1.5f, 1.5f, 0.0f}};
  for (const Box& b : buildings) m.add_box(b);
  w.zones.add_box({-13.5f, 4.5f, 11.5f, 1.5f, 0.0f});  // river, from the west wall to x = -2
  w.zones.add_box({10.0f, 2.0f, 0.6f, 5.0f, 0.5f});    // ditch
  w.zones.add_circle({-14.0f, -14.0f, 3.0f});          // pond
  // Trees and benches at fixed random places, 1.5 m clear of everything else and 3 m of the dock.
  CounterRng rng(stream_key(0xc1ea9, 5));
  auto free_at = [&](float x, float y) {
    if (std::hypot(x, y + 22.0f) < 3.0f) return false;
    const float d2 = 1.5f * 1.5f;
    return m.squared_distance_to_nearest(x, y) > d2 &&
           w.zones.squared_distance_to_nearest(x, y) > d2;
  };
  for (int placed = 0; placed < 60;) {
    const float x = rng.uniform(-23.5f, 23.5f), y = rng.uniform(-23.5f, 23.5f);
    if (!free_at(x, y)) continue;
    m.add_circle({x, y, rng.uniform(0.25f, 0.5f)});
    ++placed;
  }
  for (int placed = 0; placed < 20;) {
    const float x = rng.uniform(-23.0f, 23.0f), y = rng.uniform(-23.0f, 23.0f);
    if (!free_at(x, y)) continue;
    m.add_box({x, y, 0.8f, 0.25f, rng.uniform(-kPi, kPi)});
    ++placed;
  }
}

const std::vector<WorldPreset> kPresets = {
    {"tb3_8x8_simple", "8 x 8 m room, walls only (seed 001 simple; NAV train_world1)", nav8,
     [](World& w) { square_room(w.map, 4.0f, 8.1f, 0.1f); }},
    {"tb3_8x8_complex", "8 x 8 m room with four 2 m bars around the start (seed 001 complex)", nav8,
     [](World& w) {
       square_room(w.map, 4.0f, 8.0f, 0.2f);
       bars(w.map, 2.0f, 2.0f, 0.2f);
     }},
    {"tb3_4x4_simple", "4 x 4 m room, walls only (the LILI 4x4 replication)", lili4,
     [](World& w) { square_room(w.map, 2.0f, 4.05f, 0.1f); }},
    {"tb3_4x4_complex", "4 x 4 m room with four 1 m bars, 0.1 m thick (LILI 4x4 complex)", lili4,
     [](World& w) {
       square_room(w.map, 2.0f, 4.0f, 0.1f);
       bars(w.map, 1.0f, 1.0f, 0.1f);
     }},
    {"robotis_stage1", "ROBOTIS stage 1: 3.7 m free square, no obstacles", robotis,
     [](World& w) {
       build_stage_square(w);
       robotis_goals(w, true);  // RML rejects the obstacle boxes in every stage 1-3
     }},
    {"robotis_stage2", "ROBOTIS stage 2: stage 1 plus four static cylinders at (+-0.6, +-0.6)",
     robotis,
     [](World& w) {
       build_stage_square(w);
       for (float x : {-0.6f, 0.6f})
         for (float y : {-0.6f, 0.6f}) w.map.add_circle({x, y, 0.15f});
       robotis_goals(w, true);
     }},
    {"robotis_stage3", "ROBOTIS stage 3: the four cylinders rotate about the origin at 0.5 rad/s",
     robotis, [](World& w) { build_stage3(w, false); }},
    {"robotis_stage3_boxes",
     "stage 3 with 0.3 x 0.3 m boxes instead of cylinders, turning with the rotation (seed 002's "
     "moving blocks)",
     robotis, [](World& w) { build_stage3(w, true); }},
    {"robotis_stage4",
     "ROBOTIS stage 4 plaza: 4.7 m square, eight inner walls, two cylinders on loops", robotis4,
     [](World& w) {
       square_room(w.map, 2.425f, 5.0f, 0.15f);
       struct W {
         float x, y;
         bool vertical;
       };
       const W inner[] = {{-1.937f, -1.467f, false}, {-0.22f, -1.866f, true},
                          {1.195f, -1.002f, true},   {1.288f, 1.93f, true},
                          {1.911f, 0.463f, false},   {0.204f, 0.215f, true},
                          {-1.064f, 1.548f, false},  {-1.502f, 0.092f, true}};
       for (const W& i : inner) wall(w.map, i.x, i.y, 1.0f, 0.15f, i.vertical);
       // The ROBOTIS scripts' exact waypoints are not public in the spec [U]; these loops start
       // where the spec puts the obstacles and keep >= 0.25 m from every wall (tested).
       MovingObstacle a, b;
       a.r = b.r = 0.12f;
       a.rotating = b.rotating = false;
       a.loop = {{2.0f, 2.0f},  {2.0f, 1.0f}, {0.6f, 1.0f},
                 {0.6f, -0.8f}, {0.6f, 1.0f}, {2.0f, 1.0f}};
       b.loop = {{-2.0f, -2.0f}, {-0.8f, -2.0f}, {-0.8f, -0.9f},
                 {-2.0f, -0.9f}, {-0.8f, -0.9f}, {-0.8f, -2.0f}};
       w.moving = {a, b};
       w.goal_list = {{0.6f, 0.0f},  {1.9f, -0.5f}, {0.5f, -1.9f}, {0.2f, 1.5f}, {-0.8f, -0.9f},
                      {-1.0f, 1.0f}, {-1.9f, 1.1f}, {0.5f, -1.5f}, {2.0f, 1.5f}, {0.5f, 1.8f},
                      {0.0f, -1.0f}, {-0.1f, 1.6f}, {-2.0f, -0.8f}};
     }},
    {"bench_dense64", "benchmark scene: 8 x 8 m room with 64 random boxes (fixed layout)",
     [](Settings& s) {
       nav8(s);
       s.target_reject = "none";
       s.target_clearance = 0.3f;
     },
     [](World& w) {
       square_room(w.map, 4.0f, 8.0f, 0.2f);
       CounterRng rng(stream_key(0xbe7c4, 64));
       int placed = 0;
       while (placed < 64) {
         const float cx = rng.uniform(-3.5f, 3.5f), cy = rng.uniform(-3.5f, 3.5f);
         if (std::hypot(cx, cy) < 0.8f) continue;  // keep the start free
         w.map.add_box({cx, cy, rng.uniform(0.05f, 0.25f), rng.uniform(0.05f, 0.25f),
                        rng.uniform(-kPi, kPi)});
         ++placed;
       }
     }},
    {"bench_sparse400",
     "benchmark scene: 50 x 50 m area with 400 random boxes and 100 trees (broad-phase matters)",
     [](Settings& s) {
       nav8(s);
       s.target_reject = "none";
       s.target_clearance = 0.3f;
       s.target_x_min = s.target_y_min = -24.0f;
       s.target_x_max = s.target_y_max = 24.0f;
       s.distance_norm = 70.0f;
     },
     [](World& w) {
       square_room(w.map, 25.0f, 50.0f, 0.2f);
       CounterRng rng(stream_key(0xbe7c4, 400));
       for (int placed = 0; placed < 400;) {
         const float cx = rng.uniform(-24.5f, 24.5f), cy = rng.uniform(-24.5f, 24.5f);
         if (std::hypot(cx, cy) < 1.0f) continue;
         w.map.add_box(
             {cx, cy, rng.uniform(0.1f, 0.6f), rng.uniform(0.1f, 0.6f), rng.uniform(-kPi, kPi)});
         ++placed;
       }
       for (int placed = 0; placed < 100;) {
         const float cx = rng.uniform(-24.5f, 24.5f), cy = rng.uniform(-24.5f, 24.5f);
         if (std::hypot(cx, cy) < 1.0f) continue;
         w.map.add_circle({cx, cy, rng.uniform(0.1f, 0.4f)});
         ++placed;
       }
     }},
    {"cleaning_park",
     "seed 000: 50 x 50 m park, trees, benches, buildings, river, ditch and pond (impassable), "
     "5 garbage items per episode",
     cleaning_settings, build_cleaning_park},
};

}  // namespace

const std::vector<WorldPreset>& world_presets() {
  return kPresets;
}

const WorldPreset* find_world(const std::string& name) {
  for (const auto& p : kPresets)
    if (p.name == name) return &p;
  return nullptr;
}

std::vector<std::string> world_names() {
  std::vector<std::string> out;
  for (const auto& p : kPresets) out.push_back(p.name);
  return out;
}

bool is_sdf_file(const std::string& path) {
  auto ends = [&](const char* ext) {
    const std::string e = ext;
    return path.size() >= e.size() && path.compare(path.size() - e.size(), e.size(), e) == 0;
  };
  return ends(".world") || ends(".sdf");
}

World build_world(const Settings& s) {
  const WorldPreset* p = find_world(s.world);
  if (!p) {
    std::string names;
    for (const auto& n : world_names()) names += " " + n;
    throw ConfigError("unknown world '" + s.world + "'; known worlds:" + names);
  }
  World w;
  w.name = p->name;
  if (s.map_file.empty()) {
    p->build(w);
  } else if (is_sdf_file(s.map_file)) {
    SdfGeometry sdf;
    std::vector<std::string> dirs;
    std::stringstream ss(s.map_model_path);
    for (std::string d; std::getline(ss, d, ':');)
      if (!d.empty()) dirs.push_back(d);
    try {
      sdf = load_sdf_world(s.map_file, dirs, s.map_scan_height);
    } catch (const MapFileError& e) {
      throw ConfigError(std::string("map.file: ") + e.what());
    }
    for (const Box& b : sdf.boxes) w.map.add_box(b);
    for (const Circle& c : sdf.circles) w.map.add_circle(c);
    World::MapSource src;
    src.file = s.map_file;
    src.boxes = int(sdf.boxes.size());
    src.circles = int(sdf.circles.size());
    src.models = sdf.models;
    src.skipped = sdf.skipped;
    src.notes = sdf.notes;
    for (const std::string& k : sdf.skipped)
      std::fprintf(stderr, "warning: %s: %s; left out\n", s.map_file.c_str(), k.c_str());
    w.map_source = std::move(src);
  } else {
    OccupancyGrid g;
    try {
      g = load_map_yaml(s.map_file);
    } catch (const MapFileError& e) {
      throw ConfigError(std::string("map.file: ") + e.what());
    }
    const auto mask =
        blocked_cells(g, s.map_unknown == "free" ? UnknownCells::kFree : UnknownCells::kObstacle);
    World::MapSource src;
    src.file = s.map_file;
    src.width = g.width, src.height = g.height, src.resolution = g.resolution;
    for (size_t k = 0; k < mask.size(); ++k) src.blocked += mask[k], src.unknown += g.value[k] < 0;
    src.boxes = add_cell_boxes(w.map, g, cover_rectangles(mask, g.width, g.height));
    src.grid = std::move(g);
    w.map_source = std::move(src);
  }
  w.map.finalize(s.broadphase == "on"    ? Map::Broadphase::kOn
                 : s.broadphase == "off" ? Map::Broadphase::kOff
                                         : Map::Broadphase::kAuto,
                 s.sensor.range_max);
  w.zones.finalize(Map::Broadphase::kAuto, s.sensor.range_max);
  if (w.map_source && circle_hits_map(w.map, s.start_x, s.start_y, s.radius)) {
    std::ostringstream os;
    os << "start.x = " << s.start_x << ", start.y = " << s.start_y << ": the robot (radius "
       << s.radius << " m) overlaps an obstacle of map.file " << s.map_file
       << "; set start.x and start.y to a free point of the map";
    throw ConfigError(os.str());
  }
  for (auto& m : w.moving) {
    const bool box = m.hx > 0.0f;
    w.moving_r.push_back(box ? std::hypot(m.hx, m.hy) : m.r);
    w.moving_hx.push_back(box ? m.hx : 0.0f);
    w.moving_hy.push_back(box ? m.hy : 0.0f);
    w.moving_boxes |= box;
    m.seg_len.clear();
    m.loop_len = 0.0f;
    for (size_t i = 0; i < m.loop.size(); ++i) {
      const Vec2 a = m.loop[i], b = m.loop[(i + 1) % m.loop.size()];
      m.seg_len.push_back(std::hypot(b.x - a.x, b.y - a.y));
      m.loop_len += m.seg_len.back();
    }
  }
  return w;
}

float moving_angle(const MovingObstacle& m, float t, float omega) {
  return wrap_angle(m.rotating ? m.angle0 + omega * t : m.angle0);
}

Vec2 moving_position(const MovingObstacle& m, float t, float omega, float speed) {
  if (m.rotating) {
    float c, sn;
    fast_sincos(wrap_angle(omega * t), sn, c);
    const float rx = m.x0 - m.cx, ry = m.y0 - m.cy;
    return {m.cx + c * rx - sn * ry, m.cy + sn * rx + c * ry};
  }
  const size_t n = m.loop.size();
  if (n == 1 || speed == 0.0f || m.loop_len <= 0.0f) return m.loop[0];
  float d = std::fmod(speed * t, m.loop_len);
  if (d < 0.0f) d += m.loop_len;
  for (size_t i = 0; i < n; ++i) {
    const float seg = m.seg_len[i];
    if (d <= seg || i + 1 == n) {
      const Vec2 a = m.loop[i], b = m.loop[(i + 1) % n];
      const float f = seg > 0.0f ? std::fmin(d / seg, 1.0f) : 0.0f;
      return {a.x + f * (b.x - a.x), a.y + f * (b.y - a.y)};
    }
    d -= seg;
  }
  return m.loop[0];
}

}  // namespace batchnav
