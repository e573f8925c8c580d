#include "app/render.hpp"

#include <zlib.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <sstream>
#include <stdexcept>

#include "core/atomic_file.hpp"

namespace batchnav {

namespace {

struct Rgb {
  uint8_t r, g, b;
};

const Rgb kPalette[] = {{31, 119, 180},  {255, 127, 14}, {44, 160, 44},   {214, 39, 40},
                        {148, 103, 189}, {140, 86, 75},  {227, 119, 194}, {127, 127, 127},
                        {188, 189, 34},  {23, 190, 207}};

std::string hex(Rgb c) {
  char buf[8];
  std::snprintf(buf, sizeof buf, "#%02x%02x%02x", c.r, c.g, c.b);
  return buf;
}

// Box corners in world coordinates.
void box_corners(const Box& b, Vec2 out[4]) {
  const float c = std::cos(b.angle), s = std::sin(b.angle);
  const float lx[4] = {-b.hx, b.hx, b.hx, -b.hx}, ly[4] = {-b.hy, -b.hy, b.hy, b.hy};
  for (int i = 0; i < 4; ++i) out[i] = {b.cx + c * lx[i] - s * ly[i], b.cy + s * lx[i] + c * ly[i]};
}

Box moving_box(const Scene& s, size_t j) {
  const size_t k = j % s.world->moving.size();
  const float a = j < s.moving_angle.size() ? s.moving_angle[j] : 0.0f;
  return {s.moving[j].x, s.moving[j].y, s.world->moving_hx[k], s.world->moving_hy[k], a};
}

struct View {
  Aabb box;
  float scale;
  int px;
  float X(float x) const { return (x - box.min_x) * scale; }
  float Y(float y) const { return (box.max_y - y) * scale; }
};

View make_view(const Scene& s, int pixels) {
  Aabb b = s.world->map.bounds();
  auto grow = [&](Vec2 p) {
    b.min_x = std::min(b.min_x, p.x), b.max_x = std::max(b.max_x, p.x);
    b.min_y = std::min(b.min_y, p.y), b.max_y = std::max(b.max_y, p.y);
  };
  for (const auto& p : s.paths)
    for (const auto& q : p.points) grow(q);
  for (const auto& t : s.targets) grow(t);
  const float m = 0.2f;
  b = {b.min_x - m, b.min_y - m, b.max_x + m, b.max_y + m};
  const float span = std::max(b.max_x - b.min_x, b.max_y - b.min_y);
  return {b, float(pixels) / span, pixels};
}

std::string svg(const Scene& s, const View& v) {
  std::ostringstream os;
  os.precision(5);
  const Map& m = s.world->map;
  os << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << v.px << "\" height=\"" << v.px
     << "\" viewBox=\"0 0 " << v.px << " " << v.px
     << "\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
  for (const Box& b : s.world->zones.boxes()) {  // impassable zones
    Vec2 c[4];
    box_corners(b, c);
    os << "<polygon fill=\"#9ecae1\" points=\"";
    for (auto& p : c) os << v.X(p.x) << "," << v.Y(p.y) << " ";
    os << "\"/>\n";
  }
  for (const Circle& c : s.world->zones.circles())
    os << "<circle fill=\"#9ecae1\" cx=\"" << v.X(c.cx) << "\" cy=\"" << v.Y(c.cy) << "\" r=\""
       << c.r * v.scale << "\"/>\n";
  for (const Box& b : m.boxes()) {
    Vec2 c[4];
    box_corners(b, c);
    os << "<polygon fill=\"#444\" points=\"";
    for (auto& p : c) os << v.X(p.x) << "," << v.Y(p.y) << " ";
    os << "\"/>\n";
  }
  for (const Segment& g : m.segments())
    os << "<line stroke=\"#444\" stroke-width=\"2\" x1=\"" << v.X(g.x0) << "\" y1=\"" << v.Y(g.y0)
       << "\" x2=\"" << v.X(g.x1) << "\" y2=\"" << v.Y(g.y1) << "\"/>\n";
  for (const Circle& c : m.circles())
    os << "<circle fill=\"#444\" cx=\"" << v.X(c.cx) << "\" cy=\"" << v.Y(c.cy) << "\" r=\""
       << c.r * v.scale << "\"/>\n";
  for (size_t j = 0; j < s.moving.size(); ++j) {
    const size_t k = j % s.world->moving.size();
    if (s.world->moving_hx[k] > 0.0f) {
      Vec2 c[4];
      box_corners(moving_box(s, j), c);
      os << "<polygon fill=\"#999\" points=\"";
      for (auto& p : c) os << v.X(p.x) << "," << v.Y(p.y) << " ";
      os << "\"/>\n";
    } else {
      os << "<circle fill=\"#999\" cx=\"" << v.X(s.moving[j].x) << "\" cy=\"" << v.Y(s.moving[j].y)
         << "\" r=\"" << s.world->moving_r[k] * v.scale << "\"/>\n";
    }
  }
  for (const auto& p : s.paths) {
    if (p.points.size() < 2) continue;
    os << "<polyline fill=\"none\" stroke-width=\"1.5\" stroke=\"" << hex(kPalette[p.env % 10])
       << "\" points=\"";
    for (const auto& q : p.points) os << v.X(q.x) << "," << v.Y(q.y) << " ";
    os << "\"/>\n";
  }
  for (const auto& t : s.targets)
    os << "<circle fill=\"none\" stroke=\"#d62728\" stroke-width=\"2\" cx=\"" << v.X(t.x)
       << "\" cy=\"" << v.Y(t.y) << "\" r=\"4\"/>\n";
  os << "<circle fill=\"none\" stroke=\"black\" stroke-width=\"2\" cx=\"" << v.X(s.start.x)
     << "\" cy=\"" << v.Y(s.start.y) << "\" r=\"" << s.robot_radius * v.scale << "\"/>\n</svg>\n";
  return os.str();
}

// A minimal rasteriser: every primitive is drawn by testing pixel centres in its bounding box.
struct Canvas {
  int w, h;
  std::vector<uint8_t> rgb;
  Canvas(int w_, int h_) : w(w_), h(h_), rgb(size_t(w_) * h_ * 3, 255) {}
  void put(int x, int y, Rgb c) {
    if (x < 0 || y < 0 || x >= w || y >= h) return;
    uint8_t* p = &rgb[(size_t(y) * w + x) * 3];
    p[0] = c.r, p[1] = c.g, p[2] = c.b;
  }
  void polygon(const Vec2* p, int n, Rgb c) {  // convex, pixel coordinates
    float x0 = p[0].x, x1 = p[0].x, y0 = p[0].y, y1 = p[0].y;
    for (int i = 1; i < n; ++i)
      x0 = std::min(x0, p[i].x), x1 = std::max(x1, p[i].x), y0 = std::min(y0, p[i].y),
      y1 = std::max(y1, p[i].y);
    for (int y = int(std::floor(y0)); y <= int(std::ceil(y1)); ++y)
      for (int x = int(std::floor(x0)); x <= int(std::ceil(x1)); ++x) {
        const float qx = x + 0.5f, qy = y + 0.5f;
        bool pos = false, neg = false;
        for (int i = 0; i < n; ++i) {
          const Vec2 a = p[i], b = p[(i + 1) % n];
          const float cr = (b.x - a.x) * (qy - a.y) - (b.y - a.y) * (qx - a.x);
          pos |= cr > 0, neg |= cr < 0;
        }
        if (!(pos && neg)) put(x, y, c);
      }
  }
  void disc(float cx, float cy, float r, Rgb c, float ring = -1.0f) {
    for (int y = int(cy - r - 1); y <= int(cy + r + 1); ++y)
      for (int x = int(cx - r - 1); x <= int(cx + r + 1); ++x) {
        const float d = std::hypot(x + 0.5f - cx, y + 0.5f - cy);
        if (d <= r && (ring < 0 || d >= r - ring)) put(x, y, c);
      }
  }
  void line(float ax, float ay, float bx, float by, float width, Rgb c) {
    const float dx = bx - ax, dy = by - ay, len2 = dx * dx + dy * dy;
    const float r = 0.5f * width;
    for (int y = int(std::min(ay, by) - r - 1); y <= int(std::max(ay, by) + r + 1); ++y)
      for (int x = int(std::min(ax, bx) - r - 1); x <= int(std::max(ax, bx) + r + 1); ++x) {
        const float qx = x + 0.5f - ax, qy = y + 0.5f - ay;
        const float t = len2 > 0 ? std::clamp((qx * dx + qy * dy) / len2, 0.0f, 1.0f) : 0.0f;
        if (std::hypot(qx - t * dx, qy - t * dy) <= r) put(x, y, c);
      }
  }
};

void put_u32(std::string& s, uint32_t v) {
  for (int k = 3; k >= 0; --k) s.push_back(char((v >> (8 * k)) & 0xFF));
}

void chunk(std::string& out, const char* type, const std::string& data) {
  put_u32(out, uint32_t(data.size()));
  std::string body = std::string(type, 4) + data;
  out += body;
  put_u32(out, uint32_t(crc32(0, reinterpret_cast<const Bytef*>(body.data()), uInt(body.size()))));
}

std::string png(const Scene& s, const View& v) {
  Canvas cv(v.px, v.px);
  const Rgb wall{68, 68, 68}, moving{153, 153, 153}, target{214, 39, 40}, black{0, 0, 0};
  const Rgb zone{158, 202, 225};
  for (const Box& b : s.world->zones.boxes()) {
    Vec2 c[4];
    box_corners(b, c);
    for (auto& p : c) p = {v.X(p.x), v.Y(p.y)};
    cv.polygon(c, 4, zone);
  }
  for (const Circle& c : s.world->zones.circles())
    cv.disc(v.X(c.cx), v.Y(c.cy), c.r * v.scale, zone);
  const Map& m = s.world->map;
  for (const Box& b : m.boxes()) {
    Vec2 c[4];
    box_corners(b, c);
    for (auto& p : c) p = {v.X(p.x), v.Y(p.y)};
    cv.polygon(c, 4, wall);
  }
  for (const Segment& g : m.segments())
    cv.line(v.X(g.x0), v.Y(g.y0), v.X(g.x1), v.Y(g.y1), 2, wall);
  for (const Circle& c : m.circles()) cv.disc(v.X(c.cx), v.Y(c.cy), c.r * v.scale, wall);
  for (size_t j = 0; j < s.moving.size(); ++j) {
    const size_t k = j % s.world->moving.size();
    if (s.world->moving_hx[k] > 0.0f) {
      Vec2 c[4];
      box_corners(moving_box(s, j), c);
      for (auto& p : c) p = {v.X(p.x), v.Y(p.y)};
      cv.polygon(c, 4, moving);
    } else {
      cv.disc(v.X(s.moving[j].x), v.Y(s.moving[j].y), s.world->moving_r[k] * v.scale, moving);
    }
  }
  for (const auto& p : s.paths)
    for (size_t k = 1; k < p.points.size(); ++k)
      cv.line(v.X(p.points[k - 1].x), v.Y(p.points[k - 1].y), v.X(p.points[k].x),
              v.Y(p.points[k].y), 1.5f, kPalette[p.env % 10]);
  for (const auto& t : s.targets) cv.disc(v.X(t.x), v.Y(t.y), 4, target, 2);
  cv.disc(v.X(s.start.x), v.Y(s.start.y), s.robot_radius * v.scale, black, 2);

  std::string raw;
  raw.reserve(cv.rgb.size() + size_t(cv.h));
  for (int y = 0; y < cv.h; ++y) {
    raw.push_back('\0');  // filter: none
    raw.append(reinterpret_cast<const char*>(&cv.rgb[size_t(y) * cv.w * 3]), size_t(cv.w) * 3);
  }
  uLongf zlen = compressBound(uLong(raw.size()));
  std::string z(zlen, '\0');
  if (compress2(reinterpret_cast<Bytef*>(z.data()), &zlen,
                reinterpret_cast<const Bytef*>(raw.data()), uLong(raw.size()), 6) != Z_OK)
    throw std::runtime_error("png: compression failed");
  z.resize(zlen);
  std::string out = "\x89PNG\r\n\x1a\n";
  std::string ihdr;
  put_u32(ihdr, uint32_t(cv.w));
  put_u32(ihdr, uint32_t(cv.h));
  ihdr += std::string("\x08\x02\x00\x00\x00", 5);  // 8-bit RGB
  chunk(out, "IHDR", ihdr);
  chunk(out, "IDAT", z);
  chunk(out, "IEND", "");
  return out;
}

}  // namespace

void render_scene(const Scene& scene, const std::string& path, int pixels) {
  const View v = make_view(scene, pixels);
  auto ends_with = [&](const char* ext) {
    const std::string e = ext;
    return path.size() >= e.size() && path.compare(path.size() - e.size(), e.size(), e) == 0;
  };
  if (ends_with(".svg"))
    write_file_atomic(path, svg(scene, v));
  else if (ends_with(".png"))
    write_file_atomic(path, png(scene, v));
  else
    throw std::runtime_error(path + ": unknown picture format (use .svg or .png)");
}

}  // namespace batchnav
