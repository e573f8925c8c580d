#include "core/lidar.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "core/rng.hpp"

namespace batchnav {

namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

// A direction component too close to zero would make 0 * inf = NaN in the slab test.
inline float safe_reciprocal(float d) {
  const float tiny = 1e-20f;
  return 1.0f / (std::fabs(d) < tiny ? std::copysign(tiny, d) : d);
}

}  // namespace

Lidar::Lidar(const LidarSpec& spec) : spec_(spec) {
  auto fail = [](const std::string& m) { throw std::invalid_argument("sensor: " + m); };
  if (spec.n_rays < 1 || spec.n_rays > kMaxRays)
    fail("n_rays = " + std::to_string(spec.n_rays) + " is outside [1, " + std::to_string(kMaxRays) + "]");
  if (spec.pool < 1 || spec.n_rays % spec.pool != 0)
    fail("pool = " + std::to_string(spec.pool) + " must be >= 1 and divide n_rays = " +
         std::to_string(spec.n_rays));
  if (!(spec.fov_deg > 0.0f && spec.fov_deg <= 360.0f)) fail("fov_deg must be in (0, 360]");
  if (!(spec.range_min >= 0.0f && spec.range_max > spec.range_min))
    fail("need 0 <= range_min < range_max");
  if (!(spec.noise_sigma >= 0.0f) || !std::isfinite(spec.noise_sigma)) fail("noise must be >= 0");
  if (!std::isfinite(spec.no_return)) fail("no_return must be finite");

  padded_ = (spec.n_rays + 15) / 16 * 16;
  angle_.assign(padded_, 0.0f);
  ray_c_.assign(padded_, 1.0f);
  ray_s_.assign(padded_, 0.0f);
  const bool full = spec.fov_deg >= 360.0f - 1e-4f;
  const double fov = double(spec.fov_deg) * std::numbers::pi / 180.0;
  for (int k = 0; k < spec.n_rays; ++k) {
    double a;
    if (full)
      a = fov * k / spec.n_rays;
    else
      a = spec.n_rays == 1 ? 0.0 : -0.5 * fov + fov * k / (spec.n_rays - 1);
    angle_[k] = float(a);
    ray_c_[k] = float(std::cos(a));
    ray_s_[k] = float(std::sin(a));
  }
  // Padding rays duplicate ray 0 so they never produce NaN; their results are ignored.
  for (int k = spec.n_rays; k < padded_; ++k) {
    angle_[k] = angle_[0];
    ray_c_[k] = ray_c_[0];
    ray_s_[k] = ray_s_[0];
  }
}

void Lidar::cast(const Map& map, const CircleSpan& moving, float ox, float oy, float c, float s,
                 float* __restrict dist) const {
  const int n = padded_;
  alignas(64) float dx[kMaxRays], dy[kMaxRays], ix[kMaxRays], iy[kMaxRays];
  const float* __restrict rc = ray_c_.data();
  const float* __restrict rs = ray_s_.data();
  const float rmax = spec_.range_max, rmax2 = rmax * rmax;

#pragma omp simd
  for (int k = 0; k < n; ++k) {
    dx[k] = c * rc[k] - s * rs[k];
    dy[k] = s * rc[k] + c * rs[k];
    ix[k] = safe_reciprocal(dx[k]);
    iy[k] = safe_reciprocal(dy[k]);
    dist[k] = kInf;
  }

  for (const Aabb& b : map.aabbs()) {
    if (squared_distance_point_aabb(ox, oy, b) > rmax2) continue;
    const float x0 = b.min_x - ox, x1 = b.max_x - ox, y0 = b.min_y - oy, y1 = b.max_y - oy;
#pragma omp simd
    for (int k = 0; k < n; ++k) {
      const float tx0 = x0 * ix[k], tx1 = x1 * ix[k], ty0 = y0 * iy[k], ty1 = y1 * iy[k];
      const float tmin = std::max(std::min(tx0, tx1), std::min(ty0, ty1));
      const float tmax = std::min(std::max(tx0, tx1), std::max(ty0, ty1));
      const float hit = std::max(tmin, 0.0f);
      dist[k] = (tmax >= hit && hit < dist[k]) ? hit : dist[k];
    }
  }

  for (const Map::OrientedBox& b : map.oriented_boxes()) {
    if (squared_distance_point_aabb(ox, oy, b.bounds) > rmax2) continue;
    const float rx = ox - b.cx, ry = oy - b.cy;
    const float lx = rx * b.ux + ry * b.uy, ly = -rx * b.uy + ry * b.ux;
    const float x0 = -b.hx - lx, x1 = b.hx - lx, y0 = -b.hy - ly, y1 = b.hy - ly;
    const float ux = b.ux, uy = b.uy;
#pragma omp simd
    for (int k = 0; k < n; ++k) {
      const float lix = safe_reciprocal(dx[k] * ux + dy[k] * uy);
      const float liy = safe_reciprocal(dy[k] * ux - dx[k] * uy);
      const float tx0 = x0 * lix, tx1 = x1 * lix, ty0 = y0 * liy, ty1 = y1 * liy;
      const float tmin = std::max(std::min(tx0, tx1), std::min(ty0, ty1));
      const float tmax = std::min(std::max(tx0, tx1), std::max(ty0, ty1));
      const float hit = std::max(tmin, 0.0f);
      dist[k] = (tmax >= hit && hit < dist[k]) ? hit : dist[k];
    }
  }

  const auto& segs = map.segments();
  const auto& sbounds = map.segment_bounds();
  for (size_t j = 0; j < segs.size(); ++j) {
    if (squared_distance_point_aabb(ox, oy, sbounds[j]) > rmax2) continue;
    const Segment& g = segs[j];
    const float ex = g.x1 - g.x0, ey = g.y1 - g.y0, qx = g.x0 - ox, qy = g.y0 - oy;
    const float q_cross_e = qx * ey - qy * ex;
#pragma omp simd
    for (int k = 0; k < n; ++k) {
      const float denom = dx[k] * ey - dy[k] * ex;
      const float inv = safe_reciprocal(denom);
      const float t = q_cross_e * inv;
      const float u = (qx * dy[k] - qy * dx[k]) * inv;
      const bool ok = std::fabs(denom) > 1e-12f && t >= 0.0f && u >= 0.0f && u <= 1.0f;
      dist[k] = (ok && t < dist[k]) ? t : dist[k];
    }
  }

  auto circle = [&](float cx, float cy, float r) {
    const float px = ox - cx, py = oy - cy;
    const float reach = rmax + r;
    if (px * px + py * py > reach * reach) return;
    const float cc = px * px + py * py - r * r;
#pragma omp simd
    for (int k = 0; k < n; ++k) {
      const float b = px * dx[k] + py * dy[k];
      const float disc = b * b - cc;
      const float root = std::sqrt(std::max(disc, 0.0f));
      const float far = -b + root;
      const float hit = std::max(-b - root, 0.0f);
      const bool ok = disc >= 0.0f && far >= 0.0f;
      dist[k] = (ok && hit < dist[k]) ? hit : dist[k];
    }
  };
  for (const Circle& ci : map.circles()) circle(ci.cx, ci.cy, ci.r);
  for (int j = 0; j < moving.n; ++j) circle(moving.cx[j], moving.cy[j], moving.r[j]);
}

void Lidar::to_readings(const float* __restrict dist, uint32_t noise_word, float* __restrict out) const {
  alignas(64) float r[kMaxRays];
  const int n = spec_.n_rays;
  const float rmin = spec_.range_min, rmax = spec_.range_max, none = spec_.no_return;
  const float sigma = spec_.noise_sigma;
  if (sigma > 0.0f) {
#pragma omp simd
    for (int k = 0; k < n; ++k) {
      const float noisy = dist[k] + sigma * noise_normal(noise_word + uint32_t(k) * 0x9E3779B9u);
      r[k] = dist[k] <= rmax ? std::min(std::max(noisy, rmin), rmax) : none;
    }
  } else {
#pragma omp simd
    for (int k = 0; k < n; ++k)
      r[k] = dist[k] <= rmax ? std::min(std::max(dist[k], rmin), rmax) : none;
  }
  const int p = spec_.pool;
  if (p == 1) {
    std::copy(r, r + n, out);
    return;
  }
  for (int j = 0; j < n / p; ++j) out[j] = *std::min_element(r + j * p, r + (j + 1) * p);
}

double cast_ray_reference(const Map& map, const CircleSpan& moving, double ox, double oy, double dx,
                          double dy, double max_range) {
  double best = std::numeric_limits<double>::infinity();
  auto consider = [&](double t) {
    if (t >= 0.0 && t <= max_range && t < best) best = t;
  };
  // Segment hit as in any textbook: o + t d = p0 + u (p1 - p0).
  auto segment = [&](double x0, double y0, double x1, double y1) {
    const double ex = x1 - x0, ey = y1 - y0;
    const double denom = dx * ey - dy * ex;
    if (std::fabs(denom) < 1e-15) return;
    const double qx = x0 - ox, qy = y0 - oy;
    const double t = (qx * ey - qy * ex) / denom;
    const double u = (qx * dy - qy * dx) / denom;
    if (u >= 0.0 && u <= 1.0) consider(t);
  };
  for (const Segment& s : map.segments()) segment(s.x0, s.y0, s.x1, s.y1);
  for (const Box& b : map.boxes()) {
    const double c = std::cos(double(b.angle)), s = std::sin(double(b.angle));
    double px[4], py[4];
    const double lx[4] = {-b.hx, b.hx, b.hx, -b.hx}, ly[4] = {-b.hy, -b.hy, b.hy, b.hy};
    for (int i = 0; i < 4; ++i) {
      px[i] = b.cx + c * lx[i] - s * ly[i];
      py[i] = b.cy + s * lx[i] + c * ly[i];
    }
    // Origin inside the box counts as a hit at 0.
    const double rx = ox - b.cx, ry = oy - b.cy;
    if (std::fabs(rx * c + ry * s) <= b.hx && std::fabs(-rx * s + ry * c) <= b.hy) consider(0.0);
    for (int i = 0; i < 4; ++i) segment(px[i], py[i], px[(i + 1) % 4], py[(i + 1) % 4]);
  }
  auto circle = [&](double cx, double cy, double r) {
    const double px = ox - cx, py = oy - cy;
    const double b = px * dx + py * dy, cc = px * px + py * py - r * r;
    const double disc = b * b - cc;
    if (disc < 0.0) return;
    if (cc <= 0.0) return consider(0.0);
    consider(-b - std::sqrt(disc));
  };
  for (const Circle& c : map.circles()) circle(c.cx, c.cy, c.r);
  for (int j = 0; j < moving.n; ++j) circle(moving.cx[j], moving.cy[j], moving.r[j]);
  return best;
}

}  // namespace batchnav
