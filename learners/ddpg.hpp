// DDPG (Lillicrap et al. 2016): a deterministic actor mu(s), a critic Q(s, a), target copies
// updated softly after every gradient step, a uniform replay ring, Gaussian or
// Ornstein-Uhlenbeck exploration noise. The update schedule covers the seed variants: a round of
// `updates_per_round` gradient steps at each episode end (the reference D1: 200 per episode;
// D2: 100, minibatch 8000) or every `update_every` env steps (the fast presets).
//
// Transitions: s' is the final observation of a segment that ended (the robot may have been
// moved back to the start pose since); done = terminated (arrival or collision), so timeouts
// bootstrap from Q'(s', mu'(s')).
#pragma once

#include <cstdint>
#include <vector>

#include "learners/adam.hpp"
#include "learners/agent.hpp"
#include "learners/buffers.hpp"
#include "learners/ddpg_common.hpp"
#include "learners/learner_settings.hpp"
#include "learners/network.hpp"

namespace batchnav {

class Ddpg : public Agent {
 public:
  Ddpg(const DdpgSettings& s, int n_envs, int obs_dim, uint64_t seed);

  void act(const BatchState& st, float* actions, int64_t step) override;
  void act_deterministic(const float* obs, int n, float* actions) override;
  void observe(const BatchState& st, int64_t env_steps) override;
  bool update_due() const override;
  UpdateStats update() override;  // one round of updates_per_round gradient steps
  int64_t updates() const override { return sched_.rounds; }
  void save(TensorFile& f) const override;
  void load(const TensorFile& f) override;

  // One gradient step on a uniformly drawn minibatch. Returns (actor loss, critic loss).
  UpdateStats gradient_step();
  Network& actor() { return actor_; }
  Network& critic() { return critic_; }
  ReplayBuffer& replay() { return replay_; }
  float noise_sigma() const { return sched_.sigma; }

 private:
  DdpgSettings settings_;
  uint64_t seed_;
  int n_envs_, obs_dim_;
  Network actor_, critic_, actor_target_, critic_target_;
  Adam actor_opt_, critic_opt_;
  ReplayBuffer replay_;
  DdpgSchedule sched_;
  std::vector<float> ou_;  // OU state (n x 2)
  Matrix pending_obs_;     // (obs_dim x n): s of the step in flight
  std::vector<float> pending_act_;
  Workspace act_ws_, ws_actor_, ws_critic_, ws_actor_t_, ws_critic_t_, ws_critic_pi_;
  Matrix s_, a_, r_, s2_, d_, y_, dq_, dqa_;
  std::vector<int64_t> idx_;
};

}  // namespace batchnav
