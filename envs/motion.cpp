// Motion stages: actions to body velocities to poses, and the moving obstacles' poses at the
// episode's time.
#include <cmath>

#include "core/fastmath.hpp"
#include "core/kinematics.hpp"
#include "envs/pipeline.hpp"

namespace batchnav {

namespace {

// The common case, unicycle with one substep, as one vector loop over the chunk.
void integrate_unicycle_range(const StepModel& m, BatchState& st, Range r, ChunkScratch& s) {
  const int b = r.begin, e = r.end;
  const float dt = m.dt, v_max = m.v_max, w_max = m.w_max;
  const float* act = view(st.action, r);
  float a0s[kChunk], a1s[kChunk];  // de-interleaved so the vector loop needs no gathers
  for (int i = b; i < e; ++i) {
    a0s[i - b] = act[2 * i];
    a1s[i - b] = act[2 * i + 1];
  }
  float* __restrict x = view(st.x, r);
  float* __restrict y = view(st.y, r);
  float* __restrict yaw = view(st.yaw, r);
  float* __restrict cy = view(st.cos_yaw, r);
  float* __restrict sy = view(st.sin_yaw, r);
  float* __restrict pa0 = view(st.prev_a0, r);
  float* __restrict pa1 = view(st.prev_a1, r);
  float* __restrict vv = view(st.v, r);
  float* __restrict ww = view(st.w, r);
  float* __restrict time = view(st.time, r);
  float* __restrict px = s.px;
  float* __restrict py = s.py;
#pragma omp simd
  for (int i = b; i < e; ++i) {
    float a0 = a0s[i - b], a1 = a1s[i - b];
    a0 = std::isfinite(a0) ? clamp_val(a0, 0.0f, 1.0f) : 0.0f;
    a1 = std::isfinite(a1) ? clamp_val(a1, -1.0f, 1.0f) : 0.0f;
    pa0[i] = a0;
    pa1[i] = a1;
    const float v = a0 * v_max, w = a1 * w_max;
    px[i - b] = x[i];
    py[i - b] = y[i];
    PoseCS p{x[i], y[i], yaw[i], cy[i], sy[i]};
    integrate_unicycle(p, v, w, dt);
    x[i] = p.x;
    y[i] = p.y;
    yaw[i] = p.yaw;
    cy[i] = p.cos_yaw;
    sy[i] = p.sin_yaw;
    vv[i] = v;
    ww[i] = w;
    time[i] += dt;
  }
}

}  // namespace

// Clamps each action to a0 in [0, 1], a1 in [-1, 1] (non-finite -> 0 in "zero" mode; "error"
// mode rejected them before the step), maps it to (v, w) and integrates the motion model.
// s.px, s.py keep the previous position.
void integrate_motion(const StepModel& m, BatchState& st, Range r, ChunkScratch& s) {
  const bool unicycle = m.drive == Drive::kUnicycle;
  if (unicycle && m.substeps == 1) return integrate_unicycle_range(m, st, r, s);
  const float dt = m.dt / float(m.substeps), v_max = m.v_max, w_max = m.w_max;
  const float* act = view(st.action, r);
  float* x = view(st.x, r);
  float* y = view(st.y, r);
  float* yaw = view(st.yaw, r);
  float* cy = view(st.cos_yaw, r);
  float* sy = view(st.sin_yaw, r);
  float* wl = view(st.wheel_l, r);
  float* wr = view(st.wheel_r, r);
  float* vv = view(st.v, r);
  float* ww = view(st.w, r);
  float* pa0 = view(st.prev_a0, r);
  float* pa1 = view(st.prev_a1, r);
  float* time = view(st.time, r);
  for (int i = r.begin; i < r.end; ++i) {
    float a0 = act[2 * i], a1 = act[2 * i + 1];
    a0 = std::isfinite(a0) ? clamp_val(a0, 0.0f, 1.0f) : 0.0f;
    a1 = std::isfinite(a1) ? clamp_val(a1, -1.0f, 1.0f) : 0.0f;
    pa0[i] = a0;
    pa1[i] = a1;
    s.px[i - r.begin] = x[i];
    s.py[i - r.begin] = y[i];
    PoseCS p{x[i], y[i], yaw[i], cy[i], sy[i]};
    for (int k = 0; k < m.substeps; ++k) {
      float v = a0 * v_max, w = a1 * w_max;
      if (!unicycle) diff_drive_wheels(m.wheels, a0 * v_max, a1 * w_max, dt, wl[i], wr[i], v, w);
      integrate_unicycle(p, v, w, dt);
      vv[i] = v;
      ww[i] = w;
    }
    x[i] = p.x;
    y[i] = p.y;
    yaw[i] = p.yaw;
    cy[i] = p.cos_yaw;
    sy[i] = p.sin_yaw;
    time[i] += m.dt;
  }
}

void move_obstacles(const StepModel& m, BatchState& st, Range r) {
  const int n = st.n_moving;
  if (n == 0) return;
  const float* time = view(st.time, r);
  float* mx = view(st.moving_x, r);
  float* my = view(st.moving_y, r);
  float* ma = view(st.moving_a, r);
  for (int i = r.begin; i < r.end; ++i)
    for (int j = 0; j < n; ++j) {
      const MovingObstacle& o = m.world.moving[size_t(j)];
      const Vec2 p = moving_position(o, time[i], m.moving_omega, m.moving_speed);
      mx[size_t(i) * n + j] = p.x;
      my[size_t(i) * n + j] = p.y;
      ma[size_t(i) * n + j] = moving_angle(o, time[i], m.moving_omega);
    }
}

void place_obstacles(const StepModel& m, BatchState& st, int i) {
  const int n = st.n_moving;
  for (int j = 0; j < n; ++j) {
    const MovingObstacle& o = m.world.moving[size_t(j)];
    const Vec2 p = moving_position(o, 0.0f, m.moving_omega, m.moving_speed);
    st.moving_x[size_t(i) * n + j] = p.x;
    st.moving_y[size_t(i) * n + j] = p.y;
    st.moving_a[size_t(i) * n + j] = moving_angle(o, 0.0f, m.moving_omega);
  }
}

}  // namespace batchnav
