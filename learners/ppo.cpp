#include "learners/ppo.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include "core/memory.hpp"
#include "learners/state_io.hpp"

namespace batchnav {

namespace {

constexpr float kHalfLog2Pi = 0.91893853320467274178f;  // 0.5 * log(2 pi)

Activation parse_activation(const std::string& s) {
  if (s == "tanh") return Activation::kTanh;
  if (s == "leaky_relu") return Activation::kLeakyRelu;
  return Activation::kRelu;
}

AdamSettings adam(float lr, float max_grad_norm) {
  AdamSettings a;
  a.lr = lr;
  a.max_grad_norm = max_grad_norm;
  return a;
}

}  // namespace

Ppo::Ppo(const PpoSettings& s, int n_envs, int obs_dim, uint64_t seed)
    : settings_(s), seed_(seed), n_envs_(n_envs), obs_dim_(obs_dim), var_(s.var_init) {
  const std::vector<int> widths = parse_widths("ppo.hidden", s.hidden);
  if (s.network == "residual") {
    actor_ = make_residual_actor(obs_dim, widths[0]);
    critic_ = make_residual_v(obs_dim, widths[0]);
  } else {
    MlpSpec m;
    m.hidden = widths;
    m.act = parse_activation(s.activation);
    actor_ = make_mlp_actor(obs_dim, m);
    critic_ = make_mlp_v(obs_dim, m);
  }
  actor_.init(stream_key(seed, 0x505041ull, 1));  // "PPA"
  critic_.init(stream_key(seed, 0x505041ull, 2));
  actor_opt_.reset(actor_.n_params(), adam(s.lr_actor, s.max_grad_norm));
  critic_opt_.reset(critic_.n_params(), adam(s.lr_critic, s.max_grad_norm));
  log_std_.assign(BatchState::kActDim, s.log_std_init);
  log_std_grad_.assign(BatchState::kActDim, 0.0f);
  log_std_opt_.reset(BatchState::kActDim, adam(s.lr_actor, 0.0f));
  // The rollout (obs, act, six floats and two flags per sample), the update's sample order and
  // one minibatch's copy of its columns, before they are allocated.
  const double samples = double(s.steps_per_env) * n_envs, f = sizeof(float);
  const double per_sample = (obs_dim + 2 + 6) * f + 2 + sizeof(int64_t) +
                            ((obs_dim + 2 + 3) * f + sizeof(int64_t)) / s.minibatches;
  check_memory(samples * per_sample,
               "ppo.steps_per_env x run.n_envs = " + std::to_string(int64_t(samples)) +
                   " samples (the rollout)");
  rollout_.reset(n_envs, s.steps_per_env, obs_dim, BatchState::kActDim);
  trunc_idx_.reserve(size_t(n_envs));
}

std::array<float, 2> Ppo::sigma2() const {
  std::array<float, 2> s;
  for (int k = 0; k < BatchState::kActDim; ++k)
    s[size_t(k)] = settings_.learned_std ? std::exp(log_std_[size_t(k)]) : std::sqrt(var_);
  return s;
}

std::vector<float> Ppo::sigma() const {
  const std::array<float, 2> s = sigma2();
  return {s.begin(), s.end()};
}

void Ppo::act(const BatchState& st, float* actions, int64_t step) {
  const int n = st.n;
  ConstMatrixMap obs(st.obs.data(), obs_dim_, n);
  // Both networks over the batch in fixed chunks on the pool's threads (ChunkedForward).
  act_mean_.resize(2, n), act_value_.resize(1, n);
  forward_.run(actor_, st.obs.data(), obs_dim_, n, [&](int first, int cols, const Matrix& y) {
    act_mean_.middleCols(first, cols) = y;
  });
  value_forward_.run(
      critic_, st.obs.data(), obs_dim_, n,
      [&](int first, int cols, const Matrix& y) { act_value_.middleCols(first, cols) = y; });
  const Matrix &mean = act_mean_, &value = act_value_;
  const std::array<float, 2> sig = sigma2();
  const float log_sig_sum = std::log(sig[0]) + std::log(sig[1]);
  const size_t base = size_t(t_) * size_t(n);
  rollout_.obs.middleCols(Eigen::Index(base), n) = obs;
  for (int i = 0; i < n; ++i) {
    CounterRng rng(stream_key(seed_, uint64_t(RngPurpose::kPolicy), uint64_t(i)),
                   uint64_t(step) * 4u);
    const float m0 = mean(0, i), m1 = mean(1, i);
    const float a0 = clamp_a0(m0 + sig[0] * normal01(rng));
    const float a1 = clamp_a1(m1 + sig[1] * normal01(rng));
    actions[2 * i] = a0;
    actions[2 * i + 1] = a1;
    const float z0 = (a0 - m0) / sig[0], z1 = (a1 - m1) / sig[1];
    const size_t k = base + size_t(i);
    rollout_.act(0, Eigen::Index(k)) = a0;
    rollout_.act(1, Eigen::Index(k)) = a1;
    rollout_.logp[k] = -0.5f * (z0 * z0 + z1 * z1) - log_sig_sum - 2.0f * kHalfLog2Pi;
    rollout_.value[k] = value(0, i);
  }
}

void Ppo::act_deterministic(const float* obs, int n, float* actions) {
  forward_.mean_actions(actor_, obs, obs_dim_, n, actions);
}

void Ppo::observe(const BatchState& st, int64_t env_steps) {
  const int n = st.n;
  // One decay of the fixed variance, once past var_decay_after env steps and while it is still
  // >= var_min (spec 5.1); a learned std does not decay.
  auto decay_variance = [&] {
    if (!settings_.learned_std && env_steps > settings_.var_decay_after &&
        var_ >= settings_.var_min)
      var_ *= settings_.var_decay;
  };
  const size_t base = size_t(t_) * size_t(n);
  trunc_idx_.clear();
  for (int i = 0; i < n; ++i) {
    const size_t k = base + size_t(i);
    rollout_.reward[k] = st.reward[i];
    rollout_.terminated[k] = st.terminated[i];
    rollout_.truncated[k] = st.truncated[i] && !st.terminated[i];
    if (rollout_.truncated[k]) trunc_idx_.push_back(i);
    // Spec 5.1: the variance decays by var_decay at each new segment end.
    if (settings_.var_decay_every == 0 && (st.terminated[i] || st.truncated[i])) decay_variance();
  }
  // NAV-early (spec 5.1): once every var_decay_every env steps instead, whatever the segments
  // (as many times as this batch step of n env steps crossed a multiple of it).
  if (const int64_t every = settings_.var_decay_every; every > 0)
    for (int64_t k = env_steps / every - (env_steps - n) / every; k > 0; --k) decay_variance();
  if (settings_.bootstrap && !trunc_idx_.empty()) {  // V(final_obs) of the timeouts
    final_obs_.resize(obs_dim_, Eigen::Index(trunc_idx_.size()));
    for (size_t j = 0; j < trunc_idx_.size(); ++j)
      final_obs_.col(Eigen::Index(j)) =
          ConstMatrixMap(st.final_obs.data() + size_t(trunc_idx_[j]) * obs_dim_, obs_dim_, 1);
    ConstMatrixMap fo(final_obs_.data(), obs_dim_, final_obs_.cols());
    const Matrix& v = critic_.forward(final_ws_, &fo);
    for (size_t j = 0; j < trunc_idx_.size(); ++j)
      rollout_.final_value[base + size_t(trunc_idx_[j])] = v(0, Eigen::Index(j));
  }
  ++t_;
  if (t_ == rollout_.steps) {
    if (settings_.bootstrap) {
      value_forward_.run(critic_, st.obs.data(), obs_dim_, n,
                         [&](int first, int cols, const Matrix& v) {
                           for (int q = 0; q < cols; ++q)
                             rollout_.last_value[size_t(first + q)] = v(0, q);
                         });
    } else {
      std::fill(rollout_.last_value.begin(), rollout_.last_value.end(), 0.0f);
    }
  }
}

// Samples idx of the rollout into the minibatch buffers (which only grow: minibatch sizes
// differ by one at most, so after the first update they do not reallocate).
void Ppo::gather_minibatch(const std::vector<int64_t>& idx) {
  const Eigen::Index b = Eigen::Index(idx.size());
  if (mb_obs_.cols() < b) mb_obs_.resize(obs_dim_, b), mb_act_.resize(BatchState::kActDim, b);
  mb_logp_.resize(idx.size()), mb_adv_.resize(idx.size()), mb_ret_.resize(idx.size());
  for (Eigen::Index j = 0; j < b; ++j) {
    const int64_t k = idx[size_t(j)];
    mb_obs_.col(j) = rollout_.obs.col(Eigen::Index(k));
    mb_act_.col(j) = rollout_.act.col(Eigen::Index(k));
    mb_logp_[size_t(j)] = rollout_.logp[size_t(k)];
    mb_adv_[size_t(j)] = rollout_.advantage[size_t(k)];
    mb_ret_[size_t(j)] = rollout_.ret[size_t(k)];
  }
}

UpdateStats Ppo::gradient_step(const std::vector<int64_t>& idx) {
  const bool all = idx.empty();
  if (!all) gather_minibatch(idx);
  const float* obs_data = all ? rollout_.obs.data() : mb_obs_.data();
  const float* logp_old = all ? rollout_.logp.data() : mb_logp_.data();
  const float* adv = all ? rollout_.advantage.data() : mb_adv_.data();
  const float* ret = all ? rollout_.ret.data() : mb_ret_.data();
  const Eigen::Index b = all ? rollout_.obs.cols() : Eigen::Index(idx.size());
  const ConstMatrixMap act(all ? rollout_.act.data() : mb_act_.data(), BatchState::kActDim, b);
  const float inv_b = 1.0f / float(b);
  // The batch goes through the networks in equal column chunks of at most kTrainChunk samples
  // (the last may be shorter) on the pool's threads, each chunk's gradient into a buffer of its
  // own, the buffers added in chunk order before one optimiser step (GradientChunks): the
  // full-batch gradient, the same bits for any thread count, with activations small enough to
  // stay in cache.
  const int n_chunks = int((b + kTrainChunk - 1) / kTrainChunk);
  const Eigen::Index chunk = (b + n_chunks - 1) / n_chunks;
  chunks_.reserve(GradientChunks::slots(n_chunks));
  chunk_loss_.assign(size_t(n_chunks), ChunkLoss{});
  // For each chunk: net's forward on it, loss(out, chunk, first sample, width, d_out) fills
  // the loss gradient d_out (out_dim x width), then the backward adds the chunk's gradient.
  // One workspace and loss-gradient buffer per thread and chunk width (chunks_): nothing
  // reallocates.
  auto chunked = [&](Network& net, bool is_actor, auto&& loss) {
    grad_chunks_.run(n_chunks, net.n_params(), net.grads.data(), [&](int c, int slot, float* g) {
      const Eigen::Index c0 = c * chunk, cols = std::min(chunk, b - c0);
      ChunkBuffers& cb = chunks_.get(slot, cols);
      Workspace& ws = is_actor ? cb.actor_ws : cb.critic_ws;
      Matrix& d_out = is_actor ? cb.d_mean : cb.d_value;
      ConstMatrixMap o(obs_data + c0 * obs_dim_, obs_dim_, cols);
      const Matrix& out = net.forward(ws, &o);
      d_out.resize(out.rows(), cols);
      loss(out, c, c0, cols, d_out);
      net.backward_to(ws, d_out, g, false, false, true);
    });
  };

  // Actor: L = -mean(min(r A, clip(r, 1-eps, 1+eps) A)) - ent_coef * H.
  const std::array<float, 2> sig = sigma2();
  const float inv_var[2] = {1.0f / (sig[0] * sig[0]), 1.0f / (sig[1] * sig[1])};
  const float log_sig_sum = std::log(sig[0]) + std::log(sig[1]);
  const float lo = 1.0f - settings_.clip, hi = 1.0f + settings_.clip;
  // Each chunk's loss sums go into chunk_loss_[c], added in chunk order after the loop.
  chunked(actor_, true,
          [&](const Matrix& mean, int c, Eigen::Index c0, Eigen::Index cols, Matrix& d_mean) {
            double policy_loss = 0.0;
            float dlogstd[2] = {0.0f, 0.0f};
            for (Eigen::Index q = 0; q < cols; ++q) {
              const Eigen::Index j = c0 + q;
              const float e0 = act(0, j) - mean(0, q), e1 = act(1, j) - mean(1, q);
              const float logp = -0.5f * (e0 * e0 * inv_var[0] + e1 * e1 * inv_var[1]) -
                                 log_sig_sum - 2.0f * kHalfLog2Pi;
              const float r = std::exp(logp - logp_old[j]);
              const float s1 = r * adv[j], s2 = std::clamp(r, lo, hi) * adv[j];
              policy_loss -= double(std::min(s1, s2));
              const float dlogp = s1 <= s2 ? -inv_b * s1 : 0.0f;  // clipped branch: no gradient
              d_mean(0, q) = dlogp * e0 * inv_var[0];
              d_mean(1, q) = dlogp * e1 * inv_var[1];
              dlogstd[0] += dlogp * (e0 * e0 * inv_var[0] - 1.0f);
              dlogstd[1] += dlogp * (e1 * e1 * inv_var[1] - 1.0f);
            }
            ChunkLoss& l = chunk_loss_[size_t(c)];
            l.policy = policy_loss, l.dlogstd[0] = dlogstd[0], l.dlogstd[1] = dlogstd[1];
          });
  double policy_loss = 0.0;
  float dlogstd[2] = {0.0f, 0.0f};
  for (const ChunkLoss& l : chunk_loss_)
    policy_loss += l.policy, dlogstd[0] += l.dlogstd[0], dlogstd[1] += l.dlogstd[1];
  actor_opt_.step(actor_.params, actor_.grads);
  const float entropy = 2.0f * (0.5f + kHalfLog2Pi) + log_sig_sum;
  if (settings_.learned_std) {
    for (int k = 0; k < 2; ++k) log_std_grad_[size_t(k)] = dlogstd[k] - settings_.ent_coef;
    log_std_opt_.step(log_std_, log_std_grad_);
  }

  // Critic: L_v = vf_coef * mean((V - R)^2).
  chunked(critic_, false,
          [&](const Matrix& v, int c, Eigen::Index c0, Eigen::Index cols, Matrix& d_value) {
            double value_loss = 0.0;
            for (Eigen::Index q = 0; q < cols; ++q) {
              const float e = v(0, q) - ret[c0 + q];
              value_loss += double(e) * double(e);
              d_value(0, q) = 2.0f * settings_.vf_coef * inv_b * e;
            }
            chunk_loss_[size_t(c)].value = value_loss;
          });
  double value_loss = 0.0;
  for (const ChunkLoss& l : chunk_loss_) value_loss += l.value;
  critic_opt_.step(critic_.params, critic_.grads);

  UpdateStats u;
  u.policy_loss = policy_loss * inv_b;
  u.value_loss = value_loss * inv_b;
  u.entropy = entropy;
  u.noise_scale = 0.5 * (sig[0] + sig[1]);
  return u;
}

UpdateStats Ppo::update() {
  compute_advantages(rollout_, settings_.gamma, settings_.lambda, settings_.bootstrap);
  const int64_t m = rollout_.size();
  if (settings_.adv_norm && m > 1) {  // (A - mean) / (std + 1e-10), std unbiased as torch.std
    double mean = 0.0;
    for (float a : rollout_.advantage) mean += a;
    mean /= double(m);
    double var = 0.0;
    for (float a : rollout_.advantage) var += (a - mean) * (a - mean);
    const double sd = std::sqrt(var / double(m - 1));
    for (float& a : rollout_.advantage) a = float((a - mean) / (sd + 1e-10));
  }
  UpdateStats sum{0.0, 0.0, 0.0, 0.0};
  int steps = 0;
  if (settings_.minibatches > 1) {
    perm_.resize(size_t(m));
    std::iota(perm_.begin(), perm_.end(), int64_t(0));
  }
  for (int e = 0; e < settings_.epochs; ++e) {
    if (settings_.minibatches <= 1) {
      idx_.clear();
      const UpdateStats u = gradient_step(idx_);
      sum.policy_loss += u.policy_loss, sum.value_loss += u.value_loss, ++steps;
      sum.entropy = u.entropy, sum.noise_scale = u.noise_scale;
      continue;
    }
    CounterRng rng(stream_key(seed_, 0x5045524Dull /* "PERM" */, uint64_t(updates_)), uint64_t(e)
                                                                                          << 32);
    for (int64_t i = m - 1; i > 0; --i)  // Fisher-Yates
      std::swap(perm_[size_t(i)], perm_[size_t(rng.below(uint32_t(i + 1)))]);
    for (int mb = 0; mb < settings_.minibatches; ++mb) {
      const int64_t b = m * mb / settings_.minibatches, en = m * (mb + 1) / settings_.minibatches;
      idx_.assign(perm_.begin() + b, perm_.begin() + en);
      const UpdateStats u = gradient_step(idx_);
      sum.policy_loss += u.policy_loss, sum.value_loss += u.value_loss, ++steps;
      sum.entropy = u.entropy, sum.noise_scale = u.noise_scale;
    }
  }
  sum.policy_loss /= steps;
  sum.value_loss /= steps;
  t_ = 0;
  ++updates_;
  return sum;
}

void Ppo::save(TensorFile& f) const {
  put_network(f, "actor", actor_);
  put_network(f, "critic", critic_);
  put_adam(f, "actor", actor_opt_);
  put_adam(f, "critic", critic_opt_);
  put_vector(f, "log_std", log_std_);
  put_adam(f, "log_std", log_std_opt_);
  put_float(f, "ppo.var", var_);
  put_int(f, "ppo.updates", updates_);
  put_int(f, "ppo.rollout_t", t_);
}

void Ppo::load(const TensorFile& f) {
  get_network(f, "actor", actor_);
  get_network(f, "critic", critic_);
  get_adam(f, "actor", actor_opt_);
  get_adam(f, "critic", critic_opt_);
  get_vector(f, "log_std", log_std_);
  get_adam(f, "log_std", log_std_opt_);
  var_ = float(get_finite(f, "ppo.var", std::numeric_limits<float>::min(),
                          std::numeric_limits<float>::max()));
  updates_ = get_int(f, "ppo.updates", 0, kMaxLoadedCount);  // ++ at each update
  const int64_t t = get_int(f, "ppo.rollout_t");
  if (t != 0)
    checkpoint_fail(f, "PPO checkpoint taken inside a rollout (ppo.rollout_t = " +
                           std::to_string(t) + ", checkpoints hold 0)");
  t_ = 0;
}

}  // namespace batchnav
