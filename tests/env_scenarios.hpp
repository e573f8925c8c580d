// Shared scenarios of the env tests: readings in a square room, the reference observations
// written from the spec in double precision, and overrides that fix a robot's target.
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "envs/env.hpp"
#include "test_helpers.hpp"

namespace envtest {

using namespace batchnav;
using tst::kPiD;

inline const double kDeg = kPiD / 180.0;

// Readings of the default 10-ray, 180-degree LiDAR (sensor 0.032 m behind the centre, noise 0)
// inside the closed square room |x|, |y| <= half.
inline std::vector<double> room_readings(double x, double y, double yaw, double half,
                                         double no_return, double rmin = 0.12, double rmax = 3.5) {
  const double ox = x - 0.032 * std::cos(yaw), oy = y - 0.032 * std::sin(yaw);
  std::vector<double> r;
  for (int k = 0; k < 10; ++k) {
    const double t = tst::room_ray(ox, oy, yaw + (-90.0 + 20.0 * k) * kDeg, half);
    if (std::fabs(t - rmax) < 1e-3) ADD_FAILURE() << "scenario has a ray at range_max";
    r.push_back(t > rmax ? no_return : std::clamp(t, rmin, rmax));
  }
  return r;
}

// Set when a reference observation had a rounded quantity within 1e-3 of a rounding tie (the
// comparison is then ill-conditioned in float). Hand-made scenarios must not set it; random ones
// skip such comparisons.
inline bool g_near_tie = false;
inline void guard_tie(double v, double scale) {
  const double s = v * scale, f = s - std::floor(s);
  if (std::fabs(f - 0.5) < 1e-3) g_near_tie = true;
}

// NAV PPO 16-D observation (spec section 3), written from the spec in double precision.
inline std::vector<double> ref16(const std::vector<double>& readings, double range_norm, double D,
                                 double a0, double a1, double x, double y, double yaw, double tx,
                                 double ty, bool round) {
  std::vector<double> o;
  for (double r : readings) o.push_back(r / range_norm);
  double dx = tx - x, dy = ty - y;
  const double d = std::hypot(dx, dy);
  double yaw_deg;
  if (round) {
    guard_tie(yaw / kDeg, 1.0);
    guard_tie(dx, 10.0);
    guard_tie(dy, 10.0);
    yaw_deg = tst::py_round(yaw / kDeg);  // Python: round(math.degrees(yaw)), then +360 if < 0
    if (yaw_deg < 0) yaw_deg += 360.0;
    dx = tst::py_round(dx * 10.0) / 10.0;
    dy = tst::py_round(dy * 10.0) / 10.0;
  } else {
    yaw_deg = tst::deg_0_360(yaw);
  }
  const double bearing = tst::deg_0_360(std::atan2(dy, dx));
  o.push_back(a0);
  o.push_back(a1);
  o.push_back(d / D);
  o.push_back(yaw_deg / 360.0);
  o.push_back(bearing / 360.0);
  o.push_back(tst::wrap_deg(yaw_deg - bearing) / 180.0);
  return o;
}

// DRA 14-D observation (spec section 3).
inline std::vector<double> dra14(const std::vector<double>& readings, double v, double w, double x,
                                 double y, double yaw, double tx, double ty, bool round) {
  std::vector<double> o(readings);
  double heading = tst::wrap_rad(std::atan2(ty - y, tx - x) - yaw);
  double d = std::hypot(tx - x, ty - y);
  if (round) {
    guard_tie(heading, 1000.0);
    guard_tie(d, 100.0);
    heading = tst::py_round(heading * 1000.0) / 1000.0;
    d = tst::py_round(d * 100.0) / 100.0;
  }
  o.push_back(v);
  o.push_back(w);
  o.push_back(heading);
  o.push_back(d);
  return o;
}

// Compares an observation row with a reference; hand-made scenarios (strict) must be clear of
// rounding ties, random ones skip rows that are not.
inline void expect_obs(const float* got, const std::vector<double>& want, double tol,
                       const std::string& what, bool strict = true) {
  if (g_near_tie) {
    g_near_tie = false;
    if (strict) ADD_FAILURE() << what << ": scenario near a rounding tie";
    return;
  }
  for (size_t k = 0; k < want.size(); ++k)
    EXPECT_NEAR(got[k], want[k], tol) << what << ": feature " << k;
}

inline const float* obs_row(const BatchEnv& env, int i) {
  return env.state().obs.data() + size_t(i) * env.obs_dim();
}
inline const float* final_row(const BatchEnv& env, int i) {
  return env.state().final_obs.data() + size_t(i) * env.obs_dim();
}

inline std::string fixed_target(double x, double y) {
  char buf[200];
  std::snprintf(buf, sizeof buf, "%.9g", x);
  const std::string xs = buf;
  std::snprintf(buf, sizeof buf, "%.9g", y);
  const std::string ys = buf;
  return "target.x_min=" + xs + ",target.x_max=" + xs + ",target.y_min=" + ys +
         ",target.y_max=" + ys;
}

// Overrides with a fixed target (split on commas).
inline std::vector<std::string> with_target(std::vector<std::string> ov, double x, double y) {
  std::string s = fixed_target(x, y);
  size_t p = 0;
  while (true) {
    const size_t q = s.find(',', p);
    ov.push_back(s.substr(p, q - p));
    if (q == std::string::npos) break;
    p = q + 1;
  }
  ov.push_back("target.reject=none");
  return ov;
}

}  // namespace envtest
