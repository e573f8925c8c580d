#include "learners/buffers.hpp"

#include <cstring>
#include <stdexcept>

#include "core/parallel.hpp"

namespace batchnav {

void ReplayBuffer::reset(int64_t capacity, int obs_dim, int act_dim) {
  if (capacity <= 0) throw std::invalid_argument("replay buffer capacity must be positive");
  capacity_ = capacity, obs_dim_ = obs_dim, act_dim_ = act_dim;
  size_ = next_ = 0;
  obs.assign(size_t(capacity * obs_dim), 0.0f);
  next_obs.assign(size_t(capacity * obs_dim), 0.0f);
  act.assign(size_t(capacity * act_dim), 0.0f);
  rew.assign(size_t(capacity), 0.0f);
  done.assign(size_t(capacity), 0.0f);
}

void ReplayBuffer::push(const float* s, const float* a, float r, const float* s2, bool d) {
  const int64_t k = next_;
  std::memcpy(obs.data() + k * obs_dim_, s, sizeof(float) * size_t(obs_dim_));
  std::memcpy(next_obs.data() + k * obs_dim_, s2, sizeof(float) * size_t(obs_dim_));
  std::memcpy(act.data() + k * act_dim_, a, sizeof(float) * size_t(act_dim_));
  rew[size_t(k)] = r;
  done[size_t(k)] = d ? 1.0f : 0.0f;
  next_ = (next_ + 1) % capacity_;
  if (size_ < capacity_) ++size_;
}

void ReplayBuffer::copy_to(int64_t k, Eigen::Index j, Matrix& s, Matrix& a, Matrix& r, Matrix& s2,
                           Matrix& d) const {
  std::memcpy(s.col(j).data(), obs.data() + k * obs_dim_, sizeof(float) * size_t(obs_dim_));
  std::memcpy(s2.col(j).data(), next_obs.data() + k * obs_dim_, sizeof(float) * size_t(obs_dim_));
  std::memcpy(a.col(j).data(), act.data() + k * act_dim_, sizeof(float) * size_t(act_dim_));
  r(0, j) = rew[size_t(k)];
  d(0, j) = done[size_t(k)];
}

void ReplayBuffer::gather(const std::vector<int64_t>& idx, Matrix& s, Matrix& a, Matrix& r,
                          Matrix& s2, Matrix& d) const {
  const Eigen::Index b = Eigen::Index(idx.size());
  s.resize(obs_dim_, b), s2.resize(obs_dim_, b), a.resize(act_dim_, b);
  r.resize(1, b), d.resize(1, b);
  for (Eigen::Index j = 0; j < b; ++j) {
    const int64_t k = idx[size_t(j)];
    std::memcpy(s.col(j).data(), obs.data() + k * obs_dim_, sizeof(float) * size_t(obs_dim_));
    std::memcpy(s2.col(j).data(), next_obs.data() + k * obs_dim_, sizeof(float) * size_t(obs_dim_));
    std::memcpy(a.col(j).data(), act.data() + k * act_dim_, sizeof(float) * size_t(act_dim_));
    r(0, j) = rew[size_t(k)];
    d(0, j) = done[size_t(k)];
  }
}

void RolloutBuffer::reset(int n_instances, int n_steps, int obs_width, int act_width) {
  n = n_instances, steps = n_steps, obs_dim = obs_width, act_dim = act_width;
  const size_t m = size_t(n) * size_t(steps);
  obs.resize(obs_dim, Eigen::Index(m));
  act.resize(act_dim, Eigen::Index(m));
  logp.assign(m, 0.0f), value.assign(m, 0.0f), reward.assign(m, 0.0f);
  terminated.assign(m, 0), truncated.assign(m, 0);
  final_value.assign(m, 0.0f), advantage.assign(m, 0.0f), ret.assign(m, 0.0f);
  last_value.assign(size_t(n), 0.0f);
}

namespace {
// Instance i's column of the rollout, from its last step back.
void advantages_of(RolloutBuffer& rb, int i, float gamma, float lambda, bool bootstrap) {
  float next_adv = 0.0f, next_ret = 0.0f;
  for (int t = rb.steps - 1; t >= 0; --t) {
    const size_t k = size_t(t) * size_t(rb.n) + size_t(i);
    float v_next;
    bool chain = false;  // does A_{t+1} continue this segment?
    if (rb.terminated[k]) {
      v_next = 0.0f;
    } else if (rb.truncated[k]) {
      v_next = bootstrap ? rb.final_value[k] : 0.0f;
    } else if (t == rb.steps - 1) {
      v_next = bootstrap ? rb.last_value[size_t(i)] : 0.0f;
    } else {
      v_next = rb.value[k + size_t(rb.n)];
      chain = true;
    }
    if (lambda == 1.0f) {  // Monte-Carlo: the reference's own arithmetic, G_t - V(s_t)
      const float g = rb.reward[k] + gamma * (chain ? next_ret : v_next);
      rb.ret[k] = g;
      rb.advantage[k] = g - rb.value[k];
      next_ret = g;
      continue;
    }
    const float delta = rb.reward[k] + gamma * v_next - rb.value[k];
    const float adv = chain ? delta + gamma * lambda * next_adv : delta;
    rb.advantage[k] = adv;
    rb.ret[k] = adv + rb.value[k];
    next_adv = adv;
  }
}
}  // namespace

void compute_advantages(RolloutBuffer& rb, float gamma, float lambda, bool bootstrap) {
  // Each instance's column on its own, the pool's threads taking groups of 16 instances (from
  // 256 instances a thread): the same bits for any thread count.
  parallel_for_chunks(
      rb.n, 16,
      [&](int begin, int end) {
        for (int i = begin; i < end; ++i) advantages_of(rb, i, gamma, lambda, bootstrap);
      },
      256);
}

}  // namespace batchnav
