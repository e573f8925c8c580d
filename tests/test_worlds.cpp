// envs/worlds.hpp: the presets' geometry and parameters against the reference spec (sections
// 1 and 9), and the moving obstacles.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <set>
#include <vector>

#include "core/aligned.hpp"
#include "core/box2d_bridge.hpp"
#include "core/collision.hpp"
#include "core/lidar.hpp"
#include "envs/worlds.hpp"
#include "test_helpers.hpp"

using namespace batchnav;
using tst::Extent;
using tst::kPiD;

namespace {

World world_of(const std::string& name) {
  return build_world(tst::settings_for(name, {}));
}

// Axis-aligned extents of every box of a map (all the presets' walls are axis aligned).
std::vector<Extent> extents(const Map& m) {
  std::vector<Extent> out;
  for (const Box& b : m.boxes()) out.push_back(tst::box_extent(b));
  return out;
}

// An extent from centre, length and thickness (spec notation).
Extent wall(double cx, double cy, double length, double thickness, bool vertical) {
  const double hx = vertical ? thickness / 2 : length / 2,
               hy = vertical ? length / 2 : thickness / 2;
  return {cx - hx, cy - hy, cx + hx, cy + hy};
}

std::vector<Extent> room(double centre, double length, double thickness) {
  return {wall(centre, 0, length, thickness, true), wall(-centre, 0, length, thickness, true),
          wall(0, centre, length, thickness, false), wall(0, -centre, length, thickness, false)};
}

// Every expected extent matches exactly one box (order-free), and there are no others.
void expect_same_boxes(const std::vector<Extent>& got, std::vector<Extent> want,
                       const std::string& what) {
  ASSERT_EQ(got.size(), want.size()) << what;
  std::vector<bool> used(want.size(), false);
  for (const Extent& g : got) {
    bool found = false;
    for (size_t j = 0; j < want.size() && !found; ++j) {
      const Extent& w = want[j];
      if (!used[j] && std::fabs(g.x0 - w.x0) < 1e-5 && std::fabs(g.x1 - w.x1) < 1e-5 &&
          std::fabs(g.y0 - w.y0) < 1e-5 && std::fabs(g.y1 - w.y1) < 1e-5)
        used[j] = found = true;
    }
    EXPECT_TRUE(found) << what << ": unexpected box [" << g.x0 << ", " << g.x1 << "] x [" << g.y0
                       << ", " << g.y1 << "]";
  }
}

// Distance from (0, 0) along direction `deg` to the first surface (Box2D, range 50 m).
double ray_from(const Map& m, double x, double y, double deg) {
  const Box2DScene b2(m);
  const double a = deg * kPiD / 180.0;
  return b2.ray_cast_shapes(float(x), float(y), float(std::cos(a)), float(std::sin(a)), 50.0f);
}

// Inner faces of the room: rays from (x, y) along +-x and +-y.
void expect_inner_faces(const Map& m, double face, const std::string& what, double x = 0.3,
                        double y = 0.7) {
  EXPECT_NEAR(ray_from(m, x, y, 0), face - x, 1e-4) << what;
  EXPECT_NEAR(ray_from(m, x, y, 180), face + x, 1e-4) << what;
  EXPECT_NEAR(ray_from(m, x, y, 90), face - y, 1e-4) << what;
  EXPECT_NEAR(ray_from(m, x, y, 270), face + y, 1e-4) << what;
}

// The room is closed: every one of 720 rays from each probe point hits something nearby.
void expect_closed(const Map& m, double half, const std::vector<Vec2>& probes,
                   const std::string& what) {
  LidarSpec s;
  s.n_rays = 720;
  s.fov_deg = 360.0f;
  s.range_max = 100.0f;
  const Lidar l(s);
  Column<float> dist(size_t(l.padded()));
  for (const Vec2& p : probes) {
    l.cast(m, {}, p.x, p.y, 1.0f, 0.0f, dist.data());
    for (int k = 0; k < 720; ++k)
      ASSERT_LT(dist[k], 2.0 * std::sqrt(2.0) * half)
          << what << ": ray " << k << " from (" << p.x << ", " << p.y << ") escapes";
  }
}

}  // namespace

TEST(Worlds, PresetNamesAndLookup) {
  const std::vector<std::string> want = {"tb3_8x8_simple",  "tb3_8x8_complex", "tb3_4x4_simple",
                                         "tb3_4x4_complex", "robotis_stage1",  "robotis_stage2",
                                         "robotis_stage3",  "robotis_stage4",  "bench_dense64"};
  const std::vector<std::string> names = world_names();
  for (const auto& w : want) EXPECT_NE(std::find(names.begin(), names.end(), w), names.end()) << w;
  EXPECT_EQ(world_presets().size(), names.size());
  for (const auto& p : world_presets()) {
    EXPECT_EQ(find_world(p.name), &p);
    EXPECT_FALSE(p.description.empty()) << p.name;
  }
  EXPECT_EQ(find_world("TB3_8x8_SIMPLE"), nullptr);
}

TEST(Worlds, EveryPresetBuildsWithAFreeStart) {
  for (const std::string& name : world_names()) {
    const Settings s = tst::settings_for(name, {});
    const World w = build_world(s);
    EXPECT_EQ(w.name, name);
    EXPECT_GT(w.map.n_colliders(), 0) << name;
    EXPECT_EQ(w.moving_r.size(), w.moving.size()) << name;
    // The start disc is clear of the map and of the moving obstacles at t = 0.
    EXPECT_GT(tst::map_distance(w.map, s.start_x, s.start_y), s.radius + 0.05) << name;
    for (const auto& m : w.moving) {
      const Vec2 p = moving_position(m, 0.0f, s);
      EXPECT_GT(std::hypot(p.x - s.start_x, p.y - s.start_y), m.r + s.radius + 0.05) << name;
    }
    // And it builds into an environment.
    Settings small = s;
    small.n_envs = 3;
    EXPECT_NO_THROW(BatchEnv{small}) << name;
  }
}

TEST(Worlds, Nav8x8Simple) {
  const World w = world_of("tb3_8x8_simple");
  expect_same_boxes(extents(w.map), room(4.0, 8.1, 0.1), "tb3_8x8_simple");
  EXPECT_TRUE(w.map.circles().empty());
  EXPECT_TRUE(w.map.segments().empty());
  EXPECT_TRUE(w.moving.empty());
  expect_inner_faces(w.map, 3.95, "tb3_8x8_simple");
  expect_closed(w.map, 4.0, {{0, 0}, {3.8f, 3.8f}, {-3.9f, 3.9f}}, "tb3_8x8_simple");
}

TEST(Worlds, Nav8x8Complex) {
  const World w = world_of("tb3_8x8_complex");
  std::vector<Extent> want = room(4.0, 8.0, 0.2);
  for (const Extent& e : {wall(2, 0, 2, 0.2, true), wall(-2, 0, 2, 0.2, true),
                          wall(0, 2, 2, 0.2, false), wall(0, -2, 2, 0.2, false)})
    want.push_back(e);
  expect_same_boxes(extents(w.map), want, "tb3_8x8_complex");
  // From the origin the bars are 1.9 m away along each axis.
  EXPECT_NEAR(ray_from(w.map, 0, 0, 0), 1.9, 1e-4);
  EXPECT_NEAR(ray_from(w.map, 0, 0, 90), 1.9, 1e-4);
  EXPECT_NEAR(ray_from(w.map, 0, 0, 180), 1.9, 1e-4);
  EXPECT_NEAR(ray_from(w.map, 0, 0, 270), 1.9, 1e-4);
  // The diagonal openings: a 45 degree ray passes between the bars to the outer corner.
  EXPECT_NEAR(ray_from(w.map, 0, 0, 45), 3.9 * std::sqrt(2.0), 1e-4);
  EXPECT_NEAR(ray_from(w.map, 0, 0, -135), 3.9 * std::sqrt(2.0), 1e-4);
  // Inner faces of the outer walls at +-3.9 (measured outside the bars).
  EXPECT_NEAR(ray_from(w.map, 3.0, 0.0, 0), 0.9, 1e-4);
  EXPECT_NEAR(ray_from(w.map, 0.0, 3.0, 90), 0.9, 1e-4);
  EXPECT_NEAR(ray_from(w.map, -3.0, 1.5, 180), 0.9, 1e-4);
  EXPECT_NEAR(ray_from(w.map, 1.5, -3.0, 270), 0.9, 1e-4);
  // Bars span |y| <= 1: a ray along +x at y = 1.05 misses the bar and reaches the wall.
  EXPECT_NEAR(ray_from(w.map, 0.0, 1.05, 0), 3.9, 1e-4);
  EXPECT_NEAR(ray_from(w.map, 0.0, 0.95, 0), 1.9, 1e-4);
  // The bar is 0.2 thick: from inside the gap x in (1.9, 2.1) is solid.
  EXPECT_LT(tst::map_distance(w.map, 2.05, 0.5), 1e-9);
  EXPECT_GT(tst::map_distance(w.map, 2.15, 0.5), 0.04);
  // The 0.1 m corner notches do not open the interior.
  expect_closed(w.map, 4.0, {{0, 0}, {3.85f, 3.85f}, {-3.85f, -3.85f}, {3.0f, -3.8f}},
                "tb3_8x8_complex");
}

TEST(Worlds, Lili4x4) {
  const World s = world_of("tb3_4x4_simple");
  expect_same_boxes(extents(s.map), room(2.0, 4.05, 0.1), "tb3_4x4_simple");
  expect_inner_faces(s.map, 1.95, "tb3_4x4_simple");
  const World c = world_of("tb3_4x4_complex");
  std::vector<Extent> want = room(2.0, 4.0, 0.1);
  for (const Extent& e : {wall(1, 0, 1, 0.1, true), wall(-1, 0, 1, 0.1, true),
                          wall(0, 1, 1, 0.1, false), wall(0, -1, 1, 0.1, false)})
    want.push_back(e);
  expect_same_boxes(extents(c.map), want, "tb3_4x4_complex");
  EXPECT_NEAR(ray_from(c.map, 0, 0, 0), 0.95, 1e-4);
  EXPECT_NEAR(ray_from(c.map, 0, 0, 90), 0.95, 1e-4);
  EXPECT_NEAR(ray_from(c.map, 0, 0.6, 0), 1.95, 1e-4);  // above the bar's end at 0.5
  expect_closed(c.map, 2.0, {{0, 0}, {1.9f, 1.9f}}, "tb3_4x4_complex");
}

TEST(Worlds, RobotisStages) {
  for (const char* name : {"robotis_stage1", "robotis_stage2", "robotis_stage3"}) {
    const World w = world_of(name);
    expect_same_boxes(extents(w.map), room(1.925, 4.0, 0.15), name);
    expect_inner_faces(w.map, 1.85, name, 0.05, 0.1);  // between the cylinders
    EXPECT_TRUE(w.has_first_goal) << name;
    EXPECT_FLOAT_EQ(w.first_goal.x, 0.6f) << name;
    EXPECT_FLOAT_EQ(w.first_goal.y, 0.0f) << name;
  }
  EXPECT_TRUE(world_of("robotis_stage1").map.circles().empty());
  EXPECT_TRUE(world_of("robotis_stage1").moving.empty());
  // Stage 2: four static cylinders r = 0.15 at (+-0.6, +-0.6).
  const World s2 = world_of("robotis_stage2");
  ASSERT_EQ(s2.map.circles().size(), 4u);
  std::set<std::pair<int, int>> at;
  for (const Circle& c : s2.map.circles()) {
    EXPECT_FLOAT_EQ(c.r, 0.15f);
    EXPECT_NEAR(std::fabs(c.cx), 0.6, 1e-6);
    EXPECT_NEAR(std::fabs(c.cy), 0.6, 1e-6);
    at.insert({c.cx > 0, c.cy > 0});
  }
  EXPECT_EQ(at.size(), 4u);
  EXPECT_TRUE(s2.moving.empty());
  // Stage 3: the same cylinders, moving.
  const World s3 = world_of("robotis_stage3");
  EXPECT_TRUE(s3.map.circles().empty());
  ASSERT_EQ(s3.moving.size(), 4u);
}

TEST(Worlds, RobotisStage4Plaza) {
  const Settings s = tst::settings_for("robotis_stage4", {});
  EXPECT_FLOAT_EQ(s.start_x, -0.7f);
  EXPECT_FLOAT_EQ(s.start_y, 0.0f);
  EXPECT_FLOAT_EQ(s.start_yaw, 0.0f);
  EXPECT_EQ(s.target_mode, "list");
  const World w = build_world(s);
  std::vector<Extent> want = room(2.425, 5.0, 0.15);
  const struct {
    double x, y;
    bool vertical;
  } inner[] = {{-1.937, -1.467, false}, {-0.22, -1.866, true}, {1.195, -1.002, true},
               {1.288, 1.93, true},     {1.911, 0.463, false}, {0.204, 0.215, true},
               {-1.064, 1.548, false},  {-1.502, 0.092, true}};
  for (const auto& i : inner) want.push_back(wall(i.x, i.y, 1.0, 0.15, i.vertical));
  expect_same_boxes(extents(w.map), want, "robotis_stage4");
  EXPECT_NEAR(ray_from(w.map, -0.7, 0.0, 270), 2.35, 1e-4);  // nothing between spawn and the wall
  const std::vector<Vec2> goals = {{0.6f, 0.0f},   {1.9f, -0.5f}, {0.5f, -1.9f}, {0.2f, 1.5f},
                                   {-0.8f, -0.9f}, {-1.0f, 1.0f}, {-1.9f, 1.1f}, {0.5f, -1.5f},
                                   {2.0f, 1.5f},   {0.5f, 1.8f},  {0.0f, -1.0f}, {-0.1f, 1.6f},
                                   {-2.0f, -0.8f}};
  ASSERT_EQ(w.goal_list.size(), goals.size());
  for (size_t k = 0; k < goals.size(); ++k) {
    EXPECT_FLOAT_EQ(w.goal_list[k].x, goals[k].x) << k;
    EXPECT_FLOAT_EQ(w.goal_list[k].y, goals[k].y) << k;
  }
  ASSERT_EQ(w.moving.size(), 2u);
  EXPECT_FLOAT_EQ(w.moving[0].r, 0.12f);
  EXPECT_FLOAT_EQ(w.moving[1].r, 0.12f);
  const Vec2 a0 = moving_position(w.moving[0], 0.0f, s), b0 = moving_position(w.moving[1], 0.0f, s);
  EXPECT_NEAR(a0.x, 2.0, 1e-6);
  EXPECT_NEAR(a0.y, 2.0, 1e-6);
  EXPECT_NEAR(b0.x, -2.0, 1e-6);
  EXPECT_NEAR(b0.y, -2.0, 1e-6);
}

TEST(Worlds, PresetParametersMatchSpec) {
  for (const char* n : {"tb3_8x8_simple", "tb3_8x8_complex"}) {
    const Settings s = tst::settings_for(n, {});
    EXPECT_FLOAT_EQ(s.sensor.range_max, 3.5f) << n;
    EXPECT_FLOAT_EQ(s.sensor.no_return, 3.5f) << n;
    EXPECT_FLOAT_EQ(s.range_norm, 3.5f) << n;
    EXPECT_NEAR(s.distance_norm, std::sqrt(2.0) * 7.6, 1e-3) << n;
    EXPECT_FLOAT_EQ(s.arrival_radius, 0.2f) << n;
    EXPECT_FLOAT_EQ(s.collision_range, 0.2f) << n;
    EXPECT_EQ(s.target_reject, "nav_bars") << n;
    EXPECT_FLOAT_EQ(s.target_x_min, -3.6f) << n;
    EXPECT_FLOAT_EQ(s.target_y_max, 3.6f) << n;
  }
  for (const char* n : {"tb3_4x4_simple", "tb3_4x4_complex"}) {
    const Settings s = tst::settings_for(n, {});
    EXPECT_FLOAT_EQ(s.sensor.no_return, 1.8f) << n;
    EXPECT_FLOAT_EQ(s.range_norm, 1.8f) << n;
    EXPECT_NEAR(s.distance_norm, 2.0 * std::sqrt(2.0), 1e-3) << n;
    EXPECT_FLOAT_EQ(s.arrival_radius, 0.15f) << n;
    EXPECT_FLOAT_EQ(s.collision_range, 0.2f) << n;
    EXPECT_EQ(s.target_reject, "none") << n;
    EXPECT_FLOAT_EQ(s.target_x_max, 1.8f) << n;
  }
  for (const char* n : {"robotis_stage1", "robotis_stage2", "robotis_stage3"}) {
    const Settings s = tst::settings_for(n, {});
    EXPECT_EQ(s.target_mode, "grid") << n;
    EXPECT_FLOAT_EQ(s.target_grid, 0.1f) << n;
    EXPECT_FLOAT_EQ(s.target_x_min, -1.2f) << n;
    EXPECT_FLOAT_EQ(s.target_x_max, 1.2f) << n;
    EXPECT_EQ(s.target_reject, "robotis") << n;
    EXPECT_FLOAT_EQ(s.collision_range, 0.13f) << n;
    EXPECT_FLOAT_EQ(s.arrival_radius, 0.2f) << n;
  }
  // Every TurtleBot3 preset: the reference robot, step and action scale (spec section 2).
  for (const std::string& n : world_names()) {
    if (n == "cleaning_park") continue;  // seed 000's robot (CleaningPark tests)
    const Settings s = tst::settings_for(n, {});
    EXPECT_FLOAT_EQ(s.dt, 0.2f) << n;
    EXPECT_FLOAT_EQ(s.v_max, 0.25f) << n;
    EXPECT_FLOAT_EQ(s.w_max, 1.0f) << n;
    EXPECT_FLOAT_EQ(s.sensor.range_min, 0.12f) << n;
    EXPECT_FLOAT_EQ(s.sensor.offset_x, -0.032f) << n;
    EXPECT_EQ(s.max_steps, 800) << n;
  }
}

TEST(Worlds, Stage3ObstaclesRotateAtHalfRadianPerSecond) {
  const Settings s = tst::settings_for("robotis_stage3", {});
  EXPECT_FLOAT_EQ(s.moving_omega, 0.5f);
  const World w = build_world(s);
  ASSERT_EQ(w.moving.size(), 4u);
  for (const MovingObstacle& m : w.moving) {
    EXPECT_TRUE(m.rotating);
    EXPECT_FLOAT_EQ(m.r, 0.15f);
    const double a0 = std::atan2(double(m.y0), double(m.x0));
    for (double t : {0.0, 0.2, 1.0, 3.14159, 7.3, 12.566, 100.0}) {
      const Vec2 p = moving_position(m, float(t), s);
      EXPECT_NEAR(std::hypot(p.x, p.y), 0.6 * std::sqrt(2.0), 1e-5) << "t " << t;
      EXPECT_NEAR(std::hypot(p.x, p.y), 0.849, 1e-3) << "t " << t;
      const double want = a0 + 0.5 * t;
      EXPECT_LT(tst::angle_diff(std::atan2(p.y, p.x), want), 1e-4 * std::max(1.0, t / 10))
          << "t " << t;
    }
    // A quarter turn takes pi seconds: (x0, y0) -> (-y0, x0).
    const Vec2 q = moving_position(m, float(kPiD), s);
    EXPECT_NEAR(q.x, -m.y0, 1e-5);
    EXPECT_NEAR(q.y, m.x0, 1e-5);
  }
  // The four start at (+-0.6, +-0.6).
  std::set<std::pair<int, int>> at;
  for (const MovingObstacle& m : w.moving) {
    EXPECT_NEAR(std::fabs(m.x0), 0.6, 1e-6);
    EXPECT_NEAR(std::fabs(m.y0), 0.6, 1e-6);
    at.insert({m.x0 > 0, m.y0 > 0});
  }
  EXPECT_EQ(at.size(), 4u);
  // moving.omega changes the rate.
  const Settings fast = tst::settings_for("robotis_stage3", {"moving.omega=-1"});
  const Vec2 p = moving_position(w.moving[0], 1.0f, fast);
  const double a0 = std::atan2(double(w.moving[0].y0), double(w.moving[0].x0));
  EXPECT_LT(tst::angle_diff(std::atan2(p.y, p.x), a0 - 1.0), 1e-5);
}

TEST(Worlds, Stage3ObstaclesMoveInsideTheEnvironment) {
  // BatchEnv places the moving obstacles of each instance at its own episode time.
  auto env =
      tst::make_env("robotis_stage3", {"run.n_envs=2", "sensor.noise=0", "env.max_steps=1000"});
  const World& w = env->world();
  for (int k = 1; k <= 25; ++k) {
    tst::step_all(*env, 0.0f, 0.0f);
    const BatchState& st = env->state();
    const double t = 0.2 * k;
    for (int i = 0; i < 2; ++i)
      for (int j = 0; j < 4; ++j) {
        const double a0 = std::atan2(double(w.moving[j].y0), double(w.moving[j].x0));
        const double want_x = 0.6 * std::sqrt(2.0) * std::cos(a0 + 0.5 * t);
        const double want_y = 0.6 * std::sqrt(2.0) * std::sin(a0 + 0.5 * t);
        ASSERT_NEAR(st.moving_x[size_t(i) * 4 + j], want_x, 1e-4) << "step " << k;
        ASSERT_NEAR(st.moving_y[size_t(i) * 4 + j], want_y, 1e-4) << "step " << k;
      }
  }
}

TEST(Worlds, Stage4ObstaclesKeepClearOfWalls) {
  const Settings s = tst::settings_for("robotis_stage4", {});
  const World w = build_world(s);
  ASSERT_EQ(w.moving.size(), 2u);
  for (size_t j = 0; j < w.moving.size(); ++j) {
    const MovingObstacle& m = w.moving[j];
    EXPECT_FALSE(m.rotating);
    ASSERT_GE(m.loop.size(), 2u);
    double length = 0;
    for (size_t i = 0; i < m.loop.size(); ++i) {
      const Vec2 a = m.loop[i], b = m.loop[(i + 1) % m.loop.size()];
      length += std::hypot(double(b.x) - a.x, double(b.y) - a.y);
    }
    const double period = length / s.moving_speed;
    const double h = 0.01;
    const int n = int(period / h) + 1;
    double min_clear = 1e9;
    Vec2 prev = moving_position(m, 0.0f, s);
    for (int k = 1; k <= n; ++k) {
      const double t = k * h;
      const Vec2 p = moving_position(m, float(t), s);
      min_clear = std::min(min_clear, tst::map_distance(w.map, p.x, p.y) - m.r);
      // Continuous, at the loop speed or slower (corners).
      ASSERT_LE(std::hypot(p.x - prev.x, p.y - prev.y), s.moving_speed * h * 1.01 + 1e-5)
          << "obstacle " << j << " jumps at t = " << t;
      prev = p;
    }
    EXPECT_GE(min_clear, 0.1) << "obstacle " << j << " comes within " << min_clear
                              << " m of a wall";
    // One period brings it back to the start.
    const Vec2 end = moving_position(m, float(period), s), start = moving_position(m, 0.0f, s);
    EXPECT_NEAR(end.x, start.x, 1e-3) << j;
    EXPECT_NEAR(end.y, start.y, 1e-3) << j;
  }
}

TEST(Worlds, Stage3BoxesTurnWithTheRotation) {
  const Settings s = tst::settings_for("robotis_stage3_boxes", {});
  const World w = build_world(s);
  ASSERT_EQ(w.moving.size(), 4u);
  EXPECT_TRUE(w.moving_boxes);
  ASSERT_EQ(w.moving_hx.size(), 4u);
  for (size_t j = 0; j < 4; ++j) {
    const MovingObstacle& m = w.moving[j];
    EXPECT_TRUE(m.rotating);
    EXPECT_FLOAT_EQ(m.hx, 0.15f);
    EXPECT_FLOAT_EQ(m.hy, 0.15f);
    EXPECT_FLOAT_EQ(w.moving_hx[j], 0.15f);
    EXPECT_GE(w.moving_r[j], std::hypot(0.15, 0.15) - 1e-6) << "bounding radius";
    for (double t : {0.0, 0.7, 3.0, 20.0}) {
      EXPECT_LT(tst::angle_diff(moving_angle(m, float(t), s), m.angle0 + 0.5 * t), 1e-4) << t;
      const Vec2 p = moving_position(m, float(t), s);
      EXPECT_NEAR(std::hypot(p.x, p.y), 0.6 * std::sqrt(2.0), 1e-5);
    }
  }
  // Cylinders keep no angle; loop obstacles keep their rotation.
  const Settings s4 = tst::settings_for("robotis_stage4", {});
  const World w4 = build_world(s4);
  EXPECT_FALSE(w4.moving_boxes);
  for (const MovingObstacle& m : w4.moving)
    EXPECT_FLOAT_EQ(moving_angle(m, 5.0f, s4), wrap_angle(m.angle0));
}

TEST(Worlds, EnvScansSeeMovingObstaclesWhereTheyAre) {
  // In every world with moving obstacles, the env's noise-free scan after each step equals
  // Box2D's ray casts on the static map plus the obstacles placed at the instance's time.
  for (const char* name : {"robotis_stage3", "robotis_stage3_boxes", "robotis_stage4"}) {
    auto env = tst::make_env(
        name, {"run.n_envs=3", "sensor.noise=0", "sensor.n_rays=36", "sensor.fov_deg=360"});
    const World& w = env->world();
    const Settings& s = env->settings();
    const Lidar& lidar = env->lidar();
    int compared = 0;
    for (int k = 0; k < tst::scaled(40, 15); ++k) {
      CounterRng rng(stream_key(31, uint64_t(k)));
      std::vector<float> a(6);
      for (float& v : a) v = rng.uniform(0.0f, 1.0f);
      env->step(a);
      const BatchState& st = env->state();
      for (int i = 0; i < 3; ++i) {
        Map m = w.map;
        for (size_t j = 0; j < w.moving.size(); ++j) {
          const MovingObstacle& mo = w.moving[j];
          const Vec2 p = moving_position(mo, st.time[i], s);
          ASSERT_NEAR(st.moving_x[size_t(i) * w.moving.size() + j], p.x, 1e-5) << name;
          ASSERT_NEAR(st.moving_y[size_t(i) * w.moving.size() + j], p.y, 1e-5) << name;
          if (mo.hx > 0.0f)
            m.add_box({p.x, p.y, mo.hx, mo.hy, moving_angle(mo, st.time[i], s)});
          else
            m.add_circle({p.x, p.y, mo.r});
        }
        const Box2DScene b2(m);
        const float ox = st.x[i] + s.sensor.offset_x * st.cos_yaw[i];
        const float oy = st.y[i] + s.sensor.offset_x * st.sin_yaw[i];
        for (int r = 0; r < lidar.n_rays(); ++r) {
          const double ang = double(st.yaw[i]) + lidar.ray_angle(r);
          const float dx = float(std::cos(ang)), dy = float(std::sin(ang));
          const float d = b2.ray_cast_shapes(ox, oy, dx, dy, 100.0f);
          if (std::fabs(d - s.sensor.range_max) < 1e-3f) continue;
          const double e = 1e-4;
          const float dp = b2.ray_cast_shapes(ox, oy, float(std::cos(ang + e)),
                                              float(std::sin(ang + e)), 100.0f);
          const float dm = b2.ray_cast_shapes(ox, oy, float(std::cos(ang - e)),
                                              float(std::sin(ang - e)), 100.0f);
          if (std::fabs(dp - d) > 1e-2f || std::fabs(dm - d) > 1e-2f) continue;  // grazing
          const double want =
              d > s.sensor.range_max
                  ? s.sensor.no_return
                  : std::clamp(double(d), double(s.sensor.range_min), double(s.sensor.range_max));
          ++compared;
          ASSERT_NEAR(st.ranges_of(i)[r], want, 2e-4)
              << name << " step " << k << " env " << i << " ray " << r;
        }
      }
    }
    EXPECT_GT(compared, 3 * 36 * tst::scaled(40, 15) * 9 / 10) << name;
  }
}

// The rooms the LiDAR's exit test (Map::enclosure) replaces four wall tests in.
TEST(Worlds, RoomsAreFoundWithTheirInnerFaces) {
  const std::pair<const char*, float> rooms[] = {
      {"tb3_8x8_simple", 3.95f}, {"tb3_8x8_complex", 3.9f}, {"tb3_4x4_simple", 1.95f},
      {"tb3_4x4_complex", 1.95f}, {"robotis_stage1", 1.85f}, {"robotis_stage2", 1.85f},
      {"robotis_stage3", 1.85f}, {"robotis_stage4", 2.35f}};
  for (const auto& [name, inner] : rooms) {
    const World w = world_of(name);
    const Map::Enclosure* e = w.map.enclosure();
    ASSERT_NE(e, nullptr) << name;
    EXPECT_NEAR(e->x0, -inner, 1e-5) << name;
    EXPECT_NEAR(e->x1, inner, 1e-5) << name;
    EXPECT_NEAR(e->y0, -inner, 1e-5) << name;
    EXPECT_NEAR(e->y1, inner, 1e-5) << name;
    EXPECT_EQ(w.map.inner_aabbs().size() + 4, w.map.aabbs().size()) << name;
  }
}
