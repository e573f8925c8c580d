// Branch-free float math that the compiler vectorises across robots (no libm calls, no
// branches), and that gives bit-identical results in scalar and vector code because the build
// uses -ffp-contract=off. Accuracy (tests/test_fastmath.cpp): sincos within 2 ulp on [-pi, pi];
// atan2 within 4e-7 rad (3.3e-7 the worst of 2e7 random points: float rounding near +-pi is 1.2e-7
// of it).
#pragma once

#include <cmath>
#include <cstdint>
#include <numbers>

namespace batchnav {

inline constexpr float kPi = std::numbers::pi_v<float>;
inline constexpr float kTwoPi = 2.0f * std::numbers::pi_v<float>;

// std::min and std::max by value: the same results (std::min(a, b) is b < a ? b : a), but in
// a vectorised loop std::min's reference result makes GCC select addresses and gather.
inline float min_val(float a, float b) {
  return b < a ? b : a;
}
inline float max_val(float a, float b) {
  return a < b ? b : a;
}
inline float clamp_val(float v, float lo, float hi) {
  return min_val(max_val(v, lo), hi);
}

// Wraps an angle to [-pi, pi).
inline float wrap_angle(float a) {
  float r = a - kTwoPi * std::floor((a + kPi) * (1.0f / kTwoPi));
  r = r >= kPi ? r - kTwoPi : r;
  return r < -kPi ? r + kTwoPi : r;
}

// sin and cos: Cody-Waite reduction by pi/2, then Cephes' minimax polynomials on [-pi/4, pi/4].
inline void fast_sincos(float x, float& s, float& c) {
  const float q = std::nearbyint(x * (2.0f / kPi));
  const int32_t quadrant = int32_t(q) & 3;
  float r = x - q * 1.5703125f;
  r = r - q * 4.837512969970703125e-4f;
  r = r - q * 7.54978995489188216e-8f;
  const float r2 = r * r;
  const float sp =
      r + r * r2 * (-1.6666654611e-1f + r2 * (8.3321608736e-3f + r2 * -1.9515295891e-4f));
  const float cp =
      1.0f - 0.5f * r2 +
      r2 * r2 *
          (4.166664568298827e-2f + r2 * (-1.388731625493765e-3f + r2 * 2.443315711809948e-5f));
  const bool swap = quadrant & 1;
  const float s0 = swap ? cp : sp, c0 = swap ? sp : cp;
  s = (quadrant == 2 || quadrant == 3) ? -s0 : s0;
  c = (quadrant == 1 || quadrant == 2) ? -c0 : c0;
}

// atan2: octant reduction to |t| <= tan(pi/8), then the odd Taylor series of atan to t^13
// (truncation |t|^15/15 < 1.2e-7). atan2(0, 0) = 0.
inline float fast_atan2(float y, float x) {
  const float ax = std::fabs(x), ay = std::fabs(y);
  const float hi = ax > ay ? ax : ay, lo = ax > ay ? ay : ax;
  // t = lo / hi in [0, 1]; above tan(pi/8), atan(t) = pi/4 + atan((t - 1)/(t + 1)), and
  // (t - 1)/(t + 1) = (lo - hi)/(lo + hi): one division either way. The halves keep lo + hi
  // finite up to FLT_MAX (halving a normal float is exact).
  const bool big = lo > 0.41421356f * hi;
  const float hl = 0.5f * lo, hh = 0.5f * hi;
  float t = (big ? hl - hh : lo) / (big ? hl + hh : (hi > 0.0f ? hi : 1.0f));
  const float t2 = t * t;
  float a =
      (big ? 0.25f * kPi : 0.0f) +
      t * (1.0f +
           t2 * (-1.0f / 3 +
                 t2 * (1.0f / 5 +
                       t2 * (-1.0f / 7 + t2 * (1.0f / 9 + t2 * (-1.0f / 11 + t2 * (1.0f / 13)))))));
  a = ay > ax ? 0.5f * kPi - a : a;
  a = x < 0.0f ? kPi - a : a;
  return y < 0.0f ? -a : a;
}

}  // namespace batchnav
