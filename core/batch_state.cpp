#include "core/batch_state.hpp"

namespace batchnav {

void BatchState::resize(int n_instances, int obs_width, int readings, int moving, int stages,
                        bool zones) {
  n = n_instances;
  obs_dim = obs_width;
  n_readings = readings;
  n_moving = moving;
  ranges_stride = (readings + 15) / 16 * 16;
  n_stages = stages;
  zone_rows = zones;
  const size_t N = size_t(n);
  for (Column<float>* c : {&x,       &y,        &yaw,      &cos_yaw,   &sin_yaw,
                           &v,       &w,        &wheel_l,  &wheel_r,   &prev_a0,
                           &prev_a1, &target_x, &target_y, &prev_dist, &segment_return,
                           &time,    &reward,   &seen_x,   &seen_y,    &end_x,
                           &end_y})
    c->assign(N, 0.0f);
  stage_x.assign(N * stages, 0.0f);
  stage_y.assign(N * stages, 0.0f);
  stage.assign(N, 0);
  ended_stage.assign(N, 0);
  episode_end.assign(N, 0);
  zone_ranges.assign(zones ? N * ranges_stride : 0, 0.0f);
  step_count.assign(N, 0);
  target_index.assign(N, 0);
  episode.assign(N, 0);
  segment.assign(N, 0);
  rng_counter.assign(N, 0);
  moving_x.assign(N * moving, 0.0f);
  moving_y.assign(N * moving, 0.0f);
  moving_a.assign(N * moving, 0.0f);
  ranges.assign(N * ranges_stride, 0.0f);
  obs.assign(N * obs_width, 0.0f);
  final_obs.assign(N * obs_width, 0.0f);
  action.assign(N * kActDim, 0.0f);
  terminated.assign(N, 0);
  truncated.assign(N, 0);
  outcome.assign(N, 0);
}

namespace {
template <class C>
void fnv(uint64_t& h, const C& c) {
  const auto* p = reinterpret_cast<const unsigned char*>(c.data());
  for (size_t i = 0; i < c.size() * sizeof(typename C::value_type); ++i) {
    h ^= p[i];
    h *= 0x100000001b3ull;
  }
}
}  // namespace

uint64_t BatchState::hash() const {
  uint64_t h = 0xcbf29ce484222325ull;
  for (const Column<float>* c : {&x,       &y,         &yaw,         &cos_yaw,   &sin_yaw,
                                 &v,       &w,         &wheel_l,     &wheel_r,   &prev_a0,
                                 &prev_a1, &target_x,  &target_y,    &prev_dist, &segment_return,
                                 &time,    &moving_x,  &moving_y,    &moving_a,  &ranges,
                                 &obs,     &final_obs, &reward,      &stage_x,   &stage_y,
                                 &seen_x,  &seen_y,    &zone_ranges, &end_x,     &end_y})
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
