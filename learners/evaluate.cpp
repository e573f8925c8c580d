#include "learners/evaluate.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "core/memory.hpp"
#include "core/rng.hpp"
#include "envs/env.hpp"

namespace batchnav {

namespace {

// The episodes of one evaluation in flight: which have ended, the distance each has driven,
// and the sums the result's means come from.
struct EvalEpisodes {
  const BatchState& st;
  const bool stages;  // a multi-stage episode ends with its last target (or earlier)
  std::vector<uint8_t> done;
  std::vector<double> length;
  std::vector<float> px, py;  // each robot's position before the step
  std::vector<std::vector<Vec2>>* paths;
  int remaining;
  double steps_ok = 0, steps_all = 0, len_ok = 0, collected = 0;

  EvalEpisodes(const BatchState& s, int n, bool multi_stage, std::vector<std::vector<Vec2>>* p)
      : st(s),
        stages(multi_stage),
        done(size_t(n), 0),
        length(size_t(n), 0.0),
        px(size_t(n)),
        py(size_t(n)),
        paths(p),
        remaining(n) {
    if (paths) {
      paths->assign(size_t(n), {});
      for (int i = 0; i < n; ++i) (*paths)[size_t(i)].push_back({st.x[i], st.y[i]});
    }
  }
  void before_step() {
    for (size_t i = 0; i < px.size(); ++i) px[i] = st.x[int(i)], py[i] = st.y[int(i)];
  }
  // Episode i after step t.
  void after_step(int i, int64_t t, EvalResult& r) {
    if (done[size_t(i)]) return;
    const bool end = st.terminated[i] || st.truncated[i];
    // Arrival keeps the pose, so the last move is exact; a reset moves the robot away.
    const bool last = end && (!stages || st.episode_end[i]);
    if (!end || st.outcome[i] == kArrival) {
      // Where the step ended (a reset may have moved the robot back to the start since).
      const float x = end ? st.end_x[i] : st.x[i], y = end ? st.end_y[i] : st.y[i];
      length[size_t(i)] += std::hypot(double(x - px[size_t(i)]), double(y - py[size_t(i)]));
      if (paths) (*paths)[size_t(i)].push_back({x, y});
    }
    if (end && st.outcome[i] == kArrival) collected += 1;
    if (!last) return;
    done[size_t(i)] = 1;
    --remaining;
    steps_all += t + 1;
    if (st.outcome[i] == kArrival) {
      ++r.arrivals;
      steps_ok += t + 1;
      len_ok += length[size_t(i)];
    } else if (st.outcome[i] == kCollision) {
      ++r.collisions;
    } else if (st.outcome[i] == kImpassable) {
      ++r.impassables;
    } else {
      ++r.timeouts;
    }
  }
};

// Every target of each episode (a multi-stage tour's K, in order).
void list_targets(const BatchState& st, int episodes, std::vector<Vec2>& targets) {
  targets.clear();
  for (int i = 0; i < episodes; ++i)
    if (st.n_stages > 0)
      for (int k = 0; k < st.n_stages; ++k)
        targets.push_back(
            {st.stage_x[size_t(i) * st.n_stages + k], st.stage_y[size_t(i) * st.n_stages + k]});
    else
      targets.push_back({st.target_x[i], st.target_y[i]});
}

}  // namespace

EvalResult evaluate(Agent& agent, Settings s, int episodes, uint64_t seed,
                    std::vector<std::vector<Vec2>>* paths, std::vector<Vec2>* targets) {
  const auto t0 = std::chrono::steady_clock::now();
  EvalResult r;
  if (episodes <= 0) return r;
  s.n_envs = episodes;
  // Every episode is an instance's first: a world's fixed first goal would be every target.
  s.target_first_goal = false;
  if (s.test_arrival_radius > 0.0f) s.arrival_radius = s.test_arrival_radius;
  r.arrival_radius_m = s.arrival_radius;
  r.targets_per_episode = std::max(1, s.target_count);
  BatchEnv env(s);
  env.reset(eval_reset_seed(seed));
  const BatchState& st = env.state();
  EvalEpisodes ep(st, episodes, s.target_count > 0, paths);
  if (targets) list_targets(st, episodes, *targets);
  const int64_t max_t = int64_t(s.max_steps) * std::max(1, s.target_count) + 1;
  for (int64_t t = 0; ep.remaining > 0 && t <= max_t; ++t) {
    ep.before_step();
    agent.act_deterministic(st.obs.data(), episodes, env.action_block());
    env.step();
    for (int i = 0; i < episodes; ++i) ep.after_step(i, t, r);
  }
  r.impassable_rate = double(r.impassables) / episodes;
  r.mean_targets_collected = ep.collected / episodes;
  r.episodes = episodes;
  r.success_rate = double(r.arrivals) / episodes;
  r.collision_rate = double(r.collisions) / episodes;
  r.timeout_rate = double(r.timeouts) / episodes;
  if (r.arrivals > 0) {
    r.mean_steps = ep.steps_ok / r.arrivals;
    r.mean_path_length_m = ep.len_ok / r.arrivals;
    r.mean_time_to_target_s = r.mean_steps * s.dt;
  }
  r.mean_steps_all = ep.steps_all / episodes;
  r.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return r;
}

namespace {
// A number as "%.6g" prints it: the double nearest its 6-significant-digit text (nlohmann
// prints the shortest text that reads back as that double, which is the same digits), an
// integer where that is integral (nlohmann would print 1.0 for a double 1), null where it is
// not finite.
nlohmann::ordered_json number6(double v) {
  if (!std::isfinite(v)) return nullptr;
  char b[32];
  std::snprintf(b, sizeof b, "%.6g", v);
  const double d = std::stod(b);
  if (d == std::trunc(d) && std::fabs(d) < 9.0e15) return int64_t(d);
  return d;
}
}  // namespace

std::string eval_json(const EvalResult& r, const std::string& world, const std::string& source) {
  nlohmann::ordered_json j;
  j["world"] = world;
  j["checkpoint"] = source;
  j["arrival_radius_m"] = number6(r.arrival_radius_m);
  j["episodes"] = r.episodes;
  j["success_rate"] = number6(r.success_rate);
  j["collision_rate"] = number6(r.collision_rate);
  j["timeout_rate"] = number6(r.timeout_rate);
  j["impassable_rate"] = number6(r.impassable_rate);
  j["targets_per_episode"] = r.targets_per_episode;
  j["mean_targets_collected"] = number6(r.mean_targets_collected);
  j["mean_path_length_m"] = number6(r.mean_path_length_m);
  j["mean_steps"] = number6(r.mean_steps);
  j["mean_time_to_target_s"] = number6(r.mean_time_to_target_s);
  j["mean_steps_all"] = number6(r.mean_steps_all);
  j["note"] =
      "mean_path_length_m, mean_steps and mean_time_to_target_s are over successful episodes";
  // A path that is not UTF-8 is written with U+FFFD in place of its bad bytes (not an error).
  return j.dump(2, ' ', false, nlohmann::ordered_json::error_handler_t::replace) + "\n";
}

std::string run_folder_of(const std::string& given_path) {
  namespace fs = std::filesystem;
  fs::path given(given_path);
  if (given.filename().empty() && given.has_parent_path()) given = given.parent_path();
  if (given.filename() == "checkpoint")
    return given.has_parent_path() ? given.parent_path().string() : ".";
  return given_path;
}

Settings eval_settings(const Settings& trained, const Agent& agent, const std::string& world,
                       const std::vector<std::string>& overrides, int episodes, bool keep_paths) {
  Settings s = trained;
  if (!world.empty() && world != s.world) {
    s = resolve_settings(world, "", overrides);
  } else {
    ConfigSchema schema = bind_settings(s);
    for (const auto& o : overrides) schema.set_override(o);
    validate_settings(s);
  }
  s.n_envs = 1;
  BatchEnv probe(s);  // the observation must be the one the policy was trained on
  const int want = observation_dim(trained);
  if (probe.obs_dim() != want)
    throw ConfigError("eval: world " + s.world + " gives " + std::to_string(probe.obs_dim()) +
                      "-wide observations; the checkpoint's policy takes " + std::to_string(want));
  // One instance per episode: its env state, the policy's activations and, when drawing, its
  // path (a point per step, with the vector's room to grow).
  const double path_points = double(s.max_steps) * std::max(1, s.target_count) + 2;
  const double per_episode = double(probe.state().bytes_per_instance()) +
                             agent.deterministic_bytes_per_instance() +
                             (keep_paths ? path_points * 2 * sizeof(Vec2) : 0.0);
  check_memory(double(episodes) * per_episode, "eval --episodes " + std::to_string(episodes) +
                                                   (keep_paths ? " with --render" : ""));
  s.n_envs = episodes;
  return s;
}

}  // namespace batchnav
