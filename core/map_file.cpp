#include "core/map_file.hpp"

#include <cairo.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>

#include "core/atomic_file.hpp"

namespace batchnav {

namespace {

[[noreturn]] void fail(const std::string& file, const std::string& what) {
  throw MapFileError(file + ": " + what);
}

void check_size(const std::string& path, long long w, long long h) {
  if (w < 1 || h < 1 || w > kMaxMapSide || h > kMaxMapSide || w * h > kMaxMapCells)
    fail(path, "image of " + std::to_string(w) + " x " + std::to_string(h) +
                   " pixels: each side must be 1-" + std::to_string(kMaxMapSide) + " and at most " +
                   std::to_string(kMaxMapCells) + " pixels in all");
}

// PGM header fields: whitespace-separated numbers, with '#' comments to the end of a line.
long long pgm_number(const std::string& path, const std::string& s, size_t& at) {
  for (;;) {
    while (at < s.size() && std::isspace(static_cast<unsigned char>(s[at]))) ++at;
    if (at < s.size() && s[at] == '#') {
      while (at < s.size() && s[at] != '\n') ++at;
      continue;
    }
    break;
  }
  if (at >= s.size() || !std::isdigit(static_cast<unsigned char>(s[at])))
    fail(path, "truncated or malformed PGM header");
  long long v = 0;
  while (at < s.size() && std::isdigit(static_cast<unsigned char>(s[at]))) {
    v = v * 10 + (s[at++] - '0');
    if (v > (1LL << 40)) fail(path, "PGM header number too large");
  }
  return v;
}

void read_pgm(const std::string& path, const std::string& s, int& w, int& h,
              std::vector<uint8_t>& gray) {
  const bool binary = s[1] == '5';
  size_t at = 2;
  const long long width = pgm_number(path, s, at), height = pgm_number(path, s, at);
  check_size(path, width, height);
  const long long maxval = pgm_number(path, s, at);
  if (maxval < 1 || maxval > 65535)
    fail(path, "PGM maxval " + std::to_string(maxval) + " is outside 1-65535");
  w = int(width), h = int(height);
  const size_t n = size_t(width) * size_t(height);
  gray.resize(n);
  auto scale = [&](long long v) {
    if (v > maxval) fail(path, "PGM pixel value " + std::to_string(v) + " above maxval");
    return uint8_t((v * 255 + maxval / 2) / maxval);
  };
  if (binary) {
    ++at;  // the single whitespace after maxval
    const size_t bytes = maxval > 255 ? 2 : 1;
    if (s.size() < at + n * bytes)
      fail(path, "PGM pixel data truncated: " + std::to_string(s.size() - std::min(at, s.size())) +
                     " bytes for " + std::to_string(n * bytes));
    for (size_t k = 0; k < n; ++k) {
      const auto* p = reinterpret_cast<const unsigned char*>(s.data() + at + k * bytes);
      gray[k] = scale(bytes == 2 ? ((static_cast<long long>(p[0]) << 8) | p[1]) : p[0]);
    }
  } else {
    for (size_t k = 0; k < n; ++k) gray[k] = scale(pgm_number(path, s, at));
  }
}

void read_png(const std::string& path, const std::string& s, int& w, int& h,
              std::vector<uint8_t>& gray, std::vector<uint8_t>& alpha) {
  // IHDR first: the size is checked before anything is decoded.
  if (s.size() < 24 || s.compare(12, 4, "IHDR") != 0) fail(path, "truncated PNG header");
  auto be32 = [&](size_t at) {
    const auto* p = reinterpret_cast<const unsigned char*>(s.data() + at);
    using ll = long long;
    return (ll(p[0]) << 24) | (ll(p[1]) << 16) | (ll(p[2]) << 8) | ll(p[3]);
  };
  check_size(path, be32(16), be32(20));
  cairo_surface_t* img = cairo_image_surface_create_from_png(path.c_str());
  const cairo_status_t st = cairo_surface_status(img);
  if (st != CAIRO_STATUS_SUCCESS) {
    cairo_surface_destroy(img);
    fail(path, std::string("cannot decode PNG: ") + cairo_status_to_string(st));
  }
  cairo_surface_flush(img);
  w = cairo_image_surface_get_width(img), h = cairo_image_surface_get_height(img);
  const int stride = cairo_image_surface_get_stride(img);
  const cairo_format_t fmt = cairo_image_surface_get_format(img);
  const unsigned char* data = cairo_image_surface_get_data(img);
  gray.resize(size_t(w) * size_t(h));
  alpha.assign(gray.size(), 255);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const size_t k = size_t(y) * size_t(w) + size_t(x);
      if (fmt == CAIRO_FORMAT_A8) {
        gray[k] = 0, alpha[k] = data[size_t(y) * size_t(stride) + size_t(x)];
        continue;
      }
      uint32_t px;
      std::memcpy(&px, data + size_t(y) * size_t(stride) + 4 * size_t(x), 4);
      const unsigned a = fmt == CAIRO_FORMAT_ARGB32 ? (px >> 24) & 255u : 255u;
      unsigned r = (px >> 16) & 255u, g = (px >> 8) & 255u, b = px & 255u;
      if (a > 0 && a < 255) {  // un-premultiply
        r = std::min(255u, (r * 255u + a / 2) / a), g = std::min(255u, (g * 255u + a / 2) / a);
        b = std::min(255u, (b * 255u + a / 2) / a);
      }
      gray[k] = uint8_t((r + g + b) / 3), alpha[k] = uint8_t(a);
    }
  cairo_surface_destroy(img);
}

double number(const YAML::Node& n, const std::string& path, const std::string& key) {
  double v;
  try {
    v = n.as<double>();
  } catch (const YAML::Exception&) {
    fail(path, "line " + std::to_string(n.Mark().line + 1) + ": " + key + " = '" +
                   (n.IsScalar() ? n.Scalar() : std::string("(not a number)")) +
                   "' is not a number");
  }
  if (!std::isfinite(v))
    fail(path, "line " + std::to_string(n.Mark().line + 1) + ": " + key + " = " + n.Scalar() +
                   " is not a finite number");
  return v;
}

}  // namespace

void read_gray_image(const std::string& path, int& width, int& height, std::vector<uint8_t>& gray,
                     std::vector<uint8_t>& alpha) {
  std::ifstream in(path, std::ios::binary);
  if (!in) fail(path, "cannot open the image (" + std::string(std::strerror(errno)) + ")");
  const std::string s((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (s.size() >= 2 && s[0] == 'P' && (s[1] == '5' || s[1] == '2')) {
    read_pgm(path, s, width, height, gray);
    alpha.assign(gray.size(), 255);
  } else if (s.size() >= 8 && s.compare(0, 8, "\x89PNG\r\n\x1a\n") == 0) {
    read_png(path, s, width, height, gray, alpha);
  } else {
    fail(path, "not a PGM (P5 or P2) or PNG image");
  }
}

OccupancyGrid load_map_yaml(const std::string& path) {
  YAML::Node y;
  try {
    y = YAML::LoadFile(path);
  } catch (const YAML::BadFile&) {
    fail(path, "cannot open the map file");
  } catch (const YAML::Exception& e) {
    fail(path, "line " + std::to_string(e.mark.line + 1) + ": " + e.msg);
  }
  if (!y.IsMap())
    fail(path, "not a map_server YAML file (expected keys image, resolution, origin)");
  static const char* kKeys[] = {"image",           "resolution",  "origin", "negate",
                                "occupied_thresh", "free_thresh", "mode"};
  for (const auto& kv : y) {
    const std::string k = kv.first.as<std::string>();
    if (std::find(std::begin(kKeys), std::end(kKeys), k) == std::end(kKeys))
      std::fprintf(stderr, "warning: %s: line %d: key '%s' is not a map_server key; ignored\n",
                   path.c_str(), kv.first.Mark().line + 1, k.c_str());
  }
  for (const char* k : {"image", "resolution", "origin"})
    if (!y[k]) fail(path, std::string("missing key '") + k + "'");

  OccupancyGrid g;
  const double res = number(y["resolution"], path, "resolution");
  if (!(res > 0.0) || res > 1e3)
    fail(path, "resolution = " + y["resolution"].Scalar() +
                   " must be above 0 and at most 1000 (m per cell)");
  g.resolution = float(res);
  const YAML::Node o = y["origin"];
  if (!o.IsSequence() || o.size() != 3)
    fail(path, "line " + std::to_string(o.Mark().line + 1) + ": origin must be [x, y, yaw]");
  g.origin_x = float(number(o[0], path, "origin[0]"));
  g.origin_y = float(number(o[1], path, "origin[1]"));
  if (number(o[2], path, "origin[2]") != 0.0)
    fail(path, "origin yaw = " + o[2].Scalar() +
                   ": rotated maps are not supported (rotate the image, or use yaw 0)");
  const double occ =
      y["occupied_thresh"] ? number(y["occupied_thresh"], path, "occupied_thresh") : 0.65;
  const double fre = y["free_thresh"] ? number(y["free_thresh"], path, "free_thresh") : 0.196;
  if (occ < 0.0 || occ > 1.0 || fre < 0.0 || fre > 1.0 || fre > occ)
    fail(path, "free_thresh = " + std::to_string(fre) + " and occupied_thresh = " +
                   std::to_string(occ) + " must satisfy 0 <= free_thresh <= occupied_thresh <= 1");
  bool negate = false;
  if (y["negate"]) {
    const std::string t = y["negate"].Scalar();
    if (t == "0" || t == "false")
      negate = false;
    else if (t == "1" || t == "true")
      negate = true;
    else
      fail(path, "negate = '" + t + "' must be 0 or 1");
  }
  const std::string mode = y["mode"] ? y["mode"].Scalar() : "trinary";
  if (mode != "trinary" && mode != "scale" && mode != "raw")
    fail(path, "mode = '" + mode + "' must be trinary, scale or raw");

  std::filesystem::path image = y["image"].Scalar();
  if (image.empty()) fail(path, "image is empty");
  if (image.is_relative()) image = std::filesystem::path(path).parent_path() / image;
  int w = 0, h = 0;
  std::vector<uint8_t> gray, alpha;
  read_gray_image(image.string(), w, h, gray, alpha);

  g.width = w, g.height = h;
  g.value.resize(size_t(w) * size_t(h));
  for (int row = 0; row < h; ++row)
    for (int i = 0; i < w; ++i) {
      const size_t src = size_t(row) * size_t(w) + size_t(i);
      const unsigned x = gray[src];
      int8_t v;
      if (mode == "raw") {
        v = x > 100 ? int8_t(-1) : int8_t(x);
      } else {
        const double p = negate ? x / 255.0 : (255.0 - x) / 255.0;
        if (mode == "scale" && alpha[src] < 255)
          v = -1;
        else if (p > occ)
          v = 100;
        else if (p < fre)
          v = 0;
        else if (mode == "scale")
          v = int8_t(99.0 * (p - fre) / (occ - fre));
        else
          v = -1;
      }
      g.value[size_t(h - 1 - row) * size_t(w) + size_t(i)] = v;  // image top = grid top
    }
  return g;
}

std::string save_map_yaml(const OccupancyGrid& g, const std::string& yaml_path) {
  const std::filesystem::path yp(yaml_path);
  const std::filesystem::path image = yp.parent_path() / (yp.stem().string() + ".pgm");
  std::string pgm =
      "P5\n# batchnav map\n" + std::to_string(g.width) + " " + std::to_string(g.height) + "\n255\n";
  const size_t head = pgm.size();
  pgm.resize(head + g.value.size());
  for (int row = 0; row < g.height; ++row)
    for (int i = 0; i < g.width; ++i) {
      const int8_t v = g.at(i, g.height - 1 - row);
      pgm[head + size_t(row) * size_t(g.width) + size_t(i)] = char(v < 0     ? 205
                                                                   : v >= 65 ? 0
                                                                   : v <= 25 ? 254
                                                                             : 205);
    }
  write_file_atomic(image.string(), pgm);
  std::ostringstream y;
  y.precision(9);
  y << "image: " << image.filename().string() << "\nmode: trinary\nresolution: " << g.resolution
    << "\norigin: [" << g.origin_x << ", " << g.origin_y << ", 0]\nnegate: 0\n"
    << "occupied_thresh: 0.65\nfree_thresh: 0.196\n";
  write_file_atomic(yaml_path, y.str());
  return image.string();
}

}  // namespace batchnav
