#include "core/batch_state.hpp"

#include <algorithm>
#include <functional>
#include <memory>
#include <type_traits>
#include <vector>

namespace batchnav {

namespace {
// Instances per part for a request of rows_per_part (0, or n and more: one part of n).
int normal_part_rows(int rows_per_part, int n) {
  return rows_per_part > 0 && rows_per_part < n ? rows_per_part : std::max(n, 1);
}

// Calls f(column, width) for every split column (width: elements per instance).
template <class S, class F>
void each_split(S& s, F&& f) {
  for (auto* c : {&s.x,       &s.y,        &s.yaw,      &s.cos_yaw,   &s.sin_yaw,
                  &s.v,       &s.w,        &s.wheel_l,  &s.wheel_r,   &s.prev_a0,
                  &s.prev_a1, &s.target_x, &s.target_y, &s.prev_dist, &s.segment_return,
                  &s.time,    &s.seen_x,   &s.seen_y,   &s.end_x,     &s.end_y})
    f(*c, 1);
  f(s.stage_x, s.n_stages);
  f(s.stage_y, s.n_stages);
  for (auto* c : {&s.stage, &s.ended_stage, &s.step_count, &s.target_index}) f(*c, 1);
  f(s.episode_end, 1);
  f(s.episode, 1);
  f(s.segment, 1);
  f(s.rng_counter, 1);
  f(s.moving_x, s.n_moving);
  f(s.moving_y, s.n_moving);
  f(s.moving_a, s.n_moving);
  f(s.ranges, s.ranges_stride);
  f(s.zone_ranges, s.zone_rows ? s.ranges_stride : 0);
}
}  // namespace

void BatchState::resize(int n_instances, int obs_width, int readings, int moving, int stages,
                        bool zones, int rows_per_part) {
  n = n_instances;
  obs_dim = obs_width;
  n_readings = readings;
  n_moving = moving;
  ranges_stride = (readings + 15) / 16 * 16;
  n_stages = stages;
  zone_rows = zones;
  part_rows = normal_part_rows(rows_per_part, n);
  const size_t N = size_t(n);
  each_split(*this, [&](auto& c, int width) {
    c.assign(N, size_t(width), size_t(part_rows), typename std::decay_t<decltype(c)>::value_type{});
  });
  reward.assign(N, 0.0f);
  obs.assign(N * obs_width, 0.0f);
  final_obs.assign(N * obs_width, 0.0f);
  action.assign(N * kActDim, 0.0f);
  terminated.assign(N, 0);
  truncated.assign(N, 0);
  outcome.assign(N, 0);
}

void BatchState::repart(int rows_per_part) {
  const int rows = normal_part_rows(rows_per_part, n);
  if (rows == part_rows) return;
  // Every new column first, then the (noexcept) moves: a failed allocation leaves the state as
  // it was.
  std::vector<std::function<void()>> moves;
  each_split(*this, [&](auto& c, int) {
    using C = std::decay_t<decltype(c)>;
    auto fresh = std::make_shared<C>(c.reparted(size_t(rows)));
    moves.emplace_back([&c, fresh] { c = std::move(*fresh); });
  });
  for (auto& move : moves) move();
  part_rows = rows;
}

namespace {
inline void fnv_bytes(uint64_t& h, const unsigned char* p, size_t n) {
  for (size_t i = 0; i < n; ++i) {
    h ^= p[i];
    h *= 0x100000001b3ull;
  }
}
template <class T>
void fnv(uint64_t& h, const Column<T>& c) {
  fnv_bytes(h, reinterpret_cast<const unsigned char*>(c.data()), c.size() * sizeof(T));
}
template <class T>
void fnv(uint64_t& h, const SplitColumn<T>& c) {
  c.for_each_part([&](const T* p, size_t count, size_t) {
    fnv_bytes(h, reinterpret_cast<const unsigned char*>(p), count * sizeof(T));
  });
}
}  // namespace

uint64_t BatchState::hash() const {
  uint64_t h = 0xcbf29ce484222325ull;
  for (const SplitColumn<float>* c : {&x,       &y,        &yaw,      &cos_yaw,   &sin_yaw,
                                      &v,       &w,        &wheel_l,  &wheel_r,   &prev_a0,
                                      &prev_a1, &target_x, &target_y, &prev_dist, &segment_return,
                                      &time,    &moving_x, &moving_y, &moving_a,  &ranges})
    fnv(h, *c);
  fnv(h, obs);
  fnv(h, final_obs);
  fnv(h, reward);
  for (const SplitColumn<float>* c :
       {&stage_x, &stage_y, &seen_x, &seen_y, &zone_ranges, &end_x, &end_y})
    fnv(h, *c);
  fnv(h, stage);
  fnv(h, ended_stage);
  fnv(h, episode_end);
  fnv(h, step_count);
  fnv(h, target_index);
  fnv(h, episode);
  fnv(h, segment);
  fnv(h, rng_counter);
  fnv(h, terminated);
  fnv(h, truncated);
  fnv(h, outcome);
  return h;
}

}  // namespace batchnav
