// core/sdf_world.hpp: Gazebo SDF worlds through libsdformat. The 8x8 complex world written as
// SDF (examples/worlds/) gives the same rays as the built-in preset; hand-made files check pose
// composition, each geometry's cut by the scan plane, what is listed as left out, and errors.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "core/lidar.hpp"
#include "core/map_file.hpp"
#include "core/rng.hpp"
#include "core/sdf_world.hpp"
#include "envs/env.hpp"
#include "test_helpers.hpp"

using namespace batchnav;

namespace {

const std::string kExample =
    std::string(BATCHNAV_SOURCE_DIR) + "/examples/worlds/tb3_8x8_complex.world";

std::string world_sdf(const std::string& models) {
  return "<?xml version=\"1.0\"?>\n<sdf version=\"1.6\"><world name=\"w\">" + models +
         "</world></sdf>\n";
}

std::string box_model(const std::string& name, const std::string& pose, const std::string& size,
                      bool is_static = true) {
  return "<model name=\"" + name + "\"><static>" + (is_static ? "true" : "false") +
         "</static><pose>" + pose +
         "</pose><link name=\"l\"><collision name=\"c\"><geometry><box><size>" + size +
         "</size></box></geometry></collision></link></model>";
}

bool contains(const std::vector<std::string>& v, const std::string& part) {
  for (const auto& s : v)
    if (s.find(part) != std::string::npos) return true;
  return false;
}

}  // namespace

TEST(SdfWorld, EightByEightComplexGivesThePresetsRays) {
  Settings preset = tst::settings_for("tb3_8x8_complex", {"sensor.noise=0"});
  Settings sdf = tst::settings_for("tb3_8x8_complex", {"sensor.noise=0", "map.file=" + kExample});
  const World a = build_world(preset), b = build_world(sdf);
  ASSERT_TRUE(b.map_source.has_value());
  EXPECT_EQ(b.map_source->boxes, 8);
  EXPECT_EQ(b.map_source->models, 3);
  EXPECT_TRUE(b.map_source->skipped.empty());
  EXPECT_TRUE(contains(b.map_source->notes, "ground_plane"));
  LidarSpec spec = preset.sensor;
  spec.n_rays = 90, spec.fov_deg = 360.0f;
  const Lidar lidar(spec);
  std::vector<float, AlignedAllocator<float>> da(size_t(lidar.padded())), db(da.size());
  CounterRng rng(stream_key(73, 1));
  int hits = 0;
  for (int pose = 0; pose < 300; ++pose) {
    const float x = rng.uniform(-3.8f, 3.8f), y = rng.uniform(-3.8f, 3.8f),
                yaw = rng.uniform(-3.14f, 3.14f);
    lidar.cast(a.map, {}, x, y, std::cos(yaw), std::sin(yaw), da.data());
    lidar.cast(b.map, {}, x, y, std::cos(yaw), std::sin(yaw), db.data());
    for (int k = 0; k < spec.n_rays; ++k) {
      if (std::isinf(da[size_t(k)])) {
        EXPECT_TRUE(std::isinf(db[size_t(k)])) << pose << " " << k;
        continue;
      }
      ++hits;
      EXPECT_NEAR(da[size_t(k)], db[size_t(k)], 1e-4f) << "pose " << pose << " ray " << k;
    }
  }
  EXPECT_GT(hits, 300 * 90 / 2);
}

TEST(SdfWorld, PosesGeometriesAndWhatIsLeftOut) {
  tst::TempDir d;
  const std::string models =
      // A model turned a quarter with its link 1 m along the model's x: the box lands at (2, 1)
      // and its 2 x 0.5 footprint turns to 0.5 x 2 (yaw pi/2).
      "<model name=\"turned\"><static>true</static><pose>2 0 0 0 0 1.5707963267948966</pose>"
      "<link name=\"l\"><pose>1 0 0.3 0 0 0</pose><collision name=\"c\"><geometry><box>"
      "<size>2 0.5 1</size></box></geometry></collision></link></model>" +
      // An upright cylinder, a sphere cut 0.3 m below its centre, a shelf above the plane.
      std::string(
          "<model name=\"round\"><static>true</static><link name=\"l\">"
          "<collision name=\"cyl\"><pose>-1 -1 0.5 0 0 0</pose><geometry><cylinder>"
          "<radius>0.25</radius><length>1</length></cylinder></geometry></collision>"
          "<collision name=\"ball\"><pose>3 3 0.45 0 0 0</pose><geometry><sphere>"
          "<radius>0.5</radius></sphere></geometry></collision>"
          "<collision name=\"shelf\"><pose>0 3 1.5 0 0 0</pose><geometry><box>"
          "<size>1 1 0.1</size></box></geometry></collision></link></model>") +
      // A tilted box, a mesh, and a model that is not static.
      "<model name=\"odd\"><static>true</static><link name=\"l\">"
      "<collision name=\"tilted\"><pose>0 0 0.2 0.3 0 0</pose><geometry><box><size>1 1 1</size>"
      "</box></geometry></collision>"
      "<collision name=\"mesh\"><geometry><mesh><uri>file:///nonexistent.dae</uri></mesh>"
      "</geometry></collision></link></model>" +
      box_model("cart", "-3 2 0.15 0 0 0", "0.4 0.4 0.3", false);
  const std::string f = d.write("w.world", world_sdf(models));
  const SdfGeometry g = load_sdf_world(f, {}, 0.15f);
  EXPECT_EQ(g.models, 4);
  EXPECT_EQ(g.collisions, 7);
  ASSERT_EQ(g.boxes.size(), 2u);  // turned, cart
  EXPECT_NEAR(g.boxes[0].cx, 2.0f, 1e-5f);
  EXPECT_NEAR(g.boxes[0].cy, 1.0f, 1e-5f);
  EXPECT_NEAR(g.boxes[0].hx, 1.0f, 1e-6f);
  EXPECT_NEAR(g.boxes[0].hy, 0.25f, 1e-6f);
  EXPECT_NEAR(g.boxes[0].angle, 1.5707963f, 1e-5f);
  EXPECT_NEAR(g.boxes[1].cx, -3.0f, 1e-6f);
  ASSERT_EQ(g.circles.size(), 2u);
  EXPECT_NEAR(g.circles[0].cx, -1.0f, 1e-6f);
  EXPECT_NEAR(g.circles[0].r, 0.25f, 1e-6f);
  EXPECT_NEAR(g.circles[1].cx, 3.0f, 1e-6f);
  EXPECT_NEAR(g.circles[1].r, std::sqrt(0.25f - 0.09f), 1e-5f);  // sqrt(r^2 - 0.3^2)
  ASSERT_EQ(g.skipped.size(), 2u);
  EXPECT_TRUE(contains(g.skipped, "odd/l/tilted: box (tilted)"));
  EXPECT_TRUE(contains(g.skipped, "odd/l/mesh: mesh"));
  EXPECT_TRUE(contains(g.notes, "round/l/shelf: box does not reach the scan plane"));
  EXPECT_TRUE(contains(g.notes, "cart: not static"));
  // The scan plane decides: at z = 1.5 only the shelf is cut.
  const SdfGeometry high = load_sdf_world(f, {}, 1.5f);
  EXPECT_EQ(high.boxes.size(), 1u);
  EXPECT_TRUE(high.circles.empty());
}

TEST(SdfWorld, IncludedModelsFromTheSearchPath) {
  tst::TempDir d;
  std::filesystem::create_directories(d.path / "lib" / "crate");
  d.write("lib/crate/model.config",
          "<?xml version=\"1.0\"?><model><name>crate</name><sdf version=\"1.6\">model.sdf</sdf>"
          "</model>");
  d.write("lib/crate/model.sdf", "<?xml version=\"1.0\"?><sdf version=\"1.6\">" +
                                     box_model("crate", "0 0 0.25 0 0 0", "0.6 0.4 0.5") +
                                     "</sdf>");
  const std::string f = d.write(
      "w.world", world_sdf("<include><uri>model://crate</uri><pose>1 2 0 0 0 0</pose></include>"));
  const SdfGeometry g = load_sdf_world(f, {(d.path / "lib").string()}, 0.15f);
  ASSERT_EQ(g.boxes.size(), 1u);
  EXPECT_NEAR(g.boxes[0].cx, 1.0f, 1e-6f);
  EXPECT_NEAR(g.boxes[0].cy, 2.0f, 1e-6f);
  EXPECT_NEAR(g.boxes[0].hx, 0.3f, 1e-6f);
  // Without the search path the include is an error naming the file and the URI.
  try {
    load_sdf_world(f, {}, 0.15f);
    ADD_FAILURE() << "no error for an unresolved include";
  } catch (const MapFileError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find(f), std::string::npos) << m;
    EXPECT_NE(m.find("crate"), std::string::npos) << m;
  }
}

TEST(SdfWorld, BadFilesAreErrorsNamingTheFile) {
  tst::TempDir d;
  auto error_of = [&](const std::string& name, const std::string& text) {
    const std::string f = d.write(name, text);
    try {
      load_sdf_world(f, {}, 0.15f);
    } catch (const MapFileError& e) {
      return std::string(e.what());
    }
    return std::string("(no error)");
  };
  std::string e = error_of("broken.world", "<sdf version=\"1.6\"><world name=\"w\"><model");
  EXPECT_NE(e.find("broken.world"), std::string::npos) << e;
  e = error_of("empty.world", world_sdf(""));
  EXPECT_NE(e.find("no box, cylinder or sphere"), std::string::npos) << e;
  e = error_of("model.sdf", "<?xml version=\"1.0\"?><sdf version=\"1.6\">" +
                                box_model("m", "0 0 0 0 0 0", "1 1 1") + "</sdf>");
  EXPECT_NE(e.find("no <world>"), std::string::npos) << e;
  try {
    load_sdf_world(d / "missing.world", {}, 0.15f);
    ADD_FAILURE();
  } catch (const MapFileError& x) {
    EXPECT_NE(std::string(x.what()).find("missing.world"), std::string::npos);
  }
  // Through the config key: a ConfigError naming map.file.
  try {
    BatchEnv env(tst::settings_for("tb3_8x8_simple", {"map.file=" + d / "broken.world"}));
    ADD_FAILURE();
  } catch (const ConfigError& x) {
    EXPECT_NE(std::string(x.what()).find("map.file: "), std::string::npos) << x.what();
  }
}
