// core/kinematics.hpp: the unicycle arc and the differential-drive wheel model, against the
// closed forms in double precision.
#include <gtest/gtest.h>

#include <cmath>

#include "core/kinematics.hpp"
#include "test_helpers.hpp"

using namespace batchnav;
using tst::kPiD;

namespace {

struct PoseD {
  double x, y, yaw;
};

// Exact arc of constant (v, w) over dt, textbook form (straight line for w = 0).
PoseD arc(PoseD p, double v, double w, double dt) {
  if (w == 0.0) return {p.x + v * dt * std::cos(p.yaw), p.y + v * dt * std::sin(p.yaw), p.yaw};
  const double y1 = p.yaw + w * dt;
  return {p.x + v / w * (std::sin(y1) - std::sin(p.yaw)),
          p.y - v / w * (std::cos(y1) - std::cos(p.yaw)), tst::wrap_rad(y1)};
}

// The same arc written without cancellation for tiny w dt (chord of length 2 v/w sin(th/2) at
// the mid heading); used where the textbook form loses digits.
PoseD arc_stable(PoseD p, double v, double w, double dt) {
  const double th = w * dt;
  const double chord = std::fabs(th) < 1e-300 ? v * dt : 2.0 * v / w * std::sin(0.5 * th);
  const double mid = p.yaw + 0.5 * th;
  return {p.x + chord * std::cos(mid), p.y + chord * std::sin(mid), tst::wrap_rad(p.yaw + th)};
}

PoseCS make_pose(double x, double y, double yaw) {
  const float fy = float(yaw);
  return {float(x), float(y), fy, std::cos(fy), std::sin(fy)};
}

void expect_pose_near(const PoseCS& got, const PoseD& want, double tol, const char* what) {
  EXPECT_NEAR(got.x, want.x, tol) << what;
  EXPECT_NEAR(got.y, want.y, tol) << what;
  EXPECT_LT(tst::angle_diff(got.yaw, want.yaw), tol)
      << what << " yaw " << got.yaw << " vs " << want.yaw;
  EXPECT_GE(got.yaw, -kPi) << what;
  EXPECT_LT(got.yaw, kPi) << what;
  // The cached cosine and sine describe the new heading.
  EXPECT_NEAR(got.cos_yaw, std::cos(want.yaw), 2e-6) << what;
  EXPECT_NEAR(got.sin_yaw, std::sin(want.yaw), 2e-6) << what;
}

}  // namespace

TEST(Unicycle, MatchesClosedFormForRandomCommands) {
  tst::Rng g(stream_key(0x51, 1));
  const int n = tst::scaled(20000, 5000);
  for (int i = 0; i < n; ++i) {
    const double x0 = double(float(g.u(-4, 4))), y0 = double(float(g.u(-4, 4)));
    const double yaw0 = double(float(g.u(-kPiD, kPiD - 1e-6)));
    const double v = double(float(g.u(-1.0, 1.0)));
    const double w = double(float(g.u(-3.0, 3.0)));
    const double dt = double(float(g.u(0.01, 1.0)));
    PoseCS p = make_pose(x0, y0, yaw0);
    // The reference starts from the float pose actually passed in.
    const PoseD want = arc({p.x, p.y, p.yaw}, v, float(w), float(dt));
    integrate_unicycle(p, float(v), float(w), float(dt));
    expect_pose_near(p, want, 1e-5, "random");
    if (HasFailure()) {
      ADD_FAILURE() << "x0=" << x0 << " y0=" << y0 << " yaw0=" << yaw0 << " v=" << v << " w=" << w
                    << " dt=" << dt;
      return;
    }
  }
}

TEST(Unicycle, TinyTurnRates) {
  // |w dt| down to 1e-6 and below, where the textbook v/w form cancels catastrophically.
  const double ths[] = {0.0, 1e-12, -1e-9, 1e-6, -1e-6, 3e-5, -2e-4, 1e-3, 0.01, -0.05};
  tst::Rng g(stream_key(0x52, 2));
  for (double th : ths)
    for (int rep = 0; rep < 50; ++rep) {
      const double dt = double(float(g.u(0.05, 0.5)));
      const double w = th / dt;
      const double v = double(float(g.u(-0.5, 0.5)));
      PoseCS p = make_pose(g.u(-3, 3), g.u(-3, 3), g.u(-kPiD, kPiD - 1e-6));
      const PoseD want = arc_stable({p.x, p.y, p.yaw}, v, double(float(w)), double(float(dt)));
      integrate_unicycle(p, float(v), float(w), float(dt));
      expect_pose_near(p, want, 1e-5, "tiny w dt");
      if (HasFailure()) {
        ADD_FAILURE() << "th=" << th << " v=" << v << " dt=" << dt;
        return;
      }
    }
}

TEST(Unicycle, LargeTurnAngles) {
  // |w dt| > 1 rad, up to several turns.
  tst::Rng g(stream_key(0x53, 3));
  for (int i = 0; i < 5000; ++i) {
    const double dt = double(float(g.u(0.2, 1.0)));
    const double mag = g.u(1.0 / dt + 1e-3, 20.0);
    const double w = double(float(g.below(2) ? mag : -mag));
    const double v = double(float(g.u(-1.0, 1.0)));
    PoseCS p = make_pose(g.u(-3, 3), g.u(-3, 3), g.u(-kPiD, kPiD - 1e-6));
    ASSERT_GT(std::fabs(w * dt), 1.0);
    const PoseD want = arc({p.x, p.y, p.yaw}, v, w, dt);
    integrate_unicycle(p, float(v), float(w), float(dt));
    expect_pose_near(p, want, 1e-5, "large w dt");
    if (HasFailure()) {
      ADD_FAILURE() << "w=" << w << " v=" << v << " dt=" << dt;
      return;
    }
  }
}

TEST(Unicycle, StraightLineWhenNotTurning) {
  PoseCS p = make_pose(1.0, -2.0, 0.0);
  integrate_unicycle(p, 0.25f, 0.0f, 0.2f);
  EXPECT_NEAR(p.x, 1.05, 1e-7);
  EXPECT_NEAR(p.y, -2.0, 1e-7);
  EXPECT_EQ(p.yaw, 0.0f);

  const double yaw = 2.0;
  PoseCS q = make_pose(0.0, 0.0, yaw);
  integrate_unicycle(q, 0.5f, 0.0f, 2.0f);
  EXPECT_NEAR(q.x, std::cos(double(float(yaw))), 1e-6);
  EXPECT_NEAR(q.y, std::sin(double(float(yaw))), 1e-6);
  EXPECT_FLOAT_EQ(q.yaw, float(yaw));

  // Turning in place does not move the robot.
  PoseCS r = make_pose(0.3, 0.4, 0.5);
  integrate_unicycle(r, 0.0f, 1.0f, 0.2f);
  EXPECT_FLOAT_EQ(r.x, 0.3f);
  EXPECT_FLOAT_EQ(r.y, 0.4f);
  EXPECT_NEAR(r.yaw, 0.7, 1e-6);
}

TEST(Unicycle, QuarterCircleByHand) {
  // v = 1, w = pi/2 for 1 s from the origin facing +x: a quarter circle of radius 2/pi.
  PoseCS p = make_pose(0, 0, 0);
  integrate_unicycle(p, 1.0f, float(kPiD / 2), 1.0f);
  EXPECT_NEAR(p.x, 2.0 / kPiD, 1e-6);
  EXPECT_NEAR(p.y, 2.0 / kPiD, 1e-6);
  EXPECT_NEAR(p.yaw, kPiD / 2, 1e-6);
  // And a half circle, backwards: v = -1, w = pi over 1 s gives (0, -2/pi).
  PoseCS q = make_pose(0, 0, 0);
  integrate_unicycle(q, -1.0f, float(kPiD) * 0.999999f, 1.0f);
  EXPECT_NEAR(q.x, 0.0, 1e-5);
  EXPECT_NEAR(q.y, -2.0 / kPiD, 1e-5);
}

TEST(Unicycle, HeadingWrapsToMinusPiPi) {
  // Crossing +pi: start just below pi, turn left by 0.02 rad.
  PoseCS p = make_pose(0, 0, kPiD - 0.01);
  integrate_unicycle(p, 0.1f, 0.1f, 0.2f);
  EXPECT_NEAR(p.yaw, -kPiD + 0.01, 1e-5);
  EXPECT_GE(p.yaw, -kPi);
  EXPECT_LT(p.yaw, kPi);
  // Crossing -pi the other way.
  PoseCS q = make_pose(0, 0, -kPiD + 0.01);
  integrate_unicycle(q, 0.1f, -0.1f, 0.2f);
  EXPECT_NEAR(q.yaw, kPiD - 0.01, 1e-5);
  EXPECT_LT(q.yaw, kPi);
  // Many steps of spinning keep the heading in range and track the total angle.
  PoseCS r = make_pose(0, 0, 0);
  double total = 0;
  for (int k = 0; k < 2000; ++k) {
    integrate_unicycle(r, 0.0f, 2.7f, 0.2f);
    total += double(2.7f) * double(0.2f);
    ASSERT_GE(r.yaw, -kPi);
    ASSERT_LT(r.yaw, kPi);
  }
  EXPECT_LT(tst::angle_diff(r.yaw, total), 2e-3);  // float accumulation over 2000 steps
  // wrap_angle itself.
  for (double a : {0.0, 3.0, -3.0, 3.2, -3.2, 7.0, -7.0, 100.0, -100.0, 1e4}) {
    const float w = wrap_angle(float(a));
    EXPECT_GE(w, -kPi) << a;
    EXPECT_LT(w, kPi) << a;
    EXPECT_LT(tst::angle_diff(w, double(float(a))), 1e-3 * std::max(1.0, std::fabs(a) / 100)) << a;
  }
  EXPECT_FLOAT_EQ(wrap_angle(kPi), -kPi);
  EXPECT_FLOAT_EQ(wrap_angle(-kPi), -kPi);
}

TEST(Unicycle, SubstepsComposeToOneStep) {
  tst::Rng g(stream_key(0x54, 4));
  for (int i = 0; i < 2000; ++i) {
    const float v = float(g.u(-1, 1)), w = float(g.u(-4, 4)), dt = float(g.u(0.05, 0.5));
    const PoseCS start = make_pose(g.u(-2, 2), g.u(-2, 2), g.u(-kPiD, kPiD - 1e-6));
    PoseCS one = start, ten = start;
    integrate_unicycle(one, v, w, dt);
    for (int k = 0; k < 10; ++k) integrate_unicycle(ten, v, w, dt / 10.0f);
    ASSERT_NEAR(one.x, ten.x, 1e-5) << "v=" << v << " w=" << w << " dt=" << dt;
    ASSERT_NEAR(one.y, ten.y, 1e-5) << "v=" << v << " w=" << w << " dt=" << dt;
    ASSERT_LT(tst::angle_diff(one.yaw, ten.yaw), 1e-5);
    // Both on the same arc as the closed form.
    const PoseD want = arc({start.x, start.y, start.yaw}, v, w, dt);
    ASSERT_NEAR(ten.x, want.x, 1e-5);
    ASSERT_NEAR(ten.y, want.y, 1e-5);
  }
}

TEST(DiffDrive, WheelSpeedsToBodyVelocities) {
  DiffDriveParams d;  // TB3 Burger
  EXPECT_FLOAT_EQ(d.wheel_radius, 0.033f);
  EXPECT_FLOAT_EQ(d.wheel_separation, 0.160f);
  const double R = 0.033, L = 0.160;
  tst::Rng g(stream_key(0x55, 5));
  for (int i = 0; i < 2000; ++i) {
    // Commands inside the wheel limit: the model reproduces them.
    const double v = g.u(-0.1, 0.1), w = g.u(-1.0, 1.0);
    float wl = 0, wr = 0, vo = 0, wo = 0;
    diff_drive_wheels(d, float(v), float(w), 0.2f, wl, wr, vo, wo);
    const double wr_ref = (v + w * L / 2) / R, wl_ref = (v - w * L / 2) / R;
    ASSERT_NEAR(wr, wr_ref, 1e-4);
    ASSERT_NEAR(wl, wl_ref, 1e-4);
    ASSERT_NEAR(vo, R * (wr_ref + wl_ref) / 2, 1e-6);
    ASSERT_NEAR(wo, R * (wr_ref - wl_ref) / L, 1e-5);
    ASSERT_NEAR(vo, v, 1e-6);
    ASSERT_NEAR(wo, w, 1e-5);
  }
  // Straight ahead at 0.1 m/s: both wheels at 0.1 / 0.033 rad/s.
  float wl = 0, wr = 0, vo = 0, wo = 0;
  diff_drive_wheels(d, 0.1f, 0.0f, 0.2f, wl, wr, vo, wo);
  EXPECT_NEAR(wl, 0.1 / R, 1e-5);
  EXPECT_NEAR(wr, 0.1 / R, 1e-5);
  EXPECT_NEAR(wo, 0.0, 1e-7);
  // Spinning at 1 rad/s: wheels at -+ L/2 / R.
  diff_drive_wheels(d, 0.0f, 1.0f, 0.2f, wl, wr, vo, wo);
  EXPECT_NEAR(wr, 0.08 / R, 1e-5);
  EXPECT_NEAR(wl, -0.08 / R, 1e-5);
  EXPECT_NEAR(vo, 0.0, 1e-7);
  EXPECT_NEAR(wo, 1.0, 1e-6);
}

TEST(DiffDrive, WheelSpeedClamp) {
  DiffDriveParams d;
  d.wheel_speed_max = 6.67f;
  float wl = 0, wr = 0, v = 0, w = 0;
  // 0.5 m/s needs 15.2 rad/s: both wheels clamp, giving 0.033 * 6.67 = 0.22 m/s.
  diff_drive_wheels(d, 0.5f, 0.0f, 0.2f, wl, wr, v, w);
  EXPECT_FLOAT_EQ(wl, 6.67f);
  EXPECT_FLOAT_EQ(wr, 6.67f);
  EXPECT_NEAR(v, 0.033 * 6.67, 1e-6);
  EXPECT_NEAR(w, 0.0, 1e-7);
  // Reverse clamps too.
  diff_drive_wheels(d, -0.5f, 0.0f, 0.2f, wl, wr, v, w);
  EXPECT_FLOAT_EQ(wl, -6.67f);
  EXPECT_FLOAT_EQ(wr, -6.67f);
  // Fast turn with forward speed: the right wheel clamps alone.
  // v = 0.2, w = 2: wr = (0.2 + 0.16)/0.033 = 10.9 -> 6.67; wl = 0.04/0.033 = 1.212.
  diff_drive_wheels(d, 0.2f, 2.0f, 0.2f, wl, wr, v, w);
  EXPECT_FLOAT_EQ(wr, 6.67f);
  EXPECT_NEAR(wl, 0.04 / 0.033, 1e-5);
  EXPECT_NEAR(v, 0.033 * (6.67 + 0.04 / 0.033) / 2, 1e-6);
  EXPECT_NEAR(w, 0.033 * (6.67 - 0.04 / 0.033) / 0.160, 1e-5);
}

TEST(DiffDrive, AccelerationLimitSlewsWheels) {
  DiffDriveParams d;
  d.wheel_accel_max = 1.0f;  // rad/s^2, gazebo_ros_diff_drive wheelAcceleration
  const float dt = 0.2f;
  float wl = 0, wr = 0, v = 0, w = 0;
  const double target = 0.2 / 0.033;  // 6.06 rad/s
  double expect = 0.0;
  for (int k = 1; k <= 40; ++k) {
    diff_drive_wheels(d, 0.2f, 0.0f, dt, wl, wr, v, w);
    expect = std::min(target, expect + 1.0 * 0.2);
    ASSERT_NEAR(wl, expect, 1e-5) << "call " << k;
    ASSERT_NEAR(wr, expect, 1e-5) << "call " << k;
    ASSERT_NEAR(v, 0.033 * expect, 1e-6);
  }
  // At the target now; a stop command slews down by accel * dt per call.
  diff_drive_wheels(d, 0.0f, 0.0f, dt, wl, wr, v, w);
  EXPECT_NEAR(wl, target - 0.2, 1e-5);
  // Each call moves each wheel by at most accel * dt.
  tst::Rng g(stream_key(0x56, 6));
  d.wheel_accel_max = 5.0f;
  for (int i = 0; i < 1000; ++i) {
    const float l0 = wl, r0 = wr;
    diff_drive_wheels(d, float(g.u(-0.3, 0.3)), float(g.u(-3, 3)), 0.05f, wl, wr, v, w);
    ASSERT_LE(std::fabs(wl - l0), 5.0 * 0.05 + 1e-5);
    ASSERT_LE(std::fabs(wr - r0), 5.0 * 0.05 + 1e-5);
    ASSERT_LE(std::fabs(wl), d.wheel_speed_max + 1e-5);
    ASSERT_LE(std::fabs(wr), d.wheel_speed_max + 1e-5);
    ASSERT_NEAR(v, 0.033 * (double(wl) + wr) / 2, 1e-6);
    ASSERT_NEAR(w, 0.033 * (double(wr) - wl) / 0.160, 1e-5);
  }
}
