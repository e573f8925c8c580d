// core/lidar.hpp: ray casting against Box2D's exact shape ray casts and the double scalar
// reference; readings (noise, range limits, no-return value, pooling); ray angles.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>
#include <vector>

#include "core/aligned.hpp"
#include "core/box2d_bridge.hpp"
#include "core/lidar.hpp"
#include "test_helpers.hpp"

using namespace batchnav;
using tst::kPiD;

namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

LidarSpec full_circle(int n_rays, float range_max) {
  LidarSpec s;
  s.n_rays = n_rays;
  s.fov_deg = 360.0f;
  s.range_max = range_max;
  s.noise_sigma = 0.0f;
  return s;
}

// World direction of ray k of a lidar at heading (c, s), as Lidar::cast builds it.
void ray_dir(const Lidar& l, int k, float c, float s, float& dx, float& dy) {
  const float rc = float(std::cos(double(l.ray_angle(k)))),
              rs = float(std::sin(double(l.ray_angle(k))));
  dx = c * rc - s * rs;
  dy = s * rc + c * rs;
}

// Box2D's distance along the ray (dx, dy) turned by e radians (grazing-ray detection).
float cast_turned(const Box2DScene& b2, float ox, float oy, float dx, float dy, double e) {
  return b2.ray_cast_shapes(ox, oy, float(dx * std::cos(e) - dy * std::sin(e)),
                            float(dx * std::sin(e) + dy * std::cos(e)), 100.0f);
}

// Two distances agree to 1 cm (both infinite counts as agreeing).
bool close(double a, double b) {
  return (std::isinf(a) && std::isinf(b)) || std::fabs(a - b) < 1e-2;
}

struct CastStats {
  int compared = 0, hits = 0, misses = 0, skipped = 0;
};

}  // namespace

// --------------------------------------------------------------------------------------------
// Agreement with Box2D (b2Shape::RayCast of every shape, the exact oracle).

TEST(LidarVsBox2D, RandomScenesAgreeWithin1e4) {
  tst::Rng g(stream_key(0x11da, 1));
  const float rmax = 3.5f;
  const Lidar lidar(full_circle(16, rmax));
  Column<float> dist(size_t(lidar.padded()), 0.0f);
  CastStats st;
  const int n_scenes = 50, origins_per_scene = 15;  // 50 * 15 * 16 = 12,000 rays
  for (int scene = 0; scene < n_scenes; ++scene) {
    const Map map =
        tst::random_scene(g, 6 + g.below(34));  // both sides of the LiDAR's cull threshold
    const Box2DScene b2(map);
    for (int o = 0; o < origins_per_scene; ++o) {
      double oxd, oyd;
      if (!tst::sample_free_point(g, map, 4.5, 1e-3, oxd, oyd)) continue;
      const float ox = float(oxd), oy = float(oyd);
      const double h = g.u(-kPiD, kPiD);
      const float c = float(std::cos(h)), s = float(std::sin(h));
      lidar.cast(map, {}, ox, oy, c, s, dist.data());
      for (int k = 0; k < lidar.n_rays(); ++k) {
        float dx, dy;
        ray_dir(lidar, k, c, s, dx, dy);
        // True distance far beyond the range, and along two slightly rotated rays: a ray
        // grazing a silhouette (the distance jumps) is ill-conditioned for any implementation.
        const float truth = b2.ray_cast_shapes(ox, oy, dx, dy, 100.0f);
        const double e = 2e-5;
        const float tp = cast_turned(b2, ox, oy, dx, dy, e);
        const float tm = cast_turned(b2, ox, oy, dx, dy, -e);
        const bool grazing = !(close(tp, truth) && close(tm, truth));
        if (grazing || std::fabs(truth - rmax) < 1e-3f) {
          ++st.skipped;
          continue;
        }
        const float ref = b2.ray_cast_shapes(ox, oy, dx, dy, rmax);
        ++st.compared;
        if (truth > rmax) {
          ++st.misses;
          ASSERT_TRUE(std::isinf(ref)) << "Box2D within range_max disagrees with itself";
          // Nothing within range: no finite distance inside the range (the strict +inf
          // contract is LidarContract.NoHitWithinRangeIsInfinite).
          ASSERT_TRUE(std::isinf(dist[k]) || dist[k] > rmax)
              << "scene " << scene << " ray " << k << " from (" << ox << ", " << oy << ") dir ("
              << dx << ", " << dy << "): lidar " << dist[k] << ", Box2D none within " << rmax;
        } else {
          ++st.hits;
          ASSERT_NEAR(dist[k], ref, 1e-4) << "scene " << scene << " ray " << k << " from (" << ox
                                          << ", " << oy << ") dir (" << dx << ", " << dy << ")";
        }
      }
    }
  }
  std::printf("[ stats    ] %d rays compared (%d hits, %d misses), %d skipped\n", st.compared,
              st.hits, st.misses, st.skipped);
  EXPECT_GE(st.compared, 10000);
  EXPECT_LT(st.skipped, st.compared / 50) << "too many grazing rays skipped";
  EXPECT_GT(st.hits, 3000);
  EXPECT_GT(st.misses, 500);
}

TEST(LidarVsBox2D, WorldRayCastAgreesWithShapeRayCast) {
  // The b2World baseline of the benchmarks must be the same oracle.
  tst::Rng g(stream_key(0x11da, 2));
  for (int scene = 0; scene < 10; ++scene) {
    const Map map = tst::random_scene(g, 8);
    const Box2DScene b2(map);
    for (int i = 0; i < 200; ++i) {
      double ox, oy;
      if (!tst::sample_free_point(g, map, 4.5, 1e-3, ox, oy)) continue;
      const double a = g.u(-kPiD, kPiD);
      const float dx = float(std::cos(a)), dy = float(std::sin(a));
      const float s = b2.ray_cast_shapes(float(ox), float(oy), dx, dy, 3.5f);
      const float w = b2.ray_cast_world(float(ox), float(oy), dx, dy, 3.5f);
      if (std::isinf(s)) {
        EXPECT_TRUE(std::isinf(w));
      } else {
        EXPECT_NEAR(w, s, 1e-4);
      }
    }
  }
}

TEST(LidarContract, NoHitWithinRangeIsInfinite) {
  // lidar.hpp: "Distance along each ray to the first collider surface (+inf where none within
  // range_max)". Colliders whose nearest point is within range but whose surface along the ray
  // (ray 2 of 16, at 45 degrees) lies beyond it.
  const Lidar lidar(full_circle(16, 3.5f));
  ASSERT_NEAR(lidar.ray_angle(2), kPiD / 4, 1e-6);
  Column<float> dist(size_t(lidar.padded()), 0.0f);
  const struct {
    const char* what;
    Map map;
  } cases[] = {
      {"aabb",
       [] {
         Map m;
         m.add_box({3.3f, 1.5f, 0.7f, 2.5f, 0.0f});
         return m;
       }()},
      {"rotated box",
       [] {
         Map m;
         m.add_box({3.3f, 1.5f, 0.7f, 2.5f, 0.01f});
         return m;
       }()},
      {"segment",
       [] {
         Map m;
         m.add_segment({2.6f, -1.0f, 2.6f, 4.0f});
         return m;
       }()},
      {"circle",
       [] {
         Map m;
         m.add_circle({3.6f, 2.6f, 1.0f});
         return m;
       }()},
  };
  const double r = std::sqrt(0.5);
  for (const auto& c : cases) {
    lidar.cast(c.map, {}, 0.0f, 0.0f, 1.0f, 0.0f, dist.data());
    const double ref = cast_ray_reference(c.map, {}, 0, 0, r, r, 3.5);
    const double far = cast_ray_reference(c.map, {}, 0, 0, r, r, 100.0);
    ASSERT_TRUE(std::isinf(ref)) << c.what;
    ASSERT_GT(far, 3.55) << c.what;
    ASSERT_LT(far, 3.8) << c.what;
    ASSERT_LT(std::sqrt(c.map.squared_distance_to_nearest(0, 0)), 3.5) << c.what;
    EXPECT_TRUE(std::isinf(dist[2])) << c.what << ": the 45 degree ray hits at " << far
                                     << " > range_max 3.5, but cast reports " << dist[2];
  }
}

// --------------------------------------------------------------------------------------------
// Agreement with the double-precision scalar reference, moving circles included.

TEST(LidarVsReference, RandomScenesAndMovingCircles) {
  tst::Rng g(stream_key(0x11da, 3));
  const float rmax = 3.5f;
  const Lidar lidar(full_circle(16, rmax));
  Column<float> dist(size_t(lidar.padded()), 0.0f);
  int compared = 0, hits = 0;
  for (int scene = 0; scene < 50; ++scene) {
    const Map map = tst::random_scene(g, 4 + g.below(12));
    const Box2DScene b2(map);
    // Moving circles, kept off the origins below.
    std::vector<float> mx, my, mr;
    for (int j = 0; j < 3; ++j) {
      mx.push_back(float(g.u(-4, 4)));
      my.push_back(float(g.u(-4, 4)));
      mr.push_back(float(g.u(0.1, 0.5)));
    }
    const MovingSpan moving{mx.data(), my.data(), mr.data(), 3};
    for (int o = 0; o < 15; ++o) {
      double oxd, oyd;
      if (!tst::sample_free_point(g, map, 4.5, 1e-3, oxd, oyd)) continue;
      bool inside = false;
      for (int j = 0; j < 3; ++j) inside |= tst::dist_circle(oxd, oyd, mx[j], my[j], mr[j]) < 1e-3;
      if (inside) continue;
      const float ox = float(oxd), oy = float(oyd);
      const double h = g.u(-kPiD, kPiD);
      const float c = float(std::cos(h)), s = float(std::sin(h));
      lidar.cast(map, moving, ox, oy, c, s, dist.data());
      for (int k = 0; k < lidar.n_rays(); ++k) {
        float dx, dy;
        ray_dir(lidar, k, c, s, dx, dy);
        const double far = cast_ray_reference(map, moving, ox, oy, dx, dy, 100.0);
        const double e = 2e-5;
        const double fp =
            cast_ray_reference(map, moving, ox, oy, dx * std::cos(e) - dy * std::sin(e),
                               dx * std::sin(e) + dy * std::cos(e), 100.0);
        const double fm =
            cast_ray_reference(map, moving, ox, oy, dx * std::cos(e) + dy * std::sin(e),
                               -dx * std::sin(e) + dy * std::cos(e), 100.0);
        if (!(close(fp, far) && close(fm, far)) || std::fabs(far - rmax) < 1e-3) continue;
        ++compared;
        const double ref = cast_ray_reference(map, moving, ox, oy, dx, dy, rmax);
        if (far > rmax) {
          ASSERT_TRUE(std::isinf(ref));
          ASSERT_TRUE(std::isinf(dist[k]) || dist[k] > rmax);
        } else {
          ++hits;
          ASSERT_NEAR(dist[k], ref, 1e-4) << "scene " << scene << " ray " << k;
          // The reference agrees with Box2D on the static part of the scene.
          const float b = b2.ray_cast_shapes(ox, oy, dx, dy, rmax);
          if (std::isfinite(b) && b < ref - 1e-4)
            ADD_FAILURE() << "cast_ray_reference " << ref << " misses a Box2D hit at " << b;
          if (!std::isfinite(b) || std::fabs(b - ref) > 1e-4) {
            // The nearer hit must then be a moving circle.
            const double static_only = cast_ray_reference(map, {}, ox, oy, dx, dy, rmax);
            if (std::isfinite(b)) {
              ASSERT_NEAR(static_only, b, 1e-4);
            } else {
              ASSERT_TRUE(std::isinf(static_only));
            }
          }
        }
      }
    }
  }
  EXPECT_GE(compared, 10000);
  EXPECT_GT(hits, 3000);
}

TEST(LidarVsReference, SimdMatchesScalarFor10_30_360Rays) {
  struct Cfg {
    int n_rays;
    float fov;
  };
  const Cfg cfgs[] = {{10, 180.0f}, {30, 180.0f}, {360, 360.0f}, {1, 180.0f}, {17, 270.0f}};
  tst::Rng g(stream_key(0x11da, 4));
  for (const Cfg& cfg : cfgs) {
    LidarSpec spec;
    spec.n_rays = cfg.n_rays;
    spec.fov_deg = cfg.fov;
    spec.range_max = 3.5f;
    spec.noise_sigma = 0.0f;
    const Lidar lidar(spec);
    ASSERT_EQ(lidar.padded() % 16, 0);
    ASSERT_GE(lidar.padded(), cfg.n_rays);
    ASSERT_LT(lidar.padded(), cfg.n_rays + 16);
    // Exactly padded() floats on the heap: ASan catches any write past the end.
    Column<float> dist(size_t(lidar.padded()), -1.0f);
    int compared = 0;
    for (int scene = 0; scene < 12; ++scene) {
      const Map map = tst::random_scene(g, 6 + g.below(10));
      std::vector<float> mx{float(g.u(-3, 3)), float(g.u(-3, 3))},
          my{float(g.u(-3, 3)), float(g.u(-3, 3))}, mr{0.15f, 0.3f};
      const MovingSpan moving{mx.data(), my.data(), mr.data(), 2};
      for (int o = 0; o < 10; ++o) {
        double oxd, oyd;
        if (!tst::sample_free_point(g, map, 4.0, 1e-3, oxd, oyd)) continue;
        if (tst::dist_circle(oxd, oyd, mx[0], my[0], mr[0]) < 1e-3 ||
            tst::dist_circle(oxd, oyd, mx[1], my[1], mr[1]) < 1e-3)
          continue;
        const float ox = float(oxd), oy = float(oyd);
        const double h = g.u(-kPiD, kPiD);
        const float c = float(std::cos(h)), s = float(std::sin(h));
        lidar.cast(map, moving, ox, oy, c, s, dist.data());
        for (int k = 0; k < cfg.n_rays; ++k) {
          float dx, dy;
          ray_dir(lidar, k, c, s, dx, dy);
          const double far = cast_ray_reference(map, moving, ox, oy, dx, dy, 100.0);
          if (std::fabs(far - 3.5) < 1e-3) continue;
          const double e = 2e-5;
          const double fp =
              cast_ray_reference(map, moving, ox, oy, dx * std::cos(e) - dy * std::sin(e),
                                 dx * std::sin(e) + dy * std::cos(e), 100.0);
          if (!close(fp, far)) continue;
          ++compared;
          if (far > 3.5) {
            ASSERT_TRUE(std::isinf(dist[k]) || dist[k] > 3.5f) << cfg.n_rays << " rays, ray " << k;
          } else {
            ASSERT_NEAR(dist[k], far, 1e-4)
                << cfg.n_rays << " rays, ray " << k << " scene " << scene;
          }
        }
      }
    }
    EXPECT_GT(compared, cfg.n_rays * 50) << cfg.n_rays;
  }
}

TEST(LidarCast, HandComputedDistances) {
  LidarSpec spec = full_circle(4, 10.0f);  // rays at 0, 90, 180, 270 degrees
  const Lidar lidar(spec);
  Column<float> dist(size_t(lidar.padded()), 0.0f);
  Map m;
  m.add_box({3.0f, 0.0f, 0.5f, 0.5f, 0.0f});              // face at x = 2.5
  m.add_circle({0.0f, 4.0f, 1.0f});                       // surface at y = 3
  m.add_segment({-1.5f, -5.0f, -1.5f, 5.0f});             // x = -1.5
  m.add_box({0.0f, -2.0f, 0.5f, 0.5f, float(kPiD / 4)});  // diamond, top corner at y = -2 + 0.707
  lidar.cast(m, {}, 0.0f, 0.0f, 1.0f, 0.0f, dist.data());
  EXPECT_NEAR(dist[0], 2.5, 1e-5);
  EXPECT_NEAR(dist[1], 3.0, 1e-5);
  EXPECT_NEAR(dist[2], 1.5, 1e-5);
  EXPECT_NEAR(dist[3], 2.0 - std::sqrt(0.5), 1e-5);
  // Heading 90 degrees rotates every ray by a quarter turn.
  lidar.cast(m, {}, 0.0f, 0.0f, 0.0f, 1.0f, dist.data());
  EXPECT_NEAR(dist[0], 3.0, 1e-5);
  EXPECT_NEAR(dist[1], 1.5, 1e-5);
  EXPECT_NEAR(dist[2], 2.0 - std::sqrt(0.5), 1e-5);
  EXPECT_NEAR(dist[3], 2.5, 1e-5);
  // A moving circle in front of the box wins.
  const float cx[] = {1.0f}, cy[] = {0.0f}, cr[] = {0.25f};
  lidar.cast(m, {cx, cy, cr, 1}, 0.0f, 0.0f, 1.0f, 0.0f, dist.data());
  EXPECT_NEAR(dist[0], 0.75, 1e-5);
  // Empty map: nothing is hit.
  Map empty;
  lidar.cast(empty, {}, 0.0f, 0.0f, 1.0f, 0.0f, dist.data());
  for (int k = 0; k < 4; ++k) EXPECT_TRUE(std::isinf(dist[k])) << k;
  // Behind the sensor does not count.
  Map behind;
  behind.add_circle({-3.0f, 0.0f, 0.5f});
  LidarSpec one;
  one.n_rays = 1;
  one.noise_sigma = 0.0f;
  const Lidar front(one);
  Column<float> d1(size_t(front.padded()), 0.0f);
  front.cast(behind, {}, 0.0f, 0.0f, 1.0f, 0.0f, d1.data());
  EXPECT_TRUE(std::isinf(d1[0]));
}

TEST(LidarCast, RaysAxisParallelToFaces) {
  // Rays exactly parallel to box faces and along the TB3 walls (zero direction components).
  const Lidar lidar(full_circle(8, 3.5f));
  Column<float> dist(size_t(lidar.padded()), 0.0f);
  Map m;
  m.add_box({0.0f, 1.5f, 2.0f, 0.05f, 0.0f});  // y in [1.45, 1.55]
  m.add_box({0.0f, -1.5f, 2.0f, 0.05f, 0.0f});
  m.add_box({1.5f, 0.0f, 0.05f, 2.0f, 0.0f});
  m.add_box({-1.5f, 0.0f, 0.05f, 2.0f, 0.0f});
  const float ox = 0.25f, oy = -0.5f;
  lidar.cast(m, {}, ox, oy, 1.0f, 0.0f, dist.data());
  for (int k = 0; k < 8; ++k) {
    const double a = double(lidar.ray_angle(k));
    const double want = tst::room_ray(ox, oy, a, 1.45);
    if (want > 3.5) {
      EXPECT_TRUE(std::isinf(dist[k]) || dist[k] > 3.5f) << k;
    } else {
      EXPECT_NEAR(dist[k], want, 1e-5) << "ray " << k << " at " << a;
    }
  }
}

// --------------------------------------------------------------------------------------------
// Ray angles.

TEST(LidarAngles, TenRaysOver180Degrees) {
  LidarSpec s;  // defaults: 10 rays, 180 degrees
  const Lidar l(s);
  ASSERT_EQ(l.n_rays(), 10);
  for (int k = 0; k < 10; ++k)
    EXPECT_NEAR(l.ray_angle(k), (-90.0 + 20.0 * k) * kPiD / 180.0, 1e-6) << k;
}

TEST(LidarAngles, ThreeSixtyRaysAreWholeDegrees) {
  LidarSpec s;
  s.n_rays = 360;
  s.fov_deg = 360.0f;
  const Lidar l(s);
  for (int k = 0; k < 360; ++k) EXPECT_NEAR(l.ray_angle(k), k * kPiD / 180.0, 1e-6) << k;
}

TEST(LidarAngles, ThirtyRaysOver180AndSingleRay) {
  LidarSpec s;
  s.n_rays = 30;
  const Lidar l(s);
  for (int k = 0; k < 30; ++k)
    EXPECT_NEAR(l.ray_angle(k), (-90.0 + 180.0 * k / 29.0) * kPiD / 180.0, 1e-6);
  s.n_rays = 1;
  const Lidar one(s);
  EXPECT_NEAR(one.ray_angle(0), 0.0, 1e-7);  // straight ahead
}

TEST(LidarSpecCheck, BadSpecsThrow) {
  auto bad = [](auto edit) {
    LidarSpec s;
    edit(s);
    EXPECT_THROW(Lidar{s}, std::invalid_argument);
  };
  bad([](LidarSpec& s) { s.n_rays = 0; });
  bad([](LidarSpec& s) { s.n_rays = kMaxRays + 1; });
  bad([](LidarSpec& s) { s.pool = 3; });  // 10 % 3 != 0
  bad([](LidarSpec& s) { s.pool = 0; });
  bad([](LidarSpec& s) { s.fov_deg = 0.0f; });
  bad([](LidarSpec& s) { s.fov_deg = 400.0f; });
  bad([](LidarSpec& s) { s.range_min = 4.0f; });
  bad([](LidarSpec& s) { s.noise_sigma = -0.1f; });
  bad([](LidarSpec& s) { s.noise_sigma = std::numeric_limits<float>::quiet_NaN(); });
  bad([](LidarSpec& s) { s.no_return = kInf; });
  LidarSpec ok;
  ok.n_rays = kMaxRays;
  ok.fov_deg = 360.0f;
  EXPECT_NO_THROW(Lidar{ok});
}

// --------------------------------------------------------------------------------------------
// Readings.

TEST(LidarReadings, NoReturnMinRangeAndExactWithoutNoise) {
  LidarSpec s;
  s.n_rays = 10;
  s.noise_sigma = 0.0f;
  s.range_min = 0.12f;
  s.range_max = 3.5f;
  s.no_return = 1.8f;  // distinct from range_max (LILI)
  const Lidar l(s);
  Column<float> dist(size_t(l.padded()), kInf);
  const float in[10] = {kInf, 0.05f, 0.0f, 0.12f, 1.2345f, 3.5f, 3.5001f, 100.0f, 2.0f, 0.119f};
  const float want[10] = {1.8f, 0.12f, 0.12f, 0.12f, 1.2345f, 3.5f, 1.8f, 1.8f, 2.0f, 0.12f};
  for (int k = 0; k < 10; ++k) dist[k] = in[k];
  std::vector<float> out(10, -1.0f);
  l.to_readings(dist.data(), 12345u, out.data());
  for (int k = 0; k < 10; ++k) EXPECT_EQ(out[k], want[k]) << "ray " << k << " dist " << in[k];
  // The noise word does not matter without noise.
  std::vector<float> out2(10, -1.0f);
  l.to_readings(dist.data(), 999u, out2.data());
  EXPECT_EQ(out, out2);
}

TEST(LidarReadings, NoiseHasMeanZeroAndSigma) {
  LidarSpec s;
  s.n_rays = 10;
  s.noise_sigma = 0.01f;
  const Lidar l(s);
  Column<float> dist(size_t(l.padded()), 0.0f);
  for (int k = 0; k < 10; ++k) dist[k] = 1.0f + 0.2f * k;  // all well inside [0.12, 3.5]
  const int scans = tst::scaled(40000, 10000);
  double sum = 0, sum2 = 0, max_abs = 0;
  std::vector<float> out(10);
  std::vector<double> per_ray_sum(10, 0.0);
  int changed = 0;
  for (int i = 0; i < scans; ++i) {
    const uint32_t word = uint32_t(mix64(stream_key(77, uint64_t(i))));
    l.to_readings(dist.data(), word, out.data());
    for (int k = 0; k < 10; ++k) {
      const double e = double(out[k]) - double(dist[k]);
      sum += e;
      sum2 += e * e;
      per_ray_sum[k] += e;
      max_abs = std::max(max_abs, std::fabs(e));
      changed += out[k] != dist[k];
    }
  }
  const double n = 10.0 * scans;
  const double mean = sum / n, sd = std::sqrt(sum2 / n - mean * mean);
  EXPECT_NEAR(mean, 0.0, 2e-4);   // 0.01 / sqrt(1e5) = 3e-5 standard error
  EXPECT_NEAR(sd, 0.01, 0.0003);  // within 3 %
  EXPECT_LE(max_abs, 0.0348);     // the generator's +-3.46 sigma bound
  EXPECT_GT(max_abs, 0.025);
  for (int k = 0; k < 10; ++k) EXPECT_NEAR(per_ray_sum[k] / scans, 0.0, 5e-4) << "ray " << k;
  EXPECT_GT(changed, int(n * 0.99));
  // Rays within a scan get different noise, and the same word repeats the same scan.
  std::vector<float> a(10), b(10);
  l.to_readings(dist.data(), 4242u, a.data());
  l.to_readings(dist.data(), 4242u, b.data());
  EXPECT_EQ(a, b);
  l.to_readings(dist.data(), 4243u, b.data());
  EXPECT_NE(a, b);
}

TEST(LidarReadings, NoisyReadingsStayWithinLimits) {
  LidarSpec s;
  s.n_rays = 10;
  s.noise_sigma = 0.05f;
  s.no_return = 3.5f;
  const Lidar l(s);
  Column<float> dist(size_t(l.padded()), 0.0f);
  const float in[10] = {0.10f, 0.12f, 0.13f, 3.49f, 3.5f, kInf, 3.6f, 1.0f, 0.0f, 2.0f};
  for (int k = 0; k < 10; ++k) dist[k] = in[k];
  std::vector<float> out(10);
  for (int i = 0; i < 2000; ++i) {
    l.to_readings(dist.data(), uint32_t(mix64(uint64_t(i))), out.data());
    for (int k = 0; k < 10; ++k) {
      ASSERT_GE(out[k], 0.12f) << k;
      ASSERT_LE(out[k], 3.5f) << k;
    }
    ASSERT_EQ(out[5], 3.5f);  // no return stays exact
    ASSERT_EQ(out[6], 3.5f);  // beyond range is no return
  }
}

TEST(LidarReadings, PoolingTakesGroupMinimum) {
  LidarSpec s;
  s.n_rays = 30;
  s.pool = 3;
  s.noise_sigma = 0.0f;
  s.no_return = 3.5f;
  const Lidar l(s);
  ASSERT_EQ(l.n_readings(), 10);
  Column<float> dist(size_t(l.padded()), 0.0f);
  tst::Rng g(stream_key(0x9001, 1));
  for (int rep = 0; rep < 200; ++rep) {
    for (int k = 0; k < 30; ++k) {
      const int kind = g.below(6);
      dist[k] = kind == 0 ? kInf : kind == 1 ? float(g.u(0.0, 0.12)) : float(g.u(0.12, 4.0));
    }
    std::vector<float> out(10, -1.0f);
    l.to_readings(dist.data(), 1u, out.data());
    for (int j = 0; j < 10; ++j) {
      float want = 1e30f;
      for (int q = 0; q < 3; ++q) {
        const float d = dist[3 * j + q];
        const float r = d > 3.5f ? 3.5f : std::max(d, 0.12f);
        want = std::min(want, r);
      }
      ASSERT_EQ(out[j], want) << "group " << j;
    }
  }
  // By hand.
  const float in[30] = {1, 2, 3, kInf, kInf, kInf, 0.5f, kInf, 0.7f, 0.01f, 2, 3};
  for (int k = 0; k < 30; ++k) dist[k] = k < 12 ? in[k] : 2.5f;
  std::vector<float> out(10);
  l.to_readings(dist.data(), 1u, out.data());
  EXPECT_EQ(out[0], 1.0f);
  EXPECT_EQ(out[1], 3.5f);
  EXPECT_EQ(out[2], 0.5f);
  EXPECT_EQ(out[3], 0.12f);
  for (int j = 4; j < 10; ++j) EXPECT_EQ(out[j], 2.5f);
  // Pool of 6 over 360 rays gives 60 readings (the June 2022 reference variant).
  LidarSpec s6;
  s6.n_rays = 360;
  s6.fov_deg = 360.0f;
  s6.pool = 6;
  EXPECT_EQ(Lidar(s6).n_readings(), 60);
}

// --------------------------------------------------------------------------------------------
// The broad-phase path (Map::finalize builds a b2DynamicTree) and moving boxes.

TEST(LidarVsBox2D, BroadphaseTreeAgrees) {
  tst::Rng g(stream_key(0x11da, 5));
  const float rmax = 3.5f;
  const Lidar lidar(full_circle(32, rmax));
  Column<float> on(size_t(lidar.padded())), off(size_t(lidar.padded()));
  int compared = 0;
  for (int scene = 0; scene < 12; ++scene) {
    // Small scenes with the tree forced on, and large ones (> kBroadphaseAbove) where kAuto
    // builds it.
    const bool large = scene % 2 == 1;
    Map tree_map = tst::random_scene(g, large ? 150 : 12, large ? 10.0 : 4.0);
    Map flat = tree_map;
    tree_map.finalize(large ? Map::Broadphase::kAuto : Map::Broadphase::kOn);
    flat.finalize(Map::Broadphase::kOff);
    ASSERT_NE(tree_map.broadphase(), nullptr);
    ASSERT_EQ(flat.broadphase(), nullptr);
    const Box2DScene b2(tree_map);
    for (int o = 0; o < 40; ++o) {
      double oxd, oyd;
      if (!tst::sample_free_point(g, tree_map, large ? 10.0 : 4.5, 1e-3, oxd, oyd)) continue;
      const float ox = float(oxd), oy = float(oyd);
      const double h = g.u(-kPiD, kPiD);
      const float c = float(std::cos(h)), s = float(std::sin(h));
      lidar.cast(tree_map, {}, ox, oy, c, s, on.data());
      lidar.cast(flat, {}, ox, oy, c, s, off.data());
      for (int k = 0; k < lidar.n_rays(); ++k) {
        float dx, dy;
        ray_dir(lidar, k, c, s, dx, dy);
        const float truth = b2.ray_cast_shapes(ox, oy, dx, dy, 100.0f);
        if (std::fabs(truth - rmax) < 1e-3f) continue;
        ++compared;
        if (truth > rmax) {
          ASSERT_TRUE(std::isinf(on[k]) || on[k] > rmax) << "tree: scene " << scene << " ray " << k;
        } else {
          ASSERT_NEAR(on[k], truth, 1e-4) << "tree: scene " << scene << " ray " << k;
          ASSERT_NEAR(off[k], truth, 1e-4) << "flat: scene " << scene << " ray " << k;
        }
      }
    }
  }
  EXPECT_GT(compared, 10000);
}

TEST(LidarVsBox2D, MovingBoxesAndCircles) {
  // Moving obstacles given through MovingSpan (boxes where hx > 0, circles otherwise) hit like
  // the same shapes added to the map as static colliders.
  tst::Rng g(stream_key(0x11da, 6));
  const float rmax = 3.5f;
  const Lidar lidar(full_circle(16, rmax));
  Column<float> dist(size_t(lidar.padded()));
  int compared = 0, hits = 0;
  for (int scene = 0; scene < 40; ++scene) {
    const Map base = tst::random_scene(g, 4);
    Map combined = base;
    std::vector<float> mx, my, mr, ma, mhx, mhy;
    for (int j = 0; j < 5; ++j) {
      const float cx = float(g.u(-3, 3)), cy = float(g.u(-3, 3));
      mx.push_back(cx);
      my.push_back(cy);
      if (j % 2 == 0) {  // a box
        const float hx = float(g.u(0.05, 0.4)), hy = float(g.u(0.05, 0.4)),
                    a = float(g.u(-4.0, 4.0));
        mhx.push_back(hx);
        mhy.push_back(hy);
        ma.push_back(a);
        mr.push_back(std::hypot(hx, hy));
        combined.add_box({cx, cy, hx, hy, a});
      } else {
        const float r = float(g.u(0.05, 0.4));
        mhx.push_back(0.0f);
        mhy.push_back(0.0f);
        ma.push_back(0.0f);
        mr.push_back(r);
        combined.add_circle({cx, cy, r});
      }
    }
    MovingSpan moving{mx.data(), my.data(), mr.data(), 5};
    moving.angle = ma.data();
    moving.hx = mhx.data();
    moving.hy = mhy.data();
    const Box2DScene b2(combined);
    for (int o = 0; o < 20; ++o) {
      double oxd, oyd;
      if (!tst::sample_free_point(g, combined, 4.0, 1e-3, oxd, oyd)) continue;
      const float ox = float(oxd), oy = float(oyd);
      const double h = g.u(-kPiD, kPiD);
      const float c = float(std::cos(h)), s = float(std::sin(h));
      lidar.cast(base, moving, ox, oy, c, s, dist.data());
      for (int k = 0; k < lidar.n_rays(); ++k) {
        float dx, dy;
        ray_dir(lidar, k, c, s, dx, dy);
        const float truth = b2.ray_cast_shapes(ox, oy, dx, dy, 100.0f);
        const double e = 2e-5;
        const float tp = cast_turned(b2, ox, oy, dx, dy, e);
        if (!close(tp, truth) || std::fabs(truth - rmax) < 1e-3f) continue;
        ++compared;
        if (truth > rmax) {
          ASSERT_TRUE(std::isinf(dist[k]) || dist[k] > rmax) << "scene " << scene << " ray " << k;
        } else {
          ++hits;
          ASSERT_NEAR(dist[k], truth, 1e-4) << "scene " << scene << " ray " << k;
          // The scalar reference sees the moving boxes too.
          ASSERT_NEAR(cast_ray_reference(base, moving, ox, oy, dx, dy, rmax), truth, 1e-4);
        }
      }
    }
  }
  EXPECT_GT(compared, 10000);
  EXPECT_GT(hits, 2000);
}

// --------------------------------------------------------------------------------------------
// The room's walls as one exit test (Map::enclosure): the same bits as the four slab tests.

TEST(LidarRoom, ExitTestBitIdenticalToTheWallsSlabTests) {
  tst::Rng g(stream_key(0x4f0f, 1));
  int inside = 0, outside = 0, on_walls = 0, agree = 0;
  for (int scene = 0; scene < 40; ++scene) {
    const float x0 = float(g.u(-4, -1)), x1 = float(g.u(1, 4)), y0 = float(g.u(-4, -1)),
                y1 = float(g.u(1, 4)), t = float(g.u(0.01, 0.3)), over = float(g.u(0, 0.5));
    Map flat;  // the same colliders, finalized (room found) or not
    const float cx = 0.5f * (x0 + x1), cy = 0.5f * (y0 + y1);
    const float hx = 0.5f * (x1 - x0) + over, hy = 0.5f * (y1 - y0) + over;
    const Box walls[4] = {{x0 - 0.5f * t, cy, 0.5f * t, hy},
                          {x1 + 0.5f * t, cy, 0.5f * t, hy},
                          {cx, y0 - 0.5f * t, hx, 0.5f * t},
                          {cx, y1 + 0.5f * t, hx, 0.5f * t}};
    const Map inner = tst::random_scene(g, int(g.below(8)), 2.0);
    for (const Box& b : inner.boxes()) flat.add_box(b);
    for (const Box& w : walls) flat.add_box(w);  // after the others: any order is found
    for (const Segment& s : inner.segments()) flat.add_segment(s);
    for (const Circle& c : inner.circles()) flat.add_circle(c);
    Map room = flat;
    room.finalize(Map::Broadphase::kOff);
    ASSERT_NE(room.enclosure(), nullptr) << scene;
    ASSERT_NEAR(room.enclosure()->x0, x0, 1e-5);  // the walls' faces, rounded
    ASSERT_EQ(flat.enclosure(), nullptr);
    const Box2DScene b2(room);
    for (int n_rays : {10, 30, 360, 17}) {
      LidarSpec spec;
      spec.n_rays = n_rays;
      spec.fov_deg = n_rays == 360 ? 360.0f : 180.0f;
      spec.range_max = 8.0f;  // long enough to reach the walls from anywhere in the room
      const Lidar lidar(spec);
      alignas(64) float a[kMaxRays], b[kMaxRays];
      const int G = 16;  // robots per trial: one ray-major call
      std::vector<float> ga(size_t(G) * n_rays), gb(size_t(G) * n_rays);
      std::vector<float> ox(G), oy(G), c(G), s(G);
      std::vector<bool> special(static_cast<size_t>(G));
      for (int trial = 0; trial < 8; ++trial) {
        for (int k = 0; k < G; ++k) {
          // Mostly inside the room; now and then just outside it (the test must fall back).
          const bool out = g.below(10) == 0;
          ox[k] = out ? x1 + float(g.u(0, 0.4)) : float(g.u(x0, x1));
          oy[k] = float(g.u(y0, y1));
          special[k] = false;
          if (g.below(8) == 0) {  // one float step inside an edge
            special[k] = true;
            const Map::Enclosure& e = *room.enclosure();
            ox[k] = g.below(2) ? std::nextafter(e.x0, 0.0f) : std::nextafter(e.x1, 0.0f);
          }
          const float yaw = float(g.u(-kPiD, kPiD));
          c[k] = std::cos(yaw), s[k] = std::sin(yaw);
          if (g.below(6) == 0) {  // exactly along an axis: a reciprocal of +-1e20
            special[k] = true;
            const int q = int(g.below(4));
            c[k] = q == 0 ? 1.0f : q == 2 ? -1.0f : 0.0f;
            s[k] = q == 1 ? 1.0f : q == 3 ? -1.0f : 0.0f;
          }
          (room.enclosure()->contains(ox[k], oy[k]) ? inside : outside) += 1;
        }
        for (int k = 0; k < G; ++k) {
          lidar.cast(room, {}, ox[k], oy[k], c[k], s[k], a);
          lidar.cast(flat, {}, ox[k], oy[k], c[k], s[k], b);
          for (int r = 0; r < n_rays; ++r) {
            ASSERT_TRUE(a[r] == b[r] || (std::isinf(a[r]) && std::isinf(b[r])))
                << n_rays << " rays, scene " << scene << " ray " << r << ": " << a[r] << " vs "
                << b[r];
            // And against Box2D where the ray ends on a wall (the path the room replaces).
            float dx, dy;
            ray_dir(lidar, r, c[k], s[k], dx, dy);
            // (Box2D is compared away from the boundary and off the axes; the bit identity
            // above covers those cases.)
            if (special[k] || !room.enclosure()->contains(ox[k], oy[k]) || !std::isfinite(a[r]))
              continue;
            const float hx_ = ox[k] + a[r] * dx, hy_ = oy[k] + a[r] * dy;
            if (std::fabs(hx_ - x0) > 1e-3f && std::fabs(hx_ - x1) > 1e-3f &&
                std::fabs(hy_ - y0) > 1e-3f && std::fabs(hy_ - y1) > 1e-3f)
              continue;
            ++on_walls;
            agree += std::fabs(b2.ray_cast_shapes(ox[k], oy[k], dx, dy, 100.0f) - a[r]) < 1e-4f;
          }
        }
        if (lidar.casts_rays(room, {}) && lidar.casts_rays(flat, {})) {
          lidar.cast_ray_major(room, ox.data(), oy.data(), c.data(), s.data(), ga.data());
          lidar.cast_ray_major(flat, ox.data(), oy.data(), c.data(), s.data(), gb.data());
          for (int l = 0; l < G * n_rays; ++l)
            ASSERT_TRUE(ga[l] == gb[l] || (std::isinf(ga[l]) && std::isinf(gb[l])))
                << n_rays << " rays, ray-major lane " << l << ": " << ga[l] << " vs " << gb[l];
        }
      }
    }
  }
  EXPECT_GT(inside, 1000);
  EXPECT_GT(outside, 50);
  // Rays that end on the room's walls, against Box2D (a grazing corner may differ).
  EXPECT_GT(on_walls, 10000);
  EXPECT_GE(agree, on_walls - on_walls / 1000) << on_walls;
}
