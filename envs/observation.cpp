// Observations: the LiDAR readings (scaled), any zone readings, then the layout's features.
//   ref16 (NAV PPO, spec section 3): readings / range_norm, previous action (a0, a1), d / D,
//         yaw / 360, world-frame bearing to the target / 360, (yaw - bearing) wrapped to
//         [-180, 180) / 180.
//   ref16_ddpg (NAV's DDPG env and training loop, spec section 3): ref16 with the previous
//         action always 0 (the DDPG loops never update it) and the unsigned heading error
//         |bearing - yaw| folded into [0, 180], / 180 (D is obs.distance_norm, 10.465 there).
//   dra14 (seed 002 / DRA, 14-D for 10 rays): readings in m, previous v and w, heading to the
//         target relative to the robot in [-pi, pi), distance (m, x 1 / obs.dra_distance_norm).
// With obs.round_angles the reference's integer-degree yaw and 0.1 m offsets (ref16) or its
// rounding to 3 and 2 decimals (dra14). docs/ENVS.md lists every field.
#include <algorithm>
#include <cmath>
#include <cstring>

#include "core/fastmath.hpp"
#include "core/simd16.hpp"
#include "envs/pipeline.hpp"

namespace batchnav {

namespace {

// Angle in [-pi, pi] to degrees in [0, 360).
inline float rad_to_deg_0_360(float a) {
  const float d = a * (180.0f / kPi);
  return d < 0.0f ? d + 360.0f : (d >= 360.0f ? d - 360.0f : d);
}

// Difference of two angles in [0, 360) wrapped to [-180, 180).
inline float wrap_deg_180(float d) {
  return d >= 180.0f ? d - 360.0f : (d < -180.0f ? d + 360.0f : d);
}

// |a - b| of two angles in [0, 360), folded into [0, 180] (NAV DDPG's unsigned heading error).
inline float fold_deg_180(float d) {
  const float a = std::fabs(d);
  return a > 180.0f ? 360.0f - a : a;
}

// Python's round(): half to even (nearbyint in the default rounding mode).
inline float round_even(float v) {
  return std::nearbyint(v);
}

// One robot's features (ref16 and ref16_ddpg: f0..f5, dra14: f0..f3). Branch-free so that
// features_range vectorises it across robots.
template <ObsLayout L, bool round_angles>
inline void features_of(float inv_norm, float x, float y, float yaw, float tx, float ty, float a0,
                        float a1, float v, float w, float& f0, float& f1, float& f2, float& f3,
                        float& f4, float& f5) {
  float dx = tx - x, dy = ty - y;
  const float d = distance(dx, dy);
  if constexpr (L != ObsLayout::kDra14) {
    float yaw_deg = rad_to_deg_0_360(yaw);
    if constexpr (round_angles) {
      yaw_deg = round_even(yaw_deg);
      yaw_deg = yaw_deg >= 360.0f ? yaw_deg - 360.0f : yaw_deg;
      dx = round_even(dx * 10.0f) / 10.0f;
      dy = round_even(dy * 10.0f) / 10.0f;
    }
    const float bearing = rad_to_deg_0_360(fast_atan2(dy, dx));
    constexpr bool ddpg = L == ObsLayout::kRef16Ddpg;
    f0 = ddpg ? 0.0f : a0;
    f1 = ddpg ? 0.0f : a1;
    f2 = d * inv_norm;
    f3 = yaw_deg * (1.0f / 360.0f);
    f4 = bearing * (1.0f / 360.0f);
    f5 = (ddpg ? fold_deg_180(bearing - yaw_deg) : wrap_deg_180(yaw_deg - bearing)) *
         (1.0f / 180.0f);
  } else {
    float heading = wrap_angle(fast_atan2(dy, dx) - yaw);
    float dist = d;
    if constexpr (round_angles) {
      heading = round_even(heading * 1000.0f) / 1000.0f;
      dist = round_even(dist * 100.0f) / 100.0f;
    }
    f0 = v;
    f1 = w;
    f2 = heading;
    f3 = dist * inv_norm;
    f4 = f5 = 0.0f;
  }
}

template <ObsLayout L, bool round_angles>
void features_range(const BatchState& st, float inv_norm, Range r, float (*f)[kChunk]) {
  const float* __restrict x = view(st.x, r);
  const float* __restrict y = view(st.y, r);
  const float* __restrict yaw = view(st.yaw, r);
  const float* __restrict tx = view(st.seen_x, r);
  const float* __restrict ty = view(st.seen_y, r);
  const float* __restrict a0 = view(st.prev_a0, r);
  const float* __restrict a1 = view(st.prev_a1, r);
  const float* __restrict v = view(st.v, r);
  const float* __restrict w = view(st.w, r);
  float* __restrict f0 = f[0];
  float* __restrict f1 = f[1];
  float* __restrict f2 = f[2];
  float* __restrict f3 = f[3];
  float* __restrict f4 = f[4];
  float* __restrict f5 = f[5];
  const int b = r.begin;
#pragma omp simd
  for (int i = b; i < r.end; ++i) {
    const int k = i - b;
    features_of<L, round_angles>(inv_norm, x[i], y[i], yaw[i], tx[i], ty[i], a0[i], a1[i], v[i],
                                 w[i], f0[k], f1[k], f2[k], f3[k], f4[k], f5[k]);
  }
}

}  // namespace

void observation_features(const StepModel& m, const BatchState& st, Range r, float (*f)[kChunk]) {
  const float inv_norm = m.inv_distance_norm;
  switch (m.layout) {
    case ObsLayout::kRef16:
      return m.round_angles ? features_range<ObsLayout::kRef16, true>(st, inv_norm, r, f)
                            : features_range<ObsLayout::kRef16, false>(st, inv_norm, r, f);
    case ObsLayout::kRef16Ddpg:
      return m.round_angles ? features_range<ObsLayout::kRef16Ddpg, true>(st, inv_norm, r, f)
                            : features_range<ObsLayout::kRef16Ddpg, false>(st, inv_norm, r, f);
    case ObsLayout::kDra14:
      return m.round_angles ? features_range<ObsLayout::kDra14, true>(st, inv_norm, r, f)
                            : features_range<ObsLayout::kDra14, false>(st, inv_norm, r, f);
  }
}

void observe_one(const StepModel& m, const BatchState& st, int i, float* out) {
  const float* r = st.ranges_of(i);
  const int n = st.n_readings;
  const float scale = m.range_scale;
  for (int k = 0; k < n; ++k) out[k] = r[k] * scale;
  int nf = n;  // where the features start
  if (st.zone_rows) {
    const float* z = st.zone_ranges.row(size_t(i));
    for (int k = 0; k < n; ++k) out[n + k] = z[k] * scale;
    nf = 2 * n;
  }
  float f[6][kChunk];
  observation_features(m, st, st.one(i), f);
  for (int j = 0; j < st.obs_dim - nf; ++j) out[nf + j] = f[j][0];
}

void observe_range(const StepModel& m, BatchState& st, Range r) {
  const int n = st.n_readings, od = st.obs_dim, n_rows = st.zone_rows ? 2 * n : n;
  const int nf = od - n_rows;
  const float scale = m.range_scale;
  // When the padded readings row fits in the observation row (ref16 with 10 or 30 rays), copy it
  // whole: the features written next overwrite the padding.
  const int width = !st.zone_rows && st.ranges_stride <= od ? st.ranges_stride : n;
  const float* ranges = view(st.ranges, r);
  for (int i = r.begin; i < r.end; ++i) {
    const float* rr = ranges + size_t(i) * st.ranges_stride;
    float* o = view(st.obs, r) + size_t(i) * od;
#pragma omp simd
    for (int k = 0; k < width; ++k) o[k] = rr[k] * scale;
    if (st.zone_rows) {
      const float* z = st.zone_ranges.row(size_t(i));
      for (int k = 0; k < n; ++k) o[n + k] = z[k] * scale;
    }
  }
  if (m.target_noise > 0.0f)
    for (int i = r.begin; i < r.end; ++i) see_target(m, st, i);
  float f[6][kChunk];
  observation_features(m, st, r, f);
  // The features into their rows (a fixed count, so the copies unroll).
  float* feat = view(st.obs, r) + size_t(r.begin) * od + n_rows;
  if (nf == 6)
    for (int k = 0; k < r.size(); ++k)
      for (int j = 0; j < 6; ++j) feat[size_t(k) * od + j] = f[j][k];
  else
    for (int k = 0; k < r.size(); ++k)
      for (int j = 0; j < 4; ++j) feat[size_t(k) * od + j] = f[j][k];
}

void tile_rows(const float* cols, int n_read, float none, float scale, int od, int count,
               float* ranges, float* obs) {
  using namespace simd;
  V16 m[16];
  for (int r = 0; r < 16; ++r) m[r] = load16(cols + 16 * r);
  transpose16(m);
  const V16I lane = {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15};
  const auto is_reading = lane < n_read;
  const V16 vnone = splat(none), vscale = is_reading ? splat(scale) : splat(1.0f);
  for (int g = 0; g < count; ++g) {
    const V16 r = is_reading ? m[g] : vnone, o = m[g] * vscale;
    std::memcpy(ranges + 16 * size_t(g), &r, sizeof r);
    store_first(obs + size_t(g) * od, o, od);
  }
}

void write_views(BatchState& st, Range r) {
  if (st.views & kViewPose) {
    const float *x = view(st.x, r), *y = view(st.y, r), *yaw = view(st.yaw, r);
    float* o = st.pose_view.data();
    for (int i = r.begin; i < r.end; ++i)
      o[3 * size_t(i)] = x[i], o[3 * size_t(i) + 1] = y[i], o[3 * size_t(i) + 2] = yaw[i];
  }
  if (st.views & kViewTarget) {
    const float *tx = view(st.target_x, r), *ty = view(st.target_y, r);
    float* o = st.target_view.data();
    for (int i = r.begin; i < r.end; ++i) o[2 * size_t(i)] = tx[i], o[2 * size_t(i) + 1] = ty[i];
  }
  if (st.views & kViewRanges) {
    const int n = st.n_readings;
    const float* ranges = view(st.ranges, r);
    for (int i = r.begin; i < r.end; ++i)
      std::copy_n(ranges + size_t(i) * st.ranges_stride, n, st.ranges_view.data() + size_t(i) * n);
  }
}

}  // namespace batchnav
