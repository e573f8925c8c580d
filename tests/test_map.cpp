// core/map.hpp: collider storage, the AABB / oriented-box split, bounds and distances.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <set>
#include <stdexcept>
#include <vector>

#include "core/box2d_bridge.hpp"
#include "core/map.hpp"
#include "test_helpers.hpp"

using namespace batchnav;
using tst::kPiD;

TEST(Map, BoxesAtMultiplesOf90DegreesBecomeAabbs) {
  Map m;
  m.add_box({1.0f, 2.0f, 0.5f, 0.25f, 0.0f});
  m.add_box({-1.0f, 0.0f, 0.5f, 0.25f, float(kPiD / 2)});     // extents swap
  m.add_box({0.0f, -3.0f, 0.5f, 0.25f, float(kPiD)});         // no swap
  m.add_box({0.0f, 3.0f, 0.5f, 0.25f, float(-kPiD / 2)});     // swap
  m.add_box({0.0f, 0.0f, 0.5f, 0.25f, float(3 * kPiD / 2)});  // swap
  m.add_box({4.0f, 4.0f, 0.5f, 0.25f, 0.3f});                 // rotated
  ASSERT_EQ(m.boxes().size(), 6u);
  ASSERT_EQ(m.aabbs().size(), 5u);
  ASSERT_EQ(m.oriented_boxes().size(), 1u);
  EXPECT_EQ(m.n_colliders(), 6);
  const struct {
    double x0, y0, x1, y1;
  } want[] = {{0.5, 1.75, 1.5, 2.25},
              {-1.25, -0.5, -0.75, 0.5},
              {-0.5, -3.25, 0.5, -2.75},
              {-0.25, 2.5, 0.25, 3.5},
              {-0.25, -0.5, 0.25, 0.5}};
  for (int i = 0; i < 5; ++i) {
    const Aabb& a = m.aabbs()[i];
    EXPECT_NEAR(a.min_x, want[i].x0, 1e-6) << i;
    EXPECT_NEAR(a.min_y, want[i].y0, 1e-6) << i;
    EXPECT_NEAR(a.max_x, want[i].x1, 1e-6) << i;
    EXPECT_NEAR(a.max_y, want[i].y1, 1e-6) << i;
  }
  const Map::OrientedBox& o = m.oriented_boxes()[0];
  EXPECT_NEAR(o.ux, std::cos(0.3), 1e-6);
  EXPECT_NEAR(o.uy, std::sin(0.3), 1e-6);
  EXPECT_FLOAT_EQ(o.hx, 0.5f);
  EXPECT_FLOAT_EQ(o.hy, 0.25f);
  // Its bounds contain its four corners and are tight.
  const double c = std::cos(0.3), s = std::sin(0.3);
  const double ex = c * 0.5 + s * 0.25, ey = s * 0.5 + c * 0.25;
  EXPECT_NEAR(o.bounds.min_x, 4.0 - ex, 1e-6);
  EXPECT_NEAR(o.bounds.max_x, 4.0 + ex, 1e-6);
  EXPECT_NEAR(o.bounds.min_y, 4.0 - ey, 1e-6);
  EXPECT_NEAR(o.bounds.max_y, 4.0 + ey, 1e-6);
}

TEST(Map, BoundsCoverEveryCollider) {
  Map empty;
  const Aabb e = empty.bounds();
  EXPECT_EQ(e.min_x, 0.0f);
  EXPECT_EQ(e.max_x, 0.0f);
  EXPECT_EQ(e.min_y, 0.0f);
  EXPECT_EQ(e.max_y, 0.0f);
  EXPECT_TRUE(std::isinf(empty.squared_distance_to_nearest(1.0f, 1.0f)));

  Map m;
  m.add_segment({-5.0f, 1.0f, -4.0f, 2.0f});
  m.add_circle({3.0f, 3.0f, 0.5f});
  m.add_box({0.0f, -2.0f, 1.0f, 0.5f, 0.0f});
  const Aabb b = m.bounds();
  EXPECT_FLOAT_EQ(b.min_x, -5.0f);
  EXPECT_FLOAT_EQ(b.max_x, 3.5f);
  EXPECT_FLOAT_EQ(b.min_y, -2.5f);
  EXPECT_FLOAT_EQ(b.max_y, 3.5f);
  ASSERT_EQ(m.segment_bounds().size(), 1u);
  EXPECT_FLOAT_EQ(m.segment_bounds()[0].min_x, -5.0f);
  EXPECT_FLOAT_EQ(m.segment_bounds()[0].max_y, 2.0f);
}

TEST(Map, RejectsInvalidColliders) {
  Map m;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  EXPECT_THROW(m.add_box({nan, 0, 1, 1, 0}), std::invalid_argument);
  EXPECT_THROW(m.add_box({0, 0, 1, 1, inf}), std::invalid_argument);
  EXPECT_THROW(m.add_box({0, 0, 0, 1, 0}), std::invalid_argument);
  EXPECT_THROW(m.add_box({0, 0, 1, -1, 0}), std::invalid_argument);
  EXPECT_THROW(m.add_segment({0, 0, 0, 0}), std::invalid_argument);
  EXPECT_THROW(m.add_segment({0, 0, inf, 1}), std::invalid_argument);
  EXPECT_THROW(m.add_circle({0, 0, 0}), std::invalid_argument);
  EXPECT_THROW(m.add_circle({0, nan, 1}), std::invalid_argument);
  EXPECT_EQ(m.n_colliders(), 0);
}

TEST(Map, DistancesMatchDoubleReference) {
  tst::Rng g(stream_key(0x3a9, 1));
  for (int scene = 0; scene < 20; ++scene) {
    const Map m = tst::random_scene(g, 3 + g.below(10));
    for (int i = 0; i < 500; ++i) {
      const float px = float(g.u(-5, 5)), py = float(g.u(-5, 5));
      const double want = tst::map_distance(m, px, py);
      const double got = std::sqrt(double(m.squared_distance_to_nearest(px, py)));
      ASSERT_NEAR(got, want, 1e-5) << "scene " << scene << " at (" << px << ", " << py << ")";
    }
    // The per-collider functions.
    for (size_t k = 0; k < m.segments().size(); ++k)
      for (int i = 0; i < 50; ++i) {
        const float px = float(g.u(-5, 5)), py = float(g.u(-5, 5));
        ASSERT_NEAR(std::sqrt(squared_distance_point_segment(px, py, m.segments()[k])),
                    tst::dist_segment(px, py, m.segments()[k]), 1e-5);
      }
    for (const Circle& c : m.circles())
      for (int i = 0; i < 50; ++i) {
        const float px = float(g.u(-5, 5)), py = float(g.u(-5, 5));
        ASSERT_NEAR(std::sqrt(squared_distance_point_circle(px, py, c)),
                    tst::dist_circle(px, py, c.cx, c.cy, c.r), 1e-5);
      }
  }
  // Inside a solid the distance is 0.
  Map m;
  m.add_box({0, 0, 1, 1, 0.4f});
  m.add_circle({5, 5, 1});
  EXPECT_EQ(m.squared_distance_to_nearest(0.1f, 0.2f), 0.0f);
  EXPECT_EQ(m.squared_distance_to_nearest(5.3f, 4.8f), 0.0f);
  EXPECT_NEAR(m.squared_distance_to_nearest(5.0f, 7.0f), 1.0f, 1e-6);
}

TEST(Map, OrientedBoxDistanceByHand) {
  // A square of half size 1 rotated 45 degrees: its corner points along +x at x = sqrt(2).
  Map m;
  m.add_box({0, 0, 1, 1, float(kPiD / 4)});
  ASSERT_EQ(m.oriented_boxes().size(), 1u);
  const auto& b = m.oriented_boxes()[0];
  EXPECT_NEAR(std::sqrt(squared_distance_point_box(3.0f, 0.0f, b)), 3.0 - std::sqrt(2.0), 1e-5);
  // Perpendicular to a face: the face is at distance 1 from the centre along 45 degrees.
  EXPECT_NEAR(std::sqrt(squared_distance_point_box(2.0f, 2.0f, b)), std::sqrt(8.0) - 1.0, 1e-5);
  EXPECT_EQ(squared_distance_point_box(0.5f, 0.5f, b), 0.0f);
}

TEST(Map, FinalizeBuildsTheBroadphaseWhenAsked) {
  tst::Rng g(stream_key(0x3a9, 2));
  // Spread over 40 x 40 m: far larger than the (2 x 3.5 m)^2 a sensor sees.
  Map small = tst::random_scene(g, Map::kBroadphaseAbove, 20.0);
  small.finalize();
  EXPECT_EQ(small.broadphase(), nullptr) << "kAuto at the threshold: no tree";
  small.finalize(Map::Broadphase::kOn);
  EXPECT_NE(small.broadphase(), nullptr);
  small.add_circle({0, 0, 1});
  EXPECT_EQ(small.broadphase(), nullptr) << "adding a collider drops a stale tree";
  small.finalize();
  EXPECT_NE(small.broadphase(), nullptr) << "now above the threshold";
  small.finalize(Map::Broadphase::kOff);
  EXPECT_EQ(small.broadphase(), nullptr);
  // The same number of colliders packed into a small room: auto keeps it flat.
  tst::Rng h(stream_key(0x3a9, 4));
  Map packed = tst::random_scene(h, Map::kBroadphaseAbove + 10, 3.0);
  packed.finalize();
  EXPECT_EQ(packed.broadphase(), nullptr);
}

TEST(Map, BroadphaseQueriesFindEveryOverlap) {
  tst::Rng g(stream_key(0x3a9, 3));
  Map m = tst::random_scene(g, 200, 10.0);
  m.finalize(Map::Broadphase::kOn);
  ASSERT_NE(m.broadphase(), nullptr);
  const Box2DScene scene(m);
  // Bounding boxes by kind, in the tree's tag order (kind << kTagShift | index).
  auto bounds_of = [&](int tag) -> Aabb {
    const int kind = tag >> Map::kTagShift, k = tag & ((1 << Map::kTagShift) - 1);
    if (kind == 0) return m.aabbs().at(size_t(k));
    if (kind == 1) return m.oriented_boxes().at(size_t(k)).bounds;
    if (kind == 2) return m.segment_bounds().at(size_t(k));
    const Circle& c = m.circles().at(size_t(k));
    return {c.cx - c.r, c.cy - c.r, c.cx + c.r, c.cy + c.r};
  };
  auto overlap = [](const Aabb& a, const Aabb& b, float pad) {
    return a.min_x <= b.max_x + pad && b.min_x <= a.max_x + pad && a.min_y <= b.max_y + pad &&
           b.min_y <= a.max_y + pad;
  };
  std::vector<int> all_tags;
  for (size_t k = 0; k < m.aabbs().size(); ++k) all_tags.push_back(int(k));
  for (size_t k = 0; k < m.oriented_boxes().size(); ++k)
    all_tags.push_back(1 << Map::kTagShift | int(k));
  for (size_t k = 0; k < m.segment_bounds().size(); ++k)
    all_tags.push_back(2 << Map::kTagShift | int(k));
  for (size_t k = 0; k < m.circles().size(); ++k) all_tags.push_back(3 << Map::kTagShift | int(k));
  ASSERT_EQ(int(all_tags.size()), m.n_colliders());
  std::vector<int> got, got_scene;
  for (int q = 0; q < 300; ++q) {
    const float cx = float(g.u(-11, 11)), cy = float(g.u(-11, 11)), h = float(g.u(0.01, 4.0));
    const Aabb box{cx - h, cy - h, cx + h, cy + h};
    m.broadphase()->query(box, got);
    const std::set<int> found(got.begin(), got.end());
    EXPECT_EQ(found.size(), got.size()) << "duplicates";
    for (int t : all_tags) {
      const bool must = overlap(bounds_of(t), box, 0.0f);
      if (must) {
        EXPECT_TRUE(found.count(t)) << "query " << q << " misses tag " << t;
      }
    }
    for (int t : got) {
      ASSERT_TRUE(std::find(all_tags.begin(), all_tags.end(), t) != all_tags.end())
          << "bad tag " << t;
      EXPECT_TRUE(overlap(bounds_of(t), box, 0.2f)) << "query " << q << " returns a far collider";
    }
    // The bridge's own tree indexes colliders as segments, boxes, circles.
    scene.query(box, got_scene);
    int must_count = 0;
    for (int t : all_tags) must_count += overlap(bounds_of(t), box, 0.0f);
    EXPECT_GE(int(got_scene.size()), must_count);
  }
}

// --------------------------------------------------------------------------------------------
// The room (Map::enclosure): four axis-aligned walls that close off a rectangle.

namespace {

// Walls of a room (x0, x1) x (y0, y1) of the given thickness, each running `overhang` past the
// room's corners, added in the order left, top, right, bottom.
void add_room(Map& m, float x0, float y0, float x1, float y1, float t, float overhang) {
  const float cx = 0.5f * (x0 + x1), cy = 0.5f * (y0 + y1);
  const float hx = 0.5f * (x1 - x0) + overhang, hy = 0.5f * (y1 - y0) + overhang;
  m.add_box({x0 - 0.5f * t, cy, 0.5f * t, hy, 0.0f});
  m.add_box({cx, y1 + 0.5f * t, hx, 0.5f * t, 0.0f});
  m.add_box({x1 + 0.5f * t, cy, 0.5f * t, hy, 0.0f});
  m.add_box({cx, y0 - 0.5f * t, hx, 0.5f * t, 0.0f});
}

}  // namespace

TEST(MapEnclosure, FindsTheRoomAndLeavesTheOtherBoxes) {
  Map m;
  m.add_box({0.5f, 0.5f, 0.2f, 0.3f, 0.0f});  // an obstacle inside, before the walls
  add_room(m, -2.0f, -1.5f, 3.0f, 2.5f, 0.1f, 0.1f);
  m.add_circle({1.0f, 1.0f, 0.2f});
  EXPECT_EQ(m.enclosure(), nullptr) << "found by finalize()";
  m.finalize();
  const Map::Enclosure* e = m.enclosure();
  ASSERT_NE(e, nullptr);
  EXPECT_EQ(e->x0, -2.0f);
  EXPECT_EQ(e->x1, 3.0f);
  EXPECT_EQ(e->y0, -1.5f);
  EXPECT_EQ(e->y1, 2.5f);
  ASSERT_EQ(m.inner_aabbs().size(), 1u);
  EXPECT_EQ(m.inner_aabbs()[0].min_x, 0.3f);
  EXPECT_TRUE(e->contains(0.0f, 0.0f));
  EXPECT_FALSE(e->contains(-2.0f, 0.0f)) << "the boundary is not inside";
  EXPECT_FALSE(e->contains(0.0f, 2.6f));
  m.add_circle({0.0f, 0.0f, 0.1f});
  EXPECT_EQ(m.enclosure(), nullptr) << "adding a collider drops it until finalize()";
}

TEST(MapEnclosure, WallsThatDoNotCloseTheRoomAreNone) {
  {
    Map m;  // three walls
    m.add_box({-2.05f, 0, 0.05f, 2.1f, 0});
    m.add_box({2.05f, 0, 0.05f, 2.1f, 0});
    m.add_box({0, 2.05f, 2.1f, 0.05f, 0});
    m.finalize();
    EXPECT_EQ(m.enclosure(), nullptr);
  }
  {
    Map m;  // the top wall stops short of the right wall: a gap at the corner
    m.add_box({-2.05f, 0, 0.05f, 2.1f, 0});
    m.add_box({2.05f, 0, 0.05f, 2.1f, 0});
    m.add_box({-0.2f, 2.05f, 1.8f, 0.05f, 0});
    m.add_box({0, -2.05f, 2.1f, 0.05f, 0});
    m.finalize();
    EXPECT_EQ(m.enclosure(), nullptr);
  }
  // One gap at a time, at each end of each wall: every rejection rule on its own. The room
  // would be (-2, 2) x (-2, 2); walls 0.1 thick; a full wall spans [-2.1, 2.1].
  struct Span {
    float lo, hi;
  };
  const Span full{-2.1f, 2.1f}, short_lo{-1.5f, 2.1f}, short_hi{-2.1f, 1.5f};
  auto room_with = [](Span left, Span right, Span bottom, Span top) {
    Map m;
    auto vertical = [&](float x, Span y) {
      m.add_box({x, 0.5f * (y.lo + y.hi), 0.05f, 0.5f * (y.hi - y.lo), 0});
    };
    auto horizontal = [&](float y, Span x) {
      m.add_box({0.5f * (x.lo + x.hi), y, 0.5f * (x.hi - x.lo), 0.05f, 0});
    };
    vertical(-2.05f, left), vertical(2.05f, right), horizontal(-2.05f, bottom);
    horizontal(2.05f, top);
    m.finalize();
    return m.enclosure() != nullptr;
  };
  EXPECT_TRUE(room_with(full, full, full, full)) << "the closed room, for reference";
  for (const Span& gap : {short_lo, short_hi}) {
    const bool lo = gap.lo > full.lo;
    EXPECT_FALSE(room_with(gap, full, full, full)) << "left wall short, low end " << lo;
    EXPECT_FALSE(room_with(full, gap, full, full)) << "right wall short, low end " << lo;
    EXPECT_FALSE(room_with(gap, gap, full, full)) << "both side walls short, low end " << lo;
    EXPECT_FALSE(room_with(full, full, gap, full)) << "bottom wall short, low end " << lo;
    EXPECT_FALSE(room_with(full, full, full, gap)) << "top wall short, low end " << lo;
  }
  {
    Map m;  // a rotated wall is not an axis-aligned one
    m.add_box({-2.05f, 0, 0.05f, 2.1f, 0.3f});
    m.add_box({2.05f, 0, 0.05f, 2.1f, 0});
    m.add_box({0, 2.05f, 2.1f, 0.05f, 0});
    m.add_box({0, -2.05f, 2.1f, 0.05f, 0});
    m.finalize();
    EXPECT_EQ(m.enclosure(), nullptr);
  }
}

TEST(MapEnclosure, TheLargestOfNestedRoomsAndNoneAboveTheSearchLimit) {
  Map m;
  add_room(m, -1.0f, -1.0f, 1.0f, 1.0f, 0.1f, 0.0f);
  add_room(m, -3.0f, -3.0f, 3.0f, 3.0f, 0.2f, 0.2f);
  m.finalize();
  ASSERT_NE(m.enclosure(), nullptr);
  EXPECT_EQ(m.enclosure()->x1, 3.0f);
  EXPECT_EQ(m.inner_aabbs().size(), 4u);
  for (int k = 0; k < Map::kEnclosureSearch; ++k)
    m.add_box({float(k % 5) * 0.3f - 0.6f, 1.5f, 0.05f, 0.05f, 0});
  m.finalize();
  EXPECT_EQ(m.enclosure(), nullptr) << "more boxes than the search covers";
}
