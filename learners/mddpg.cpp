#include "learners/mddpg.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>

#include "core/memory.hpp"
#include "core/parallel.hpp"
#include "envs/env.hpp"
#include "learners/state_io.hpp"

namespace batchnav {

namespace {
// Stream names (DDPG's: one actor is DDPG).
constexpr uint64_t kSample = 0x44534D50ull;  // "DSMP"
constexpr uint64_t kInit = 0x444450ull;      // "DDP"

// The replay rings (n actors x `rings` rings of `cap` transitions: s, s', a, r, done) and the
// minibatch (its columns, and per thread the chunk workspaces of the gradient step, which the
// target actors' forward uses too) against the memory available, before they are allocated: a
// ddpg.buffer or ddpg.batch in range may still not fit.
void check_ddpg_memory(const DdpgSettings& d, int n, int rings, int64_t cap, int obs_dim,
                       const Network& actor, const Network& critic) {
  const double f = sizeof(float), b = d.batch, share = double(d.batch / n);
  const double chunk = std::min(b, double(Mddpg::kTrainChunk));
  const double replay = double(n) * rings * double(cap) * (2.0 * obs_dim + 2 + 2) * f;
  const double per_thread =
      4 * (3 * workspace_bytes(critic, chunk) + workspace_bytes(actor, chunk));
  // The actor step's chunk gradients past each actor's chunk 0 (gradient_step).
  const double actor_chunks = double(n) * (std::ceil(share / double(Mddpg::kTrainChunk)) - 1.0) *
                              double(actor.n_params()) * f;
  const double batch =
      b * (2.0 * obs_dim + 8) * f + actor_chunks + std::max(1, thread_budget()) * per_thread;
  check_memory(replay + batch, "ddpg.buffer = " + std::to_string(d.buffer) + " (replay memory, " +
                                   gib_text(replay) +
                                   " GiB) with ddpg.batch = " + std::to_string(d.batch) +
                                   " (minibatch, " + gib_text(batch) + " GiB)");
}
}  // namespace

int replay_kind(uint8_t outcome) {
  switch (outcome) {
    case kArrival:
      return kReplayArrival;
    case kCollision:
      return kReplayCollision;
    case kImpassable:
      return kReplayImpassable;
    default:
      return kReplayExploration;  // no outcome, or a timeout
  }
}

Mddpg::Mddpg(const DdpgSettings& d, const MddpgSettings& m, int n_envs, int obs_dim, uint64_t seed,
             CheckpointNames names)
    : settings_(d),
      m_(m),
      seed_(seed),
      n_envs_(n_envs),
      obs_dim_(obs_dim),
      outcome_split_(m.replay == "outcome"),
      names_(names) {
  sched_.sigma = d.noise_sigma;
  const int n = m.actors;
  if (n < 1 || n > n_envs)
    throw ConfigError("mddpg.actors = " + std::to_string(n) +
                      " must be in [1, run.n_envs = " + std::to_string(n_envs) + "]");
  if (d.batch % n != 0)
    throw ConfigError("ddpg.batch = " + std::to_string(d.batch) +
                      " must be a multiple of mddpg.actors = " + std::to_string(n));
  MlpSpec a, c;
  a.hidden = parse_widths("ddpg.actor_hidden", d.actor_hidden);
  c.hidden = parse_widths("ddpg.critic_hidden", d.critic_hidden);
  AdamSettings aa, ca;
  aa.lr = d.lr_actor, aa.max_grad_norm = d.max_grad_norm;
  ca.lr = d.lr_critic, ca.max_grad_norm = d.max_grad_norm, ca.weight_decay = d.critic_weight_decay;
  for (int k = 0; k < n; ++k) {
    actors_.push_back(make_mlp_actor(obs_dim, a, d.coupled_head));
    actors_.back().init(stream_key(seed, kInit, 1, uint64_t(k)));
    actor_opts_.emplace_back();
    actor_opts_.back().reset(actors_.back().n_params(), aa);
  }
  actor_targets_ = actors_;
  critic_ = make_mlp_q(obs_dim, BatchState::kActDim, c, d.critic_join);
  critic_.init(stream_key(seed, kInit, 2));
  critic_target_ = critic_;
  critic_opt_.reset(critic_.n_params(), ca);
  const int64_t cap = std::max<int64_t>(1, d.buffer / n);
  check_ddpg_memory(d, n, n_rings(), cap, obs_dim, actors_[0], critic_);
  rings_.resize(size_t(n));
  for (auto& rs : rings_)
    for (int r = 0; r < n_rings(); ++r) rs[size_t(r)].reset(cap, obs_dim, BatchState::kActDim);
  recent_.assign(size_t(n), 0.0);
  has_recent_.assign(size_t(n), 0);
  seg_return_.assign(size_t(n_envs), 0.0f);
  ou_.assign(size_t(n_envs) * 2, 0.0f);
  pending_obs_.resize(obs_dim, n_envs);
  pending_act_.assign(size_t(n_envs) * 2, 0.0f);
  act_ws_.resize(size_t(n));
}

int64_t Mddpg::stored() const {
  int64_t s = 0;
  for (const auto& rs : rings_)
    for (int r = 0; r < n_rings(); ++r) s += rs[size_t(r)].size();
  return s;
}

void Mddpg::act(const BatchState& st, float* actions, int64_t step) {
  const int n = st.n;
  ConstMatrixMap obs(st.obs.data(), obs_dim_, n);
  pending_obs_ = obs;
  const bool random = sched_.random_phase(settings_);
  for (int k = 0; k < n_actors(); ++k) {
    // Actor k's instances are the contiguous block [b, e).
    const int b = int((int64_t(k) * n_envs_ + n_actors() - 1) / n_actors());
    const int e = int((int64_t(k + 1) * n_envs_ + n_actors() - 1) / n_actors());
    const Matrix* mean = nullptr;
    ConstMatrixMap block(st.obs.data() + size_t(b) * obs_dim_, obs_dim_, e - b);
    if (!random && e > b) mean = &actors_[size_t(k)].forward(act_ws_[size_t(k)], &block);
    for (int i = b; i < e; ++i)
      explore_action(settings_, seed_, i, step, random, sched_.sigma,
                     random ? 0.0f : (*mean)(0, i - b), random ? 0.0f : (*mean)(1, i - b),
                     ou_.data() + 2 * i, actions + 2 * i);
  }
  std::memcpy(pending_act_.data(), actions, sizeof(float) * size_t(2 * n));
}

int Mddpg::eval_actor() const {
  if (m_.eval_actor >= 0) return m_.eval_actor;
  int best = 0;
  bool any = false;
  for (int k = 0; k < n_actors(); ++k) {
    if (!has_recent_[size_t(k)]) continue;
    if (!any || recent_[size_t(k)] > recent_[size_t(best)]) best = k;
    any = true;
  }
  return best;
}

void Mddpg::act_deterministic(const float* obs, int n, float* actions) {
  det_forward_.mean_actions(actors_[size_t(eval_actor())], obs, obs_dim_, n, actions);
}

void Mddpg::observe(const BatchState& st, int64_t env_steps) {
  const int n = st.n;
  for (int i = 0; i < n; ++i) {
    const int k = actor_of(i);
    const bool ended = st.terminated[i] || st.truncated[i];
    const float* s2 = (ended ? st.final_obs.data() : st.obs.data()) + size_t(i) * obs_dim_;
    const int kind = outcome_split_ ? replay_kind(st.outcome[i]) : 0;
    rings_[size_t(k)][size_t(kind)].push(pending_obs_.col(i).data(), pending_act_.data() + 2 * i,
                                         st.reward[i], s2, st.terminated[i] != 0);
    seg_return_[size_t(i)] += st.reward[i];
    if (ended) {
      ou_[size_t(2 * i)] = ou_[size_t(2 * i + 1)] = 0.0f;
      float& r = recent_[size_t(k)];
      r = has_recent_[size_t(k)] ? r + m_.return_smoothing * (seg_return_[size_t(i)] - r)
                                 : seg_return_[size_t(i)];
      has_recent_[size_t(k)] = 1;
      seg_return_[size_t(i)] = 0.0f;
    }
    if (st.episode_end[i]) sched_.episode_end(settings_);
  }
  sched_.after_observe(settings_, n, env_steps, stored());
}

bool Mddpg::update_due() const {
  return sched_.due(settings_);
}

// The chunks of `n` samples: equal widths of at most kTrainChunk (the last may be shorter).
std::pair<int, Eigen::Index> Mddpg::chunking(Eigen::Index n) {
  const int count = int((n + kTrainChunk - 1) / kTrainChunk);
  return {count, count > 0 ? (n + count - 1) / count : 0};
}

// batch / N samples of each actor's rings into columns [k m, (k + 1) m) of s_, a_, r_, s2_, d_.
void Mddpg::draw_minibatch() {
  const int b = settings_.batch, n = n_actors(), m = b / n;
  s_.resize(obs_dim_, b), s2_.resize(obs_dim_, b), a_.resize(2, b);
  r_.resize(1, b), d_.resize(1, b);
  kinds_.resize(size_t(b));
  // One draw per sample (the index), two with the outcome rings (ring, index): the counter
  // block of each gradient step is that many draws long, so no two steps share a draw.
  const uint64_t draws = outcome_split_ ? 2u : 1u;
  CounterRng rng(stream_key(seed_, kSample), uint64_t(sched_.gradient_steps) * uint64_t(b) * draws);
  const float p[4] = {m_.p_arrival, m_.p_exploration, m_.p_collision, m_.p_impassable};
  for (int k = 0; k < n; ++k) {
    const auto& rs = rings_[size_t(k)];
    float total = 0.0f;  // the weights of this actor's non-empty rings
    if (outcome_split_)
      for (int r = 0; r < 4; ++r) total += rs[size_t(r)].size() > 0 ? p[r] : 0.0f;
    for (int j = 0; j < m; ++j) {
      int kind = 0;
      if (outcome_split_) {
        const float u = float(rng.next_u64() >> 40) * 0x1.0p-24f * total;
        float acc = 0.0f;
        kind = -1;
        for (int r = 0; r < 4 && kind < 0; ++r) {
          if (rs[size_t(r)].size() == 0 || p[r] == 0.0f) continue;
          acc += p[r];
          if (u < acc) kind = r;
        }
        if (kind < 0)  // rounding at the top end, or every weighted ring empty: any with data
          for (int r = 3; r >= 0 && kind < 0; --r)
            if (rs[size_t(r)].size() > 0 && (p[r] > 0.0f || total == 0.0f)) kind = r;
      }
      const ReplayBuffer& ring = rs[size_t(kind)];  // uniform, with replacement
      const int64_t idx = int64_t((rng.next_u64() >> 11) % uint64_t(ring.size()));
      ring.copy_to(idx, k * m + j, s_, a_, r_, s2_, d_);
      kinds_[size_t(k * m + j)] = kind;
    }
  }
}

UpdateStats Mddpg::gradient_step() {
  draw_minibatch();
  const int b = settings_.batch, n = n_actors(), m = b / n;
  const float inv_m = 1.0f / float(m);

  // Critic: y = r + gamma (1 - done) Q'(s', mu'_k(s')) with k the actor that made the
  // transition; L = mean over the minibatch = eq. 11's mean over actors (equal shares).
  const auto [n_chunks, width] = chunking(b);
  const auto [share_chunks, share_width] = chunking(m);  // of each actor's share
  const int tasks = n * share_chunks;                    // (actor, chunk of its share)
  chunks_.reserve(std::max(GradientChunks::slots(std::max(n_chunks, share_chunks)),
                           parallel_threads(tasks, 1)));
  // mu'_k(s') for each actor's share, in the chunks of the actor step below: tasks of one
  // parallel loop, each chunk's columns its own.
  a2_.resize(2, b);
  parallel_for_chunks(tasks, 1, [&](int t0, int t1) {
    for (int t = t0; t < t1; ++t) {
      const int k = t / share_chunks, c = t % share_chunks;
      const Eigen::Index c0 = c * share_width, cols = std::min(share_width, Eigen::Index(m) - c0);
      ChunkBuffers& cb = chunks_.get(worker_index(), cols);
      const ConstMatrixMap s2k(s2_.data() + (size_t(k) * m + c0) * obs_dim_, obs_dim_, cols);
      a2_.middleCols(k * m + c0, cols) = actor_targets_[size_t(k)].forward(cb.actor, &s2k);
    }
  });
  // The minibatch in fixed chunks on the pool's threads, each chunk's gradient into a buffer
  // of its own, added in chunk order (GradientChunks): the same bits for any thread count.
  chunk_loss_.assign(size_t(std::max(n_chunks, share_chunks)), 0.0);
  const float inv_b = 1.0f / float(b), gamma = settings_.gamma;
  grad_chunks_.run(
      n_chunks, critic_.n_params(), critic_.grads.data(), [&](int c, int slot, float* g) {
        const Eigen::Index c0 = c * width, cols = std::min(width, Eigen::Index(b) - c0);
        ChunkBuffers& cb = chunks_.get(slot, cols);
        const ConstMatrixMap in_t[2] = {ConstMatrixMap(s2_.data() + c0 * obs_dim_, obs_dim_, cols),
                                        ConstMatrixMap(a2_.data() + c0 * 2, 2, cols)};
        const Matrix& q2 = critic_target_.forward(cb.critic_t, in_t);
        cb.y = r_.middleCols(c0, cols).array() +
               gamma * (1.0f - d_.middleCols(c0, cols).array()) * q2.array();
        const ConstMatrixMap in_c[2] = {ConstMatrixMap(s_.data() + c0 * obs_dim_, obs_dim_, cols),
                                        ConstMatrixMap(a_.data() + c0 * 2, 2, cols)};
        const Matrix& q = critic_.forward(cb.critic, in_c);
        cb.dq = (2.0f * inv_b) * (q - cb.y);
        chunk_loss_[size_t(c)] = double((q - cb.y).squaredNorm());
        critic_.backward_to(cb.critic, cb.dq, g, false, false, true);
      });
  double critic_loss = 0.0;
  for (int c = 0; c < n_chunks; ++c) critic_loss += chunk_loss_[size_t(c)];
  critic_loss *= inv_b;
  // Adam's element loop in blocks on the pool's threads (the bits of one loop: for_blocks).
  const int64_t nc = critic_.n_params(), np = actors_[0].n_params();
  critic_opt_.begin(critic_.params, critic_.grads);
  for_blocks(
      1, [nc](int) { return nc; },
      [&](int, int64_t lo, int64_t hi) {
        critic_opt_.apply(critic_.params, critic_.grads, lo, hi);
      });

  // Each actor: L_k = -mean Q(s, mu_k(s)) over its own share, through the updated critic; the
  // critic's own parameter gradients are not needed here, only d(Q)/d(a). The share in fixed
  // chunks as the critic's minibatch; every actor's chunks are tasks of one parallel loop
  // (actor k's chunk 0 straight into its grads, the others into buffers of their own), and
  // each actor's sum adds them in chunk order, as GradientChunks does: the same bits as one
  // actor after another, for any thread count.
  if (actor_buffers_.size() < size_t(n) * size_t(share_chunks - 1) * size_t(np))
    actor_buffers_.resize(size_t(n) * size_t(share_chunks - 1) * size_t(np));
  auto buffer = [&](int k, int c) {
    return c == 0 ? actors_[size_t(k)].grads.data()
                  : actor_buffers_.data() +
                        (size_t(k) * size_t(share_chunks - 1) + size_t(c - 1)) * size_t(np);
  };
  chunk_loss_.resize(std::max(chunk_loss_.size(), size_t(tasks)));
  parallel_for_chunks(tasks, 1, [&](int t0, int t1) {
    for (int t = t0; t < t1; ++t) {
      const int k = t / share_chunks, c = t % share_chunks;
      Network& actor = actors_[size_t(k)];
      const Eigen::Index c0 = c * share_width, cols = std::min(share_width, Eigen::Index(m) - c0);
      ChunkBuffers& cb = chunks_.get(worker_index(), cols);
      const ConstMatrixMap sk(s_.data() + (size_t(k) * m + c0) * obs_dim_, obs_dim_, cols);
      const Matrix& mu = actor.forward(cb.actor, &sk);
      const ConstMatrixMap in_pi[2] = {sk, ConstMatrixMap(mu.data(), 2, cols)};
      const Matrix& qpi = critic_.forward(cb.critic_pi, in_pi);
      chunk_loss_[size_t(t)] = -double(qpi.sum());
      cb.dqa.setConstant(1, cols, -inv_m);
      critic_.backward_to(cb.critic_pi, cb.dqa, nullptr, false, true);
      actor.backward_to(cb.actor, cb.critic_pi.grad(1), buffer(k, c), false, false, true);
    }
  });
  // Each actor's sum of its chunks in chunk order, then its Adam step: element-wise work, in
  // blocks of every actor's parameters on the pool's threads.
  auto actor_size = [np](int) { return np; };
  if (share_chunks > 1)
    for_blocks(n, actor_size, [&](int k, int64_t lo, int64_t hi) {
      float* out = actors_[size_t(k)].grads.data();
      for (int c = 1; c < share_chunks; ++c) {
        const float* g = buffer(k, c);
        for (int64_t i = lo; i < hi; ++i) out[i] += g[i];
      }
    });
  for (int k = 0; k < n; ++k)
    actor_opts_[size_t(k)].begin(actors_[size_t(k)].params, actors_[size_t(k)].grads);
  for_blocks(n, actor_size, [&](int k, int64_t lo, int64_t hi) {
    actor_opts_[size_t(k)].apply(actors_[size_t(k)].params, actors_[size_t(k)].grads, lo, hi);
  });
  double actor_loss = 0.0;
  for (int k = 0; k < n; ++k) {
    double share_loss = 0.0;
    for (int c = 0; c < share_chunks; ++c) share_loss += chunk_loss_[size_t(k * share_chunks + c)];
    actor_loss += share_loss * inv_m;
  }

  // The soft updates: the critic's (array 0) and every actor's, in blocks of one loop.
  for_blocks(
      n + 1, [&](int k) { return k == 0 ? nc : np; },
      [&](int k, int64_t lo, int64_t hi) {
        Network& target = k == 0 ? critic_target_ : actor_targets_[size_t(k - 1)];
        const Network& online = k == 0 ? critic_ : actors_[size_t(k - 1)];
        soft_update(target.params.data() + lo, online.params.data() + lo, size_t(hi - lo),
                    settings_.tau);
      });
  ++sched_.gradient_steps;
  UpdateStats u;
  u.policy_loss = actor_loss / n;
  u.value_loss = critic_loss;
  u.noise_scale = sched_.sigma;
  return u;
}

UpdateStats Mddpg::update() {
  return sched_.round(settings_, [this] { return gradient_step(); });
}

// ---- checkpoints ------------------------------------------------------------------------

void Mddpg::save(TensorFile& f) const {
  if (names_ == CheckpointNames::kDdpg)
    save_ddpg_names(f);
  else
    save_mddpg_names(f);
}

void Mddpg::load(const TensorFile& f) {
  if (names_ == CheckpointNames::kDdpg)
    load_ddpg_names(f);
  else
    load_mddpg_names(f);
  sched_.load(f, settings_, n_envs_);
}

// DDPG's names and order (the one actor and ring; the recent-return ranking has one entry and
// is not saved).
void Mddpg::save_ddpg_names(TensorFile& f) const {
  put_network(f, "actor", actors_[0]);
  put_network(f, "critic", critic_);
  put_network(f, "actor_target", actor_targets_[0]);
  put_network(f, "critic_target", critic_target_);
  put_adam(f, "actor", actor_opts_[0]);
  put_adam(f, "critic", critic_opt_);
  put_vector(f, "ou_state", ou_);
  sched_.save(f);
  put_replay(f, "replay", rings_[0][0]);
}

void Mddpg::load_ddpg_names(const TensorFile& f) {
  get_network(f, "actor", actors_[0]);
  get_network(f, "critic", critic_);
  get_network(f, "actor_target", actor_targets_[0]);
  get_network(f, "critic_target", critic_target_);
  get_adam(f, "actor", actor_opts_[0]);
  get_adam(f, "critic", critic_opt_);
  get_vector(f, "ou_state", ou_);
  get_replay(f, "replay", rings_[0][0], "ddpg.buffer");
}

void Mddpg::save_mddpg_names(TensorFile& f) const {
  for (int k = 0; k < n_actors(); ++k) {
    const std::string a = "actor" + std::to_string(k);
    put_network(f, a, actors_[size_t(k)]);
    put_network(f, a + "_target", actor_targets_[size_t(k)]);
    put_adam(f, a, actor_opts_[size_t(k)]);
    for (int r = 0; r < n_rings(); ++r)
      put_replay(f, "replay." + std::to_string(k) + "." + std::to_string(r),
                 rings_[size_t(k)][size_t(r)]);
  }
  put_network(f, "critic", critic_);
  put_network(f, "critic_target", critic_target_);
  put_adam(f, "critic", critic_opt_);
  put_vector(f, "ou_state", ou_);
  put_vector(f, "mddpg.segment_return", seg_return_);
  std::vector<float> has(has_recent_.begin(), has_recent_.end());
  put_vector(f, "mddpg.recent_return", recent_);
  put_vector(f, "mddpg.has_recent", has);
  sched_.save(f);
}

void Mddpg::load_mddpg_names(const TensorFile& f) {
  for (int k = 0; k < n_actors(); ++k) {
    const std::string a = "actor" + std::to_string(k);
    get_network(f, a, actors_[size_t(k)]);
    get_network(f, a + "_target", actor_targets_[size_t(k)]);
    get_adam(f, a, actor_opts_[size_t(k)]);
    for (int r = 0; r < n_rings(); ++r)
      get_replay(f, "replay." + std::to_string(k) + "." + std::to_string(r),
                 rings_[size_t(k)][size_t(r)], "ddpg.buffer / mddpg.actors");
  }
  get_network(f, "critic", critic_);
  get_network(f, "critic_target", critic_target_);
  get_adam(f, "critic", critic_opt_);
  get_vector(f, "ou_state", ou_);
  get_vector(f, "mddpg.segment_return", seg_return_);
  std::vector<float> has(has_recent_.size());
  get_vector(f, "mddpg.recent_return", recent_);
  get_vector(f, "mddpg.has_recent", has);
  for (size_t k = 0; k < has.size(); ++k) {
    if (has[k] != 0.0f && has[k] != 1.0f)
      checkpoint_fail(f, "tensor 'mddpg.has_recent' holds " + std::to_string(has[k]) +
                             " at index " + std::to_string(k) + " (flags are 0 or 1)");
    has_recent_[k] = has[k] != 0.0f;
  }
}

void DdpgSchedule::save(TensorFile& f) const {
  put_float(f, "ddpg.sigma", sigma);
  put_int(f, "ddpg.gradient_steps", gradient_steps);
  put_int(f, "ddpg.rounds", rounds);
  put_int(f, "ddpg.rounds_due", rounds_due);
  put_int(f, "ddpg.steps_since_round", steps_since_round);
  put_int(f, "ddpg.env_steps", env_steps);
}

void DdpgSchedule::load(const TensorFile& f, const DdpgSettings& s, int n_envs) {
  constexpr int64_t kMax = kMaxLoadedCount;  // the counters go up by one from here
  sigma = float(get_finite(f, "ddpg.sigma", 0.0, std::numeric_limits<float>::max()));
  gradient_steps = get_int(f, "ddpg.gradient_steps", 0, kMax);
  rounds = get_int(f, "ddpg.rounds", 0, kMax);
  // Due rounds are run before the next step, so a checkpoint holds at most those of one
  // observe(): one per instance at episode ends, or ceil(n / update_every). (Never run when
  // updates_per_round is 0: then any count.)
  const int64_t most_due = s.updates_per_round <= 0 ? kMax
                           : s.update_every > 0     ? (n_envs + s.update_every - 1) / s.update_every
                                                    : n_envs;
  rounds_due = get_int(f, "ddpg.rounds_due", 0, most_due);
  steps_since_round =
      get_int(f, "ddpg.steps_since_round", 0, s.update_every > 0 ? s.update_every - 1 : 0);
  env_steps = get_int(f, "ddpg.env_steps", 0, kMax);
}

}  // namespace batchnav
