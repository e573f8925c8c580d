// core/fastmath.hpp: the vectorisable sincos, atan2 and wrap_angle against libm in double.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <numbers>

#include "core/fastmath.hpp"
#include "core/rng.hpp"

using namespace batchnav;

namespace {
constexpr double kPiD = std::numbers::pi;
}

// The header promises sincos within 2 ulp on [-pi, pi]: checked as an absolute error of 2 ulp
// of the larger of |value| and 2^-10 (near a zero of sin or cos the absolute error is what a
// float argument can carry anyway).
TEST(FastMath, SincosWithinTwoUlpOnMinusPiToPi) {
  CounterRng rng(stream_key(21, 0));
  double worst = 0.0;
  for (int k = 0; k < 200000; ++k) {
    const float x = k < 1000 ? float(-kPiD + 2.0 * kPiD * k / 1000.0) : rng.uniform(-kPi, kPi);
    float s, c;
    fast_sincos(x, s, c);
    const double ts = std::sin(double(x)), tc = std::cos(double(x));
    const double us = 2.0 * std::ldexp(1.0, std::ilogb(std::max(std::fabs(ts), 0x1p-10)) - 23);
    const double uc = 2.0 * std::ldexp(1.0, std::ilogb(std::max(std::fabs(tc), 0x1p-10)) - 23);
    ASSERT_LE(std::fabs(s - ts), us) << "sin(" << x << ")";
    ASSERT_LE(std::fabs(c - tc), uc) << "cos(" << x << ")";
    worst = std::max(worst, std::fabs(s - ts));
  }
  EXPECT_GT(worst, 0.0);  // float results: not exact everywhere
}

// atan2 within 4e-7 rad, in every octant, on the axes, at the octant boundaries and at
// (0, 0) = 0.
TEST(FastMath, Atan2WithinFourTenthsOfAMicroradian) {
  CounterRng rng(stream_key(22, 0));
  for (int k = 0; k < 200000; ++k) {
    float y, x;
    if (k < 3600) {  // a full turn in 0.1 deg steps, radius 1 and 1e-3
      const double a = -kPiD + 2.0 * kPiD * (k % 1800) / 1800.0, r = k < 1800 ? 1.0 : 1e-3;
      y = float(r * std::sin(a)), x = float(r * std::cos(a));
    } else {
      y = rng.uniform(-5.0f, 5.0f), x = rng.uniform(-5.0f, 5.0f);
    }
    const double want = std::atan2(double(y), double(x));
    ASSERT_NEAR(fast_atan2(y, x), want, 4e-7) << "atan2(" << y << ", " << x << ")";
  }
  for (float v : {1.0f, 0.25f, 3.0f}) {
    EXPECT_NEAR(fast_atan2(0.0f, v), 0.0, 1e-12);
    EXPECT_NEAR(fast_atan2(v, 0.0f), kPiD / 2, 4e-7);
    EXPECT_NEAR(fast_atan2(-v, 0.0f), -kPiD / 2, 4e-7);
    EXPECT_NEAR(fast_atan2(0.0f, -v), kPiD, 4e-7);
    EXPECT_NEAR(fast_atan2(v, v), kPiD / 4, 4e-7);
    EXPECT_NEAR(fast_atan2(-v, -v), -3 * kPiD / 4, 4e-7);
    // Either side of tan(pi/8), where the reduction switches.
    const float t = float(std::tan(kPiD / 8));
    EXPECT_NEAR(fast_atan2(v * t, v), std::atan2(double(v * t), double(v)), 4e-7);
    EXPECT_NEAR(fast_atan2(v * std::nextafter(t, 1.0f), v),
                std::atan2(double(v * std::nextafter(t, 1.0f)), double(v)), 4e-7);
  }
  EXPECT_EQ(fast_atan2(0.0f, 0.0f), 0.0f);
  // Near FLT_MAX (lo + hi would overflow) and near the smallest normals.
  for (float scale : {3e38f, 1.5e38f, 1e-37f})
    for (float r : {0.3f, 0.5f, 0.9f, 1.0f}) {
      EXPECT_NEAR(fast_atan2(r * scale, scale), std::atan2(double(r), 1.0), 4e-7)
          << scale << " " << r;
      EXPECT_NEAR(fast_atan2(-scale, -r * scale), std::atan2(-1.0, -double(r)), 4e-7) << scale;
    }
}

TEST(FastMath, WrapAngleLandsInMinusPiToPi) {
  for (float a : {-20.0f, -kPi, -3.0f, 0.0f, 3.0f, kPi, 7.0f, 100.0f}) {
    const float w = wrap_angle(a);
    EXPECT_GE(w, -kPi);
    EXPECT_LT(w, kPi);
    EXPECT_NEAR(std::remainder(double(w) - double(a), 2.0 * kPiD), 0.0, 1e-5) << a;
  }
}
