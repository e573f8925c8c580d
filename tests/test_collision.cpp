// core/collision.hpp: the robot disc against the map (b2TestOverlap is the oracle) and against
// moving circles.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "core/box2d_bridge.hpp"
#include "core/collision.hpp"
#include "envs/settings.hpp"
#include "envs/worlds.hpp"
#include "test_helpers.hpp"

using namespace batchnav;

TEST(CollisionVsBox2D, RandomScenesAndPositions) {
  tst::Rng g(stream_key(0xc011, 1));
  int compared = 0, overlaps = 0, skipped = 0;
  for (int scene = 0; scene < 40; ++scene) {
    const Map map = tst::random_scene(g, 4 + g.below(12));
    const Box2DScene b2(map);
    for (int i = 0; i < 200; ++i) {
      const float x = float(g.u(-4.8, 4.8)), y = float(g.u(-4.8, 4.8));
      const float r = float(g.u(0.02, 0.5));
      const double d = tst::map_distance(map, x, y);
      if (std::fabs(d - r) < 1e-4) {  // within 1e-4 of touching: ill-conditioned
        ++skipped;
        continue;
      }
      const bool want_double = d < r;
      const bool want_b2 = b2.circle_overlaps(x, y, r);
      const bool got = circle_hits_map(map, x, y, r);
      ++compared;
      overlaps += want_b2;
      ASSERT_EQ(want_b2, want_double)
          << "Box2D vs double reference at (" << x << ", " << y << ") r " << r;
      ASSERT_EQ(got, want_b2) << "scene " << scene << " at (" << x << ", " << y << ") r " << r
                              << ", distance to nearest solid " << d;
    }
  }
  EXPECT_GE(compared, 7000);
  EXPECT_GT(overlaps, 1000);
  EXPECT_LT(overlaps, compared - 1000);
  EXPECT_LT(skipped, 100);
}

TEST(CollisionVsBox2D, NearTouchingBands) {
  // Positions concentrated 1e-4 .. 1e-2 from touching, on both sides, for each collider kind.
  tst::Rng g(stream_key(0xc011, 2));
  Map map;
  map.add_box({0.0f, 0.0f, 1.0f, 0.3f, 0.0f});
  map.add_box({3.0f, 0.0f, 0.4f, 0.8f, 0.7f});
  map.add_segment({-3.0f, -1.0f, -2.0f, 1.5f});
  map.add_circle({0.0f, 3.0f, 0.5f});
  const Box2DScene b2(map);
  int compared = 0;
  for (int i = 0; i < 20000 && compared < 5000; ++i) {
    const float x = float(g.u(-4.5, 4.5)), y = float(g.u(-2.5, 4.5));
    const double d = tst::map_distance(map, x, y);
    const double off = g.u(1e-4, 1e-2) * (g.below(2) ? 1 : -1);
    const double rd = d + off;
    if (rd <= 0.01) continue;
    const float r = float(rd);
    if (std::fabs(d - r) < 1e-4) continue;
    ++compared;
    ASSERT_EQ(circle_hits_map(map, x, y, r), b2.circle_overlaps(x, y, r))
        << "at (" << x << ", " << y << ") r " << r << " distance " << d;
    ASSERT_EQ(circle_hits_map(map, x, y, r), d < r);
  }
  EXPECT_GE(compared, 5000);
}

TEST(Collision, TouchingIsNotOverlap) {
  Map map;
  map.add_box({1.5f, 0.0f, 0.5f, 1.0f, 0.0f});  // face at x = 1
  map.add_circle({-2.0f, 0.0f, 0.5f});
  // Exactly touching (exact in float): no overlap.
  EXPECT_FALSE(circle_hits_map(map, 0.5f, 0.0f, 0.5f));
  EXPECT_FALSE(circle_hits_map(map, -1.0f, 0.0f, 0.5f));
  // Just overlapping.
  EXPECT_TRUE(circle_hits_map(map, 0.5f, 0.0f, 0.5001f));
  EXPECT_TRUE(circle_hits_map(map, -1.0f, 0.0f, 0.5001f));
  // Centre inside the solid.
  EXPECT_TRUE(circle_hits_map(map, 1.5f, 0.5f, 0.01f));
  EXPECT_TRUE(circle_hits_map(map, -2.0f, 0.1f, 0.01f));
  // Near a box corner the disc test is round: (0.9, 1.1) is 0.1414 from the corner (1, 1).
  EXPECT_FALSE(circle_hits_map(map, 0.9f, 1.1f, 0.14f));
  EXPECT_TRUE(circle_hits_map(map, 0.9f, 1.1f, 0.142f));
  Map empty;
  EXPECT_FALSE(circle_hits_map(empty, 0.0f, 0.0f, 100.0f));
}

TEST(Collision, MovingCircles) {
  tst::Rng g(stream_key(0xc011, 3));
  std::vector<float> cx, cy, cr;
  for (int j = 0; j < 5; ++j) {
    cx.push_back(float(g.u(-2, 2)));
    cy.push_back(float(g.u(-2, 2)));
    cr.push_back(float(g.u(0.1, 0.4)));
  }
  const MovingSpan span{cx.data(), cy.data(), cr.data(), 5};
  int compared = 0;
  for (int i = 0; i < 5000; ++i) {
    const float x = float(g.u(-3, 3)), y = float(g.u(-3, 3)), r = float(g.u(0.05, 0.3));
    double d = tst::kInfD;
    bool b2 = false;
    for (int j = 0; j < 5; ++j) {
      d = std::min(d, std::hypot(double(x) - cx[j], double(y) - cy[j]) - cr[j]);
      b2 |= Box2DScene::circle_overlaps_circle(x, y, r, cx[j], cy[j], cr[j]);
    }
    if (std::fabs(d - r) < 1e-4) continue;
    ++compared;
    ASSERT_EQ(circle_hits_moving(span, x, y, r), b2) << "at (" << x << ", " << y << ") r " << r;
    ASSERT_EQ(b2, d < r);
    const double want2 = std::pow(std::max(d, 0.0), 2);
    ASSERT_NEAR(squared_distance_to_nearest_moving(span, x, y), want2, 1e-5 * (1 + want2));
  }
  EXPECT_GT(compared, 4900);
  EXPECT_FALSE(circle_hits_moving({}, 0.0f, 0.0f, 1.0f));
  EXPECT_TRUE(std::isinf(squared_distance_to_nearest_moving({}, 0.0f, 0.0f)));
  // Inside a moving circle the squared distance is 0.
  EXPECT_EQ(squared_distance_to_nearest_moving(span, cx[0], cy[0]), 0.0f);
}

TEST(CollisionVsBox2D, BroadphaseTreeAgrees) {
  tst::Rng g(stream_key(0xc011, 4));
  int compared = 0, overlaps = 0;
  for (int scene = 0; scene < 6; ++scene) {
    const bool large = scene % 2 == 1;
    Map map = tst::random_scene(g, large ? 150 : 12, large ? 10.0 : 4.0);
    map.finalize(large ? Map::Broadphase::kAuto : Map::Broadphase::kOn);
    ASSERT_NE(map.broadphase(), nullptr);
    const Box2DScene b2(map);
    for (int i = 0; i < 1000; ++i) {
      const double lim = large ? 10.5 : 4.8;
      const float x = float(g.u(-lim, lim)), y = float(g.u(-lim, lim)), r = float(g.u(0.02, 0.5));
      const double d = tst::map_distance(map, x, y);
      if (std::fabs(d - r) < 1e-4) continue;
      ++compared;
      overlaps += d < r;
      ASSERT_EQ(circle_hits_map(map, x, y, r), b2.circle_overlaps(x, y, r))
          << "scene " << scene << " at (" << x << ", " << y << ") r " << r << " distance " << d;
    }
  }
  EXPECT_GT(compared, 5900);
  EXPECT_GT(overlaps, 500);
}

TEST(CollisionVsBox2D, MovingBoxes) {
  // circle_hits_moving with boxes against b2TestOverlap on the same boxes as static shapes.
  tst::Rng g(stream_key(0xc011, 5));
  int compared = 0, overlaps = 0;
  for (int scene = 0; scene < 30; ++scene) {
    std::vector<float> mx, my, mr, ma, mhx, mhy;
    Map as_static;
    for (int j = 0; j < 4; ++j) {
      mx.push_back(float(g.u(-2, 2)));
      my.push_back(float(g.u(-2, 2)));
      const bool box = j % 2 == 0;
      const float hx = box ? float(g.u(0.05, 0.5)) : 0.0f, hy = box ? float(g.u(0.05, 0.5)) : 0.0f;
      const float r = box ? std::hypot(hx, hy) : float(g.u(0.05, 0.4));
      const float a = box ? float(g.u(-7.0, 7.0)) : 0.0f;  // beyond [-pi, pi) too
      mhx.push_back(hx);
      mhy.push_back(hy);
      mr.push_back(r);
      ma.push_back(a);
      if (box)
        as_static.add_box({mx[j], my[j], hx, hy, a});
      else
        as_static.add_circle({mx[j], my[j], r});
    }
    MovingSpan span{mx.data(), my.data(), mr.data(), 4};
    span.angle = ma.data();
    span.hx = mhx.data();
    span.hy = mhy.data();
    const Box2DScene b2(as_static);
    for (int i = 0; i < 300; ++i) {
      const float x = float(g.u(-3, 3)), y = float(g.u(-3, 3)), r = float(g.u(0.02, 0.4));
      const double d = tst::map_distance(as_static, x, y);
      if (std::fabs(d - r) < 1e-4) continue;
      ++compared;
      overlaps += d < r;
      ASSERT_EQ(circle_hits_moving(span, x, y, r), b2.circle_overlaps(x, y, r))
          << "at (" << x << ", " << y << ") r " << r << " distance " << d;
      ASSERT_NEAR(std::sqrt(squared_distance_to_nearest_moving(span, x, y)), d, 1e-5);
    }
  }
  EXPECT_GT(compared, 8900);
  EXPECT_GT(overlaps, 500);
}

// circles_hit_map (many discs at once, the step's kernel) against circle_hits_map one disc at a
// time: the same answer for every disc, bit for bit. The TB3 rooms take the kernel's room
// shortcut (the walls as face distances); the points include centres on and beyond the walls
// (the fallback to the walls' boxes) and bands a few ulps either side of touching a wall.
TEST(CollisionBlock, SameAsOneDiscAtATime) {
  tst::Rng g(stream_key(0xc011, 9));
  std::vector<std::pair<std::string, Map>> maps;
  for (const char* w : {"tb3_8x8_complex", "tb3_4x4_complex", "robotis_stage2", "robotis_stage4",
                        "bench_dense64", "bench_sparse400"})
    maps.emplace_back(w, build_world(resolve_settings(w, "", {})).map);
  for (int k = 0; k < 4; ++k) {  // random colliders inside a room of four wall boxes
    Map m = tst::random_scene(g, 10, 2.5);
    m.add_box({-3.1f, 0.0f, 0.1f, 3.2f, 0.0f});
    m.add_box({3.1f, 0.0f, 0.1f, 3.2f, 0.0f});
    m.add_box({0.0f, -3.1f, 3.2f, 0.1f, 0.0f});
    m.add_box({0.0f, 3.1f, 3.2f, 0.1f, 0.0f});
    m.finalize();
    maps.emplace_back("random room " + std::to_string(k), m);
  }
  for (int k = 0; k < 3; ++k) {  // and without a room
    Map m = tst::random_scene(g, 12, 2.5);
    m.finalize();
    maps.emplace_back("random scene " + std::to_string(k), m);
  }
  {  // a small room at the origin: ulps there are small enough to meet r^2's rounding
    Map m;
    m.add_box({-0.05f, 0.2f, 0.05f, 0.3f, 0.0f});
    m.add_box({0.45f, 0.2f, 0.05f, 0.3f, 0.0f});
    m.add_box({0.2f, -0.05f, 0.3f, 0.05f, 0.0f});
    m.add_box({0.2f, 0.45f, 0.3f, 0.05f, 0.0f});
    m.finalize();
    maps.emplace_back("small room", m);
  }
  const float r = 0.105f;
  int rooms = 0;
  auto step = [](float v, int k) {  // k ulps up (k > 0) or down
    for (; k > 0; --k) v = std::nextafter(v, 1e9f);
    for (; k < 0; ++k) v = std::nextafter(v, -1e9f);
    return v;
  };
  for (const auto& [name, map] : maps) {
    const Aabb b = map.bounds();
    std::vector<float> x, y;
    for (int i = 0; i < 3000; ++i) {  // anywhere, the walls and beyond included
      x.push_back(float(g.u(b.min_x - 0.3, b.max_x + 0.3)));
      y.push_back(float(g.u(b.min_y - 0.3, b.max_y + 0.3)));
    }
    if (const Map::Enclosure* room = map.enclosure()) {
      ++rooms;
      // Centres r from each wall face, then 1 to 300 ulps nearer and farther.
      const float mx = 0.5f * (room->x0 + room->x1), my = 0.5f * (room->y0 + room->y1);
      for (int k = -300; k <= 300; ++k) {
        for (auto [px, py] : {std::pair{step(room->x0 + r, k), my},
                              {step(room->x1 - r, k), my},
                              {mx, step(room->y0 + r, k)},
                              {mx, step(room->y1 - r, k)},
                              {step(room->x0 + r, k), step(room->y0 + r, -k)}})
          x.push_back(px), y.push_back(py);
      }
      for (auto [px, py] : {std::pair{room->x0, room->y0}, {room->x1, 0.0f}, {0.0f, room->y1}})
        x.push_back(px), y.push_back(py);  // on the boundary: not strictly inside
    }
    // Points about r from every other collider, stepped in ulps across touching: circles
    // (along a random direction), segments (along the normal at a random point), boxes and
    // rotated boxes (out of a face and out of a corner).
    auto band = [&](double px, double py) {
      for (int k = -60; k <= 60; ++k) x.push_back(step(float(px), k)), y.push_back(float(py));
    };
    for (const Circle& c : map.circles())
      for (int q = 0; q < 3; ++q) {
        const double a = g.u(-tst::kPiD, tst::kPiD), d = double(c.r) + r;
        band(c.cx + d * std::cos(a), c.cy + d * std::sin(a));
      }
    for (const Segment& sg : map.segments())
      for (int q = 0; q < 3; ++q) {
        const double t = g.u(0.05, 0.95), ex = sg.x1 - sg.x0, ey = sg.y1 - sg.y0;
        const double len = std::hypot(ex, ey), side = q == 1 ? -1.0 : 1.0;
        band(sg.x0 + t * ex - side * ey / len * r, sg.y0 + t * ey + side * ex / len * r);
      }
    for (const auto& b : map.oriented_boxes()) {
      const double ux = b.ux, uy = b.uy, vx = -b.uy, vy = b.ux;
      band(b.cx + (b.hx + r) * ux, b.cy + (b.hx + r) * uy);  // out of the +u face
      band(b.cx + 0.3 * b.hx * ux - (b.hy + r) * vx,
           b.cy + 0.3 * b.hx * uy - (b.hy + r) * vy);  // out of the -v face
      const double k = r / std::sqrt(2.0);             // out of a corner, diagonally
      band(b.cx + b.hx * ux + b.hy * vx + k * (ux + vx),
           b.cy + b.hx * uy + b.hy * vy + k * (uy + vy));
    }
    for (const Aabb& b : map.enclosure() ? map.inner_aabbs() : map.aabbs()) {
      band(b.max_x + r, 0.5 * (b.min_y + b.max_y));
      band(0.5 * (b.min_x + b.max_x), b.min_y - r);
    }
    for (int m : {1, 7, 64, 100, int(x.size())}) {
      std::vector<uint8_t> got(size_t(m), 7);
      for (size_t s = 0; s + size_t(m) <= x.size(); s += size_t(m)) {
        circles_hit_map(map, x.data() + s, y.data() + s, m, r, got.data());
        for (int i = 0; i < m; ++i)
          ASSERT_EQ(bool(got[size_t(i)]), circle_hits_map(map, x[s + i], y[s + i], r))
              << name << ", block of " << m << ", disc at (" << x[s + i] << ", " << y[s + i] << ")";
        if (m == int(x.size())) {
          const int hits = int(std::count(got.begin(), got.end(), 1));
          EXPECT_GT(hits, 50) << name;
          EXPECT_LT(hits, m - 50) << name;
        }
      }
    }
  }
  EXPECT_GE(rooms, 7) << "the room shortcut must be exercised";
}
