// Contacts: the robot disc against the colliders, the moving obstacles and the impassable zones.
#include <cmath>

#include "core/collision.hpp"
#include "envs/pipeline.hpp"

namespace batchnav {

namespace {

// Points along a step longer than the robot radius, so that it cannot jump a thin wall: the
// step is tested at k - 1 points between its ends (k = 1: its end only).
int points_along_step(const StepModel& m) {
  const float step_len = m.v_max * m.dt;
  return step_len > m.radius ? int(std::ceil(step_len / m.radius)) : 1;
}

// The robot disc overlapping an impassable zone at the end of the step, or on the way there.
void zone_contacts(const StepModel& m, const BatchState& st, Range r, ChunkScratch& s) {
  const int n = r.size(), k = points_along_step(m);
  const float rad = m.radius;
  const float* x = view(st.x, r);
  const float* y = view(st.y, r);
  for (int i = 0; i < n; ++i) s.zone[i] = 0;
  if (!m.has_zones) return;
  for (int i = 0; i < n; ++i) {
    const float ex = x[r.begin + i], ey = y[r.begin + i], px = s.px[i], py = s.py[i];
    s.zone[i] = circle_hits_map(m.world.zones, ex, ey, rad);
    for (int j = 1; j < k && !s.zone[i]; ++j) {
      const float f = float(j) / float(k);
      s.zone[i] = circle_hits_map(m.world.zones, px + f * (ex - px), py + f * (ey - py), rad);
    }
  }
}

}  // namespace

// Exact robot-disc overlap, one collider at a time over the chunk's robots (vectorised). Under
// the lidar rule a contact does not end the episode: the robot is held at its previous
// position, as Gazebo's physics blocks a robot whose rays missed the obstacle.
void resolve_contacts(const StepModel& m, BatchState& st, Range r, ChunkScratch& s) {
  const float rad = m.radius;
  float* x = view(st.x, r);
  float* y = view(st.y, r);
  const int b = r.begin, n = r.size();
  uint8_t* contact = s.contact;
  circles_hit_map(m.world.map, x + b, y + b, n, rad, contact);
  if (st.n_moving > 0)
    for (int i = 0; i < n; ++i)
      contact[i] |= circle_hits_moving(moving_of(m, st, b + i), x[b + i], y[b + i], rad);
  const int k = points_along_step(m);
  for (int i = 0; i < n && k > 1; ++i) {
    const MovingSpan moving = moving_of(m, st, b + i);
    for (int j = 1; j < k && !contact[i]; ++j) {
      const float f = float(j) / float(k);
      const float qx = s.px[i] + f * (x[b + i] - s.px[i]), qy = s.py[i] + f * (y[b + i] - s.py[i]);
      contact[i] =
          circle_hits_map(m.world.map, qx, qy, rad) || circle_hits_moving(moving, qx, qy, rad);
    }
  }
  if (m.collision_rule == CollisionRule::kLidar) {
    const float* px = s.px;
    const float* py = s.py;
#pragma omp simd
    for (int i = 0; i < n; ++i) {
      x[b + i] = contact[i] ? px[i] : x[b + i];
      y[b + i] = contact[i] ? py[i] : y[b + i];
    }
  }
  zone_contacts(m, st, r, s);
}

}  // namespace batchnav
