// Robot motion models over one control period.
//
// Unicycle: the exact arc for constant (v, w) over dt. Written with the heading's cosine and
// sine kept beside the angle, so one sincos per step serves both the motion and the LiDAR:
//   x1 = x0 + v dt tan(th/2)/th * (cos y0 + cos y1),   th = w dt,
// (the sum-to-product form of v/w (sin y1 - sin y0)), which stays accurate as w -> 0 where the
// textbook v/w form cancels; its limit is v dt (cos y0 + cos y1)/2 = v dt cos y0.
//
// Differential drive (seed 004 eq. 3-5): commanded (v, w) become wheel speeds
//   wr = (v + w L/2)/R,  wl = (v - w L/2)/R,
// clamped to the wheel speed limit and slewed by the wheel acceleration limit per substep, then
//   v = R (wr + wl)/2,   w = R (wr - wl)/L
// drive the same exact arc.
#pragma once

#include <cmath>

#include "core/fastmath.hpp"
#include "core/geometry.hpp"

namespace batchnav {

struct PoseCS {
  float x, y, yaw;  // yaw in [-pi, pi)
  float cos_yaw, sin_yaw;
};

// tan(th/2)/th for |th| < 0.5: the Taylor series of tan(x)/x in x = th/2 to x^12 (truncation
// below 1e-9). Every step of the reference robots has |w dt| <= 0.2.
inline float half_tan_over_angle(float th) {
  const float x2 = 0.25f * th * th;
  return 0.5f *
         (1.0f + x2 * (1.0f / 3.0f +
                       x2 * (2.0f / 15.0f +
                             x2 * (17.0f / 315.0f +
                                   x2 * (62.0f / 2835.0f + x2 * (1382.0f / 155925.0f +
                                                                 x2 * (21844.0f / 6081075.0f)))))));
}

// Branch-free, so a loop over robots vectorises. For |th| >= 0.5 the textbook form is used,
// which is well conditioned there.
inline void integrate_unicycle(PoseCS& p, float v, float w, float dt) {
  const float th = w * dt;
  const float yaw1 = wrap_angle(p.yaw + th);
  float s1, c1;
  fast_sincos(yaw1, s1, c1);
  const bool small = std::fabs(th) < 0.5f;
  const float k = v * dt * half_tan_over_angle(small ? th : 0.0f);
  const float r = v / (small ? 1.0f : w);
  p.x += small ? k * (p.cos_yaw + c1) : r * (s1 - p.sin_yaw);
  p.y += small ? k * (p.sin_yaw + s1) : -r * (c1 - p.cos_yaw);
  p.yaw = yaw1;
  p.cos_yaw = c1;
  p.sin_yaw = s1;
}

struct DiffDriveParams {
  float wheel_radius = 0.033f;      // R, m (TB3 Burger)
  float wheel_separation = 0.160f;  // L, m
  float wheel_speed_max = 6.67f;    // rad/s; 0.22 m/s at the rim
  float wheel_accel_max = 0.0f;     // rad/s^2; 0 = no limit
};

// Advances wheel speeds (rad/s, in place) toward the command and returns the body (v, w).
inline void diff_drive_wheels(const DiffDriveParams& d, float v_cmd, float w_cmd, float dt,
                              float& wheel_l, float& wheel_r, float& v, float& w) {
  const float half_l = 0.5f * d.wheel_separation;
  float tr = (v_cmd + w_cmd * half_l) / d.wheel_radius;
  float tl = (v_cmd - w_cmd * half_l) / d.wheel_radius;
  tr = clamp_val(tr, -d.wheel_speed_max, d.wheel_speed_max);
  tl = clamp_val(tl, -d.wheel_speed_max, d.wheel_speed_max);
  if (d.wheel_accel_max > 0.0f) {
    const float dw = d.wheel_accel_max * dt;
    tr = wheel_r + clamp_val(tr - wheel_r, -dw, dw);
    tl = wheel_l + clamp_val(tl - wheel_l, -dw, dw);
  }
  wheel_r = tr;
  wheel_l = tl;
  v = d.wheel_radius * (tr + tl) * 0.5f;
  w = d.wheel_radius * (tr - tl) / d.wheel_separation;
}

}  // namespace batchnav
