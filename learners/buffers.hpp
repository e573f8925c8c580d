// Replay and rollout buffers as structure-of-arrays, column-major blocks (one column per
// transition) so that a minibatch is an Eigen matrix the networks take as it is, and so that a
// row-major block of the simulator (n x obs_dim) is copied in with one memcpy.
#pragma once

#include <cstdint>
#include <vector>

#include "learners/network.hpp"

namespace batchnav {

// DDPG's replay memory: a ring of `capacity` transitions (s, a, r, s', done).
class ReplayBuffer {
 public:
  void reset(int64_t capacity, int obs_dim, int act_dim);
  // Appends one transition; when full, overwrites the oldest.
  void push(const float* s, const float* a, float r, const float* s2, bool done);
  // Gathers the transitions at `idx` into the minibatch matrices (dim x batch).
  void gather(const std::vector<int64_t>& idx, Matrix& s, Matrix& a, Matrix& r, Matrix& s2,
              Matrix& done) const;

  // Copies transition k into column j of minibatch matrices already sized (dim x batch).
  void copy_to(int64_t k, Eigen::Index j, Matrix& s, Matrix& a, Matrix& r, Matrix& s2,
               Matrix& done) const;

  int64_t size() const { return size_; }
  int64_t capacity() const { return capacity_; }
  int64_t next() const { return next_; }  // slot of the next push
  int obs_dim() const { return obs_dim_; }
  int act_dim() const { return act_dim_; }

  // Raw columns (for checkpoints and tests).
  std::vector<float> obs, act, rew, next_obs, done;

  void restore(int64_t size, int64_t next) { size_ = size, next_ = next; }

 private:
  int64_t capacity_ = 0, size_ = 0, next_ = 0;
  int obs_dim_ = 0, act_dim_ = 0;
};

// PPO's rollout: T steps of n instances; sample k = t * n + i.
struct RolloutBuffer {
  int n = 0, steps = 0, obs_dim = 0, act_dim = 0;
  Matrix obs;                              // (obs_dim x T n)
  Matrix act;                              // (act_dim x T n), the action the env received (clipped)
  std::vector<float> logp, value, reward;  // (T n)
  std::vector<uint8_t> terminated, truncated;  // (T n)
  std::vector<float> final_value;              // (T n): V(final_obs) where truncated
  std::vector<float> last_value;               // (n): V(obs) after the last step
  std::vector<float> advantage, ret;           // (T n), from compute_advantages
  void reset(int n_instances, int n_steps, int obs_width, int act_width);
  int64_t size() const { return int64_t(n) * steps; }
};

// Generalised advantage estimation (Schulman et al. 2016) per instance, backwards in time:
//   delta_t = r_t + gamma * V_next - V(s_t),   A_t = delta_t + gamma * lambda * A_{t+1}
// where the chain is cut at every segment end. V_next is
//   0                    after a terminated step (arrival or collision: no bootstrap),
//   V(final_obs)         after a truncated step (timeout), if `bootstrap`, else 0,
//   last_value           after the rollout's last step, if `bootstrap`, else 0,
//   V(s_{t+1})           otherwise.
// ret = A + V. lambda = 1 gives Monte-Carlo returns-to-go minus V (the reference PPO, which
// also treats timeouts and the rollout end as terminal: bootstrap = false).
void compute_advantages(RolloutBuffer& rb, float gamma, float lambda, bool bootstrap);

}  // namespace batchnav
