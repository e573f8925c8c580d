// Reward terms and the outcome of each step (envs/settings.hpp lists the terms with their
// sources; docs/ENVS.md the table). The weights are per-instance columns of BatchState, so one
// batch can hold many reward configurations.
#include <cmath>

#include "core/collision.hpp"
#include "core/fastmath.hpp"
#include "envs/pipeline.hpp"

namespace batchnav {

void set_reward_weights(BatchState& st, int i, const RewardWeights& w) {
  st.w_arrive[i] = w.arrive;
  st.w_collision[i] = w.collision;
  st.w_progress[i] = w.progress;
  st.w_regress[i] = w.regress;
  st.w_regress_const[i] = w.regress_const;
  st.w_g_dis[i] = w.g_dis;
  st.w_distance[i] = w.distance;
  st.w_obstacle[i] = w.obstacle;
  st.w_obstacle_gamma[i] = w.obstacle_gamma;
  st.w_step[i] = w.step;
  st.w_impassable[i] = w.impassable;
}

RewardWeights reward_weights(const BatchState& st, int i) {
  return {st.w_arrive[i],         st.w_collision[i], st.w_progress[i],  st.w_regress[i],
          st.w_regress_const[i],  st.w_g_dis[i],     st.w_distance[i],  st.w_obstacle[i],
          st.w_obstacle_gamma[i], st.w_step[i],      st.w_impassable[i]};
}

// sum_j exp(-gamma |q - o_j|) over every collider and moving obstacle j, o_j its nearest point
// to the robot centre q (seed 003 eq. 13).
float obstacle_penalty_sum(const StepModel& m, const BatchState& st, int i, float gamma) {
  const float x = st.x[i], y = st.y[i];
  const Map& map = m.world.map;
  float sum = 0.0f;
  auto add = [&](float d2) { sum += std::exp(-gamma * std::sqrt(d2)); };
  for (const Aabb& bx : map.aabbs()) add(squared_distance_point_aabb(x, y, bx));
  for (const auto& bx : map.oriented_boxes()) add(squared_distance_point_box(x, y, bx));
  for (const auto& sg : map.segments()) add(squared_distance_point_segment(x, y, sg));
  for (const auto& c : map.circles()) add(squared_distance_point_circle(x, y, c));
  const MovingSpan mv = moving_of(m, st, i);
  for (int j = 0; j < mv.n; ++j) add(squared_distance_to_moving(mv, j, x, y));
  return sum;
}

namespace {

// The obstacle term only where its weight is set: a sum over every collider.
void obstacle_sums(const StepModel& m, const BatchState& st, Range r, float* sum) {
  const float* w_obs = view(st.w_obstacle, r);
  int any_obstacle = 0;
#pragma omp simd reduction(| : any_obstacle)
  for (int i = r.begin; i < r.end; ++i) any_obstacle |= w_obs[i] != 0.0f;
  for (int k = 0; k < r.size(); ++k) sum[k] = 0.0f;
  if (!any_obstacle) return;
  const float* gamma = view(st.w_obstacle_gamma, r);
  for (int i = r.begin; i < r.end; ++i)
    if (w_obs[i] != 0.0f) sum[i - r.begin] = obstacle_penalty_sum(m, st, i, gamma[i]);
}

// The outcome codes into the uint8 exported columns.
void classify(BatchState& st, Range r, const int32_t* code) {
  uint8_t* __restrict outcome = view(st.outcome, r);
  uint8_t* __restrict terminated = view(st.terminated, r);
  uint8_t* __restrict truncated = view(st.truncated, r);
  for (int i = r.begin; i < r.end; ++i) {
    const int32_t c = code[i - r.begin];
    outcome[i] = uint8_t(c);
    terminated[i] = c == kArrival || c == kCollision || c == kImpassable;
    truncated[i] = c == kTimeout;
  }
}

}  // namespace

// Reward terms and termination, vectorised across the chunk's robots:
//   collided = (rule lidar or either) and min reading < c_o, or (rule contact or either) and the
//   disc touches; arrived = d <= c_d; the outcome is the first of arrival, collision,
//   impassable zone, timeout (env.max_steps in the segment or env.max_episode_steps in the
//   episode) that holds.
void score_step(const StepModel& m, BatchState& st, Range r, const ChunkScratch& s) {
  const float c_o = m.collision_range, c_d = m.arrival_radius;
  float lidar_hit_f[kChunk], obstacle_sum[kChunk], contact_f[kChunk], zone_f[kChunk];
  const int b = r.begin, n = r.size();
#pragma omp simd
  for (int k = 0; k < n; ++k) {
    contact_f[k] = s.contact[k] ? 1.0f : 0.0f;
    zone_f[k] = s.zone[k] ? 1.0f : 0.0f;
  }
#pragma omp simd
  for (int k = 0; k < n; ++k) lidar_hit_f[k] = s.min_reading[k] < c_o ? 1.0f : 0.0f;
  obstacle_sums(m, st, r, obstacle_sum);
  const int rule = int(m.collision_rule), max_steps = m.max_steps;
  const int max_episode_steps = m.max_episode_steps;
  const int kLidarRule = int(CollisionRule::kLidar), kContactRule = int(CollisionRule::kContact);
  const bool exclusive = m.reward_exclusive;
  const float* __restrict tx = view(st.target_x, r);
  const float* __restrict ty = view(st.target_y, r);
  const float* __restrict x = view(st.x, r);
  const float* __restrict y = view(st.y, r);
  const float* __restrict wa = view(st.w_arrive, r);
  const float* __restrict wc = view(st.w_collision, r);
  const float* __restrict wp = view(st.w_progress, r);
  const float* __restrict wr = view(st.w_regress, r);
  const float* __restrict wrc = view(st.w_regress_const, r);
  const float* __restrict wg = view(st.w_g_dis, r);
  const float* __restrict wd = view(st.w_distance, r);
  const float* __restrict ws = view(st.w_step, r);
  const float* __restrict wo = view(st.w_obstacle, r);
  const float* __restrict wi = view(st.w_impassable, r);
  float* __restrict prev = view(st.prev_dist, r);
  float* __restrict rew = view(st.reward, r);
  float* __restrict ret = view(st.segment_return, r);
  int32_t* __restrict steps_col = view(st.step_count, r);
  int32_t* __restrict episode_steps_col = view(st.episode_steps, r);
  int32_t code[kChunk];  // outcome, narrowed to the uint8 columns after the vector loop
#pragma omp simd
  for (int i = b; i < r.end; ++i) {
    // Every load is unconditional so that the loop if-converts and vectorises.
    const float w_arrive = wa[i], w_collision = wc[i], w_progress = wp[i];
    const float w_regress = wr[i], w_regress_const = wrc[i], w_gdis = wg[i];
    const float w_distance = wd[i], w_step = ws[i], w_obstacle = wo[i], w_zone = wi[i];
    const float d = distance(tx[i] - x[i], ty[i] - y[i]);
    const float dd = prev[i] - d;
    const bool lidar_hit = lidar_hit_f[i - b] != 0.0f;
    const bool touch = contact_f[i - b] != 0.0f;
    const bool in_zone = zone_f[i - b] != 0.0f;
    const bool arrived = d <= c_d;
    const bool collided = (rule != kContactRule && lidar_hit) | (rule != kLidarRule && touch);
    const bool closer = dd > 0.0f;
    // seed 001 eq. 7 (progress / regress), seed 002 eq. 5 (regress_const), seed 000 eq. 13
    // (g_dis), seed 003 eq. 13 (distance, obstacle), a step term.
    const float shaping = (closer ? w_progress * dd : w_regress * dd + w_regress_const) +
                          (closer ? w_gdis : -w_gdis) - w_distance * d + w_step -
                          w_obstacle * obstacle_sum[i - b];
    const float r_arrive = arrived ? w_arrive : 0.0f;
    const float r_collide = collided ? w_collision : 0.0f;
    const float r_zone = in_zone ? w_zone : 0.0f;
    const float exclusive_reward =
        arrived ? w_arrive : (collided ? w_collision : (in_zone ? w_zone : shaping));
    const float reward = exclusive ? exclusive_reward : shaping + r_arrive + r_collide + r_zone;
    rew[i] = reward;
    ret[i] += reward;
    prev[i] = d;
    const int32_t steps = steps_col[i] + 1;
    steps_col[i] = steps;
    const int32_t episode_steps = episode_steps_col[i] + 1;
    episode_steps_col[i] = episode_steps;
    const bool timeout = (steps >= max_steps) | (episode_steps >= max_episode_steps);
    code[i - b] = arrived    ? int32_t(kArrival)
                  : collided ? int32_t(kCollision)
                  : in_zone  ? int32_t(kImpassable)
                             : (timeout ? int32_t(kTimeout) : 0);
  }
  classify(st, r, code);
}

}  // namespace batchnav
