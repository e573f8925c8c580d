// The b2DynamicTree broad-phase must not change any result, and moving boxes must be cast and
// collided like static ones.
#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <vector>

#include "core/box2d_bridge.hpp"
#include "core/collision.hpp"
#include "core/lidar.hpp"
#include "core/parallel.hpp"
#include "core/rng.hpp"
#include "envs/pipeline.hpp"  // tile_rows
#include "test_helpers.hpp"

namespace {

using namespace batchnav;

Map big_scene(uint64_t seed, int n) {
  tst::Rng g(seed);
  Map m = tst::random_scene(g, n, 20.0);
  return m;
}

TEST(Broadphase, LidarDistancesIdenticalWithAndWithoutTree) {
  Map with = big_scene(41, 300), without = with;
  with.finalize(Map::Broadphase::kOn);
  without.finalize(Map::Broadphase::kOff);
  ASSERT_NE(with.broadphase(), nullptr);
  ASSERT_EQ(without.broadphase(), nullptr);
  LidarSpec spec;
  spec.n_rays = 360;
  spec.fov_deg = 360;
  const Lidar lidar(spec);
  tst::Rng g(7);
  alignas(64) float a[kMaxRays], b[kMaxRays];
  const int scans = tst::scaled(400, 60);
  for (int k = 0; k < scans; ++k) {
    const float x = float(g.u(-21, 21)), y = float(g.u(-21, 21)), yaw = float(g.u(-3.14, 3.14));
    lidar.cast(with, {}, x, y, std::cos(yaw), std::sin(yaw), a);
    lidar.cast(without, {}, x, y, std::cos(yaw), std::sin(yaw), b);
    for (int r = 0; r < spec.n_rays; ++r) ASSERT_EQ(a[r], b[r]) << "scan " << k << " ray " << r;
  }
}

TEST(Broadphase, TreeQueryFindsEveryOverlappingCollider) {
  const Map m = big_scene(43, 200);
  std::vector<Aabb> boxes;
  std::vector<int> tags;
  for (size_t i = 0; i < m.aabbs().size(); ++i)
    boxes.push_back(m.aabbs()[i]), tags.push_back(int(i));
  const Box2DTree tree(boxes, tags);
  tst::Rng g(9);
  std::vector<int> got;
  for (int k = 0; k < 200; ++k) {
    const float x = float(g.u(-20, 20)), y = float(g.u(-20, 20)), h = float(g.u(0.1, 4));
    const Aabb q{x - h, y - h, x + h, y + h};
    tree.query(q, got);
    for (size_t i = 0; i < boxes.size(); ++i) {
      const Aabb& b = boxes[i];
      const bool overlap =
          b.min_x <= q.max_x && b.max_x >= q.min_x && b.min_y <= q.max_y && b.max_y >= q.min_y;
      const bool found = std::find(got.begin(), got.end(), int(i)) != got.end();
      if (overlap) {
        EXPECT_TRUE(found) << "box " << i << " missed by the tree";
      }
    }
  }
}

TEST(Broadphase, ContactsIdenticalWithAndWithoutTree) {
  Map with = big_scene(47, 300), without = with;
  with.finalize(Map::Broadphase::kOn);
  without.finalize(Map::Broadphase::kOff);
  tst::Rng g(3);
  int hits = 0;
  for (int k = 0; k < 20000; ++k) {
    const float x = float(g.u(-21, 21)), y = float(g.u(-21, 21));
    const bool a = circle_hits_map(with, x, y, 0.105f), b = circle_hits_map(without, x, y, 0.105f);
    ASSERT_EQ(a, b) << "at " << x << ", " << y;
    hits += a;
  }
  EXPECT_GT(hits, 100);  // the scene is dense enough for the test to mean something
}

TEST(Broadphase, EnvStateHashIdenticalWithAndWithoutTree) {
  auto run = [](const char* mode) {
    auto env =
        tst::make_env("bench_sparse400", {"run.n_envs=64", std::string("map.broadphase=") + mode});
    std::vector<float> a(64 * 2);
    for (int t = 0; t < tst::scaled(300, 40); ++t) {
      CounterRng r(stream_key(5, uint64_t(t)));
      for (size_t k = 0; k < a.size(); k += 2) a[k] = r.uniform(), a[k + 1] = r.uniform(-1, 1);
      env->step(a);
    }
    return env->state().hash();
  };
  EXPECT_EQ(run("on"), run("off"));
  EXPECT_NE(tst::make_env("bench_sparse400", {"run.n_envs=1"})->world().map.broadphase(), nullptr)
      << "auto builds the tree on a 50 x 50 m map";
}

TEST(MovingBoxes, LidarMatchesBruteForceReference) {
  // Three moving boxes and one moving circle around a scene of static colliders.
  tst::Rng g(21);
  const Map m = tst::random_scene(g, 12, 3.0);
  std::vector<float> cx = {1.0f, -1.5f, 0.3f, 2.0f}, cy = {0.5f, 1.0f, -2.0f, -1.0f};
  std::vector<float> r = {0.3f, 0.4f, 0.5f, 0.25f}, ang = {0.3f, -1.2f, 2.5f, 0.0f};
  std::vector<float> hx = {0.2f, 0.35f, 0.1f, 0.0f}, hy = {0.1f, 0.15f, 0.45f, 0.0f};
  MovingSpan moving{cx.data(), cy.data(), r.data(), 4, ang.data(), hx.data(), hy.data()};
  LidarSpec spec;
  spec.n_rays = 90;
  spec.fov_deg = 360;
  spec.range_max = 8.0f;
  const Lidar lidar(spec);
  alignas(64) float dist[kMaxRays];
  int checked = 0, hit_moving = 0;
  for (int k = 0; k < 300; ++k) {
    double x, y;
    if (!tst::sample_free_point(g, m, 3.5, 0.01, x, y)) continue;
    bool inside = false;
    for (int j = 0; j < 4; ++j)
      inside |= squared_distance_to_moving(moving, j, float(x), float(y)) < 1e-4f;
    if (inside) continue;
    const float yaw = float(g.u(-3, 3));
    lidar.cast(m, moving, float(x), float(y), std::cos(yaw), std::sin(yaw), dist);
    const Map empty;
    for (int q = 0; q < spec.n_rays; ++q) {
      const double a = double(yaw) + double(lidar.ray_angle(q));
      const double ref =
          cast_ray_reference(m, moving, x, y, std::cos(a), std::sin(a), spec.range_max);
      const double mv =
          cast_ray_reference(empty, moving, x, y, std::cos(a), std::sin(a), spec.range_max);
      if (std::isfinite(ref) && std::fabs(ref - spec.range_max) < 1e-3) continue;
      if (std::isinf(ref)) {
        EXPECT_TRUE(!(dist[q] <= spec.range_max)) << "ray " << q;
      } else {
        EXPECT_NEAR(dist[q], ref, 1e-4) << "scan " << k << " ray " << q;
        hit_moving += mv == ref;
      }
      ++checked;
    }
  }
  EXPECT_GT(checked, 10000);
  EXPECT_GT(hit_moving, 200);  // many rays end on a moving obstacle
}

TEST(MovingBoxes, ContactMatchesBox2DOverlap) {
  std::vector<float> cx = {0.4f}, cy = {-0.2f}, r = {0.0f}, ang = {0.7f}, hx = {0.3f}, hy = {0.12f};
  MovingSpan moving{cx.data(), cy.data(), r.data(), 1, ang.data(), hx.data(), hy.data()};
  Map as_static;
  as_static.add_box({0.4f, -0.2f, 0.3f, 0.12f, 0.7f});
  const Box2DScene b2(as_static);
  tst::Rng g(2);
  for (int k = 0; k < 20000; ++k) {
    const float x = float(g.u(-1, 2)), y = float(g.u(-1.5, 1.2));
    const double d = tst::dist_box(x, y, as_static.boxes()[0]);
    if (std::fabs(d - 0.105) < 1e-4) continue;
    EXPECT_EQ(circle_hits_moving(moving, x, y, 0.105f), b2.circle_overlaps(x, y, 0.105f))
        << x << ", " << y;
  }
}

TEST(MovingBoxes, Stage3BoxesRotateWithTheGroup) {
  auto env = tst::make_env("robotis_stage3_boxes", {"run.n_envs=2", "sensor.noise=0"});
  const BatchState& st = env->state();
  ASSERT_EQ(st.n_moving, 4);
  for (int t = 0; t < 10; ++t) tst::step_all(*env, 0.0f, 0.0f);  // stand still for 2 s
  // After t = 2 s at 0.5 rad/s, each box has turned 1 rad about the origin and about itself.
  const double turn = 1.0;
  const double x0 = -0.6, y0 = -0.6;  // first obstacle's start
  EXPECT_NEAR(st.moving_x[0], x0 * std::cos(turn) - y0 * std::sin(turn), 1e-5);
  EXPECT_NEAR(st.moving_y[0], x0 * std::sin(turn) + y0 * std::cos(turn), 1e-5);
  EXPECT_NEAR(st.moving_a[0], turn, 1e-5);
}

}  // namespace

namespace {

using namespace batchnav;

// The ray-major kernel (16 robots per call, one per lane) must give every robot exactly the
// distances cast() gives it alone: on random box/segment/circle scenes and on box-only ones
// (the kernel has a variant for each), any ray count, full and short calls.
TEST(LidarRayMajor, CastBitIdenticalToSingleCasts) {
  // Scenes: 0 random mixed shapes, 1 a room with boxes, 2 a room with boxes and circles (the
  // kernel's box-only variant must not be taken there).
  for (int scene : {0, 1, 2})
    for (int n_rays : {10, 30, 7, 45, 360, 1}) {
      tst::Rng g(100 + uint64_t(n_rays) + 1000 * uint64_t(scene));
      Map m;
      if (scene > 0) {
        // A room whose inner faces are at +-3.2 (sampled points beyond it are outside the
        // room: the kernel's fallback from the exit test) with boxes inside.
        for (float sgn : {-1.0f, 1.0f}) {
          m.add_box({3.25f * sgn, 0.0f, 0.05f, 3.3f, 0.0f});
          m.add_box({0.0f, 3.25f * sgn, 3.3f, 0.05f, 0.0f});
        }
        for (int k = 0; k < 12; ++k) {
          const double x = g.u(-3, 3), y = g.u(-3, 3);
          m.add_box({float(x), float(y), float(g.u(0.05, 0.5)), float(g.u(0.05, 0.5)), 0.0f});
        }
        for (int k = 0; k < (scene == 2 ? 4 : 0); ++k)
          m.add_circle({float(g.u(-3, 3)), float(g.u(-3, 3)), float(g.u(0.05, 0.4))});
        m.finalize(Map::Broadphase::kOff);
        ASSERT_NE(m.enclosure(), nullptr);
      } else {
        m = tst::random_scene(g, 20, 3.0);
      }
      LidarSpec spec;
      spec.n_rays = n_rays;
      spec.fov_deg = n_rays == 360 ? 360.0f : 180.0f;
      const Lidar lidar(spec);
      ASSERT_TRUE(lidar.casts_rays(m, {}));
      std::vector<float> ox(16), oy(16), c(16), s(16), lanes(size_t(16) * n_rays);
      alignas(64) float one[kMaxRays];
      for (int trial = 0; trial < 24; ++trial) {
        const int count = trial % 3 == 2 ? 1 + int(g.below(15)) : 16;
        for (int k = 0; k < count; ++k) {
          double x, y;
          ASSERT_TRUE(tst::sample_free_point(g, m, 3.5, 0.01, x, y));
          float yaw = float(g.u(-3.14, 3.14));
          if (g.below(8) == 0) yaw = float(g.below(4)) * 1.5707964f;  // along an axis
          ox[k] = float(x), oy[k] = float(y), c[k] = std::cos(yaw), s[k] = std::sin(yaw);
        }
        for (int k = count; k < 16; ++k)  // a short group is padded with its last robot
          ox[k] = ox[count - 1], oy[k] = oy[count - 1], c[k] = c[count - 1], s[k] = s[count - 1];
        lidar.cast_ray_major(m, ox.data(), oy.data(), c.data(), s.data(), lanes.data());
        for (int k = 0; k < 16; ++k) {
          const int robot = std::min(k, count - 1);
          lidar.cast(m, {}, ox[robot], oy[robot], c[robot], s[robot], one);
          for (int r = 0; r < n_rays; ++r) {
            const float a = lanes[size_t(16) * r + k], b = one[r];
            ASSERT_EQ(std::bit_cast<uint32_t>(a), std::bit_cast<uint32_t>(b))  // -0 != +0 here
                << "scene " << scene << ", " << n_rays << " rays, lane " << k << " ray " << r
                << ": " << a << " vs " << b;
          }
        }
      }
    }
}

// An exact zero keeps its sign as cast() gives it: a sensor inside a box, on a segment, with a
// rotated box (whose hits cast() folds in before the segments).
TEST(LidarRayMajor, ExactZeroDistancesHaveCastsSign) {
  Map m;
  m.add_box({2.0f, 2.0f, 0.3f, 0.3f, 0.0f});
  m.add_box({0.0f, 0.0f, 0.5f, 0.5f, 0.3f});  // rotated, around the sensor
  m.add_segment({-1.0f, 0.0f, 1.0f, 0.0f});
  m.finalize(Map::Broadphase::kOff);
  LidarSpec spec;
  const Lidar lidar(spec);
  ASSERT_TRUE(lidar.casts_rays(m, {}));
  std::vector<float> ox(16, 0.0f), oy(16, 0.0f), c(16, 1.0f), s(16, 0.0f), lanes(16 * 10);
  alignas(64) float one[kMaxRays];
  lidar.cast_ray_major(m, ox.data(), oy.data(), c.data(), s.data(), lanes.data());
  lidar.cast(m, {}, 0.0f, 0.0f, 1.0f, 0.0f, one);
  int zeros = 0;
  for (int r = 0; r < 10; ++r) {
    zeros += one[r] == 0.0f;
    EXPECT_EQ(std::bit_cast<uint32_t>(lanes[size_t(16) * r]), std::bit_cast<uint32_t>(one[r]))
        << "ray " << r << ": " << lanes[size_t(16) * r] << " vs " << one[r];
  }
  EXPECT_EQ(zeros, 10);  // inside the rotated box: every ray hits at 0
}

TEST(LidarRayMajor, ReadingsBitIdenticalToSingleReadings) {
  for (float noise : {0.0f, 0.01f})
    for (int pool : {1, 3})
      for (int n_rays : {10 * pool, 30, 7 * pool}) {
        LidarSpec spec;
        spec.n_rays = n_rays;
        spec.pool = pool;
        spec.noise_sigma = noise;
        const Lidar lidar(spec);
        const int n_read = lidar.n_readings();
        tst::Rng g(uint64_t(n_rays) * 3 + (noise > 0) + 10 * uint64_t(pool));
        std::vector<float> lanes(size_t(16) * n_rays), out(size_t(16) * n_read);
        for (float& d : lanes) {
          const double u = g.u(0, 1);
          d = u < 0.2    ? std::numeric_limits<float>::infinity()
              : u < 0.25 ? 0.05f
                         : float(g.u(0.1, 3.6));
        }
        std::vector<uint32_t> words(16);
        for (auto& w : words) w = uint32_t(g.u(0, 4e9));
        lidar.readings_ray_major(lanes.data(), words.data(), out.data());
        alignas(64) float dist[kMaxRays], one[kMaxRays];
        for (int k = 0; k < 16; ++k) {
          for (int r = 0; r < n_rays; ++r) dist[r] = lanes[size_t(16) * r + k];
          lidar.to_readings_padded(dist, words[k], one);
          for (int j = 0; j < n_read; ++j)
            ASSERT_EQ(out[size_t(16) * j + k], one[j])
                << n_rays << " rays, pool " << pool << ", robot " << k << " reading " << j;
        }
      }
}

// transpose_to_rows against the definition, for column counts below, at and above a tile and
// short blocks; nothing outside the rows' first ncols floats is written.
TEST(LidarRayMajor, TransposeToRowsMatchesItsDefinition) {
  for (int ncols : {1, 10, 16, 17, 36, 48})
    for (int count : {16, 5, 1})
      for (size_t stride : {size_t(ncols), size_t((ncols + 15) / 16 * 16 + 3)}) {
        std::vector<float> cols(size_t(16) * ncols);
        for (size_t k = 0; k < cols.size(); ++k) cols[k] = float(k);
        std::vector<float> rows(16 * stride + 8, -1.0f);
        transpose_to_rows(cols.data(), ncols, count, rows.data(), stride);
        for (int g = 0; g < 16; ++g)
          for (size_t k = 0; k < stride; ++k) {
            const float want = g < count && int(k) < ncols ? cols[16 * k + size_t(g)] : -1.0f;
            ASSERT_EQ(rows[size_t(g) * stride + k], want)
                << ncols << " cols, " << count << " rows, stride " << stride << ": row " << g
                << " col " << k;
          }
      }
}

TEST(LidarRayMajor, TileRowsSplitsReadingsAndObservation) {
  for (int od : {16, 14})
    for (int count : {16, 3}) {
      std::vector<float> cols(256);
      for (int k = 0; k < 256; ++k) cols[k] = float(k) + 0.5f;
      std::vector<float> ranges(16 * 16 + 4, -1.0f), obs(size_t(16) * od + 4, -1.0f);
      tile_rows(cols.data(), 10, 3.5f, 0.25f, od, count, ranges.data(), obs.data());
      for (int g = 0; g < 16; ++g) {
        for (int k = 0; k < 16; ++k)
          ASSERT_EQ(ranges[16 * g + k], g >= count ? -1.0f
                                        : k < 10   ? cols[16 * k + g]
                                                   : 3.5f)
              << od << " " << count << " row " << g << " col " << k;
        for (int k = 0; k < od; ++k)
          ASSERT_EQ(obs[size_t(od) * g + k], g >= count ? -1.0f
                                             : k < 10   ? cols[16 * k + g] * 0.25f
                                                        : cols[16 * k + g])
              << od << " " << count << " row " << g << " obs " << k;
      }
      EXPECT_EQ(obs[size_t(16) * od], -1.0f);  // nothing past the last row
    }
}

TEST(LidarRayMajor, NotUsedWhereItDoesNotApply) {
  LidarSpec spec;
  spec.n_rays = 10;
  const Lidar l(spec);
  Map big = big_scene(5, 100);
  big.finalize(Map::Broadphase::kOn);
  EXPECT_FALSE(l.casts_rays(big, {}));  // broad-phase maps cull per robot
  Map many = big_scene(5, 100);
  many.finalize(Map::Broadphase::kOff);
  EXPECT_FALSE(l.casts_rays(many, {}));  // many colliders: per robot, culled by range
  std::vector<float> mx = {0}, my = {0}, mr = {0.1f};
  Map small;
  small.add_box({0, 0, 1, 1, 0});
  small.finalize(Map::Broadphase::kOff);
  EXPECT_FALSE(l.casts_rays(small, MovingSpan{mx.data(), my.data(), mr.data(), 1}));
  EXPECT_TRUE(l.casts_rays(small, {}));
}

}  // namespace
