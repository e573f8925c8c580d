// One drawing function, draw(), paints a scene on any Cairo context; the two formats differ only
// in the surface under it: an RGB image surface encoded as PNG into memory, or an SVG surface
// streaming into memory. Either way the bytes then go through the atomic file writer, so a
// picture on disk is whole or absent.
#include "app/picture.hpp"

#include <cairo-svg.h>
#include <cairo.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <stdexcept>

#include "core/atomic_file.hpp"

namespace batchnav {

namespace {

const Rgb kPalette[] = {{31, 119, 180},  {255, 127, 14}, {44, 160, 44},   {214, 39, 40},
                        {148, 103, 189}, {140, 86, 75},  {227, 119, 194}, {127, 127, 127},
                        {188, 189, 34},  {23, 190, 207}};
const Rgb kWall{68, 68, 68}, kMoving{153, 153, 153}, kZone{158, 202, 225}, kBlack{0, 0, 0};

void set_colour(cairo_t* cr, Rgb c, double alpha = 1.0) {
  cairo_set_source_rgba(cr, c.r / 255.0, c.g / 255.0, c.b / 255.0, alpha);
}

// Box corners in world coordinates.
void box_corners(const Box& b, Vec2 out[4]) {
  const float c = std::cos(b.angle), s = std::sin(b.angle);
  const float lx[4] = {-b.hx, b.hx, b.hx, -b.hx}, ly[4] = {-b.hy, -b.hy, b.hy, b.hy};
  for (int i = 0; i < 4; ++i) out[i] = {b.cx + c * lx[i] - s * ly[i], b.cy + s * lx[i] + c * ly[i]};
}

void fill_box(cairo_t* cr, const View& v, const Box& b, Rgb colour) {
  Vec2 c[4];
  box_corners(b, c);
  cairo_move_to(cr, v.X(c[0].x), v.Y(c[0].y));
  for (int i = 1; i < 4; ++i) cairo_line_to(cr, v.X(c[i].x), v.Y(c[i].y));
  cairo_close_path(cr);
  set_colour(cr, colour);
  cairo_fill(cr);
}

void fill_circle(cairo_t* cr, double cx, double cy, double r, Rgb colour) {
  cairo_new_sub_path(cr);
  cairo_arc(cr, cx, cy, r, 0.0, 2.0 * M_PI);
  set_colour(cr, colour);
  cairo_fill(cr);
}

// A bar of a round length (1, 2 or 5 times a power of ten metres, about a fifth of the
// picture's width) with its length written beside it, in the strip below the map.
void draw_scale_bar(cairo_t* cr, const View& v) {
  const double want = 0.2 * v.width / v.scale;
  const double decade = std::pow(10.0, std::floor(std::log10(want)));
  const double metres = 5 * decade <= want ? 5 * decade : 2 * decade <= want ? 2 * decade : decade;
  const double x0 = 12.0, y = v.height - 0.5 * kScaleBarStrip, len = metres * v.scale;
  set_colour(cr, kBlack);
  cairo_set_line_width(cr, 2.0);
  cairo_set_line_cap(cr, CAIRO_LINE_CAP_BUTT);
  cairo_move_to(cr, x0, y - 5.0);
  cairo_line_to(cr, x0, y);
  cairo_line_to(cr, x0 + len, y);
  cairo_line_to(cr, x0 + len, y - 5.0);
  cairo_stroke(cr);
  char label[32];
  std::snprintf(label, sizeof label, "%g m", metres);
  cairo_select_font_face(cr, "sans-serif", CAIRO_FONT_SLANT_NORMAL, CAIRO_FONT_WEIGHT_NORMAL);
  cairo_set_font_size(cr, 13.0);
  cairo_move_to(cr, x0 + len + 8.0, y + 4.5);
  cairo_show_text(cr, label);
}

void draw(cairo_t* cr, const Scene& s, const View& v) {
  set_colour(cr, {255, 255, 255});
  cairo_paint(cr);
  for (const Box& b : s.world->zones.boxes()) fill_box(cr, v, b, kZone);  // impassable zones
  for (const Circle& c : s.world->zones.circles())
    fill_circle(cr, v.X(c.cx), v.Y(c.cy), c.r * v.scale, kZone);
  const Map& m = s.world->map;
  for (const Box& b : m.boxes()) fill_box(cr, v, b, kWall);
  set_colour(cr, kWall);
  cairo_set_line_width(cr, 2.0);
  cairo_set_line_cap(cr, CAIRO_LINE_CAP_ROUND);
  for (const Segment& g : m.segments()) {
    cairo_move_to(cr, v.X(g.x0), v.Y(g.y0));
    cairo_line_to(cr, v.X(g.x1), v.Y(g.y1));
    cairo_stroke(cr);
  }
  for (const Circle& c : m.circles()) fill_circle(cr, v.X(c.cx), v.Y(c.cy), c.r * v.scale, kWall);
  for (size_t j = 0; j < s.moving.size(); ++j) {
    const size_t k = j % s.world->moving.size();
    if (s.world->moving_hx[k] > 0.0f) {
      const float a = j < s.moving_angle.size() ? s.moving_angle[j] : 0.0f;
      fill_box(cr, v,
               {s.moving[j].x, s.moving[j].y, s.world->moving_hx[k], s.world->moving_hy[k], a},
               kMoving);
    } else {
      fill_circle(cr, v.X(s.moving[j].x), v.Y(s.moving[j].y), s.world->moving_r[k] * v.scale,
                  kMoving);
    }
  }
  cairo_set_line_width(cr, 1.5);
  cairo_set_line_join(cr, CAIRO_LINE_JOIN_ROUND);
  for (const Path& p : s.paths) {
    if (p.points.size() < 2) continue;
    cairo_move_to(cr, v.X(p.points[0].x), v.Y(p.points[0].y));
    for (size_t k = 1; k < p.points.size(); ++k)
      cairo_line_to(cr, v.X(p.points[k].x), v.Y(p.points[k].y));
    set_colour(cr, path_colour(p.env));
    cairo_stroke(cr);
  }
  // Each target: the arrival circle, lightly filled, and a dot at its centre, in its path's
  // colour.
  for (const Target& t : s.targets) {
    const Rgb c = path_colour(t.env);
    const double x = v.X(t.at.x), y = v.Y(t.at.y);
    cairo_new_sub_path(cr);
    cairo_arc(cr, x, y, s.arrival_radius * v.scale, 0.0, 2.0 * M_PI);
    set_colour(cr, c, 0.15);
    cairo_fill_preserve(cr);
    set_colour(cr, c);
    cairo_set_line_width(cr, 1.25);
    cairo_stroke(cr);
    fill_circle(cr, x, y, 2.5, c);
  }
  cairo_new_sub_path(cr);
  cairo_arc(cr, v.X(s.start.x), v.Y(s.start.y), s.robot_radius * v.scale, 0.0, 2.0 * M_PI);
  set_colour(cr, kBlack);
  cairo_set_line_width(cr, 2.0);
  cairo_stroke(cr);
  draw_scale_bar(cr, v);
}

struct SurfaceFree {
  void operator()(cairo_surface_t* s) const { cairo_surface_destroy(s); }
};
struct ContextFree {
  void operator()(cairo_t* c) const { cairo_destroy(c); }
};
using Surface = std::unique_ptr<cairo_surface_t, SurfaceFree>;
using Context = std::unique_ptr<cairo_t, ContextFree>;

cairo_status_t append(void* closure, const unsigned char* data, unsigned int length) {
  static_cast<std::string*>(closure)->append(reinterpret_cast<const char*>(data), length);
  return CAIRO_STATUS_SUCCESS;
}

void check(cairo_status_t status, const char* what) {
  if (status != CAIRO_STATUS_SUCCESS)
    throw std::runtime_error(std::string("picture: ") + what + ": " +
                             cairo_status_to_string(status));
}

void draw_on(cairo_surface_t* surface, const Scene& scene, const View& v) {
  check(cairo_surface_status(surface), "cannot create the surface");
  Context cr(cairo_create(surface));
  draw(cr.get(), scene, v);
  check(cairo_status(cr.get()), "drawing failed");
}

}  // namespace

Rgb path_colour(int env) {
  return kPalette[size_t(env < 0 ? -env : env) % 10];
}

View make_view(const Scene& s, int pixels) {
  Aabb b = s.world->map.bounds();
  auto grow = [&](float x0, float y0, float x1, float y1) {
    b.min_x = std::min(b.min_x, x0), b.max_x = std::max(b.max_x, x1);
    b.min_y = std::min(b.min_y, y0), b.max_y = std::max(b.max_y, y1);
  };
  for (const Box& z : s.world->zones.boxes()) {
    const float r = std::hypot(z.hx, z.hy);
    grow(z.cx - r, z.cy - r, z.cx + r, z.cy + r);
  }
  for (const Circle& z : s.world->zones.circles())
    grow(z.cx - z.r, z.cy - z.r, z.cx + z.r, z.cy + z.r);
  for (const auto& p : s.paths)
    for (const auto& q : p.points) grow(q.x, q.y, q.x, q.y);
  for (const auto& t : s.targets)
    grow(t.at.x - s.arrival_radius, t.at.y - s.arrival_radius, t.at.x + s.arrival_radius,
         t.at.y + s.arrival_radius);
  const double m = 0.2;
  const double span_x = std::max(double(b.max_x - b.min_x) + 2 * m, 1e-3);
  const double span_y = std::max(double(b.max_y - b.min_y) + 2 * m, 1e-3);
  View v;
  v.width = v.height = pixels;
  const double area_h = std::max(1, pixels - kScaleBarStrip);
  v.scale = std::min(pixels / span_x, area_h / span_y);
  // Centred in the area above the strip.
  v.min_x = b.min_x - m - 0.5 * (pixels / v.scale - span_x);
  v.max_y = b.max_y + m + 0.5 * (area_h / v.scale - span_y);
  return v;
}

std::string picture_png(const Scene& scene, int pixels) {
  const View v = make_view(scene, pixels);
  Surface surface(cairo_image_surface_create(CAIRO_FORMAT_RGB24, v.width, v.height));
  draw_on(surface.get(), scene, v);
  std::string out;
  check(cairo_surface_write_to_png_stream(surface.get(), append, &out), "PNG encoding failed");
  return out;
}

std::string picture_svg(const Scene& scene, int pixels) {
  const View v = make_view(scene, pixels);
  std::string out;
  Surface surface(cairo_svg_surface_create_for_stream(append, &out, v.width, v.height));
  cairo_svg_surface_set_document_unit(surface.get(), CAIRO_SVG_UNIT_PX);
  draw_on(surface.get(), scene, v);
  cairo_surface_finish(surface.get());  // writes the end of the document
  check(cairo_surface_status(surface.get()), "SVG output failed");
  return out;
}

namespace {
bool has_extension(const std::string& path, const std::string& ext) {
  return path.size() >= ext.size() && path.compare(path.size() - ext.size(), ext.size(), ext) == 0;
}
[[noreturn]] void unknown_format(const std::string& path) {
  throw std::runtime_error(path + ": unknown picture format (use .svg or .png)");
}
}  // namespace

void render_scene(const Scene& scene, const std::string& path, int pixels) {
  if (has_extension(path, ".svg"))
    write_file_atomic(path, picture_svg(scene, pixels));
  else if (has_extension(path, ".png"))
    write_file_atomic(path, picture_png(scene, pixels));
  else
    unknown_format(path);
}

void check_picture_path(const std::string& path) {
  if (!has_extension(path, ".svg") && !has_extension(path, ".png")) unknown_format(path);
  check_writable(path);
}

}  // namespace batchnav
