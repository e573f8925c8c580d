// Agent: what the trainer needs of a learner. The trainer owns the BatchEnv; each env step it
// calls act() (batched inference for every instance, written straight into the env's action
// block), steps the env, then observe() (the agent reads reward / terminated / truncated /
// final_obs in place from the BatchState), and update() whenever update_due().
//
// Several actors sharing one critic (MDDPG) fit the same interface: act() is free to use a
// different actor for each group of instances.
//
// After warm-up (the first act(), update() and act_deterministic() of each batch size) act()
// and update() allocate nothing (tests/test_no_alloc.cpp).
#pragma once

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "core/batch_state.hpp"
#include "core/rng.hpp"
#include "learners/network.hpp"
#include "learners/safetensors.hpp"

namespace batchnav {

struct UpdateStats {
  double policy_loss = NAN, value_loss = NAN, entropy = NAN, noise_scale = NAN;
};

class Agent {
 public:
  virtual ~Agent() = default;
  // Exploration actions for every instance from st.obs into `actions` (n x 2, row-major).
  // `step` is the trainer's batched-step counter (keys the random streams).
  virtual void act(const BatchState& st, float* actions, int64_t step) = 0;
  // Deterministic policy (the mean action): obs (n x obs_dim, row-major) -> actions (n x 2).
  virtual void act_deterministic(const float* obs, int n, float* actions) = 0;
  // Bytes act_deterministic holds per instance (the actor's activations), for the memory
  // estimate of an evaluation (core/memory.hpp).
  virtual double deterministic_bytes_per_instance() const { return 0; }
  // The transition the env just made, read from st.
  virtual void observe(const BatchState& st, int64_t env_steps) = 0;
  virtual bool update_due() const = 0;
  virtual UpdateStats update() = 0;
  // PPO as the reference: reset the env before the next rollout.
  virtual bool wants_env_reset() const { return false; }
  virtual int64_t updates() const = 0;
  // Rollouts completed (an on-policy learner: PPO); the trainer keys the env reset of the next
  // rollout with it. 0 for learners that do not gather rollouts.
  virtual int64_t rollouts() const { return 0; }
  // True between updates' data (PPO: no rollout in progress); checkpoints are taken there.
  virtual bool at_boundary() const { return true; }

  // Checkpoints: every weight, optimiser moment and counter as named tensors. load() checks
  // shapes, ranges and finiteness (learners/state_io.hpp) and throws CheckpointError; after a
  // failed load the agent is not usable.
  virtual void save(TensorFile& f) const = 0;
  virtual void load(const TensorFile& f) = 0;
};

// A standard normal draw (Box-Muller) from a counter-based stream.
inline float normal01(CounterRng& rng) {
  const float u1 = (float(rng.next_u64() >> 40) + 0.5f) * 0x1.0p-24f;  // (0, 1)
  const float u2 = float(rng.next_u64() >> 40) * 0x1.0p-24f;
  return std::sqrt(-2.0f * std::log(u1)) * std::cos(6.28318530717958647692f * u2);
}

// Action bounds of the policy units: a0 in [0, 1], a1 in [-1, 1].
inline float clamp_a0(float a) {
  return a < 0.0f ? 0.0f : (a > 1.0f ? 1.0f : a);
}
inline float clamp_a1(float a) {
  return a < -1.0f ? -1.0f : (a > 1.0f ? 1.0f : a);
}

// The deterministic policy: the actor's output for obs (n x obs_dim, row-major), clamped to the
// action bounds, into actions (n x 2).
inline void mean_actions(const Network& actor, Workspace& ws, const float* obs, int obs_dim, int n,
                         float* actions) {
  ConstMatrixMap o(obs, obs_dim, n);
  const Matrix& mean = actor.forward(ws, &o);
  for (int i = 0; i < n; ++i) {
    actions[2 * i] = clamp_a0(mean(0, i));
    actions[2 * i + 1] = clamp_a1(mean(1, i));
  }
}

}  // namespace batchnav
