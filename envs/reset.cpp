// Resets: the whole batch at reset(seed), and each robot whose segment ended in a step
// (auto-reset; env.hpp has the semantics). Every reset writes the first observation of what
// follows, and an ended segment's final observation is kept in final_obs first.
#include <algorithm>
#include <cmath>
#include <cstring>

#include "core/fastmath.hpp"
#include "envs/pipeline.hpp"

namespace batchnav {

namespace {

// The segment of robot i ended in this step (st.outcome[i]): keep its final observation, then
// reset it (back to the start on a full reset, else a new target from where it is).
void end_segment(const StepModel& m, BatchState& st, int i) {
  const int od = st.obs_dim;
  std::copy_n(st.obs.data() + size_t(i) * od, od, st.final_obs.data() + size_t(i) * od);
  // An arrival ends the episode only at the last of a multi-stage episode's targets, or on
  // the episode's last step (env.max_episode_steps).
  const bool full = st.outcome[i] != kArrival ||
                    (m.n_stages > 0 && st.stage[i] + 1 >= m.n_stages) ||
                    st.episode_steps[i] >= m.max_episode_steps;
  st.ended_stage[i] = st.stage[i];
  st.end_x[i] = st.x[i];
  st.end_y[i] = st.y[i];
  st.episode_end[i] = full;
  if (full) ++st.episode[i];
  ++st.segment[i];
  reset_instance(m, st, i, full);
}

}  // namespace

void reset_all(const StepModel& m, BatchState& st, uint64_t seed) {
  st.seed = seed;
  for (int i = 0; i < st.n; ++i) {
    st.noise_key[i] = stream_key(seed, uint64_t(i), uint64_t(RngPurpose::kSensorNoise));
    st.episode[i] = 0;
    st.segment[i] = 0;
    st.rng_counter[i] = 0;
    st.target_index[i] = -1;
    st.target_x[i] = st.target_y[i] = 1e9f;  // no previous goal
    st.reward[i] = 0.0f;
    st.terminated[i] = st.truncated[i] = st.outcome[i] = 0;
    st.stage[i] = st.ended_stage[i] = 0;
    st.episode_end[i] = 0;
    reset_instance(m, st, i, true);
  }
  std::fill(st.final_obs.begin(), st.final_obs.end(), 0.0f);
}

// Full reset: start pose, t = 0, fresh scan; always a new target. Arrival passes full = false.
void reset_instance(const StepModel& m, BatchState& st, int i, bool full) {
  if (full) {
    st.x[i] = m.start_x;
    st.y[i] = m.start_y;
    st.yaw[i] = wrap_angle(m.start_yaw);
    fast_sincos(st.yaw[i], st.sin_yaw[i], st.cos_yaw[i]);
    st.v[i] = st.w[i] = st.wheel_l[i] = st.wheel_r[i] = 0.0f;
    st.prev_a0[i] = st.prev_a1[i] = 0.0f;
    st.time[i] = 0.0f;
    st.episode_steps[i] = 0;
    place_obstacles(m, st, i);
    sense_one(m, st, i);
  }
  Vec2 t;
  if (m.n_stages > 0) {
    if (full)
      draw_stages(m, st, i);
    else
      ++st.stage[i];
    const size_t k = size_t(i) * size_t(m.n_stages) + size_t(st.stage[i]);
    t = {st.stage_x[k], st.stage_y[k]};
  } else {
    t = draw_target(m, st, i, !full);
  }
  st.target_x[i] = t.x;
  st.target_y[i] = t.y;
  st.prev_dist[i] = distance(t.x - st.x[i], t.y - st.y[i]);
  st.step_count[i] = 0;
  st.segment_return[i] = 0.0f;
  see_target(m, st, i);
  observe_one(m, st, i, st.obs.data() + size_t(i) * st.obs_dim);
}

void auto_reset(const StepModel& m, BatchState& st, Range r) {
  uint8_t* episode_end = view(st.episode_end, r);
  std::fill(episode_end + r.begin, episode_end + r.end, uint8_t(0));
  // Most steps end few segments: 8 outcomes at a time, and only a group with one looks closer.
  const uint8_t* outcome = view(st.outcome, r);
  for (int g = r.begin; g < r.end; g += 8) {
    const int g_end = std::min(r.end, g + 8);
    if (g_end - g == 8) {
      uint64_t word;
      std::memcpy(&word, outcome + g, sizeof word);
      if (word == 0) continue;
    }
    for (int i = g; i < g_end; ++i)
      if (outcome[i] != kNoOutcome) end_segment(m, st, i);
  }
}

}  // namespace batchnav
