// MDDPG (seed 000, its eq. 11): N actor networks act at the same time, each on its own
// contiguous group of instances (instance i belongs to actor i * N / n_envs); one centralised
// critic learns from all their transitions. A minibatch holds batch / N transitions of each
// actor; actor k's transitions get their target action from actor k's target network, so the
// critic's loss, the mean over the minibatch, is eq. 11's average over the actors of each
// actor's squared TD errors. Each actor is then updated through the shared critic on the
// states of its own share (the deterministic policy gradient, as DDPG). Targets and soft
// updates as DDPG; networks, rates, noise and schedule come from DdpgSettings.
//
// Replay (mddpg.replay): "single", one ring per actor; or "outcome", four rings per actor by
// the outcome of the step (seed 000's prioritised split): arrival, exploration (no outcome or
// a timeout), collision, impassable zone. Each sample's ring is drawn with the probabilities
// mddpg.p_* renormalised over the actor's non-empty rings, so an empty ring never starves a
// minibatch. Each ring holds ddpg.buffer / N transitions.
//
// DDPG is this class with one actor and one ring (learners/ddpg.hpp): one implementation. A
// DDPG agent saves under DDPG's tensor names ("actor", "actor_target", "replay", ...), an
// MDDPG one under "actor0", "actor0_target", "replay.0.0", ... (CheckpointNames).
//
// Transitions: s' is the final observation of a segment that ended (the robot may have been
// moved back to the start pose since); done = terminated (arrival, collision or impassable
// zone), so timeouts bootstrap from Q'(s', mu'(s')).
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "learners/adam.hpp"
#include "learners/agent.hpp"
#include "learners/buffers.hpp"
#include "learners/data_parallel.hpp"
#include "learners/ddpg_common.hpp"
#include "learners/learner_settings.hpp"
#include "learners/network.hpp"

namespace batchnav {

// The outcome replay's rings, in falling priority.
enum ReplayKind : int {
  kReplayArrival = 0,
  kReplayExploration,
  kReplayCollision,
  kReplayImpassable
};
int replay_kind(uint8_t outcome);  // the ring a step with this env outcome goes to

// The tensor names a checkpoint uses (see above).
enum class CheckpointNames : uint8_t { kMddpg, kDdpg };

class Mddpg : public Agent {
 public:
  Mddpg(const DdpgSettings& d, const MddpgSettings& m, int n_envs, int obs_dim, uint64_t seed,
        CheckpointNames names = CheckpointNames::kMddpg);

  void act(const BatchState& st, float* actions, int64_t step) override;
  void act_deterministic(const float* obs, int n, float* actions) override;
  double deterministic_bytes_per_instance() const override {
    return workspace_bytes(actors_[0], 1.0);
  }
  void observe(const BatchState& st, int64_t env_steps) override;
  bool update_due() const override;
  UpdateStats update() override;  // one round of updates_per_round gradient steps
  int64_t updates() const override { return sched_.rounds; }
  void save(TensorFile& f) const override;
  void load(const TensorFile& f) override;

  // One gradient step on a minibatch drawn from the rings. Returns (actor loss, critic loss).
  UpdateStats gradient_step();
  // Gradient steps run the minibatch (and each actor's share) in chunks of at most this many
  // samples, on the pool's threads (mddpg.cpp).
  static constexpr Eigen::Index kTrainChunk = 64;
  int n_actors() const { return int(actors_.size()); }
  int actor_of(int instance) const { return int(int64_t(instance) * n_actors() / n_envs_); }
  Network& actor(int k) { return actors_[size_t(k)]; }
  Network& critic() { return critic_; }
  ReplayBuffer& ring(int actor, int kind) { return rings_[size_t(actor)][size_t(kind)]; }
  int n_rings() const { return outcome_split_ ? 4 : 1; }
  // The actor act_deterministic uses: mddpg.eval_actor, or the best by recent return.
  int eval_actor() const;
  double recent_return(int k) const { return recent_[size_t(k)]; }
  float noise_sigma() const { return sched_.sigma; }
  // Which ring each of the last minibatch's samples came from (tests).
  const std::vector<int>& last_kinds() const { return kinds_; }

 private:
  int64_t stored() const;
  void draw_minibatch();
  void save_ddpg_names(TensorFile& f) const;
  void save_mddpg_names(TensorFile& f) const;
  void load_ddpg_names(const TensorFile& f);
  void load_mddpg_names(const TensorFile& f);

  DdpgSettings settings_;
  MddpgSettings m_;
  uint64_t seed_;
  int n_envs_, obs_dim_;
  bool outcome_split_;
  CheckpointNames names_;
  std::vector<Network> actors_, actor_targets_;
  std::vector<Adam> actor_opts_;
  Network critic_, critic_target_;
  Adam critic_opt_;
  std::vector<std::array<ReplayBuffer, 4>> rings_;
  std::vector<float> recent_;        // per actor: smoothed segment return
  std::vector<uint8_t> has_recent_;  // per actor: a segment has ended
  std::vector<float> seg_return_;    // per instance: return of the segment in progress
  DdpgSchedule sched_;
  std::vector<float> ou_;
  Matrix pending_obs_;
  std::vector<float> pending_act_;
  std::vector<Workspace> act_ws_;  // per actor
  ChunkedForward det_forward_;  // act_deterministic (its own workspaces: another batch than act's)
  // A gradient step's chunk buffers, per thread slot and chunk width (a run has at most two
  // widths per minibatch: its full chunks and a shorter last one; the actors' shares two more).
  struct ChunkBuffers {
    Eigen::Index width = 0;  // 0: unused
    Workspace critic, critic_t, critic_pi, actor;
    Matrix y, dq, dqa;
  };
  static std::pair<int, Eigen::Index> chunking(Eigen::Index n);
  SlotBuffers<ChunkBuffers> chunks_;
  GradientChunks grad_chunks_;
  std::vector<double> chunk_loss_;
  std::vector<float> actor_buffers_;  // the actor step's chunk gradients past each chunk 0
  Matrix s_, a_, r_, s2_, d_, a2_;
  std::vector<int> kinds_;
};

}  // namespace batchnav
