#include "learners/ddpg.hpp"

#include <algorithm>
#include <cstring>

#include "learners/state_io.hpp"

namespace batchnav {

namespace {
constexpr uint64_t kSample = 0x44534D50ull;  // "DSMP"
}  // namespace

Ddpg::Ddpg(const DdpgSettings& s, int n_envs, int obs_dim, uint64_t seed)
    : settings_(s), seed_(seed), n_envs_(n_envs), obs_dim_(obs_dim) {
  sched_.sigma = s.noise_sigma;
  MlpSpec a, c;
  a.hidden = parse_widths("ddpg.actor_hidden", s.actor_hidden);
  c.hidden = parse_widths("ddpg.critic_hidden", s.critic_hidden);
  actor_ = make_mlp_actor(obs_dim, a, s.coupled_head);
  critic_ = make_mlp_q(obs_dim, BatchState::kActDim, c, s.critic_join);
  actor_.init(stream_key(seed, 0x444450ull, 1));  // "DDP"
  critic_.init(stream_key(seed, 0x444450ull, 2));
  actor_target_ = actor_;
  critic_target_ = critic_;
  AdamSettings aa, ca;
  aa.lr = s.lr_actor, aa.max_grad_norm = s.max_grad_norm;
  ca.lr = s.lr_critic, ca.max_grad_norm = s.max_grad_norm, ca.weight_decay = s.critic_weight_decay;
  actor_opt_.reset(actor_.n_params(), aa);
  critic_opt_.reset(critic_.n_params(), ca);
  replay_.reset(s.buffer, obs_dim, BatchState::kActDim);
  ou_.assign(size_t(n_envs) * 2, 0.0f);
  pending_obs_.resize(obs_dim, n_envs);
  pending_act_.assign(size_t(n_envs) * 2, 0.0f);
}

void Ddpg::act(const BatchState& st, float* actions, int64_t step) {
  const int n = st.n;
  ConstMatrixMap obs(st.obs.data(), obs_dim_, n);
  pending_obs_ = obs;
  const bool random = sched_.random_phase(settings_);
  const Matrix* mean = random ? nullptr : &actor_.forward(act_ws_, &obs);
  for (int i = 0; i < n; ++i)
    explore_action(settings_, seed_, i, step, random, sched_.sigma, random ? 0.0f : (*mean)(0, i),
                   random ? 0.0f : (*mean)(1, i), ou_.data() + 2 * i, actions + 2 * i);
  std::memcpy(pending_act_.data(), actions, sizeof(float) * size_t(2 * n));
}

void Ddpg::act_deterministic(const float* obs, int n, float* actions) {
  mean_actions(actor_, act_ws_, obs, obs_dim_, n, actions);
}

void Ddpg::observe(const BatchState& st, int64_t env_steps) {
  const int n = st.n;
  for (int i = 0; i < n; ++i) {
    const bool ended = st.terminated[i] || st.truncated[i];
    const float* s2 = (ended ? st.final_obs.data() : st.obs.data()) + size_t(i) * obs_dim_;
    replay_.push(pending_obs_.col(i).data(), pending_act_.data() + 2 * i, st.reward[i], s2,
                 st.terminated[i] != 0);
    if (ended) ou_[size_t(2 * i)] = ou_[size_t(2 * i + 1)] = 0.0f;
    // An episode ends when the robot goes back to the start (collision, timeout, impassable
    // zone, or the last target of a multi-stage episode).
    if (st.episode_end[i]) sched_.episode_end(settings_);
  }
  sched_.after_observe(settings_, n, env_steps, replay_.size());
}

bool Ddpg::update_due() const {
  return sched_.due(settings_);
}

double critic_td_step(Network& critic, Adam& opt, const Network& critic_target, Workspace& ws,
                      Workspace& ws_target, const ConstMatrixMap& s, const ConstMatrixMap& a,
                      const ConstMatrixMap& s2, const ConstMatrixMap& a2, const Matrix& r,
                      const Matrix& done, float gamma, Matrix& y, Matrix& dq) {
  const float inv_b = 1.0f / float(s.cols());
  const ConstMatrixMap in_t[2] = {s2, a2};
  const Matrix& q2 = critic_target.forward(ws_target, in_t);
  y = r.array() + gamma * (1.0f - done.array()) * q2.array();
  const ConstMatrixMap in_c[2] = {s, a};
  const Matrix& q = critic.forward(ws, in_c);
  dq = (2.0f * inv_b) * (q - y);
  const double loss = double((q - y).squaredNorm()) * inv_b;
  critic.zero_grad();
  critic.backward(ws, dq);
  opt.step(critic.params, critic.grads);
  return loss;
}

UpdateStats Ddpg::gradient_step() {
  const int b = settings_.batch;
  idx_.resize(size_t(b));
  CounterRng rng(stream_key(seed_, kSample), uint64_t(sched_.gradient_steps) * uint64_t(b));
  const int64_t size = replay_.size();
  for (int j = 0; j < b; ++j)  // uniform, with replacement (the buffer may hold fewer than b)
    idx_[size_t(j)] = int64_t((rng.next_u64() >> 11) % uint64_t(size));
  replay_.gather(idx_, s_, a_, r_, s2_, d_);
  const float inv_b = 1.0f / float(b);
  const ConstMatrixMap s(s_.data(), obs_dim_, b), s2(s2_.data(), obs_dim_, b), a(a_.data(), 2, b);

  // Critic: y = r + gamma (1 - done) Q'(s', mu'(s')),  L = mean((Q(s, a) - y)^2).
  const Matrix& a2 = actor_target_.forward(ws_actor_t_, &s2);
  const ConstMatrixMap a2m(a2.data(), 2, b);
  const double critic_loss =
      critic_td_step(critic_, critic_opt_, critic_target_, ws_critic_, ws_critic_t_, s, a, s2, a2m,
                     r_, d_, settings_.gamma, y_, dq_);

  // Actor: L = -mean Q(s, mu(s)), through the updated critic; the critic's own parameter
  // gradients are not needed here, only d(Q)/d(a).
  const Matrix& mu = actor_.forward(ws_actor_, &s);
  const ConstMatrixMap mum(mu.data(), 2, b);
  const ConstMatrixMap in_pi[2] = {s, mum};
  const Matrix& qpi = critic_.forward(ws_critic_pi_, in_pi);
  const double actor_loss = -double(qpi.sum()) * inv_b;
  dqa_.setConstant(1, b, -inv_b);
  critic_.backward(ws_critic_pi_, dqa_, false, true, false);
  actor_.zero_grad();
  actor_.backward(ws_actor_, ws_critic_pi_.grad(1));
  actor_opt_.step(actor_.params, actor_.grads);

  soft_update(critic_target_.params, critic_.params, settings_.tau);
  soft_update(actor_target_.params, actor_.params, settings_.tau);
  ++sched_.gradient_steps;
  UpdateStats u;
  u.policy_loss = actor_loss;
  u.value_loss = critic_loss;
  u.noise_scale = sched_.sigma;
  return u;
}

UpdateStats Ddpg::update() {
  return sched_.round(settings_, [this] { return gradient_step(); });
}

void Ddpg::save(TensorFile& f) const {
  put_network(f, "actor", actor_);
  put_network(f, "critic", critic_);
  put_network(f, "actor_target", actor_target_);
  put_network(f, "critic_target", critic_target_);
  put_adam(f, "actor", actor_opt_);
  put_adam(f, "critic", critic_opt_);
  put_vector(f, "ou_state", ou_);
  sched_.save(f);
  put_replay(f, "replay", replay_);
}

void Ddpg::load(const TensorFile& f) {
  get_network(f, "actor", actor_);
  get_network(f, "critic", critic_);
  get_network(f, "actor_target", actor_target_);
  get_network(f, "critic_target", critic_target_);
  get_adam(f, "actor", actor_opt_);
  get_adam(f, "critic", critic_opt_);
  get_vector(f, "ou_state", ou_);
  sched_.load(f);
  get_replay(f, "replay", replay_, "ddpg.buffer");
}

}  // namespace batchnav
