// app/picture: the pictures, read back pixel by pixel (PNG decoded by Cairo's reader), against
// where the scene's things must land: a target's dot and arrival circle in its path's colour,
// the path between, the walls, a scale bar of a round length, anti-aliased edges; the SVG of the
// same scene.
#include <cairo.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <set>
#include <sstream>
#include <string>

#include "app/picture.hpp"
#include "envs/settings.hpp"

namespace {

using namespace batchnav;

struct Pixels {
  int w = 0, h = 0;
  std::vector<Rgb> px;
  Rgb at(double x, double y) const { return px[size_t(int(y)) * w + size_t(int(x))]; }
};

cairo_status_t read_from(void* closure, unsigned char* data, unsigned int length) {
  auto* in = static_cast<std::istringstream*>(closure);
  return in->read(reinterpret_cast<char*>(data), length) ? CAIRO_STATUS_SUCCESS
                                                         : CAIRO_STATUS_READ_ERROR;
}

Pixels decode(const std::string& png) {
  std::istringstream in(png);
  std::unique_ptr<cairo_surface_t, void (*)(cairo_surface_t*)> s(
      cairo_image_surface_create_from_png_stream(read_from, &in), cairo_surface_destroy);
  EXPECT_EQ(cairo_surface_status(s.get()), CAIRO_STATUS_SUCCESS);
  Pixels p;
  p.w = cairo_image_surface_get_width(s.get());
  p.h = cairo_image_surface_get_height(s.get());
  const int stride = cairo_image_surface_get_stride(s.get());
  const unsigned char* data = cairo_image_surface_get_data(s.get());
  for (int y = 0; y < p.h; ++y)
    for (int x = 0; x < p.w; ++x) {
      uint32_t v;  // RGB24 / ARGB32: 0xAARRGGBB in native byte order
      std::memcpy(&v, data + size_t(y) * stride + 4 * size_t(x), 4);
      p.px.push_back({uint8_t(v >> 16), uint8_t(v >> 8), uint8_t(v)});
    }
  return p;
}

int diff(Rgb a, Rgb b) {
  return std::max({std::abs(a.r - b.r), std::abs(a.g - b.g), std::abs(a.b - b.b)});
}

class Picture : public ::testing::Test {
 protected:
  void SetUp() override {
    world = build_world(resolve_settings("tb3_4x4_simple", "", {}));
    scene.world = &world;
    scene.start = {0.0f, 0.0f};
    scene.arrival_radius = 0.3f;
    scene.paths.push_back(Path{{{-1.0f, -1.0f}, {1.0f, 0.5f}}, 3});
    scene.targets.push_back({{1.0f, 0.5f}, 3});
  }
  World world;
  Scene scene;
};

TEST_F(Picture, PngPixelsWhereTheSceneSaysTheyAre) {
  const std::string png = picture_png(scene, 800);
  ASSERT_GT(png.size(), 33u);
  EXPECT_EQ(png.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8));
  EXPECT_EQ(png.substr(12, 4), "IHDR");
  const auto be32 = [&](size_t at) {
    return uint32_t(uint8_t(png[at])) << 24 | uint32_t(uint8_t(png[at + 1])) << 16 |
           uint32_t(uint8_t(png[at + 2])) << 8 | uint32_t(uint8_t(png[at + 3]));
  };
  EXPECT_EQ(be32(16), 800u);
  EXPECT_EQ(be32(20), 800u);
  const Pixels p = decode(png);
  ASSERT_EQ(p.w, 800);
  ASSERT_EQ(p.h, 800);
  const View v = make_view(scene, 800);
  const Rgb colour = path_colour(3), white{255, 255, 255};
  EXPECT_EQ(diff(colour, Rgb{214, 39, 40}), 0);
  const double tx = v.X(1.0), ty = v.Y(0.5), r = 0.3 * v.scale;
  ASSERT_GT(r, 20.0);
  // The dot at the target, in the path's colour.
  EXPECT_LE(diff(p.at(tx, ty), colour), 2);
  // Inside the arrival circle: the colour at 15 % over white.
  const auto tint = [](uint8_t c) { return uint8_t(std::lround(255 * 0.85 + c * 0.15)); };
  EXPECT_LE(diff(p.at(tx, ty - 0.5 * r), Rgb{tint(colour.r), tint(colour.g), tint(colour.b)}), 2);
  // The circle itself, about r from the centre: its most coloured pixel along a ray.
  int best = 255;
  for (double d = r - 1.5; d <= r + 1.5; d += 0.5) best = std::min(best, int(p.at(tx, ty - d).g));
  EXPECT_LT(best, 130) << "no circle of radius " << r << " px";
  // Outside it: white.
  EXPECT_EQ(diff(p.at(tx + 1.5 * r, ty), white), 0);
  // The path, halfway along.
  int nearest = 255;
  for (int dx = -1; dx <= 1; ++dx)
    for (int dy = -1; dy <= 1; ++dy)
      nearest = std::min(nearest, diff(p.at(v.X(0.0) + dx, v.Y(-0.25) + dy), colour));
  EXPECT_LT(nearest, 90);
  // A wall.
  const Box& b = world.map.boxes().at(0);
  EXPECT_EQ(diff(p.at(v.X(b.cx), v.Y(b.cy)), Rgb{68, 68, 68}), 0);
  // Anti-aliased: edges blend into many shades.
  std::set<uint32_t> shades;
  for (const Rgb& c : p.px) shades.insert(uint32_t(c.r) << 16 | uint32_t(c.g) << 8 | c.b);
  EXPECT_GT(shades.size(), 30u);
  // The scale bar: a black run in the bottom strip, from x = 12, of a round length in metres.
  const int y = p.h - kScaleBarStrip / 2;
  int x0 = 0;
  while (x0 < p.w && diff(p.at(x0, y), Rgb{0, 0, 0}) >= 20) ++x0;
  int x1 = x0;  // the bar's last pixel (its label follows after a gap)
  while (x1 + 1 < p.w && diff(p.at(x1 + 1, y), Rgb{0, 0, 0}) < 20) ++x1;
  ASSERT_GE(x0, 10);
  EXPECT_LE(x0, 13);
  const double metres = (x1 - x0 + 1) / v.scale;
  const double decade = std::pow(10.0, std::floor(std::log10(metres) + 1e-9));
  const double mantissa = metres / decade;
  EXPECT_TRUE(std::fabs(mantissa - 1) < 0.05 || std::fabs(mantissa - 2) < 0.05 ||
              std::fabs(mantissa - 5) < 0.05)
      << metres << " m";
  // The whole map lies above the strip, inside the picture.
  const Aabb m = world.map.bounds();
  EXPECT_GE(v.X(m.min_x), 0.0);
  EXPECT_LE(v.X(m.max_x), 800.0);
  EXPECT_GE(v.Y(m.max_y), 0.0);
  EXPECT_LE(v.Y(m.min_y), 800.0 - kScaleBarStrip);
}

TEST_F(Picture, SvgOfTheSameScene) {
  const std::string svg = picture_svg(scene, 800);
  EXPECT_EQ(svg.rfind("<?xml", 0), 0u);
  EXPECT_NE(svg.find("<svg"), std::string::npos);
  EXPECT_NE(svg.find("width=\"800px\" height=\"800px\""), std::string::npos);
  EXPECT_EQ(svg.substr(svg.size() - 7), "</svg>\n");
  // The path's colour, as Cairo writes it (percentages of 255).
  EXPECT_NE(svg.find("rgb(83.921569%,15.294118%,15.686275%)"), std::string::npos);
}

TEST_F(Picture, RenderSceneWritesByExtension) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("batchnav_picture_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::string png = (dir / "a.png").string(), svg = (dir / "a.svg").string();
  render_scene(scene, png);
  render_scene(scene, svg);
  std::stringstream a, b;
  a << std::ifstream(png, std::ios::binary).rdbuf();
  b << std::ifstream(svg).rdbuf();
  EXPECT_EQ(a.str(), picture_png(scene));
  EXPECT_EQ(b.str().rfind("<?xml", 0), 0u);  // (Cairo numbers its SVG surfaces: not bytewise)
  EXPECT_EQ(b.str().substr(b.str().size() - 7), "</svg>\n");
  std::string e;
  try {
    render_scene(scene, (dir / "a.jpg").string());
  } catch (const std::exception& x) {
    e = x.what();
  }
  EXPECT_EQ(e, (dir / "a.jpg").string() + ": unknown picture format (use .svg or .png)");
  EXPECT_FALSE(std::filesystem::exists(dir / "a.jpg"));
  std::filesystem::remove_all(dir);
}

}  // namespace
