// Evaluation of a policy: episodes of the deterministic policy (the actor's mean action), one
// per instance, all in parallel, and the eval.json that reports them.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/geometry.hpp"
#include "core/rng.hpp"
#include "envs/settings.hpp"
#include "learners/agent.hpp"

namespace batchnav {

struct EvalResult {
  int episodes = 0, arrivals = 0, collisions = 0, timeouts = 0, impassables = 0;
  int targets_per_episode = 1;        // target.count of a multi-stage world, else 1
  double mean_targets_collected = 0;  // targets reached per episode
  double impassable_rate = 0;
  double success_rate = 0, collision_rate = 0, timeout_rate = 0;
  double mean_path_length_m = 0;  // successful episodes: distance driven to the target
  double mean_steps = 0;          // successful episodes: steps to the target
  double mean_time_to_target_s = 0;
  double mean_steps_all = 0;  // every episode
  double wall_s = 0;
  double arrival_radius_m = 0;  // env.test_arrival_radius when set, else env.arrival_radius
};

// The seed evaluation resets its env with for `seed` (apart from training's streams): `batchnav
// plan` draws its start/target pairs with it, so that `eval --pairs-from` meets the same ones.
inline uint64_t eval_reset_seed(uint64_t seed) {
  return stream_key(seed, 0x4556414Cull);
}

// Runs `episodes` evaluation episodes of the deterministic policy, one per instance, all in
// parallel: each starts at the start pose with a fresh target and ends at its first arrival,
// collision, timeout or impassable zone. In a multi-stage world (target.count = K) an episode
// is the whole tour: it succeeds when all K targets are reached, and the path length and
// steps are the tour's. `paths` / `targets`, if given, receive each episode's trajectory.
EvalResult evaluate(Agent& agent, Settings env_settings, int episodes, uint64_t seed,
                    std::vector<std::vector<Vec2>>* paths = nullptr,
                    std::vector<Vec2>* targets = nullptr);

// eval.json: the world, the checkpoint evaluated, and the result's rates and means, each number
// as its 6 significant digits ("%.6g"; integral values without a decimal point, and from 10^6
// on with all their digits), a non-finite one as null. Written with nlohmann::json (two-space
// indent, a newline at the end).
std::string eval_json(const EvalResult& r, const std::string& world, const std::string& source);

// A run folder named as given: D or its checkpoint folder D/checkpoint (with or without a
// trailing slash) both stand for D.
std::string run_folder_of(const std::string& given);

// The settings a trained policy is evaluated in (`batchnav eval`, the Python package): the
// run's env settings with `overrides`, or, with `world` other than the run's, that world's with
// them; n_envs = episodes. Throws ConfigError on a bad override and when the world's
// observation is not the width the policy takes; check_memory's error when `episodes`
// instances (with their paths, when keep_paths) would not fit in memory.
Settings eval_settings(const Settings& trained, const Agent& agent, const std::string& world,
                       const std::vector<std::string>& overrides, int episodes,
                       bool keep_paths = false);

}  // namespace batchnav
