// PPO (Schulman et al. 2017) over the batch: one rollout of T steps of every instance, then
// `epochs` passes of clipped-surrogate updates. With its reference settings (spec 5.1) it is the
// seed code's "proposed PPO": residual networks, a fixed diagonal Gaussian whose variance decays
// by 0.995 per segment, Monte-Carlo returns, one full-batch gradient step per epoch, separate
// Adam optimisers for actor and critic, advantages normalised by (A - mean) / (std + 1e-10), and
// the log-probability taken at the clipped action the env received.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "learners/adam.hpp"
#include "learners/agent.hpp"
#include "learners/buffers.hpp"
#include "learners/data_parallel.hpp"
#include "learners/learner_settings.hpp"
#include "learners/network.hpp"

namespace batchnav {

class Ppo : public Agent {
 public:
  Ppo(const PpoSettings& s, int n_envs, int obs_dim, uint64_t seed);

  void act(const BatchState& st, float* actions, int64_t step) override;
  void act_deterministic(const float* obs, int n, float* actions) override;
  double deterministic_bytes_per_instance() const override { return workspace_bytes(actor_, 1.0); }
  void observe(const BatchState& st, int64_t env_steps) override;
  bool update_due() const override { return t_ == rollout_.steps; }
  UpdateStats update() override;
  bool wants_env_reset() const override { return settings_.reset_each_rollout && t_ == 0; }
  int64_t updates() const override { return updates_; }
  int64_t rollouts() const override { return updates_; }  // one update per rollout
  bool at_boundary() const override { return t_ == 0; }
  void save(TensorFile& f) const override;
  void load(const TensorFile& f) override;

  // Exposed for tests and benchmarks.
  Network& actor() { return actor_; }
  Network& critic() { return critic_; }
  RolloutBuffer& rollout() { return rollout_; }
  // One clipped-surrogate + value step on samples [idx] of the rollout (all when idx is empty);
  // advantages must already be computed. Returns (policy loss, value loss, entropy).
  UpdateStats gradient_step(const std::vector<int64_t>& idx);
  std::vector<float> sigma() const;  // current action standard deviations (tests)
  // Learned std: d(loss)/d(log sigma) of the last gradient step.
  const std::vector<float>& log_std_grad() const { return log_std_grad_; }

  // Gradient steps run the batch in chunks of at most this many samples (ppo.cpp).
  static constexpr Eigen::Index kTrainChunk = 512;

 private:
  PpoSettings settings_;
  uint64_t seed_;
  int n_envs_, obs_dim_;
  Network actor_, critic_;
  Adam actor_opt_, critic_opt_, log_std_opt_;
  std::vector<float> log_std_, log_std_grad_;  // learned std (2)
  float var_;                                  // fixed std: current variance
  // The buffers of one chunk width of a gradient step (workspaces, loss gradients). A run has
  // at most four widths (minibatches of two sizes, each in full chunks and a shorter last
  // one), so after the first update nothing reallocates.
  struct ChunkBuffers {
    Eigen::Index width = 0;  // 0: unused
    Workspace actor_ws, critic_ws;
    Matrix d_mean, d_value;
  };
  struct ChunkLoss {  // one chunk's sums
    double policy = 0.0, value = 0.0;
    float dlogstd[2] = {0.0f, 0.0f};
  };
  void gather_minibatch(const std::vector<int64_t>& idx);
  std::array<float, 2> sigma2() const;

  Workspace final_ws_;
  // The actor's forward (act(), act_deterministic()) and the critic's (act(), the rollout's
  // last values): one each, so that a workspace keeps its network's shapes.
  ChunkedForward forward_, value_forward_;
  Matrix act_mean_, act_value_;       // act(): the networks' outputs over the batch
  SlotBuffers<ChunkBuffers> chunks_;  // per thread slot (GradientChunks) and chunk width
  GradientChunks grad_chunks_;
  std::vector<ChunkLoss> chunk_loss_;
  RolloutBuffer rollout_;
  int t_ = 0;  // steps stored in the current rollout
  int64_t updates_ = 0;
  Matrix mb_obs_, mb_act_;  // a minibatch's columns (grown to the largest minibatch)
  std::vector<float> mb_logp_, mb_adv_, mb_ret_;
  std::vector<int64_t> perm_, idx_;  // update(): the sample order, one minibatch of it
  Matrix final_obs_;
  std::vector<int> trunc_idx_;
};

}  // namespace batchnav
