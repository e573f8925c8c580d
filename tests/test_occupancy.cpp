// core/occupancy.hpp and core/map_file.hpp: the rectangle cover against the cells it covers,
// the LiDAR against the merged boxes against a cell-by-cell ray march of the grid itself,
// map_server's pixel rules on hand-made PGM and PNG files, the export round trip, bad files, and
// a world whose geometry comes from a map file.
#include <cairo.h>
#include <gtest/gtest.h>

#include <cmath>
#include <set>
#include <string>
#include <vector>

#include "core/lidar.hpp"
#include "core/map_file.hpp"
#include "core/occupancy.hpp"
#include "core/rng.hpp"
#include "envs/env.hpp"
#include "test_helpers.hpp"

using namespace batchnav;

namespace {

std::vector<uint8_t> random_mask(CounterRng& rng, int w, int h, float fill) {
  std::vector<uint8_t> m(size_t(w) * size_t(h));
  for (auto& c : m) c = rng.uniform() < fill;
  return m;
}

OccupancyGrid grid_of(const std::vector<uint8_t>& mask, int w, int h, float res, float ox,
                      float oy) {
  OccupancyGrid g;
  g.width = w, g.height = h, g.resolution = res, g.origin_x = ox, g.origin_y = oy;
  for (uint8_t c : mask) g.value.push_back(c ? 100 : 0);
  return g;
}

// A P5 PGM of w x h gray bytes, top row first.
std::string pgm(int w, int h, const std::vector<uint8_t>& px) {
  std::string s = "P5\n# test\n" + std::to_string(w) + " " + std::to_string(h) + "\n255\n";
  s.append(px.begin(), px.end());
  return s;
}

std::string map_yaml(const std::string& image, const std::string& extra = "") {
  return "image: " + image + "\nresolution: 0.5\norigin: [-1.0, 2.0, 0.0]\n" + extra;
}

// The message of the MapFileError `f` throws.
template <class F>
std::string map_error(F&& f) {
  try {
    f();
  } catch (const MapFileError& e) {
    return e.what();
  }
  return "(no MapFileError)";
}

}  // namespace

TEST(CoverRectangles, DisjointAndExactlyTheBlockedCells) {
  CounterRng rng(stream_key(71, 1));
  for (int trial = 0; trial < 50; ++trial) {
    const int w = 1 + int(rng.below(40)), h = 1 + int(rng.below(40));
    const auto mask = random_mask(rng, w, h, rng.uniform(0.05f, 0.95f));
    std::vector<int> count(mask.size(), 0);
    const auto rects = cover_rectangles(mask, w, h);
    for (const CellRect& r : rects) {
      ASSERT_TRUE(r.x0 >= 0 && r.y0 >= 0 && r.x1 <= w && r.y1 <= h && r.x0 < r.x1 && r.y0 < r.y1);
      for (int y = r.y0; y < r.y1; ++y)
        for (int x = r.x0; x < r.x1; ++x) ++count[size_t(y) * size_t(w) + size_t(x)];
    }
    size_t blocked = 0;
    for (size_t k = 0; k < mask.size(); ++k) {
      EXPECT_EQ(count[k], int(mask[k])) << "trial " << trial << " cell " << k;
      blocked += mask[k];
    }
    EXPECT_LE(rects.size(), blocked);
  }
}

TEST(CoverRectangles, SolidBlockAndRoomWalls) {
  std::vector<uint8_t> solid(12 * 7, 1);
  EXPECT_EQ(cover_rectangles(solid, 12, 7).size(), 1u);
  // A room's outline: bottom and top rows, then the two side columns between them.
  const int w = 30, h = 20;
  std::vector<uint8_t> room(size_t(w) * h, 0);
  for (int x = 0; x < w; ++x) room[size_t(x)] = room[size_t(h - 1) * w + size_t(x)] = 1;
  for (int y = 0; y < h; ++y) room[size_t(y) * w] = room[size_t(y) * w + size_t(w - 1)] = 1;
  EXPECT_EQ(cover_rectangles(room, w, h).size(), 4u);
  EXPECT_TRUE(cover_rectangles(std::vector<uint8_t>(6, 0), 3, 2).empty());
}

TEST(GridRayDistance, HandComputed) {
  // 4 x 1 cells of 0.5 m from x = 0; cell 2 blocked.
  const std::vector<uint8_t> mask = {0, 0, 1, 0};
  const OccupancyGrid g = grid_of(mask, 4, 1, 0.5f, 0.0f, 0.0f);
  EXPECT_NEAR(grid_ray_distance(g, mask, 0.25, 0.25, 1, 0, 10), 0.75, 1e-12);
  EXPECT_NEAR(grid_ray_distance(g, mask, 1.9, 0.25, -1, 0, 10), 0.4, 1e-12);
  EXPECT_EQ(grid_ray_distance(g, mask, 1.2, 0.25, 0, 1, 10), 0.0);  // inside
  EXPECT_TRUE(std::isinf(grid_ray_distance(g, mask, 0.25, 0.25, -1, 0, 10)));
  EXPECT_TRUE(std::isinf(grid_ray_distance(g, mask, 0.25, 0.25, 1, 0, 0.5)));  // beyond range
  // From outside the grid, diagonally.
  EXPECT_NEAR(grid_ray_distance(g, mask, 0.5, -1.0, std::sqrt(0.5), std::sqrt(0.5), 10),
              std::sqrt(2.0) * 1.0, 1e-9);
}

// The contract: the LiDAR against the merged boxes equals a cell-by-cell ray march of
// the occupancy grid, on random grids.
TEST(MapFromGrid, LidarAgainstMergedBoxesEqualsGridRayMarch) {
  CounterRng rng(stream_key(71, 2));
  LidarSpec spec;
  spec.n_rays = 72, spec.fov_deg = 360.0f, spec.range_max = 3.5f, spec.noise_sigma = 0.0f;
  const Lidar lidar(spec);
  std::vector<float, AlignedAllocator<float>> dist(size_t(lidar.padded()));
  int compared = 0, hits = 0;
  double worst = 0.0;
  for (int trial = 0; trial < 20; ++trial) {
    const int w = 20 + int(rng.below(60)), h = 20 + int(rng.below(60));
    const float res = rng.uniform(0.03f, 0.2f);
    const float ox = rng.uniform(-5.0f, 5.0f), oy = rng.uniform(-5.0f, 5.0f);
    const auto mask = random_mask(rng, w, h, rng.uniform(0.02f, 0.3f));
    const OccupancyGrid g = grid_of(mask, w, h, res, ox, oy);
    Map map;
    add_cell_boxes(map, g, cover_rectangles(mask, w, h));
    map.finalize(trial % 2 ? Map::Broadphase::kOn : Map::Broadphase::kOff, spec.range_max);
    for (int pose = 0; pose < 40; ++pose) {
      const int i = int(rng.below(uint32_t(w))), j = int(rng.below(uint32_t(h)));
      if (mask[size_t(j) * size_t(w) + size_t(i)]) continue;
      const float px = g.x_at(i) + res * rng.uniform(0.05f, 0.95f);
      const float py = g.y_at(j) + res * rng.uniform(0.05f, 0.95f);
      const float yaw = rng.uniform(-3.14159f, 3.14159f);
      const float c = std::cos(yaw), s = std::sin(yaw);
      lidar.cast(map, {}, px, py, c, s, dist.data());
      for (int k = 0; k < spec.n_rays; ++k) {
        const float rc = std::cos(lidar.ray_angle(k)), rs = std::sin(lidar.ray_angle(k));
        const double dx = double(c * rc - s * rs), dy = double(s * rc + c * rs);
        const double n = std::hypot(dx, dy);
        const double ref = grid_ray_distance(g, mask, px, py, dx / n, dy / n, spec.range_max);
        ++compared;
        if (std::isinf(ref)) {
          EXPECT_TRUE(std::isinf(dist[size_t(k)]) || dist[size_t(k)] > spec.range_max - 1e-4f)
              << "trial " << trial << " ray " << k << ": lidar " << dist[size_t(k)];
          continue;
        }
        ++hits;
        const double err = std::fabs(double(dist[size_t(k)]) - ref);
        worst = std::max(worst, err);
        EXPECT_LT(err, 1e-4) << "trial " << trial << " ray " << k << ": lidar " << dist[size_t(k)]
                             << " grid " << ref;
      }
    }
  }
  EXPECT_GT(hits, compared / 2);
  RecordProperty("worst_error_m", std::to_string(worst));
}

TEST(MapFile, TrinaryNegateScaleRawAndRowOrder) {
  tst::TempDir d;
  // 3 x 2 image, top row first: black, white, 205 | 128, 230, 50.
  d.write("m.pgm", pgm(3, 2, {0, 255, 205, 128, 230, 50}));
  auto load = [&](const std::string& extra) {
    d.write("m.yaml", map_yaml("m.pgm", extra));
    return load_map_yaml(d / "m.yaml");
  };
  const OccupancyGrid t = load("");
  EXPECT_EQ(t.width, 3);
  EXPECT_EQ(t.height, 2);
  EXPECT_FLOAT_EQ(t.resolution, 0.5f);
  EXPECT_FLOAT_EQ(t.origin_x, -1.0f);
  EXPECT_FLOAT_EQ(t.origin_y, 2.0f);
  // The image's top row is the grid's row 1. p = (255 - x) / 255: 0 -> 1 (occupied), 255 -> 0
  // (free), 205 -> 0.196 (unknown), 128 -> 0.498 (unknown), 230 -> 0.098 (free), 50 -> 0.80.
  EXPECT_EQ(t.at(0, 1), 100);
  EXPECT_EQ(t.at(1, 1), 0);
  EXPECT_EQ(t.at(2, 1), -1);
  EXPECT_EQ(t.at(0, 0), -1);
  EXPECT_EQ(t.at(1, 0), 0);
  EXPECT_EQ(t.at(2, 0), 100);
  const OccupancyGrid n = load("negate: 1\n");  // p = x / 255
  EXPECT_EQ(n.at(0, 1), 0);
  EXPECT_EQ(n.at(1, 1), 100);
  EXPECT_EQ(n.at(1, 0), 100);                     // 230: p = 0.90
  EXPECT_EQ(n.at(2, 0), -1);                      // 50: p = 0.196 08, not below free_thresh 0.196
  const OccupancyGrid s = load("mode: scale\n");  // 128: 99 (0.498 - 0.196) / (0.65 - 0.196)
  EXPECT_EQ(s.at(0, 0), int(99.0 * ((255.0 - 128) / 255.0 - 0.196) / (0.65 - 0.196)));
  EXPECT_EQ(s.at(0, 1), 100);
  const OccupancyGrid r = load("mode: raw\n");  // the value is x; above 100 unknown
  EXPECT_EQ(r.at(2, 0), 50);
  EXPECT_EQ(r.at(0, 1), 0);
  EXPECT_EQ(r.at(1, 1), -1);
  const OccupancyGrid th = load("occupied_thresh: 0.4\nfree_thresh: 0.05\n");
  EXPECT_EQ(th.at(0, 0), 100);  // 0.498 > 0.4
  EXPECT_EQ(th.at(1, 0), -1);   // 0.098 between
  // Blocked cells: occupied, and unknown ones as configured.
  const auto ob = blocked_cells(t, UnknownCells::kObstacle),
             fr = blocked_cells(t, UnknownCells::kFree);
  EXPECT_EQ(std::count(ob.begin(), ob.end(), 1), 4);
  EXPECT_EQ(std::count(fr.begin(), fr.end(), 1), 2);
}

TEST(MapFile, PngGrayColourAndAlpha) {
  tst::TempDir d;
  cairo_surface_t* img = cairo_image_surface_create(CAIRO_FORMAT_ARGB32, 2, 1);
  cairo_surface_flush(img);
  auto* px = reinterpret_cast<uint32_t*>(cairo_image_surface_get_data(img));
  px[0] = 0xff0a0a0a;  // opaque near-black: p = 0.96, occupied
  px[1] = 0x00000000;  // transparent
  cairo_surface_mark_dirty(img);
  ASSERT_EQ(cairo_surface_write_to_png(img, (d / "m.png").c_str()), CAIRO_STATUS_SUCCESS);
  cairo_surface_destroy(img);
  d.write("m.yaml", map_yaml("m.png", "mode: scale\n"));
  const OccupancyGrid g = load_map_yaml(d / "m.yaml");
  ASSERT_EQ(g.width, 2);
  EXPECT_EQ(g.at(0, 0), 100);
  EXPECT_EQ(g.at(1, 0), -1);  // scale: not fully opaque is unknown
}

TEST(MapFile, ExportRoundTripAndRasterize) {
  tst::TempDir d;
  CounterRng rng(stream_key(71, 3));
  OccupancyGrid g;
  g.width = 37, g.height = 23, g.resolution = 0.05f, g.origin_x = -0.925f, g.origin_y = 0.3f;
  for (int k = 0; k < g.width * g.height; ++k) {
    const float u = rng.uniform();
    g.value.push_back(u < 0.2f ? 100 : u < 0.3f ? -1 : 0);
  }
  const std::string image = save_map_yaml(g, d / "out.yaml");
  EXPECT_EQ(image, d / "out.pgm");
  const OccupancyGrid back = load_map_yaml(d / "out.yaml");
  EXPECT_EQ(back.width, g.width);
  EXPECT_EQ(back.height, g.height);
  EXPECT_FLOAT_EQ(back.resolution, g.resolution);
  EXPECT_FLOAT_EQ(back.origin_x, g.origin_x);
  EXPECT_FLOAT_EQ(back.origin_y, g.origin_y);
  EXPECT_EQ(back.value, g.value);

  // A box whose faces lie on cell edges covers exactly its 6 x 2 cells; one rotated 45
  // degrees covers the cells its square overlaps (tested by the cell centre's box distance).
  Map m;
  m.add_box({0.0f, 0.0f, 0.3f, 0.1f, 0.0f});
  m.add_segment({0.55f, -0.95f, 0.55f, -0.45f});  // x = 0.55: the middle of column 15
  m.finalize();
  const OccupancyGrid r = rasterize(m, 0.1f, {-1.0f, -1.0f, 1.0f, 1.0f});
  EXPECT_EQ(r.width, 20);
  EXPECT_EQ(r.height, 20);
  int occupied = 0;
  for (int j = 0; j < r.height; ++j)
    for (int i = 0; i < r.width; ++i) {
      const bool in_box = i >= 7 && i < 13 && j >= 9 && j < 11;
      const bool on_segment = i == 15 && j >= 0 && j <= 5;
      EXPECT_EQ(r.at(i, j) == 100, in_box || on_segment) << i << "," << j;
      occupied += r.at(i, j) == 100;
    }
  EXPECT_EQ(occupied, 12 + 6);
}

TEST(MapFile, BadFilesNameTheFileAndTheProblem) {
  tst::TempDir d;
  d.write("ok.pgm", pgm(2, 2, {0, 255, 255, 0}));
  auto yaml_error = [&](const std::string& text) {
    d.write("bad.yaml", text);
    return map_error([&] { load_map_yaml(d / "bad.yaml"); });
  };
  auto has = [](const std::string& msg, const std::string& part) {
    return msg.find(part) != std::string::npos;
  };
  EXPECT_TRUE(has(map_error([&] { load_map_yaml(d / "none.yaml"); }), "none.yaml"));
  std::string e = yaml_error(map_yaml("missing.pgm"));
  EXPECT_TRUE(has(e, "missing.pgm") && has(e, "cannot open")) << e;
  d.write("text.pgm", "hello, not an image");
  e = yaml_error(map_yaml("text.pgm"));
  EXPECT_TRUE(has(e, "text.pgm") && has(e, "not a PGM")) << e;
  d.write("huge.pgm", "P5\n100000 100000\n255\n");
  e = yaml_error(map_yaml("huge.pgm"));
  EXPECT_TRUE(has(e, "huge.pgm") && has(e, "100000 x 100000")) << e;
  d.write("short.pgm", "P5\n10 10\n255\nabc");
  e = yaml_error(map_yaml("short.pgm"));
  EXPECT_TRUE(has(e, "short.pgm") && has(e, "truncated")) << e;
  e = yaml_error("image: ok.pgm\nresolution: .nan\norigin: [0, 0, 0]\n");
  EXPECT_TRUE(has(e, "bad.yaml") && has(e, "resolution")) << e;
  e = yaml_error("image: ok.pgm\nresolution: -0.05\norigin: [0, 0, 0]\n");
  EXPECT_TRUE(has(e, "resolution = -0.05")) << e;
  e = yaml_error("image: ok.pgm\nresolution: 0.05\norigin: [0, 0, 0.5]\n");
  EXPECT_TRUE(has(e, "origin yaw")) << e;
  e = yaml_error("image: ok.pgm\nresolution: 0.05\n");
  EXPECT_TRUE(has(e, "missing key 'origin'")) << e;
  e = yaml_error("image: ok.pgm\nresolution: 0.05\norigin: [0, 0\n");
  EXPECT_TRUE(has(e, "bad.yaml") && has(e, "line")) << e;
  e = yaml_error(map_yaml("ok.pgm", "mode: fancy\n"));
  EXPECT_TRUE(has(e, "mode = 'fancy'")) << e;
  e = yaml_error(map_yaml("ok.pgm", "free_thresh: 0.9\n"));
  EXPECT_TRUE(has(e, "free_thresh")) << e;
  e = yaml_error(map_yaml("ok.pgm", "negate: maybe\n"));
  EXPECT_TRUE(has(e, "negate = 'maybe'")) << e;
}

TEST(MapWorld, MapFileReplacesTheGeometry) {
  tst::TempDir d;
  // A 4 m x 4 m room of 0.1 m cells with one-cell walls and a 1 m block in one corner.
  const int n = 40;
  OccupancyGrid g;
  g.width = g.height = n, g.resolution = 0.1f, g.origin_x = g.origin_y = -2.0f;
  g.value.assign(size_t(n) * n, 0);
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i)
      if (i == 0 || j == 0 || i == n - 1 || j == n - 1 || (i >= 25 && i < 35 && j >= 25 && j < 35))
        g.value[size_t(j) * n + size_t(i)] = 100;
  save_map_yaml(g, d / "room.yaml");
  BatchEnv env(tst::settings_for("tb3_4x4_simple", {"map.file=" + d / "room.yaml", "run.n_envs=32",
                                                    "target.reject=none", "sensor.noise=0"}));
  const World& w = env.model().world;
  ASSERT_TRUE(w.map_source.has_value());
  EXPECT_EQ(w.map_source->boxes, 5);  // four walls and the block
  EXPECT_EQ(w.map_source->blocked, 4 * (n - 1) + 100);
  EXPECT_EQ(w.map.n_colliders(), 5);
  EXPECT_TRUE(w.moving.empty());
  // Targets never overlap an obstacle; the robot starts at the origin, 2 m from every wall.
  for (int t = 0; t < 200; ++t) {
    tst::step_all(env, 0.0f, 1.0f);
    for (int i = 0; i < env.n_envs(); ++i) {
      const float tx = env.state().target_x[size_t(i)], ty = env.state().target_y[size_t(i)];
      EXPECT_FALSE(tx > 0.4f && tx < 1.6f && ty > 0.4f && ty < 1.6f) << tx << "," << ty;
      EXPECT_TRUE(std::fabs(tx) < 1.9f && std::fabs(ty) < 1.9f);
    }
  }
  // Start inside the block, and a missing file: ConfigErrors naming the key and the file.
  try {
    BatchEnv bad(tst::settings_for("tb3_4x4_simple",
                                   {"map.file=" + d / "room.yaml", "start.x=1", "start.y=1"}));
    ADD_FAILURE() << "no error for a start inside an obstacle";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("start.x = 1"), std::string::npos) << e.what();
  }
  try {
    BatchEnv bad(tst::settings_for("tb3_4x4_simple", {"map.file=" + d / "nope.yaml"}));
    ADD_FAILURE() << "no error for a missing map file";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("map.file: " + d / "nope.yaml"), std::string::npos)
        << e.what();
  }
}
