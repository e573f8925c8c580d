// The parts of MDDPG (and so of DDPG, MDDPG with one actor) that stand on their own: one
// instance's exploration action and the update schedule with its
// counters (rounds of ddpg.updates_per_round gradient steps at each episode end or every
// ddpg.update_every env steps, learning_starts, the noise decay per round).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>

#include "core/rng.hpp"
#include "learners/adam.hpp"
#include "learners/agent.hpp"
#include "learners/learner_settings.hpp"
#include "learners/safetensors.hpp"

namespace batchnav {

inline constexpr uint64_t kDdpgNoiseStream = 0x444E4F49ull;  // "DNOI"

// Instance i's action at batched step `step`: uniform while `random`, else the actor's mean
// plus Gaussian noise of `sigma` or an Ornstein-Uhlenbeck process (state ou[0..1]).
inline void explore_action(const DdpgSettings& s, uint64_t seed, int i, int64_t step, bool random,
                           float sigma, float mean0, float mean1, float* ou, float* out) {
  CounterRng rng(stream_key(seed, kDdpgNoiseStream, uint64_t(i)), uint64_t(step) * 4u);
  if (random) {
    out[0] = rng.uniform(0.0f, 1.0f);
    out[1] = rng.uniform(-1.0f, 1.0f);
    return;
  }
  float n0 = normal01(rng), n1 = normal01(rng);
  if (s.noise == "ou") {  // x += theta (0 - x) + sigma N(0, 1)
    ou[0] += -s.ou_theta * ou[0] + sigma * n0;
    ou[1] += -s.ou_theta * ou[1] + sigma * n1;
    n0 = ou[0], n1 = ou[1];
  } else {
    n0 *= sigma, n1 *= sigma;
  }
  out[0] = clamp_a0(mean0 + n0);
  out[1] = clamp_a1(mean1 + n1);
}

struct DdpgSchedule {
  float sigma = 0.0f;
  int64_t gradient_steps = 0, rounds = 0, rounds_due = 0, steps_since_round = 0, env_steps = 0;

  bool random_phase(const DdpgSettings& s) const { return env_steps < s.random_steps; }
  // Per instance in observe(): an episode ended (the robot went back to the start).
  void episode_end(const DdpgSettings& s) {
    if (s.update_every == 0) ++rounds_due;
  }
  // After observe() of n instances, with `stored` transitions in the replay memory.
  void after_observe(const DdpgSettings& s, int n, int64_t env_steps_now, int64_t stored) {
    env_steps = env_steps_now;
    if (s.update_every > 0) {
      steps_since_round += n;
      while (steps_since_round >= s.update_every) {
        steps_since_round -= s.update_every;
        ++rounds_due;
      }
    }
    if (stored < std::max<int64_t>(s.learning_starts, 1)) rounds_due = 0;
  }
  bool due(const DdpgSettings& s) const { return rounds_due > 0 && s.updates_per_round > 0; }
  // One round: `step()` (a gradient step returning its UpdateStats) updates_per_round times,
  // the mean losses, then the noise decay.
  template <class Step>
  UpdateStats round(const DdpgSettings& s, Step&& step) {
    UpdateStats sum{0.0, 0.0, NAN, sigma};
    for (int k = 0; k < s.updates_per_round; ++k) {
      const UpdateStats u = step();
      sum.policy_loss += u.policy_loss;
      sum.value_loss += u.value_loss;
    }
    sum.policy_loss /= std::max(1, s.updates_per_round);
    sum.value_loss /= std::max(1, s.updates_per_round);
    --rounds_due;
    ++rounds;
    sigma = std::max(s.noise_min, sigma * s.noise_decay);
    return sum;
  }
  void save(TensorFile& f) const;
  // Checks each counter against what the schedule can reach with these settings and n_envs
  // instances (e.g. rounds_due at most one observe()'s worth: the trainer runs every due round
  // before the next step).
  void load(const TensorFile& f, const DdpgSettings& s, int n_envs);
};

}  // namespace batchnav
