// Sensing: each robot's LiDAR scan (and the same rays against the impassable zones), one robot
// at a time or, on small static maps, 16 robots at a time ray-major, which also writes their
// observations while the readings are in registers.
#include <algorithm>
#include <cassert>
#include <cstring>

#include "core/fastmath.hpp"
#include "envs/pipeline.hpp"

namespace batchnav {

namespace {

// A ray-major group with fewer robots than this is cast one robot at a time instead: below it,
// the idle lanes cost more than the one-robot kernel (measured: 10, 30 and 360 rays).
constexpr int kMinRayMajor = 12;

// The sensor's origin: sensor.offset_x ahead of the robot centre along its heading.
Vec2 sensor_origin(const StepModel& m, const BatchState& st, int i) {
  return {st.x[i] + m.sensor_offset * st.cos_yaw[i], st.y[i] + m.sensor_offset * st.sin_yaw[i]};
}

void sense_zones(const StepModel& m, BatchState& st, int i) {
  alignas(64) float dist[kMaxRays];
  const Vec2 o = sensor_origin(m, st, i);
  m.zone_lidar.cast(m.world.zones, {}, o.x, o.y, st.cos_yaw[i], st.sin_yaw[i], dist);
  m.zone_lidar.to_readings_padded(dist, 0u, st.zone_ranges.row(size_t(i)));
}

// Robots [from, r.end) one at a time, with the smallest reading of each.
void sense_one_by_one(const StepModel& m, BatchState& st, Range r, int from, float* min_reading) {
  const int stride = st.ranges_stride;
  for (int i = from; i < r.end; ++i) {
    sense_one(m, st, i);
    const float* rr = st.ranges_of(i);  // padded with no_return, which is >= c_o
    float mn = rr[0];
    for (int k = 1; k < stride; ++k) mn = min_val(mn, rr[k]);
    min_reading[i - r.begin] = mn;
  }
}

}  // namespace

MovingSpan moving_of(const StepModel& m, const BatchState& st, int i) {
  const int n = st.n_moving;
  if (n == 0) return {};
  MovingSpan span{st.moving_x.row(size_t(i)), st.moving_y.row(size_t(i)), m.world.moving_r.data(),
                  n};
  if (m.world.moving_boxes) {
    span.angle = st.moving_a.row(size_t(i));
    span.hx = m.world.moving_hx.data();
    span.hy = m.world.moving_hy.data();
  }
  return span;
}

void sense_one(const StepModel& m, BatchState& st, int i) {
  alignas(64) float dist[kMaxRays];
  const Vec2 o = sensor_origin(m, st, i);
  m.lidar.cast(m.world.map, moving_of(m, st, i), o.x, o.y, st.cos_yaw[i], st.sin_yaw[i], dist);
  const uint32_t word = uint32_t(mix64(st.noise_key[i] ^ st.rng_counter[i]));
  ++st.rng_counter[i];
  m.lidar.to_readings_padded(dist, word, st.ranges.row(size_t(i)));
  if (st.zone_rows) sense_zones(m, st, i);
}

// Scans of the chunk's robots, and s.min_reading[i - r.begin], the smallest reading of each (the
// lidar rule). On small static maps, 16 robots at a time ray-major (Lidar::cast_ray_major),
// which also writes their observations; elsewhere, and for a last group too small to fill the
// lanes (kMinRayMajor), one robot at a time. Both give the same bits
// (EnvRayMajor.SameBitsAsOneRobotAtATime). Returns the end of the robots whose observations are
// written.
int cast_lidar(const StepModel& m, BatchState& st, Range r, ChunkScratch& s) {
  assert(r.size() <= kChunk);
  const int b = r.begin, e = r.end;
  float* min_reading = s.min_reading;
  const int tail = (e - b) % 16;
  const int e_rm = tail > 0 && tail < kMinRayMajor ? e - tail : e;
  if (e_rm == b || !m.lidar.casts_rays(m.world.map, moving_of(m, st, b))) {
    sense_one_by_one(m, st, r, b, min_reading);
    return b;
  }
  const int n_read = m.lidar.n_readings(), od = st.obs_dim, stride = st.ranges_stride;
  const int count_rm = e_rm - b;
  const float off = m.sensor_offset, none = m.no_return, scale = m.range_scale;
  // The observation rows are written here too unless zone readings sit between the readings
  // and the features (they come one robot at a time).
  const bool observe_here = !st.zone_rows;
  const int nf = od - n_read;
  // The chunk's sensor origins and noise words (one scan each), then, for the observation, the
  // detected targets (their draw follows the scan's counter) and the features.
  alignas(64) float ox[kChunk + 16], oy[kChunk + 16], cs16[kChunk + 16], sn16[kChunk + 16];
  alignas(64) uint32_t words[kChunk + 16];
  std::copy_n(view(st.cos_yaw, r) + b, count_rm, cs16);
  std::copy_n(view(st.sin_yaw, r) + b, count_rm, sn16);
  {
    const float* __restrict x = view(st.x, r) + b;
    const float* __restrict y = view(st.y, r) + b;
    const float* __restrict cs = view(st.cos_yaw, r) + b;
    const float* __restrict sn = view(st.sin_yaw, r) + b;
    const uint64_t* __restrict key = view(st.noise_key, r) + b;
    uint64_t* __restrict counter = view(st.rng_counter, r) + b;
#pragma omp simd
    for (int k = 0; k < count_rm; ++k) {
      ox[k] = x[k] + off * cs[k];
      oy[k] = y[k] + off * sn[k];
      words[k] = uint32_t(mix64(key[k] ^ counter[k]));
      counter[k] += 1;
    }
  }
  float f[6][kChunk];
  if (observe_here) {
    if (m.target_noise > 0.0f)
      for (int i = b; i < e_rm; ++i) see_target(m, st, i);
    observation_features(m, st, {b, e_rm, r.part}, f);
  }
  // One tile holds a robot's readings and features (ref16 and dra14 with 10 readings): one
  // transpose gives both rows, the readings scaled for the observation.
  const bool one_tile = observe_here && stride == 16 && od <= 16;
  alignas(64) float dist[16 * kMaxRays];
  alignas(64) float cols[16 * (kMaxRays + 16)];
  for (int i0 = b; i0 < e_rm; i0 += 16) {
    const int k0 = i0 - b, count = std::min(16, e_rm - i0);
    for (int k = count; k < 16; ++k) {  // a short group repeats its last robot
      const int last = k0 + count - 1;
      ox[k0 + k] = ox[last], oy[k0 + k] = oy[last], cs16[k0 + k] = cs16[last];
      sn16[k0 + k] = sn16[last], words[k0 + k] = words[last];
      for (int j = 0; j < nf && observe_here; ++j) f[j][k0 + k] = f[j][last];
    }
    m.lidar.cast_ray_major(m.world.map, ox + k0, oy + k0, cs16 + k0, sn16 + k0, dist);
    m.lidar.readings_ray_major(dist, words + k0, cols);
    float mn[16];
#pragma omp simd
    for (int g = 0; g < 16; ++g) mn[g] = cols[g];
    for (int j = 1; j < n_read; ++j)
#pragma omp simd
      for (int g = 0; g < 16; ++g) mn[g] = min_val(mn[g], cols[16 * j + g]);
    // All 16, a short group's extra lanes past e - b but inside min_reading's kChunk floats: a
    // fixed-size copy, where a loop of `count` would become a slow `rep movs`.
    std::memcpy(min_reading + k0, mn, sizeof mn);
    float* ranges = view(st.ranges, r) + size_t(i0) * stride;
    float* obs = view(st.obs, r) + size_t(i0) * od;
    if (one_tile) {
      for (int j = 0; j < nf; ++j) std::copy_n(&f[j][k0], 16, cols + 16 * (n_read + j));
      std::fill(cols + 16 * od, cols + 256, 0.0f);
      tile_rows(cols, n_read, none, scale, od, count, ranges, obs);
    } else {
      std::fill(cols + 16 * n_read, cols + 16 * stride, none);
      transpose_to_rows(cols, stride, count, ranges, stride);
      if (observe_here) {
        for (int j = 0; j < 16 * n_read; ++j) cols[j] *= scale;
        for (int j = 0; j < nf; ++j) std::copy_n(&f[j][k0], 16, cols + 16 * (n_read + j));
        transpose_to_rows(cols, od, count, obs, od);
      }
    }
    if (st.zone_rows)
      for (int k = 0; k < count; ++k) sense_zones(m, st, i0 + k);
  }
  sense_one_by_one(m, st, r, e_rm, min_reading);
  return observe_here ? e_rm : b;
}

}  // namespace batchnav
