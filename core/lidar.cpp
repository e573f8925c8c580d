#include "core/lidar.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <string>
#if defined(__AVX512F__)
#include <immintrin.h>
#endif

#include "core/box2d_bridge.hpp"
#include "core/fastmath.hpp"
#include "core/rng.hpp"
#include "core/simd16.hpp"

namespace batchnav {

namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();
constexpr int kCullAbove = 24;

// A direction component too close to zero would make 0 * inf = NaN in the slab test.
inline float safe_reciprocal(float d) {
  const float tiny = 1e-20f;
  return 1.0f / (std::fabs(d) < tiny ? std::copysign(tiny, d) : d);
}

}  // namespace

Lidar::Lidar(const LidarSpec& spec) : spec_(spec) {
  auto fail = [](const std::string& m) { throw std::invalid_argument("sensor: " + m); };
  if (spec.n_rays < 1 || spec.n_rays > kMaxRays)
    fail("n_rays = " + std::to_string(spec.n_rays) + " is outside [1, " + std::to_string(kMaxRays) +
         "]");
  if (spec.pool < 1 || spec.n_rays % spec.pool != 0)
    fail("pool = " + std::to_string(spec.pool) +
         " must be >= 1 and divide n_rays = " + std::to_string(spec.n_rays));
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

namespace {

// A block of up to four V16 vectors (core/simd16.hpp) stays in registers across the whole loop
// over colliders, so the running minimum never goes through memory.
using namespace simd;

// noise_normal (rng.hpp) for 16 words at once, the same operations lane by lane.
inline V16 noise_normal16(V16U x) {
  x ^= x >> 16;
  x *= 0x7feb352du;
  x ^= x >> 15;
  x *= 0x846ca68bu;
  x ^= x >> 16;
#if defined(__AVX512VNNI__)
  // The four bytes' sum in one instruction: a dot product of the bytes with 1, 1, 1, 1.
  const __m512i bytes_sum =
      _mm512_dpbusd_epi32(_mm512_setzero_si512(), __m512i(x), _mm512_set1_epi8(1));
  const V16 sum = __builtin_convertvector(V16U(bytes_sum), V16);
#else
  const V16U pairs = (x & 0x00FF00FFu) + ((x >> 8) & 0x00FF00FFu);
  const V16 sum = __builtin_convertvector((pairs & 0xFFFFu) + (pairs >> 16), V16);
#endif
  return (sum - 510.0f) * 0.006765875086793228f;
}

inline V16 vsqrt(V16 v) {
  for (int l = 0; l < 16; ++l) v[l] = std::sqrt(v[l]);
  return v;
}
inline V16 safe_reciprocal16(V16 d) {
  const V16 tiny = splat(1e-20f);
  const V16 a = d < 0.0f ? -d : d;
  return 1.0f / (a < tiny ? (d < 0.0f ? -tiny : tiny) : d);
}

inline V16 as_v16(float x) {
  return splat(x);
}
inline V16 as_v16(V16 x) {
  return x;
}

// Slab test of NV vectors of rays against one box, in the box's frame: the box spans
// [x0, x1] x [y0, y1] relative to the ray origin (one origin: floats; one per lane: vectors);
// ix, iy are the reciprocal directions.
template <int NV, class B>
[[gnu::always_inline]] inline void slab(B x0, B x1, B y0, B y1, const V16* ix, const V16* iy,
                                        V16* dist) {
  const V16 vx0 = as_v16(x0), vx1 = as_v16(x1), vy0 = as_v16(y0), vy1 = as_v16(y1);
  const V16 zero = splat(0.0f), inf = splat(kInf);
  for (int j = 0; j < NV; ++j) {
    const V16 tx0 = vx0 * ix[j], tx1 = vx1 * ix[j], ty0 = vy0 * iy[j], ty1 = vy1 * iy[j];
    const V16 tmin = vmax(vmin(tx0, tx1), vmin(ty0, ty1));
    const V16 tmax = vmin(vmax(tx0, tx1), vmax(ty0, ty1));
    const V16 hit = vmax(tmin, zero);
    dist[j] = vmin(dist[j], tmax >= hit ? hit : inf);
  }
}

// Distance to the boundary of the room (x0, x1) x (y0, y1) (relative to the origin, which is
// inside) along a ray with reciprocal direction (ix, iy). The same products the slab test of
// the wall that the ray meets first computes, so the result has the same bits.
inline V16 room_exit(V16 x0, V16 x1, V16 y0, V16 y1, V16 ix, V16 iy) {
  const V16 zero = splat(0.0f);
  const V16 tx = (ix > zero ? x1 : x0) * ix, ty = (iy > zero ? y1 : y0) * iy;
  return vmin(tx, ty);
}

// A circle of radius r centred at (-px, -py) relative to the ray origin (floats for one origin,
// vectors for one per lane, as in slab).
template <int NV, class B>
[[gnu::always_inline]] inline void circle_hits(B px, B py, float r, const V16* dx, const V16* dy,
                                               V16* dist) {
  const B cc = px * px + py * py - r * r;
  const V16 zero = splat(0.0f);
  for (int j = 0; j < NV; ++j) {
    const V16 b = px * dx[j] + py * dy[j];
    const V16 disc = b * b - cc;
    const V16 root = vsqrt(vmax(disc, zero));
    const V16 far = root - b;
    const V16 hit = vmax(-b - root, zero);
    dist[j] = vmin(dist[j], ((disc >= 0.0f) & (far >= 0.0f)) ? hit : splat(kInf));
  }
}

// A rotated box: the rays go into the box frame, then the slab test.
template <int NV, class B>
[[gnu::always_inline]] inline void oriented(B ox, B oy, const Map::OrientedBox& b, const V16* dx,
                                            const V16* dy, V16* dist) {
  const B rx = ox - b.cx, ry = oy - b.cy;
  const B lx = rx * b.ux + ry * b.uy, ly = -rx * b.uy + ry * b.ux;
  V16 lix[NV], liy[NV];
  for (int j = 0; j < NV; ++j) {
    lix[j] = safe_reciprocal16(dx[j] * b.ux + dy[j] * b.uy);
    liy[j] = safe_reciprocal16(dy[j] * b.ux - dx[j] * b.uy);
  }
  slab<NV>(-b.hx - lx, b.hx - lx, -b.hy - ly, b.hy - ly, lix, liy, dist);
}

// A segment (zero thickness: only its line counts).
template <int NV, class B>
[[gnu::always_inline]] inline void segment_hits(const Segment& g, B ox, B oy, const V16* dx,
                                                const V16* dy, V16* dist) {
  const float ex = g.x1 - g.x0, ey = g.y1 - g.y0;
  const B qx = g.x0 - ox, qy = g.y0 - oy;
  const B q_cross_e = qx * ey - qy * ex;
  for (int j = 0; j < NV; ++j) {
    const V16 denom = dx[j] * ey - dy[j] * ex;
    const V16 inv = safe_reciprocal16(denom);
    const V16 t = q_cross_e * inv;
    const V16 u = (qx * dy[j] - qy * dx[j]) * inv;
    const V16 adenom = denom < 0.0f ? -denom : denom;
    dist[j] = vmin(dist[j],
                   ((adenom > 1e-12f) & (t >= 0.0f) & (u >= 0.0f) & (u <= 1.0f)) ? t : splat(kInf));
  }
}

// The colliders a broad-phase query returned, by kind (indices into the Map's kernel arrays).
struct Subset {
  std::vector<int> aabb, obb, seg, circ;
};

// One block of NV x 16 rays (ray cosines and sines rc, rs relative to the heading) against the
// whole map, or only against `sub` when given.
template <int NV>
void cast_block(const Map& map, const Subset* sub, const MovingSpan& moving, float ox, float oy,
                float c, float s, float rmax, const float* rc, const float* rs, float* out) {
  V16 dx[NV], dy[NV], ix[NV], iy[NV], dist[NV];
  // Culling a collider beyond the range saves work on large maps but costs a hard-to-predict
  // branch per collider; below kCullAbove colliders it is cheaper to test them all.
  const bool cull = map.n_colliders() > kCullAbove;
  const float rmax2 = rmax * rmax;
  auto in_range = [&](const Aabb& b) {
    return !cull || squared_distance_point_aabb(ox, oy, b) <= rmax2;
  };
  for (int j = 0; j < NV; ++j) {
    const V16 vc = load16(rc + 16 * j), vs = load16(rs + 16 * j);
    dx[j] = c * vc - s * vs;
    dy[j] = s * vc + c * vs;
    ix[j] = safe_reciprocal16(dx[j]);
    iy[j] = safe_reciprocal16(dy[j]);
    dist[j] = splat(kInf);
  }

  // Inside the room (Map::enclosure), its four walls are one exit test.
  const Map::Enclosure* room = map.enclosure();
  const bool in_room = !sub && !cull && room && room->contains(ox, oy);
  if (in_room)
    for (int j = 0; j < NV; ++j)
      dist[j] = room_exit(splat(room->x0 - ox), splat(room->x1 - ox), splat(room->y0 - oy),
                          splat(room->y1 - oy), ix[j], iy[j]);

  // Two running minima, alternating between boxes, halve the dependency chain through dist.
  {
    V16 other[NV];
    for (int j = 0; j < NV; ++j) other[j] = splat(kInf);
    const auto& all = in_room ? map.inner_aabbs() : map.aabbs();
    const size_t nb = sub ? sub->aabb.size() : all.size();
    auto box_at = [&](size_t q) -> const Aabb& { return all[sub ? size_t(sub->aabb[q]) : q]; };
    size_t k = 0;
    for (; k + 1 < nb; k += 2) {
      const Aabb& a = box_at(k);
      const Aabb& b = box_at(k + 1);
      if (in_range(a))
        slab<NV>(a.min_x - ox, a.max_x - ox, a.min_y - oy, a.max_y - oy, ix, iy, dist);
      if (in_range(b))
        slab<NV>(b.min_x - ox, b.max_x - ox, b.min_y - oy, b.max_y - oy, ix, iy, other);
    }
    if (k < nb && in_range(box_at(k))) {
      const Aabb& a = box_at(k);
      slab<NV>(a.min_x - ox, a.max_x - ox, a.min_y - oy, a.max_y - oy, ix, iy, dist);
    }
    for (int j = 0; j < NV; ++j) dist[j] = vmin(dist[j], other[j]);
  }

  const auto& obbs = map.oriented_boxes();
  const size_t n_obb = sub ? sub->obb.size() : obbs.size();
  for (size_t q = 0; q < n_obb; ++q) {
    const Map::OrientedBox& b = obbs[sub ? size_t(sub->obb[q]) : q];
    if (!in_range(b.bounds)) continue;
    oriented<NV>(ox, oy, b, dx, dy, dist);
  }

  const auto& segs = map.segments();
  const auto& sbounds = map.segment_bounds();
  const size_t n_seg = sub ? sub->seg.size() : segs.size();
  for (size_t q = 0; q < n_seg; ++q) {
    const size_t k = sub ? size_t(sub->seg[q]) : q;
    if (!in_range(sbounds[k])) continue;
    segment_hits<NV>(segs[k], ox, oy, dx, dy, dist);
  }

  auto circle = [&](float cx, float cy, float r) {
    const float px = ox - cx, py = oy - cy, reach = rmax + r;
    if (cull && px * px + py * py > reach * reach) return;
    circle_hits<NV>(px, py, r, dx, dy, dist);
  };
  const auto& circles = map.circles();
  const size_t n_circ = sub ? sub->circ.size() : circles.size();
  for (size_t q = 0; q < n_circ; ++q) {
    const Circle& ci = circles[sub ? size_t(sub->circ[q]) : q];
    circle(ci.cx, ci.cy, ci.r);
  }
  for (int m = 0; m < moving.n; ++m) {
    if (!moving.is_box(m)) {
      circle(moving.cx[m], moving.cy[m], moving.r[m]);
      continue;
    }
    float ux, uy;
    fast_sincos(wrap_angle(moving.angle[m]), uy, ux);
    const Map::OrientedBox box{moving.cx[m], moving.cy[m], ux, uy, moving.hx[m], moving.hy[m], {}};
    oriented<NV>(ox, oy, box, dx, dy, dist);
  }

  const V16 vrmax = splat(rmax);
  for (int j = 0; j < NV; ++j) {
    dist[j] = dist[j] <= vrmax ? dist[j] : splat(kInf);  // hits beyond the range do not count
    std::memcpy(out + 16 * j, &dist[j], sizeof(V16));
  }
}

}  // namespace

// Ray-major: every lane is one robot (16 per call), vector k holds ray k of all of them. The
// per-lane arithmetic is cast_block's again, operation for operation, so each robot's
// distances are bit-identical to a cast() of its own; the origins are plain loads (no
// permutes), and each box's coordinates relative to the origins are computed once per block of
// R rays instead of once per vector.
template <int R, bool kBoxesOnly>
[[gnu::always_inline]] inline void cast_rays(const Map& map, const Map::Enclosure* room, V16 ox,
                                             V16 oy, V16 c, V16 s, const float* rc, const float* rs,
                                             float rmax, float* out) {
  V16 dx[R], dy[R], ix[R], iy[R], dist[R], other[R];
  for (int j = 0; j < R; ++j) {
    dx[j] = c * rc[j] - s * rs[j];
    dy[j] = s * rc[j] + c * rs[j];
    ix[j] = safe_reciprocal16(dx[j]);
    iy[j] = safe_reciprocal16(dy[j]);
    dist[j] = other[j] = splat(kInf);
  }
  if (room) {
    const V16 x0 = room->x0 - ox, x1 = room->x1 - ox, y0 = room->y0 - oy, y1 = room->y1 - oy;
    for (int j = 0; j < R; ++j) dist[j] = room_exit(x0, x1, y0, y1, ix[j], iy[j]);
  }
  auto aabb = [&](const Aabb& b, V16* acc) {
    slab<R>(b.min_x - ox, b.max_x - ox, b.min_y - oy, b.max_y - oy, ix, iy, acc);
  };
  const std::vector<Aabb>& boxes = room ? map.inner_aabbs() : map.aabbs();
  size_t k = 0;
  for (; k + 1 < boxes.size(); k += 2) {
    aabb(boxes[k], dist);
    aabb(boxes[k + 1], other);
  }
  if (k < boxes.size()) aabb(boxes[k], dist);
  for (int j = 0; j < R; ++j) dist[j] = vmin(dist[j], other[j]);
  // The other colliders in cast_block's order (a minimum's operand order decides the sign of
  // an exact zero).
  if constexpr (!kBoxesOnly) {
    for (const Map::OrientedBox& b : map.oriented_boxes()) oriented<R>(ox, oy, b, dx, dy, dist);
    for (const Segment& g : map.segments()) segment_hits<R>(g, ox, oy, dx, dy, dist);
    for (const Circle& ci : map.circles())
      circle_hits<R>(ox - ci.cx, oy - ci.cy, ci.r, dx, dy, dist);
  }
  const V16 vrmax = splat(rmax), inf = splat(kInf);
  for (int j = 0; j < R; ++j) {
    const V16 v = dist[j] <= vrmax ? dist[j] : inf;
    std::memcpy(out + 16 * j, &v, sizeof(V16));
  }
}

bool Lidar::casts_rays(const Map& map, const MovingSpan& moving) const {
  return moving.n == 0 && map.broadphase() == nullptr && map.n_colliders() <= kCullAbove;
}

void Lidar::cast_ray_major(const Map& map, const float* ox, const float* oy, const float* c,
                           const float* s, float* __restrict dist) const {
  const V16 vox = load16(ox), voy = load16(oy), vc = load16(c), vs = load16(s);
  const Map::Enclosure* room = map.enclosure();
  if (room) {  // every origin strictly inside (Enclosure::contains, lane by lane)
    const auto inside = (vox > room->x0) & (vox < room->x1) & (voy > room->y0) & (voy < room->y1);
    for (int g = 0; g < 16; ++g)
      if (!inside[g]) room = nullptr;
  }
  const bool boxes_only =
      map.oriented_boxes().empty() && map.segments().empty() && map.circles().empty();
  const float rmax = spec_.range_max;
  const float* rc = ray_c_.data();
  const float* rs = ray_s_.data();
  const int n = spec_.n_rays;
  int k = 0;
  if (boxes_only) {
    for (; k + 5 <= n; k += 5)
      cast_rays<5, true>(map, room, vox, voy, vc, vs, rc + k, rs + k, rmax, dist + 16 * k);
    for (; k < n; ++k)
      cast_rays<1, true>(map, room, vox, voy, vc, vs, rc + k, rs + k, rmax, dist + 16 * k);
  } else {
    for (; k + 2 <= n; k += 2)
      cast_rays<2, false>(map, room, vox, voy, vc, vs, rc + k, rs + k, rmax, dist + 16 * k);
    for (; k < n; ++k)
      cast_rays<1, false>(map, room, vox, voy, vc, vs, rc + k, rs + k, rmax, dist + 16 * k);
  }
}

// Rays go through the kernel in blocks of up to 64 (four vectors of 16). On a map with a
// broad-phase tree, one query per scan picks the colliders within range first.
void Lidar::cast(const Map& map, const MovingSpan& moving, float ox, float oy, float c, float s,
                 float* __restrict dist) const {
  const float rmax = spec_.range_max;
  const float* rc = ray_c_.data();
  const float* rs = ray_s_.data();
  const Subset* sub = nullptr;
  if (const Box2DTree* tree = map.broadphase()) {
    // Per-thread scratch: grows to the largest query once, then the step allocates nothing.
    thread_local std::vector<int> tags;
    thread_local Subset subset;
    tree->query({ox - rmax, oy - rmax, ox + rmax, oy + rmax}, tags);
    subset.aabb.clear(), subset.obb.clear(), subset.seg.clear(), subset.circ.clear();
    constexpr int mask = (1 << Map::kTagShift) - 1;
    for (int t : tags) {
      const int kind = t >> Map::kTagShift, index = t & mask;
      (kind == 0   ? subset.aabb
       : kind == 1 ? subset.obb
       : kind == 2 ? subset.seg
                   : subset.circ)
          .push_back(index);
    }
    // The tree's traversal order is fixed, and a minimum does not depend on order anyway.
    sub = &subset;
  }
  for (int k = 0; k < padded_;) {
    const int nv = std::min(4, (padded_ - k) / 16);
    switch (nv) {
      case 4:
        cast_block<4>(map, sub, moving, ox, oy, c, s, rmax, rc + k, rs + k, dist + k);
        break;
      case 3:
        cast_block<3>(map, sub, moving, ox, oy, c, s, rmax, rc + k, rs + k, dist + k);
        break;
      case 2:
        cast_block<2>(map, sub, moving, ox, oy, c, s, rmax, rc + k, rs + k, dist + k);
        break;
      default:
        cast_block<1>(map, sub, moving, ox, oy, c, s, rmax, rc + k, rs + k, dist + k);
        break;
    }
    k += 16 * nv;
  }
}

void Lidar::readings_ray_major(const float* __restrict dist, const uint32_t* words,
                               float* __restrict out) const {
  const int p = spec_.pool, m = spec_.n_rays / p;
  const float rmin = spec_.range_min, rmax = spec_.range_max, none = spec_.no_return;
  const float sigma = spec_.noise_sigma;
  V16U w;
  std::memcpy(&w, words, sizeof w);
  // to_readings_padded's arithmetic, lane by lane; a pool is the minimum of its rays.
  auto reading = [&](int k) {
    const V16 d = load16(dist + 16 * k);
    V16 noisy = d;
    if (sigma > 0.0f) noisy = d + sigma * noise_normal16(w + uint32_t(k) * 0x9E3779B9u);
    const V16 clamped = vmin(vmax(noisy, splat(rmin)), splat(rmax));
    return d <= rmax ? clamped : splat(none);
  };
  for (int j = 0; j < m; ++j) {
    V16 v = reading(j * p);
    for (int q = 1; q < p; ++q)
      v = vmin(reading(j * p + q), v);  // std::min(v, u), as to_readings_padded pools
    std::memcpy(out + 16 * j, &v, sizeof v);
  }
}

void transpose_to_rows(const float* cols, int ncols, int count, float* rows, size_t stride) {
  for (int k0 = 0; k0 < ncols; k0 += 16) {
    const int nk = std::min(16, ncols - k0);
    V16 m[16];
    for (int r = 0; r < 16; ++r) m[r] = r < nk ? load16(cols + 16 * size_t(k0 + r)) : splat(0.0f);
    transpose16(m);
    for (int g = 0; g < count; ++g) {
      float* dst = rows + size_t(g) * stride + k0;
      store_first(dst, m[g], nk);
    }
  }
}

void Lidar::to_readings_padded(const float* __restrict dist, uint32_t noise_word,
                               float* __restrict out) const {
  alignas(64) float scratch[kMaxRays];
  const int p = spec_.pool, m = spec_.n_rays / p;
  // Without pooling the readings go straight to out (padded() == readings_stride() then).
  float* __restrict r = p == 1 ? out : scratch;
  const int n = padded_;            // a multiple of 16: the loops vectorise without a scalar tail
  const int n_real = spec_.n_rays;  // rays past this are padding: they read no_return
  const float rmin = spec_.range_min, rmax = spec_.range_max, none = spec_.no_return;
  const float sigma = spec_.noise_sigma;
  if (sigma > 0.0f) {
#pragma omp simd
    for (int k = 0; k < n; ++k) {
      const float d = dist[k];
      const float noisy = d + sigma * noise_normal(noise_word + uint32_t(k) * 0x9E3779B9u);
      const float clamped = clamp_val(noisy, rmin, rmax);
      r[k] = (d <= rmax && k < n_real) ? clamped : none;
    }
  } else {
#pragma omp simd
    for (int k = 0; k < n; ++k) {
      const float d = dist[k];
      const float clamped = clamp_val(d, rmin, rmax);
      r[k] = (d <= rmax && k < n_real) ? clamped : none;
    }
  }
  if (p == 1) return;
  const int stride = readings_stride();
  for (int j = 0; j < m; ++j) {
    float v = r[j * p];
    for (int q = 1; q < p; ++q) v = min_val(v, r[j * p + q]);
    out[j] = v;
  }
  for (int j = m; j < stride; ++j) out[j] = none;
}

void Lidar::to_readings(const float* dist, uint32_t noise_word, float* out) const {
  alignas(64) float padded_out[kMaxRays];
  to_readings_padded(dist, noise_word, padded_out);
  std::copy_n(padded_out, n_readings(), out);
}

double cast_ray_reference(const Map& map, const MovingSpan& moving, double ox, double oy, double dx,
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
  auto box = [&](const Box& b) {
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
  };
  for (const Box& b : map.boxes()) box(b);
  auto circle = [&](double cx, double cy, double r) {
    const double px = ox - cx, py = oy - cy;
    const double b = px * dx + py * dy, cc = px * px + py * py - r * r;
    const double disc = b * b - cc;
    if (disc < 0.0) return;
    if (cc <= 0.0) return consider(0.0);
    consider(-b - std::sqrt(disc));
  };
  for (const Circle& c : map.circles()) circle(c.cx, c.cy, c.r);
  for (int j = 0; j < moving.n; ++j) {
    if (moving.is_box(j))
      box({moving.cx[j], moving.cy[j], moving.hx[j], moving.hy[j], moving.angle[j]});
    else
      circle(moving.cx[j], moving.cy[j], moving.r[j]);
  }
  return best;
}

}  // namespace batchnav
