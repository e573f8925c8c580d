// Shared helpers for the batchnav test suite: independent double-precision geometry (the
// references the tests compare against), scene generators, and environment set-up.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/batch_state.hpp"
#include "core/map.hpp"
#include "core/parallel.hpp"
#include "core/rng.hpp"
#include "envs/env.hpp"
#include "envs/settings.hpp"

namespace tst {

// A fresh temporary folder, removed with everything in it when the test leaves its scope.
struct TempDir {
  std::filesystem::path path;
  explicit TempDir(const std::string& prefix = "batchnav_test") {
    std::string t = (std::filesystem::temp_directory_path() / (prefix + "_XXXXXX")).string();
    if (!mkdtemp(t.data())) throw std::runtime_error("mkdtemp failed");
    path = t;
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  std::string operator/(const std::string& name) const { return (path / name).string(); }
  std::string file(const std::string& name) const { return *this / name; }
  // Writes `text` to the file `name` in the folder; returns its path.
  std::string write(const std::string& name, const std::string& text) const {
    std::ofstream(path / name) << text;
    return file(name);
  }
};

// Sets the thread budget for a scope, back to 1 however the test leaves it.
struct BudgetGuard {
  explicit BudgetGuard(int n) { batchnav::set_thread_budget(n); }
  ~BudgetGuard() { batchnav::set_thread_budget(1); }
  BudgetGuard(const BudgetGuard&) = delete;
  BudgetGuard& operator=(const BudgetGuard&) = delete;
};

inline constexpr double kPiD = 3.14159265358979323846;
inline constexpr double kInfD = std::numeric_limits<double>::infinity();

// True under the ASan + UBSan build (BATCHNAV_SANITIZED=1): big loops shrink there.
inline bool sanitized() {
  const char* v = std::getenv("BATCHNAV_SANITIZED");
  return v != nullptr && *v != '\0' && std::string(v) != "0";
}
inline int scaled(int full, int small) {
  return sanitized() ? small : full;
}

// ---------------------------------------------------------------------------------------------
// Independent geometry in double precision.

// Distance from a point to the solid of an oriented box (0 inside).
inline double dist_box(double px, double py, const batchnav::Box& b) {
  const double c = std::cos(double(b.angle)), s = std::sin(double(b.angle));
  const double rx = px - b.cx, ry = py - b.cy;
  const double lx = rx * c + ry * s, ly = -rx * s + ry * c;
  const double dx = std::max(std::fabs(lx) - b.hx, 0.0), dy = std::max(std::fabs(ly) - b.hy, 0.0);
  return std::hypot(dx, dy);
}

// Depth of a point inside a box (> 0 inside, <= 0 outside): distance to the nearest face.
inline double depth_in_box(double px, double py, const batchnav::Box& b) {
  const double c = std::cos(double(b.angle)), s = std::sin(double(b.angle));
  const double rx = px - b.cx, ry = py - b.cy;
  const double lx = rx * c + ry * s, ly = -rx * s + ry * c;
  return std::min(b.hx - std::fabs(lx), b.hy - std::fabs(ly));
}

inline double dist_segment(double px, double py, const batchnav::Segment& g) {
  const double ex = double(g.x1) - g.x0, ey = double(g.y1) - g.y0;
  double t = ((px - g.x0) * ex + (py - g.y0) * ey) / (ex * ex + ey * ey);
  t = std::clamp(t, 0.0, 1.0);
  return std::hypot(g.x0 + t * ex - px, g.y0 + t * ey - py);
}

inline double dist_circle(double px, double py, double cx, double cy, double r) {
  return std::max(std::hypot(px - cx, py - cy) - r, 0.0);
}

// Distance from a point to the nearest collider solid of a map (0 inside any), +inf if empty.
inline double map_distance(const batchnav::Map& m, double px, double py) {
  double best = kInfD;
  for (const auto& b : m.boxes()) best = std::min(best, dist_box(px, py, b));
  for (const auto& g : m.segments()) best = std::min(best, dist_segment(px, py, g));
  for (const auto& c : m.circles()) best = std::min(best, dist_circle(px, py, c.cx, c.cy, c.r));
  return best;
}

// Axis-aligned extent of a box whose angle is a multiple of 90 degrees.
struct Extent {
  double x0, y0, x1, y1;
};
inline Extent box_extent(const batchnav::Box& b) {
  const double c = std::fabs(std::cos(double(b.angle))), s = std::fabs(std::sin(double(b.angle)));
  const double ex = c * b.hx + s * b.hy, ey = s * b.hx + c * b.hy;
  return {b.cx - ex, b.cy - ey, b.cx + ex, b.cy + ey};
}

// Distance along a ray from (ox, oy) at angle a (rad) to the inside of the axis-aligned square
// room |x|, |y| <= h that contains the origin (walls as closed half-planes).
inline double room_ray(double ox, double oy, double a, double h) {
  const double c = std::cos(a), s = std::sin(a);
  double t = kInfD;
  if (c > 1e-12) t = std::min(t, (h - ox) / c);
  if (c < -1e-12) t = std::min(t, (-h - ox) / c);
  if (s > 1e-12) t = std::min(t, (h - oy) / s);
  if (s < -1e-12) t = std::min(t, (-h - oy) / s);
  return t;
}

// Python's round(): round half to even, written out (independent of the FP rounding mode).
inline double py_round(double v) {
  const double f = std::floor(v);
  const double diff = v - f;
  if (diff < 0.5) return f;
  if (diff > 0.5) return f + 1.0;
  return std::fmod(f, 2.0) == 0.0 ? f : f + 1.0;
}

// Wraps degrees to [-180, 180).
inline double wrap_deg(double d) {
  d = std::fmod(d + 180.0, 360.0);
  if (d < 0.0) d += 360.0;
  return d - 180.0;
}
// Wraps radians to [-pi, pi).
inline double wrap_rad(double a) {
  a = std::fmod(a + kPiD, 2.0 * kPiD);
  if (a < 0.0) a += 2.0 * kPiD;
  return a - kPiD;
}

// Exact unicycle arc in double: (v, w) held for dt.
inline void arc(double& x, double& y, double& yaw, double v, double w, double dt) {
  if (w == 0.0) {
    x += v * dt * std::cos(yaw);
    y += v * dt * std::sin(yaw);
    return;
  }
  const double y1 = yaw + w * dt;
  x += v / w * (std::sin(y1) - std::sin(yaw));
  y -= v / w * (std::cos(y1) - std::cos(yaw));
  yaw = wrap_rad(y1);
}
// Smallest absolute difference between two angles (rad).
inline double angle_diff(double a, double b) {
  return std::fabs(wrap_rad(a - b));
}

// Degrees of an angle in [0, 360).
inline double deg_0_360(double rad) {
  double d = rad * 180.0 / kPiD;
  d = std::fmod(d, 360.0);
  if (d < 0.0) d += 360.0;
  return d;
}

// ---------------------------------------------------------------------------------------------
// Random scenes.

struct Rng {
  batchnav::CounterRng r;
  explicit Rng(uint64_t key) : r(key) {}
  double u(double lo, double hi) {
    return lo + (hi - lo) * (double(r.next_u64() >> 11) * 0x1.0p-53);
  }
  int below(int n) { return int(r.below(uint32_t(n))); }
};

// A BatchState of n instances whose observations are uniform in [-1, 1] (learner tests).
inline batchnav::BatchState random_obs_state(int n, int obs_dim, Rng& g) {
  batchnav::BatchState st;
  st.resize(n, obs_dim, 1, 0);
  for (float& x : st.obs) x = float(g.u(-1, 1));
  return st;
}

// One act + observe of an agent (DDPG, MDDPG) with the given per-instance outcomes (0 none,
// 1 arrival, 2 collision, 3 timeout, 4 impassable) as BatchEnv reports them: an arrival ends a
// segment, the others an episode. Returns the number of update rounds run afterwards.
template <class Agent>
int step_with(Agent& d, batchnav::BatchState& st, Rng& g, int64_t& step, int64_t& env_steps,
              const std::vector<int>& outcome) {
  std::vector<float> a(size_t(2 * st.n));
  d.act(st, a.data(), step++);
  for (float& x : st.obs) x = float(g.u(-1, 1));
  for (float& x : st.final_obs) x = float(g.u(-1, 1));
  for (int i = 0; i < st.n; ++i) {
    const int o = outcome.empty() ? 0 : outcome[size_t(i)];
    st.outcome[i] = uint8_t(o);
    st.terminated[i] = o == 1 || o == 2 || o == 4;
    st.truncated[i] = o == 3;
    st.episode_end[i] = o >= 2;
    st.reward[i] = float(g.u(-1, 1));
  }
  env_steps += st.n;
  d.observe(st, env_steps);
  int rounds = 0;
  while (d.update_due()) {
    d.update();
    ++rounds;
  }
  return rounds;
}

// A random scene of axis-aligned boxes (some rotated by multiples of 90 degrees), rotated boxes,
// segments and circles inside [-span, span]^2.
inline batchnav::Map random_scene(Rng& g, int n_objects, double span = 4.0) {
  batchnav::Map m;
  for (int i = 0; i < n_objects; ++i) {
    const float cx = float(g.u(-span, span)), cy = float(g.u(-span, span));
    switch (g.below(5)) {
      case 0: {  // axis-aligned box
        const float hx = float(g.u(0.05, 0.8)), hy = float(g.u(0.05, 0.8));
        m.add_box({cx, cy, hx, hy, 0.0f});
        break;
      }
      case 1: {  // a multiple of 90 degrees: stored as an AABB with swapped extents
        const float hx = float(g.u(0.05, 0.8)), hy = float(g.u(0.05, 0.8));
        const int q = g.below(4) - 1;  // -1, 0, 1, 2
        m.add_box({cx, cy, hx, hy, float(q) * 0.5f * float(kPiD)});
        break;
      }
      case 2: {  // rotated box
        const float hx = float(g.u(0.05, 0.8)), hy = float(g.u(0.05, 0.8));
        m.add_box({cx, cy, hx, hy, float(g.u(-kPiD, kPiD))});
        break;
      }
      case 3: {  // segment
        const double a = g.u(-kPiD, kPiD), len = g.u(0.2, 2.5);
        m.add_segment({cx, cy, float(cx + len * std::cos(a)), float(cy + len * std::sin(a))});
        break;
      }
      default:
        m.add_circle({cx, cy, float(g.u(0.05, 0.7))});
        break;
    }
  }
  return m;
}

// A point in [-lim, lim]^2 at least `clear` from every collider's solid.
inline bool sample_free_point(Rng& g, const batchnav::Map& m, double lim, double clear, double& x,
                              double& y) {
  for (int attempt = 0; attempt < 1000; ++attempt) {
    x = double(float(g.u(-lim, lim)));
    y = double(float(g.u(-lim, lim)));
    if (map_distance(m, x, y) > clear) return true;
  }
  return false;
}

// ---------------------------------------------------------------------------------------------
// Environments.

inline batchnav::Settings settings_for(const std::string& world,
                                       std::vector<std::string> overrides) {
  return batchnav::resolve_settings(world, "", overrides);
}

inline std::unique_ptr<batchnav::BatchEnv> make_env(const std::string& world,
                                                    std::vector<std::string> overrides) {
  return std::make_unique<batchnav::BatchEnv>(settings_for(world, std::move(overrides)));
}

// Steps with the same action for every instance.
inline void step_all(batchnav::BatchEnv& env, float a0, float a1) {
  std::vector<float> a(size_t(env.n_envs()) * 2);
  for (int i = 0; i < env.n_envs(); ++i) {
    a[2 * i] = a0;
    a[2 * i + 1] = a1;
  }
  env.step(a);
}

}  // namespace tst
