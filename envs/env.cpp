// The step, in one place (BatchEnv::step_chunk): for each chunk of at most kChunk robots, the
// stages of envs/pipeline.hpp in order. The chunks run in parallel on the thread budget
// (core/parallel.hpp), each thread with its own share of them; every robot's result is the same
// whatever chunk or thread it lands on. The step allocates nothing (scratch arrays are on the
// stack, sized by the chunk), except in the first step after the thread budget changed, when
// the state's split columns move to one part per new thread share (BatchState::repart), and on
// more than 8 threads (the shares' counters; core/parallel.cpp).
#include "envs/env.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <new>
#include <stdexcept>
#include <string>
#include <type_traits>

#include "core/memory.hpp"
#include "core/parallel.hpp"
#include "envs/pipeline.hpp"

namespace batchnav {

BatchEnv::BatchEnv(const Settings& s) : settings_(s), model_(make_step_model(s)) {
  const StepModel& m = model_;
  auto resize = [&](int n) {
    state_.resize(n, m.obs_dim, m.n_readings, int(m.world.moving.size()), m.n_stages,
                  m.zone_readings, rows_per_part(n));
  };
  // The shapes first (no rows), so that the columns' bytes per instance are known before the
  // allocation.
  resize(0);
  const double bytes = double(s.n_envs) * double(state_.bytes_per_instance());
  const std::string what = "run.n_envs = " + std::to_string(s.n_envs) + " with " +
                           std::to_string(m.n_readings) + " readings";
  check_memory(bytes, what);
  try {
    resize(s.n_envs);
  } catch (const std::bad_alloc&) {
    memory_fail(bytes, what);
  }
  for (int i = 0; i < state_.n; ++i) batchnav::set_reward_weights(state_, i, s.reward);
  reset(uint64_t(s.seed));
}

void BatchEnv::reset(uint64_t seed) {
  reset_all(model_, state_, seed);
  refresh_views();
}

void BatchEnv::set_views(unsigned mask) {
  state_.set_views(mask);
  refresh_views();
}

void BatchEnv::refresh_views() {
  if (!state_.views) return;
  const int rows = std::max(state_.part_rows, 1);
  for (int b = 0; b < state_.n; b += rows)
    write_views(state_, {b, std::min(b + rows, state_.n), b / rows});
}

void BatchEnv::set_reward_weights(int i, const RewardWeights& w) {
  batchnav::set_reward_weights(state_, i, w);
}

RewardWeights BatchEnv::reward_weights(int i) const {
  return batchnav::reward_weights(state_, i);
}

void BatchEnv::observe(int i, float* out) const {
  observe_one(model_, state_, i, out);
}

void BatchEnv::step(std::span<const float> actions) {
  const size_t want = size_t(state_.n) * kActDim;
  if (actions.size() != want)
    throw std::invalid_argument("step: got " + std::to_string(actions.size()) +
                                " action values, expected n_envs x 2 = " + std::to_string(want));
  step_all(actions.data(), actions.data() == state_.action.data() ? nullptr : actions.data());
}

void BatchEnv::step() {
  step_all(state_.action.data(), nullptr);
}

void BatchEnv::step_chunk(Range r, const float* actions) {
  const StepModel& m = model_;
  BatchState& st = state_;
  ChunkScratch s;
  if (actions)
    std::copy(actions + size_t(r.begin) * kActDim, actions + size_t(r.end) * kActDim,
              view(st.action, r) + size_t(r.begin) * kActDim);
  integrate_motion(m, st, r, s);
  move_obstacles(m, st, r);
  resolve_contacts(m, st, r, s);
  // The observation reads the pose, the target and the last action, none of which the reward
  // changes: the ray-major scan writes it straight away.
  const int observed = cast_lidar(m, st, r, s);
  score_step(m, st, r, s);
  if (observed < r.end) observe_range(m, st, {observed, r.end, r.part});
  auto_reset(m, st, r);
  if (st.views) write_views(st, r);
}

void BatchEnv::step_all(const float* checked, const float* actions) {
  const int n = state_.n, grain = grain_for(n), rows = std::max(1, rows_per_part(n));
  auto chunk = [this, actions, rows](int b, int e) {
    if (probe_) probe_(probe_ctx_, b, e, false);
    step_chunk({b, e, b / rows}, actions);
    if (probe_) probe_(probe_ctx_, b, e, true);
  };
  // The actions are checked before anything changes, so a rejected step changes nothing.
  if (rows != state_.part_rows) {
    // The first step after a new thread budget: check, then move the split columns to one part
    // per new thread share, then step.
    check_actions(checked);
    state_.repart(rows);
    parallel_for_chunks(n, grain, chunk, model_.min_per_thread);
    return;
  }
  // Otherwise the check runs inside the parallel step, on the first thread to start, while the
  // others are still starting up; no robot moves before it has passed.
  parallel_for_chunks_after([this, checked] { check_actions(checked); }, n, grain, chunk,
                            model_.min_per_thread);
}

void BatchEnv::check_actions(const float* a) const {
  if (model_.nonfinite_action == NonfiniteAction::kZero) return;
  const size_t count = size_t(state_.n) * kActDim;
  // A float is NaN or infinite when its exponent bits are all ones: a branch-free OR over the
  // block (vectorised), then a search only when something was found.
  uint32_t any = 0;
#pragma omp simd reduction(| : any)
  for (size_t k = 0; k < count; ++k) {
    uint32_t bits;
    std::memcpy(&bits, a + k, sizeof bits);
    any |= uint32_t((bits & 0x7f800000u) == 0x7f800000u);
  }
  if (!any) return;
  for (size_t k = 0; k < count; ++k)
    if (!std::isfinite(a[k]))
      throw std::invalid_argument(
          "step: action[" + std::to_string(k / kActDim) + "][" + std::to_string(k % kActDim) +
          "] = " + std::to_string(a[k]) +
          " is not finite (set env.nonfinite_action=zero to treat it as 0)");
}

int BatchEnv::threads_for_step() const {
  return parallel_threads(state_.n, grain_for(state_.n), model_.min_per_thread);
}

// Chunks of up to kChunk (128) robots; smaller ones when that is what it takes to give every
// thread work. Every robot's result is the same whatever chunk it lands in (no cross-robot
// state, no FMA contraction), so the chunk size changes speed only.
int BatchEnv::grain_for(int n) const {
  const int threads = std::clamp(n / model_.min_per_thread, 1, thread_budget());
  return std::clamp((n / (2 * threads) + 15) / 16 * 16, 16, kChunk);
}

// One part of the split columns per thread share of the step (n: one part).
int BatchEnv::rows_per_part(int n) const {
  const int g = grain_for(n);
  const int threads = parallel_threads(n, g, model_.min_per_thread);
  return threads <= 1 ? n : share_chunks((n + g - 1) / g, threads) * g;
}

// ---- checkpoints --------------------------------------------------------------------------

std::vector<std::pair<std::string, std::string>> BatchEnv::save_state() {
  std::vector<std::pair<std::string, std::string>> out;
  state_.for_each_column([&](const ColumnInfo& info, const auto& c) {
    if (info.flags & kSaved) out.emplace_back(info.name, column_bytes(c));
  });
  return out;
}

void BatchEnv::restore_state(uint64_t seed,
                             const std::vector<std::pair<std::string, std::string>>& cols) {
  // The parameters as they are, to put back if the restore is refused.
  std::vector<std::string> params;
  state_.for_each_column([&](const ColumnInfo& info, const auto& c) {
    if (info.flags & kOptional) params.push_back(column_bytes(c));
  });
  reset(seed);  // the derived per-instance keys
  try {
    state_.for_each_column([&](const ColumnInfo& info, auto& c) {
      if (!(info.flags & kSaved)) return;
      for (const auto& [name, bytes] : cols)
        if (name == info.name) {
          if (!set_column_bytes(c, bytes))
            throw std::invalid_argument(std::string("env state column '") + info.name + "' has " +
                                        std::to_string(bytes.size()) + " bytes, expected " +
                                        std::to_string(c.size() * sizeof(c[0])));
          return;
        }
      if (info.flags & kOptional) return;  // an older checkpoint: the configured value stays
      throw std::invalid_argument(std::string("env state column '") + info.name +
                                  "' is missing (a checkpoint written by an older batchnav can be "
                                  "evaluated but not resumed)");
    });
    check_restored();
    refresh_views();
  } catch (...) {
    reset(seed);  // never left half restored
    size_t k = 0;
    state_.for_each_column([&](const ColumnInfo& info, auto& c) {
      if (info.flags & kOptional) set_column_bytes(c, params[k++]);
    });
    throw;
  }
}

// The restored values must be what a step can produce: finite floats, and in range where the
// step uses them as indices, counts or flags.
void BatchEnv::check_restored() const {
  const BatchState& st = state_;
  const StepModel& m = model_;
  auto fail = [](const char* column, size_t i, const std::string& v, const std::string& why) {
    throw std::invalid_argument(std::string("env state column '") + column + "' [" +
                                std::to_string(i) + "] = " + v + " " + why);
  };
  st.for_each_column([&](const ColumnInfo& info, const auto& c) {
    if constexpr (std::is_same_v<std::decay_t<decltype(c[0])>, float>)
      for (size_t k = 0; k < c.size(); ++k)
        if (!std::isfinite(c[k])) fail(info.name, k, std::to_string(c[k]), "is not finite");
  });
  auto range = [&](const char* column, int i, long long v, long long lo, long long hi) {
    if (v < lo || v > hi)
      fail(column, size_t(i), std::to_string(v),
           "is outside [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
  };
  const int last_stage = std::max(1, m.n_stages) - 1;
  // A goal-list index, or 0 for a world's fixed first goal, or -1 (none).
  const int max_index =
      std::max(int(m.world.goal_list.size()) - 1, m.world.has_first_goal ? 0 : -1);
  for (int i = 0; i < st.n; ++i) {
    range("stage", i, st.stage[i], 0, last_stage);
    range("ended_stage", i, st.ended_stage[i], 0, last_stage);
    range("target_index", i, st.target_index[i], -1, max_index);
    range("step_count", i, st.step_count[i], 0, m.max_steps - 1);  // a timeout resets it
    range("episode_steps", i, st.episode_steps[i], 0, m.max_episode_steps - 1);
    range("outcome", i, st.outcome[i], 0, kImpassable);
    range("terminated", i, st.terminated[i], 0, 1);
    range("truncated", i, st.truncated[i], 0, 1);
    range("episode_end", i, st.episode_end[i], 0, 1);
  }
}

}  // namespace batchnav
